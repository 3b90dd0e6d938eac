"""A certified lower bound on the arrival time under the covariance bound.

The bound holds for *every* path the vehicle can fly (any waypoints, any
guidance), not only for the roadmap's routes, so ``arrival / lower_bound - 1``
is a true optimality gap, and "no relaxed route" is a proof of infeasibility.

1. Dead reckoning between two fixes cannot beat the gyro
--------------------------------------------------------
Let rows ``a < b`` carry fixes and rows ``a+1 .. b-1`` none.  With
``P(a) >= 0`` dropped (optimistic) and the speed noise dropped, the
covariance at row ``b-1`` is at least the heading noise injected at each
predict, carried by the lever arm to the later position: a heading error
``dpsi`` entering at row ``j`` moves row ``m`` by ``rot90(p_m - p_j) dpsi``
(this is exactly what ``F``'s third column does).  So for the unit vector
``w = rot90(u)``, ``u`` along ``p_{b-1} - p_{a+1}``, ``D' = |p_{b-1} - p_{a+1}|``::

    sigma(b-1)^2 >= w' P(b-1) w >= q_w dt sum_{j=a+1}^{b-1} ((p_{b-1} - p_j) . u)^2
                                 >= q_w dt sum_{i>=0} max(0, D' - i v dt)^2  =:  f(D')^2

because ``(p_j - p_{a+1}) . u <= (j-a-1) v dt`` (the vehicle moves ``v dt`` a
step).  A straight flight attains it, and the inequality holds for every
path, whatever its turns.  ``f`` increases with ``D'``.  If ``p_a`` is in tower i's coverage
disc and ``p_b`` in tower j's, ``D' >= gap_ij - 2 v dt`` with
``gap_ij = |T_i - T_j| - r_i - r_j``; so a feasible flight (sigma <= B
at every row) can only go from a fix in disc i to the next fix in disc j
when ``gap_ij <= D_max(B) + 2 v dt`` (`admissible_gap_m`), ``f(D_max) = B``.
The start S counts as a disc of radius 0 (row 0, P0 >= 0 dropped) and
the goal ball as a disc of radius ``goal_radius_m`` (arrival row).

2. Relaxed routes
-----------------
Every feasible flight therefore passes through a chain of discs, each
consecutive pair admissible, and is at least as long as the shortest
polyline ``S -> points of the chain's discs -> goal ball`` (straight lines
are shortest; inside a disc, convexity keeps the chord in it).  Such a
polyline can be taken through disc *boundary* points (entry and exit of
each visit; a visit need not be repeated).  We sample each boundary
circle at M points; a true boundary point is within ``eps = 2 r sin(pi/2M)``
of a sample, so a relaxed edge costs ``max(0, |p - q| - eps_p - eps_q)``,
never more than the true segment.  A Dijkstra over (sample, entered |
exited) states - a chord inside a disc takes "entered" to "exited", a jump
between admissible discs "exited" to "entered" - gives a length ``L_lb``
no longer than any feasible flight; with the straight-line bound
``|SG| - r_goal`` we take the larger.  The arrival row ``t_f`` has flown
``t_f v dt`` metres, so ``t_f >= ceil(L_lb / (v dt))``.

If the relaxation has no route at all, no flight of any shape meets the
bound: `lower_bound` reports ``inf`` (certified infeasible), and
`certified_min_bound_m` gives a bound below which every scenario flight
is infeasible (the bottleneck gap of the disc graph through ``f``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..model import ModelParams
from .roadmap import coverage_gaps

MAX_SAMPLES = 8_000
MIN_PER_DISC = 16
MAX_PER_DISC = 256


def drift_sigma_m(params: ModelParams, chord_m: float) -> float:
    """f(D): the least sigma [m] after dead reckoning over a chord of D metres (module doc, 1)."""
    if chord_m <= 0.0:
        return 0.0
    a = params.speed_mps * params.dt_s
    m = math.ceil(chord_m / a - 1e-12)  # terms i = 0 .. m-1 with D - i a > 0
    m = max(m, 1)
    s1 = m * (m - 1) / 2.0
    s2 = (m - 1) * m * (2 * m - 1) / 6.0
    total = m * chord_m * chord_m - 2.0 * chord_m * a * s1 + a * a * s2
    return math.sqrt(max(0.0, params.gyro_psd_rad2_per_s * params.dt_s * total))


def max_chord_m(params: ModelParams, bound_m: float) -> float:
    """D_max(B): the longest dead-reckoning chord whose least sigma stays <= B [m] (inf if no gyro noise)."""
    if params.gyro_psd_rad2_per_s <= 0.0:
        return math.inf
    lo, hi = 0.0, params.speed_mps * params.dt_s
    while drift_sigma_m(params, hi) <= bound_m:
        hi *= 2.0
        if hi > 1e9:
            return math.inf
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if drift_sigma_m(params, mid) <= bound_m:
            lo = mid
        else:
            hi = mid
    return lo


def admissible_gap_m(params: ModelParams, bound_m: float) -> float:
    """Largest coverage gap a feasible flight can cross between two fixes: D_max + 2 v dt [m]."""
    return max_chord_m(params, bound_m) + 2.0 * params.speed_mps * params.dt_s


def bottleneck_gap(params: ModelParams) -> tuple[float, tuple[int, int]]:
    """Minimax coverage gap [m] of any disc chain S -> G, and the (disc, disc) pair that sets it.

    Disc indices as `roadmap.coverage_gaps`: 0 = S, 1 = goal ball, 2 + k = tower k.
    """
    gaps = np.maximum(coverage_gaps(params), 0.0)
    n = gaps.shape[0]
    best = np.full(n, np.inf)
    via = np.full(n, -1)
    best[0] = 0.0
    done = np.zeros(n, dtype=bool)
    for _ in range(n):
        u = int(np.argmin(np.where(done, np.inf, best)))
        if done[u]:
            break
        done[u] = True
        cand = np.maximum(best[u], gaps[u])
        better = (~done) & (cand < best)
        best[better] = cand[better]
        via[better] = u
    # walk back from G to find the edge that attains the minimax value
    k = 1
    worst, pair = -1.0, (0, 1)
    while via[k] >= 0:
        g = gaps[via[k], k]
        if g >= worst:
            worst, pair = g, (int(via[k]), k)
        k = int(via[k])
    return float(best[1]), pair


def certified_min_bound_m(params: ModelParams) -> float:
    """Every flight with a bound below this is infeasible (bottleneck gap through f)."""
    g, _ = bottleneck_gap(params)
    return drift_sigma_m(params, g - 2.0 * params.speed_mps * params.dt_s)


@njit(cache=True)
def _relaxed_dijkstra(pts, eps, disc, adm, start, goal, goal_r, start_adm, goal_adm, straight_ok):
    """Dense Dijkstra over states 0 = S, 1 + 2k (+1) = sample k entered (exited); returns L_lb."""
    n = pts.shape[0]
    inf = np.inf
    dist = np.full(2 * n, inf)
    done = np.zeros(2 * n, dtype=np.bool_)
    best_goal = inf
    if straight_ok:
        best_goal = max(0.0, math.hypot(goal[0] - start[0], goal[1] - start[1]) - goal_r)
    for k in range(n):
        if start_adm[disc[k]]:
            dist[2 * k] = max(0.0, math.hypot(pts[k, 0] - start[0], pts[k, 1] - start[1]) - eps[k])
    for _ in range(2 * n):
        u = -1
        du = inf
        for s in range(2 * n):
            if not done[s] and dist[s] < du:
                du = dist[s]
                u = s
        if u < 0 or du >= best_goal:
            break
        done[u] = True
        k = u // 2
        if u % 2 == 0:  # entered: chords inside the same disc to "exited"
            for m in range(n):
                if disc[m] == disc[k]:
                    c = max(0.0, math.hypot(pts[m, 0] - pts[k, 0], pts[m, 1] - pts[k, 1]) - eps[k] - eps[m])
                    if m == k:
                        c = 0.0
                    s = 2 * m + 1
                    dist[s] = min(dist[s], du + c)
        else:  # exited: jumps to admissible discs, or the goal
            if goal_adm[disc[k]]:
                c = max(0.0, math.hypot(goal[0] - pts[k, 0], goal[1] - pts[k, 1]) - goal_r - eps[k])
                best_goal = min(best_goal, du + c)
            for m in range(n):
                if disc[m] != disc[k] and adm[disc[k], disc[m]]:
                    c = max(0.0, math.hypot(pts[m, 0] - pts[k, 0], pts[m, 1] - pts[k, 1]) - eps[k] - eps[m])
                    s = 2 * m
                    dist[s] = min(dist[s], du + c)
    return best_goal


@dataclass(frozen=True)
class LowerBound:
    """A certified lower bound on the arrival time of any flight that meets `bound_m`.

    time_s: inf when no flight can meet the bound (certified infeasible).
    length_m: the relaxed route length; straight_m: ``|SG| - goal radius``.
    samples: boundary samples used; admissible_gap_m: the gap threshold.
    """

    time_s: float
    length_m: float
    straight_m: float
    bound_m: float
    admissible_gap_m: float
    samples: int

    @property
    def infeasible(self) -> bool:
        return not math.isfinite(self.time_s)


def lower_bound(params: ModelParams, bound_m: float | None = None, *, max_samples: int = MAX_SAMPLES) -> LowerBound:
    """The certified lower bound on arrival time for `bound_m` (default: the scenario's bound)."""
    bound = params.sigma_bound_m if bound_m is None else float(bound_m)
    if not bound > 0.0:
        raise ValueError("bound_m must be > 0")
    step_m = params.speed_mps * params.dt_s
    thr = admissible_gap_m(params, bound)
    gaps = coverage_gaps(params)
    adm = gaps <= thr
    np.fill_diagonal(adm, True)
    start = params.start[:2].astype(float)
    goal = params.goal.astype(float)
    straight = max(0.0, float(np.hypot(*(goal - start))) - params.goal_radius_m)
    # initial sigma already above the bound: nothing is feasible
    if params.initial_sigma_m > bound:
        return LowerBound(math.inf, math.inf, straight, bound, thr, 0)
    # discs that can be on a relaxed route: reachable from S and from G through admissible pairs
    reach_s = _reach(adm, 0)
    reach_g = _reach(adm, 1)
    relevant = np.flatnonzero(reach_s & reach_g)
    relevant = relevant[relevant >= 2]
    if not (reach_s[1]):
        return LowerBound(math.inf, math.inf, straight, bound, thr, 0)
    towers = params.towers
    n_d = relevant.shape[0]
    length = straight if adm[0, 1] else math.inf
    samples = 0
    if n_d:
        m = int(np.clip(max_samples // n_d, MIN_PER_DISC, MAX_PER_DISC))
        ang = 2.0 * np.pi * np.arange(m) / m
        t = towers[relevant - 2]
        pts = np.concatenate([
            np.stack([t[:, 0:1] + t[:, 2:3] * np.cos(ang), t[:, 1:2] + t[:, 2:3] * np.sin(ang)], axis=-1).reshape(-1, 2)
        ])
        eps = np.repeat(2.0 * t[:, 2] * math.sin(math.pi / (2 * m)) + 1e-9, m)
        disc = np.repeat(np.arange(n_d), m).astype(np.int64)
        sub = adm[np.ix_(relevant, relevant)]
        start_adm = adm[0, relevant].copy()
        goal_adm = adm[relevant, 1].copy()
        length = _relaxed_dijkstra(
            np.ascontiguousarray(pts), eps, disc, np.ascontiguousarray(sub), start, goal,
            float(params.goal_radius_m), start_adm, goal_adm, bool(adm[0, 1]),
        )
        samples = int(pts.shape[0])
    if not math.isfinite(length):
        return LowerBound(math.inf, math.inf, straight, bound, thr, samples)
    length = max(length, straight)
    steps = math.ceil(length / step_m - 1e-9)
    return LowerBound(steps * params.dt_s, length, straight, bound, thr, samples)


def _reach(adm: np.ndarray, src: int) -> np.ndarray:
    seen = np.zeros(adm.shape[0], dtype=bool)
    seen[src] = True
    frontier = [src]
    while frontier:
        u = frontier.pop()
        new = np.flatnonzero(adm[u] & ~seen)
        seen[new] = True
        # the goal ball ends a route; S starts one: neither relays
        frontier.extend(int(x) for x in new if x >= 2)
    return seen
