"""The compiled batched rollout against the plain-Python reference, and its API."""

import copy
import dataclasses
import math

import numpy as np
import pytest
from scenario_dicts import BASE  # tests/scenario_dicts.py

from mavplan.common.errors import ScenarioError
from mavplan.model import ModelParams, rollout_batch, rollout_trajectory
from mavplan.model.reference import reference_rollout
from mavplan.scenario.geo import heading_deg_from_psi
from mavplan.scenario.load import scenario_from_dict


def scenario_dict(**sections):
    """BASE with a goal 8.5 km out, no towers and the 60 m bound, then `sections`."""
    return {**copy.deepcopy(BASE), "goal": {"east_m": 8000, "north_m": 3000, "radius_m": 150},
            "navigation": {"max_position_sigma_m": 60}, "towers": [], **sections}


def params_of(**sections) -> ModelParams:
    return ModelParams.from_scenario(scenario_from_dict(scenario_dict(**sections)))


def random_towers(rng, count, extent_m=(-1000, 9000), range_m=(800, 3000)):
    return [
        {
            "east_m": float(rng.uniform(*extent_m)),
            "north_m": float(rng.uniform(-2000, 5000)),
            "range_m": float(rng.uniform(*range_m)),
            "range_sigma_m": float(rng.uniform(3, 30)),
            "bearing_sigma_deg": float(rng.uniform(0.5, 5)),
        }
        for _ in range(count)
    ]


def case_params(name: str) -> ModelParams:
    rng = np.random.default_rng(sum(map(ord, name)))
    if name == "no-towers":
        return params_of()
    if name == "two-towers":
        return params_of(
            towers=[
                {"east_m": 2500, "north_m": 800, "range_m": 2000, "range_sigma_m": 15, "bearing_sigma_deg": 3},
                {"east_m": 6000, "north_m": 2500, "range_m": 2500},
            ]
        )
    if name == "many-towers-interval":
        return params_of(
            towers=random_towers(rng, 40),
            navigation={"max_position_sigma_m": 40, "fix_interval_s": 3.0},
        )
    if name == "tight-turns-dt":
        return params_of(
            start={"east_m": 0, "north_m": 0, "heading_deg": 250},  # starts flying away from G
            vehicle={"speed_mps": 25, "min_turn_radius_m": 300},
            navigation={"dt_s": 0.5, "initial_sigma_m": 2, "gyro_noise_deg_per_sqrt_s": 0.2},
            guidance={"carrot_distance_m": 150, "heading_gain_per_s": 3.0, "switch_radius_m": 200},
            towers=random_towers(rng, 8, range_m=(200, 1500)),
        )
    if name == "short-horizon":
        return params_of(towers=random_towers(rng, 5), planner={"max_time_s": 200})
    raise KeyError(name)


CASES = ["no-towers", "two-towers", "many-towers-interval", "tight-turns-dt", "short-horizon"]


def random_waypoints(rng, particles, k):
    return rng.uniform([-1500, -2500], [9500, 5500], size=(particles, k, 2))


def assert_same_trajectory(got, want):
    assert got.n_rows == want.n_rows
    np.testing.assert_allclose(got.east_m, want.east_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.north_m, want.north_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.cos(got.psi_rad - want.psi_rad), 1.0, rtol=0, atol=1e-18)
    np.testing.assert_allclose(got.sigma_m, want.sigma_m, rtol=1e-9, atol=0)
    scale = np.sqrt(np.einsum("tii->ti", want.covariance))
    np.testing.assert_allclose(
        got.covariance / scale[:, :, None] / scale[:, None, :],
        want.covariance / scale[:, :, None] / scale[:, None, :],
        rtol=0,
        atol=1e-9,
    )
    np.testing.assert_array_equal(got.fixes, want.fixes)
    np.testing.assert_array_equal(got.segment, want.segment)
    assert got.arrived == want.arrived
    assert got.arrival_time_s == want.arrival_time_s
    assert got.feasible == want.feasible
    assert got.max_sigma_m == pytest.approx(want.max_sigma_m, rel=1e-9)


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("k", [0, 1, 4])
def test_batch_and_trajectory_match_reference(name, k):
    params = case_params(name)
    rng = np.random.default_rng(100 * k + len(name))
    waypoints = random_waypoints(rng, 3, k)
    batch = rollout_batch(params, waypoints)
    for p in range(waypoints.shape[0]):
        want = reference_rollout(params, waypoints[p])
        got = rollout_trajectory(params, waypoints[p])
        assert_same_trajectory(got, want)
        assert batch.arrived[p] == want.arrived
        assert batch.arrival_time_s[p] == want.arrival_time_s
        assert batch.steps[p] == want.n_rows - 1
        assert batch.max_sigma_m[p] == pytest.approx(want.max_sigma_m, rel=1e-9)
        assert batch.feasible[p] == want.feasible


def test_cases_exercise_the_model():
    """The comparison above is only worth something if the cases contain fixes, switches and misses."""
    seen_fixes = seen_multi_fix = seen_switch = seen_miss = seen_thinning = 0
    rng = np.random.default_rng(7)
    for name in CASES:
        params = case_params(name)
        for w in random_waypoints(rng, 3, 3):
            tr = rollout_trajectory(params, w)
            seen_fixes += tr.fixes.sum()
            seen_multi_fix += np.sum(tr.fixes >= 2)
            seen_switch += tr.segment[-1] > 0
            seen_miss += not tr.arrived
            if params.fix_interval_steps > 1:
                seen_thinning += tr.fixes.sum()
    assert seen_fixes > 100 and seen_multi_fix > 10 and seen_switch > 5 and seen_miss >= 1 and seen_thinning > 10


def test_fix_interval_thins_fixes_per_tower():
    """One tower, flown over: interval 1 fixes every row in range, interval 4 every 4th row."""
    tower = [{"east_m": 4000, "north_m": 1500, "range_m": 1500, "range_sigma_m": 10, "bearing_sigma_deg": 2}]
    every = rollout_trajectory(params_of(towers=tower), np.zeros((0, 2)))
    thinned = rollout_trajectory(params_of(towers=tower, navigation={"fix_interval_s": 4.0}), np.zeros((0, 2)))
    in_range = np.flatnonzero(every.fixes)
    assert len(in_range) > 50 and np.all(np.diff(in_range) == 1)
    np.testing.assert_array_equal(np.flatnonzero(thinned.fixes), in_range[::4])
    assert thinned.max_sigma_m >= every.max_sigma_m


def test_no_fix_within_one_metre_of_a_tower():
    """A tower right on the straight path: the row that passes within 1 m gets no fix."""
    params = ModelParams(
        speed_mps=10.0, max_turn_rate_rad_s=0.1, dt_s=1.0, heading_gain_per_s=1.0, carrot_distance_m=100.0,
        switch_radius_m=50.0, speed_psd_m2_per_s=0.1, gyro_psd_rad2_per_s=1e-6, initial_sigma_m=3.0,
        initial_heading_sigma_rad=0.01, towers=np.array([[500.3, 0.0, 50.0, 5.0, 0.05]]), fix_interval_steps=1,
        start=np.array([0.0, 0.0, 0.0]), goal=np.array([1000.0, 0.0]), goal_radius_m=20.0, max_steps=500,
        sigma_bound_m=50.0,
    )
    tr = rollout_trajectory(params, np.zeros((0, 2)))
    distance = np.hypot(tr.east_m - 500.3, tr.north_m)
    np.testing.assert_array_equal(tr.fixes, ((distance >= 1.0) & (distance <= 50.0)).astype(int))
    assert distance.min() < 1.0  # the row at e = 500 is 0.3 m from the tower


def test_arrival_row_is_the_first_inside_the_goal_ball():
    params = params_of()
    tr = rollout_trajectory(params, np.zeros((0, 2)))
    d = np.hypot(tr.east_m - params.goal[0], tr.north_m - params.goal[1])
    assert tr.arrived and d[-1] <= params.goal_radius_m and np.all(d[:-1] > params.goal_radius_m)
    assert tr.arrival_time_s == tr.t_s[-1] == (tr.n_rows - 1) * params.dt_s
    assert tr.max_sigma_m == tr.sigma_m.max()


def test_no_arrival_runs_max_steps_and_is_infeasible():
    params = dataclasses.replace(params_of(), max_steps=50)
    res = rollout_batch(params, np.zeros((2, 0, 2)))
    assert not res.arrived.any() and not res.feasible.any()
    assert np.all(res.arrival_time_s == np.inf) and np.all(res.steps == 50)
    tr = rollout_trajectory(params, np.zeros((0, 2)))
    assert tr.n_rows == 51 and not tr.arrived and tr.arrival_time_s == math.inf


def test_feasible_follows_the_bound():
    params = params_of()
    res = rollout_batch(params, np.zeros((1, 0, 2)))
    assert res.arrived[0]
    loose = rollout_batch(dataclasses.replace(params, sigma_bound_m=res.max_sigma_m[0] * 1.001), np.zeros((1, 0, 2)))
    tight = rollout_batch(dataclasses.replace(params, sigma_bound_m=res.max_sigma_m[0] * 0.999), np.zeros((1, 0, 2)))
    assert loose.feasible[0] and not tight.feasible[0]


def test_batch_rows_are_independent_of_batch_composition():
    params = case_params("two-towers")
    w = random_waypoints(np.random.default_rng(3), 17, 3)
    full = rollout_batch(params, w)
    part = rollout_batch(params, w[5:9])
    np.testing.assert_array_equal(full.max_sigma_m[5:9], part.max_sigma_m)
    np.testing.assert_array_equal(full.steps[5:9], part.steps)
    empty = rollout_batch(params, np.zeros((0, 3, 2)))
    assert empty.arrived.shape == (0,)


def test_zero_length_segments_are_skipped():
    """Repeating a waypoint (or putting one on S or G) does not change the flight (airborne start: no climb-out)."""
    params = dataclasses.replace(case_params("two-towers"), climb_out=np.zeros(0))
    w = np.array([[3000.0, 2500.0], [6000.0, 500.0]])
    base = rollout_trajectory(params, w)
    for repeated in (
        np.array([w[0], w[0], w[1]]),
        np.array([params.start[:2], w[0], w[1], w[1]]),
        np.array([w[0], w[1], params.goal]),
    ):
        tr = rollout_trajectory(params, repeated)
        assert tr.n_rows == base.n_rows
        np.testing.assert_array_equal(tr.east_m, base.east_m)
        np.testing.assert_array_equal(tr.sigma_m, base.sigma_m)
        assert_same_trajectory(tr, reference_rollout(params, repeated))


def test_trajectory_heading_deg_is_compass():
    params = params_of()
    tr = rollout_trajectory(params, np.zeros((0, 2)))
    np.testing.assert_allclose(tr.heading_deg(), heading_deg_from_psi(tr.psi_rad))
    assert tr.heading_deg()[0] == pytest.approx(60.0)
    assert np.all(tr.psi_rad > -math.pi) and np.all(tr.psi_rad <= math.pi)


@pytest.mark.parametrize(
    "bad, fragment",
    [
        (np.zeros((3, 2)), "(P, K, 2)"),
        (np.zeros((1, 3, 3)), "(P, K, 2)"),
        (np.full((1, 2, 2), np.nan), "finite"),
        ("abc", "array of numbers"),
    ],
)
def test_bad_waypoints_are_rejected_in_one_line(bad, fragment):
    with pytest.raises(ScenarioError) as info:
        rollout_batch(params_of(), bad)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_bad_single_path_is_rejected():
    with pytest.raises(ScenarioError, match=r"\(K, 2\)"):
        rollout_trajectory(params_of(), np.zeros((2, 2, 2)))
    with pytest.raises(ScenarioError, match=r"\(K, 2\)"):
        reference_rollout(params_of(), np.zeros((4,)))
