"""navigation.autopilot_velocity_noise_mps_per_sqrt_s: the autopilot weighs each gps_input fix by its own
position variance, not optimally (docs/model.md "The autopilot's own gain").  Checked against plain numpy
(the Joseph form for a given K), the Riccati order (no gain beats the optimal one), chaining, the
simulated vehicle (noise off: row for row; noise on: its true errors have that covariance), the scenario
checks and the certificate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scenario_dicts import BASE  # tests/scenario_dicts.py

from mavplan import sim as V
from mavplan.common.errors import ScenarioError
from mavplan.jobs.verify import chunk_sizes, reduce_chunks, run_chunk, spec_from_mission
from mavplan.mission.build import mission_items
from mavplan.model import rollout_trajectory
from mavplan.model.augmented import (
    N_BELIEF,
    autopilot_belief,
    autopilot_gain,
    autopilot_predict,
    joseph_update,
    position_fix_arrays,
    work_arrays,
)
from mavplan.model.covariance import covariance_along_states
from mavplan.model.params import ModelParams
from mavplan.model.reference import reference_rollout
from mavplan.scenario.load import scenario_from_dict

from fixed_plan import PLAN_WAYPOINTS  # tests/fixed_plan.py

NOISE = 0.8  # m/s/sqrt(s): about what calibrate fits for ArduPlane 4.7 SITL's EKF3 (docs/calibrate.md)
HOLD_M = 15.0  # navigation.autopilot_gap_sigma_m: the belief in a gap, passed within the fixture plan's gaps
AIRFRAME = dict(wind_error_sigma_mps=0.3, airspeed_scale_sigma=0.01, heading_bias_sigma_deg=0.7)


def _nav(scenario, **keys):
    return dataclasses.replace(scenario, navigation=dataclasses.replace(scenario.navigation, **keys))


def _gain_scenario(scenario, noise=NOISE, **keys):
    return _nav(scenario, fixes="gps_input", autopilot_velocity_noise_mps_per_sqrt_s=noise, **keys)


def test_the_update_is_the_joseph_form_of_the_autopilots_gain():
    """K's position rows are g I_2, its heading row the optimal one from P, a consider row zero: the
    covariance is (I - K H) P (I - K H)^T + K R K^T for that K, in plain numpy."""
    rng = np.random.default_rng(3)
    for n in (3, 5, 7):
        estimated = np.zeros(n, dtype=np.int8)
        estimated[:3] = 1
        for _ in range(50):
            A = rng.normal(size=(n, n)) * np.r_[60.0, 60.0, 0.05, np.full(n - 3, 0.5)][:, None]
            P = A @ A.T + np.diag(np.r_[25.0, 25.0, 1e-4, np.full(n - 3, 1e-2)])
            a2 = float(rng.uniform(5.0, 100.0)) ** 2
            g = float(rng.uniform(0.0, 1.0))
            H = np.zeros((2, n))
            H[0, 0] = H[1, 1] = 1.0
            R = a2 * np.eye(2)
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            K[estimated == 0] = 0.0
            K[:2] = g * np.eye(2)
            I_KH = np.eye(n) - K @ H
            want = I_KH @ P @ I_KH.T + K @ R @ K.T
            got = P.copy()
            Hk, Rk = position_fix_arrays(n)
            Rk[0, 0] = Rk[1, 1] = a2
            _, _, _, _, _, _, gw, kw, ww, sw = work_arrays(n)
            joseph_update(got, Hk, Rk, estimated, gw, kw, ww, sw, g)
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


def _belief_numpy(B, q, dt, a2=None):
    """The belief's step in 2 x 2 matrices: F B F^T + Q of the constant-velocity model, then the fix's update."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    B = F @ B @ F.T + q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    if a2 is None:
        return B, None
    k = B[:, :1] / (B[0, 0] + a2)
    return B - k @ B[:1, :], float(k[0, 0])


def test_the_belief_is_a_constant_velocity_kalman_filter():
    rng = np.random.default_rng(1)
    belief = np.empty(N_BELIEF)
    autopilot_belief(belief, 5.0, 0.64)
    B = np.diag([25.0, 0.0])
    for _ in range(200):
        dt = float(rng.uniform(0.1, 3.0))
        a2 = float(rng.uniform(10.0, 100.0)) ** 2 if rng.random() < 0.7 else None
        autopilot_predict(belief, 0.64, dt, 0.0)
        B, k = _belief_numpy(B, 0.64, dt, a2)
        if a2 is not None:
            assert autopilot_gain(belief, a2) == pytest.approx(k, rel=1e-12)
        np.testing.assert_allclose(belief, [B[0, 0], B[0, 1], B[1, 1]], rtol=1e-10)
    autopilot_belief(belief, 5.0, 0.0)
    assert belief[0] < 0  # no belief: the optimal gain
    autopilot_predict(belief, 0.0, 1.0, 0.0)
    assert belief[0] < 0


def test_in_a_gap_the_belief_stops_at_its_hold_with_its_velocity_known():
    """autopilot_predict with a hold: the unheld step while the position variance stays under it, else
    [hold, 0, 0]; from there the next step grows as from a known velocity."""
    rng = np.random.default_rng(2)
    hold = HOLD_M**2
    for _ in range(200):
        pp = float(rng.uniform(1.0, 2.0 * hold))
        vv = float(rng.uniform(0.0, 4.0))
        pv = float(rng.uniform(-1.0, 1.0)) * math.sqrt(pp * vv)
        dt = float(rng.uniform(0.1, 3.0))
        free = np.array([pp, pv, vv])
        held = free.copy()
        autopilot_predict(free, 0.64, dt, 0.0)
        autopilot_predict(held, 0.64, dt, hold)
        if free[0] <= hold:
            np.testing.assert_array_equal(held, free)
        else:
            np.testing.assert_array_equal(held, [hold, 0.0, 0.0])
    held = np.array([hold, 0.0, 0.0])
    autopilot_predict(held, 0.64, 1.0, 0.0)
    np.testing.assert_allclose(held, [hold + 0.64 / 3.0, 0.32, 0.64])


@pytest.mark.parametrize("airframe, hold", [(False, False), (True, False), (True, True)])
def test_the_rollout_is_the_numpy_reference(scenario, airframe, hold):
    sc = _gain_scenario(scenario, **(AIRFRAME if airframe else {}), **({"autopilot_gap_sigma_m": HOLD_M} if hold else {}))
    params = ModelParams.from_scenario(sc)
    assert params.runs_augmented and params.has_airframe_errors == airframe
    if hold:  # the hold binds: the belief stops at it in the plan's gaps
        traj = rollout_trajectory(params, PLAN_WAYPOINTS)
        states = np.column_stack([traj.east_m, traj.north_m, traj.psi_rad])
        beliefs = covariance_along_states(params, states).autopilot_belief
        assert beliefs is not None and np.sum(beliefs[:, 0] == HOLD_M**2) > 50
    got = rollout_trajectory(params, PLAN_WAYPOINTS)
    want = reference_rollout(params, PLAN_WAYPOINTS)
    assert np.sum(got.fixes > 0) > 100
    np.testing.assert_array_equal(got.fixes, want.fixes)
    np.testing.assert_allclose(got.sigma_m, want.sigma_m, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("hold", [None, HOLD_M])
def test_no_gain_is_better_than_the_optimal_one(scenario, hold):
    """Riccati's order: along a fixed path the 3-state EKF is a linear Kalman filter, whose gain minimises
    the Joseph covariance at every step, and the step is monotone in P: the autopilot's sigma is never
    below the optimal filter's, and in coverage it is well above (the autopilot follows each fix).  (With
    consider states the Schmidt gain is only the best *step*, and another gain sequence can end lower:
    docs/model.md.)"""
    base = _nav(scenario, fixes="gps_input")
    optimal = rollout_trajectory(ModelParams.from_scenario(base), PLAN_WAYPOINTS)
    for noise in (0.05, NOISE, 5.0):  # each gain, however wrong, is no better than the optimal one
        traj = rollout_trajectory(ModelParams.from_scenario(_gain_scenario(base, noise, autopilot_gap_sigma_m=hold)),
                                  PLAN_WAYPOINTS)
        np.testing.assert_array_equal(traj.east_m, optimal.east_m)  # the covariance does not steer
        assert np.all(traj.sigma_m >= optimal.sigma_m * (1 - 1e-9))
        if noise == NOISE:
            covered = optimal.fixes > 0
            assert np.median(traj.sigma_m[covered] / optimal.sigma_m[covered]) > 1.2


def test_the_belief_follows_its_recursion_and_chains(scenario):
    """covariance_along_states records the autopilot's belief, row by row the belief's own recursion (plain
    numpy, a fix wherever the row had one); its sigma is the rollout's; two chained pieces are the whole."""
    sc = _gain_scenario(scenario, **AIRFRAME)
    params = ModelParams.from_scenario(sc)
    traj = rollout_trajectory(params, PLAN_WAYPOINTS)
    states = np.column_stack([traj.east_m, traj.north_m, traj.psi_rad])
    whole = covariance_along_states(params, states)
    beliefs = whole.autopilot_belief
    assert beliefs is not None and beliefs.shape == (traj.n_rows, 3)
    np.testing.assert_array_equal(whole.sigma_m, traj.sigma_m)
    no_fix = whole.fixes[1:] == 0
    assert no_fix.sum() > 100 and (~no_fix).sum() > 100
    q, dt = params.autopilot_velocity_psd_m2_per_s3, params.dt_s
    for t in np.flatnonzero(no_fix)[::7] + 1:  # without a fix the row is the previous one grown
        B = np.array([[beliefs[t - 1, 0], beliefs[t - 1, 1]], [beliefs[t - 1, 1], beliefs[t - 1, 2]]])
        grown, _ = _belief_numpy(B, q, dt)
        np.testing.assert_allclose(beliefs[t], [grown[0, 0], grown[0, 1], grown[1, 1]], rtol=1e-9)
    assert np.all(beliefs[1:, 0][~no_fix] < beliefs[:-1, 0][~no_fix] + q * dt**3 / 3 + 2 * np.abs(beliefs[:-1, 1][~no_fix]) * dt
                  + beliefs[:-1, 2][~no_fix] * dt**2)  # a fix only lowers it
    k = int(np.flatnonzero(whole.fixes)[50])
    first = covariance_along_states(params, states[: k + 1])
    assert first.full_covariance is not None and first.autopilot_belief is not None
    second = covariance_along_states(params, states[k:], cov0=first.full_covariance[-1],
                                     last_fix_step=first.last_fix_step, first_step=k,
                                     autopilot_belief0=first.autopilot_belief[-1])
    np.testing.assert_array_equal(second.full_covariance, traj.full_covariance[k:])
    np.testing.assert_array_equal(second.autopilot_belief, beliefs[k:])
    with pytest.raises(ScenarioError, match="autopilot_belief0"):
        covariance_along_states(params, states[k:], cov0=first.full_covariance[-1])


@pytest.mark.parametrize("hold", [None, HOLD_M])
def test_the_noise_free_flight_is_the_plan(scenario, hold):
    """Noise off, the simulated vehicle's covariance (its EKF weighs its fixes by the same belief, held in a
    gap) is the planned one, row for row."""
    sc = _gain_scenario(scenario, autopilot_gap_sigma_m=hold)
    params = ModelParams.from_scenario(sc, coverage_margin_m=0.0)
    plan = V.flight_plan_from_waypoints(params, PLAN_WAYPOINTS)
    rec = V.fly_record(V.FlightModel(params, plan, V.Drift(noise_scale=0.0)), key=7)
    traj = rollout_trajectory(params, PLAN_WAYPOINTS)
    assert rec.rec_f.shape[0] == traj.n_rows
    np.testing.assert_allclose(rec.covariance, traj.covariance, rtol=0, atol=1e-9 * np.abs(traj.covariance).max())


@pytest.mark.parametrize("hold", [None, HOLD_M])
def test_the_vehicle_errors_have_the_covariance_over_many_flights(scenario, hold):
    """With noise on, the vehicle's estimate is corrected with the autopilot's gain (its belief held in a gap
    or not) and its true errors must have the Joseph covariance of that gain: NEES over 200 seeded flights
    inside the interval the optimal filter is held to (tests/test_sim_gps_input.py), and few rows beyond 3
    sigma."""
    nav = scenario.navigation
    quiet = _gain_scenario(scenario, speed_noise_m_per_sqrt_s=0.3 * nav.speed_noise_m_per_sqrt_s,
                           gyro_noise_deg_per_sqrt_s=0.3 * nav.gyro_noise_deg_per_sqrt_s,
                           autopilot_gap_sigma_m=hold)
    spec = spec_from_mission(quiet, mission_items(quiet, PLAN_WAYPOINTS))
    report = reduce_chunks(spec, [run_chunk(spec, 4, i, n) for i, n in enumerate(chunk_sizes(200))], seed=4)
    low, high = report.nees_interval_95
    assert 0.5 * low < report.nees_mean <= high, (report.nees_mean, report.nees_interval_95)
    assert report.over_3sigma_fraction <= 3 * math.exp(-4.5)


def test_the_key_needs_position_fixes():
    data = {**BASE, "navigation": {**BASE.get("navigation", {}), "autopilot_velocity_noise_mps_per_sqrt_s": 2.0}}
    with pytest.raises(ScenarioError, match="needs navigation.fixes: gps_input"):
        scenario_from_dict(data, "s.yaml")
    data["navigation"]["fixes"] = "gps_input"
    sc = scenario_from_dict(data, "s.yaml")
    assert ModelParams.from_scenario(sc).autopilot_velocity_psd_m2_per_s3 == pytest.approx(4.0)
    data["navigation"]["autopilot_velocity_noise_mps_per_sqrt_s"] = -1.0
    with pytest.raises(ScenarioError, match="autopilot_velocity_noise_mps_per_sqrt_s"):
        scenario_from_dict(data, "s.yaml")


def test_the_hold_needs_the_belief():
    data = {**BASE, "navigation": {**BASE.get("navigation", {}), "fixes": "gps_input", "autopilot_gap_sigma_m": 20.0}}
    with pytest.raises(ScenarioError, match="autopilot_gap_sigma_m holds the autopilot's own belief"):
        scenario_from_dict(data, "s.yaml")
    data["navigation"]["autopilot_velocity_noise_mps_per_sqrt_s"] = 0.5
    assert ModelParams.from_scenario(scenario_from_dict(data, "s.yaml")).autopilot_hold_var_m2 == pytest.approx(400.0)
    data["navigation"]["autopilot_gap_sigma_m"] = 0.0
    with pytest.raises(ScenarioError, match="autopilot_gap_sigma_m"):
        scenario_from_dict(data, "s.yaml")
