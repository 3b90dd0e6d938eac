"""The real autopilot without GPS: ArduPlane SITL flies the bundled two_towns plan on mavplan's tower fixes.

ArduPlane runs with missions/arduplane-gps-denied.parm after plane.parm: its
GPS is a MAVLink GPS and the only position aiding it has are the GPS_INPUT
fixes `mavplan fly --tower-fixes` sends from the simulator's truth.  The
driver flies the command itself, then reads ArduPlane's own DataFlash log:
what its GPS driver received (GPS rows) beside the simulator's truth (SIM
rows), so "no fix reaches the autopilot outside every tower's coverage" is
checked on the autopilot's side, not on mavplan's.

The figures this flight gives (true error against the plan's sigma, the
autopilot's own sigma) are reported, not asserted: they are the model's
test, and BENCHMARKS.md "GPS-denied" has them with their cause.
"""

from __future__ import annotations

import arduplane  # tests/arduplane.py
import pytest

_SKIP = arduplane.skip_reason()
pytestmark = [pytest.mark.arduplane, pytest.mark.skipif(_SKIP is not None, reason=_SKIP or "")]

FLIGHT_WALL_S = 600.0
COVERAGE_SLACK_M = 5.0  # the truth rows are 0.02-0.1 s apart: where the plane was when its GPS row was logged


def _fly_denied(sitl, scenario_path: str, waypoints_path: str, wind: dict | None = None,
                flight_wall_s: float = FLIGHT_WALL_S, track: bool = False) -> dict:
    """Driver: upload, `mavplan fly --tower-fixes` itself, then ArduPlane's own log against its truth.
    ``wind``: SIM_WIND_SPD / SIM_WIND_DIR set before the flight; ``track``: return the --track CSV rows."""
    import contextlib
    import io
    import json
    import math

    import numpy as np
    from pymavlink import DFReader

    from mavplan.cli import main
    from mavplan.formats import read_mission
    from mavplan.formats.dataflash import dataflash_path
    from mavplan.scenario.load import load_scenario

    scenario = load_scenario(scenario_path)
    items = list(read_mission(waypoints_path))
    arduplane.upload_after_boot(sitl.connect, items)
    if wind is not None:
        from test_arduplane import _set_params

        _set_params(sitl.connect, {"SIM_WIND_SPD": wind["speed_mps"], "SIM_WIND_DIR": wind["from_deg"]})
    out = io.StringIO()
    logs = sitl.workdir / "logs"
    track_csv = sitl.workdir / "track.csv"
    with contextlib.redirect_stdout(out):
        code = main(["fly", "--connect", sitl.connect, "--mission", waypoints_path, "--tower-fixes", scenario_path,
                     "--dataflash", str(logs), "--heartbeat-timeout-s", "30", "--arm-timeout-s", "300",
                     "--timeout-s", str(flight_wall_s), "--track", str(track_csv), "--json"])
    if not out.getvalue().strip():  # the flight did not end (exit 16) or never started: nothing to read
        return {"exit": code, "report": None}
    report = json.loads(out.getvalue())
    # what ArduPlane's GPS driver got, against where the simulated plane truly was (its own log)
    start_us = report["mission_start_boot_s"] * 1e6
    log = DFReader.DFReader_binary(dataflash_path(logs), zero_time_base=False)
    sim_t, sim_e, sim_n, gps = [], [], [], []
    while True:
        m = log.recv_match(type=["SIM", "GPS"])
        if m is None:
            break
        if m.get_type() == "SIM":
            e, n = scenario.origin.en_from_latlon(m.Lat, m.Lng)
            sim_t.append(m.TimeUS)
            sim_e.append(float(e))
            sim_n.append(float(n))
        elif m.TimeUS >= start_us:
            gps.append((m.TimeUS, int(m.Status)))
    sim_t, sim_e, sim_n = np.array(sim_t, dtype=float), np.array(sim_e), np.array(sim_n)
    towers = [(t.east_m, t.north_m, t.range_m) for t in scenario.towers]
    fix_rows = outside = 0
    for t_us, status in gps:
        if status < 3:
            continue
        fix_rows += 1
        e, n = float(np.interp(t_us, sim_t, sim_e)), float(np.interp(t_us, sim_t, sim_n))
        if not any(1.0 - COVERAGE_SLACK_M <= math.hypot(te - e, tn - n) <= r + COVERAGE_SLACK_M for te, tn, r in towers):
            outside += 1
    result = {"exit": code, "report": report, "gps_rows_in_flight": len(gps), "gps_fix_rows_in_flight": fix_rows,
              "gps_fix_rows_outside_coverage": outside}
    if track:
        result["track_csv"] = track_csv.read_text()
    return result


def _denied_flight() -> dict:
    from test_arduplane import _plan, _scenario_copy

    scenario = _scenario_copy(arduplane.session_dir("ardu_denied"), "two_towns", None, None)
    return arduplane.run_driver(__file__, "_fly_denied", {"scenario_path": str(scenario),
                                                          "waypoints_path": str(_plan(scenario))},
                                FLIGHT_WALL_S + 180.0, defaults=(str(arduplane.GPS_DENIED_PARM),))


BACKGROUND = {"flight": (_denied_flight,)}  # flown beside the suite (tests/conftest.py)


@pytest.fixture(scope="module")
def flight():
    return arduplane.flown(_denied_flight)


def test_arduplane_flies_two_towns_without_gps(flight):
    """The whole mission flown GPS-denied, arrival by the autopilot's own estimate, the truth then inside the
    goal ball, every figure reported.

    Arrival is the autopilot on its final loiter's circle (120 m, inside the 150 m ball), where its estimate
    takes it, not where the estimate first crosses the ball's edge (there the truth is 150 m plus the error
    along the approach: outside half of the time; misses of 140-153 m in earlier flights).  Near G the
    autopilot has town B's fixes: measured true misses 129-135 m.  The true error along the flight
    against the plan's sigma is reported, not asserted: on this firmware it is over 3 sigma for much of the
    flight (BENCHMARKS.md "GPS-denied"; issue "A model true to the airframe").  The flight time: the
    autopilot steers by its estimate, which wanders up to ~200 m from the truth, so the flown path is not
    the planned one; 10 % (the 2 % of the GPS flights plus a 2 km loop back to a waypoint missed by the
    estimate) is what the product must hold."""
    r = flight["report"]
    assert r is not None, flight
    assert r["true_miss_m"] <= r["goal_radius_m"], (r["true_miss_m"], r["goal_radius_m"])
    assert flight["exit"] == 0, (flight["exit"], r["true_miss_m"])
    o = r["outcome"]
    assert o["completed"] and o["ended_by"] == "reached last item" and o["all_reached_in_order"], o
    assert r["arrived_by_estimate"]
    assert abs(r["flight_time_s"] - r["planned_time_s"]) / r["planned_time_s"] < 0.10, r
    assert r["fixes"]["sent_in_flight"] > 100 and r["fixes"]["no_fix_in_flight"] > 100
    assert r["autopilot"]["rows"] > 1000  # its own variances, from its DataFlash log
    assert 0.0 < r["true_error_m"]["p50"] <= r["true_error_m"]["p95"] <= r["true_error_m"]["max"]
    print(f"two_towns GPS-denied: true miss {r['true_miss_m']:.0f} m (goal {r['goal_radius_m']:.0f} m), "
          f"flight {r['flight_time_s']:.0f} s (plan {r['planned_time_s']:.0f} s), true error p95 "
          f"{r['true_error_m']['p95']:.0f} m, over 3 sigma {r['vs_plan_sigma']['share_over']['3']:.1%}")


def test_no_fix_reaches_arduplane_outside_every_towers_coverage(flight):
    assert flight["gps_rows_in_flight"] > 1000
    assert flight["gps_fix_rows_in_flight"] > 100
    assert flight["gps_fix_rows_outside_coverage"] == 0, flight
