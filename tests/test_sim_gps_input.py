"""The simulated vehicle with navigation.fixes: gps_input: its EKF fuses the towers of a step as the one
isotropic position fix the fix source hands an autopilot (docs/model.md "Tower fixes: what the autopilot fuses")."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mavplan import sim as V
from mavplan.jobs.verify import chunk_sizes, reduce_chunks, run_chunk, spec_from_mission
from mavplan.mission.build import mission_items
from mavplan.model.params import ModelParams
from mavplan.model.rollout import rollout_trajectory
from mavplan.sim.fixes import fuse_tower_positions, largest_eigenvalue
from mavplan.sim.tower_fixes import TowerMeasurement, combine

from fixed_plan import PLAN_WAYPOINTS, fly_stepped  # tests/fixed_plan.py

AIRFRAME = dict(wind_error_sigma_mps=1.2, wind_error_noise_mps_per_sqrt_s=0.01, airspeed_scale_sigma=0.05,
                heading_bias_sigma_deg=3.0)


def _nav(scenario, **keys):
    return dataclasses.replace(scenario, navigation=dataclasses.replace(scenario.navigation, **keys))


def _model(sc, drift: V.Drift | None = None):
    drift = V.Drift() if drift is None else drift
    plan = V.flight_plan_from_items(mission_items(sc, PLAN_WAYPOINTS), sc)
    return V.FlightModel(ModelParams.from_scenario(sc, coverage_margin_m=0.0), plan, drift)


def test_the_compiled_fusion_is_the_fix_sources():
    rng = np.random.default_rng(5)
    for _ in range(200):
        count = int(rng.integers(1, 5))
        towers = np.column_stack([rng.uniform(-3000, 3000, (count, 2)), np.full(count, 1e7),
                                  rng.uniform(1, 40, count), np.radians(rng.uniform(0.2, 8, count))])
        z = np.column_stack([rng.uniform(50, 4000, count), rng.uniform(-math.pi, math.pi, count)])
        psi = float(rng.uniform(-math.pi, math.pi))
        got = fuse_tower_positions(towers, np.arange(count), z, count, psi, 1.0)
        want = combine(towers, [TowerMeasurement(j, z[j, 0], z[j, 1]) for j in range(count)], psi)
        assert want is not None
        scale = math.sqrt(want.cov_m2[0][0] + want.cov_m2[1][1])
        np.testing.assert_allclose(got[:2], (want.east_m, want.north_m), rtol=0, atol=1e-9 * max(scale, 1e3))
        np.testing.assert_allclose(got[2:], (want.cov_m2[0][0], want.cov_m2[0][1], want.cov_m2[1][1]),
                                   rtol=0, atol=1e-9 * scale**2)
        assert math.sqrt(largest_eigenvalue(*got[2:])) == pytest.approx(want.accuracy_m, rel=1e-9)


@pytest.mark.parametrize("airframe", [False, True])
def test_the_planned_covariance_is_the_noise_free_flights(scenario, airframe):
    """Noise off: the on-board covariance is the planner's gps_input prediction, fix for fix, and some
    fixes are withheld (the bound on the fix's accuracy bites on this plan)."""
    sc = _nav(scenario, fixes="gps_input", **(AIRFRAME if airframe else {}))
    params = ModelParams.from_scenario(sc, coverage_margin_m=0.0)
    plan = V.flight_plan_from_waypoints(params, PLAN_WAYPOINTS)
    rec = V.fly_record(V.FlightModel(params, plan, V.Drift(noise_scale=0.0)), key=7)
    traj = rollout_trajectory(params, PLAN_WAYPOINTS)
    assert rec.rec_f.shape[0] == traj.n_rows
    np.testing.assert_allclose(rec.rec_f[:, V.R_EST_E], rec.rec_f[:, V.R_TRUE_E], rtol=0, atol=1e-6)
    scale = np.abs(traj.covariance).max()
    np.testing.assert_allclose(rec.covariance, traj.covariance, rtol=0, atol=1e-9 * scale)
    np.testing.assert_array_equal(rec.rec_i[:, 2], traj.fixes)
    rb = rollout_trajectory(ModelParams.from_scenario(scenario, coverage_margin_m=0.0), PLAN_WAYPOINTS)
    assert np.sum(traj.fixes > 0) < np.sum(rb.fixes > 0)  # withheld: too far for 100 m


@pytest.mark.parametrize("airframe", [False, True])
def test_the_stepped_flight_is_the_compiled_flight(scenario, airframe):
    model = _model(_nav(scenario, fixes="gps_input", **(AIRFRAME if airframe else {})))
    key = 0xBEEF
    stepped = fly_stepped(V.SimulatedFlight(model, key))
    est, cov, fixes = stepped["estimate"], stepped["covariance"], stepped["fixes"]
    rec = V.fly_record(model, key)
    assert est.shape[0] == rec.rec_f.shape[0] and rec.rec_i[:, 2].sum() > 100
    np.testing.assert_array_equal(fixes, rec.rec_i[:, 2])
    np.testing.assert_allclose(est[:, :2], rec.rec_f[:, V.R_EST_E:V.R_EST_N + 1], rtol=1e-9, atol=1e-9 * 3e4)
    np.testing.assert_allclose(cov[:, :3, :3], rec.covariance, rtol=0, atol=1e-9 * np.abs(cov).max())


def test_the_gps_input_estimator_is_consistent_over_many_flights(scenario):
    """NEES over 200 seeded flights, as tests/test_sim_airframe.py's: the isotropic R = a^2 I is never
    below the fix's own covariance, so the filter is cautious (here a mean of 1.74 against the
    interval (1.79, 2.21): the two-sided verdict calls it inconsistent, on the safe side), never
    over-confident."""
    runs = 200
    nav = scenario.navigation
    quiet = _nav(scenario, fixes="gps_input", speed_noise_m_per_sqrt_s=0.3 * nav.speed_noise_m_per_sqrt_s,
                 gyro_noise_deg_per_sqrt_s=0.3 * nav.gyro_noise_deg_per_sqrt_s)
    spec = spec_from_mission(quiet, mission_items(quiet, PLAN_WAYPOINTS))
    chunks = [run_chunk(spec, 4, i, n) for i, n in enumerate(chunk_sizes(runs))]
    report = reduce_chunks(spec, chunks, seed=4)
    low, high = report.nees_interval_95
    assert 0.5 * low < report.nees_mean <= high, (report.nees_mean, report.nees_interval_95)
    assert report.over_3sigma_fraction <= 3 * math.exp(-4.5)
