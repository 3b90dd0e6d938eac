"""navigation.fixes: gps_input: the towers of a step fused as one isotropic position fix (docs/model.md,
"Tower fixes: what the autopilot fuses"), against plain numpy, the fix source and the range-bearing model."""

import dataclasses
import math

import numpy as np
import pytest
from test_model_rollout import assert_same_trajectory, case_params, params_of, random_waypoints, scenario_dict
from test_model_rollout_augmented import AIRFRAME

from mavplan.common.errors import ScenarioError
from mavplan.model import rollout_batch, rollout_trajectory
from mavplan.model.estimation import converted_fix_cov, gps_input_fix_sym
from mavplan.model.params import FIX_GPS_INPUT, FIX_RANGE_BEARING
from mavplan.model.reference import converted_fix_covariance, gps_input_fix, reference_rollout
from mavplan.scenario.load import scenario_from_dict
from mavplan.sim.tower_fixes import TowerMeasurement, combine, tower_position


def _random_towers(rng, count):
    """(count, 5) tower rows around the origin: east, north, range, range_sigma_m, bearing_sigma_rad."""
    return np.column_stack([
        rng.uniform(-3000, 3000, count), rng.uniform(-3000, 3000, count), np.full(count, 1e7),
        rng.uniform(1, 40, count), np.radians(rng.uniform(0.2, 8, count)),
    ])


def _random_cov(rng):
    A = rng.normal(size=(3, 3)) * [[80.0], [80.0], [0.05]]
    return A @ A.T + np.diag([25.0, 25.0, 1e-4])


def _sym(P):
    return P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2]


def _full(p):
    p00, p01, p02, p11, p12, p22 = p
    return np.array([[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]])


def test_one_towers_covariance_is_the_fix_sources_conversion():
    """The model's converted covariance (line-of-sight frame, rotated) is `tower_position`'s at the noise-free
    range and bearing, and the reference's; to first order diag(sr^2, (r sb)^2)."""
    rng = np.random.default_rng(1)
    for tower in _random_towers(rng, 200):
        e, n = rng.uniform(-3000, 3000, 2)
        de, dn = tower[0] - e, tower[1] - n
        r, b = math.hypot(de, dn), math.atan2(dn, de)
        along, across = converted_fix_cov(r, tower[3], tower[4])
        u, v = np.array([math.cos(b), math.sin(b)]), np.array([-math.sin(b), math.cos(b)])
        got = along * np.outer(u, u) + across * np.outer(v, v)
        scale = np.sqrt(np.diag(got))
        for want in (tower_position(tower, r, b)[1], converted_fix_covariance(e, n, tower)):
            np.testing.assert_allclose(got / np.outer(scale, scale), want / np.outer(scale, scale), rtol=0, atol=1e-9)
        x = tower[4] ** 2
        assert across == pytest.approx((r * tower[4]) ** 2, rel=2 * x + (tower[3] / r) ** 2)
        assert along == pytest.approx(tower[3] ** 2 + 1.5 * (x * r) ** 2, rel=2 * x)


def test_the_kernels_fix_is_the_plain_numpy_update_and_the_fix_sources_accuracy():
    rng = np.random.default_rng(2)
    for _ in range(300):
        count = int(rng.integers(1, 5))
        towers = _random_towers(rng, count)
        e, n = rng.uniform(-3000, 3000, 2)
        P = _random_cov(rng)
        last_fix = np.full(count, -1, dtype=np.int64)
        max_acc = float(rng.uniform(10, 200))
        got = gps_input_fix_sym(*_sym(P), e, n, 7, 0, count, np.arange(count), towers, last_fix, 1, max_acc)
        want, applied, _ = gps_input_fix(P, e, n, list(towers), max_acc, np.ones(3, dtype=np.int8))
        assert got[6] == (count if applied else 0)
        np.testing.assert_array_equal(last_fix, 7)  # measured, whether or not the fix is withheld
        scale = np.sqrt(np.diag(want))
        np.testing.assert_allclose(_full(got[:6]) / np.outer(scale, scale), want / np.outer(scale, scale),
                                   rtol=0, atol=1e-9)
        # the model's accuracy: the towers' converted covariances at the true position, fused
        a2 = float(np.linalg.eigvalsh(np.linalg.inv(sum(np.linalg.inv(converted_fix_covariance(e, n, t))
                                                        for t in towers)))[-1])
        # the fix source's for the same (noise-free) measurements: one tower's at its measurement (the true
        # one); two or more fused again with the covariances at their first fusion's position, which the
        # debiasing puts a few metres beyond the truth: the model's accuracy there exactly, and within 5%
        # of the model's at the truth (at most 2% in these draws, bearings of 0.2-8 deg)
        ms = [TowerMeasurement(j, math.hypot(t[0] - e, t[1] - n), math.atan2(t[1] - n, t[0] - e))
              for j, t in enumerate(towers)]
        fix = combine(towers, ms, 0.0)
        assert fix is not None
        if count == 1:
            assert fix.accuracy_m == pytest.approx(math.sqrt(a2), rel=1e-9)
        else:
            # the first pass: the information fusion with the covariances at the measurements
            info = sum(np.linalg.inv(tower_position(t, m.range_m, m.bearing_rad)[1]) for t, m in zip(towers, ms))
            vec = sum(np.linalg.inv(tower_position(t, m.range_m, m.bearing_rad)[1])
                      @ tower_position(t, m.range_m, m.bearing_rad)[0] for t, m in zip(towers, ms))
            x1 = np.linalg.solve(info, vec)
            at_x1 = float(np.linalg.eigvalsh(np.linalg.inv(sum(np.linalg.inv(converted_fix_covariance(x1[0], x1[1], t))
                                                                 for t in towers)))[-1])
            assert fix.accuracy_m == pytest.approx(math.sqrt(at_x1), rel=1e-9)
            assert fix.accuracy_m == pytest.approx(math.sqrt(a2), rel=0.05)
        assert applied == (math.sqrt(a2) <= max_acc) or abs(math.sqrt(a2) - max_acc) < 1e-6 * max_acc
        if applied:
            post = _full(gps_input_fix_sym(*_sym(P), e, n, 7, 0, count, np.arange(count), towers,
                                           np.full(count, -1, dtype=np.int64), 1, 1e9)[:6])
            H = np.zeros((2, 3))
            H[0, 0] = H[1, 1] = 1.0
            R = a2 * np.eye(2)
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            np.testing.assert_allclose(post[:2, :2], ((np.eye(3) - K @ H) @ P)[:2, :2], rtol=1e-7, atol=1e-9)


def test_a_tower_not_due_gives_no_fix():
    towers = _random_towers(np.random.default_rng(3), 1)
    P = _random_cov(np.random.default_rng(4))
    last_fix = np.array([6], dtype=np.int64)
    got = gps_input_fix_sym(*_sym(P), 0.0, 0.0, 7, 0, 1, np.arange(1), towers, last_fix, 3, 1e9)
    assert got == (*_sym(P), 0) and last_fix[0] == 6


def _gps(params, **kw):
    return dataclasses.replace(params, fix_source=FIX_GPS_INPUT, **kw)


@pytest.mark.parametrize("case", ["two-towers", "many-towers-interval", "tight-turns-dt"])
@pytest.mark.parametrize("errors", ["none", "all"])
def test_batch_and_trajectory_match_the_reference(case, errors):
    base = case_params(case)
    params = _gps(base, max_fix_accuracy_m=60.0, **({} if errors == "none" else AIRFRAME[errors]))
    rng = np.random.default_rng(len(case) + len(errors))
    waypoints = random_waypoints(rng, 3, 2)
    batch = rollout_batch(params, waypoints)
    fixes = 0
    for p in range(waypoints.shape[0]):
        want = reference_rollout(params, waypoints[p])
        got = rollout_trajectory(params, waypoints[p])
        assert_same_trajectory(got, want)
        if errors != "none":
            np.testing.assert_allclose(got.full_covariance[:, 3:, 3:], want.full_covariance[:, 3:, 3:], rtol=1e-9)
        assert batch.arrived[p] == want.arrived and batch.steps[p] == want.n_rows - 1
        assert batch.max_sigma_m[p] == pytest.approx(want.max_sigma_m, rel=1e-9)
        assert batch.feasible[p] == want.feasible
        fixes += int(np.sum(got.fixes))
    assert fixes > 0


def _line_params(tower_north_m, **navigation):
    """Straight east at 18 m/s past one tower 4 km down the line, `tower_north_m` off it (range 3 km)."""
    nav = {"max_position_sigma_m": 1000, "initial_sigma_m": 500, "fixes": "gps_input"} | navigation
    return params_of(start={"east_m": 0, "north_m": 0, "heading_deg": 90},
                     goal={"east_m": 8000, "north_m": 0, "radius_m": 150}, navigation=nav,
                     towers=[{"east_m": 4000, "north_m": tower_north_m, "range_m": 3000}])


def test_a_tower_too_far_for_the_accuracy_gives_no_fix():
    """2.2-3 km off the line (3 deg bearing): accuracy 115-157 m > 100 m: withheld, sigma keeps growing;
    range_bearing fixes from the same tower."""
    params = _line_params(2200.0)
    traj = rollout_trajectory(params, np.zeros((0, 2)))
    assert not np.any(traj.fixes)
    assert np.all(np.diff(traj.sigma_m) > 0)
    assert np.any(rollout_trajectory(dataclasses.replace(params, fix_source=FIX_RANGE_BEARING),
                                     np.zeros((0, 2))).fixes)
    # a looser gate lets them in
    assert np.any(rollout_trajectory(dataclasses.replace(params, max_fix_accuracy_m=200.0), np.zeros((0, 2))).fixes)


def test_a_near_tower_gives_sigma_about_its_accuracy():
    """300 m off the line: the first fix takes a 500 m sigma down to just under the fix's accuracy a."""
    params = _line_params(300.0)
    traj = rollout_trajectory(params, np.zeros((0, 2)))
    first = int(np.flatnonzero(traj.fixes)[0])
    e, n = traj.east_m[first], traj.north_m[first]
    along, across = converted_fix_cov(math.hypot(4000 - e, 300 - n), params.towers[0, 3], params.towers[0, 4])
    a = math.sqrt(max(along, across))
    assert traj.sigma_m[first - 1] > 400
    assert 0.95 * a < traj.sigma_m[first] <= a
    assert traj.fixes[first] == 1


@pytest.mark.parametrize("case", ["two-towers", "many-towers-interval", "tight-turns-dt"])
def test_the_isotropic_fix_never_beats_range_and_bearing(case):
    """Same path, the heading known: the gps_input sigma is never below the range_bearing one (with no
    accuracy gate, every fix of the one is a fix of the other).  The converted covariance's cross-range
    variance, (r^2 + sr^2)(1 - exp(-2 sb^2))/2, is up to a factor 1 - sb^2 below the linearised (r sb)^2:
    hence the 0.5% slack.

    With the heading uncertain it is not so: a range_bearing bearing is relative to the nose, so its
    cross-range information is 1 / (r^2 (sb^2 + var(psi))), while the fix source turns bearings absolute
    with the simulator's *true* heading (`mavplan.sim.tower_fixes`) and the gps_input fix, as the firmware
    gets it, carries no heading error (`test_an_uncertain_heading_makes_the_isotropic_fix_the_better`)."""
    params = dataclasses.replace(case_params(case), gyro_psd_rad2_per_s=0.0, initial_heading_sigma_rad=1e-9)
    rng = np.random.default_rng(sum(map(ord, case)))
    worst = math.inf
    for w in random_waypoints(rng, 4, 2):
        rb = rollout_trajectory(params, w)
        gi = rollout_trajectory(_gps(params, max_fix_accuracy_m=1e6), w)
        assert gi.n_rows == rb.n_rows
        np.testing.assert_array_equal(gi.fixes > 0, rb.fixes > 0)
        worst = min(worst, float(np.min(gi.sigma_m / rb.sigma_m)))
    assert worst >= 0.995


def test_an_uncertain_heading_makes_the_isotropic_fix_the_better():
    """The counterpart: with the scenario's heading sigma and gyro noise, a bearing from an uncertain nose
    is worth less than the fix source's position (turned with the true heading): gps_input's sigma drops
    below range_bearing's somewhere on these paths."""
    params = case_params("two-towers")
    w = random_waypoints(np.random.default_rng(sum(map(ord, "two-towers"))), 4, 2)
    ratios = [np.min(rollout_trajectory(_gps(params, max_fix_accuracy_m=1e6), x).sigma_m
                     / rollout_trajectory(params, x).sigma_m) for x in w]
    assert min(ratios) < 0.9


def test_scenario_keys_defaults_and_limits():
    default = scenario_from_dict(scenario_dict())
    assert default.navigation.fixes == "range_bearing" and default.navigation.max_fix_accuracy_m == 100.0
    nav = {"max_position_sigma_m": 60, "fixes": "gps_input", "max_fix_accuracy_m": 80}
    from mavplan.model import ModelParams

    p = ModelParams.from_scenario(scenario_from_dict(scenario_dict(navigation=nav)))
    assert p.fix_source == FIX_GPS_INPUT and p.max_fix_accuracy_m == 80.0
    assert ModelParams.from_scenario(default).fix_source == FIX_RANGE_BEARING
    for key, bad, fragment in (("fixes", "gps", "navigation.fixes"), ("max_fix_accuracy_m", 0, "max_fix_accuracy_m"),
                               ("max_fix_accuracy_m", -5, "max_fix_accuracy_m"),
                               ("max_fix_accuracy_m", float("inf"), "max_fix_accuracy_m"),
                               ("max_fix_accuracy_m", 1e7, "max_fix_accuracy_m")):
        with pytest.raises(ScenarioError, match=fragment):
            scenario_from_dict(scenario_dict(navigation={"max_position_sigma_m": 60, key: bad}))
    with pytest.raises(ScenarioError, match="fix_source"):
        dataclasses.replace(p, fix_source=2)
    with pytest.raises(ScenarioError, match="max_fix_accuracy_m"):
        dataclasses.replace(p, max_fix_accuracy_m=0.0)


@pytest.mark.parametrize("errors", ["none", "all"])
def test_covariance_along_states_is_the_gps_input_rollouts_and_chains(errors):
    """`mavplan flight-report`'s covariance along flown states fuses the same fixes as the plan."""
    from mavplan.model.covariance import covariance_along_states

    params = _gps(case_params("many-towers-interval"), max_fix_accuracy_m=60.0,
                  **({} if errors == "none" else AIRFRAME[errors]))
    tr = rollout_trajectory(params, random_waypoints(np.random.default_rng(5), 1, 2)[0])
    states = np.column_stack([tr.east_m, tr.north_m, tr.psi_rad])
    whole = covariance_along_states(params, states)
    np.testing.assert_allclose(whole.covariance, tr.covariance, rtol=1e-12, atol=0)
    np.testing.assert_allclose(whole.sigma_m, tr.sigma_m, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(whole.fixes, tr.fixes)
    assert np.sum(tr.fixes > 0) > 10
    k = int(np.flatnonzero(tr.fixes)[5])
    first = covariance_along_states(params, states[: k + 1])
    cov0 = first.covariance[-1] if errors == "none" else first.full_covariance[-1]
    second = covariance_along_states(params, states[k:], cov0=cov0, last_fix_step=first.last_fix_step, first_step=k)
    np.testing.assert_allclose(second.covariance, tr.covariance[k:], rtol=1e-12, atol=0)
