"""The augmented EKF of docs/model.md ("Airframe error sources: the augmented EKF"): generic small-matrix kernels.

State ``x = [e, n, psi, (b_e, b_n), (k), (beta), (u_e, u_n)]``: position [m],
heading [rad], then only the airframe error states whose sigma is nonzero
(`AugmentedLayout`): the wind-estimate error ``b`` [m/s] (true wind less the
believed one), the airspeed scale ``k`` [-] (true airspeed = (1 + k) x
believed) and the heading bias ``beta`` [rad] (true air heading = psi +
beta, psi counter-clockwise); with the autopilot's own gain, its own velocity
error ``u`` [m/s] (docs/model.md "The autopilot's own velocity": d(e, n)/du =
dt I, K's rows the belief's velocity gain, relaxing in a gap).  The true velocity is
``(1 + k) v [cos(psi + beta), sin(psi + beta)] + w + b``; linearised about
``k = beta = 0``, ``b = 0`` and discretised with the model's Euler step::

    F = I + dt * (rows e, n):  d(e)/d(psi, b_e, k, beta) = (-v s, 1, v c, -v s)
                               d(n)/d(psi, b_n, k, beta) = ( v c, 1, v s,  v c)
    Q = the 3-state Q (speed, gyro, known-wind noise)  +  q_b dt on b_e, b_n
    H = the 3-state H, and -1 in the beta column of the bearing row

(the relative bearing is measured from the airframe's true nose, psi + beta).

The predict cycle is ``P <- F P F^T + Q``; a fix is the Joseph update
``P <- (I - K H) P (I - K H)^T + K R K^T``, valid for any gain K, so that
*consider* states (``estimated[i] == 0``: K's row i is zeroed, the state is
never corrected, its covariance stays honest) use the same code as
estimated ones.  The model's b, k and beta are all consider states
(`AugmentedLayout.of` says why).  The kernels work on (n, n) arrays in place with
preallocated work arrays (`Workspace`): nothing is allocated per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .estimation import fix_in_range, gps_input_accuracy2, heading_terms, initial_sym
from .params import ModelParams

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)

X_E, X_N, X_PSI = 0, 1, 2
N_FIX_ROWS = 2  # a tower fix: range and bearing
N_MOVING_ROWS = 2  # F is the identity but for its first two rows (e, n): `predict_cov_lead`'s lead


@dataclass(frozen=True)
class AugmentedLayout:
    """Which states the augmented EKF carries and where: an index, or -1 when the state is left out.

    n_state         number of states (3 = the 3-state model)
    i_wind          index of b_e (b_n follows), or -1
    i_scale         index of k, or -1
    i_bias          index of beta, or -1
    estimated       (n_state,) int8: 1 = updated by fixes, 0 = a consider state (never updated)
    i_vel           index of u_e (u_n follows), the autopilot's own velocity error, or -1
    """

    n_state: int
    i_wind: int
    i_scale: int
    i_bias: int
    estimated: np.ndarray
    i_vel: int = -1

    @classmethod
    def of(cls, params: ModelParams) -> AugmentedLayout:
        """The layout of `params`: b when its sigma or random walk is nonzero, k and beta when theirs are.

        All three are *consider* states, never corrected by fixes: k and beta are the airframe's
        own constant errors, which fixes do not teach the autopilot (docs/calibrate.md),
        and `mavplan calibrate`'s wind error is the one left *when dead reckoning starts*, after
        the autopilot's own fixes: the model's fixes must not shrink it again.  u, the autopilot's own
        velocity error, is there when it weighs fixes by its own belief (`ModelParams.has_autopilot_gain`):
        its rows of K are the belief's velocity gain, never the optimal one (docs/model.md "The autopilot's
        own velocity")."""
        n = 3
        i_wind = i_scale = i_bias = i_vel = -1
        if params.wind_error_sigma_mps > 0.0 or params.wind_error_psd_m2_per_s3 > 0.0:
            i_wind, n = n, n + 2
        if params.airspeed_scale_sigma > 0.0:
            i_scale, n = n, n + 1
        if params.heading_bias_sigma_rad > 0.0:
            i_bias, n = n, n + 1
        if params.has_autopilot_gain:
            i_vel, n = n, n + 2
        estimated = np.zeros(n, dtype=np.int8)
        estimated[:3] = 1
        estimated.setflags(write=False)
        return cls(n, i_wind, i_scale, i_bias, estimated, i_vel)


@dataclass(frozen=True, eq=False)
class Workspace:
    """Preallocated scratch for `predict_cov` and `joseph_update` on an n-state P with m-row fixes.

    fp (n, n): F P;  col (n, 2): `predict_cov_lead`'s columns;  g (n, m): P H^T;  k (n, m): the gain;
    w (n, m): (P - K G^T) H^T;  s (m, m): S
    """

    fp: np.ndarray
    col: np.ndarray
    g: np.ndarray
    k: np.ndarray
    w: np.ndarray
    s: np.ndarray

    @classmethod
    def of(cls, n_state: int, n_rows: int = N_FIX_ROWS) -> Workspace:
        return cls(np.zeros((n_state, n_state)), np.zeros((n_state, N_MOVING_ROWS)), np.zeros((n_state, n_rows)),
                   np.zeros((n_state, n_rows)), np.zeros((n_state, n_rows)), np.zeros((n_rows, n_rows)))


# ------------------------------------------------------------ model matrices


@njit(**_JIT)
def initial_covariance(P, sigma0_m, heading_sigma0_rad, wind_error_sigma_mps, scale_sigma, bias_sigma_rad,
                       i_wind, i_scale, i_bias):
    """P0 in place: diag(s0^2, s0^2, sh^2, [sigma_b^2, sigma_b^2], [sigma_k^2], [sigma_beta^2]); the first
    three are the 3-state model's P0 (`mavplan.model.estimation.initial_sym`); a (3, 3) P with the indices
    -1 is that P0 alone."""
    P[:, :] = 0.0
    p00, p01, p02, p11, p12, p22 = initial_sym(sigma0_m, heading_sigma0_rad)
    P[X_E, X_E] = p00
    P[X_E, X_N] = P[X_N, X_E] = p01
    P[X_E, X_PSI] = P[X_PSI, X_E] = p02
    P[X_N, X_N] = p11
    P[X_N, X_PSI] = P[X_PSI, X_N] = p12
    P[X_PSI, X_PSI] = p22
    if i_wind >= 0:
        P[i_wind, i_wind] = wind_error_sigma_mps * wind_error_sigma_mps
        P[i_wind + 1, i_wind + 1] = wind_error_sigma_mps * wind_error_sigma_mps
    if i_scale >= 0:
        P[i_scale, i_scale] = scale_sigma * scale_sigma
    if i_bias >= 0:
        P[i_bias, i_bias] = bias_sigma_rad * bias_sigma_rad


@njit(inline="always", **_JIT)
def _heading_columns(F, a, b, i_scale, i_bias):
    """F's entries that change with the heading, from ``a = -v dt sin(psi)``, ``b = v dt cos(psi)``
    (`mavplan.model.estimation.heading_terms`): d(e, n)/d(psi), d(e, n)/dk, d(e, n)/d(beta)."""
    F[X_E, X_PSI] = a
    F[X_N, X_PSI] = b
    if i_scale >= 0:
        F[X_E, i_scale] = b
        F[X_N, i_scale] = -a
    if i_bias >= 0:
        F[X_E, i_bias] = a
        F[X_N, i_bias] = b


@njit(inline="always", **_JIT)
def _position_noise(Q, q00, q01, q11, q_wind_dt):
    """Q's position block: the speed noise's (`mavplan.model.estimation.heading_terms`) plus the known
    wind's ``q_wind dt`` on each axis."""
    Q[X_E, X_E] = q00 + q_wind_dt
    Q[X_E, X_N] = q01
    Q[X_N, X_E] = q01
    Q[X_N, X_N] = q11 + q_wind_dt


@njit(**_JIT)
def process_jacobian(F, c, s, v, dt, i_wind, i_scale, i_bias, i_vel):
    """F (n, n) in place at heading cos/sin (c, s), airspeed v [m/s], step dt [s]; the autopilot's velocity
    error u moves the position as b does (its relaxation in a gap is `relax_autopilot_velocity`)."""
    F[:, :] = 0.0
    for i in range(F.shape[0]):
        F[i, i] = 1.0
    if i_wind >= 0:
        F[X_E, i_wind] = dt
        F[X_N, i_wind + 1] = dt
    if i_vel >= 0:
        F[X_E, i_vel] = dt
        F[X_N, i_vel + 1] = dt
    a, b, _, _, _ = heading_terms(c, s, v, dt, 0.0)
    _heading_columns(F, a, b, i_scale, i_bias)


@njit(**_JIT)
def process_noise(Q, c, s, dt, qv, qw, q_wind, q_b, i_wind):
    """Q (n, n) in place: G diag(q_v, q_w) G^T dt + q_wind dt on the position + q_b dt on b_e, b_n."""
    Q[:, :] = 0.0
    _, _, q00, q01, q11 = heading_terms(c, s, 0.0, dt, qv)
    _position_noise(Q, q00, q01, q11, q_wind * dt)
    Q[X_PSI, X_PSI] = qw * dt
    if i_wind >= 0:
        Q[i_wind, i_wind] = q_b * dt
        Q[i_wind + 1, i_wind + 1] = q_b * dt


@njit(inline="always", **_JIT)
def process_model(F, Q, c, s, v, dt, qv, qw, q_wind, q_b, i_wind, i_scale, i_bias, i_vel):
    """F and Q (n, n) in place at heading cos/sin (c, s): `process_jacobian` and `process_noise`."""
    process_jacobian(F, c, s, v, dt, i_wind, i_scale, i_bias, i_vel)
    process_noise(Q, c, s, dt, qv, qw, q_wind, q_b, i_wind)


@njit(inline="always", **_JIT)
def process_heading_terms(F, Q, c, s, v, dt, qv, q_wind, i_scale, i_bias):
    """Rewrite only the entries of F and Q that change with the heading (cos/sin (c, s)), in place:
    F and Q must hold `process_model` of the same layout, v, dt and noise (the rollout builds them once
    per vehicle, then calls this every step)."""
    a, b, q00, q01, q11 = heading_terms(c, s, v, dt, qv)
    _heading_columns(F, a, b, i_scale, i_bias)
    _position_noise(Q, q00, q01, q11, q_wind * dt)


@njit(**_JIT)
def fix_jacobian(H, e, n, tower_e, tower_n, i_bias):
    """H (2, n) in place: range and relative-bearing rows at (e, n) (needs r > 0)."""
    de = tower_e - e
    dn = tower_n - n
    r2 = de * de + dn * dn
    r = math.sqrt(r2)
    H[:, :] = 0.0
    H[0, X_E] = -de / r
    H[0, X_N] = -dn / r
    H[1, X_E] = dn / r2
    H[1, X_N] = -de / r2
    H[1, X_PSI] = -1.0
    if i_bias >= 0:
        H[1, i_bias] = -1.0


# ------------------------------------------------------------ generic kernels


@njit(inline="always", **_JIT)
def _rows_times(F, P, fp, rows):
    """fp[i] = F[i] P for the first `rows` rows of F, in place; F's zero entries skipped."""
    n = P.shape[0]
    for i in range(rows):
        for j in range(n):
            fp[i, j] = 0.0
        for m in range(n):
            f = F[i, m]
            if f != 0.0:
                for j in range(n):
                    fp[i, j] += f * P[m, j]


@njit(**_JIT)
def predict_cov(P, F, Q, fp):
    """P <- F P F^T + Q in place (n, n); fp (n, n) scratch.  Zero entries of F are skipped."""
    n = P.shape[0]
    _rows_times(F, P, fp, n)
    for i in range(n):
        for j in range(i, n):
            acc = Q[i, j]
            for m in range(n):
                f = F[j, m]
                if f != 0.0:
                    acc += fp[i, m] * f
            P[i, j] = acc
            P[j, i] = acc


@njit(inline="always", **_JIT)
def _times_ht(A, H, out):
    """out (n, m) = A H^T for A (n, n), H (m, n); H's zero entries skipped."""
    for i in range(A.shape[0]):
        for a in range(H.shape[0]):
            acc = 0.0
            for j in range(A.shape[0]):
                h = H[a, j]
                if h != 0.0:
                    acc += A[i, j] * h
            out[i, a] = acc


@njit(**_JIT)
def joseph_update(P, H, R, estimated, g, k, w, s, position_gain=-1.0, velocity_gain=0.0, i_vel=-1):
    """Joseph update in place: P <- (I - K H) P (I - K H)^T + K R K^T with K = P H^T S^-1, S = H P H^T + R,
    and K's rows of consider states (``estimated[i] == 0``) zeroed.

    ``position_gain >= 0`` (a position fix, H = [I_2, 0]): the autopilot's own gain on the position,
    K's rows e, n = ``position_gain`` x I_2, the other rows as above (docs/model.md "The autopilot's own
    gain"), and with ``i_vel >= 0`` the rows of the autopilot's velocity error u = ``velocity_gain`` x I_2
    ("The autopilot's own velocity"); the Joseph form is the error covariance for that K.

    P (n, n) symmetric, H (m, n), R (m, m) symmetric positive definite; scratch g, k, w (n, m), s (m, m).
    Evaluated as ``M = P - K G^T`` (G = P H^T), ``M - (M H^T) K^T + K R K^T``: the first product is
    ``(I - K H) P``, the second ``M (I - K H)^T``, for any K.  S^-1 by an in-place Cholesky factor."""
    n = P.shape[0]
    m = H.shape[0]
    _times_ht(P, H, g)  # G = P H^T
    for a in range(m):  # S = H G + R
        for b in range(m):
            acc = R[a, b]
            for j in range(n):
                h = H[a, j]
                if h != 0.0:
                    acc += h * g[j, b]
            s[a, b] = acc
    for a in range(m):  # S = L L^T, L in the lower triangle of s
        for b in range(a + 1):
            acc = s[a, b]
            for c in range(b):
                acc -= s[a, c] * s[b, c]
            s[a, b] = math.sqrt(acc) if a == b else acc / s[b, b]
    for i in range(n):  # K row i = S^-1 g_i (S symmetric): solve L y = g_i, L^T k_i = y
        if estimated[i] == 0:
            for a in range(m):
                k[i, a] = 0.0
            continue
        for a in range(m):
            acc = g[i, a]
            for c in range(a):
                acc -= s[a, c] * k[i, c]
            k[i, a] = acc / s[a, a]
        for a in range(m - 1, -1, -1):
            acc = k[i, a]
            for c in range(a + 1, m):
                acc -= s[c, a] * k[i, c]
            k[i, a] = acc / s[a, a]
    if position_gain >= 0.0:
        k[X_E, 0] = position_gain
        k[X_E, 1] = 0.0
        k[X_N, 0] = 0.0
        k[X_N, 1] = position_gain
        if i_vel >= 0:
            k[i_vel, 0] = velocity_gain
            k[i_vel, 1] = 0.0
            k[i_vel + 1, 0] = 0.0
            k[i_vel + 1, 1] = velocity_gain
    for i in range(n):  # M = P - K G^T, in P (not symmetric until the end)
        for j in range(n):
            acc = 0.0
            for a in range(m):
                acc += k[i, a] * g[j, a]
            P[i, j] -= acc
    _times_ht(P, H, w)  # W = M H^T
    for i in range(n):  # K R - W, in g (G is not needed any more)
        for a in range(m):
            acc = -w[i, a]
            for b in range(m):
                acc += k[i, b] * R[b, a]
            g[i, a] = acc
    for i in range(n):  # M + (K R - W) K^T, symmetric in exact arithmetic: the upper triangle, mirrored
        for j in range(i, n):
            acc = P[i, j]
            for a in range(m):
                acc += g[i, a] * k[j, a]
            P[i, j] = acc
    for i in range(n):
        for j in range(i + 1, n):
            P[j, i] = P[i, j]


@njit(**_JIT)
def predict_cov_lead(P, F, Q, lead, fp, col):
    """`predict_cov` for an F that is the identity outside its first `lead` rows (the model's F: only the
    position rows move, ``lead = 2``): ``P <- F P F^T + Q`` in O(lead n^2), in place.

    fp (n, n) scratch (its first `lead` rows hold F P), col (n, lead) scratch.  With A = F P (rows
    >= lead are P's), the new entries of the first `lead` columns (and rows, by symmetry) are
    ``A F^T + Q``; every other entry is ``P + Q``."""
    n = P.shape[0]
    _rows_times(F, P, fp, lead)  # A's moving rows: fp[i] = F[i] P
    for i in range(n):  # col[i, j] = (A F^T)[i, j] + Q[i, j], j < lead
        for j in range(lead):
            acc = Q[i, j]
            for m in range(n):
                f = F[j, m]
                if f != 0.0:
                    acc += (fp[i, m] if i < lead else P[i, m]) * f
            col[i, j] = acc
    for i in range(lead, n):
        for j in range(lead, n):
            P[i, j] += Q[i, j]
    for i in range(n):
        for j in range(lead):
            P[i, j] = col[i, j]
            P[j, i] = col[i, j]


# the autopilot's belief (docs/model.md "The autopilot's own gain"): per axis, its position and velocity
# variance and their covariance, [pp, pv, vv]; pp < 0 marks the optimal gain (no belief)
N_BELIEF = 3


@njit(inline="always", **_JIT)
def autopilot_belief(belief, sigma0_m, q_velocity):
    """The belief at launch, in place: position variance ``sigma0_m^2``, velocity known (at rest on a
    surveyed start); with ``q_velocity <= 0`` (the optimal gain) no belief (pp = -1)."""
    belief[0] = sigma0_m * sigma0_m if q_velocity > 0.0 else -1.0
    belief[1] = 0.0
    belief[2] = 0.0


@njit(inline="always", **_JIT)
def autopilot_predict(belief, q_velocity, dt, hold_var):
    """The belief over one step of ``dt`` [s], in place: a constant-velocity model whose velocity is a
    random walk of density ``q_velocity`` [m^2/s^3] (no-op without a belief).  ``hold_var > 0`` [m^2],
    which the caller passes in a gap only: where the position variance would pass it, it stops there,
    the velocity known (docs/model.md "The autopilot's belief in a gap")."""
    if belief[0] < 0.0:
        return
    pp, pv, vv = belief[0], belief[1], belief[2]
    pp = pp + 2.0 * pv * dt + vv * dt * dt + q_velocity * dt * dt * dt / 3.0
    if hold_var > 0.0 and pp > hold_var:
        belief[0] = hold_var
        belief[1] = 0.0
        belief[2] = 0.0
        return
    belief[0] = pp
    belief[1] = pv + vv * dt + 0.5 * q_velocity * dt * dt
    belief[2] = vv + q_velocity * dt


@njit(inline="always", **_JIT)
def autopilot_velocity_gain(belief, a2):
    """The autopilot's gain on its velocity from a position fix of variance ``a2`` [m^2] per axis,
    ``pv / (pp + a^2)``, before the fix (`autopilot_gain` then updates the belief)."""
    return belief[1] / (belief[0] + a2)


# EKF3's velocity error relaxes to its dead reckoning's (airspeed and wind) within ~2 s of the last fix
# (docs/model.md "The autopilot's own velocity"): u decays with this time constant in a gap
AUTOPILOT_VELOCITY_RELAX_S = 1.0


def velocity_relax_factor(dt_s: float) -> float:
    """u's factor over one step of ``dt_s`` [s] in a gap: exp(-dt / AUTOPILOT_VELOCITY_RELAX_S)."""
    return math.exp(-dt_s / AUTOPILOT_VELOCITY_RELAX_S)


@njit(inline="always", **_JIT)
def relax_autopilot_velocity(P, i_vel, factor):
    """u <- factor u on P in place (rows and columns i_vel, i_vel + 1): a step of a gap, after the predict."""
    n = P.shape[0]
    for j in range(n):
        P[i_vel, j] *= factor
        P[i_vel + 1, j] *= factor
    for i in range(n):
        P[i, i_vel] *= factor
        P[i, i_vel + 1] *= factor


@njit(inline="always", **_JIT)
def autopilot_gain(belief, a2):
    """The autopilot's gain on the position from a position fix of variance ``a2`` [m^2] per axis,
    ``g = pp / (pp + a^2)``, and its belief after the fix, in place (the Kalman update of [pp, pv, vv]
    with that fix)."""
    pp, pv, vv = belief[0], belief[1], belief[2]
    s = pp + a2
    gain = pp / s
    belief[0] = pp - gain * pp
    belief[1] = pv - gain * pv
    belief[2] = vv - pv * pv / s
    return gain


@njit(**_JIT)
def autopilot_replay(fix_time_s, fix_a2, belief, start_s, q_velocity, last, at_s, out):
    """The belief (N_BELIEF,) replayed in place from its state at ``start_s`` (<= the first fix) over position
    fixes at ``fix_time_s`` (increasing [s]) of variances ``fix_a2`` [m^2]: `autopilot_predict` to each fix,
    then `autopilot_gain`; ``out[i]`` its position variance at ``at_s[i]``, grown from the fix ``last[i]``
    (the last at or before that instant).  What `mavplan calibrate` compares with an autopilot's log."""
    post = np.empty((fix_time_s.shape[0], N_BELIEF))
    prev = start_s
    for j in range(fix_time_s.shape[0]):
        autopilot_predict(belief, q_velocity, fix_time_s[j] - prev, 0.0)
        autopilot_gain(belief, fix_a2[j])
        post[j, :] = belief
        prev = fix_time_s[j]
    grown = np.empty(N_BELIEF)
    for i in range(at_s.shape[0]):
        grown[:] = post[last[i]]
        autopilot_predict(grown, q_velocity, at_s[i] - fix_time_s[last[i]], 0.0)
        out[i] = grown[0]


@njit(inline="always", **_JIT)
def augmented_fixes(P, e, n, step, q_start, q_end, cell_towers, towers, last_fix, fix_interval, gps_input,
                    max_fix_accuracy_m, i_bias, estimated, H, R, H_pos, R_pos, g, kg, w, s_work, belief, i_vel):
    """The fixes of one step at (e, n) on the augmented P, in place, from the candidate towers
    ``cell_towers[q_start:q_end]``: each tower's range and bearing in turn, or with `gps_input` the step's
    one position fix (``H_pos``, ``R_pos = a^2 I_2`` of `position_fix_arrays`, withheld when
    ``a > max_fix_accuracy_m``).  ``belief`` (N_BELIEF,): the autopilot's own belief when it weighs the
    fix by it (`autopilot_gain`, updated in place; its velocity gain on the rows of u at ``i_vel``),
    ``belief[0] < 0`` for the optimal gain.  ``last_fix[j]``
    records each tower's step (as `mavplan.model.estimation.fixes_sym`, the 3-state model's); scratch
    of `work_arrays`.  Returns the towers fused."""
    if gps_input:
        a2, count = gps_input_accuracy2(e, n, step, q_start, q_end, cell_towers, towers, last_fix, fix_interval)
        if count > 0 and math.sqrt(a2) <= max_fix_accuracy_m:
            R_pos[0, 0] = a2
            R_pos[1, 1] = a2
            gain = -1.0
            velocity_gain = 0.0
            if belief[0] >= 0.0:
                velocity_gain = autopilot_velocity_gain(belief, a2)
                gain = autopilot_gain(belief, a2)
            joseph_update(P, H_pos, R_pos, estimated, g, kg, w, s_work, gain, velocity_gain, i_vel)
            return count
        return 0
    n_fix = 0
    for q in range(q_start, q_end):
        j = cell_towers[q]
        if step - last_fix[j] >= fix_interval and fix_in_range(e, n, towers[j, 0], towers[j, 1], towers[j, 2]):
            fix_jacobian(H, e, n, towers[j, 0], towers[j, 1], i_bias)
            R[0, 0] = towers[j, 3] * towers[j, 3]
            R[1, 1] = towers[j, 4] * towers[j, 4]
            joseph_update(P, H, R, estimated, g, kg, w, s_work)
            last_fix[j] = step
            n_fix += 1
    return n_fix


@njit(inline="always", **_JIT)
def work_arrays(n_state):
    """The zeroed scratch of `predict_cov_lead` and `joseph_update` for an n-state EKF, allocated once per
    flight: (F, Q, fp, col, H, R, g, kg, w, s_work)."""
    return (np.zeros((n_state, n_state)), np.zeros((n_state, n_state)), np.zeros((n_state, n_state)),
            np.zeros((n_state, N_MOVING_ROWS)), np.zeros((N_FIX_ROWS, n_state)), np.zeros((N_FIX_ROWS, N_FIX_ROWS)),
            np.zeros((n_state, N_FIX_ROWS)), np.zeros((n_state, N_FIX_ROWS)), np.zeros((n_state, N_FIX_ROWS)),
            np.zeros((N_FIX_ROWS, N_FIX_ROWS)))


@njit(inline="always", **_JIT)
def position_fix_arrays(n_state):
    """(H, R) of a position fix (gps_input): H = [I_2, 0] and a 2 x 2 R to fill."""
    H = np.zeros((2, n_state))
    H[0, 0] = 1.0
    H[1, 1] = 1.0
    return H, np.zeros((2, 2))


@njit(inline="always", **_JIT)
def position_sigma(P):
    """sqrt(lambda_max(P[0:2, 0:2])): the 1-sigma semi-major axis [m]."""
    half_sum = 0.5 * (P[X_E, X_E] + P[X_N, X_N])
    half_diff = 0.5 * (P[X_E, X_E] - P[X_N, X_N])
    lam = half_sum + math.sqrt(half_diff * half_diff + P[X_E, X_N] * P[X_E, X_N])
    return math.sqrt(max(lam, 0.0))
