"""Belief roadmap over the towers' coverage: nodes, straight flight legs, covariance transfers.

Nodes.  Index 0 is the start S, index 1 the goal G; then, for every tower,
its centre and `ring_points` points on a circle of `ring_fraction` x range
about it (inside coverage, where fixes are taken).  `node_tower` names the
tower a node belongs to (-1 for S and G).

Edges (flight legs).  A leg is the straight segment between two nodes,
flown at cruise speed: ``n = ceil(L / (g dt))`` steps of ``ds = L / n`` (g = v in
calm air; in a known wind the ground speed along the leg, `mavplan.scenario.wind`)
(so ``ds <= v dt`` and the leg's time ``n dt`` is never shorter than
``L / v``).  Legs into G stop at the goal ball (``L - goal_radius_m``),
as arrival does in the model.  Candidate legs join nodes of the same tower,
nodes of towers whose coverage gap (``|T_i - T_j| - r_i - r_j``) is at most
`max_gap_m` (optionally only the `max_neighbour_discs` nearest overlapping ones and
as many nearest across a gap, `near_discs`),
S and G to such towers, and S to G; legs shorter than
`min_leg_m` (default 2 R_min) are left out, so that the carrot guidance
(switch radius R_min) can fly every vertex as a real turn.

Covariance transfer.  Along a leg the heading is constant and the fixes
depend only on the positions, so the EKF covariance recursion (predict
``P <- F P F' + Q``, then a fix ``P <- (P^-1 + S)^-1`` with
``S = sum_j H_j' R_j^-1 H_j`` over the towers in range) does not depend on
the estimate.  Each such step, and any run of them, is a linear-fractional
map of the entry covariance, which we keep in the "scattering" (associative
filtering element) form of Sarkka & Garcia-Fernandez::

    P_out = A (P^-1 + J)^-1 A' + C  =  A P (I + J P)^-1 A' + C

    predict:  (A, C, J) = (F, Q, 0)          fix: (I, 0, S)
    e1 then e2:  A = A2 (I + C1 J2)^-1 A1
                 C = A2 (I + C1 J2)^-1 C1 A2' + C2
                 J = A1' (I + J2 C1)^-1 J2 A1 + J1

This is exact (the same covariance as stepping the filter, up to rounding)
and composes without re-simulating: a route's covariance is the entry
covariance pushed through its legs' elements.  Every leg stores the element
from its start to a few *checkpoint* rows: the last row of each run of
steps without fixes, the last row of each run with fixes and every
`FIX_RUN_STRIDE` rows inside it, and the leg's last row.  On a straight
run without fixes the position covariance is a matrix-convex (quadratic + cubic, PSD coefficients) function of the step
count, so its largest eigenvalue peaks at an end of the run: the checkpoint
maxima are the exact maxima there.  Inside runs with fixes sigma
can rise too (one distant tower fixes the range well and the cross-range
poorly), so it is checked every `FIX_RUN_STRIDE` rows there: a peak
between two of those rows is missed by at most the rise over 10 s (an
approximation of the edge model; the tests measure it).

What is approximate (the real rollout decides feasibility, never this):
the legs are straight polylines with instantaneous turns at the nodes,
where the carrot guidance flies a rounded corner and the start heading is
ignored; a leg's steps are ``ds <= v dt`` long (at most one step of time
per leg is gained); with ``fix_interval_steps > 1`` a tower's fix
information is spread evenly over the steps (``S / k`` each step) instead
of thinned.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..model import ModelParams
from ..model.estimation import MIN_FIX_DISTANCE_M, cov_from_sym, initial_sym
from ..scenario.wind import ground_speed_mps

S_NODE = 0
G_NODE = 1
MAX_NODES = 200_000
MAX_LEG_STEPS = 5_000_000
# inside a run of rows with fixes, sigma is checked every this many rows (and at the run's ends)
FIX_RUN_STRIDE = 10

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}


# ------------------------------------------------------------ 3x3 kernels


@njit(inline="always", **_JIT)
def _inv3(m):
    """Inverse of a 3x3 matrix (cofactors), as a new array; see `_inv3_into`."""
    out = np.empty((3, 3))
    _inv3_into(m, out)
    return out


@njit(**_JIT)
def compose(a1, c1, j1, a2, c2, j2):
    """Element e1 followed by e2, each (A, C, J) of (3, 3) arrays; see the module doc."""
    eye = np.eye(3)
    m = _inv3(eye + c1 @ j2)  # (I + C1 J2)^-1
    a = a2 @ m @ a1
    c = a2 @ m @ c1 @ a2.T + c2
    nmat = _inv3(eye + j2 @ c1)  # (I + J2 C1)^-1
    j = a1.T @ nmat @ j2 @ a1 + j1
    c = 0.5 * (c + c.T)
    j = 0.5 * (j + j.T)
    return a, c, j


@njit(**_JIT)
def apply_element(p, a, c, j):
    """P_out = A P (I + J P)^-1 A' + C for a symmetric (3, 3) P."""
    out = a @ p @ _inv3(np.eye(3) + j @ p) @ a.T + c
    return 0.5 * (out + out.T)


@njit(inline="always", **_JIT)
def position_sigma(p):
    """sqrt(lambda_max(P[0:2, 0:2])) [m]."""
    half_sum = 0.5 * (p[0, 0] + p[1, 1])
    half_diff = 0.5 * (p[0, 0] - p[1, 1])
    lam = half_sum + math.sqrt(half_diff * half_diff + p[0, 1] * p[0, 1])
    return math.sqrt(max(lam, 0.0))


@njit(**_JIT)
def fix_information(e, n, towers, cand, info_scale):
    """S = sum_j H_j' R_j^-1 H_j over the candidate towers in range of (e, n); (3, 3), count."""
    s = np.zeros((3, 3))
    count = 0
    for q in range(cand.shape[0]):
        jt = cand[q]
        de = towers[jt, 0] - e
        dn = towers[jt, 1] - n
        r2 = de * de + dn * dn
        rng = towers[jt, 2]
        if r2 > rng * rng or r2 < MIN_FIX_DISTANCE_M * MIN_FIX_DISTANCE_M:
            continue
        r = math.sqrt(r2)
        h0 = np.array([-de / r, -dn / r, 0.0])
        h1 = np.array([dn / r2, -de / r2, -1.0])
        w0 = info_scale / (towers[jt, 3] * towers[jt, 3])
        w1 = info_scale / (towers[jt, 4] * towers[jt, 4])
        for a in range(3):
            for b in range(3):
                s[a, b] += w0 * h0[a] * h0[b] + w1 * h1[a] * h1[b]
        count += 1
    return s, count


@njit(inline="always", **_JIT)
def _mm3(x, y, out):
    for r in range(3):
        for c in range(3):
            out[r, c] = x[r, 0] * y[0, c] + x[r, 1] * y[1, c] + x[r, 2] * y[2, c]


@njit(inline="always", **_JIT)
def _inv3_into(m, out):
    a, b, c = m[0, 0], m[0, 1], m[0, 2]
    d, e, f = m[1, 0], m[1, 1], m[1, 2]
    g, h, i = m[2, 0], m[2, 1], m[2, 2]
    co00 = e * i - f * h
    co01 = -(d * i - f * g)
    co02 = d * h - e * g
    inv_det = 1.0 / (a * co00 + b * co01 + c * co02)
    out[0, 0] = co00 * inv_det
    out[1, 0] = co01 * inv_det
    out[2, 0] = co02 * inv_det
    out[0, 1] = -(b * i - c * h) * inv_det
    out[1, 1] = (a * i - c * g) * inv_det
    out[2, 1] = -(a * h - b * g) * inv_det
    out[0, 2] = (b * f - c * e) * inv_det
    out[1, 2] = -(a * f - c * d) * inv_det
    out[2, 2] = (a * e - b * d) * inv_det


@njit(**_JIT)
def _leg_kernel(e0, n0, e1, n1, n_steps, dt, qv, qw, towers, cand, info_scale, wind_e=0.0, wind_n=0.0, q_wind=0.0):
    """Elements from a leg's start to its checkpoint rows.

    Returns (rows (K,) int, A (K,3,3), C (K,3,3), J (K,3,3)); row k means
    "after k steps" (1..n_steps), the last checkpoint is row n_steps.
    Each step is the predict element (F, Q, 0) then, if any tower is in
    range, the fix element (I, 0, S), composed into the running element
    without allocating (`compose` is the same algebra on arrays).  In a
    known wind (wind_e, wind_n [m/s], noise q_wind [m^2/s]) F and Q are taken
    at the air heading: the step's air displacement is the ground step minus
    ``w dt``, and ``q_wind dt`` adds to the position's Q.
    """
    de = (e1 - e0) / n_steps - wind_e * dt  # air displacement of one step (the ground step in calm air)
    dn = (n1 - n0) / n_steps - wind_n * dt
    ds = math.sqrt(de * de + dn * dn)
    c = de / ds if ds > 0.0 else 1.0
    s = dn / ds if ds > 0.0 else 0.0
    f02 = -ds * s
    f12 = ds * c
    q00 = qv * dt * c * c + q_wind * dt
    q01 = qv * dt * c * s
    q11 = qv * dt * s * s + q_wind * dt
    q22 = qw * dt
    a = np.eye(3)
    cc = np.zeros((3, 3))
    jj = np.zeros((3, 3))
    tmp = np.empty((3, 3))
    m = np.empty((3, 3))
    mi = np.empty((3, 3))
    sa = np.empty((3, 3))
    rows = np.empty(n_steps, dtype=np.int64)
    a_out = np.empty((n_steps, 3, 3))
    c_out = np.empty((n_steps, 3, 3))
    j_out = np.empty((n_steps, 3, 3))
    k_out = 0
    prev_fixed = -1  # run kind of the previous row: 1 fixes, 0 none
    run_len = 0
    for k in range(1, n_steps + 1):
        # predict: A <- F A, C <- F C F' + Q (F = I + f02 e0 e2' + f12 e1 e2')
        for col in range(3):
            a[0, col] += f02 * a[2, col]
            a[1, col] += f12 * a[2, col]
        p00, p01, p02 = cc[0, 0], cc[0, 1], cc[0, 2]
        p11, p12, p22 = cc[1, 1], cc[1, 2], cc[2, 2]
        n00 = p00 + 2.0 * f02 * p02 + f02 * f02 * p22 + q00
        n01 = p01 + f02 * p12 + f12 * p02 + f02 * f12 * p22 + q01
        n02 = p02 + f02 * p22
        n11 = p11 + 2.0 * f12 * p12 + f12 * f12 * p22 + q11
        n12 = p12 + f12 * p22
        n22 = p22 + q22
        cc[0, 0] = n00
        cc[0, 1] = n01
        cc[1, 0] = n01
        cc[0, 2] = n02
        cc[2, 0] = n02
        cc[1, 1] = n11
        cc[1, 2] = n12
        cc[2, 1] = n12
        cc[2, 2] = n22
        sinfo, count = fix_information(e0 + k * de, n0 + k * dn, towers, cand, info_scale)
        fixed = 1 if count > 0 else 0
        if count > 0:
            # fix: M = (I + C S)^-1; A <- M A; C <- M C; J <- J + A_old' S M A_old
            _mm3(cc, sinfo, tmp)
            for r in range(3):
                tmp[r, r] += 1.0
            _inv3_into(tmp, m)
            _mm3(m, a, mi)  # new A
            _mm3(sinfo, mi, sa)  # S M A_old
            for r in range(3):
                for col in range(3):
                    jj[r, col] += a[0, r] * sa[0, col] + a[1, r] * sa[1, col] + a[2, r] * sa[2, col]
            for r in range(3):
                for col in range(3):
                    a[r, col] = mi[r, col]
            _mm3(m, cc, tmp)
            for r in range(3):
                for col in range(3):
                    cc[r, col] = 0.5 * (tmp[r, col] + tmp[col, r])
            for r in range(3):
                for col in range(r + 1, 3):
                    avg = 0.5 * (jj[r, col] + jj[col, r])
                    jj[r, col] = avg
                    jj[col, r] = avg
        if prev_fixed >= 0 and fixed != prev_fixed:
            # row k - 1 ended a run: keep its slot as a checkpoint
            k_out += 1
            run_len = 0
        elif fixed == 1 and run_len > 0 and run_len % FIX_RUN_STRIDE == 0:
            k_out += 1  # inside a run with fixes: a checkpoint every FIX_RUN_STRIDE rows
        run_len += 1
        rows[k_out] = k
        a_out[k_out] = a
        c_out[k_out] = cc
        j_out[k_out] = jj
        prev_fixed = fixed
    k_out += 1
    return rows[:k_out].copy(), a_out[:k_out].copy(), c_out[:k_out].copy(), j_out[:k_out].copy()


@njit(**_JIT)
def push_through(p, a_cp, c_cp, j_cp, bound_m=np.inf):
    """Covariance after the leg and its max sigma over the checkpoints; p (3, 3).

    Stops early (returning the sigma that broke it) once a checkpoint's
    sigma exceeds `bound_m`; the covariance returned is then meaningless.
    """
    x = np.empty((3, 3))
    xi = np.empty((3, 3))
    m = np.empty((3, 3))
    max_sigma = 0.0
    n_cp = a_cp.shape[0]
    for k in range(n_cp):
        jk = j_cp[k]
        # X = I + J P, M = P X^-1
        _mm3(jk, p, x)
        for r in range(3):
            x[r, r] += 1.0
        _inv3_into(x, xi)
        _mm3(p, xi, m)
        ak = a_cp[k]
        ck = c_cp[k]
        if k < n_cp - 1:
            # position block only: A[:2] M A[:2]' + C[:2, :2]
            b00 = 0.0
            b01 = 0.0
            b10 = 0.0
            b11 = 0.0
            for r in range(3):
                for c in range(3):
                    mrc = m[r, c]
                    b00 += ak[0, r] * mrc * ak[0, c]
                    b01 += ak[0, r] * mrc * ak[1, c]
                    b10 += ak[1, r] * mrc * ak[0, c]
                    b11 += ak[1, r] * mrc * ak[1, c]
            p00 = b00 + ck[0, 0]
            p11 = b11 + ck[1, 1]
            p01 = 0.5 * (b01 + b10) + ck[0, 1]
            half_sum = 0.5 * (p00 + p11)
            half_diff = 0.5 * (p00 - p11)
            sig = math.sqrt(max(half_sum + math.sqrt(half_diff * half_diff + p01 * p01), 0.0))
        else:
            out = ak @ m @ ak.T + ck
            out = 0.5 * (out + out.T)
            sig = position_sigma(out)
        max_sigma = max(max_sigma, sig)
        if max_sigma > bound_m:
            return p, max_sigma
    return out, max_sigma


# ------------------------------------------------------------ Python layer


@dataclass(frozen=True, eq=False)
class Leg:
    """One flight leg's transfer: checkpoint rows (K,) and elements A, C, J (K, 3, 3).

    `end_en` is where the leg ends (the node, or the goal-ball point for legs into G);
    `steps` its step count, `time_s = steps * dt_s`.
    """

    steps: int
    time_s: float
    end_en: np.ndarray
    rows: np.ndarray
    a: np.ndarray
    c: np.ndarray
    j: np.ndarray

    def push(self, p: np.ndarray, bound_m: float = math.inf) -> tuple[np.ndarray, float]:
        """(covariance at the leg's end, max sigma over its checkpoints) from entry covariance p.

        With `bound_m`, stops at the first checkpoint above it (the covariance is then not the end's).
        """
        return push_through(p, self.a, self.c, self.j, bound_m)


@dataclass(eq=False)
class Roadmap:
    """Nodes and candidate legs of the belief roadmap (see the module doc).

    nodes_en (N, 2) [m]; node_tower (N,) tower index or -1; neighbours[i]:
    candidate successors of node i (int array), neighbour_time_s[i] their
    legs' times (known from the geometry alone).  Leg transfers are computed
    on first use and cached in `leg_cache` (`leg`), so a search pays only for
    legs it flies.  A transfer depends on the two nodes only, not on the
    bound: roadmaps of the same params' towers may share one cache.
    """

    params: ModelParams
    nodes_en: np.ndarray
    node_tower: np.ndarray
    neighbours: Sequence  # neighbours[i]: (n_i,) int node indices
    min_leg_m: float
    max_gap_m: float
    neighbour_time_s: Sequence  # neighbour_time_s[i][q]: time of the leg i -> neighbours[i][q] [s]
    leg_cache: dict = field(default_factory=dict)  # (i, j) -> Leg
    index: TowerIndex | None = None  # tower_index(params.towers), for the legs' nearby towers

    @property
    def n_nodes(self) -> int:
        return int(self.nodes_en.shape[0])

    def leg(self, i: int, j: int) -> Leg:
        key = (i, j)
        got = self.leg_cache.get(key)
        if got is None:
            got = leg_transfer(self.params, self.nodes_en[i], self.nodes_en[j], to_goal=(j == G_NODE),
                               index=self.index)
            self.leg_cache[key] = got
        return got

    @property
    def legs_computed(self) -> int:
        return len(self.leg_cache)


def initial_covariance(params: ModelParams) -> np.ndarray:
    """P at row 0: P0, then the fixes available at S (information form)."""
    p0 = cov_from_sym(np.array(initial_sym(params.initial_sigma_m, params.initial_heading_sigma_rad)))
    cand = np.arange(params.n_towers, dtype=np.int64)
    sinfo, count = fix_information(float(params.start[0]), float(params.start[1]), params.towers, cand, 1.0)
    if count:
        p0 = np.linalg.inv(np.linalg.inv(p0) + sinfo)
        p0 = 0.5 * (p0 + p0.T)
    return p0


def leg_steps(params: ModelParams, length_m, direction_en=None):
    """Steps of a leg of `length_m` (already cut at the goal ball for legs into G): ceil(L / (g dt)), >= 1.

    g: the ground speed along the leg, `mavplan.scenario.wind.ground_speed_mps` of
    `direction_en` (..., 2) in the params' wind (v in calm air or without a direction).
    """
    speed = params.speed_mps
    if params.has_wind and direction_en is not None:
        d = np.asarray(direction_en, dtype=float)
        speed = ground_speed_mps(params.speed_mps, params.wind_e_mps, params.wind_n_mps, d[..., 0], d[..., 1])
    step_m = speed * params.dt_s
    return np.maximum(1, np.ceil(np.asarray(length_m) / step_m - 1e-9)).astype(np.int64)[()]


def leg_transfer(params: ModelParams, start_en, end_en, *, to_goal: bool = False,
                 index: TowerIndex | None = None) -> Leg:
    """The transfer of the straight leg start_en -> end_en (each (2,) [m]).

    `index`: `tower_index(params.towers)`, to find the towers near the leg fast (a roadmap keeps one).
    """
    p0 = np.asarray(start_en, dtype=float)
    p1 = np.asarray(end_en, dtype=float)
    if p0.shape != (2,) or p1.shape != (2,):
        raise ValueError("leg ends must have shape (2,)")
    d = p1 - p0
    length = float(np.hypot(d[0], d[1]))
    if to_goal:
        cut = max(0.0, length - params.goal_radius_m)
        p1 = p0 + (d / length) * cut if length > 0.0 else p0
        length = cut
    n_steps = leg_steps(params, length, d)
    if n_steps > MAX_LEG_STEPS:
        raise ValueError(f"leg of {length:.0f} m needs {n_steps} steps, more than {MAX_LEG_STEPS}")
    cand = _towers_near_segment(params.towers, p0, p1, index)
    info_scale = 1.0 / params.fix_interval_steps
    rows, a, c, j = _leg_kernel(
        float(p0[0]), float(p0[1]), float(p1[0]), float(p1[1]), np.int64(n_steps), params.dt_s,
        params.speed_psd_m2_per_s, params.gyro_psd_rad2_per_s, params.towers, cand, info_scale,
        params.wind_e_mps, params.wind_n_mps, params.wind_psd_m2_per_s,
    )
    return Leg(n_steps, n_steps * params.dt_s, p1, rows, a, c, j)


@dataclass(frozen=True, eq=False)
class TowerIndex:
    """A k-d tree over the tower centres and the largest range [m]: which towers a segment can meet.

    None of it for few towers (`tower_index`): testing them all is then as fast.
    """

    tree: object
    r_max_m: float


def tower_index(towers: np.ndarray) -> TowerIndex | None:
    """The index of `towers` (T, >=3), or None when there are at most `KDTREE_MIN_TOWERS`."""
    if towers.shape[0] <= KDTREE_MIN_TOWERS:
        return None
    from scipy.spatial import cKDTree

    return TowerIndex(cKDTree(towers[:, :2]), float(towers[:, 2].max()))


def _towers_near_segment(towers: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                         index: TowerIndex | None = None) -> np.ndarray:
    """Indices (ascending) of towers whose coverage disc meets the segment p0 -> p1.

    With an `index` (`tower_index` of the same towers), only those its tree finds within
    ``L/2 + r_max`` of the midpoint are tested (the same exact test, so the same answer as
    testing them all).
    """
    if towers.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    idx = None
    if index is not None:
        mid = 0.5 * (p0 + p1)
        reach = 0.5 * float(np.hypot(*(p1 - p0))) + index.r_max_m
        found = index.tree.query_ball_point(mid, reach * (1.0 + 1e-9) + 1e-6, return_sorted=True)  # type: ignore[attr-defined]
        idx = np.asarray(found, dtype=np.int64)
        sub = towers[idx]
    else:
        sub = towers
    d = p1 - p0
    l2 = float(d @ d)
    rel = sub[:, :2] - p0
    t = np.clip(rel @ d / l2, 0.0, 1.0) if l2 > 0.0 else np.zeros(sub.shape[0])
    closest = p0 + t[:, None] * d
    dist = np.hypot(*(sub[:, :2] - closest).T)
    hit = np.flatnonzero(dist <= sub[:, 2] + 1e-6).astype(np.int64)
    return hit if idx is None else idx[hit]


KDTREE_MIN_TOWERS = 256


def disc_geometry(params: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """Centres (T+2, 2) and radii (T+2,) of the discs S (0, radius 0), G (1, the goal ball), towers (2..)."""
    t = params.towers
    return np.vstack([params.start[:2], params.goal, t[:, :2]]), np.concatenate([[0.0, params.goal_radius_m], t[:, 2]])


@dataclass(frozen=True, eq=False)
class NearDiscs:
    """Sparse disc adjacency: for disc i (0 S, 1 G, 2 + tower), ``indices[indptr[i]:indptr[i+1]]``
    are the discs j != i with coverage gap <= the threshold (ascending), `gaps` their gaps [m]."""

    indptr: np.ndarray
    indices: np.ndarray
    gaps: np.ndarray

    def of(self, i: int) -> np.ndarray:
        return self.indices[self.indptr[i]:self.indptr[i + 1]]

    def gaps_of(self, i: int) -> np.ndarray:
        return self.gaps[self.indptr[i]:self.indptr[i + 1]]

    @property
    def n_discs(self) -> int:
        return int(self.indptr.shape[0] - 1)


class LazyNearDiscs:
    """The same adjacency as `near_discs(params, max_gap_m)` (no neighbour cap), computed one disc
    at a time from a k-d tree and never stored: memory grows with the towers, not with the pairs
    (a corridor of 10 000 overlapping discs has tens of millions).  `of(i)` and `gaps_of(i)`
    answer for one disc; the last answer is kept, so asking both for one disc costs one query.
    `start_gap_m` (<= max_gap_m): a smaller threshold for the pairs with S (the lower bound's first
    hop, `bounds.start_gap_m`); default the same.
    """

    def __init__(self, params: ModelParams, max_gap_m: float, *, start_gap_m: float | None = None):
        from scipy.spatial import cKDTree

        self.max_gap_m = float(max_gap_m)
        self.start_gap_m = self.max_gap_m if start_gap_m is None else min(float(start_gap_m), self.max_gap_m)
        self._centres, self._radii = disc_geometry(params)
        self._n_t = params.n_towers
        self._tree = cKDTree(self._centres[2:]) if self._n_t else None
        self._r_max = float(self._radii[2:].max()) if self._n_t else 0.0
        self._last = (-1, np.zeros(0, dtype=np.int64), np.zeros(0))

    @property
    def n_discs(self) -> int:
        return self._n_t + 2

    def _query(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        if self._last[0] == i:
            return self._last[1], self._last[2]
        c, r = self._centres, self._radii
        if self._tree is None:
            towers = np.zeros(0, dtype=np.int64)
        elif not math.isfinite(self.max_gap_m):
            towers = np.arange(2, self.n_discs, dtype=np.int64)
        else:
            reach = (self.max_gap_m + r[i] + self._r_max) * (1.0 + 1e-12) + 1e-6
            found = self._tree.query_ball_point(c[i], reach, return_sorted=True)
            towers = np.asarray(found, dtype=np.int64) + 2
        js = np.concatenate([np.array([0, 1], dtype=np.int64), towers])
        js = js[js != i]
        g = _gaps_to(c, r, i, js)
        keep = g <= np.where((js == 0) | (i == 0), self.start_gap_m, self.max_gap_m)
        self._last = (i, js[keep], g[keep])
        return self._last[1], self._last[2]

    def of(self, i: int) -> np.ndarray:
        return self._query(i)[0]

    def gaps_of(self, i: int) -> np.ndarray:
        return self._query(i)[1]


def _gaps_to(centres: np.ndarray, radii: np.ndarray, i: int, js: np.ndarray) -> np.ndarray:
    """Gaps [m] from disc i to discs js: centre distance minus both radii (the dense reference in
    tests/test_roadmap_sparse.py computes the same, bit for bit)."""
    d = np.hypot(centres[i, 0] - centres[js, 0], centres[i, 1] - centres[js, 1])
    return d - radii[i] - radii[js]


def near_discs(params: ModelParams, max_gap_m: float, max_neighbour_discs: int | None = None) -> NearDiscs:
    """The disc pairs whose coverage gap is at most `max_gap_m`, without a (T+2)^2 matrix.

    With `max_neighbour_discs` = k, a pair of tower discs is kept only when one of them is
    among the other's k nearest *overlapping* tower discs by gap (gap <= 0, itself included), or
    among its k nearest tower discs *across a gap* (0 < gap <= max_gap_m), ties by index, as
    `build_roadmap` documents; pairs with S or G are always kept.  (One cap over both kinds
    cut every hop between towns of more than k overlapping sites: at 10 000 towers the
    roadmap had no route S -> G at all.)  Tower pairs come from a k-d tree over the centres:
    disc j can be within `max_gap_m` of disc i only when ``|T_i - T_j| <= max_gap_m + r_i + r_max``.
    """
    from scipy.spatial import cKDTree

    centres, radii = disc_geometry(params)
    n_t = params.n_towers
    n = n_t + 2
    rows: list[list[np.ndarray]] = [[] for _ in range(n)]
    towers = np.arange(2, n, dtype=np.int64)
    # S and G against everything
    for i in (0, 1):
        others = np.concatenate([[1 - i], towers]).astype(np.int64)
        g = _gaps_to(centres, radii, i, others)
        keep = g <= max_gap_m
        rows[i].append(others[keep])
        for j in others[keep]:
            rows[int(j)].append(np.array([i], dtype=np.int64))
    if n_t:
        tree = cKDTree(centres[2:])
        r_max = float(radii[2:].max())
        reach = max_gap_m + radii[2:] + r_max
        k = max_neighbour_discs
        reach = reach * (1.0 + 1e-12) + 1e-6
        finite = np.isfinite(reach)
        cand: list | np.ndarray
        if np.all(finite):
            cand = tree.query_ball_point(centres[2:], reach, return_sorted=True)
        else:
            everyone = np.arange(n_t)
            cand = [everyone if not finite[a] else tree.query_ball_point(centres[2 + a], reach[a], return_sorted=True)
                    for a in range(n_t)]
        kept: list[np.ndarray] = []
        for a in range(n_t):
            js = np.asarray(cand[a], dtype=np.int64) + 2
            g = _gaps_to(centres, radii, a + 2, js)
            ok = g <= max_gap_m
            js, g = js[ok], g[ok]
            if k is not None:
                over = g <= 0.0
                # by gap, ties by index (argsort "stable" on rows), k of each kind
                js = np.concatenate([js[part][np.lexsort((js[part], g[part]))[:k]] for part in (over, ~over)])
            kept.append(js)
        if k is None:
            for a in range(n_t):
                js = kept[a]
                rows[a + 2].append(js[js != a + 2])
        else:
            # i ~ j when j is in K_i or i in K_j
            for a in range(n_t):
                js = kept[a]
                js = js[js != a + 2]
                rows[a + 2].append(js)
                for j in js:
                    rows[int(j)].append(np.array([a + 2], dtype=np.int64))
    indptr = np.zeros(n + 1, dtype=np.int64)
    parts = []
    for i in range(n):
        js = np.unique(np.concatenate(rows[i])) if rows[i] else np.zeros(0, dtype=np.int64)
        js = js[js != i]
        parts.append(js)
        indptr[i + 1] = indptr[i] + js.shape[0]
    indices = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    gaps = np.concatenate([_gaps_to(centres, radii, i, parts[i]) for i in range(n)]) if n else np.zeros(0)
    return NearDiscs(indptr, indices.astype(np.int64), gaps)


def build_roadmap(
    params: ModelParams,
    *,
    max_gap_m: float,
    ring_points: int = 8,
    ring_fraction: float = 0.9,
    min_leg_m: float | None = None,
    min_turn_radius_m: float | None = None,
    centres: bool = True,
    max_neighbour_discs: int | None = None,
    leg_cache: dict | None = None,
) -> Roadmap:
    """The roadmap of `params` (see the module doc); `max_gap_m` limits legs between discs.

    Sparse: the candidate legs come from `near_discs` (a k-d tree over the towers), so memory
    and time grow with the legs, not with the square of the nodes (10 000 towers plan).
    `leg_cache`: the dict to cache leg transfers in (default: a new one); pass the
    cache of a roadmap built from the same towers and node options to reuse its legs.
    """
    if ring_points < 0 or not 0.0 < ring_fraction <= 1.0:
        raise ValueError("ring_points must be >= 0 and ring_fraction in (0, 1]")
    r_min = min_turn_radius_m if min_turn_radius_m is not None else params.speed_mps / params.max_turn_rate_rad_s
    min_leg = 2.0 * r_min if min_leg_m is None else float(min_leg_m)
    towers = params.towers
    n_t = towers.shape[0]
    per = (1 if centres else 0) + ring_points
    if 2 + n_t * per > MAX_NODES:
        raise ValueError(f"roadmap would have {2 + n_t * per} nodes, more than {MAX_NODES}")
    angles = 2.0 * np.pi * np.arange(ring_points) / max(ring_points, 1)
    # e + ring_fraction * r * cos(ang), in the same float operations as one point at a time
    cos_a = np.array([math.cos(x) for x in angles])
    sin_a = np.array([math.sin(x) for x in angles])
    ring_e = towers[:, 0:1] + (ring_fraction * towers[:, 2:3]) * cos_a[None, :]
    ring_n = towers[:, 1:2] + (ring_fraction * towers[:, 2:3]) * sin_a[None, :]
    if centres:
        ring_e = np.hstack([towers[:, 0:1], ring_e])
        ring_n = np.hstack([towers[:, 1:2], ring_n])
    tower_pts = np.stack([ring_e.ravel(), ring_n.ravel()], axis=-1)
    nodes = np.vstack([params.start[:2], params.goal, tower_pts]).astype(float)
    node_tower = np.concatenate([[-1, -1], np.repeat(np.arange(n_t, dtype=np.int64), per)]).astype(np.int64)
    near = near_discs(params, max_gap_m, max_neighbour_discs)
    n_nodes = nodes.shape[0]
    neighbours: list = [None] * n_nodes
    times: list = [None] * n_nodes
    goal = nodes[G_NODE]
    step_dt = params.dt_s

    def legs_from(a_nodes: np.ndarray, discs: np.ndarray, to_goal: bool):
        """Neighbours and leg times of the nodes `a_nodes` (one disc) toward the nodes of `discs`."""
        tw = discs[discs >= 2] - 2  # ascending tower indices
        cand = (2 + tw[:, None] * per + np.arange(per)[None, :]).ravel() if per else np.zeros(0, dtype=np.int64)
        pa = nodes[a_nodes]
        pc = nodes[cand]
        dist = np.hypot(pa[:, None, 0] - pc[None, :, 0], pa[:, None, 1] - pc[None, :, 1])
        ok = (dist >= min_leg) & (cand[None, :] != a_nodes[:, None])
        dg = np.hypot(pa[:, 0] - goal[0], pa[:, 1] - goal[1])
        # leg_steps is elementwise: the same times as leg by leg
        t_all = (leg_steps(params, dist, pc[None, :, :] - pa[:, None, :]) * step_dt if dist.size
                 else np.zeros(dist.shape))
        t_goal = leg_steps(params, np.maximum(0.0, dg - params.goal_radius_m), goal[None, :] - pa) * step_dt
        for q, a in enumerate(a_nodes):
            sel = ok[q]
            nb = cand[sel]
            tt = t_all[q, sel]
            if to_goal and (a == S_NODE or dg[q] > 0.0):
                nb = np.concatenate([[G_NODE], nb])
                tt = np.concatenate([[t_goal[q]], tt])
            neighbours[a] = nb.astype(np.int64)
            times[a] = tt

    s_discs = near.of(0)
    legs_from(np.array([S_NODE]), s_discs, True)  # S -> G is always a candidate
    neighbours[G_NODE] = np.zeros(0, dtype=np.int64)  # the goal ends the route
    times[G_NODE] = np.zeros(0)

    def fill(node: int) -> None:
        """The legs of every node of `node`'s tower (a search asks for few of the towers)."""
        t = int(node_tower[node])
        d = t + 2
        discs = np.concatenate([[d], near.of(d)])
        discs.sort()
        g_near = bool(np.any(near.of(d) == 1))
        legs_from(np.arange(2 + t * per, 2 + (t + 1) * per, dtype=np.int64), discs, g_near)

    return Roadmap(params, nodes, node_tower, _RowsOnDemand(neighbours, fill), min_leg, float(max_gap_m),
                   _RowsOnDemand(times, fill), {} if leg_cache is None else leg_cache, tower_index(towers))


class _RowsOnDemand(Sequence):
    """Per-node rows (a roadmap's neighbours or leg times), each computed on first access by
    `fill(node)`, which fills the rows of that node's whole tower: building a 10 000-tower roadmap
    costs what its search visits, not the map."""

    def __init__(self, rows: list, fill: Callable[[int], None]):
        self._rows = rows
        self._fill = fill

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, i):
        row = self._rows[i]
        if row is None:
            self._fill(int(i))
            row = self._rows[i]
        return row

