"""A plan made with the fitted airframe model, flown GPS-denied by ArduPlane SITL: does its sigma hold?

    python benchmarks/bench_fitted.py [--scenario two_towns] [--nav NAV.yaml] [--fixes gps_input]
        [--bound-m auto] [--parm EXTRA.parm] [--eas2tas calibrated|F] [--repeat 1] [--keep DIR]

The scenario (a bundled one, which the calibration zig-zag never flew) is
copied for ArduPlane SITL (`testkit.arduplane_flights.bundled_copy`, calm),
its navigation block takes the fitted keys (``--nav``: a ``navigation:``
block written by ``mavplan calibrate``; default the SITL's fitted block,
missions/navigation/arduplane-sitl.yaml, fitted on a zig-zag flown with
missions/arduplane-sitl-airspeed.parm) and ``navigation.fixes`` (default gps_input:
the one isotropic position per step ArduPlane is fed, nothing coarser than
100 m).  With ``--bound-m auto`` the bound is the smallest one a path meets
under that model (``mavplan plan`` says it when the scenario's own bound
is infeasible), rounded up to the next 10 m.  The plan is flown by the
suite's GPS-denied driver (`testkit.arduplane_flights.fly_denied`: ``mavplan
fly --tower-fixes``, ArduPlane loaded with missions/arduplane-gps-denied.parm
and ``--parm``; ``--eas2tas``: the TAS/EAS the plan flies with, when the
parameters change it, e.g. an airspeed sensor calibrated with ARSPD_RATIO:
``calibrated`` takes the one ArduPlane SITL flies at the scenario's
altitude with ``--parm``'s ARSPD_RATIO, `testkit.arduplane_flights.calibrated_eas2tas`,
1.039 for latlon and cell_route), and the flight's report printed: the share of the flight
over 1, 2, 3 x the plan's sigma (the promise: at most 1% over 3 sigma), the
largest ratio, the true miss against the goal radius.  ``--keep DIR``: the
scenario, the mission, each flight's report (JSON), track (``mavplan fly
--track`` CSV: truth, estimate, plan's sigma by time) and DataFlash log
(``flightN.BIN``) are written there.  ``--verify-runs N`` (default 200, 0:
none): the same plan flown N times by ``mavplan verify`` (the model's own
Monte Carlo, the same error sources), printed beside the flights: its share
of flight steps beyond 3 sigma and its NEES mean, against each flight's
NEES mean against the plan's covariance (2 for a consistent 2-D error).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from mavplan.scenario.load import load_scenario
from testkit import arduplane, arduplane_flights

REPO = arduplane.REPO
FLIGHT_WALL_S = 3600.0


def monte_carlo(scenario: Path, waypoints: Path, runs: int) -> dict:
    """`mavplan verify` of the plan: the model's own Monte Carlo of it (success, steps over 3 sigma, NEES)."""
    cmd = [sys.executable, "-m", "mavplan", "verify", str(waypoints), "--scenario", str(scenario), "--runs",
           str(runs), "--workers", "1", "--json", "--yes"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    try:
        d = json.loads(r.stdout)
    except json.JSONDecodeError:
        return {"exit": r.returncode, "error": r.stderr.strip()[-300:]}
    return {"exit": r.returncode, "runs": d.get("runs"), "success_rate": d.get("success_rate"),
            "over_3sigma_fraction": d.get("over_3sigma_fraction"), "nees_mean": d.get("nees_mean"),
            "goal_miss_p99_m": d.get("goal_miss_p99_m")}


def eas2tas_arg(text: str) -> str | float:
    """--eas2tas: 'calibrated' or a number > 0."""
    if text == "calibrated":
        return text
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected 'calibrated' or a number > 0, got {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="two_towns")
    ap.add_argument("--nav", default=None, help="a navigation: block (YAML) from mavplan calibrate")
    ap.add_argument("--fixes", default="gps_input", choices=("gps_input", "range_bearing"))
    ap.add_argument("--bound-m", default="auto")
    ap.add_argument("--parm", default=None, help="parameters loaded after missions/arduplane-gps-denied.parm")
    ap.add_argument("--eas2tas", type=eas2tas_arg, default=None,
                    help="the plan's TAS/EAS: a number, or 'calibrated' (with --parm's ARSPD_RATIO; default: the SITL's own)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--keep", default=None, help="write the scenario, mission, reports and tracks here")
    ap.add_argument("--verify-runs", type=int, default=200, help="mavplan verify's flights of the same plan (0: none)")
    a = ap.parse_args(argv)
    why = arduplane.skip_reason()
    if why:
        print(f"bench_fitted: cannot run ArduPlane SITL: {why}", file=sys.stderr)
        return 1
    if a.eas2tas == "calibrated":
        if a.parm is None:
            print("bench_fitted: --eas2tas calibrated needs --parm (its ARSPD_RATIO)", file=sys.stderr)
            return 2
        a.eas2tas = arduplane_flights.calibrated_eas2tas(a.scenario, Path(a.parm))
    nav_path = arduplane_flights.SITL_NAVIGATION if a.nav is None else Path(a.nav)
    nav = yaml.safe_load(nav_path.read_text())["navigation"]
    with tempfile.TemporaryDirectory(prefix="bench-fitted-") as tmp:
        out = Path(tmp)
        bound = (arduplane_flights.smallest_bound_m(a.scenario, out, nav, a.fixes, a.eas2tas) if a.bound_m == "auto"
                 else float(a.bound_m))
        scenario = arduplane_flights.fitted_copy(a.scenario, out, nav, a.fixes, bound, a.eas2tas)
        code, waypoints, summary = arduplane_flights.plan(scenario)
        print(f"{a.scenario}: navigation {json.dumps(nav)}, fixes {a.fixes}, bound {bound:g} m: plan exit {code}, "
              f"{summary.get('arrival_time_s')} s, max sigma {summary.get('max_sigma_m')} m", flush=True)
        if code != 0:
            return 1
        home = arduplane_flights.scenario_home(load_scenario(scenario))
        defaults = [str(arduplane.GPS_DENIED_PARM)] + ([str(Path(a.parm).resolve())] if a.parm else [])
        keep = Path(a.keep) if a.keep else None
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            for f in (scenario, waypoints):
                (keep / f.name).write_bytes(f.read_bytes())
        if a.verify_runs > 0:
            print(json.dumps({"verify": monte_carlo(scenario, waypoints, a.verify_runs)}), flush=True)
        for i in range(a.repeat):
            r = arduplane.run_driver(arduplane_flights.__file__, "fly_denied",
                                     {"scenario_path": str(scenario), "waypoints_path": str(waypoints),
                                      "flight_wall_s": FLIGHT_WALL_S, "track": keep is not None,
                                      "log_out": None if keep is None else str((keep / f"flight{i}.BIN").resolve())},
                                     FLIGHT_WALL_S + 300.0, home=home, defaults=tuple(defaults))
            if keep is not None:
                (keep / f"flight{i}.csv").write_text(r.pop("track_csv", "") or "")
                (keep / f"flight{i}.json").write_text(json.dumps(r, indent=1))
            rep = r["report"] or {}
            vs = rep.get("vs_plan_sigma", {})
            e = rep.get("true_error_m", {})
            print(json.dumps({"exit": r["exit"], "true_miss_m": rep.get("true_miss_m"),
                              "goal_radius_m": rep.get("goal_radius_m"), "planned_s": rep.get("planned_time_s"),
                              "flown_s": rep.get("flight_time_s"), "error_m": e,
                              "share_over": vs.get("share_over"), "max_ratio": vs.get("max_ratio"),
                              "nees_mean": vs.get("nees_mean"),
                              "fixes": rep.get("fixes"), "outside_coverage": r.get("gps_fix_rows_outside_coverage")}),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
