"""The compiled flight: truth, tower fixes, the on-board EKF and the autopilot, step by step.

One flight (docs/model.md "One simulation step", with a truth the model does
not see), at every step ``t``:

1. fixes at the *true* position (`mavplan.sim.fixes.measure_fixes`), each
   applied to the estimate (`mavplan.sim.estimator.update_range_bearing`)
   where the estimate is >= 1 m from the tower; with ``navigation.fixes:
   gps_input`` the step's measurements are instead one position fix
   (`mavplan.sim.fixes.fuse_tower_positions`, as the fix source makes it for
   an autopilot), fused with ``R = a^2 I`` (`update_position`), or withheld
   when its accuracy ``a`` exceeds ``max_fix_accuracy_m``;
2. statistics: true error, on-board sigma, 2-D position NEES;
3. the autopilot at the *estimate* (`mavplan.sim.autopilot.guidance_command`:
   the model's guidance law, arrival, loiter, land);
4. ``t -> t + 1``: predict at the estimate (`mavplan.sim.estimator.predict`:
   airspeed along the heading plus the scenario's known wind), the truth
   moves (`mavplan.sim.truth.truth_move`: the known wind plus the drift's
   unknown one).

With the scenario's airframe error sources the truth draws and flies them
(`mavplan.sim.truth.truth_move_airframe`) and the EKF is the augmented one
(`mavplan.sim.estimator.predict_augmented`, `update_range_bearing_augmented`);
without, the 3-state code runs as before.

`fly_batch` (what ``mavplan verify`` runs) flies many flights over a
``prange``; `fly_record` flies one and records every step.  Both run the
same kernel `_fly`; the stub's `SimulatedFlight` steps the same truth,
fixes, estimator and autopilot from Python: the tests prove they agree, and
agree with a flight that has filterpy's EKF on board.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..model.augmented import (
    AUTOPILOT_VELOCITY_RELAX_S,
    N_BELIEF,
    autopilot_belief,
    autopilot_gain,
    autopilot_predict,
    autopilot_velocity_gain,
    initial_covariance,
    work_arrays,
)
from ..model.estimation import cov_from_sym, first_last_fix
from ..model.params import FIX_GPS_INPUT
from .autopilot import guidance_command
from .config import FlightModel
from .estimator import (
    N_STATE,
    WORK_ROWS,
    X_E,
    X_N,
    X_PSI,
    position_nees,
    position_sigma,
    predict,
    predict_augmented,
    update_position,
    update_position_augmented,
    update_range_bearing,
    update_range_bearing_augmented,
)
from .fixes import fuse_tower_positions, largest_eigenvalue, measure_fixes
from .layout import (
    C_AP_HOLD,
    C_AP_Q,
    C_BETA_SIG,
    C_DT,
    C_HSIG0,
    C_KSIG,
    C_KWIND_E,
    C_KWIND_N,
    C_MAX_FIX_ACC,
    C_NOISE,
    C_QV,
    C_QW,
    C_QWIND,
    C_SIG0,
    C_START_E,
    C_START_N,
    C_START_PSI,
    C_V,
    C_WERR_Q,
    C_WERR_SIG,
    I_FIX_INTERVAL,
    I_FIX_SOURCE,
    I_I_BIAS,
    I_I_SCALE,
    I_I_VEL,
    I_I_WIND,
    I_MAX_STEPS,
    I_N_STATE,
    N_OUT_F,
    N_OUT_I,
    N_REC,
    N_REC_I,
    O_ARRIVAL_STEP,
    O_EXCEED3,
    O_FINAL_NEES,
    O_FINAL_SIGMA,
    O_FINAL_TRUE_ERR,
    O_FIXES,
    O_GOAL_MISS,
    O_MAX_SIGMA,
    O_MAX_TRUE_ERR,
    O_STEPS,
    PHASE_ENROUTE,
    PHASE_LANDED,
    R_EST_E,
    R_EST_N,
    R_EST_PSI,
    R_P00,
    R_P01,
    R_P02,
    R_P11,
    R_P12,
    R_P22,
    R_TRUE_E,
    R_TRUE_N,
    R_TRUE_PSI,
    R_U,
    RI_FIXES,
    RI_PHASE,
    RI_SEG,
)
from .truth import initial_airframe, initial_truth, truth_move, truth_move_airframe

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)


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
    kwe = cfg[C_KWIND_E]
    kwn = cfg[C_KWIND_N]
    q_wind = cfg[C_QWIND]
    gps_input = icfg[I_FIX_SOURCE] == FIX_GPS_INPUT
    max_fix_acc = cfg[C_MAX_FIX_ACC]
    q_ap = cfg[C_AP_Q]  # the autopilot's own gain: its belief's velocity random walk (0: the optimal gain)
    hold_ap = cfg[C_AP_HOLD]  # where that belief's position variance stops in a gap (0: nowhere)
    belief = np.empty(N_BELIEF)
    autopilot_belief(belief, cfg[C_SIG0], q_ap)
    xtrack_i = 0.0
    last_nu = 0.0
    last_fix = first_last_fix(n_towers, fix_interval)
    fix_tower = np.empty(n_towers, dtype=np.int64)
    fix_z = np.empty((n_towers, 2))
    ge = path_e[path_e.shape[0] - 1]
    gn = path_n[path_n.shape[0] - 1]

    te, tn, tp = initial_truth(key, cfg)
    # the airframe error sources: the truth's draws and the augmented EKF's layout (n_state 3: none)
    n_state = icfg[I_N_STATE]
    aug = n_state > N_STATE
    i_wind = icfg[I_I_WIND]
    i_scale = icfg[I_I_SCALE]
    i_bias = icfg[I_I_BIAS]
    i_vel = icfg[I_I_VEL]  # the autopilot's velocity correction (its own gain), -1: none
    relax_factor = math.exp(-dt / AUTOPILOT_VELOCITY_RELAX_S)  # that correction over a step of a gap
    last_position_fix = -fix_interval
    tb_e, tb_n, t_k, t_beta = initial_airframe(key, cfg) if aug else (0.0, 0.0, 0.0, 0.0)
    q_b = cfg[C_WERR_Q]
    x = np.zeros(n_state)
    x[X_E] = cfg[C_START_E]
    x[X_N] = cfg[C_START_N]
    x[X_PSI] = cfg[C_START_PSI]
    P = np.zeros((n_state, n_state))  # the layout's indices are -1 without airframe error states
    initial_covariance(P, cfg[C_SIG0], cfg[C_HSIG0], cfg[C_WERR_SIG], cfg[C_KSIG], cfg[C_BETA_SIG], i_wind, i_scale,
                       i_bias)
    estimated = np.zeros(n_state, dtype=np.int8)
    for i in range(N_STATE):
        estimated[i] = 1
    F, Q, fp, col, H, R, g, kg, wk, s_work = work_arrays(n_state)
    h = np.empty(N_STATE)
    work = np.empty((WORK_ROWS, N_STATE))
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
        # (the relative bearing from the true nose, psi + beta)
        n_fix = measure_fixes(te, tn, tp + t_beta, t, key, towers, last_fix, fix_interval, noise, fix_tower, fix_z)
        used = 0
        if gps_input:  # one position fix for the step, isotropic, as GPS_INPUT carries it
            if n_fix > 0:
                z_e, z_n, c00, c01, c11 = fuse_tower_positions(towers, fix_tower, fix_z, n_fix, tp + t_beta, noise)
                a2 = largest_eigenvalue(c00, c01, c11)
                if math.sqrt(a2) <= max_fix_acc:
                    if aug or q_ap > 0.0:  # the augmented update, weighed by the autopilot's belief if it has one
                        gain, velocity_gain = -1.0, 0.0
                        if q_ap > 0.0:
                            velocity_gain = autopilot_velocity_gain(belief, a2)
                            gain = autopilot_gain(belief, a2)
                        update_position_augmented(x, P, z_e, z_n, a2, 0.0, a2, estimated, H, R, g, kg, wk, s_work,
                                                  gain, velocity_gain, i_vel)
                        last_position_fix = t
                    else:
                        update_position(x, P, z_e, z_n, a2, 0.0, a2, h, work)
                    used = n_fix
        else:
            for q in range(n_fix):
                j = fix_tower[q]
                if aug:
                    ok = update_range_bearing_augmented(x, P, towers[j, 0], towers[j, 1], towers[j, 3], towers[j, 4],
                                                        fix_z[q, 0], fix_z[q, 1], i_bias, estimated, H, R, g, kg, wk,
                                                        s_work)
                else:
                    ok = update_range_bearing(x, P, towers[j, 0], towers[j, 1], towers[j, 3], towers[j, 4],
                                              fix_z[q, 0], fix_z[q, 1], h, work)
                if ok:
                    used += 1
        total_fixes += used
        # statistics after this step's fixes
        de = te - x[X_E]
        dn = tn - x[X_N]
        err = math.sqrt(de * de + dn * dn)
        sigma = position_sigma(P)
        nees = position_nees(de, dn, P)
        nees_row[t] = nees
        if err > max_err:
            max_err = err
        if sigma > max_sigma:
            max_sigma = sigma
        if err > 3.0 * sigma:
            exceed += 1
        # guidance on the estimate (also decides arrival)
        u, phase, seg, arrived_now, xtrack_i, last_nu = guidance_command(
            x[X_E], x[X_N], x[X_PSI], phase, seg, xtrack_i, last_nu, path_e, path_n, seg_len, accept_m, cfg, icfg)
        if record:
            rec_f[t, R_TRUE_E] = te
            rec_f[t, R_TRUE_N] = tn
            rec_f[t, R_TRUE_PSI] = tp
            rec_f[t, R_EST_E] = x[X_E]
            rec_f[t, R_EST_N] = x[X_N]
            rec_f[t, R_EST_PSI] = x[X_PSI]
            rec_f[t, R_P00] = P[0, 0]
            rec_f[t, R_P01] = P[0, 1]
            rec_f[t, R_P02] = P[0, 2]
            rec_f[t, R_P11] = P[1, 1]
            rec_f[t, R_P12] = P[1, 2]
            rec_f[t, R_P22] = P[2, 2]
            rec_f[t, R_U] = u
            rec_i[t, RI_SEG] = seg
            rec_i[t, RI_PHASE] = phase
            rec_i[t, RI_FIXES] = used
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
        gap = t - last_position_fix >= fix_interval  # a gap: the velocity relaxes, the belief is held
        relax = relax_factor if gap else 1.0
        t += 1
        autopilot_predict(belief, q_ap, dt, hold_ap if gap else 0.0)
        if aug:
            predict_augmented(x, P, u, v, dt, qv, qw, kwe, kwn, q_wind, q_b, i_wind, i_scale, i_bias, i_vel, relax,
                              F, Q, fp, col)
            te, tn, tp, tb_e, tb_n = truth_move_airframe(te, tn, tp, tb_e, tb_n, t_k, t_beta, u, t, key, n_towers,
                                                         cfg)
        else:
            predict(x, P, u, v, dt, qv, qw, kwe, kwn, q_wind, work)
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
        return cov_from_sym(self.rec_f[:, R_P00:R_P22 + 1])


def fly_record(model: FlightModel, key: int, stop_at_arrival: bool = True,
               max_steps: int | None = None) -> FlightRecord:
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
