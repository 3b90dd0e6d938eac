"""The flights the tests and the benchmarks fly on ArduPlane SITL: scenario copies for the SITL, planning, drivers.

A scenario flown on ArduPlane SITL is a copy of a bundled one with the
SITL's airspeed conversion (`SITL_EAS2TAS`, below) and, for the windy case,
the same wind in the plan and in the simulator (`WIND`, with the bound
raised to `WIND_BOUND_M` where the scenario's own cannot be met in it):
`scenario_copy`, `bundled_copy`; `plan` plans it with ``mavplan plan``.
The drivers (`fly_plan`, `fly_denied`, `fly_calibration`) run inside the
private network namespace next to ArduPlane (`testkit.arduplane.run_driver`
with this file): upload, fly with GPS, fly GPS-denied on tower fixes (``mavplan
fly --tower-fixes``), keep the DataFlash log.  `calibration_flight` plans and
flies the calibration zig-zag with parameters injected (`HEADING_PARAMS`: a
compass declination 5 deg wrong); `expected_scale_error` is the airspeed
error ArduPlane SITL flies with them.

This file is loaded by path inside the namespace (`run_driver`): its imports
are absolute.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

from testkit import arduplane

# ArduPlane SITL's plane model flies faster through the air than the standard atmosphere says for
# the airspeed its autopilot holds: with DO_CHANGE_SPEED 18 (EAS) its ground speed in still air at
# 1040 m AMSL is 19.92 m/s, a TAS / EAS of 1.107, where the standard atmosphere (what a real
# aircraft's pitot sees, mavplan's default) gives 1.052 (1.107 is 1.052 squared).  The flights
# therefore set vehicle.eas2tas to the measured 1.107: they are about flying the plan's true
# airspeed, and the SITL's conversion is not a real aircraft's.
SITL_EAS2TAS = 1.107
WIND = {"speed_mps": 5.0, "from_deg": 65.0}
WIND_BOUND_M = 100.0  # 5 m/s of wind costs ~26% ground speed upwind: more time out of coverage
FLIGHT_WALL_S = 600.0
COVERAGE_SLACK_M = 5.0  # the truth rows are 0.02-0.1 s apart: where the plane was when its GPS row was logged
CALIBRATION_SCENARIO = arduplane.REPO / "missions" / "calibration_zigzag.yaml"
CALIBRATION_HOME_HEADING_DEG = 10.0  # the zig-zag's start heading
# the calibration's heading case: COMPASS_DEC 5 deg more than the simulator's field's declination at the zig-zag's
# home (the value ArduPlane SITL sets itself there, its log), COMPASS_AUTODEC 0: the autopilot's heading is 5 deg
# clockwise of the truth, b = -5 deg, until EKF3 corrects part of it from the fixes
HOME_DECLINATION_RAD = -0.020547
HEADING_INJECTED_DEG = 5.0
HEADING_PARAMS = {"COMPASS_AUTODEC": 0.0, "COMPASS_DEC": HOME_DECLINATION_RAD + math.radians(HEADING_INJECTED_DEG)}


def scenario_copy(out_dir: Path, name: str, wind: dict | None, bound_m: float | None, *,
                  src: Path = arduplane.REPO / "missions" / "two_towns.yaml", eas2tas: float = SITL_EAS2TAS) -> Path:
    """`src` (default two_towns) written to out_dir/NAME.yaml with vehicle.eas2tas, the wind and the bound
    (None: the scenario's own)."""
    import yaml

    data = yaml.safe_load(Path(src).read_text())
    data["vehicle"]["eas2tas"] = eas2tas
    if wind is not None:
        data["wind"] = dict(wind)
    if bound_m is not None:
        data["navigation"]["max_position_sigma_m"] = bound_m
    out = Path(out_dir) / f"{name}.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def scenario_home(scenario) -> tuple[float, float, float, float]:
    """ArduPlane's home for `scenario`'s flight: its start (lat, lon), the origin's altitude, its start heading."""
    lat, lon = scenario.origin.latlon_from_en(scenario.start_east_m, scenario.start_north_m)
    return float(lat), float(lon), float(scenario.origin.alt_m), float(scenario.start_heading_deg)


def sitl_eas2tas(scenario) -> float:
    """ArduPlane SITL's TAS/EAS: the standard atmosphere's factor squared (1.107 at 1040 m, measured)."""
    from mavplan.mission.build import eas2tas

    return round(eas2tas(scenario) ** 2, 4)  # scenario without vehicle.eas2tas: the standard factor


def standard_sitl_eas2tas(src: Path) -> float:
    """`sitl_eas2tas` of the scenario file `src` at its altitude, whatever its own vehicle.eas2tas says."""
    import dataclasses

    from mavplan.scenario.load import load_scenario

    sc = load_scenario(src)
    return sitl_eas2tas(dataclasses.replace(sc, vehicle=dataclasses.replace(sc.vehicle, eas2tas=None)))


def bundled_copy(src: Path, out_dir: Path, case: str, bound_m: float | None) -> Path:
    """`scenario_copy` of any bundled scenario for case "calm" or "wind" (`WIND`), with the EAS2TAS the SITL
    flies at that scenario's altitude (`sitl_eas2tas`)."""
    standard = standard_sitl_eas2tas(src)
    return scenario_copy(out_dir, f"{Path(src).stem}_{case}", WIND if case == "wind" else None, bound_m, src=src,
                         eas2tas=standard)


# ArduPlane SITL's fitted navigation block and its airspeed calibration (missions/: what they were fitted on)
SITL_NAVIGATION = arduplane.REPO / "missions" / "navigation" / "arduplane-sitl.yaml"
SITL_AIRSPEED_PARM = arduplane.REPO / "missions" / "arduplane-sitl-airspeed.parm"
SIM_ARSPD_RATIO = 1.99  # the simulated pitot's ratio (plane.parm), against the autopilot's ARSPD_RATIO


def calibrated_eas2tas(name: str, parm: Path = SITL_AIRSPEED_PARM) -> float:
    """The TAS/EAS to plan bundled scenario `name` with for ArduPlane SITL loaded with `parm` (its ARSPD_RATIO):
    the plane flies TAS = EAS x EAS2TAS^2 (`sitl_eas2tas`) and its pitot reads EAS x sqrt(ARSPD_RATIO /
    SIM_ARSPD_RATIO) (`expected_scale_error`), so a plan whose airspeed item asks for speed / this factor
    flies its speed: 1.049 at the calibration zig-zag's 1040 m, 1.039 at latlon's and cell_route's 942 m,
    1.020 at tower_chain's 760 m (a constant 1.052 flew tower_chain 2.8% slow: 21.39 m/s of 22)."""
    from mavplan.formats.param_files import read_parameter_file

    ratio = read_parameter_file(parm).values["ARSPD_RATIO"] / SIM_ARSPD_RATIO
    return round(standard_sitl_eas2tas(arduplane.REPO / "missions" / f"{name}.yaml") / math.sqrt(ratio), 4)


def fitted_copy(name: str, out: Path, nav: dict, fixes: str, bound_m: float | None,
                eas2tas: float | None = None) -> Path:
    """The bundled scenario `name` for the SITL (calm) with the fitted navigation keys `nav`, the fix model,
    the bound (None: the scenario's own) and the TAS/EAS (None: the SITL's own)."""
    import yaml

    path = bundled_copy(arduplane.REPO / "missions" / f"{name}.yaml", out, "calm", bound_m)
    data = yaml.safe_load(path.read_text())
    if eas2tas is not None:
        data["vehicle"]["eas2tas"] = eas2tas
    data["navigation"].update(nav)
    data["navigation"]["fixes"] = fixes
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def smallest_bound_m(name: str, out: Path, nav: dict, fixes: str, eas2tas: float | None) -> float:
    """The smallest bound a path meets under the fitted model (``mavplan plan`` says it when the scenario's own
    bound is not met), rounded up to 10 m; the scenario's own when it is met."""
    code, _, summary = plan(fitted_copy(name, out, nav, fixes, None, eas2tas))
    if code == 0:
        return float(summary["bound_m"]) if "bound_m" in summary else math.nan
    b = summary.get("min_feasible_bound_m")
    if b is None:
        raise RuntimeError(f"the plan failed without a smallest bound: {summary}")
    return math.ceil(float(b) / 10.0) * 10.0


def plan(scenario_path: Path) -> tuple[int, Path, dict]:
    """``mavplan plan SCENARIO -o SCENARIO.waypoints --json``: (exit code, the mission's path, the summary)."""
    out = Path(scenario_path).with_suffix(".waypoints")
    r = subprocess.run([sys.executable, "-m", "mavplan", "plan", str(scenario_path), "-o", str(out), "--json"],
                       cwd=arduplane.REPO, capture_output=True, text=True, timeout=1800, env=arduplane.checkout_env())
    try:
        summary = json.loads(r.stdout)
    except json.JSONDecodeError:
        summary = {"stderr": r.stderr[-2000:]}
    return r.returncode, out, summary


def set_params(connect: str, values: dict[str, float]) -> dict:
    """PARAM_SET each value (3 tries) and return what the vehicle echoed (in a driver)."""
    import time

    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(connect, source_system=255, source_component=190, dialect="ardupilotmega")
    try:
        conn.wait_heartbeat(timeout=30)
        got = {}
        for name, value in values.items():
            for _ in range(3):
                conn.mav.param_set_send(conn.target_system, conn.target_component, name.encode(), float(value),
                                        mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                deadline = time.monotonic() + 1.0
                while time.monotonic() < deadline and name not in got:
                    m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
                    if m is not None and m.param_id == name:
                        got[name] = float(m.param_value)
                if name in got:
                    break
        return got
    finally:
        conn.close()


def fly_plan(sitl, scenario_path: str, waypoints_path: str, wind: dict | None,
             flight_wall_s: float = FLIGHT_WALL_S) -> dict:
    """Driver: upload, set the simulator's wind, fly the mission with GPS (`mavplan.link.fly.fly_mission`) and
    compare the flight with the plan."""
    from mavplan.formats import read_mission
    from mavplan.jobs.flight_report import with_plan_comparison
    from mavplan.link.client import LinkOptions, MissionClient
    from mavplan.link.fly import fly_mission
    from mavplan.link.transport import MavlinkTransport
    from mavplan.scenario.load import load_scenario

    scenario = load_scenario(scenario_path)
    items = list(read_mission(waypoints_path))
    out: dict = {}
    with MavlinkTransport(sitl.connect) as tr:
        client = MissionClient(tr, LinkOptions(heartbeat_timeout_s=30.0))
        client.wait_heartbeat()
        out["upload"] = client.upload(items).as_dict()
    if wind is not None:
        out["wind_set"] = set_params(sitl.connect, {"SIM_WIND_SPD": wind["speed_mps"],
                                                     "SIM_WIND_DIR": wind["from_deg"]})
    outcome = fly_mission(sitl.connect, timeout_s=flight_wall_s, heartbeat_timeout_s=30.0, items=items,
                          arrival_radius_m=scenario.goal_radius_m)
    outcome = with_plan_comparison(scenario, outcome)
    out["outcome"] = outcome.as_dict()
    out["goal_radius_m"] = scenario.goal_radius_m
    return out


def fly_denied(sitl, scenario_path: str, waypoints_path: str, wind: dict | None = None,
               flight_wall_s: float = FLIGHT_WALL_S, track: bool = False, log_out: str | None = None) -> dict:
    """Driver: upload, `mavplan fly --tower-fixes` itself, then ArduPlane's own log against its truth.
    ``wind``: SIM_WIND_SPD / SIM_WIND_DIR set before the flight; ``track``: return the --track CSV rows;
    ``log_out``: copy the flight's DataFlash log there."""
    import contextlib
    import io
    import shutil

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
        set_params(sitl.connect, {"SIM_WIND_SPD": wind["speed_mps"], "SIM_WIND_DIR": wind["from_deg"]})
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
    if log_out is not None:
        shutil.copyfile(dataflash_path(logs), log_out)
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


def fly_calibration(sitl, scenario_path: str, waypoints_path: str, log_out: str) -> dict:
    """Driver: upload and fly the mission GPS-denied on tower fixes (`mavplan fly --tower-fixes`); copy the
    DataFlash log to `log_out`."""
    import contextlib
    import io
    import shutil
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


def calibration_flight(tmp: Path, name: str, params: dict[str, float],
                       wind: dict | None = None) -> tuple[dict, Path]:
    """Plan the calibration zig-zag (with the SITL's EAS2TAS and `wind`), fly it GPS-denied on a fresh
    ArduPlane with `params` loaded after plane.parm and the GPS-denied file; (driver result, log path)."""
    code, waypoints, summary = plan(scenario_copy(tmp, name, wind, None, src=CALIBRATION_SCENARIO))
    if code != 0:
        raise arduplane.HarnessError(f"mavplan plan exit {code}: {summary}")
    parm = Path(tmp) / f"{name}.parm"
    parm.write_text("".join(f"{k} {v!r}\n" for k, v in params.items()))
    log = Path(tmp) / f"{name}.BIN"
    home = (*arduplane.HOME[:3], CALIBRATION_HOME_HEADING_DEG)
    result = arduplane.run_driver(__file__, "fly_calibration",
                                {"scenario_path": str(waypoints.with_suffix(".yaml")),
                                 "waypoints_path": str(waypoints), "log_out": str(log)},
                                FLIGHT_WALL_S + 240.0, home=home, defaults=(str(arduplane.GPS_DENIED_PARM), str(parm)))
    return result, log


def expected_scale_error(params: dict[str, float], cruise_alt_amsl_m: float) -> float:
    """ArduPlane SITL's airspeed scale error k (true TAS / the autopilot's TAS - 1) for these parameters.

    The plane model flies TAS = EAS x EAS2TAS^2 (the simulator applies the factor twice), the autopilot
    believes EAS_measured x EAS2TAS, and the pitot reads EAS x sqrt(ARSPD_RATIO / SIM_ARSPD_RATIO)."""
    from mavplan.scenario.atmosphere import eas2tas

    e2t = eas2tas(cruise_alt_amsl_m)
    ratio = params.get("ARSPD_RATIO", 2.0) / params.get("SIM_ARSPD_RATIO", SIM_ARSPD_RATIO)
    return e2t / math.sqrt(ratio) - 1.0


__all__ = ["HEADING_INJECTED_DEG", "HEADING_PARAMS", "SITL_EAS2TAS", "WIND", "WIND_BOUND_M", "bundled_copy",
           "calibration_flight", "expected_scale_error", "fly_calibration", "fly_denied", "fly_plan", "plan",
           "scenario_copy", "scenario_home", "set_params", "sitl_eas2tas"]
