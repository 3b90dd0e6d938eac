"""Predicted covariance along a given sequence of states, for planners that build paths themselves.

`covariance_along_states` runs the estimator part of the model (predict with
F, Q at the previous state, then the fixes available at the new position)
over states a planner has already computed, e.g. the steps of one edge of a
graph.  Chaining works: pass the last covariance and the returned
`last_fix_step` of one piece into the next (with `first_step` continuing the
step count), and the result equals one call over the whole sequence.
With airframe error sources or the autopilot's own gain (`ModelParams.runs_augmented`) it runs the
augmented EKF of the rollout (`mavplan.model.rollout_augmented`); chain it
with `CovarianceTrack.full_covariance`.  With ``fix_source`` gps_input the
fixes are the rollout's: the towers of a step as one isotropic position fix
(docs/model.md "Tower fixes: what the autopilot fuses").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..common.errors import ScenarioError
from .augmented import (
    N_BELIEF,
    N_MOVING_ROWS,
    AugmentedLayout,
    augmented_fixes,
    autopilot_belief,
    autopilot_predict,
    initial_covariance,
    position_fix_arrays,
    position_sigma,
    predict_cov_lead,
    process_heading_terms,
    process_model,
    relax_autopilot_velocity,
    velocity_relax_factor,
    work_arrays,
)
from .estimation import cov_from_sym, fixes_sym, initial_sym, position_sigma_sym, predict_sym, store_sym
from .params import FIX_GPS_INPUT, ModelParams

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)


@dataclass(frozen=True, eq=False)
class CovarianceTrack:
    """covariance (N, 3, 3) and sigma_m (N,) after each row's fixes; fixes (N,) per row;
    last_fix_step (T,) int: step of each tower's last fix (very negative if none);
    full_covariance (N, n, n): the augmented EKF's whole covariance (airframe error sources), or None;
    autopilot_belief (N, 3): the autopilot's own belief that weighs its fixes, [pp, pv, vv] per axis
    (docs/model.md "The autopilot's own gain"), or None (the optimal gain)."""

    covariance: np.ndarray
    sigma_m: np.ndarray
    fixes: np.ndarray
    last_fix_step: np.ndarray
    full_covariance: np.ndarray | None = None
    autopilot_belief: np.ndarray | None = None


def covariance_along_states(
    params: ModelParams,
    states: np.ndarray,
    cov0: np.ndarray | None = None,
    last_fix_step: np.ndarray | None = None,
    first_step: int = 0,
    autopilot_belief0=None,
) -> CovarianceTrack:
    """Covariance along `states` (N, 3): east_m, north_m, psi_rad, one row per step.

    cov0 None: row 0 starts from P0 and gets the fixes available there (as
    the rollout's start).  cov0 (3, 3): the covariance of row 0 *after* its
    fixes; row 0 is taken as is.  last_fix_step (T,): per-tower step of the
    last fix, for `fix_interval_steps`; first_step: the step number of row 0;
    autopilot_belief0 (3,): with the autopilot's own gain and cov0, its belief at row 0 (after row 0's
    fixes, `CovarianceTrack.autopilot_belief`; without cov0 it starts at launch as P0 does).
    """
    s = np.ascontiguousarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 3 or s.shape[0] == 0 or not np.all(np.isfinite(s)):
        raise ScenarioError(f"states must be a finite (N, 3) array with N >= 1, got shape {s.shape}")
    n_towers = params.n_towers
    if last_fix_step is None:
        last = np.full(n_towers, np.iinfo(np.int64).min // 2, dtype=np.int64)
    else:
        last = np.array(last_fix_step, dtype=np.int64).reshape(-1)
        if last.shape != (n_towers,):
            raise ScenarioError(f"last_fix_step must have shape ({n_towers},), got {last.shape}")
    if params.runs_augmented:
        return _augmented_track(params, s, cov0, last, first_step, autopilot_belief0)
    if cov0 is None:
        p6 = initial_sym(params.initial_sigma_m, params.initial_heading_sigma_rad)
        fix_row0 = True
    else:
        p0 = np.array(cov0, dtype=np.float64)
        if p0.shape != (3, 3) or not np.all(np.isfinite(p0)):
            raise ScenarioError(f"cov0 must be a finite (3, 3) array, got shape {p0.shape}")
        p6 = (p0[0, 0], p0[0, 1], p0[0, 2], p0[1, 1], p0[1, 2], p0[2, 2])
        fix_row0 = False
    cov6 = np.empty((s.shape[0], 6))
    sigma = np.empty(s.shape[0])
    fixes = np.zeros(s.shape[0], dtype=np.int64)
    _track(
        s, *p6, fix_row0, int(first_step),
        params.speed_mps, params.dt_s, params.speed_psd_m2_per_s, params.gyro_psd_rad2_per_s,
        params.towers, np.int64(params.fix_interval_steps), last, cov6, sigma, fixes, params.wind_psd_m2_per_s,
        params.fix_source == FIX_GPS_INPUT, params.max_fix_accuracy_m, np.arange(n_towers, dtype=np.int64),
    )
    # a row whose covariance went NaN/infinite has sigma +inf: never within a bound (NaN compares False)
    sigma[~np.all(np.isfinite(cov6), axis=1)] = np.inf
    return CovarianceTrack(covariance=cov_from_sym(cov6), sigma_m=sigma, fixes=fixes, last_fix_step=last)


def _augmented_track(params: ModelParams, s: np.ndarray, cov0, last: np.ndarray, first_step: int,
                     autopilot_belief0) -> CovarianceTrack:
    """`covariance_along_states` with the augmented EKF; cov0, when given, is the whole (n, n) covariance."""
    layout = AugmentedLayout.of(params)
    n = layout.n_state
    P = np.zeros((n, n))
    if cov0 is None:
        initial_covariance(P, params.initial_sigma_m, params.initial_heading_sigma_rad, params.wind_error_sigma_mps,
                           params.airspeed_scale_sigma, params.heading_bias_sigma_rad, layout.i_wind, layout.i_scale,
                           layout.i_bias)
    else:
        P[:, :] = np.asarray(cov0, dtype=np.float64) if np.shape(cov0) == (n, n) else np.nan
        if not np.all(np.isfinite(P)):
            raise ScenarioError(f"cov0 must be a finite ({n}, {n}) array (the augmented covariance, "
                                f"CovarianceTrack.full_covariance), got shape {np.shape(cov0)}")
    belief = np.empty(N_BELIEF)  # the autopilot's own (augmented.autopilot_belief); none: the optimal gain
    autopilot_belief(belief, params.initial_sigma_m, params.autopilot_velocity_psd_m2_per_s3)
    if params.has_autopilot_gain and cov0 is not None:
        b0 = np.asarray(autopilot_belief0 if autopilot_belief0 is not None else np.nan, dtype=float)
        if b0.shape != (N_BELIEF,) or not np.all(np.isfinite(b0)) or b0[0] < 0.0:
            raise ScenarioError("with the autopilot's own gain and cov0, autopilot_belief0 must be its finite (3,) "
                                f"belief at row 0 (CovarianceTrack.autopilot_belief), got {autopilot_belief0!r}")
        belief[:] = b0
    # the last step with a position fix applied, for u's relaxation in a gap (a chained track: the towers'
    # last fix, the steps of withheld fixes included)
    last_position_fix = int(last.max()) if cov0 is not None and last.size else first_step - int(params.fix_interval_steps)
    beliefs = np.empty((s.shape[0], N_BELIEF))
    full = np.empty((s.shape[0], n, n))
    sigma = np.empty(s.shape[0])
    fixes = np.zeros(s.shape[0], dtype=np.int64)
    _track_augmented(s, P, cov0 is None, int(first_step), params.speed_mps, params.dt_s, params.speed_psd_m2_per_s,
                     params.gyro_psd_rad2_per_s, params.wind_psd_m2_per_s, params.wind_error_psd_m2_per_s3,
                     params.towers, np.int64(params.fix_interval_steps), last, np.int64(layout.i_wind),
                     np.int64(layout.i_scale), np.int64(layout.i_bias), np.ascontiguousarray(layout.estimated),
                     full, sigma, fixes, params.fix_source == FIX_GPS_INPUT, params.max_fix_accuracy_m,
                     np.arange(params.n_towers, dtype=np.int64), belief, params.autopilot_velocity_psd_m2_per_s3,
                     params.autopilot_hold_var_m2, beliefs, np.int64(layout.i_vel), velocity_relax_factor(params.dt_s), np.int64(last_position_fix))
    sigma[~np.all(np.isfinite(full.reshape(s.shape[0], -1)), axis=1)] = np.inf
    return CovarianceTrack(covariance=full[:, :3, :3].copy(), sigma_m=sigma, fixes=fixes, last_fix_step=last,
                           full_covariance=full, autopilot_belief=beliefs if params.has_autopilot_gain else None)


@njit(**_JIT)
def _track_augmented(states, P, fix_row0, first_step, v, dt, qv, qw, q_wind, q_b, towers, fix_interval, last_fix,
                     i_wind, i_scale, i_bias, estimated, full, sigma, fixes, gps_input, max_fix_accuracy_m,
                     all_towers, belief, q_autopilot, hold_var, beliefs, i_vel, relax_factor, last_position_fix):
    """The rollout's augmented covariance steps (mavplan.model.rollout_augmented) along given states,
    every tower a candidate (`all_towers`, arange(T)); belief (3,) the autopilot's own
    (augmented.autopilot_predict with q_autopilot and hold_var), recorded in beliefs (N, 3); its velocity error u at
    i_vel (-1: none) relaxes by relax_factor a step of a gap, where the belief is held at hold_var
    (last_position_fix: the step of the last position fix before row 0)."""
    n_state = P.shape[0]
    F, Q, fp, col, H, R, g, kg, w, s_work = work_arrays(n_state)
    H_pos, R_pos = position_fix_arrays(n_state)
    process_model(F, Q, 1.0, 0.0, v, dt, qv, qw, q_wind, q_b, i_wind, i_scale, i_bias, i_vel)
    for t in range(states.shape[0]):
        e = states[t, 0]
        n = states[t, 1]
        if t > 0:
            psi = states[t - 1, 2]
            process_heading_terms(F, Q, math.cos(psi), math.sin(psi), v, dt, qv, q_wind, i_scale, i_bias)
            predict_cov_lead(P, F, Q, N_MOVING_ROWS, fp, col)
            gap = first_step + t - 1 - last_position_fix >= fix_interval
            if i_vel >= 0 and gap:
                relax_autopilot_velocity(P, i_vel, relax_factor)
            autopilot_predict(belief, q_autopilot, dt, hold_var if gap else 0.0)
        if t > 0 or fix_row0:
            fixes[t] = augmented_fixes(P, e, n, first_step + t, 0, towers.shape[0], all_towers, towers, last_fix,
                                       fix_interval, gps_input, max_fix_accuracy_m, i_bias, estimated, H, R, H_pos,
                                       R_pos, g, kg, w, s_work, belief, i_vel)
            if fixes[t] > 0:
                last_position_fix = first_step + t
        beliefs[t, :] = belief
        full[t, :, :] = P
        sigma[t] = position_sigma(P)


@njit(**_JIT)
def _track(states, p00, p01, p02, p11, p12, p22, fix_row0, first_step, v, dt, qv, qw,
           towers, fix_interval, last_fix, cov6, sigma, fixes, q_wind, gps_input, max_fix_accuracy_m, all_towers):
    """The 3-state rollout's covariance steps (mavplan.model.rollout) along given states, every tower a
    candidate (`all_towers`, arange(T))."""
    for t in range(states.shape[0]):
        e = states[t, 0]
        n = states[t, 1]
        if t > 0:
            p00, p01, p02, p11, p12, p22 = predict_sym(p00, p01, p02, p11, p12, p22, states[t - 1, 2], v, dt, qv, qw)
            p00 += q_wind * dt  # the known wind's noise on the position (docs/model.md "Estimator (EKF)")
            p11 += q_wind * dt
        if t > 0 or fix_row0:
            p00, p01, p02, p11, p12, p22, fixes[t] = fixes_sym(
                p00, p01, p02, p11, p12, p22, e, n, first_step + t, 0, towers.shape[0], all_towers, towers, last_fix,
                fix_interval, gps_input, max_fix_accuracy_m
            )
        store_sym(cov6, t, 0, p00, p01, p02, p11, p12, p22)
        sigma[t] = position_sigma_sym(p00, p01, p11)
