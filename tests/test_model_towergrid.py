"""The tower coverage grid and the covariance-along-states helper."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mavplan.model import ModelParams, rollout_trajectory
from mavplan.model.covariance import covariance_along_states
from mavplan.model.towergrid import build_tower_grid


def cell_candidates(grid, e, n):
    fx, fy = (e - grid.e0_m) / grid.cell_m, (n - grid.n0_m) / grid.cell_m
    if not (0 <= fx < grid.nx and 0 <= fy < grid.ny):
        return np.zeros(0, dtype=np.int64)
    k = int(fy) * grid.nx + int(fx)
    return grid.cell_towers[grid.cell_start[k] : grid.cell_start[k + 1]]


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n_towers=st.integers(1, 300), spread=st.floats(1e3, 3e5))
def test_candidates_hold_every_tower_in_range_in_tower_order(seed, n_towers, spread):
    rng = np.random.default_rng(seed)
    towers = np.column_stack(
        [
            rng.uniform(-spread, spread, n_towers),
            rng.uniform(-spread, spread, n_towers),
            rng.uniform(50, 20_000, n_towers),
            np.ones(n_towers),
            np.ones(n_towers),
        ]
    )
    grid = build_tower_grid(towers)
    # points: random, plus points exactly at range distance, plus cell corners
    angles = rng.uniform(0, 2 * math.pi, n_towers)
    pts = np.concatenate(
        [
            rng.uniform(-1.2 * spread - 2e4, 1.2 * spread + 2e4, size=(400, 2)),
            towers[:, :2] + towers[:, 2:3] * np.column_stack([np.cos(angles), np.sin(angles)]),
            np.column_stack([grid.e0_m + grid.cell_m * rng.integers(0, grid.nx + 1, 50),
                             grid.n0_m + grid.cell_m * rng.integers(0, grid.ny + 1, 50)]),
        ]
    )
    for e, n in pts:
        d2 = (towers[:, 0] - e) ** 2 + (towers[:, 1] - n) ** 2
        in_range = np.flatnonzero(d2 <= towers[:, 2] ** 2)
        cand = cell_candidates(grid, e, n)
        assert np.all(np.diff(cand) > 0)
        assert set(in_range) <= set(cand.tolist())


def test_grid_is_small_and_sparse():
    rng = np.random.default_rng(0)
    towers = np.column_stack([rng.uniform(0, 5e4, 2000), rng.uniform(0, 5e4, 2000), np.full(2000, 2000.0),
                              np.ones(2000), np.ones(2000)])
    grid = build_tower_grid(towers)
    in_range_per_point = 2000 * math.pi * 2000.0**2 / 5.4e4**2
    assert grid.cell_towers.size / (grid.nx * grid.ny) < 2.5 * in_range_per_point
    empty = build_tower_grid(np.zeros((0, 5)))
    assert empty.cell_towers.size == 0


def test_covariance_along_states_matches_the_rollout_and_chains():
    towers = np.array([[2500.0, 800.0, 2000.0, 15.0, 0.05], [6000.0, 2500.0, 2500.0, 8.0, 0.02]])
    params = ModelParams(
        speed_mps=18.0, max_turn_rate_rad_s=0.15, dt_s=1.0, heading_gain_per_s=1.0, carrot_distance_m=240.0,
        switch_radius_m=120.0, speed_psd_m2_per_s=0.25, gyro_psd_rad2_per_s=1e-6, initial_sigma_m=5.0,
        initial_heading_sigma_rad=0.03, towers=towers, fix_interval_steps=3, start=np.array([0.0, 0.0, 0.3]),
        goal=np.array([8000.0, 3000.0]), goal_radius_m=150.0, max_steps=2000, sigma_bound_m=60.0,
    )
    tr = rollout_trajectory(params, np.array([[3000.0, 1500.0]]))
    states = np.column_stack([tr.east_m, tr.north_m, tr.psi_rad])
    whole = covariance_along_states(params, states)
    np.testing.assert_array_equal(whole.covariance, tr.covariance)
    np.testing.assert_array_equal(whole.sigma_m, tr.sigma_m)
    np.testing.assert_array_equal(whole.fixes, tr.fixes)
    assert tr.fixes.sum() > 20
    k = int(np.flatnonzero(tr.fixes)[5])  # split inside a stretch of fixes
    first = covariance_along_states(params, states[: k + 1])
    second = covariance_along_states(params, states[k:], cov0=first.covariance[-1],
                                     last_fix_step=first.last_fix_step, first_step=k)
    np.testing.assert_array_equal(second.covariance, tr.covariance[k:])
    np.testing.assert_array_equal(second.fixes[1:], tr.fixes[k + 1 :])
