"""The vehicle's EKF, one measurement at a time: dead-reckoning predict, a tower's range and bearing, a position fix.

One estimator for every simulated vehicle: the compiled Monte Carlo flight
(`mavplan.sim.batch_flight`, what ``mavplan verify`` flies), the SITL
stub's flight (`mavplan.sim.simulated_flight`), and the tower-fix source
that turns a set of tower measurements into one position fix for an
autopilot (`mavplan.sim.tower_fixes`).  The state and covariance are
arrays updated in place by compiled functions; `Estimator` holds them for
callers that step one flight from Python.

State ``x = [e_m, n_m, psi_rad]`` (docs/model.md "Estimator (EKF)"), P (3, 3).

* `predict`: ``x`` moves by the airspeed ``v`` along ``psi`` plus the known
  wind for ``dt``, turns by ``u dt``; ``P <- F P F^T + Q`` with F and Q of
  the model at the prior heading (`mavplan.model.estimation`), plus
  ``q_wind dt`` on each position variance (the known wind's uncertainty).
* `update_range_bearing`: a tower's range and relative bearing, linearised
  at the prior estimate, the bearing residual wrapped, as two scalar
  updates (R is diagonal; the second residual is corrected by the first
  update's state change, which makes the pair equal to the joint update).
  Skipped (returns False) where the estimate is within 1 m of the tower:
  the bearing is undefined there.
* `update_position`: a position fix ``z = (e, n)`` with a full 2 x 2
  covariance R; R is factored ``R = L L^T`` and the fix whitened,
  ``L^-1 z = L^-1 H x + w`` with unit white ``w``, which is two independent
  scalar updates.  Exact, since the measurement is linear.

Every scalar update is the Joseph form ``P <- A P A^T + r k k^T``,
``A = I - k h``: it stays symmetric positive definite when rounding makes
``k`` slightly suboptimal.  The tests prove the three against filterpy's
``ExtendedKalmanFilter`` / ``KalmanFilter`` to 1e-12.

With the scenario's airframe error sources the vehicle carries the
augmented EKF instead (`predict_augmented`, `update_range_bearing_augmented`,
`update_position_augmented`, `AugmentedEstimator`): the state of
`mavplan.model.augmented`, the same generic kernels the planner's rollout
runs, fixes as one joint Joseph update in which the consider states (b, k,
beta) are never corrected.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model.angles import wrap_pi_scalar
from ..model.augmented import (
    N_BELIEF,
    N_FIX_ROWS,
    N_MOVING_ROWS,
    X_E,
    X_N,
    X_PSI,
    AugmentedLayout,
    autopilot_belief,
    autopilot_gain,
    autopilot_predict,
    autopilot_velocity_gain,
    joseph_update,
    position_sigma,
    predict_cov_lead,
    process_model,
    relax_autopilot_velocity,
    velocity_relax_factor,
)
from ..model.augmented import fix_jacobian as fix_jacobian_aug
from ..model.augmented import initial_covariance as initial_covariance_aug
from ..model.estimation import MIN_FIX_DISTANCE_M, heading_terms, predict_state

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)

N_STATE = 3
WORK_ROWS = 3  # rows of the scratch array `work` (WORK_ROWS, n) the updates need


@njit(**_JIT)
def initial_covariance(sigma_m, heading_sigma_rad):
    """P0 (3, 3): isotropic position ``sigma_m`` [m], heading ``heading_sigma_rad`` [rad], uncorrelated
    (the model's, `mavplan.model.augmented.initial_covariance` without airframe error states)."""
    P = np.zeros((N_STATE, N_STATE))
    initial_covariance_aug(P, sigma_m, heading_sigma_rad, 0.0, 0.0, 0.0, -1, -1, -1)
    return P


@njit(**_JIT)
def predict(x, P, u, v, dt, qv, qw, wind_e, wind_n, q_wind, work):
    """One dead-reckoning step of ``dt`` [s] in place: turn rate ``u`` [rad/s], airspeed ``v`` [m/s],
    speed and gyro noise densities ``qv`` [m^2/s], ``qw`` [rad^2/s], known wind (``wind_e``,
    ``wind_n``) [m/s] with noise density ``q_wind`` [m^2/s] on each position axis.
    work (WORK_ROWS, n): scratch."""
    c = math.cos(x[X_PSI])
    s = math.sin(x[X_PSI])
    n = P.shape[0]
    # F = I + f e_psi^T, f = (-v dt s, v dt c, 0, ...):  F P F^T = P + f p^T + p f^T + p_psi f f^T,
    # p = P[:, psi] before the step; Q = G diag(qv, qw) G^T dt, G = [[c, 0], [s, 0], [0, 1]], and the
    # known wind's noise on the position
    f0, f1, q00, q01, q11 = heading_terms(c, s, v, dt, qv)
    p = work[0]
    for i in range(n):
        p[i] = P[i, X_PSI]
    pp = p[X_PSI]
    for j in range(n):
        P[X_E, j] += f0 * p[j]
        P[X_N, j] += f1 * p[j]
    for i in range(n):
        P[i, X_E] += p[i] * f0
        P[i, X_N] += p[i] * f1
    P[X_E, X_E] += f0 * f0 * pp + q00 + q_wind * dt
    P[X_E, X_N] += f0 * f1 * pp + q01
    P[X_N, X_E] += f0 * f1 * pp + q01
    P[X_N, X_N] += f1 * f1 * pp + q11 + q_wind * dt
    P[X_PSI, X_PSI] += qw * dt
    x[X_E], x[X_N], x[X_PSI] = predict_state(x[X_E], x[X_N], x[X_PSI], c, s, u, v, dt, wind_e, wind_n)


@njit(**_JIT)
def _scalar_update(x, P, h, r, y, work):
    """Joseph-form update with one scalar measurement ``h x + noise(r)``, residual ``y``, in place.
    work (WORK_ROWS, n): scratch rows g = P h^T, k, w."""
    n = x.shape[0]
    g = work[0]
    k = work[1]
    w = work[2]
    s = r
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * h[j]
        g[i] = acc
        s += h[i] * acc
    for i in range(n):
        k[i] = g[i] / s
    for i in range(n):
        x[i] += k[i] * y
    # M = P - k g^T (in P), w = M h^T, P <- M - w k^T + r k k^T
    for i in range(n):
        for j in range(n):
            P[i, j] -= k[i] * g[j]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * h[j]
        w[i] = acc
    for i in range(n):
        for j in range(n):
            P[i, j] += -w[i] * k[j] + r * k[i] * k[j]
    for i in range(n):  # symmetric by construction up to rounding: make it exactly so
        for j in range(i + 1, n):
            m = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = m
            P[j, i] = m


@njit(**_JIT)
def update_range_bearing(x, P, tower_e, tower_n, range_sigma_m, bearing_sigma_rad, z_range_m, z_bearing_rad,
                         h, work):
    """A tower's range [m] and relative bearing [rad] (z), in place; False (nothing done) where the
    estimate is within 1 m of the tower.  h (n,), work (WORK_ROWS, n): scratch."""
    de = tower_e - x[X_E]
    dn = tower_n - x[X_N]
    r2 = de * de + dn * dn
    if r2 < MIN_FIX_DISTANCE_M * MIN_FIX_DISTANCE_M:
        return False
    r = math.sqrt(r2)
    y_r = z_range_m - r
    y_b = wrap_pi_scalar(z_bearing_rad - wrap_pi_scalar(math.atan2(dn, de) - x[X_PSI]))
    # the bearing row of H at the prior
    hb0 = dn / r2
    hb1 = -de / r2
    for i in range(h.shape[0]):
        h[i] = 0.0
    h[X_E] = -de / r
    h[X_N] = -dn / r
    x_e0, x_n0, x_psi0 = x[X_E], x[X_N], x[X_PSI]
    _scalar_update(x, P, h, range_sigma_m * range_sigma_m, y_r, work)
    # the bearing residual at the prior, corrected by the range update's state change (joint update)
    y_b -= hb0 * (x[X_E] - x_e0) + hb1 * (x[X_N] - x_n0) - (x[X_PSI] - x_psi0)
    for i in range(h.shape[0]):
        h[i] = 0.0
    h[X_E] = hb0
    h[X_N] = hb1
    h[X_PSI] = -1.0
    _scalar_update(x, P, h, bearing_sigma_rad * bearing_sigma_rad, y_b, work)
    x[X_PSI] = wrap_pi_scalar(x[X_PSI])
    return True


@njit(**_JIT)
def update_position(x, P, z_e, z_n, r_ee, r_en, r_nn, h, work):
    """A position fix (z_e, z_n) [m] with covariance [[r_ee, r_en], [r_en, r_nn]] [m^2], in place.

    Whitened with R = L L^T (Cholesky): the rows of L^-1 H are two scalar measurements of unit
    variance.  h (n,), work (WORK_ROWS, n): scratch."""
    l00 = math.sqrt(r_ee)
    l10 = r_en / l00
    l11 = math.sqrt(r_nn - l10 * l10)
    # L^-1 = [[1/l00, 0], [-l10/(l00 l11), 1/l11]]
    a = 1.0 / l00
    b = -l10 / (l00 * l11)
    c = 1.0 / l11
    for i in range(h.shape[0]):
        h[i] = 0.0
    h[X_E] = a
    _scalar_update(x, P, h, 1.0, a * (z_e - x[X_E]), work)
    # linear and whitened: the second row is an independent measurement of the updated state
    h[X_E] = b
    h[X_N] = c
    _scalar_update(x, P, h, 1.0, b * (z_e - x[X_E]) + c * (z_n - x[X_N]), work)
    x[X_PSI] = wrap_pi_scalar(x[X_PSI])


@njit(inline="always", **_JIT)
def position_nees(de, dn, P):
    """2-D position NEES ``e^T P_pos^-1 e`` of the error (de, dn) [m]."""
    p00 = P[X_E, X_E]
    p01 = P[X_E, X_N]
    p11 = P[X_N, X_N]
    det = p00 * p11 - p01 * p01
    return (p11 * de * de - 2.0 * p01 * de * dn + p00 * dn * dn) / det


# ------------------------------------------------- the augmented EKF (airframe error sources)


@njit(**_JIT)
def predict_augmented(x, P, u, v, dt, qv, qw, wind_e, wind_n, q_wind, q_b, i_wind, i_scale, i_bias, i_vel,
                      relax_factor, F, Q, fp, col):
    """`predict` with the augmented state (mavplan.model.augmented's layout, indices -1 when absent):
    x moves by (1 + k) v along psi + beta plus the known wind and b (their estimates, 0 for the model's
    consider states) and the autopilot's velocity correction x[i_vel:i_vel + 2] (u's estimate, the
    correction its fixes taught it); P <- F P F^T + Q of docs/model.md "Airframe error sources"; then,
    with ``relax_factor < 1`` (a step of a gap), that correction and u's rows of P relax by it ("The
    autopilot's own velocity").  F, Q, fp (n, n), col (n, 2): scratch."""
    c = math.cos(x[X_PSI])
    s = math.sin(x[X_PSI])
    process_model(F, Q, c, s, v, dt, qv, qw, q_wind, q_b, i_wind, i_scale, i_bias, i_vel)
    predict_cov_lead(P, F, Q, N_MOVING_ROWS, fp, col)
    if i_vel >= 0:
        x[X_E] += x[i_vel] * dt
        x[X_N] += x[i_vel + 1] * dt
        if relax_factor < 1.0:
            relax_autopilot_velocity(P, i_vel, relax_factor)
            x[i_vel] *= relax_factor
            x[i_vel + 1] *= relax_factor
    k = x[i_scale] if i_scale >= 0 else 0.0
    beta = x[i_bias] if i_bias >= 0 else 0.0
    b_e = x[i_wind] if i_wind >= 0 else 0.0
    b_n = x[i_wind + 1] if i_wind >= 0 else 0.0
    air = (1.0 + k) * v * dt
    x[X_E] += air * math.cos(x[X_PSI] + beta) + (wind_e + b_e) * dt
    x[X_N] += air * math.sin(x[X_PSI] + beta) + (wind_n + b_n) * dt
    x[X_PSI] = wrap_pi_scalar(x[X_PSI] + u * dt)


@njit(**_JIT)
def update_range_bearing_augmented(x, P, tower_e, tower_n, range_sigma_m, bearing_sigma_rad, z_range_m,
                                   z_bearing_rad, i_bias, estimated, H, R, g, k, w, s):
    """A tower's range and relative bearing (the bearing from the nose, psi + beta) as one joint Joseph
    update of the augmented state, consider states (``estimated[i] == 0``) never corrected; False (nothing
    done) within 1 m of the tower.  H (2, n), R (2, 2), g, k, w (n, 2), s (2, 2): scratch."""
    de = tower_e - x[X_E]
    dn = tower_n - x[X_N]
    r2 = de * de + dn * dn
    if r2 < MIN_FIX_DISTANCE_M * MIN_FIX_DISTANCE_M:
        return False
    beta = x[i_bias] if i_bias >= 0 else 0.0
    y_r = z_range_m - math.sqrt(r2)
    y_b = wrap_pi_scalar(z_bearing_rad - wrap_pi_scalar(math.atan2(dn, de) - x[X_PSI] - beta))
    fix_jacobian_aug(H, x[X_E], x[X_N], tower_e, tower_n, i_bias)
    R[0, 0] = range_sigma_m * range_sigma_m
    R[0, 1] = 0.0
    R[1, 0] = 0.0
    R[1, 1] = bearing_sigma_rad * bearing_sigma_rad
    joseph_update(P, H, R, estimated, g, k, w, s)
    for i in range(x.shape[0]):
        x[i] += k[i, 0] * y_r + k[i, 1] * y_b
    x[X_PSI] = wrap_pi_scalar(x[X_PSI])
    return True


@njit(**_JIT)
def update_position_augmented(x, P, z_e, z_n, r_ee, r_en, r_nn, estimated, H, R, g, k, w, s, position_gain=-1.0,
                              velocity_gain=0.0, i_vel=-1):
    """A position fix (z_e, z_n) [m], covariance [[r_ee, r_en], [r_en, r_nn]], on the augmented state
    (one joint Joseph update, consider states never corrected); ``position_gain >= 0``: the autopilot's
    own gain on the position, and ``velocity_gain`` on its velocity correction at ``i_vel``
    (`mavplan.model.augmented.joseph_update`)."""
    H[:, :] = 0.0
    H[0, X_E] = 1.0
    H[1, X_N] = 1.0
    R[0, 0] = r_ee
    R[0, 1] = r_en
    R[1, 0] = r_en
    R[1, 1] = r_nn
    y_e = z_e - x[X_E]
    y_n = z_n - x[X_N]
    joseph_update(P, H, R, estimated, g, k, w, s, position_gain, velocity_gain, i_vel)
    for i in range(x.shape[0]):
        x[i] += k[i, 0] * y_e + k[i, 1] * y_n
    x[X_PSI] = wrap_pi_scalar(x[X_PSI])


class Estimator:
    """One vehicle's EKF, stepped from Python: `x`, `P` and the compiled updates above."""

    def __init__(self, x0, P0) -> None:
        self.x = np.array(x0, dtype=float)
        self.P = np.array(P0, dtype=float)
        if self.x.shape != (N_STATE,) or self.P.shape != (N_STATE, N_STATE):
            raise ValueError(f"x0 must be ({N_STATE},) and P0 ({N_STATE}, {N_STATE}), got {self.x.shape}, "
                             f"{self.P.shape}")
        self._h = np.zeros(N_STATE)
        self._work = np.zeros((WORK_ROWS, N_STATE))

    def predict(self, u_rad_s: float, speed_mps: float, dt_s: float, speed_psd: float, gyro_psd: float,
                wind_e_mps: float = 0.0, wind_n_mps: float = 0.0, wind_psd: float = 0.0) -> None:
        predict(self.x, self.P, u_rad_s, speed_mps, dt_s, speed_psd, gyro_psd, wind_e_mps, wind_n_mps, wind_psd,
                self._work)

    def range_bearing(self, tower_e_m: float, tower_n_m: float, range_sigma_m: float, bearing_sigma_rad: float,
                      range_m: float, bearing_rad: float) -> bool:
        """Fuse one tower fix; False where the estimate is within 1 m of the tower (skipped)."""
        return bool(update_range_bearing(self.x, self.P, tower_e_m, tower_n_m, range_sigma_m, bearing_sigma_rad,
                                         range_m, bearing_rad, self._h, self._work))

    def position(self, east_m: float, north_m: float, cov_m2) -> None:
        """Fuse one position fix with covariance cov_m2 (2, 2) [m^2]."""
        c = np.asarray(cov_m2, dtype=float)
        if c.shape != (2, 2) or not np.all(np.isfinite(c)) or c[0, 0] <= 0 or c[0, 0] * c[1, 1] <= c[0, 1] ** 2:
            raise ValueError(f"a position fix's covariance must be a finite positive definite (2, 2), got {c}")
        update_position(self.x, self.P, east_m, north_m, c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1],
                        self._h, self._work)

    @property
    def sigma_m(self) -> float:
        return float(position_sigma(self.P))


class AugmentedEstimator(Estimator):
    """The augmented EKF of one vehicle (airframe error sources, the autopilot's own gain), stepped from Python.

    ``layout`` (`mavplan.model.augmented.AugmentedLayout`) places b, k, beta after [e, n, psi]; x0 (3,)
    is the start, their estimates start at 0 with P0 = `initial_covariance_aug` of the sigmas.  With
    ``autopilot_velocity_psd > 0`` (set by the caller, [m^2/s^3]) a position fix is weighed by the
    autopilot's own belief `autopilot_belief` (`mavplan.model.augmented.autopilot_gain`, the fix's
    variance its covariance's largest eigenvalue), which each predict grows, and its velocity follows the
    fixes too (the layout's u, docs/model.md "The autopilot's own velocity"), relaxing in a gap."""

    def __init__(self, x0, layout: AugmentedLayout, sigma0_m: float, heading_sigma0_rad: float,
                 wind_error_sigma_mps: float, scale_sigma: float, bias_sigma_rad: float) -> None:
        n = layout.n_state
        self.layout = layout
        self.x = np.zeros(n)
        self.x[:N_STATE] = np.asarray(x0, dtype=float)
        self.P = np.zeros((n, n))
        initial_covariance_aug(self.P, sigma0_m, heading_sigma0_rad, wind_error_sigma_mps, scale_sigma,
                               bias_sigma_rad, layout.i_wind, layout.i_scale, layout.i_bias)
        self._estimated = np.ascontiguousarray(layout.estimated)
        self._F, self._Q, self._fp = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
        self._col = np.zeros((n, N_MOVING_ROWS))
        self._H, self._R = np.zeros((N_FIX_ROWS, n)), np.zeros((N_FIX_ROWS, N_FIX_ROWS))
        self._g, self._k, self._w = (np.zeros((n, N_FIX_ROWS)) for _ in range(3))
        self._s = np.zeros((N_FIX_ROWS, N_FIX_ROWS))
        self.wind_error_psd = 0.0  # q_b [m^2/s^3]: set by the caller (SimulatedFlight) from the params
        self.autopilot_velocity_psd = 0.0  # [m^2/s^3]: `weigh_fixes_by_belief`; 0: the optimal gain
        self.autopilot_belief = np.full(N_BELIEF, -1.0)
        self.autopilot_hold_var = 0.0  # [m^2]: `weigh_fixes_by_belief`; 0: the belief grows without limit
        self._sigma0_m = float(sigma0_m)
        self._fix_interval_steps = 1  # `weigh_fixes_by_belief`: a gap is a step this many after the last fix
        self._steps_since_fix = 1

    def weigh_fixes_by_belief(self, velocity_psd: float, fix_interval_steps: int = 1, hold_var: float = 0.0) -> None:
        """From launch on, weigh position fixes by the autopilot's own belief, whose velocity is a random walk
        of density `velocity_psd` [m^2/s^3] (docs/model.md "The autopilot's own gain") and whose position
        variance stops at `hold_var` [m^2] in a gap (0: nowhere); a step `fix_interval_steps` or more after
        the last position fix is a gap (its velocity correction relaxes)."""
        self.autopilot_velocity_psd = float(velocity_psd)
        self.autopilot_hold_var = float(hold_var)
        autopilot_belief(self.autopilot_belief, self._sigma0_m, self.autopilot_velocity_psd)
        self._fix_interval_steps = self._steps_since_fix = max(int(fix_interval_steps), 1)

    def predict(self, u_rad_s: float, speed_mps: float, dt_s: float, speed_psd: float, gyro_psd: float,
                wind_e_mps: float = 0.0, wind_n_mps: float = 0.0, wind_psd: float = 0.0) -> None:
        lay = self.layout
        gap = self._steps_since_fix >= self._fix_interval_steps
        predict_augmented(self.x, self.P, u_rad_s, speed_mps, dt_s, speed_psd, gyro_psd, wind_e_mps, wind_n_mps,
                          wind_psd, self.wind_error_psd, lay.i_wind, lay.i_scale, lay.i_bias, lay.i_vel,
                          velocity_relax_factor(dt_s) if gap else 1.0, self._F, self._Q, self._fp, self._col)
        self._steps_since_fix += 1
        autopilot_predict(self.autopilot_belief, self.autopilot_velocity_psd, dt_s,
                          self.autopilot_hold_var if gap else 0.0)

    def range_bearing(self, tower_e_m: float, tower_n_m: float, range_sigma_m: float, bearing_sigma_rad: float,
                      range_m: float, bearing_rad: float) -> bool:
        return bool(update_range_bearing_augmented(
            self.x, self.P, tower_e_m, tower_n_m, range_sigma_m, bearing_sigma_rad, range_m, bearing_rad,
            self.layout.i_bias, self._estimated, self._H, self._R, self._g, self._k, self._w, self._s))

    def position(self, east_m: float, north_m: float, cov_m2) -> None:
        c = np.asarray(cov_m2, dtype=float)
        if c.shape != (2, 2) or not np.all(np.isfinite(c)) or c[0, 0] <= 0 or c[0, 0] * c[1, 1] <= c[0, 1] ** 2:
            raise ValueError(f"a position fix's covariance must be a finite positive definite (2, 2), got {c}")
        gain, velocity_gain = -1.0, 0.0
        if self.autopilot_belief[0] >= 0.0:
            a2 = float(np.linalg.eigvalsh(0.5 * (c + c.T))[-1])
            velocity_gain = autopilot_velocity_gain(self.autopilot_belief, a2)
            gain = autopilot_gain(self.autopilot_belief, a2)
        update_position_augmented(self.x, self.P, east_m, north_m, c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1],
                                  self._estimated, self._H, self._R, self._g, self._k, self._w, self._s, gain,
                                  velocity_gain, self.layout.i_vel)
        self._steps_since_fix = 0
