"""`mavplan calibrate` on the real autopilot: ArduPlane SITL flies the calibration zig-zag GPS-denied, the fit reads its log.

ArduPlane runs with missions/arduplane-gps-denied.parm after plane.parm and
flies missions/calibration_zigzag.yaml on mavplan's tower fixes (`mavplan fly
--tower-fixes`); the driver keeps ArduPlane's DataFlash log, and the test runs
`mavplan calibrate` on it.  The error it must find is the one ArduPlane SITL
has built in: its plane model flies a true airspeed of EAS x EAS2TAS^2 while
the autopilot converts with EAS2TAS once (docs/calibrate.md), a scale error
of EAS2TAS / sqrt(ARSPD_RATIO / SIM_ARSPD_RATIO) - 1 = +4.9% at the zig-zag's
1040 m AMSL.  The calm air it flies in is the wind the fit must find.  A
second flight injects a steady wind (SIM_WIND), a third a compass declination
5 deg wrong.  All fly in the background beside the rest of the suite
(tests/conftest.py), by `testkit.arduplane_flights.calibration_flight`, with
which benchmarks/bench_calibrate.py flies the other injected errors too
(airspeed ratio: BENCHMARKS.md "Calibration").
"""

from __future__ import annotations

import json
import math

import pytest

from testkit import arduplane, arduplane_flights

_SKIP = arduplane.skip_reason()
pytestmark = [pytest.mark.arduplane, pytest.mark.skipif(_SKIP is not None, reason=_SKIP or "")]


def _calm_calibration_flight() -> dict:
    result, log = arduplane_flights.calibration_flight(arduplane.session_dir("ardu_zigzag"), "zigzag_calm",
                                                       {"SIM_WIND_SPD": 0.0})
    return dict(result, log=str(log))


BACKGROUND = {"calm_flight": (_calm_calibration_flight,)}  # flown beside the suite (tests/conftest.py)


@pytest.fixture(scope="module")
def calm_flight():
    return arduplane.flown(_calm_calibration_flight)


def test_calibrate_finds_arduplane_sitl_built_in_airspeed_error(calm_flight, tmp_path):
    """The fit's tolerance: 3 of its standard errors (from the flight's own residuals), and no tighter than
    0.01 in scale and 0.3 m/s in wind: one five-leg flight's floor (the expected +4.9% is the standard
    atmosphere's EAS2TAS, which ArduPlane takes from its barometer; the residual rms is ~0.26 m/s)."""
    import contextlib
    import io

    import yaml

    from mavplan.cli import main

    # the mission flown to its end; whether it arrived inside the goal ball (exit 0, else 14) is not the fit's
    assert calm_flight["exit"] in (0, 14) and calm_flight["flight_time_s"], calm_flight
    nav = tmp_path / "nav.yaml"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["calibrate", calm_flight["log"], "-o", str(nav), "--json"])
    assert code == 0
    fit = json.loads(buf.getvalue())
    k = fit["airspeed_scale"]
    k_true = arduplane_flights.expected_scale_error({}, 1040.0)
    assert abs(k["estimate"] - k_true) <= max(3.0 * k["se"], 0.01), (k, k_true)
    w = fit["wind"]
    assert math.hypot(w["east_mps"], w["north_mps"]) <= max(3.0 * w["se_mps"], 0.3), w
    assert len(fit["legs"]) == 5 and fit["seconds_without_aiding"] > 250.0, fit["legs"]
    block = yaml.safe_load(nav.read_text())["navigation"]
    assert block["airspeed_scale_sigma"] >= abs(k_true)
    # the heading the autopilot dead-reckons with: the fit (velocities) against its own yaw (the log's XKF1
    # against SIM), within 3 SE of the fit and no tighter than 0.3 deg
    b = fit["heading_bias_deg"]
    assert abs(b["estimate"] - fit["logged_heading_bias_deg"]) <= max(3.0 * b["se"], 0.3), fit
    # the autopilot's fix gain: the model's belief replayed on the firmware's own fixes follows EKF3's logged
    # variance (six SITL zig-zag logs: median ratio 0.93-1.02, rms log ratio 0.12-0.27)
    ap = fit["autopilot_velocity_noise_mps_per_sqrt_s"]
    assert ap["fitted"] and ap["stretches"] >= 2, ap
    assert 0.8 <= ap["median_sigma_ratio"] <= 1.25 and ap["rms_log_ratio"] < 0.35, ap
    assert 0.05 < ap["estimate"] < 3.0 and block["fixes"] == "gps_input", ap


WIND_INJECTED = {"SIM_WIND_SPD": 6.0, "SIM_WIND_DIR": 300.0}  # the simulator's steady wind, not in the plan


def _windy_calibration_flight() -> dict:
    result, log = arduplane_flights.calibration_flight(arduplane.session_dir("ardu_zigzag_wind"), "zigzag_wind",
                                             dict(WIND_INJECTED))
    return dict(result, log=str(log))


BACKGROUND["wind_flight"] = (_windy_calibration_flight,)


@pytest.fixture(scope="module")
def wind_flight():
    return arduplane.flown(_windy_calibration_flight)


def test_calibrate_finds_an_injected_wind(wind_flight, tmp_path):
    """SIM_WIND 6 m/s from 300 deg, which the autopilot learns while it has fixes: the fit finds the wind
    the flight had, each component within 3 of its standard errors (measured: +4.10 / -2.97 m/s, SE 1.03,
    against +5.20 / -3.00), and the built-in airspeed error within 3 SE."""
    from mavplan.jobs.calibrate import calibrate, read_flight_log

    assert wind_flight["exit"] in (0, 14) and wind_flight["flight_time_s"], wind_flight
    cal = calibrate(read_flight_log(wind_flight["log"]))
    spd, frm = WIND_INJECTED["SIM_WIND_SPD"], math.radians(WIND_INJECTED["SIM_WIND_DIR"])
    want = (-spd * math.sin(frm), -spd * math.cos(frm))  # the air moves towards 120 deg
    se = cal.wind_se_mps
    assert se < 2.0, se  # a fit that knows the wind, not one that can say nothing
    assert all(abs(got - w) <= 3.0 * se for got, w in zip(cal.wind_en_mps, want)), (cal.wind_en_mps, want, se)
    k_true = arduplane_flights.expected_scale_error({}, 1040.0)
    assert abs(cal.airspeed_scale.value - k_true) <= 3.0 * cal.airspeed_scale.se, (cal.airspeed_scale, k_true)


def _heading_calibration_flight() -> dict:
    result, log = arduplane_flights.calibration_flight(arduplane.session_dir("ardu_zigzag_heading"), "zigzag_heading",
                                                       dict(arduplane_flights.HEADING_PARAMS))
    return dict(result, log=str(log))


BACKGROUND["heading_flight"] = (_heading_calibration_flight,)


@pytest.fixture(scope="module")
def heading_flight():
    return arduplane.flown(_heading_calibration_flight)


def test_calibrate_finds_the_heading_error_the_autopilot_flies_with(heading_flight):
    """A compass declination 5 deg wrong.  EKF3 corrects part of it while it has fixes (in the bench's flight
    it kept 2.7 deg): what the dead reckoning turns by, and what the fit must find, is the heading error
    the autopilot has on the legs, its own yaw (XKF1) against the simulator's (SIM), independent of the
    velocities the fit uses.  Tolerance: 3 SE of the fit (SE ~0.8 deg), no tighter than 0.3 deg; and the
    injected error shows: more than 1 deg left, clockwise (b < 0)."""
    from mavplan.jobs.calibrate import calibrate, read_flight_log

    assert heading_flight["exit"] in (0, 14) and heading_flight["flight_time_s"], heading_flight
    cal = calibrate(read_flight_log(heading_flight["log"]))
    b, logged = cal.heading_bias_deg, cal.logged_heading_bias_deg
    assert math.isfinite(logged) and logged < -1.0, (b, logged)
    assert abs(b.value - logged) <= max(3.0 * b.se, 0.3), (b, logged)
    assert b.value < 0 and cal.heading_bias_deg.sigma >= abs(logged), b
