"""Batched, compiled rollout of the reference model: `rollout_batch`, `rollout_trajectory`.

Both run the same numba kernel (one vehicle per path, a `prange` over the
paths), compiled once per guidance law (`_make_kernels`): `rollout_batch`
over the particles without recording, `rollout_trajectory` on one path,
recording every row.  Each law has two kernels, one per fix source
(`ModelParams.fix_source`: each tower's range and bearing, or the towers of a
step as one isotropic GPS_INPUT fix), the source a constant of the compiled
code like the law.  A scenario with an airframe error source or the
autopilot's own gain (`ModelParams.runs_augmented`) runs the augmented EKF's kernel instead
(`mavplan.model.rollout_augmented`); otherwise the 3-state kernel here runs,
unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..common.errors import NonFiniteCovarianceError, ScenarioError
from ..scenario.geo import heading_deg_from_psi
from .augmented import AugmentedLayout, velocity_relax_factor
from .estimation import (
    cov_from_sym,
    first_last_fix,
    fixes_sym,
    initial_sym,
    position_sigma_sym,
    predict_state,
    predict_sym_cs,
    store_sym,
)
from .guidance import GUIDANCE_LAWS, l1_config, path_turn_rate, planner_path
from .params import FIX_GPS_INPUT, FIX_SOURCES, ModelParams
from .rollout_augmented import KERNELS as AUGMENTED_KERNELS
from .rollout_augmented import (
    N_REC_INT,
    REC_COV,
    REC_E,
    REC_FIXES,
    REC_N,
    REC_PSI,
    REC_SEGMENT,
    REC_SIGMA,
    record_row,
)
from .towergrid import grid_cell

MAX_WAYPOINTS = 10_000
MAX_PARTICLES = 10_000_000

# the record's columns (REC_*, the same first columns in both kernels' records: mavplan.model.rollout_augmented);
# the 3-state kernel's float record ends with the covariance's 6 unique entries (`store_sym`)
_REC_FLOAT_COLS = REC_COV + 6
_REC_INT_COLS = N_REC_INT

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Outcome of P rollouts.

    arrival_time_s  (P,) float: t_f * dt_s, np.inf where not arrived within max_steps
    max_sigma_m     (P,) float: max sigma(t) over rows 0..t_f (all rows if not arrived);
                    +inf where the covariance went non-finite (NaN or overflow)
    arrived         (P,) bool
    feasible        (P,) bool: arrived and max_sigma_m <= sigma_bound_m (never for +inf)
    steps           (P,) int: steps simulated (transitions; rows = steps + 1)
    """

    arrival_time_s: np.ndarray
    max_sigma_m: np.ndarray
    arrived: np.ndarray
    feasible: np.ndarray
    steps: np.ndarray


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One recorded rollout, one row per step 0..t_f (or 0..max_steps).

    t_s, east_m, north_m, psi_rad, sigma_m: (N,) float; psi in (-pi, pi]
    fixes: (N,) int, tower fixes applied at that step
    segment: (N,) int, active segment after the switch test at that row's
        state (the segment steered along from it); segment i runs from path point i
        to i+1 of S, [T], W1..WK, G (with a climb-out point T, segment 0 is S -> T)
    covariance: (N, 3, 3) after that step's fixes (of e, n, psi)
    full_covariance: (N, n, n) of the augmented EKF's whole state (mavplan.model.augmented), or None
        for the 3-state model
    """

    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    psi_rad: np.ndarray
    sigma_m: np.ndarray
    fixes: np.ndarray
    segment: np.ndarray
    covariance: np.ndarray
    arrived: bool
    arrival_time_s: float
    max_sigma_m: float
    feasible: bool
    full_covariance: np.ndarray | None = None

    def heading_deg(self) -> np.ndarray:
        """Compass heading [deg] in [0, 360) of every row."""
        return np.atleast_1d(heading_deg_from_psi(self.psi_rad))

    @property
    def n_rows(self) -> int:
        return int(self.t_s.shape[0])


# ------------------------------------------------------------------ kernel


@njit(inline="always", **_JIT)
def _sigma_or_inf(max_sigma, p00, p01, p02, p11, p12, p22):
    """`max_sigma`, or +inf when the covariance went non-finite (NaN or overflow) on the way.

    Checked once, at the end of a rollout: a NaN covariance stays NaN (every
    later predict and fix keeps it), while ``sigma > max_sigma`` is False for
    NaN, so without this a blown-up rollout would report its last finite max.
    +inf is never <= the bound: such a rollout is infeasible.
    """
    if math.isfinite(max_sigma + p00 + p01 + p02 + p11 + p12 + p22):
        return max_sigma
    return math.inf


def _make_kernels(law_id: int, fix_source: int):
    """The rollout kernel for guidance law `law_id` (a ``LAW_*`` id) and fix source `fix_source`
    (a ``FIX_*`` id), compiled for them alone.

    `law_id` is a constant of the compiled code (a closure variable): the
    step loop of each law holds only that law's steering, so the carrot
    law's loop pays nothing for the L1 law (about 15% a step with a few
    towers when both were in one loop, benchmarks/bench_rollout.py).
    Only ints and module-level functions are captured, so numba's cache
    keeps each law's compiled kernel.  Returns the kernel.  The fix source
    is a constant the same way: the range-bearing kernel's loop is the
    one it always was.
    """
    gps_input = fix_source == FIX_GPS_INPUT

    @njit(parallel=True, **_JIT)
    def _kernel(
        path_e, path_n, seg_len, accept_m,
        start_e, start_n, start_psi, goal_e, goal_n, goal_r,
        v, u_max, dt, gain, carrot_m, qv, qw, sigma0, heading_sigma0,
        towers, grid_e0, grid_n0, grid_inv_cell, grid_nx, grid_ny, cell_start, cell_towers,
        fix_interval, max_steps, climb_pt, wind_e, wind_n, q_wind, l1_cfg, max_fix_accuracy_m, record, rec_f, rec_i,
        out_arrival_step, out_max_sigma, out_steps,
    ):
        """P rollouts (docs/model.md "One simulation step"), one per row of path_e, path_n, seg_len.

        out_arrival_step (P,): arrival step or -1; out_max_sigma (P,); out_steps (P,): steps simulated.
        climb_pt: index of the climb-out point or -1; wind_e, wind_n [m/s]: the known wind;
        q_wind [m^2/s]: its noise on the position; l1_cfg (4,): the L1 law's parameters;
        max_fix_accuracy_m [m]: gps_input withholds a fix less accurate than this.  When
        `record` (P = 1), rows go to rec_f (N, 10) and rec_i (N, 2), N >= rows simulated;
        otherwise they are not touched.
        """
        for p in prange(path_e.shape[0]):
            pe = path_e[p]
            pn = path_n[p]
            sl = seg_len[p]
            last_fix = first_last_fix(towers.shape[0], fix_interval)
            e = start_e
            n = start_n
            psi = start_psi
            p00, p01, p02, p11, p12, p22 = initial_sym(sigma0, heading_sigma0)
            goal_r2 = goal_r * goal_r
            seg = 0
            xtrack_i = 0.0
            last_nu = 0.0
            q_wind_dt = q_wind * dt
            max_sigma = 0.0
            t = 0
            while True:
                # fixes available at this step's position; outside the grid no tower is in range
                n_fix = 0
                cell = grid_cell(e, n, grid_e0, grid_n0, grid_inv_cell, grid_nx, grid_ny)
                if cell >= 0:
                    p00, p01, p02, p11, p12, p22, n_fix = fixes_sym(
                        p00, p01, p02, p11, p12, p22, e, n, t, cell_start[cell], cell_start[cell + 1], cell_towers,
                        towers, last_fix, fix_interval, gps_input, max_fix_accuracy_m
                    )
                sigma = position_sigma_sym(p00, p01, p11)
                if sigma > max_sigma:
                    max_sigma = sigma
                u, seg, xtrack_i, last_nu = path_turn_rate(law_id, e, n, psi, wind_e, wind_n, pe, pn, sl, accept_m,
                                                           seg, climb_pt, carrot_m, gain, u_max, v, dt, l1_cfg, xtrack_i,
                                                           last_nu)
                if record:
                    record_row(rec_f, rec_i, t, e, n, psi, sigma, n_fix, seg)
                    store_sym(rec_f, t, REC_COV, p00, p01, p02, p11, p12, p22)
                arrived = (e - goal_e) * (e - goal_e) + (n - goal_n) * (n - goal_n) <= goal_r2
                if arrived or t >= max_steps:
                    out_arrival_step[p] = t if arrived else -1
                    out_max_sigma[p] = _sigma_or_inf(max_sigma, p00, p01, p02, p11, p12, p22)
                    out_steps[p] = t
                    break
                # t -> t+1: predict with F, Q at the state at t, then move
                c = math.cos(psi)
                s = math.sin(psi)
                p00, p01, p02, p11, p12, p22 = predict_sym_cs(p00, p01, p02, p11, p12, p22, c, s, v, dt, qv, qw)
                p00 += q_wind_dt
                p11 += q_wind_dt
                e, n, psi = predict_state(e, n, psi, c, s, u, v, dt, wind_e, wind_n)
                t += 1

    return _kernel


_KERNELS = {(law_id, fix_source): _make_kernels(law_id, fix_source)
            for law_id in GUIDANCE_LAWS.values() for fix_source in FIX_SOURCES.values()}
_NO_REC_F = np.empty((0, _REC_FLOAT_COLS))
_NO_REC_I = np.empty((0, _REC_INT_COLS), dtype=np.int64)


# ------------------------------------------------------------- public API


def _model_args(params: ModelParams, climb_pt: int) -> tuple:
    """The scalar/array arguments of the kernels, in their order (after the path)."""
    grid = params.tower_grid
    return (
        float(params.start[0]), float(params.start[1]), float(params.start[2]),
        float(params.goal[0]), float(params.goal[1]), params.goal_radius_m,
        params.speed_mps, params.max_turn_rate_rad_s, params.dt_s, params.heading_gain_per_s,
        params.carrot_distance_m,
        params.speed_psd_m2_per_s, params.gyro_psd_rad2_per_s,
        params.initial_sigma_m, params.initial_heading_sigma_rad,
        params.towers, grid.e0_m, grid.n0_m, 1.0 / grid.cell_m, np.int64(grid.nx), np.int64(grid.ny),
        grid.cell_start, grid.cell_towers,
        np.int64(params.fix_interval_steps), np.int64(params.max_steps),
        np.int64(climb_pt), params.wind_e_mps, params.wind_n_mps,
        params.wind_psd_m2_per_s, l1_config(params), params.max_fix_accuracy_m,
    )


def check_waypoints(waypoints_en, ndim: int) -> np.ndarray:
    """`waypoints_en` as a float64 array of shape (K, 2) (`ndim` 2) or (P, K, 2) (`ndim` 3), or a ScenarioError."""
    shape_text = "(P, K, 2)" if ndim == 3 else "(K, 2)"
    try:
        w = np.asarray(waypoints_en, dtype=np.float64)
    except (TypeError, ValueError):
        raise ScenarioError(f"waypoints_en must be an array of numbers {shape_text}") from None
    if ndim == 2 and w.size == 0 and w.ndim <= 2:
        w = w.reshape(0, 2)
    if w.ndim != ndim or w.shape[-1] != 2:
        raise ScenarioError(f"waypoints_en must have shape {shape_text}, got {w.shape}")
    if w.shape[-2] > MAX_WAYPOINTS:
        raise ScenarioError(f"waypoints_en has {w.shape[-2]} waypoints, more than the {MAX_WAYPOINTS} allowed")
    if ndim == 3 and w.shape[0] > MAX_PARTICLES:
        raise ScenarioError(f"waypoints_en has {w.shape[0]} particles, more than the {MAX_PARTICLES} allowed")
    if not np.all(np.isfinite(w)):
        raise ScenarioError("waypoints_en must be finite (found NaN or infinity)")
    return w


def rollout_batch(params: ModelParams, waypoints_en: np.ndarray) -> BatchResult:
    """Fly P candidate paths S, [T], W1..WK, G through the model, in parallel.

    waypoints_en: (P, K, 2) [m], K may be 0; the climb-out point T, if the
    params have one, is put in by `mavplan.model.guidance.planner_path`.
    Uses numba's thread pool (``numba.set_num_threads`` picks how many).
    """
    w = check_waypoints(waypoints_en, 3)
    path_e, path_n, seg_len, accept, climb_pt = planner_path(params, w)
    n_particles = w.shape[0]
    arrival_step = np.empty(n_particles, dtype=np.int64)
    max_sigma = np.empty(n_particles, dtype=np.float64)
    steps = np.empty(n_particles, dtype=np.int64)
    if n_particles and params.runs_augmented:
        AUGMENTED_KERNELS[params.guidance_law, params.fix_source](
            path_e, path_n, seg_len, accept, *_model_args(params, climb_pt), *_augmented_args(params), False,
            _NO_REC_F, _NO_REC_I, arrival_step, max_sigma, steps)
    elif n_particles:
        _KERNELS[params.guidance_law, params.fix_source](
            path_e, path_n, seg_len, accept, *_model_args(params, climb_pt), False, _NO_REC_F, _NO_REC_I,
            arrival_step, max_sigma, steps)
    arrived = arrival_step >= 0
    arrival_time = np.where(arrived, arrival_step * params.dt_s, np.inf)
    feasible = arrived & (max_sigma <= params.sigma_bound_m)
    return BatchResult(
        arrival_time_s=arrival_time, max_sigma_m=max_sigma, arrived=arrived, feasible=feasible, steps=steps
    )


def rollout_trajectory(params: ModelParams, waypoints_en: np.ndarray) -> Trajectory:
    """Fly one path S, [T], W1..WK, G (waypoints_en (K, 2) [m]) and record every row.

    Raises `NonFiniteCovarianceError` when the covariance goes NaN or
    infinite (only possible with ModelParams beyond the scenario's bounds):
    a trajectory with NaN in it never reaches a verdict or a file.
    """
    w = check_waypoints(waypoints_en, 2)
    path_e, path_n, seg_len, accept, climb_pt = planner_path(params, w)
    if params.runs_augmented:
        return _augmented_trajectory(params, path_e, path_n, seg_len, accept, climb_pt)
    margs = _model_args(params, climb_pt)
    # a first, non-recording pass finds the length, so memory is rows used, not max_steps
    steps = np.empty(1, dtype=np.int64)
    kernel = _KERNELS[params.guidance_law, params.fix_source]
    kernel(path_e[None], path_n[None], seg_len[None], accept, *margs, False, _NO_REC_F, _NO_REC_I,
           np.empty(1, dtype=np.int64), np.empty(1), steps)
    rows = int(steps[0]) + 1
    rec_f = np.empty((rows, _REC_FLOAT_COLS))
    rec_i = np.empty((rows, _REC_INT_COLS), dtype=np.int64)
    arrival_a = np.empty(1, dtype=np.int64)
    max_sigma_a = np.empty(1)
    last_a = np.empty(1, dtype=np.int64)
    kernel(path_e[None], path_n[None], seg_len[None], accept, *margs, True, rec_f, rec_i, arrival_a, max_sigma_a, last_a)
    arrival, max_sigma, last = int(arrival_a[0]), float(max_sigma_a[0]), int(last_a[0])
    assert last + 1 == rows  # same kernel, same inputs
    if not math.isfinite(max_sigma):
        raise NonFiniteCovarianceError(_non_finite_message(params, rec_f))
    return _trajectory_from_record(params, rec_f, rec_i, int(arrival), float(max_sigma))


def _augmented_args(params: ModelParams) -> tuple:
    """The augmented kernel's extra arguments: the layout, the airframe sigmas, the autopilot's gain's q_a
    and its belief's hold in a gap, its velocity error's index and relaxation."""
    layout = AugmentedLayout.of(params)
    return (
        np.int64(layout.n_state), np.int64(layout.i_wind), np.int64(layout.i_scale), np.int64(layout.i_bias),
        np.ascontiguousarray(layout.estimated), params.wind_error_sigma_mps, params.wind_error_psd_m2_per_s3,
        params.airspeed_scale_sigma, params.heading_bias_sigma_rad, params.autopilot_velocity_psd_m2_per_s3,
        params.autopilot_hold_var_m2, np.int64(layout.i_vel), velocity_relax_factor(params.dt_s),
    )


def _augmented_trajectory(params: ModelParams, path_e, path_n, seg_len, accept, climb_pt: int) -> Trajectory:
    """`rollout_trajectory` with the augmented EKF: the same two passes, the (n, n) covariance recorded."""
    margs = _model_args(params, climb_pt)
    aargs = _augmented_args(params)
    n_state = int(aargs[0])
    kernel = AUGMENTED_KERNELS[params.guidance_law, params.fix_source]
    steps = np.empty(1, dtype=np.int64)
    kernel(path_e[None], path_n[None], seg_len[None], accept, *margs, *aargs, False, _NO_REC_F, _NO_REC_I,
           np.empty(1, dtype=np.int64), np.empty(1), steps)
    rows = int(steps[0]) + 1
    rec_f = np.empty((rows, REC_COV + n_state * n_state))
    rec_i = np.empty((rows, _REC_INT_COLS), dtype=np.int64)
    arrival_a = np.empty(1, dtype=np.int64)
    max_sigma_a = np.empty(1)
    last_a = np.empty(1, dtype=np.int64)
    kernel(path_e[None], path_n[None], seg_len[None], accept, *margs, *aargs, True, rec_f, rec_i, arrival_a,
           max_sigma_a, last_a)
    arrival, max_sigma = int(arrival_a[0]), float(max_sigma_a[0])
    assert int(last_a[0]) + 1 == rows
    if not math.isfinite(max_sigma):
        raise NonFiniteCovarianceError(_non_finite_message(params, rec_f))
    full = rec_f[:, REC_COV:].reshape(rows, n_state, n_state).copy()
    return _trajectory(params, rec_f, rec_i, arrival, max_sigma, full[:, :3, :3].copy(), full)


def _non_finite_message(params: ModelParams, rec_f: np.ndarray) -> str:
    bad = np.flatnonzero(~np.all(np.isfinite(rec_f[:, REC_SIGMA:]), axis=1))
    where = f"at t = {bad[0] * params.dt_s:g} s (step {bad[0]})" if bad.size else "(overflow)"
    return (
        f"the predicted covariance is not a finite number {where}: the noise and sigma values "
        "(navigation.*, towers[].range_sigma_m) are outside the model's numeric range"
    )


def _trajectory_from_record(params, rec_f, rec_i, arrival: int, max_sigma: float) -> Trajectory:
    cov = cov_from_sym(rec_f[:, REC_COV:REC_COV + 6])
    return _trajectory(params, rec_f, rec_i, arrival, max_sigma, cov)


def _trajectory(params, rec_f, rec_i, arrival: int, max_sigma: float, covariance: np.ndarray,
                full_covariance: np.ndarray | None = None) -> Trajectory:
    """The recorded rows (either kernel's: their first columns are the same) as a Trajectory."""
    arrived = arrival >= 0
    return Trajectory(
        t_s=np.arange(rec_f.shape[0]) * params.dt_s,
        east_m=rec_f[:, REC_E].copy(),
        north_m=rec_f[:, REC_N].copy(),
        psi_rad=rec_f[:, REC_PSI].copy(),
        sigma_m=rec_f[:, REC_SIGMA].copy(),
        fixes=rec_i[:, REC_FIXES].copy(),
        segment=rec_i[:, REC_SEGMENT].copy(),
        covariance=covariance,
        arrived=arrived,
        arrival_time_s=arrival * params.dt_s if arrived else math.inf,
        max_sigma_m=max_sigma,
        feasible=bool(arrived and max_sigma <= params.sigma_bound_m),
        full_covariance=full_covariance,
    )
