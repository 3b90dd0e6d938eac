"""The batched rollout with the augmented EKF (docs/model.md "Airframe error sources: the augmented EKF").

The same step as `mavplan.model.rollout` (fixes, sigma, guidance, arrival,
predict, move: docs/model.md "One simulation step"), with the covariance an
(n, n) array of the state `mavplan.model.augmented.AugmentedLayout` lays out,
propagated by the generic kernels of `mavplan.model.augmented`.  It runs
only when the scenario has an airframe error source or the autopilot's own
gain (`ModelParams.runs_augmented`); the 3-state kernel of
`mavplan.model.rollout` is untouched and runs otherwise.  One kernel per
guidance law, a vehicle per path over ``prange(P)``, every array a vehicle
needs allocated once per vehicle, none in the step loop.  As there, one
kernel per law and fix source: with ``gps_input`` the towers of a step are
one position fix, ``H = [I_2, 0]``, ``R = a^2 I_2`` (the same
`joseph_update`; the consider states stay uncorrected).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .augmented import (
    N_BELIEF,
    N_MOVING_ROWS,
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
    work_arrays,
)
from .estimation import first_last_fix, predict_state
from .guidance import GUIDANCE_LAWS, path_turn_rate
from .params import FIX_GPS_INPUT, FIX_SOURCES
from .towergrid import grid_cell

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)

# columns of the float record: east_m, north_m, psi_rad, sigma_m, then the n x n covariance, row-major (the
# 3-state kernel of mavplan.model.rollout: the same first four, then the covariance's 6 unique entries)
REC_E, REC_N, REC_PSI, REC_SIGMA, REC_COV = 0, 1, 2, 3, 4
# columns of the int record (both kernels'): fixes applied at that step, segment
REC_FIXES, REC_SEGMENT = 0, 1
N_REC_INT = 2


@njit(inline="always", **_JIT)
def record_row(rec_f, rec_i, t, e, n, psi, sigma, n_fix, seg):
    """Row t of either kernel's record (this one's and mavplan.model.rollout's): the columns both have;
    the covariance after them is each kernel's own."""
    rec_f[t, REC_E] = e
    rec_f[t, REC_N] = n
    rec_f[t, REC_PSI] = psi
    rec_f[t, REC_SIGMA] = sigma
    rec_i[t, REC_FIXES] = n_fix
    rec_i[t, REC_SEGMENT] = seg


def _make_kernel(law_id: int, fix_source: int):
    """The augmented rollout kernel for guidance law `law_id` and fix source `fix_source`, compiled for
    them alone (as rollout._make_kernels)."""
    gps_input = fix_source == FIX_GPS_INPUT

    @njit(parallel=True, **_JIT)
    def _kernel(
        path_e, path_n, seg_len, accept_m,
        start_e, start_n, start_psi, goal_e, goal_n, goal_r,
        v, u_max, dt, gain, carrot_m, qv, qw, sigma0, heading_sigma0,
        towers, grid_e0, grid_n0, grid_inv_cell, grid_nx, grid_ny, cell_start, cell_towers,
        fix_interval, max_steps, climb_pt, wind_e, wind_n, q_wind, l1_cfg, max_fix_accuracy_m,
        n_state, i_wind, i_scale, i_bias, estimated, sigma_b, q_b, sigma_k, sigma_beta, q_autopilot,
        hold_var, i_vel, relax_factor,
        record, rec_f, rec_i, out_arrival_step, out_max_sigma, out_steps,
    ):
        """P rollouts; the arguments of rollout._kernel, then the layout (n_state, i_wind, i_scale,
        i_bias, estimated (n,) int8), the airframe sigmas (sigma_b [m/s], q_b [m^2/s^3],
        sigma_k [-], sigma_beta [rad]) and the growth of the autopilot's own position variance that
        weighs its fixes (q_autopilot: the velocity random walk of its belief [m^2/s^3], 0: the optimal gain;
        hold_var: where its position variance stops in a gap [m^2], 0: nowhere), the index of its
        velocity error u (i_vel, -1: none) and u's factor over a step of a gap (relax_factor,
        augmented.velocity_relax_factor).  rec_f (N, 4 + n*n) when `record`."""
        for p in prange(path_e.shape[0]):
            pe = path_e[p]
            pn = path_n[p]
            sl = seg_len[p]
            last_fix = first_last_fix(towers.shape[0], fix_interval)
            P = np.zeros((n_state, n_state))
            F, Q, fp, col, H, R, g, kg, w, s_work = work_arrays(n_state)
            H_pos, R_pos = position_fix_arrays(n_state)  # gps_input: the position fix, R = a^2 I_2
            belief = np.empty(N_BELIEF)  # the autopilot's own (augmented.autopilot_gain)
            autopilot_belief(belief, sigma0, q_autopilot)
            initial_covariance(P, sigma0, heading_sigma0, sigma_b, sigma_k, sigma_beta, i_wind, i_scale, i_bias)
            # F and Q once; every step rewrites only their heading terms
            process_model(F, Q, 1.0, 0.0, v, dt, qv, qw, q_wind, q_b, i_wind, i_scale, i_bias, i_vel)
            last_position_fix = -fix_interval  # u is zero at launch: its relaxation does not matter there
            e = start_e
            n = start_n
            psi = start_psi
            goal_r2 = goal_r * goal_r
            seg = 0
            xtrack_i = 0.0
            last_nu = 0.0
            max_sigma = 0.0
            t = 0
            while True:
                n_fix = 0
                cell = grid_cell(e, n, grid_e0, grid_n0, grid_inv_cell, grid_nx, grid_ny)
                if cell >= 0:
                    n_fix = augmented_fixes(P, e, n, t, cell_start[cell], cell_start[cell + 1], cell_towers, towers,
                                            last_fix, fix_interval, gps_input, max_fix_accuracy_m, i_bias, estimated,
                                            H, R, H_pos, R_pos, g, kg, w, s_work, belief, i_vel)
                    if n_fix > 0:
                        last_position_fix = t
                sigma = position_sigma(P)
                if sigma > max_sigma:
                    max_sigma = sigma
                u, seg, xtrack_i, last_nu = path_turn_rate(law_id, e, n, psi, wind_e, wind_n, pe, pn, sl, accept_m,
                                                           seg, climb_pt, carrot_m, gain, u_max, v, dt, l1_cfg, xtrack_i,
                                                           last_nu)
                if record:
                    record_row(rec_f, rec_i, t, e, n, psi, sigma, n_fix, seg)
                    for a in range(n_state):
                        for b in range(n_state):
                            rec_f[t, REC_COV + a * n_state + b] = P[a, b]
                arrived = (e - goal_e) * (e - goal_e) + (n - goal_n) * (n - goal_n) <= goal_r2
                if arrived or t >= max_steps:
                    out_arrival_step[p] = t if arrived else -1
                    total = max_sigma
                    for a in range(n_state):
                        for b in range(n_state):
                            total += P[a, b]
                    out_max_sigma[p] = max_sigma if math.isfinite(total) else math.inf
                    out_steps[p] = t
                    break
                c = math.cos(psi)
                s = math.sin(psi)
                process_heading_terms(F, Q, c, s, v, dt, qv, q_wind, i_scale, i_bias)
                predict_cov_lead(P, F, Q, N_MOVING_ROWS, fp, col)
                gap = t - last_position_fix >= fix_interval
                if i_vel >= 0 and gap:
                    relax_autopilot_velocity(P, i_vel, relax_factor)
                autopilot_predict(belief, q_autopilot, dt, hold_var if gap else 0.0)
                e, n, psi = predict_state(e, n, psi, c, s, u, v, dt, wind_e, wind_n)
                t += 1

    return _kernel


KERNELS = {(law_id, fix_source): _make_kernel(law_id, fix_source)
           for law_id in GUIDANCE_LAWS.values() for fix_source in FIX_SOURCES.values()}
