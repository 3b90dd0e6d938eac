"""The simulated vehicle with the airframe error sources: the truth draws and flies them, the EKF carries them."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mavplan import sim as V
from mavplan.jobs.verify import chunk_sizes, reduce_chunks, run_chunk, spec_from_mission
from mavplan.mission.build import mission_items
from mavplan.model.augmented import AugmentedLayout
from mavplan.model.params import ModelParams
from mavplan.model.rollout import rollout_trajectory
from mavplan.sim.truth import initial_airframe

from fixed_plan import PLAN_WAYPOINTS, fly_stepped  # tests/fixed_plan.py

AIRFRAME = dict(wind_error_sigma_mps=1.2, wind_error_noise_mps_per_sqrt_s=0.01, airspeed_scale_sigma=0.05,
                heading_bias_sigma_deg=3.0)


def _with_airframe(scenario, **keys):
    return dataclasses.replace(scenario, navigation=dataclasses.replace(scenario.navigation, **keys))


@pytest.fixture(scope="module")
def airframe_scenario(scenario):
    return _with_airframe(scenario, **AIRFRAME)


def _model(sc, drift: V.Drift | None = None):
    drift = V.Drift() if drift is None else drift
    plan = V.flight_plan_from_items(mission_items(sc, PLAN_WAYPOINTS), sc)
    return V.FlightModel(ModelParams.from_scenario(sc, coverage_margin_m=0.0), plan, drift)


def test_the_truth_draws_the_airframe_errors_from_the_scenarios_sigmas(airframe_scenario):
    cfg = _model(airframe_scenario).cfg()
    draws = np.array([initial_airframe(np.uint64(k), cfg) for k in range(4000)])
    want = [1.2, 1.2, 0.05, math.radians(3.0)]
    np.testing.assert_allclose(draws.std(axis=0), want, rtol=0.05)
    assert np.all(np.abs(draws.mean(axis=0)) < 0.05 * np.array(want))
    assert abs(np.corrcoef(draws.T)[0, 1]) < 0.05


def test_with_the_keys_at_zero_the_flight_is_the_three_state_one(scenario):
    """The same key: the flight of a scenario with the four keys written as 0 is the old flight, bit for bit."""
    zero = _with_airframe(scenario, **{k: 0.0 for k in AIRFRAME})
    a, b = V.fly_record(_model(scenario), 11), V.fly_record(_model(zero), 11)
    np.testing.assert_array_equal(a.rec_f, b.rec_f)
    np.testing.assert_array_equal(a.out_f, b.out_f)


def test_the_stepped_flight_is_the_compiled_flight(airframe_scenario):
    model = _model(airframe_scenario)
    key = 0xC0FFEE
    flight = V.SimulatedFlight(model, key)
    n = AugmentedLayout.of(model.params).n_state
    assert flight.estimate.shape == (n,) and flight.covariance.shape == (n, n) == (7, 7)
    stepped = fly_stepped(flight)
    est, cov, truth = stepped["estimate"], stepped["covariance"], stepped["truth"]
    rec = V.fly_record(model, key)
    assert est.shape[0] == rec.rec_f.shape[0] and rec.rec_i[:, 2].sum() > 100
    np.testing.assert_allclose(truth[:, :2], rec.rec_f[:, V.R_TRUE_E:V.R_TRUE_N + 1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(est[:, :2], rec.rec_f[:, V.R_EST_E:V.R_EST_N + 1], rtol=1e-9, atol=1e-9 * 3e4)
    np.testing.assert_allclose(cov[:, :3, :3], rec.covariance, rtol=0, atol=1e-9 * np.abs(cov).max())
    assert np.all(est[:, 3:] == 0.0)  # consider states: never corrected
    np.testing.assert_allclose(cov[:, 3:, 3:].diagonal(axis1=1, axis2=2)[:, 2:],
                               np.broadcast_to([0.05**2, math.radians(3.0) ** 2], (est.shape[0], 2)), rtol=1e-12)


def test_the_planned_covariance_is_the_noise_free_flights(airframe_scenario):
    """Noise off: truth = estimate = plan, and the on-board augmented covariance is the planner's prediction."""
    params = ModelParams.from_scenario(airframe_scenario, coverage_margin_m=0.0)
    plan = V.flight_plan_from_waypoints(params, PLAN_WAYPOINTS)
    rec = V.fly_record(V.FlightModel(params, plan, V.Drift(noise_scale=0.0)), key=7)
    traj = rollout_trajectory(params, PLAN_WAYPOINTS)
    assert rec.rec_f.shape[0] == traj.n_rows
    np.testing.assert_allclose(rec.rec_f[:, V.R_TRUE_E], traj.east_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(rec.rec_f[:, V.R_EST_E], rec.rec_f[:, V.R_TRUE_E], rtol=0, atol=1e-9)
    scale = np.abs(traj.covariance).max()
    np.testing.assert_allclose(rec.covariance, traj.covariance, rtol=0, atol=1e-9 * scale)
    np.testing.assert_array_equal(rec.rec_i[:, 2], traj.fixes)


def test_the_augmented_estimator_is_consistent_over_many_flights(scenario):
    """NEES over 200 seeded flights: consistent with the airframe errors (the noise low enough for the
    linearisation, as tests/test_verify.py's consistent filter)."""
    runs = 200
    nav = scenario.navigation
    quiet = dataclasses.replace(scenario, navigation=dataclasses.replace(
        nav, speed_noise_m_per_sqrt_s=0.3 * nav.speed_noise_m_per_sqrt_s,
        gyro_noise_deg_per_sqrt_s=0.3 * nav.gyro_noise_deg_per_sqrt_s,
        wind_error_sigma_mps=0.4, wind_error_noise_mps_per_sqrt_s=0.005, airspeed_scale_sigma=0.02,
        heading_bias_sigma_deg=1.0))
    spec = spec_from_mission(quiet, mission_items(quiet, PLAN_WAYPOINTS))
    assert spec.model.params.has_airframe_errors
    chunks = [run_chunk(spec, 4, i, n) for i, n in enumerate(chunk_sizes(runs))]
    honest = reduce_chunks(spec, chunks, seed=4)
    assert honest.nees_consistent, (honest.nees_mean, honest.nees_interval_95, honest.nees_steps_flagged)
    assert honest.over_3sigma_fraction <= 3 * math.exp(-4.5)
    # the verdict can fail: the same flights with the filter 10 % over-confident are flagged
    over = [dataclasses.replace(c, nees_sum=c.nees_sum * 1.1, nees_run_sum=c.nees_run_sum * 1.1) for c in chunks]
    assert not reduce_chunks(spec, over, seed=4).nees_consistent
