"""`mavplan calibrate` on the real autopilot: ArduPlane SITL flies the calibration zig-zag GPS-denied, the fit reads its log.

ArduPlane runs with missions/arduplane-gps-denied.parm after plane.parm and
flies missions/calibration_zigzag.yaml on mavplan's tower fixes (`mavplan fly
--tower-fixes`); the driver keeps ArduPlane's DataFlash log, and the test runs
`mavplan calibrate` on it.  The error it must find is the one ArduPlane SITL
has built in: its plane model flies a true airspeed of EAS x EAS2TAS^2 while
the autopilot converts with EAS2TAS once (docs/calibrate.md), a scale error
of EAS2TAS / sqrt(ARSPD_RATIO / SIM_ARSPD_RATIO) - 1 = +4.9% at the zig-zag's
1040 m AMSL.  The calm air it flies in is the wind the fit must find.  A
second flight injects a steady wind (SIM_WIND).  Both fly in the background
beside the rest of the suite (tests/conftest.py).
benchmarks/bench_calibrate.py flies the other injected errors (airspeed
ratio, heading: BENCHMARKS.md "Calibration").
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import arduplane  # tests/arduplane.py
import pytest

_SKIP = arduplane.skip_reason()
pytestmark = [pytest.mark.arduplane, pytest.mark.skipif(_SKIP is not None, reason=_SKIP or "")]

SCENARIO = arduplane.REPO / "missions" / "calibration_zigzag.yaml"
FLIGHT_WALL_S = 600.0  # the zig-zag flies 380 s: 40 s of wall time at SPEEDUP 10
HOME_HEADING_DEG = 10.0  # the zig-zag's start heading


def fly_calibration(sitl, scenario_path: str, waypoints_path: str, log_out: str) -> dict:
    """Upload and fly the mission GPS-denied on tower fixes (`mavplan fly --tower-fixes`); copy the DataFlash
    log to `log_out`.  The driver of this test and of benchmarks/bench_calibrate.py (runs in the namespace)."""
    import contextlib
    import io
    import time

    from mavplan.cli import main
    from mavplan.formats import read_mission
    from mavplan.formats.dataflash import dataflash_path

    items = list(read_mission(waypoints_path))
    arduplane.upload_after_boot(sitl.connect, items)
    out, err = io.StringIO(), io.StringIO()
    logs = sitl.workdir / "logs"
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["fly", "--connect", sitl.connect, "--mission", waypoints_path, "--tower-fixes", scenario_path,
                     "--heartbeat-timeout-s", "30", "--arm-timeout-s", "300", "--timeout-s", str(FLIGHT_WALL_S),
                     "--json"])
    report = json.loads(out.getvalue() or "{}")
    time.sleep(2.0)  # the logger's last blocks reach the file
    shutil.copyfile(dataflash_path(logs), log_out)
    return {"exit": code, "flight_time_s": report.get("flight_time_s"), "true_miss_m": report.get("true_miss_m"),
            "stderr": err.getvalue()[-2000:]}


def sitl_copy(tmp: Path, name: str, wind: dict | None = None) -> Path:
    """The zig-zag with ArduPlane SITL's EAS2TAS (tests/test_arduplane.py) and `wind`, planned: its .waypoints."""
    from test_arduplane import _plan, _scenario_copy

    return _plan(_scenario_copy(tmp, name, wind, None, src=SCENARIO))


def parm_file(tmp: Path, name: str, values: dict[str, float]) -> Path:
    """A parameter file of `values`, loaded after plane.parm and the GPS-denied file."""
    path = tmp / f"{name}.parm"
    path.write_text("".join(f"{k} {v!r}\n" for k, v in values.items()))
    return path


def fly(tmp: Path, name: str, params: dict[str, float], wind: dict | None = None) -> tuple[dict, Path]:
    """Plan the zig-zag, fly it on a fresh ArduPlane with `params` injected; (driver result, log path)."""
    waypoints = sitl_copy(tmp, name, wind)
    log = tmp / f"{name}.BIN"
    home = (*arduplane.HOME[:3], HOME_HEADING_DEG)
    result = arduplane.run_driver(__file__, "fly_calibration",
                                  {"scenario_path": str(waypoints.with_suffix(".yaml")),
                                   "waypoints_path": str(waypoints), "log_out": str(log)},
                                  FLIGHT_WALL_S + 240.0, home=home,
                                  defaults=(str(arduplane.GPS_DENIED_PARM), str(parm_file(tmp, name, params))))
    return result, log


# the heading case: COMPASS_DEC 5 deg more than the simulator's field's declination at the zig-zag's home (the
# value ArduPlane SITL sets itself there, its log), COMPASS_AUTODEC 0: the autopilot's heading is 5 deg clockwise
# of the truth, b = -5 deg, until EKF3 corrects part of it from the fixes
HOME_DECLINATION_RAD = -0.020547
HEADING_INJECTED_DEG = 5.0
HEADING_PARAMS = {"COMPASS_AUTODEC": 0.0, "COMPASS_DEC": HOME_DECLINATION_RAD + math.radians(HEADING_INJECTED_DEG)}


def expected_scale_error(params: dict[str, float], cruise_alt_amsl_m: float) -> float:
    """ArduPlane SITL's airspeed scale error k (true TAS / the autopilot's TAS - 1) for these parameters.

    The plane model flies TAS = EAS x EAS2TAS^2 (the simulator applies the factor twice), the autopilot
    believes EAS_measured x EAS2TAS, and the pitot reads EAS x sqrt(ARSPD_RATIO / SIM_ARSPD_RATIO)."""
    from mavplan.scenario.atmosphere import eas2tas

    e2t = eas2tas(cruise_alt_amsl_m)
    ratio = params.get("ARSPD_RATIO", 2.0) / params.get("SIM_ARSPD_RATIO", 1.99)
    return e2t / math.sqrt(ratio) - 1.0


def _calm_calibration_flight() -> dict:
    result, log = fly(arduplane.session_dir("ardu_zigzag"), "zigzag_calm", {"SIM_WIND_SPD": 0.0})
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
    k_true = expected_scale_error({}, 1040.0)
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


WIND_INJECTED = {"SIM_WIND_SPD": 6.0, "SIM_WIND_DIR": 300.0}  # the simulator's steady wind, not in the plan


def _windy_calibration_flight() -> dict:
    result, log = fly(arduplane.session_dir("ardu_zigzag_wind"), "zigzag_wind", dict(WIND_INJECTED))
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
    k_true = expected_scale_error({}, 1040.0)
    assert abs(cal.airspeed_scale.value - k_true) <= 3.0 * cal.airspeed_scale.se, (cal.airspeed_scale, k_true)


def _heading_calibration_flight() -> dict:
    result, log = fly(arduplane.session_dir("ardu_zigzag_heading"), "zigzag_heading", dict(HEADING_PARAMS))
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
