"""The plan against the real autopilot: every bundled scenario flown by ArduPlane SITL, calm and windy.

    python benchmarks/bench_autopilot.py [--only two_towns] [--cases calm,wind] [--jobs 2]

For each feasible scenario in missions/ (infeasible.yaml has no plan: mavplan
refuses it, exit 4, and there is nothing to fly) and each case:

* calm: the scenario as it is;
* wind: ``wind: {speed_mps: 5, from_deg: 65}`` in the scenario (the planner
  plans in it) and the same wind in SITL (SIM_WIND_SPD / SIM_WIND_DIR set
  before arming), with the sigma bound raised to ``WIND_BOUND_M`` where the
  scenario's own bound cannot be met in that wind (the planner says
  infeasible: the upwind legs take longer outside coverage);

it plans the scenario (``mavplan plan``), uploads the mission to a fresh
ArduPlane in a private network namespace (testkit/arduplane.py), flies it with
``mavplan.link.fly.fly_mission`` (`testkit.arduplane_flights.fly_plan`, the
flight of tests/test_arduplane.py) and prints, per flight, the planned and flown
time, the distance of ArduPlane's TRUE track (SIMSTATE) from the planned
path (p50/p95/max) and the max sigma recomputed along that track with the
scenario's towers, against the plan's and the bound.  Targets: time within
3%, p95 < 40 m, sigma under the bound.

Every scenario gets ``vehicle.eas2tas: 1.107`` (ArduPlane SITL's measured
TAS/EAS at two_towns' altitude, see testkit/arduplane_flights.py; the other
scenarios' altitudes are set to the square of the standard factor, which is
what the SITL flies: checked per flight as ground speed / airspeed) and
ArduPlane's home at the scenario's start, heading its start heading.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from testkit import arduplane, arduplane_flights

REPO = Path(__file__).resolve().parents[1]
FLIGHT_WALL_S = 1500.0  # tower_chain in wind: ~5000 s simulated


def run_case(src: Path, case: str, tmp: Path) -> dict:
    from mavplan.scenario.load import load_scenario

    row: dict = {"scenario": src.stem, "case": case}
    path = arduplane_flights.bundled_copy(src, tmp, case, None)
    rc, wps, summary = arduplane_flights.plan(path)
    if rc == 4 and case == "wind":  # the scenario's bound cannot be met in this wind: a looser one
        path = arduplane_flights.bundled_copy(src, tmp, case, arduplane_flights.WIND_BOUND_M)
        rc, wps, summary = arduplane_flights.plan(path)
        row["bound_raised_to_m"] = arduplane_flights.WIND_BOUND_M
    row["plan_rc"] = rc
    if rc != 0:
        row["skipped"] = f"mavplan plan exit {rc}"
        return row
    sc = load_scenario(path)
    row["eas2tas"] = sc.vehicle.eas2tas
    home = arduplane_flights.scenario_home(sc)
    t0 = time.monotonic()
    r = arduplane.run_driver(arduplane_flights.__file__, "fly_plan",
                             {"scenario_path": str(path), "waypoints_path": str(wps),
                              "wind": arduplane_flights.WIND if case == "wind" else None, "flight_wall_s": FLIGHT_WALL_S},
                             timeout_s=FLIGHT_WALL_S + 120, home=home)
    row["wall_s"] = round(time.monotonic() - t0, 1)
    o = r["outcome"]
    row.update(completed=o["completed"], ended_by=o["ended_by"], reached_in_order=o["all_reached_in_order"],
               plan=o["plan"], planned_max_sigma_m=summary.get("max_sigma_m"))
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated scenario stems (default: all in missions/)")
    ap.add_argument("--cases", default="calm,wind")
    ap.add_argument("--jobs", type=int, default=2, help="flights at once (one ArduPlane each)")
    ap.add_argument("--json", default=None, help="write the rows here too")
    a = ap.parse_args(argv)
    why = arduplane.skip_reason()
    if why:
        print(f"bench_autopilot: cannot run ArduPlane SITL: {why}", file=sys.stderr)
        return 1
    names = a.only.split(",") if a.only else sorted(p.stem for p in (REPO / "missions").glob("*.yaml"))
    cases = a.cases.split(",")
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-autopilot-") as tmp, ThreadPoolExecutor(a.jobs) as pool:
        futures = [pool.submit(run_case, REPO / "missions" / f"{n}.yaml", c, Path(tmp)) for n in names for c in cases]
        for f in futures:
            row = f.result()
            rows.append(row)
            print(json.dumps(row), flush=True)
    print()
    print(f"{'scenario':12} {'case':5} {'plan s':>7} {'flown s':>7} {'dt %':>6} {'p50 m':>6} {'p95 m':>6} "
          f"{'max m':>6} {'sig plan':>8} {'sig flown':>9} {'bound':>5}")
    for r in rows:
        p = r.get("plan")
        if not p:
            print(f"{r['scenario']:12} {r['case']:5} {r.get('skipped', 'no comparison')}")
            continue
        print(f"{r['scenario']:12} {r['case']:5} {p['planned_time_s']:7.0f} {p['flight_time_s']:7.0f} "
              f"{100 * p['time_error']:+6.1f} {p['path_p50_m']:6.1f} {p['path_p95_m']:6.1f} {p['path_max_m']:6.1f} "
              f"{p['planned_max_sigma_m']:8.1f} {p['max_sigma_m']:9.1f} {p['bound_m']:5.0f}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    ok = all(r.get("plan") and abs(r["plan"]["time_error"]) <= 0.03 and r["plan"]["path_p95_m"] < 40
             and r["plan"]["max_sigma_m"] < r["plan"]["bound_m"] for r in rows if "skipped" not in r)
    return 0 if ok else 2


if __name__ == "__main__":
    sys.exit(main())
