"""Belief roadmap over the towers' coverage: nodes, straight flight legs, covariance transfers.

Nodes.  Index 0 is the start S, index 1 the goal G; then, for every tower,
its centre and `ring_points` points on a circle of `ring_fraction` x range
about it (inside coverage, where fixes are taken).  `node_tower` names the
tower a node belongs to (-1 for S and G).

Edges (flight legs).  A leg is the straight segment between two nodes,
flown at cruise speed: ``n = ceil(L / (v dt))`` steps of ``ds = L / n``
(so ``ds <= v dt`` and the leg's time ``n dt`` is never shorter than
``L / v``).  Legs into G stop at the goal ball (``L - goal_radius_m``),
as arrival does in the model.  Candidate legs join nodes of the same tower,
nodes of towers whose coverage gap (``|T_i - T_j| - r_i - r_j``) is at most
`max_gap_m` (optionally only the `max_neighbour_discs` nearest of them),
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
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..model import ModelParams
from ..model.estimation import MIN_FIX_DISTANCE_M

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
def _leg_kernel(e0, n0, e1, n1, n_steps, dt, qv, qw, towers, cand, info_scale):
    """Elements from a leg's start to its checkpoint rows.

    Returns (rows (K,) int, A (K,3,3), C (K,3,3), J (K,3,3)); row k means
    "after k steps" (1..n_steps), the last checkpoint is row n_steps.
    Each step is the predict element (F, Q, 0) then, if any tower is in
    range, the fix element (I, 0, S), composed into the running element
    without allocating (`compose` is the same algebra on arrays).
    """
    de = (e1 - e0) / n_steps
    dn = (n1 - n0) / n_steps
    ds = math.sqrt(de * de + dn * dn)
    c = de / ds if ds > 0.0 else 1.0
    s = dn / ds if ds > 0.0 else 0.0
    f02 = -ds * s
    f12 = ds * c
    q00 = qv * dt * c * c
    q01 = qv * dt * c * s
    q11 = qv * dt * s * s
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
    neighbours: list
    min_leg_m: float
    max_gap_m: float
    neighbour_time_s: list  # neighbour_time_s[i][q]: time of the leg i -> neighbours[i][q] [s]
    leg_cache: dict = field(default_factory=dict)  # (i, j) -> Leg

    @property
    def n_nodes(self) -> int:
        return int(self.nodes_en.shape[0])

    def leg(self, i: int, j: int) -> Leg:
        key = (i, j)
        got = self.leg_cache.get(key)
        if got is None:
            got = leg_transfer(self.params, self.nodes_en[i], self.nodes_en[j], to_goal=(j == G_NODE))
            self.leg_cache[key] = got
        return got

    @property
    def legs_computed(self) -> int:
        return len(self.leg_cache)


def initial_covariance(params: ModelParams) -> np.ndarray:
    """P at row 0: P0, then the fixes available at S (information form)."""
    s0 = params.initial_sigma_m
    p0 = np.diag([s0 * s0, s0 * s0, params.initial_heading_sigma_rad ** 2])
    cand = np.arange(params.n_towers, dtype=np.int64)
    sinfo, count = fix_information(float(params.start[0]), float(params.start[1]), params.towers, cand, 1.0)
    if count:
        p0 = np.linalg.inv(np.linalg.inv(p0) + sinfo)
        p0 = 0.5 * (p0 + p0.T)
    return p0


def leg_steps(params: ModelParams, length_m):
    """Steps of a leg of `length_m` (already cut at the goal ball for legs into G): ceil(L / (v dt)), >= 1."""
    step_m = params.speed_mps * params.dt_s
    return np.maximum(1, np.ceil(np.asarray(length_m) / step_m - 1e-9)).astype(np.int64)[()]


def leg_transfer(params: ModelParams, start_en, end_en, *, to_goal: bool = False) -> Leg:
    """The transfer of the straight leg start_en -> end_en (each (2,) [m])."""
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
    n_steps = leg_steps(params, length)
    if n_steps > MAX_LEG_STEPS:
        raise ValueError(f"leg of {length:.0f} m needs {n_steps} steps, more than {MAX_LEG_STEPS}")
    cand = _towers_near_segment(params.towers, p0, p1)
    info_scale = 1.0 / params.fix_interval_steps
    rows, a, c, j = _leg_kernel(
        float(p0[0]), float(p0[1]), float(p1[0]), float(p1[1]), np.int64(n_steps), params.dt_s,
        params.speed_psd_m2_per_s, params.gyro_psd_rad2_per_s, params.towers, cand, info_scale,
    )
    return Leg(n_steps, n_steps * params.dt_s, p1, rows, a, c, j)


def _towers_near_segment(towers: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Indices of towers whose coverage disc meets the segment p0 -> p1."""
    if towers.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    d = p1 - p0
    l2 = float(d @ d)
    rel = towers[:, :2] - p0
    t = np.clip(rel @ d / l2, 0.0, 1.0) if l2 > 0.0 else np.zeros(towers.shape[0])
    closest = p0 + t[:, None] * d
    dist = np.hypot(*(towers[:, :2] - closest).T)
    return np.flatnonzero(dist <= towers[:, 2] + 1e-6).astype(np.int64)


def coverage_gaps(params: ModelParams) -> np.ndarray:
    """(T+2, T+2) coverage gaps [m] between S (0), G (1, the goal ball) and the tower discs (2..)."""
    t = params.towers
    centres = np.vstack([params.start[:2], params.goal, t[:, :2]])
    radii = np.concatenate([[0.0, params.goal_radius_m], t[:, 2]])
    d = np.hypot(centres[:, None, 0] - centres[None, :, 0], centres[:, None, 1] - centres[None, :, 1])
    return d - radii[:, None] - radii[None, :]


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
    pts = [params.start[:2].copy(), params.goal.copy()]
    owner = [-1, -1]
    angles = 2.0 * np.pi * np.arange(ring_points) / max(ring_points, 1)
    for jt in range(n_t):
        e, n, r = towers[jt, 0], towers[jt, 1], towers[jt, 2]
        if centres:
            pts.append(np.array([e, n]))
            owner.append(jt)
        for ang in angles:
            pts.append(np.array([e + ring_fraction * r * math.cos(ang), n + ring_fraction * r * math.sin(ang)]))
            owner.append(jt)
    nodes = np.array(pts, dtype=float)
    node_tower = np.array(owner, dtype=np.int64)
    gaps = coverage_gaps(params)  # disc indices: 0 S, 1 G, 2 + tower
    disc = np.where(node_tower >= 0, node_tower + 2, np.arange(nodes.shape[0]).clip(max=1))
    disc[0], disc[1] = 0, 1
    near = gaps <= max_gap_m
    if max_neighbour_discs is not None and near.shape[0] > 2:
        # keep, for each disc, only its nearest `max_neighbour_discs` tower discs (and S, G if near)
        order = np.argsort(np.where(near, gaps, np.inf)[:, 2:], axis=1, kind="stable")[:, :max_neighbour_discs] + 2
        keep = np.zeros_like(near)
        np.put_along_axis(keep, order, True, axis=1)
        keep[:, :2] = True
        keep[:2, :] = True
        near &= keep | keep.T
    np.fill_diagonal(near, True)
    dist = np.hypot(nodes[:, None, 0] - nodes[None, :, 0], nodes[:, None, 1] - nodes[None, :, 1])
    allowed = near[disc[:, None], disc[None, :]] & (dist >= min_leg)
    allowed[:, S_NODE] = False  # never fly back to the start
    allowed[G_NODE, :] = False  # the goal ends the route
    allowed[:, G_NODE] = near[disc, 1] & (dist[:, G_NODE] > 0.0)  # the last leg may be short
    allowed[S_NODE, G_NODE] = True  # the straight line is always a candidate
    np.fill_diagonal(allowed, False)
    neighbours = [np.flatnonzero(allowed[i]).astype(np.int64) for i in range(nodes.shape[0])]
    lengths = dist.copy()
    lengths[:, G_NODE] = np.maximum(0.0, dist[:, G_NODE] - params.goal_radius_m)
    times = [leg_steps(params, lengths[i, nb]) * params.dt_s for i, nb in enumerate(neighbours)]
    return Roadmap(params, nodes, node_tower, neighbours, min_leg, float(max_gap_m), times,
                   {} if leg_cache is None else leg_cache)
