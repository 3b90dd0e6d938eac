"""GPS-denied flights on tower fixes against the SITL stub over real UDP on 127.0.0.1 (`mavplan fly --tower-fixes`).

The stub with ``gps_input`` is a MAVLink-GPS vehicle (ArduPlane's GPS1_TYPE 14):
its estimator fuses only the GPS_INPUT fixes mavplan sends from its truth.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from mavplan.cli import main
from mavplan.common.errors import NotASimulatorError, VehicleSetupError
from mavplan.jobs.denied_flight import TowerFeedSource, fly_with_tower_fixes
from mavplan.link.client import LinkOptions, MissionClient
from mavplan.link.transport import MavlinkTransport
from mavplan.mission.build import mission_items
from mavplan.model.estimation import MIN_FIX_DISTANCE_M
from mavplan.scenario.geo import LocalFrame
from mavplan.scenario.load import load_scenario
from sitl_stub import StubConfig, StubRunner
from sitl_stub.flying_vehicle import FlightOptions, FlyingVehicle
from sitl_stub.server import ParkedVehicle

from fixed_plan import PLAN_WAYPOINTS, fixed_plan_scenario  # tests/fixed_plan.py

SPEEDUP = 50.0
TELEMETRY_HZ = 100.0  # 0.5 simulated seconds between the stub's GLOBAL_POSITION_INT: the feed's clock


def _in_coverage(scenario, e, n) -> bool:
    return any(MIN_FIX_DISTANCE_M <= math.hypot(t.east_m - e, t.north_m - n) <= t.range_m for t in scenario.towers)


class _Recording(TowerFeedSource):
    """The feed's source, recording every (truth east, north, fix or None) it was asked in flight."""

    def __init__(self, scenario, **kw) -> None:
        super().__init__(scenario, **kw)
        self.asked: list[tuple[float, float, object]] = []

    def __call__(self, truth, time_s, flying):
        fix = super().__call__(truth, time_s, flying)
        if flying:
            e, n = self.scenario.origin.en_from_latlon(truth.lat_e7 * 1e-7, truth.lon_e7 * 1e-7)
            self.asked.append((float(e), float(n), fix))
        return fix


def _stub(vehicle, duration_s=120.0):
    transport = MavlinkTransport("udpin:127.0.0.1:0")
    port = transport.local_port()
    stub = StubRunner(f"udpout:127.0.0.1:{port}", StubConfig(), vehicle, heartbeat_hz=20.0)
    stub.start(duration_s=duration_s)
    return stub, transport, port


@pytest.fixture(scope="module")
def denied_flight(monkeypatch_module):
    """The fixed plan flown GPS-denied by the stub, mavplan's feed recording what it sent."""
    import mavplan.jobs.denied_flight as D

    scenario = fixed_plan_scenario()
    items = mission_items(scenario, PLAN_WAYPOINTS)
    sources: list[_Recording] = []

    def recording(scenario, seed=1, max_accuracy_m=100.0):
        sources.append(_Recording(scenario, seed=seed, max_accuracy_m=max_accuracy_m))
        return sources[-1]

    monkeypatch_module.setattr(D, "TowerFeedSource", recording)
    vehicle = FlyingVehicle(scenario, FlightOptions(speedup=SPEEDUP, telemetry_hz=TELEMETRY_HZ, seed=3, gps_input=True))
    stub, transport, port = _stub(vehicle, 150.0)
    try:
        MissionClient(transport, LinkOptions(heartbeat_timeout_s=5.0)).upload(items, verify=True)
        transport.close()
        report = fly_with_tower_fixes(f"udpin:127.0.0.1:{port}", scenario, items, timeout_s=120.0, seed=5)
    finally:
        stub.stop()
        transport.close()
    assert stub.stats.internal_errors == 0
    return scenario, report, sources[0], vehicle


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_the_stub_flies_the_mission_on_tower_fixes_alone(denied_flight):
    scenario, report, source, vehicle = denied_flight
    o = report.outcome
    assert o.completed and o.all_reached_in_order and report.arrived_by_estimate
    # the vehicle took no fix from its own radios: every fix it fused came over GPS_INPUT
    assert vehicle.flight is not None and not vehicle.flight.tower_fixes
    # (those sent between the ARM and the AUTO that launches it fall on a vehicle still on the ground)
    assert report.fixes["sent_in_flight"] - 3 <= vehicle.gps_fixes <= report.fixes["sent_in_flight"]
    assert vehicle.gps_fixes > 50
    assert report.fixes["sent_on_ground"] > 0 and report.fixes["no_fix_in_flight"] > 100
    assert abs(report.flight_time_s - report.planned_time_s) / report.planned_time_s < 0.03
    assert report.vs_plan.rows > 200 and math.isfinite(report.error_p95_m)  # telemetry rows: fewer on a loaded host


def test_no_fix_reaches_the_vehicle_outside_every_towers_coverage(denied_flight):
    scenario, report, source, _ = denied_flight
    assert len(source.asked) > 200
    fixes = [(e, n) for e, n, fix in source.asked if fix is not None]
    blind = [(e, n) for e, n, fix in source.asked if fix is None]
    assert fixes and blind
    assert all(_in_coverage(scenario, e, n) for e, n in fixes)
    # where no tower covers the true position, never a fix (the converse: coarse fixes are withheld too)
    assert not any(fix is not None and not _in_coverage(scenario, e, n) for e, n, fix in source.asked)
    assert report.fixes["withheld_too_coarse"] == sum(
        1 for e, n, fix in source.asked if fix is None and _in_coverage(scenario, e, n))


def test_the_report_is_the_cli_summary(denied_flight, capsys):
    from mavplan.cli.fly_cmd import format_denied

    _, report, _, _ = denied_flight
    text = format_denied(report)
    assert "GPS-denied flight on tower fixes: mission complete" in text
    assert "vs plan sigma(t)" in text and "fixes sent" in text
    d = report.as_dict()
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    assert d["fixes"]["sent_in_flight"] == report.fixes["sent_in_flight"]
    assert set(d["vs_plan_sigma"]["share_over"]) == {"1", "2", "3"}
    assert "NEES mean" in text and 0.0 < d["vs_plan_sigma"]["nees_mean"] < 1e6
    assert "by route progress" in text and set(d["vs_plan_sigma_by_progress"]["share_over"]) == {"1", "2", "3"}


def test_progress_along_the_route_maps_a_slow_flight_onto_the_plan():
    """plan_time_by_progress: an aircraft flying the planned line at 90% of the planned speed is, at each
    instant, where the plan was at 90% of that time; clamped at the plan's ends."""
    from mavplan.jobs.denied_flight import plan_time_by_progress

    plan_t = np.arange(0.0, 101.0)
    plan_en = np.column_stack([18.0 * plan_t, np.zeros_like(plan_t)])
    t = np.arange(0.0, 120.0, 0.5)
    flown = np.column_stack([0.9 * 18.0 * t, np.zeros_like(t)])
    got = plan_time_by_progress(flown, plan_en, plan_t)
    np.testing.assert_allclose(got[t <= 100 / 0.9], 0.9 * t[t <= 100 / 0.9], atol=1e-6)
    assert got[-1] == pytest.approx(100.0) and np.all(np.diff(got) >= 0)


def test_the_nees_is_the_errors_against_the_plans_covariance():
    """position_nees: d^T P^-1 d with P's entries interpolated in time, against numpy's inverse."""
    from mavplan.jobs.denied_flight import position_nees

    rng = np.random.default_rng(5)
    plan_t = np.arange(0.0, 50.0)
    A = rng.normal(size=(50, 2, 2)) * 20.0
    cov = A @ np.transpose(A, (0, 2, 1)) + 4.0 * np.eye(2)
    t = np.sort(rng.uniform(0.0, 49.0, 300))
    d = rng.normal(size=(300, 2)) * 30.0
    got = position_nees(t, d, plan_t, cov)
    for i in range(300):
        j = int(np.floor(t[i]))
        w = t[i] - j
        P = (1 - w) * cov[j] + w * cov[min(j + 1, 49)]
        assert got[i] == pytest.approx(float(d[i] @ np.linalg.inv(P) @ d[i]), rel=1e-9)
    singular = np.zeros((50, 2, 2))
    assert np.all(np.isinf(position_nees(t, d, plan_t, singular)))


def test_mavplan_fly_tower_fixes_on_the_stub(tmp_path, capsys):
    """The command itself, --json: exit 0, the mission read back from the vehicle."""
    scenario = dataclasses.replace(fixed_plan_scenario(), name="denied")
    items = mission_items(scenario, PLAN_WAYPOINTS)
    path = tmp_path / "s.yaml"
    path.write_text(_fixed_plan_yaml())
    assert load_scenario(path).towers == scenario.towers
    vehicle = FlyingVehicle(scenario, FlightOptions(speedup=SPEEDUP, telemetry_hz=TELEMETRY_HZ, seed=4, gps_input=True))
    stub, transport, port = _stub(vehicle, 150.0)
    try:
        MissionClient(transport, LinkOptions(heartbeat_timeout_s=5.0)).upload(items, verify=True)
        transport.close()
        code = main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--tower-fixes", str(path), "--timeout-s", "120",
                     "--track", str(tmp_path / "track.csv"), "--json"])
    finally:
        stub.stop()
        transport.close()
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["arrived_by_estimate"]
    # exit 0 exactly when the true position was inside the goal ball on arrival (14 and the miss otherwise)
    if d["true_miss_m"] <= d["goal_radius_m"]:
        assert code == 0, err
    else:
        assert code == 14 and "outside its 150 m radius" in err and err.count("\n") == 1
    assert d["fixes"]["sent_in_flight"] - 3 <= vehicle.gps_fixes <= d["fixes"]["sent_in_flight"]
    rows = np.genfromtxt(tmp_path / "track.csv", delimiter=",", names=True)
    assert rows.size == d["vs_plan_sigma"]["rows"] and np.all(np.diff(rows["t_s"]) > 0)
    err = np.hypot(rows["true_east_m"] - rows["est_east_m"], rows["true_north_m"] - rows["est_north_m"])
    np.testing.assert_allclose(rows["error_m"], err, atol=0.01)
    assert np.percentile(rows["error_m"], 95) == pytest.approx(d["true_error_m"]["p95"], abs=0.02)
    assert np.mean(rows["error_m"] > 3 * rows["plan_sigma_m"]) == pytest.approx(d["vs_plan_sigma"]["share_over"]["3"],
                                                                                abs=1e-3)


class _Listening(ParkedVehicle):
    """A vehicle that is no simulator: it reports no truth, and notes every message it gets."""

    def __init__(self) -> None:
        super().__init__()
        self.got: list[str] = []

    def handle_message(self, msg, now_s):
        self.got.append(msg.get_type())
        return []


def test_a_vehicle_that_is_no_simulator_gets_nothing(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text(_fixed_plan_yaml())
    vehicle = _Listening()
    stub, transport, port = _stub(vehicle, 30.0)
    transport.close()
    try:
        code = main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--tower-fixes", str(path), "--heartbeat-timeout-s",
                     "2", "--mission", str(_waypoints(tmp_path))])
    finally:
        stub.stop()
    _, err = capsys.readouterr()
    assert code == NotASimulatorError.exit_code == 17
    assert "SIMSTATE" in err and "never to a real aircraft" in err and err.count("\n") == 1
    # asked for its truth, nothing else: no GPS_INPUT, no ARM, no mode change
    assert "GPS_INPUT" not in vehicle.got
    kinds = set(vehicle.got) - {"HEARTBEAT"}
    assert kinds == {"COMMAND_LONG"}


def test_a_vehicle_elsewhere_than_the_scenarios_start_is_refused(tmp_path):
    scenario = fixed_plan_scenario()
    far = dataclasses.replace(scenario, origin=LocalFrame(scenario.origin.lat_deg + 1.0, scenario.origin.lon_deg,
                                                          scenario.origin.alt_m))
    vehicle = FlyingVehicle(scenario, FlightOptions(speedup=SPEEDUP, telemetry_hz=TELEMETRY_HZ, gps_input=True))
    stub, transport, port = _stub(vehicle, 30.0)
    transport.close()
    try:
        with pytest.raises(VehicleSetupError, match="km from the scenario's start"):
            fly_with_tower_fixes(f"udpin:127.0.0.1:{port}", far, mission_items(scenario, PLAN_WAYPOINTS),
                                 timeout_s=30.0, heartbeat_timeout_s=5.0)
    finally:
        stub.stop()
    assert not vehicle.armed


@pytest.mark.parametrize("flag, value", [("--dataflash", "x.bin"), ("--track", "t.csv")])
def test_flight_outputs_need_tower_fixes(capsys, flag, value):
    code = main(["fly", "--connect", "udpin:127.0.0.1:9", flag, value])
    assert code == 2 and f"{flag} goes with --tower-fixes" in capsys.readouterr().err


def test_the_track_is_a_csv(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text(_fixed_plan_yaml())
    code = main(["fly", "--connect", "udpin:127.0.0.1:9", "--tower-fixes", str(path), "--track", str(path)])
    assert code == 2 and "is a .csv" in capsys.readouterr().err
    assert load_scenario(path).towers  # not written over


def test_the_survey_error_is_drawn_once(tmp_path):
    """On the ground every fix is the same surveyed point (one error for the flight), with its accuracy."""
    from mavplan.link.messages import SimState
    from mavplan.mission.item import deg_to_e7

    scenario = fixed_plan_scenario()
    src = TowerFeedSource(scenario, seed=9)
    lat, lon = scenario.origin.latlon_from_en(scenario.start_east_m, scenario.start_north_m)
    truth = SimState(deg_to_e7(float(lat)), deg_to_e7(float(lon)), 0.0, 920.0)
    fixes = {(f.lat_e7, f.lon_e7) for f in (src(truth, t, False) for t in np.arange(0.0, 5.0, 0.1))}
    assert len(fixes) == 1
    f = src(truth, 5.0, False)
    e, n = scenario.origin.en_from_latlon(f.lat_e7 * 1e-7, f.lon_e7 * 1e-7)
    assert f.horiz_accuracy_m == scenario.navigation.initial_sigma_m
    assert 0.0 < math.hypot(float(e) - scenario.start_east_m, float(n) - scenario.start_north_m) < 5 * f.horiz_accuracy_m
    other = TowerFeedSource(scenario, seed=10)(truth, 0.0, False)
    assert (other.lat_e7, other.lon_e7) != (f.lat_e7, f.lon_e7)


def _fixed_plan_yaml() -> str:
    import yaml

    from fixed_plan import fixed_plan_data  # tests/fixed_plan.py

    return yaml.safe_dump(fixed_plan_data())


def _waypoints(tmp_path):
    from mavplan.formats import write_mission

    path = tmp_path / "m.waypoints"
    write_mission(path, mission_items(fixed_plan_scenario(), PLAN_WAYPOINTS))
    return path


def test_a_vehicle_that_takes_no_fix_is_never_armed(tmp_path, capsys):
    """A MAVLink-GPS vehicle that ignores GPS_INPUT (its GPS is not the MAVLink one): no absolute position
    ever, so it is not armed (ArduPlane would arm and fly off on nothing); exit 17 naming the cause."""
    scenario = fixed_plan_scenario()
    path = tmp_path / "s.yaml"
    path.write_text(_fixed_plan_yaml())
    vehicle = FlyingVehicle(scenario, FlightOptions(speedup=SPEEDUP, telemetry_hz=TELEMETRY_HZ, gps_input=True))
    vehicle._gps_input = lambda msg: None  # deaf to GPS_INPUT
    stub, transport, port = _stub(vehicle, 30.0)
    try:
        MissionClient(transport, LinkOptions(heartbeat_timeout_s=5.0)).upload(mission_items(scenario, PLAN_WAYPOINTS))
        transport.close()
        code = main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--tower-fixes", str(path), "--arm-timeout-s", "3"])
    finally:
        stub.stop()
        transport.close()
    err = capsys.readouterr().err
    assert code == 17 and "no absolute position after 3 s" in err and "GPS1_TYPE 14" in err, err
    assert not vehicle.armed


def test_the_gps_denied_parameter_file_loads_as_mavproxy_reads_it(capsys):
    """missions/arduplane-gps-denied.parm through pymavlink's MAVParmDict.load (MAVProxy's `param load`):
    every line a parameter, the values docs/autopilot.md explains."""
    from pathlib import Path

    from pymavlink import mavparm

    path = Path(__file__).resolve().parents[1] / "missions" / "arduplane-gps-denied.parm"
    params = mavparm.MAVParmDict()
    assert params.load(str(path), use_excludes=False)
    assert "Invalid line" not in capsys.readouterr().out
    assert dict(params) == {
        "GPS1_TYPE": 14.0, "GPS1_DELAY_MS": 1.0, "GPS_AUTO_SWITCH": 0.0, "EK2_ENABLE": 0.0, "AHRS_EKF_TYPE": 3.0,
        "EK3_SRC1_POSXY": 3.0, "EK3_SRC1_VELXY": 0.0, "EK3_SRC1_POSZ": 1.0, "EK3_SRC1_VELZ": 0.0,
        "EK3_SRC1_YAW": 1.0, "AHRS_OPTIONS": 1.0, "ARSPD_OPTIONS": 0.0}
    doc = (path.parents[1] / "docs" / "autopilot.md").read_text()
    assert all(f"`{name}" in doc for name in params)  # every line explained


def test_a_vehicle_whose_gps_is_not_a_mavlink_gps_is_refused(tmp_path, capsys):
    """The stub without --gps-input flies on its own radios and says GPS1_TYPE 1: refused at once, exit 17."""
    scenario = fixed_plan_scenario()
    path = tmp_path / "s.yaml"
    path.write_text(_fixed_plan_yaml())
    vehicle = FlyingVehicle(scenario, FlightOptions(speedup=SPEEDUP, telemetry_hz=TELEMETRY_HZ))
    stub, transport, port = _stub(vehicle, 30.0)
    try:
        MissionClient(transport, LinkOptions(heartbeat_timeout_s=5.0)).upload(mission_items(scenario, PLAN_WAYPOINTS))
        transport.close()
        code = main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--tower-fixes", str(path)])
    finally:
        stub.stop()
        transport.close()
    err = capsys.readouterr().err
    assert code == 17 and "GPS1_TYPE is 1, not 14" in err and err.count("\n") == 1, err
    assert not vehicle.armed
