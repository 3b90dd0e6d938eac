"""The promise on the firmware: a plan made with the fitted model, flown GPS-denied by ArduPlane SITL.

cell_route (which the calibration zig-zag never flew) takes ArduPlane SITL's
fitted navigation block (missions/navigation/arduplane-sitl.yaml: what
`mavplan calibrate` fitted on the zig-zag, the fixes as the autopilot gets
them, its own gain and its belief in a gap), is planned at the smallest
bound a path meets under that model (rounded up to 10 m: 120 m), and is
flown by ArduPlane with its airspeed sensor calibrated
(missions/arduplane-sitl-airspeed.parm; the plan's TAS/EAS 1.052, the
standard factor at the calibration zig-zag's altitude, with which this
test's record was flown: at cell_route's altitude that SITL flies 1.039,
`arduplane_flights.calibrated_eas2tas`, and with that factor four flights
of six diverged at the last gap's end, BENCHMARKS.md "The autopilot's
belief in a gap") on mavplan's tower fixes alone.
The plan's sigma(t) is the promise: the autopilot's true error beyond 3
sigma for at most 1% of the flight (BENCHMARKS.md "The autopilot's belief
in a gap": 0.16%, 0.19% and 0.53% in the flights before this test).  At
arrival the autopilot is on its final loiter's circle around G, so the
truth is within that circle's radius plus 3 sigma of G; inside the goal
ball is reported (calm flights: 129-148 m of 150), not asserted, since the
circle flown (120 m x EAS2TAS^2 = 133 m) leaves less than 3 sigma of the
ball.
"""

from __future__ import annotations

import csv
import io

import pytest
import yaml

from testkit import arduplane, arduplane_flights

_SKIP = arduplane.skip_reason()
pytestmark = [pytest.mark.arduplane, pytest.mark.skipif(_SKIP is not None, reason=_SKIP or "")]

FLIGHT_WALL_S = arduplane_flights.FLIGHT_WALL_S
SCENARIO = "cell_route"
PLAN_EAS2TAS = 1.052  # the standard TAS/EAS at the calibration zig-zag's 1040 m (the docstring)


def _fitted_flight() -> dict:
    from mavplan.scenario.load import load_scenario

    out = arduplane.session_dir("ardu_fitted")
    nav = yaml.safe_load(arduplane_flights.SITL_NAVIGATION.read_text())["navigation"]
    eas2tas = PLAN_EAS2TAS
    bound = arduplane_flights.smallest_bound_m(SCENARIO, out, nav, nav["fixes"], eas2tas)
    scenario = arduplane_flights.fitted_copy(SCENARIO, out, nav, nav["fixes"], bound, eas2tas)
    code, waypoints, summary = arduplane_flights.plan(scenario)
    assert code == 0, summary
    r = arduplane.run_driver(arduplane_flights.__file__, "fly_denied",
                             {"scenario_path": str(scenario), "waypoints_path": str(waypoints), "track": True},
                             FLIGHT_WALL_S + 180.0, home=arduplane_flights.scenario_home(load_scenario(scenario)),
                             defaults=(str(arduplane.GPS_DENIED_PARM), str(arduplane_flights.SITL_AIRSPEED_PARM)))
    r["bound_m"] = bound
    r["scenario_path"] = str(scenario)
    return r


BACKGROUND = {"fitted_flight": (_fitted_flight,)}  # flown beside the suite (tests/conftest.py)


@pytest.fixture(scope="module")
def fitted_flight():
    return arduplane.flown(_fitted_flight)


def test_the_fitted_plans_sigma_holds_on_arduplane_without_gps(fitted_flight):
    from mavplan.mission.build import flown_loiter_radius_m
    from mavplan.scenario.load import load_scenario

    r = fitted_flight["report"]
    assert r is not None, fitted_flight
    o = r["outcome"]
    assert o["completed"] and o["ended_by"] == "reached last item" and o["all_reached_in_order"], o
    assert r["arrived_by_estimate"]
    vs = r["vs_plan_sigma"]
    rows = list(csv.DictReader(io.StringIO(fitted_flight["track_csv"])))
    assert len(rows) > 1000 and vs["rows"] > 1000
    over3 = vs["share_over"]["3"]
    sigma_end = float(rows[-1]["plan_sigma_m"])
    circle = flown_loiter_radius_m(load_scenario(fitted_flight["scenario_path"]))
    print(f"{SCENARIO} fitted, bound {fitted_flight['bound_m']:g} m, GPS-denied: over 1/2/3 sigma "
          f"{vs['share_over']['1']:.1%} / {vs['share_over']['2']:.1%} / {over3:.2%}, NEES mean {vs['nees_mean']:.2f}, "
          f"true error p95 {r['true_error_m']['p95']:.0f} m, true miss {r['true_miss_m']:.1f} m (goal "
          f"{r['goal_radius_m']:g} m, loiter circle {circle:.0f} m, 3 sigma {3 * sigma_end:.0f} m), exit "
          f"{fitted_flight['exit']}")
    assert over3 <= 0.01, vs  # the promise: under 3 x the plan's sigma for at least 99% of the flight
    assert r["true_miss_m"] <= circle + 3.0 * sigma_end, (r["true_miss_m"], circle, sigma_end)
    assert fitted_flight["exit"] in (0, 14)  # 14: the autopilot believed it arrived, the truth outside the ball
