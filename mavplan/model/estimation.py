"""The estimator of MODEL.md: EKF covariance predict (F, Q) and tower fixes (H, R).

State ``x = [e, n, psi]`` (metres, metres, radians).  Two layers:

* Matrix builders, numba-compilable and plain-numpy callable, for anyone
  running a real EKF (the SITL stub with filterpy, tests):
  `process_jacobian` F (3, 3), `process_noise` Q (3, 3),
  `fix_measurement` z (2,), `fix_jacobian` H (2, 3), `fix_noise` R (2, 2),
  and `predict_cov` / `fix_update` on explicit (3, 3) arrays.
* Scalar kernels on the six unique entries of the symmetric covariance
  ``(p00, p01, p02, p11, p12, p22)``: `predict_sym`, `joseph_scalar_sym`,
  `fix_update_sym`, `position_sigma_sym`.  They allocate nothing and are what
  the batched rollout runs.

Predict::

    F = [[1, 0, -v dt sin psi], [0, 1, v dt cos psi], [0, 0, 1]]
    Q = G diag(q_v, q_w) G^T dt,   G = [[cos psi, 0], [sin psi, 0], [0, 1]]
    P <- F P F^T + Q

Fix from tower ``(e_j, n_j)`` with ``d = (e_j - e, n_j - n)``, ``r = |d|``::

    z = [r, wrap(atan2(d_n, d_e) - psi)]
    H = [[-d_e/r, -d_n/r, 0], [d_n/r^2, -d_e/r^2, -1]]
    R = diag(range_sigma_m^2, bearing_sigma_rad^2)
    P <- (I - K H) P (I - K H)^T + K R K^T      (Joseph form)

The Joseph form is used because it keeps P symmetric positive definite even
when rounding makes K slightly suboptimal.  R is diagonal and H is taken at
the same (planned) state for both rows, so the scalar kernel applies the fix
as two scalar Joseph updates, range then bearing; in exact arithmetic that
is the joint 2-D update (the tests check it against filterpy's 2-D update).

A fix is available when ``MIN_FIX_DISTANCE_M <= r <= range_m`` (`fix_in_range`);
the bearing is undefined over the tower.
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
def predict_sym(p00, p01, p02, p11, p12, p22, psi, v, dt, qv, qw):
    """P <- F P F^T + Q on the six unique entries; F, Q taken at heading `psi` [rad]."""
    c = math.cos(psi)
    s = math.sin(psi)
    a = -v * dt * s  # F[0, 2]
    b = v * dt * c  # F[1, 2]
    n00 = p00 + 2.0 * a * p02 + a * a * p22 + qv * dt * c * c
    n01 = p01 + a * p12 + b * p02 + a * b * p22 + qv * dt * c * s
    n02 = p02 + a * p22
    n11 = p11 + 2.0 * b * p12 + b * b * p22 + qv * dt * s * s
    n12 = p12 + b * p22
    n22 = p22 + qw * dt
    return n00, n01, n02, n11, n12, n22


@njit(inline="always", **_JIT)
def joseph_scalar_sym(p00, p01, p02, p11, p12, p22, h0, h1, h2, r):
    """One scalar measurement ``h x`` with variance `r`: P <- A P A^T + r k k^T, A = I - k h."""
    g0 = p00 * h0 + p01 * h1 + p02 * h2  # g = P h^T
    g1 = p01 * h0 + p11 * h1 + p12 * h2
    g2 = p02 * h0 + p12 * h1 + p22 * h2
    s = h0 * g0 + h1 * g1 + h2 * g2 + r
    k0 = g0 / s
    k1 = g1 / s
    k2 = g2 / s
    # A = I - k h
    a00 = 1.0 - k0 * h0
    a01 = -k0 * h1
    a02 = -k0 * h2
    a10 = -k1 * h0
    a11 = 1.0 - k1 * h1
    a12 = -k1 * h2
    a20 = -k2 * h0
    a21 = -k2 * h1
    a22 = 1.0 - k2 * h2
    # B = A P (rows of A times the symmetric P)
    b00 = a00 * p00 + a01 * p01 + a02 * p02
    b01 = a00 * p01 + a01 * p11 + a02 * p12
    b02 = a00 * p02 + a01 * p12 + a02 * p22
    b10 = a10 * p00 + a11 * p01 + a12 * p02
    b11 = a10 * p01 + a11 * p11 + a12 * p12
    b12 = a10 * p02 + a11 * p12 + a12 * p22
    b20 = a20 * p00 + a21 * p01 + a22 * p02
    b21 = a20 * p01 + a21 * p11 + a22 * p12
    b22 = a20 * p02 + a21 * p12 + a22 * p22
    # B A^T + r k k^T, upper triangle
    n00 = b00 * a00 + b01 * a01 + b02 * a02 + r * k0 * k0
    n01 = b00 * a10 + b01 * a11 + b02 * a12 + r * k0 * k1
    n02 = b00 * a20 + b01 * a21 + b02 * a22 + r * k0 * k2
    n11 = b10 * a10 + b11 * a11 + b12 * a12 + r * k1 * k1
    n12 = b10 * a20 + b11 * a21 + b12 * a22 + r * k1 * k2
    n22 = b20 * a20 + b21 * a21 + b22 * a22 + r * k2 * k2
    return n00, n01, n02, n11, n12, n22


@njit(inline="always", **_JIT)
def fix_update_sym(p00, p01, p02, p11, p12, p22, e, n, tower_e, tower_n, range_sigma_m, bearing_sigma_rad):
    """Range-bearing fix from a tower at (tower_e, tower_n) seen from (e, n); needs r > 0."""
    de = tower_e - e
    dn = tower_n - n
    r2 = de * de + dn * dn
    r = math.sqrt(r2)
    p00, p01, p02, p11, p12, p22 = joseph_scalar_sym(
        p00, p01, p02, p11, p12, p22, -de / r, -dn / r, 0.0, range_sigma_m * range_sigma_m
    )
    return joseph_scalar_sym(
        p00, p01, p02, p11, p12, p22, dn / r2, -de / r2, -1.0, bearing_sigma_rad * bearing_sigma_rad
    )


@njit(inline="always", **_JIT)
def fix_in_range(e, n, tower_e, tower_n, range_m):
    """True when a fix is available: 1 m <= distance <= range_m (squared comparisons)."""
    de = tower_e - e
    dn = tower_n - n
    d2 = de * de + dn * dn
    return d2 <= range_m * range_m and d2 >= MIN_FIX_DISTANCE_M * MIN_FIX_DISTANCE_M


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
