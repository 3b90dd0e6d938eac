"""The flying vehicle: truth with drift, tower fixes, an on-board EKF, guidance on the estimate.

One flight, step by step (MODEL.md "One step, in order", with a truth that
the model does not see):

* **Truth** ``(e, n, psi)``: the Dubins car of MODEL.md flown with the
  commanded turn rate ``u``, plus the noise the estimator models (speed
  error and gyro error, white, with spectral densities ``q_v`` and ``q_w``:
  per step the distance flown is ``v dt + sqrt(q_v dt) N(0,1)`` and the
  heading turns by ``u dt + sqrt(q_w dt) N(0,1)``), plus optional drift the
  planner does not know about (`Drift`: a gyro bias, a steady wind).  The
  true start is ``S`` plus a draw from ``P0``; the vehicle believes it
  starts exactly at ``S``.
* **Fixes**: tower ``j`` gives a fix when the *true* position is within its
  range (and >= 1 m from it), at most one every ``fix_interval_steps``;
  the measured range and relative bearing are the true ones plus
  ``N(0, range_sigma_m^2)`` and ``N(0, bearing_sigma_rad^2)``.
* **Estimator**: dead-reckoning predict with MODEL.md's F and Q at the
  estimate (the vehicle believes it flies at ``v`` with turn rate ``u``),
  range/bearing update with the bearing residual wrapped, Joseph form.
* **Guidance**: rabbit-carrot (`mavplan.model.guidance.carrot_turn_rate`)
  on the *estimate*, switching to the next mission item inside that item's
  acceptance radius (NAV_WAYPOINT param2) or past its end, like an
  autopilot.  The vehicle believes it has arrived when its estimate is
  within the last item's acceptance radius of ``G``; then it does what the
  last item says (`FlightPlan`): loiter circles ``G``, land stops, a plain
  waypoint ends the mission and the vehicle keeps circling ``G``.

The truth, the fixes and the guidance are compiled numba functions written
once (`truth_move`, `measure_fixes`, `guidance_command`) and shared by two
estimators: `SimulatedFlight` (the SITL stub's vehicle) runs filterpy's
``ExtendedKalmanFilter``; `fly_batch` (what ``mavplan verify`` runs)
inlines the same EKF as compiled scalar code and flies many flights over a
``prange``.  The tests prove both give the same estimate and covariance on
the same flight.

Noise is counter-based: every draw is a pure function of the flight's
64-bit key, the step and a slot (`normal_draw`: SplitMix64 of ``key +
counter * golden``, Box-Muller), so a flight is the same whatever thread,
chunk or process flies it, and both estimators see the same draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numba import njit, prange

from mavplan.errors import ScenarioError
from mavplan.mission_item import MissionItem
from mavplan.model.angles import wrap_pi_scalar
from mavplan.model.estimation import (
    MIN_FIX_DISTANCE_M,
    fix_in_range,
    joseph_scalar_sym,
    position_sigma_sym,
    predict_sym_cs,
    process_jacobian,
    process_noise,
)
from mavplan.model.guidance import carrot_turn_rate, path_arrays
from mavplan.model.params import ModelParams

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)

# how the mission ends (FlightPlan.end_kind)
END_WAYPOINT = 0
END_LOITER = 1
END_LAND = 2
END_NAMES = {END_WAYPOINT: "waypoint", END_LOITER: "loiter", END_LAND: "land"}

# flight phases
PHASE_ENROUTE = 0
PHASE_CIRCLING = 1  # arrived: circling G (loiter end, or a waypoint end)
PHASE_LANDED = 2

CMD_WAYPOINT = 16
CMD_LOITER_UNLIM = 17
CMD_LOITER_TURNS = 18
CMD_LOITER_TIME = 19
CMD_LAND = 21
CMD_TAKEOFF = 22
CMD_LOITER_TO_ALT = 31
_LOITERS = (CMD_LOITER_UNLIM, CMD_LOITER_TURNS, CMD_LOITER_TIME, CMD_LOITER_TO_ALT)
_GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
MAX_PLAN_POINTS = 10_000
MAX_TOWERS = 10_000

# cfg vector of the compiled kernels
(C_V, C_UMAX, C_DT, C_GAIN, C_CARROT, C_QV, C_QW, C_SIG0, C_HSIG0, C_GOAL_E, C_GOAL_N, C_GOAL_R,
 C_BIAS, C_WIND_E, C_WIND_N, C_NOISE, C_LOITER_R, C_START_E, C_START_N, C_START_PSI) = range(20)
N_CFG = 20
# int config vector
I_END, I_MAX_STEPS, I_FIX_INTERVAL = range(3)
N_ICFG = 3

# record columns of `fly_record`
(R_TRUE_E, R_TRUE_N, R_TRUE_PSI, R_EST_E, R_EST_N, R_EST_PSI,
 R_P00, R_P01, R_P02, R_P11, R_P12, R_P22, R_U) = range(13)
N_REC = 13
# record int columns: segment, phase, fixes
N_REC_I = 3

# outputs of fly_batch, float columns per flight
(O_GOAL_MISS, O_MAX_TRUE_ERR, O_MAX_SIGMA, O_FINAL_TRUE_ERR, O_FINAL_SIGMA, O_FINAL_NEES) = range(6)
N_OUT_F = 6
# int columns per flight
(O_ARRIVAL_STEP, O_STEPS, O_FIXES, O_EXCEED3) = range(4)
N_OUT_I = 4

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_INIT_SALT = np.uint64(0xD1B54A32D192ED03)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_ONE = np.uint64(1)
_TWO = np.uint64(2)


# ------------------------------------------------------------------ noise


@njit(inline="always", **_JIT)
def _splitmix(z):
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit(inline="always", **_JIT)
def _uniform(key, counter):
    """U(0, 1] from SplitMix64 at position `counter` of the stream `key`."""
    z = _splitmix(key + (counter + _ONE) * _GOLDEN)
    return (np.float64(z >> _S11) + 1.0) * (1.0 / 9007199254740992.0)


@njit(**_JIT)
def normal_draw(key, counter):
    """A standard normal draw, a pure function of (key uint64, counter int64 >= 0)."""
    c = np.uint64(counter) * _TWO
    u1 = _uniform(key, c)
    u2 = _uniform(key, c + _ONE)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(inline="always", **_JIT)
def _slot(t, n_towers, slot):
    """Counter of draw `slot` at step `t`: slots 0, 1 process noise, 2 + 2j, 3 + 2j tower j."""
    return t * (2 + 2 * n_towers) + slot


@njit(**_JIT)
def initial_truth(key, cfg):
    """True start (e, n, psi): S plus a draw from P0 (scaled by cfg[C_NOISE])."""
    k = key ^ _INIT_SALT
    scale = cfg[C_NOISE]
    e = cfg[C_START_E] + scale * cfg[C_SIG0] * normal_draw(k, 0)
    n = cfg[C_START_N] + scale * cfg[C_SIG0] * normal_draw(k, 1)
    psi = wrap_pi_scalar(cfg[C_START_PSI] + scale * cfg[C_HSIG0] * normal_draw(k, 2))
    return e, n, psi


# ------------------------------------------------------------ truth, fixes


@njit(**_JIT)
def truth_move(e, n, psi, u, t_next, key, n_towers, cfg):
    """Truth from step t_next - 1 to t_next with commanded turn rate `u` [rad/s]."""
    dt = cfg[C_DT]
    scale = cfg[C_NOISE]
    dist = cfg[C_V] * dt + scale * math.sqrt(cfg[C_QV] * dt) * normal_draw(key, _slot(t_next, n_towers, 0))
    dpsi = (u + cfg[C_BIAS]) * dt + scale * math.sqrt(cfg[C_QW] * dt) * normal_draw(key, _slot(t_next, n_towers, 1))
    e2 = e + dist * math.cos(psi) + cfg[C_WIND_E] * dt
    n2 = n + dist * math.sin(psi) + cfg[C_WIND_N] * dt
    return e2, n2, wrap_pi_scalar(psi + dpsi)


@njit(**_JIT)
def measure_fixes(e, n, psi, t, key, towers, last_fix, fix_interval, noise_scale, out_tower, out_z):
    """Fixes available at true state (e, n, psi) at step t; returns how many.

    Writes tower indices to out_tower (T,) and measured [range_m, bearing_rad]
    to out_z (T, 2), in tower order; updates last_fix (T,) int64.
    """
    count = 0
    n_towers = towers.shape[0]
    for j in range(n_towers):
        if t - last_fix[j] < fix_interval:
            continue
        te = towers[j, 0]
        tn = towers[j, 1]
        if not fix_in_range(e, n, te, tn, towers[j, 2]):
            continue
        de = te - e
        dn = tn - n
        r = math.sqrt(de * de + dn * dn) + noise_scale * towers[j, 3] * normal_draw(key, _slot(t, n_towers, 2 + 2 * j))
        b = math.atan2(dn, de) - psi + noise_scale * towers[j, 4] * normal_draw(key, _slot(t, n_towers, 3 + 2 * j))
        out_tower[count] = j
        out_z[count, 0] = r
        out_z[count, 1] = wrap_pi_scalar(b)
        last_fix[j] = t
        count += 1
    return count


# ----------------------------------------------------------------- guidance


@njit(**_JIT)
def advance_segment(e, n, path_e, path_n, seg_len, accept_m, seg):
    """Switch past every point reached at (e, n): inside its acceptance radius or projected past it.

    accept_m[i] is the acceptance radius of point i.  Never advances past the
    last segment (the one that ends at G).
    """
    last = path_e.shape[0] - 2
    while seg < last:
        ax = path_e[seg]
        ay = path_n[seg]
        bx = path_e[seg + 1]
        by = path_n[seg + 1]
        length = seg_len[seg]
        s = 0.0
        if length > 0.0:
            s = ((e - ax) * (bx - ax) + (n - ay) * (by - ay)) / length
            if s > length:
                s = length
        r = accept_m[seg + 1]
        if s >= length or (e - bx) * (e - bx) + (n - by) * (n - by) <= r * r:
            seg += 1
        else:
            break
    return seg


@njit(**_JIT)
def circle_turn_rate(e, n, psi, ce, cn, radius_m, clockwise, cfg):
    """Turn rate [rad/s] that flies a circle of `radius_m` about (ce, cn).

    Vector-field loiter: the desired course is the circle's tangent turned
    towards the circle by ``atan(k (d - R))``, ``k = 4 / R`` (d: distance
    from the centre); at ``d >> R`` it points at the centre.
    """
    d = math.sqrt((e - ce) ** 2 + (n - cn) ** 2)
    gamma = math.atan2(n - cn, e - ce)
    turn_in = math.pi / 2.0 + math.atan(4.0 * (d - radius_m) / radius_m)
    psi_d = gamma - turn_in if clockwise else gamma + turn_in
    u = cfg[C_GAIN] * wrap_pi_scalar(psi_d - psi)
    u_max = cfg[C_UMAX]
    if u > u_max:
        u = u_max
    elif u < -u_max:
        u = -u_max
    return u


@njit(**_JIT)
def guidance_command(e, n, psi, phase, seg, path_e, path_n, seg_len, accept_m, cfg, icfg):
    """Turn-rate command [rad/s] and new (phase, seg, arrived_now) at the estimate (e, n, psi).

    Arrival (the vehicle *believes* it is at G): the estimate is within
    accept_m[-1] of G while en route.  Then the phase becomes CIRCLING
    (waypoint and loiter ends) or LANDED (land end).
    """
    arrived_now = False
    if phase == PHASE_ENROUTE:
        g = path_e.shape[0] - 1
        r = accept_m[g]
        if (e - path_e[g]) ** 2 + (n - path_n[g]) ** 2 <= r * r:
            arrived_now = True
            phase = PHASE_LANDED if icfg[I_END] == END_LAND else PHASE_CIRCLING
            seg = path_e.shape[0] - 2
    if phase == PHASE_ENROUTE:
        seg = advance_segment(e, n, path_e, path_n, seg_len, accept_m, seg)
        u, seg = carrot_turn_rate(e, n, psi, path_e, path_n, seg_len, seg, cfg[C_CARROT], 0.0,
                                  cfg[C_GAIN], cfg[C_UMAX])
        return u, phase, seg, arrived_now
    if phase == PHASE_CIRCLING:
        g = path_e.shape[0] - 1
        radius = cfg[C_LOITER_R]
        u = circle_turn_rate(e, n, psi, path_e[g], path_n[g], abs(radius), radius > 0.0, cfg)
        return u, phase, seg, arrived_now
    return 0.0, phase, seg, arrived_now


# ------------------------------------------------------- compiled estimator


@njit(inline="always", **_JIT)
def _scalar_update(p00, p01, p02, p11, p12, p22, h0, h1, h2, r, y):
    """Scalar Kalman update with residual `y`: returns the state correction and the Joseph-updated P."""
    g0 = p00 * h0 + p01 * h1 + p02 * h2
    g1 = p01 * h0 + p11 * h1 + p12 * h2
    g2 = p02 * h0 + p12 * h1 + p22 * h2
    s = h0 * g0 + h1 * g1 + h2 * g2 + r
    dx0 = g0 / s * y
    dx1 = g1 / s * y
    dx2 = g2 / s * y
    p00, p01, p02, p11, p12, p22 = joseph_scalar_sym(p00, p01, p02, p11, p12, p22, h0, h1, h2, r)
    return dx0, dx1, dx2, p00, p01, p02, p11, p12, p22


@njit(**_JIT)
def ekf_fix_update(xe, xn, xp, p00, p01, p02, p11, p12, p22, te, tn, range_sigma, bearing_sigma, z_r, z_b):
    """EKF update with one range/bearing fix (z_r [m], z_b [rad]) from a tower at (te, tn).

    The joint 2-D update linearised at the prior estimate, computed as two
    scalar updates (R is diagonal): the second residual is corrected by
    ``H_b dx`` of the first, which makes it equal to the joint update.
    """
    de = te - xe
    dn = tn - xn
    r2 = de * de + dn * dn
    r = math.sqrt(r2)
    y_r = z_r - r
    y_b = wrap_pi_scalar(z_b - wrap_pi_scalar(math.atan2(dn, de) - xp))
    hr0 = -de / r
    hr1 = -dn / r
    hb0 = dn / r2
    hb1 = -de / r2
    d0, d1, d2, p00, p01, p02, p11, p12, p22 = _scalar_update(
        p00, p01, p02, p11, p12, p22, hr0, hr1, 0.0, range_sigma * range_sigma, y_r)
    y_b -= hb0 * d0 + hb1 * d1 - d2
    e0, e1, e2, p00, p01, p02, p11, p12, p22 = _scalar_update(
        p00, p01, p02, p11, p12, p22, hb0, hb1, -1.0, bearing_sigma * bearing_sigma, y_b)
    return xe + d0 + e0, xn + d1 + e1, wrap_pi_scalar(xp + d2 + e2), p00, p01, p02, p11, p12, p22


@njit(inline="always", **_JIT)
def estimate_can_use_fix(xe, xn, te, tn):
    """A fix is used only where the *estimate* is at least 1 m from the tower.

    The measurement model linearised at an estimate on top of the tower
    divides by zero (bearing undefined); the true position being 1 m away
    (`measure_fixes`) does not protect the estimate.  The fix is skipped.
    """
    de = te - xe
    dn = tn - xn
    return de * de + dn * dn >= MIN_FIX_DISTANCE_M * MIN_FIX_DISTANCE_M


@njit(inline="always", **_JIT)
def _nees2(de, dn, p00, p01, p11):
    det = p00 * p11 - p01 * p01
    return (p11 * de * de - 2.0 * p01 * de * dn + p00 * dn * dn) / det


@njit(**_JIT)
def _fly(key, path_e, path_n, seg_len, accept_m, towers, cfg, icfg, stop_at_arrival,
         out_f, out_i, nees_row, record, rec_f, rec_i):
    """One flight of the compiled vehicle.  Fills out_f (N_OUT_F,), out_i (N_OUT_I,), and
    nees_row (max_steps + 1,) with the 2-D position NEES per step (NaN after the end);
    when `record`, rows of rec_f (>= max_steps + 1, N_REC) and rec_i (.., N_REC_I)."""
    n_towers = towers.shape[0]
    max_steps = icfg[I_MAX_STEPS]
    fix_interval = icfg[I_FIX_INTERVAL]
    noise = cfg[C_NOISE]
    v = cfg[C_V]
    dt = cfg[C_DT]
    qv = cfg[C_QV]
    qw = cfg[C_QW]
    last_fix = np.empty(n_towers, dtype=np.int64)
    for j in range(n_towers):
        last_fix[j] = -fix_interval
    fix_tower = np.empty(n_towers, dtype=np.int64)
    fix_z = np.empty((n_towers, 2))
    ge = path_e[path_e.shape[0] - 1]
    gn = path_n[path_n.shape[0] - 1]

    te, tn, tp = initial_truth(key, cfg)
    xe = cfg[C_START_E]
    xn = cfg[C_START_N]
    xp = cfg[C_START_PSI]
    p00 = cfg[C_SIG0] * cfg[C_SIG0]
    p11 = p00
    p22 = cfg[C_HSIG0] * cfg[C_HSIG0]
    p01 = 0.0
    p02 = 0.0
    p12 = 0.0
    phase = PHASE_ENROUTE
    seg = 0
    arrival = -1
    max_err = 0.0
    max_sigma = 0.0
    exceed = 0
    total_fixes = 0
    goal_miss = math.nan
    final_err = math.nan
    final_sigma = math.nan
    final_nees = math.nan
    for k in range(nees_row.shape[0]):
        nees_row[k] = math.nan
    t = 0
    u = 0.0
    while True:
        # fixes at this step's true position
        n_fix = measure_fixes(te, tn, tp, t, key, towers, last_fix, fix_interval, noise, fix_tower, fix_z)
        used = 0
        for q in range(n_fix):
            j = fix_tower[q]
            if not estimate_can_use_fix(xe, xn, towers[j, 0], towers[j, 1]):
                continue
            xe, xn, xp, p00, p01, p02, p11, p12, p22 = ekf_fix_update(
                xe, xn, xp, p00, p01, p02, p11, p12, p22, towers[j, 0], towers[j, 1], towers[j, 3], towers[j, 4],
                fix_z[q, 0], fix_z[q, 1])
            used += 1
        total_fixes += used
        # statistics after this step's fixes
        de = te - xe
        dn = tn - xn
        err = math.sqrt(de * de + dn * dn)
        sigma = position_sigma_sym(p00, p01, p11)
        nees = _nees2(de, dn, p00, p01, p11)
        nees_row[t] = nees
        if err > max_err:
            max_err = err
        if sigma > max_sigma:
            max_sigma = sigma
        if err > 3.0 * sigma:
            exceed += 1
        # guidance on the estimate (also decides arrival)
        u, phase, seg, arrived_now = guidance_command(xe, xn, xp, phase, seg, path_e, path_n, seg_len, accept_m,
                                                      cfg, icfg)
        if record:
            rec_f[t, R_TRUE_E] = te
            rec_f[t, R_TRUE_N] = tn
            rec_f[t, R_TRUE_PSI] = tp
            rec_f[t, R_EST_E] = xe
            rec_f[t, R_EST_N] = xn
            rec_f[t, R_EST_PSI] = xp
            rec_f[t, R_P00] = p00
            rec_f[t, R_P01] = p01
            rec_f[t, R_P02] = p02
            rec_f[t, R_P11] = p11
            rec_f[t, R_P12] = p12
            rec_f[t, R_P22] = p22
            rec_f[t, R_U] = u
            rec_i[t, 0] = seg
            rec_i[t, 1] = phase
            rec_i[t, 2] = used
        if arrived_now:
            arrival = t
            goal_miss = math.sqrt((te - ge) ** 2 + (tn - gn) ** 2)
            final_err = err
            final_sigma = sigma
            final_nees = nees
            if stop_at_arrival:
                break
        if t >= max_steps or phase == PHASE_LANDED:
            break
        # t -> t + 1: predict at the estimate, the truth moves
        c = math.cos(xp)
        s = math.sin(xp)
        p00, p01, p02, p11, p12, p22 = predict_sym_cs(p00, p01, p02, p11, p12, p22, c, s, v, dt, qv, qw)
        xe += v * dt * c
        xn += v * dt * s
        xp = wrap_pi_scalar(xp + u * dt)
        t += 1
        te, tn, tp = truth_move(te, tn, tp, u, t, key, n_towers, cfg)
    out_f[O_GOAL_MISS] = goal_miss
    out_f[O_MAX_TRUE_ERR] = max_err
    out_f[O_MAX_SIGMA] = max_sigma
    out_f[O_FINAL_TRUE_ERR] = final_err
    out_f[O_FINAL_SIGMA] = final_sigma
    out_f[O_FINAL_NEES] = final_nees
    out_i[O_ARRIVAL_STEP] = arrival
    out_i[O_STEPS] = t
    out_i[O_FIXES] = total_fixes
    out_i[O_EXCEED3] = exceed
    return t


@njit(parallel=True, **_JIT)
def _fly_batch_kernel(keys, path_e, path_n, seg_len, accept_m, towers, cfg, icfg, out_f, out_i, nees):
    rec_f = np.empty((0, N_REC))
    rec_i = np.empty((0, N_REC_I), dtype=np.int64)
    for k in prange(keys.shape[0]):
        _fly(keys[k], path_e, path_n, seg_len, accept_m, towers, cfg, icfg, True,
             out_f[k], out_i[k], nees[k], False, rec_f, rec_i)


@njit(**_JIT)
def _fly_record_kernel(key, path_e, path_n, seg_len, accept_m, towers, cfg, icfg, stop_at_arrival,
                       out_f, out_i, nees, rec_f, rec_i):
    return _fly(key, path_e, path_n, seg_len, accept_m, towers, cfg, icfg, stop_at_arrival,
                out_f, out_i, nees, True, rec_f, rec_i)


# ------------------------------------------------------------ the values


@dataclass(frozen=True)
class Drift:
    """Drift the planner does not know about (zero by default), and a noise switch.

    gyro_bias_rad_s  added to the true turn rate [rad/s]
    wind_e_mps, wind_n_mps  steady wind velocity (where the air goes) [m/s]
    noise_scale      1 = the scenario's noise model; 0 = no noise at all
                     (initial error, dead-reckoning noise and fix noise off)
    """

    gyro_bias_rad_s: float = 0.0
    wind_e_mps: float = 0.0
    wind_n_mps: float = 0.0
    noise_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("gyro_bias_rad_s", "wind_e_mps", "wind_n_mps", "noise_scale"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ScenarioError(f"drift {name} must be a finite number, got {value!r}")
        if abs(self.gyro_bias_rad_s) > 1.0 or math.hypot(self.wind_e_mps, self.wind_n_mps) > 100.0:
            raise ScenarioError("drift out of range: |gyro bias| <= 57 deg/s and wind <= 100 m/s")
        if not 0.0 <= self.noise_scale <= 10.0:
            raise ScenarioError(f"drift noise_scale must be in [0, 10], got {self.noise_scale}")

    @classmethod
    def from_user(cls, gyro_bias_deg_per_s: float = 0.0, wind_mps: float = 0.0, wind_deg: float = 0.0,
                  noise_scale: float = 1.0) -> Drift:
        """From the CLI's units: bias [deg/s]; wind speed [m/s] and the compass direction
        it blows FROM [deg] (meteorological convention, as a METAR gives it)."""
        for name, value in (("--gyro-bias-deg-per-s", gyro_bias_deg_per_s), ("--wind-mps", wind_mps),
                            ("--wind-deg", wind_deg)):
            if not math.isfinite(value):
                raise ScenarioError(f"{name} must be a finite number, got {value}")
        if wind_mps < 0:
            raise ScenarioError(f"--wind-mps must be >= 0, got {wind_mps}")
        to_rad = math.radians(wind_deg + 180.0)  # where the air goes, compass
        return cls(gyro_bias_rad_s=math.radians(gyro_bias_deg_per_s), wind_e_mps=wind_mps * math.sin(to_rad),
                   wind_n_mps=wind_mps * math.cos(to_rad), noise_scale=noise_scale)


@dataclass(frozen=True, eq=False)
class FlightPlan:
    """The mission as the vehicle flies it: the polyline S, W1..WK, G and how it ends.

    path_e, path_n (P,) [m]: S then every navigation item's position
    seg_len_m (P-1,) [m]; accept_m (P,) acceptance radius of each point [m]
    item_seq (P,) int: the mission seq of each point (S: -1)
    takeoff_seq: seq of the NAV_TAKEOFF item (reached at launch) or -1
    end_kind: END_WAYPOINT / END_LOITER / END_LAND
    loiter_radius_m: circle radius at G, positive = clockwise [m]
    n_items: items in the mission (MISSION_CURRENT total)
    """

    path_e: np.ndarray
    path_n: np.ndarray
    seg_len_m: np.ndarray
    accept_m: np.ndarray
    item_seq: np.ndarray
    takeoff_seq: int
    end_kind: int
    loiter_radius_m: float
    n_items: int

    @property
    def n_points(self) -> int:
        return int(self.path_e.shape[0])

    @property
    def goal_en(self) -> tuple[float, float]:
        return float(self.path_e[-1]), float(self.path_n[-1])

    @property
    def waypoints_en(self) -> np.ndarray:
        """(K, 2): the points between S and G."""
        return np.stack([self.path_e[1:-1], self.path_n[1:-1]], axis=1)


def flight_plan_from_items(items: Sequence[MissionItem], scenario) -> FlightPlan:
    """The polyline the vehicle flies from the mission items, in the scenario's local frame.

    S is the scenario's start (the vehicle launches there, airborne, on the
    start heading: NAV_TAKEOFF counts as reached at launch and is not a
    point, the way ArduPlane climbs out on its current heading).  A
    NAV_WAYPOINT at seq 0 in an absolute-altitude frame is ArduPilot's home,
    not a point (PX4 missions have no home item).  Every NAV_WAYPOINT, loiter and NAV_LAND in a global
    frame is a point, up to the first loiter or land, which ends the mission;
    other commands (DO_*, ...) are skipped.  The acceptance radius is param2,
    or ``guidance.switch_radius_m`` where param2 is 0.  At the last point
    (where the vehicle believes it has arrived) it is param2 of a
    NAV_WAYPOINT, the loiter radius of a loiter if smaller than
    ``goal.radius_m`` (arrived on reaching the circle), else ``goal.radius_m``.
    """
    if len(items) > MAX_PLAN_POINTS:
        raise ScenarioError(f"mission has {len(items)} items, more than the {MAX_PLAN_POINTS} the vehicle flies")
    pts_e = [scenario.start_east_m]
    pts_n = [scenario.start_north_m]
    accept = [0.0]
    seqs = [-1]
    takeoff = -1
    end_kind = END_WAYPOINT
    loiter_r = scenario.vehicle.min_turn_radius_m
    last_cmd = None
    for it in items:
        if it.seq == 0 and it.command == CMD_WAYPOINT and it.frame in (0, 5):
            continue  # ArduPilot's home at seq 0 (absolute altitude); a PX4 mission has none
        if it.command == CMD_TAKEOFF:
            if takeoff < 0 and len(seqs) == 1:
                takeoff = it.seq
            continue
        if it.command not in (CMD_WAYPOINT, CMD_LAND) + _LOITERS:
            continue
        if it.frame not in _GLOBAL_FRAMES:
            raise ScenarioError(f"mission item {it.seq}: frame {it.frame} is not a global frame")
        e, n = scenario.origin.en_from_latlon(it.x / 1e7, it.y / 1e7)
        pts_e.append(float(e))
        pts_n.append(float(n))
        accept.append(float(it.param2) if it.command == CMD_WAYPOINT and it.param2 > 0 else
                      scenario.guidance.switch_radius_m)
        seqs.append(it.seq)
        last_cmd = it
        if it.command in _LOITERS:
            end_kind = END_LOITER
            radius = it.param2 if it.command == CMD_LOITER_TO_ALT else it.param3  # common.xml
            if radius and math.isfinite(radius) and abs(radius) >= 1.0:
                loiter_r = float(radius)
            break
        if it.command == CMD_LAND:
            end_kind = END_LAND
            break
    if last_cmd is None:
        raise ScenarioError("mission has no navigation item (NAV_WAYPOINT, loiter or NAV_LAND) to fly to")
    if last_cmd.command == CMD_WAYPOINT and last_cmd.param2 > 0:
        accept[-1] = float(last_cmd.param2)
    elif end_kind == END_LOITER:
        accept[-1] = min(scenario.goal_radius_m, abs(loiter_r))  # arrived on reaching the loiter circle
    else:
        accept[-1] = scenario.goal_radius_m
    w = np.stack([pts_e[1:-1], pts_n[1:-1]], axis=1) if len(pts_e) > 2 else np.zeros((0, 2))
    path_e, path_n, seg_len = path_arrays((pts_e[0], pts_n[0]), w, (pts_e[-1], pts_n[-1]))
    return FlightPlan(path_e=path_e, path_n=path_n, seg_len_m=seg_len, accept_m=np.array(accept),
                      item_seq=np.array(seqs, dtype=np.int64), takeoff_seq=takeoff, end_kind=end_kind,
                      loiter_radius_m=loiter_r, n_items=len(items))


def flight_plan_from_waypoints(params: ModelParams, waypoints_en, end_kind: int = END_WAYPOINT,
                               loiter_radius_m: float | None = None) -> FlightPlan:
    """The planner's own polyline S, W1..WK, G (no mission items): acceptance radii as the planner
    switches (switch_radius_m), goal_radius_m at G."""
    w = np.asarray(waypoints_en, dtype=np.float64).reshape(-1, 2)
    path_e, path_n, seg_len = path_arrays(params.start[:2], w, params.goal)
    accept = np.full(path_e.shape[0], params.switch_radius_m)
    accept[0] = 0.0
    accept[-1] = params.goal_radius_m
    seqs = np.arange(path_e.shape[0], dtype=np.int64)
    seqs[0] = -1
    radius = loiter_radius_m if loiter_radius_m is not None else params.speed_mps / params.max_turn_rate_rad_s
    return FlightPlan(path_e=path_e, path_n=path_n, seg_len_m=seg_len, accept_m=accept, item_seq=seqs,
                      takeoff_seq=-1, end_kind=end_kind, loiter_radius_m=float(radius), n_items=int(path_e.shape[0]))


@dataclass(frozen=True, eq=False)
class FlightModel:
    """Everything a flight needs: the model numbers, the drift, the plan."""

    params: ModelParams
    plan: FlightPlan
    drift: Drift = Drift()

    def __post_init__(self) -> None:
        if self.params.n_towers > MAX_TOWERS:
            raise ScenarioError(f"{self.params.n_towers} towers, more than {MAX_TOWERS}")

    def cfg(self) -> np.ndarray:
        p, d = self.params, self.drift
        cfg = np.zeros(N_CFG)
        cfg[C_V] = p.speed_mps
        cfg[C_UMAX] = p.max_turn_rate_rad_s
        cfg[C_DT] = p.dt_s
        cfg[C_GAIN] = p.heading_gain_per_s
        cfg[C_CARROT] = p.carrot_distance_m
        cfg[C_QV] = p.speed_psd_m2_per_s
        cfg[C_QW] = p.gyro_psd_rad2_per_s
        cfg[C_SIG0] = p.initial_sigma_m
        cfg[C_HSIG0] = p.initial_heading_sigma_rad
        cfg[C_GOAL_E], cfg[C_GOAL_N] = self.plan.goal_en
        cfg[C_GOAL_R] = p.goal_radius_m
        cfg[C_BIAS] = d.gyro_bias_rad_s
        cfg[C_WIND_E] = d.wind_e_mps
        cfg[C_WIND_N] = d.wind_n_mps
        cfg[C_NOISE] = d.noise_scale
        cfg[C_LOITER_R] = self.plan.loiter_radius_m
        cfg[C_START_E], cfg[C_START_N], cfg[C_START_PSI] = (float(x) for x in p.start)
        return cfg

    def icfg(self, max_steps: int | None = None) -> np.ndarray:
        return np.array([self.plan.end_kind, self.params.max_steps if max_steps is None else max_steps,
                         self.params.fix_interval_steps], dtype=np.int64)

    def kernel_args(self) -> tuple:
        pl = self.plan
        return (pl.path_e, pl.path_n, pl.seg_len_m, pl.accept_m, np.ascontiguousarray(self.params.towers),
                self.cfg(), self.icfg())


# -------------------------------------------------------- batched flights


def fly_batch(model: FlightModel, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly one flight per key (uint64 (F,)) until each believes it arrived (or max_steps).

    Returns out_f (F, N_OUT_F), out_i (F, N_OUT_I) and nees (F, max_steps + 1):
    the 2-D position NEES per step, NaN after the flight ended.
    """
    keys = np.ascontiguousarray(keys, dtype=np.uint64)
    if keys.ndim != 1:
        raise ValueError(f"keys must have shape (F,), got {keys.shape}")
    n = keys.shape[0]
    out_f = np.empty((n, N_OUT_F))
    out_i = np.empty((n, N_OUT_I), dtype=np.int64)
    nees = np.empty((n, model.params.max_steps + 1))
    if n:
        _fly_batch_kernel(keys, *model.kernel_args(), out_f, out_i, nees)
    return out_f, out_i, nees


@dataclass(frozen=True, eq=False)
class FlightRecord:
    """One compiled flight, every step recorded (rows 0..steps).

    rec_f (N, N_REC): truth e/n/psi, estimate e/n/psi, the 6 entries of P, u
    rec_i (N, N_REC_I): segment, phase, fixes applied at that step
    out_f, out_i: the flight's summary (see fly_batch)
    """

    rec_f: np.ndarray
    rec_i: np.ndarray
    out_f: np.ndarray
    out_i: np.ndarray

    @property
    def covariance(self) -> np.ndarray:
        return _cov_from_sym(self.rec_f[:, R_P00:R_P22 + 1])


def fly_record(model: FlightModel, key: int, stop_at_arrival: bool = True, max_steps: int | None = None) -> FlightRecord:
    """Fly one compiled flight and record every step (the test oracle's other side)."""
    steps_cap = model.params.max_steps if max_steps is None else int(max_steps)
    rows = steps_cap + 1
    rec_f = np.full((rows, N_REC), np.nan)
    rec_i = np.zeros((rows, N_REC_I), dtype=np.int64)
    out_f = np.empty(N_OUT_F)
    out_i = np.empty(N_OUT_I, dtype=np.int64)
    nees = np.empty(rows)
    pl = model.plan
    t = _fly_record_kernel(np.uint64(key), pl.path_e, pl.path_n, pl.seg_len_m, pl.accept_m,
                           np.ascontiguousarray(model.params.towers), model.cfg(), model.icfg(steps_cap),
                           stop_at_arrival, out_f, out_i, nees, rec_f, rec_i)
    return FlightRecord(rec_f[: t + 1], rec_i[: t + 1], out_f, out_i)


def _cov_from_sym(sym: np.ndarray) -> np.ndarray:
    cov = np.empty(sym.shape[:-1] + (3, 3))
    cov[..., 0, 0] = sym[..., 0]
    cov[..., 0, 1] = cov[..., 1, 0] = sym[..., 1]
    cov[..., 0, 2] = cov[..., 2, 0] = sym[..., 2]
    cov[..., 1, 1] = sym[..., 3]
    cov[..., 1, 2] = cov[..., 2, 1] = sym[..., 4]
    cov[..., 2, 2] = sym[..., 5]
    return cov


# ----------------------------------------------- the stub's filterpy flight


class _DubinsEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the Dubins dead-reckoning motion as its state prediction."""

    def __init__(self, speed_mps: float, dt_s: float) -> None:
        super().__init__(dim_x=3, dim_z=2)
        self.speed_mps = speed_mps
        self.dt_s = dt_s
        self.x = np.zeros(3)

    def predict_x(self, u=0):
        e, n, psi = self.x
        step = self.speed_mps * self.dt_s
        self.x = np.array([e + step * math.cos(psi), n + step * math.sin(psi),
                           wrap_pi_scalar(psi + float(u) * self.dt_s)])


def _bearing_residual(a, b):
    y = np.subtract(a, b)
    y[1] = wrap_pi_scalar(float(y[1]))
    return y


def _hx(x, te, tn):
    de, dn = te - x[0], tn - x[1]
    return np.array([math.hypot(de, dn), wrap_pi_scalar(math.atan2(dn, de) - x[2])])


def _h_jacobian(x, te, tn):
    de, dn = te - x[0], tn - x[1]
    r2 = de * de + dn * dn
    r = math.sqrt(r2)
    return np.array([[-de / r, -dn / r, 0.0], [dn / r2, -de / r2, -1.0]])


@dataclass(frozen=True)
class StepEvents:
    """What happened in one step: points switched past, arrival, landing."""

    reached_points: tuple[int, ...] = ()  # indices into FlightPlan.path_e
    arrived: bool = False
    landed: bool = False


class SimulatedFlight:
    """One flight of the stub's vehicle, stepped by the caller (one `step` = dt_s).

    Truth, fixes and guidance are the compiled functions `fly_batch` runs;
    the estimator is filterpy's ExtendedKalmanFilter (predict with F and Q of
    MODEL.md at the estimate, update with H and R and the bearing residual
    wrapped).  `key` (uint64) picks the noise draws.
    """

    def __init__(self, model: FlightModel, key: int) -> None:
        self.model = model
        self.key = np.uint64(key)
        self._cfg = model.cfg()
        self._icfg = model.icfg()
        self._towers = np.ascontiguousarray(model.params.towers)
        n_t = self._towers.shape[0]
        self._last_fix = np.full(n_t, -model.params.fix_interval_steps, dtype=np.int64)
        self._fix_tower = np.empty(n_t, dtype=np.int64)
        self._fix_z = np.empty((n_t, 2))
        p = model.params
        self.truth = np.array(initial_truth(self.key, self._cfg))
        ekf = _DubinsEKF(p.speed_mps, p.dt_s)
        ekf.x = np.array(p.start, dtype=float)
        ekf.P = np.diag([p.initial_sigma_m**2, p.initial_sigma_m**2, p.initial_heading_sigma_rad**2])
        self.ekf = ekf
        self.t = 0
        self.phase = PHASE_ENROUTE
        self.seg = 0
        self.u = 0.0
        self.fixes_last_step = 0
        self.arrival_step = -1
        self.goal_miss_m = math.nan
        self.arrival_true_error_m = math.nan
        self._apply_fixes()
        self._initial = self._command()

    # -- the step --------------------------------------------------------------------------------
    def _apply_fixes(self) -> None:
        e, n, psi = (float(v) for v in self.truth)
        count = measure_fixes(e, n, psi, self.t, self.key, self._towers, self._last_fix,
                              self.model.params.fix_interval_steps, self._cfg[C_NOISE], self._fix_tower, self._fix_z)
        used = 0
        for q in range(count):
            row = self._towers[self._fix_tower[q]]
            te, tn = float(row[0]), float(row[1])
            if not estimate_can_use_fix(float(self.ekf.x[0]), float(self.ekf.x[1]), te, tn):
                continue
            used += 1
            R = np.diag([row[3] ** 2, row[4] ** 2])
            self.ekf.update(self._fix_z[q].copy(), _h_jacobian, _hx, R=R, args=(te, tn), hx_args=(te, tn),
                            residual=_bearing_residual)
            self.ekf.x = np.array([self.ekf.x[0], self.ekf.x[1], wrap_pi_scalar(float(self.ekf.x[2]))])
        self.fixes_last_step = used

    def _command(self) -> StepEvents:
        """Guidance at the estimate: the turn rate for the next step, switching and arrival."""
        e, n, psi = (float(v) for v in self.ekf.x)
        seg_before = self.seg
        pl = self.model.plan
        self.u, self.phase, self.seg, arrived = guidance_command(
            e, n, psi, self.phase, self.seg, pl.path_e, pl.path_n, pl.seg_len_m, pl.accept_m, self._cfg, self._icfg)
        reached = tuple(range(seg_before + 1, self.seg + 1)) if not arrived else \
            tuple(range(seg_before + 1, pl.n_points - 1))
        if arrived:
            reached = reached + (pl.n_points - 1,)
            self.arrival_step = self.t
            te, tn = float(self.truth[0]), float(self.truth[1])
            self.goal_miss_m = math.hypot(te - pl.path_e[-1], tn - pl.path_n[-1])
            self.arrival_true_error_m = self.true_error_m
        return StepEvents(reached_points=reached, arrived=arrived, landed=arrived and self.phase == PHASE_LANDED)

    def initial_events(self) -> StepEvents:
        """Events at launch (step 0): an arrival right at S, if any."""
        return self._initial

    def step(self, hold_u: float | None = None) -> StepEvents:
        """Advance one dt_s: predict, move the truth, apply the fixes, then command.

        `hold_u` [rad/s] flies that turn rate instead of the guidance's (MANUAL mode)."""
        if self.phase == PHASE_LANDED:
            return StepEvents()
        u = self.u if hold_u is None else float(hold_u)
        p = self.model.params
        psi = float(self.ekf.x[2])
        self.ekf.F = process_jacobian(psi, p.speed_mps, p.dt_s)
        self.ekf.Q = process_noise(psi, p.dt_s, p.speed_psd_m2_per_s, p.gyro_psd_rad2_per_s)
        self.ekf.predict(u=u)
        self.t += 1
        e, n, tp = (float(v) for v in self.truth)
        self.truth = np.array(truth_move(e, n, tp, u, self.t, self.key, self._towers.shape[0], self._cfg))
        self._apply_fixes()
        return self._command()

    # -- what the vehicle reports ------------------------------------------------------------------
    @property
    def estimate(self) -> np.ndarray:
        return np.array(self.ekf.x, dtype=float)

    @property
    def covariance(self) -> np.ndarray:
        return np.array(self.ekf.P, dtype=float)

    @property
    def sigma_m(self) -> float:
        P = self.ekf.P
        return float(position_sigma_sym(P[0, 0], P[0, 1], P[1, 1]))

    @property
    def true_error_m(self) -> float:
        return float(math.hypot(self.truth[0] - self.ekf.x[0], self.truth[1] - self.ekf.x[1]))

    @property
    def arrived(self) -> bool:
        return self.arrival_step >= 0

    @property
    def time_s(self) -> float:
        return self.t * self.model.params.dt_s
