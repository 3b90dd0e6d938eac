"""The estimator of docs/model.md ("Estimator (EKF)"): EKF covariance predict (F, Q) and tower fixes (H, R).

State ``x = [e, n, psi]`` (metres, metres, radians).  Two layers:

* Matrix builders, numba-compilable and plain-numpy callable, for anyone
  running a real EKF (tests, with filterpy):
  `process_jacobian` F (3, 3), `process_noise` Q (3, 3),
  `fix_measurement` z (2,), `fix_jacobian` H (2, 3), `fix_noise` R (2, 2),
  and `predict_cov` / `fix_update` on explicit (3, 3) arrays.
* Scalar kernels on the six unique entries of the symmetric covariance
  ``(p00, p01, p02, p11, p12, p22)``: `predict_sym` (`predict_sym_cs`),
  `fix_update_sym`, `joseph_scalar_sym` (one scalar measurement),
  `fixes_sym` (a step's fixes), `fix_in_range`, `position_sigma_sym`,
  with `initial_sym` (P0) and `heading_terms` (F's and Q's entries that
  change with the heading, shared with the augmented EKF).  They allocate
  nothing, return tuples, and are what the batched rollout runs;
  `store_sym` and `cov_from_sym` write the six entries to a record and
  read them back as (3, 3) matrices.

Predict::

    F = [[1, 0, -v dt sin psi], [0, 1, v dt cos psi], [0, 0, 1]]
    Q = G diag(q_v, q_w) G^T dt,   G = [[cos psi, 0], [sin psi, 0], [0, 1]]
    P <- F P F^T + Q

Fix from tower ``(e_j, n_j)`` with ``d = (e_j - e, n_j - n)``, ``r = |d|``::

    z = [r, wrap(atan2(d_n, d_e) - psi)]
    H = [[-d_e/r, -d_n/r, 0], [d_n/r^2, -d_e/r^2, -1]]
    R = diag(range_sigma_m^2, bearing_sigma_rad^2)
    P <- (I - K H) P (I - K H)^T + K R K^T      (Joseph form)

The Joseph form is used because it stays symmetric positive definite even
when rounding makes K slightly suboptimal.  `fix_update_sym` evaluates it
with the structure of ``I - K H``: ``M = (I - K H) P = P - K (P H^T)^T``,
then ``M - (M H^T) K^T + K R K^T``, upper triangle only, one division for
``S^-1``.  A step with several fixes applies them one after the other (the
result does not depend on the order in exact arithmetic).

A fix is available when ``MIN_FIX_DISTANCE_M <= r <= range_m`` (`fix_in_range`);
the bearing is undefined over the tower.

With ``navigation.fixes: gps_input`` (docs/model.md "Tower fixes: what the
autopilot fuses") the towers of a step are instead combined into one
position fix, as `mavplan.sim.tower_fixes` hands it to the autopilot:
`converted_fix_cov` is one tower's converted-measurement covariance,
`gps_input_accuracy2` fuses the step's towers and returns the squared
accuracy ``a^2 = lambda_max(C)``, and `position_fix_sym` is the update with
``H = [I_2, 0]``, ``R = a^2 I_2``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .angles import wrap_pi_scalar

MIN_FIX_DISTANCE_M = 1.0

_JIT = dict(cache=True, fastmath=False, error_model="numpy")


# ------------------------------------------------------------ scalar kernels


@njit(inline="always", **_JIT)
def initial_sym(sigma_m, heading_sigma_rad):
    """P0 on the six unique entries: isotropic position ``sigma_m`` [m], heading ``heading_sigma_rad`` [rad],
    uncorrelated.  The one start of every covariance (`mavplan.model.augmented.initial_covariance` lays
    it into the augmented state's first three)."""
    return sigma_m * sigma_m, 0.0, 0.0, sigma_m * sigma_m, 0.0, heading_sigma_rad * heading_sigma_rad


@njit(inline="always", **_JIT)
def heading_terms(c, s, v, dt, qv):
    """The entries of F and Q that change with the heading (``c = cos(psi)``, ``s = sin(psi)``):
    ``(F[0, 2], F[1, 2], Q[0, 0], Q[0, 1], Q[1, 1])`` = ``(-v dt s, v dt c, qv dt c^2, qv dt c s,
    qv dt s^2)``, the speed noise's part of Q (the known wind's ``q_wind dt`` is the caller's).  The
    one home of the per-step Jacobian and noise: the 3-state kernels, the augmented EKF's
    (`mavplan.model.augmented.process_heading_terms`) and the simulated vehicle's."""
    qvdt = qv * dt
    return -v * dt * s, v * dt * c, qvdt * c * c, qvdt * c * s, qvdt * s * s


@njit(inline="always", **_JIT)
def predict_state(e, n, psi, c, s, u, v, dt, wind_e, wind_n):
    """The state's dead-reckoning step: airspeed ``v`` [m/s] along ``psi`` (``c``, ``s`` its cos and sin)
    plus the known wind (``wind_e``, ``wind_n``) [m/s] for ``dt`` [s], turn rate ``u`` [rad/s].
    Returns (e, n, psi)."""
    return e + (v * dt * c + wind_e * dt), n + (v * dt * s + wind_n * dt), wrap_pi_scalar(psi + u * dt)


@njit(inline="always", **_JIT)
def predict_sym(p00, p01, p02, p11, p12, p22, psi, v, dt, qv, qw):
    """P <- F P F^T + Q on the six unique entries; F, Q taken at heading `psi` [rad]."""
    return predict_sym_cs(p00, p01, p02, p11, p12, p22, math.cos(psi), math.sin(psi), v, dt, qv, qw)


@njit(inline="always", **_JIT)
def predict_sym_cs(p00, p01, p02, p11, p12, p22, c, s, v, dt, qv, qw):
    """`predict_sym` with ``c = cos(psi)``, ``s = sin(psi)`` given (the rollout reuses them)."""
    a, b, q00, q01, q11 = heading_terms(c, s, v, dt, qv)  # F[0, 2], F[1, 2], Q's position block
    n00 = p00 + 2.0 * a * p02 + a * a * p22 + q00
    n01 = p01 + a * p12 + b * p02 + a * b * p22 + q01
    n02 = p02 + a * p22
    n11 = p11 + 2.0 * b * p12 + b * b * p22 + q11
    n12 = p12 + b * p22
    n22 = p22 + qw * dt
    return n00, n01, n02, n11, n12, n22


@njit(inline="always", **_JIT)
def joseph_scalar_sym(p00, p01, p02, p11, p12, p22, h0, h1, h2, r):
    """One scalar measurement ``h x`` with variance `r`: P <- A P A^T + r k k^T, A = I - k h.

    The Joseph product is evaluated with A's rank-one structure:
    ``M = A P = P - k g^T`` (g = P h^T), ``A P A^T = M - (M h^T) k^T``.
    """
    g0 = p00 * h0 + p01 * h1 + p02 * h2  # g = P h^T
    g1 = p01 * h0 + p11 * h1 + p12 * h2
    g2 = p02 * h0 + p12 * h1 + p22 * h2
    inv_s = 1.0 / (h0 * g0 + h1 * g1 + h2 * g2 + r)
    k0 = g0 * inv_s
    k1 = g1 * inv_s
    k2 = g2 * inv_s
    # M = P - k g^T (not symmetric)
    m00 = p00 - k0 * g0
    m01 = p01 - k0 * g1
    m02 = p02 - k0 * g2
    m10 = p01 - k1 * g0
    m11 = p11 - k1 * g1
    m12 = p12 - k1 * g2
    m20 = p02 - k2 * g0
    m21 = p12 - k2 * g1
    m22 = p22 - k2 * g2
    # w = M h^T
    w0 = m00 * h0 + m01 * h1 + m02 * h2
    w1 = m10 * h0 + m11 * h1 + m12 * h2
    w2 = m20 * h0 + m21 * h1 + m22 * h2
    # A P A^T + r k k^T = M - w k^T + r k k^T, upper triangle
    n00 = m00 - w0 * k0 + r * k0 * k0
    n01 = m01 - w0 * k1 + r * k0 * k1
    n02 = m02 - w0 * k2 + r * k0 * k2
    n11 = m11 - w1 * k1 + r * k1 * k1
    n12 = m12 - w1 * k2 + r * k1 * k2
    n22 = m22 - w2 * k2 + r * k2 * k2
    return n00, n01, n02, n11, n12, n22


@njit(inline="always", **_JIT)
def fix_update_sym(p00, p01, p02, p11, p12, p22, e, n, tower_e, tower_n, range_sigma_m, bearing_sigma_rad):
    """Range-bearing fix from a tower at (tower_e, tower_n) seen from (e, n) (needs r > 0):
    the joint 2-D Joseph update P <- (I - K H) P (I - K H)^T + K R K^T."""
    de = tower_e - e
    dn = tower_n - n
    inv_r = 1.0 / math.sqrt(de * de + dn * dn)
    inv_r2 = inv_r * inv_r
    # H rows: h (range) and b (bearing); R = diag(ra, rb)
    h0 = -de * inv_r
    h1 = -dn * inv_r
    b0 = dn * inv_r2
    b1 = -de * inv_r2
    ra = range_sigma_m * range_sigma_m
    rb = bearing_sigma_rad * bearing_sigma_rad
    # G = P H^T: columns g = P h^T (h2 = 0), q = P b^T (b2 = -1)
    g0 = p00 * h0 + p01 * h1
    g1 = p01 * h0 + p11 * h1
    g2 = p02 * h0 + p12 * h1
    q0 = p00 * b0 + p01 * b1 - p02
    q1 = p01 * b0 + p11 * b1 - p12
    q2 = p02 * b0 + p12 * b1 - p22
    # S = H P H^T + R and its inverse
    s11 = h0 * g0 + h1 * g1 + ra
    s12 = h0 * q0 + h1 * q1
    s22 = b0 * q0 + b1 * q1 - q2 + rb
    inv_det = 1.0 / (s11 * s22 - s12 * s12)
    i11 = s22 * inv_det
    i12 = -s12 * inv_det
    i22 = s11 * inv_det
    # K = G S^-1: columns ka, kb
    ka0 = g0 * i11 + q0 * i12
    ka1 = g1 * i11 + q1 * i12
    ka2 = g2 * i11 + q2 * i12
    kb0 = g0 * i12 + q0 * i22
    kb1 = g1 * i12 + q1 * i22
    kb2 = g2 * i12 + q2 * i22
    # M = (I - K H) P = P - K G^T
    m00 = p00 - ka0 * g0 - kb0 * q0
    m01 = p01 - ka0 * g1 - kb0 * q1
    m02 = p02 - ka0 * g2 - kb0 * q2
    m10 = p01 - ka1 * g0 - kb1 * q0
    m11 = p11 - ka1 * g1 - kb1 * q1
    m12 = p12 - ka1 * g2 - kb1 * q2
    m20 = p02 - ka2 * g0 - kb2 * q0
    m21 = p12 - ka2 * g1 - kb2 * q1
    m22 = p22 - ka2 * g2 - kb2 * q2
    # W = M H^T: columns wa = M h^T, wb = M b^T
    wa0 = m00 * h0 + m01 * h1
    wa1 = m10 * h0 + m11 * h1
    wa2 = m20 * h0 + m21 * h1
    wb0 = m00 * b0 + m01 * b1 - m02
    wb1 = m10 * b0 + m11 * b1 - m12
    wb2 = m20 * b0 + m21 * b1 - m22
    # (I - K H) P (I - K H)^T + K R K^T = M - W K^T + K R K^T, upper triangle
    n00 = m00 - wa0 * ka0 - wb0 * kb0 + ra * ka0 * ka0 + rb * kb0 * kb0
    n01 = m01 - wa0 * ka1 - wb0 * kb1 + ra * ka0 * ka1 + rb * kb0 * kb1
    n02 = m02 - wa0 * ka2 - wb0 * kb2 + ra * ka0 * ka2 + rb * kb0 * kb2
    n11 = m11 - wa1 * ka1 - wb1 * kb1 + ra * ka1 * ka1 + rb * kb1 * kb1
    n12 = m12 - wa1 * ka2 - wb1 * kb2 + ra * ka1 * ka2 + rb * kb1 * kb2
    n22 = m22 - wa2 * ka2 - wb2 * kb2 + ra * ka2 * ka2 + rb * kb2 * kb2
    return n00, n01, n02, n11, n12, n22


@njit(inline="always", **_JIT)
def first_last_fix(n_towers, fix_interval):
    """``last_fix`` (n_towers,) int64 at the start of a flight, ``-fix_interval``: every tower is due at step 0."""
    last_fix = np.empty(n_towers, dtype=np.int64)
    for j in range(n_towers):
        last_fix[j] = -fix_interval
    return last_fix


@njit(inline="always", **_JIT)
def fix_in_range(e, n, tower_e, tower_n, range_m):
    """True when a fix is available: 1 m <= distance <= range_m (squared comparisons)."""
    de = tower_e - e
    dn = tower_n - n
    d2 = de * de + dn * dn
    return d2 <= range_m * range_m and d2 >= MIN_FIX_DISTANCE_M * MIN_FIX_DISTANCE_M


@njit(inline="always", **_JIT)
def tower_fix_sym(p00, p01, p02, p11, p12, p22, e, n, step, j, towers, last_fix, fix_interval):
    """Apply tower ``j``'s fix at ``step`` if one is due (fix_interval) and available (in range).

    Returns the six covariance entries and 1 if the fix was applied, else
    the entries unchanged and 0; ``last_fix[j]`` records the step of the fix.
    """
    if step - last_fix[j] >= fix_interval and fix_in_range(e, n, towers[j, 0], towers[j, 1], towers[j, 2]):
        p00, p01, p02, p11, p12, p22 = fix_update_sym(
            p00, p01, p02, p11, p12, p22, e, n, towers[j, 0], towers[j, 1], towers[j, 3], towers[j, 4]
        )
        last_fix[j] = step
        return p00, p01, p02, p11, p12, p22, 1
    return p00, p01, p02, p11, p12, p22, 0


@njit(inline="always", **_JIT)
def converted_fix_cov(range_m, range_sigma_m, bearing_sigma_rad):
    """One tower's position fix at range `range_m` [m]: the unbiased converted measurement's
    covariance in the line-of-sight frame, (along, across) [m^2] (its off-diagonal is 0).

    With ``x = bearing_sigma_rad^2`` and ``lam^4 = exp(-2 x)`` (Mo et al. 1998, as
    `mavplan.sim.tower_fixes.tower_position`, evaluated at the noise-free range)::

        along  = (exp(x) - 2) r^2 + (r^2 + sr^2) (1 + lam^4) / 2  ~ sr^2 + 1.5 x^2 r^2
        across = (r^2 + sr^2) (1 - lam^4) / 2                      ~ (r sb)^2

    written with expm1 so that nothing cancels at small sigmas."""
    x = bearing_sigma_rad * bearing_sigma_rad
    u = math.expm1(-2.0 * x)  # lam^4 - 1 (< 0)
    r2 = range_m * range_m
    sr2 = range_sigma_m * range_sigma_m
    along = r2 * (math.expm1(x) + 0.5 * u) + sr2 * (1.0 + 0.5 * u)
    across = -0.5 * u * (r2 + sr2)
    return along, across


@njit(inline="always", **_JIT)
def gps_input_accuracy2(e, n, step, q_start, q_end, cell_towers, towers, last_fix, fix_interval):
    """The towers ``cell_towers[q_start:q_end]`` that are due and in range at (e, n) and ``step``,
    fused into one position fix as the fix source does (`mavplan.sim.tower_fixes.combine`):
    each tower's converted covariance C_j (`converted_fix_cov`, rotated to east/north), the
    information sum ``Y = sum C_j^-1``, ``C = Y^-1``.  Returns ``(lambda_max(C) [m^2], count)``,
    (0, 0) without any tower; ``last_fix[j]`` records the step of every tower measured (as
    `mavplan.sim.fixes.measure_fixes`, whether or not the fix is then withheld)."""
    y00 = 0.0
    y01 = 0.0
    y11 = 0.0
    count = 0
    for q in range(q_start, q_end):
        j = cell_towers[q]
        if step - last_fix[j] >= fix_interval and fix_in_range(e, n, towers[j, 0], towers[j, 1], towers[j, 2]):
            de = towers[j, 0] - e
            dn = towers[j, 1] - n
            r = math.sqrt(de * de + dn * dn)
            c = de / r
            s = dn / r
            along, across = converted_fix_cov(r, towers[j, 3], towers[j, 4])
            ia = 1.0 / along
            ic = 1.0 / across
            y00 += c * c * ia + s * s * ic
            y01 += c * s * (ia - ic)
            y11 += s * s * ia + c * c * ic
            last_fix[j] = step
            count += 1
    if count == 0:
        return 0.0, 0
    inv_det = 1.0 / (y00 * y11 - y01 * y01)
    c00 = y11 * inv_det
    c01 = -y01 * inv_det
    c11 = y00 * inv_det
    half_sum = 0.5 * (c00 + c11)
    half_diff = 0.5 * (c00 - c11)
    return half_sum + math.sqrt(half_diff * half_diff + c01 * c01), count


@njit(inline="always", **_JIT)
def position_fix_sym(p00, p01, p02, p11, p12, p22, r):
    """Position fix with ``H = [I_2, 0]``, ``R = r I_2`` [m^2] (GPS_INPUT's isotropic accuracy):
    the joint Joseph update, as two scalar ones (east, then north: R is diagonal)."""
    p00, p01, p02, p11, p12, p22 = joseph_scalar_sym(p00, p01, p02, p11, p12, p22, 1.0, 0.0, 0.0, r)
    return joseph_scalar_sym(p00, p01, p02, p11, p12, p22, 0.0, 1.0, 0.0, r)


@njit(inline="always", **_JIT)
def gps_input_fix_sym(p00, p01, p02, p11, p12, p22, e, n, step, q_start, q_end, cell_towers, towers, last_fix,
                      fix_interval, max_accuracy_m):
    """The gps_input fix of a step: `gps_input_accuracy2` over the candidate towers, then, unless
    no tower answers or the accuracy exceeds `max_accuracy_m` (the fix is withheld),
    `position_fix_sym` with ``R = a^2 I_2``.  Returns the six entries and the towers fused (0: none)."""
    a2, count = gps_input_accuracy2(e, n, step, q_start, q_end, cell_towers, towers, last_fix, fix_interval)
    if count == 0 or math.sqrt(a2) > max_accuracy_m:
        return p00, p01, p02, p11, p12, p22, 0
    p00, p01, p02, p11, p12, p22 = position_fix_sym(p00, p01, p02, p11, p12, p22, a2)
    return p00, p01, p02, p11, p12, p22, count


@njit(inline="always", **_JIT)
def fixes_sym(p00, p01, p02, p11, p12, p22, e, n, step, q_start, q_end, cell_towers, towers, last_fix, fix_interval,
              gps_input, max_accuracy_m):
    """The fixes of one step at (e, n) from the candidate towers ``cell_towers[q_start:q_end]``: each
    tower's range and bearing in turn (`tower_fix_sym`), or with `gps_input` the step's one position fix
    (`gps_input_fix_sym`).  Returns the six entries and the towers fused."""
    if gps_input:
        return gps_input_fix_sym(p00, p01, p02, p11, p12, p22, e, n, step, q_start, q_end, cell_towers, towers,
                                 last_fix, fix_interval, max_accuracy_m)
    n_fix = 0
    for q in range(q_start, q_end):
        p00, p01, p02, p11, p12, p22, applied = tower_fix_sym(
            p00, p01, p02, p11, p12, p22, e, n, step, cell_towers[q], towers, last_fix, fix_interval
        )
        n_fix += applied
    return p00, p01, p02, p11, p12, p22, n_fix


@njit(inline="always", **_JIT)
def store_sym(out, t, col, p00, p01, p02, p11, p12, p22):
    """The six unique entries into ``out[t, col:col + 6]``, in the order p00, p01, p02, p11, p12, p22
    (`cov_from_sym` reads them back)."""
    out[t, col] = p00
    out[t, col + 1] = p01
    out[t, col + 2] = p02
    out[t, col + 3] = p11
    out[t, col + 4] = p12
    out[t, col + 5] = p22


def cov_from_sym(sym: np.ndarray) -> np.ndarray:
    """The (..., 3, 3) covariances of (..., 6) rows of unique entries (p00, p01, p02, p11, p12, p22)."""
    cov = np.empty(sym.shape[:-1] + (3, 3))
    cov[..., 0, 0] = sym[..., 0]
    cov[..., 0, 1] = cov[..., 1, 0] = sym[..., 1]
    cov[..., 0, 2] = cov[..., 2, 0] = sym[..., 2]
    cov[..., 1, 1] = sym[..., 3]
    cov[..., 1, 2] = cov[..., 2, 1] = sym[..., 4]
    cov[..., 2, 2] = sym[..., 5]
    return cov


@njit(inline="always", **_JIT)
def position_sigma_sym(p00, p01, p11):
    """sqrt(lambda_max(P[0:2, 0:2])): the 1-sigma semi-major axis [m]."""
    half_sum = 0.5 * (p00 + p11)
    half_diff = 0.5 * (p00 - p11)
    lam = half_sum + math.sqrt(half_diff * half_diff + p01 * p01)
    return math.sqrt(max(lam, 0.0))


# ----------------------------------------------------------- matrix layer


@njit(**_JIT)
def process_jacobian(psi, v, dt):
    """F (3, 3) at heading `psi` [rad], speed `v` [m/s], step `dt` [s]."""
    F = np.eye(3)
    F[0, 2] = -v * dt * math.sin(psi)
    F[1, 2] = v * dt * math.cos(psi)
    return F


@njit(**_JIT)
def process_noise(psi, dt, qv, qw):
    """Q = G diag(q_v, q_w) G^T dt (3, 3)."""
    c = math.cos(psi)
    s = math.sin(psi)
    Q = np.zeros((3, 3))
    Q[0, 0] = qv * dt * c * c
    Q[0, 1] = qv * dt * c * s
    Q[1, 0] = Q[0, 1]
    Q[1, 1] = qv * dt * s * s
    Q[2, 2] = qw * dt
    return Q


@njit(**_JIT)
def fix_measurement(e, n, psi, tower_e, tower_n):
    """z = [range_m, relative bearing rad in (-pi, pi]] of the tower from the vehicle."""
    de = tower_e - e
    dn = tower_n - n
    z = np.empty(2)
    z[0] = math.sqrt(de * de + dn * dn)
    z[1] = wrap_pi_scalar(math.atan2(dn, de) - psi)
    return z


@njit(**_JIT)
def fix_jacobian(e, n, tower_e, tower_n):
    """H (2, 3) of the range-bearing measurement at (e, n)."""
    de = tower_e - e
    dn = tower_n - n
    r2 = de * de + dn * dn
    r = math.sqrt(r2)
    H = np.zeros((2, 3))
    H[0, 0] = -de / r
    H[0, 1] = -dn / r
    H[1, 0] = dn / r2
    H[1, 1] = -de / r2
    H[1, 2] = -1.0
    return H


@njit(**_JIT)
def fix_noise(range_sigma_m, bearing_sigma_rad):
    """R = diag(range_sigma_m^2, bearing_sigma_rad^2)."""
    R = np.zeros((2, 2))
    R[0, 0] = range_sigma_m * range_sigma_m
    R[1, 1] = bearing_sigma_rad * bearing_sigma_rad
    return R


@njit(**_JIT)
def predict_cov(P, psi, v, dt, qv, qw):
    """F P F^T + Q for a symmetric (3, 3) P; returns a new array."""
    out = np.empty((3, 3))
    _store(out, predict_sym(P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2], psi, v, dt, qv, qw))
    return out


@njit(**_JIT)
def fix_update(P, e, n, tower_row):
    """Joseph update of a symmetric (3, 3) P with a fix from `tower_row`
    (east_m, north_m, range_m, range_sigma_m, bearing_sigma_rad); new array."""
    out = np.empty((3, 3))
    _store(
        out,
        fix_update_sym(
            P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2],
            e, n, tower_row[0], tower_row[1], tower_row[3], tower_row[4],
        ),
    )
    return out


@njit(inline="always", **_JIT)
def _store(out, p):
    out[0, 0] = p[0]
    out[0, 1] = p[1]
    out[1, 0] = p[1]
    out[0, 2] = p[2]
    out[2, 0] = p[2]
    out[1, 1] = p[3]
    out[1, 2] = p[4]
    out[2, 1] = p[4]
    out[2, 2] = p[5]
