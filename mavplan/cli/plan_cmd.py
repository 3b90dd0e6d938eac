"""`mavplan plan`: scenario in, mission file(s) and trajectory CSV out."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

from ..common.errors import InfeasibleError, UsageError
from ..common.textfile import quote_untrusted
from .argtypes import SEED
from .options import add_common_options

MISSION_FORMATS = (".waypoints", ".txt", ".plan")  # the uploadable ones get the plan's assumptions beside them

EPILOG = """\
examples:
  mavplan plan missions/two_towns.yaml -o two_towns.waypoints --trajectory two_towns.csv
  mavplan plan missions/two_towns.yaml -o out.waypoints -o out.plan -o out.geojson --json
  mavplan plan missions/infeasible.yaml --allow-infeasible -o best_effort.waypoints
  mavplan plan missions/two_towns.yaml --vehicle my_plane.param -o two_towns.waypoints
  mavplan plan missions/two_towns.yaml --vehicle udpin:127.0.0.1:14550 -o two_towns.waypoints

The mission format follows each output's extension (.waypoints, .plan,
.geojson, .kml).  When no path meets the scenario's covariance bound the
command says so, with the best sigma reached, writes no file and exits 4;
--allow-infeasible writes the best path found anyway (still exit 4).
Every output is checked before planning starts (extension, folder exists
and is writable, not a device, FIFO or directory; a symbolic link is
written through to its file) and all of them are written all or nothing:
if one cannot be written, none is replaced.

--vehicle takes the aircraft's parameters (a Mission Planner .param, a
MAVProxy saved file, a QGroundControl .params, or a live connection, which
is also asked for its barometer): what the scenario leaves open (guidance,
acceptance and loiter radii, airspeed, tightest turn, climb-out, air
density) comes from them, and a value the scenario states that the vehicle
contradicts is an error (exit 2) unless the scenario lists the key under
override_vehicle.  Beside each .waypoints/.txt/.plan output the plan's
assumptions are written (NAME.assumptions.json, docs/formats.md), which
mavplan upload checks against the vehicle before it sends anything.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan the fastest path under the covariance bound and write the mission",
        description="Plan the fastest path from start to goal whose predicted position sigma stays "
        "under the scenario's bound, and write it as a MAVLink mission.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO.yaml", help="scenario file (see missions/)")
    p.add_argument("-o", "--output", action="append", default=[], metavar="OUT",
                   help="mission file to write; repeat for several formats")
    p.add_argument("--trajectory", metavar="OUT.csv", help="write the predicted trajectory as CSV")
    p.add_argument("--seed", type=SEED, default=None, metavar="N", help="override planner.seed (0 .. 2^63-1)")
    p.add_argument("--allow-infeasible", action="store_true",
                   help="write the files even when no path meets the bound (exit code stays 4)")
    p.add_argument("--vehicle", metavar="FILE|CONN",
                   help="plan for this aircraft: its parameter file (.param, .parm, .params) or a connection "
                        "string (udpin:127.0.0.1:14550, tcp:HOST:PORT, /dev/ttyUSB0,57600) to read them live")
    add_common_options(p)
    p.set_defaults(func=run)


def _seconds(value: float) -> str:
    if not math.isfinite(value):
        return "never"
    return f"{value:.1f} s ({value / 60.0:.1f} min)"


def vehicle_dict(fitted) -> dict | None:
    """What the plan took from the vehicle (`mavplan.scenario.from_vehicle.FittedScenario`), JSON-safe."""
    if fitted is None:
        return None
    t = fitted.terms
    return {"source": t.source, "autopilot": t.autopilot, "parameters": t.count,
            "filled": [{"key": f.key, "value": f.value, "parameter": f.parameter} for f in fitted.filled],
            "overridden": [{"key": f.key, "vehicle_value": f.value, "parameter": f.parameter}
                           for f in fitted.overridden],
            "notes": list(fitted.notes)}


def summary_dict(scenario, result, outputs: list[str], trajectory_path: str | None, fitted=None,
                 assumptions: list[str] | None = None) -> dict:
    """The --json object (also the source of every number the human summary prints)."""
    wp = result.waypoints_en
    lat, lon = scenario.origin.latlon_from_en(wp[:, 0], wp[:, 1]) if len(wp) else ([], [])
    arrival = result.arrival_time_s if math.isfinite(result.arrival_time_s) else None
    ratio = result.time_ratio if arrival is not None and math.isfinite(result.time_ratio) else None
    return {
        "scenario": scenario.source,
        "name": scenario.name,
        "method": result.method,
        "objective": result.objective,
        "seed": result.seed,
        "feasible": result.feasible,
        "arrived": arrival is not None,
        "arrival_time_s": arrival,
        "straight_line_time_s": result.straight_line_time_s,
        "time_ratio": ratio,
        "max_sigma_m": result.max_sigma_m,
        "bound_m": result.bound_m,
        "evaluations": result.evaluations,
        "iterations": result.iterations,
        "particles": result.particles,
        "wall_s": result.wall_s,
        "time_budget_hit": bool(getattr(result, "time_budget_hit", False)),
        "time_budget_s": scenario.planner.time_budget_s,
        "waypoints": [
            {"east_m": float(e), "north_m": float(n), "lat_deg": float(la), "lon_deg": float(lo)}
            for (e, n), la, lo in zip(wp, lat, lon)
        ],
        "outputs": list(outputs),
        "assumptions": list(assumptions or []),
        "trajectory_csv": trajectory_path,
        "vehicle": vehicle_dict(fitted),
        **certificate_dict(result),
    }


def certificate_dict(result) -> dict:
    """The quality certificate of a plan (planners.certificate.certify), JSON-safe."""
    lb = getattr(result, "lower_bound_s", None)
    bn = getattr(result, "bottleneck", None)
    return {
        "lower_bound_s": lb if lb is not None and math.isfinite(lb) else None,
        "optimality_gap": getattr(result, "gap", None),
        "certified_infeasible": lb is not None and not math.isfinite(lb),
        "min_feasible_bound_m": getattr(result, "min_feasible_bound_m", None),
        "certified_min_bound_m": getattr(result, "certified_min_bound_m", None),
        "bottleneck": None if bn is None else {"from": bn[0], "to": bn[1], "uncovered_m": bn[2]},
        "certificate_note": getattr(result, "certificate_note", None),
    }


def format_summary(d: dict, verbose: int = 0) -> str:
    verdict = "feasible" if d["feasible"] else "INFEASIBLE"
    lines = [
        f"{quote_untrusted(d['name'])}: {verdict} path with {len(d['waypoints'])} waypoint{'' if len(d['waypoints']) == 1 else 's'} "
        f"({d['method']}, objective {d['objective']}, seed {d['seed']})",
    ]
    arrival = d["arrival_time_s"]
    extra = f" ({(d['time_ratio'] - 1.0) * 100.0:+.1f}%)" if d["time_ratio"] is not None else ""
    lines.append(f"  arrival time        {_seconds(arrival if arrival is not None else math.inf)}{extra}")
    lines.append(f"  straight-line time  {_seconds(d['straight_line_time_s'])}")
    relation = "<=" if d["max_sigma_m"] <= d["bound_m"] else ">"
    lines.append(f"  max sigma           {d['max_sigma_m']:.2f} m {relation} bound {d['bound_m']:.2f} m")
    lines.append(f"  feasible            {'yes' if d['feasible'] else 'no'}")
    lines.append(f"  evaluations         {d['evaluations']} ({d['iterations']} iterations, {d['particles']} particles)")
    lines.append(f"  wall time           {d['wall_s']:.3f} s")
    if d.get("time_budget_hit"):
        lines.append(f"  time budget         reached: the swarm stopped at planner.time_budget_s {d['time_budget_s']:g} s "
                     f"after {d['iterations']} iterations (best path so far)")
    if d.get("certificate_note"):
        lines.append(f"  lower bound         none: {d['certificate_note']}")
    elif d.get("certified_infeasible"):
        lines.append("  lower bound         none: no flight of any shape meets the bound (certified)")
    elif d.get("lower_bound_s") is not None:
        gap = f" (optimality gap {d['optimality_gap'] * 100.0:.1f}%)" if d.get("optimality_gap") is not None else ""
        lines.append(f"  lower bound         {_seconds(d['lower_bound_s'])}{gap}")
    if d.get("min_feasible_bound_m") is not None:
        lines.append(f"  smallest bound met  {d['min_feasible_bound_m']:.2f} m (a path meets it)")
    if d.get("bottleneck"):
        b = d["bottleneck"]
        lines.append(f"  bottleneck          {quote_untrusted(b['from'])} -> {quote_untrusted(b['to'])}, {b['uncovered_m'] / 1000.0:.1f} km without fixes")
    v = d.get("vehicle")
    if v:
        from ..scenario.vehicle_params import AUTOPILOT_NAMES

        name = AUTOPILOT_NAMES[v["autopilot"]]
        lines.append(f"  vehicle             {name} parameters from {quote_untrusted(v['source'])} ({v['parameters']} read)")
        for f in v["filled"]:
            value = f["value"] if isinstance(f["value"], str) else f"{f['value']:.6g}"
            lines.append(f"    {f['key']:<28s}{value} ({f['parameter']})")
        for f in v["overridden"]:
            lines.append(f"    {f['key']:<28s}kept over the vehicle's {f['parameter']} (override_vehicle)")
        for note in v["notes"]:
            lines.append(f"    note: {note}")
    if verbose:
        for i, w in enumerate(d["waypoints"], start=1):
            lines.append(
                f"  W{i:<3d} east {w['east_m']:10.1f} m  north {w['north_m']:10.1f} m  "
                f"lat {w['lat_deg']:.7f}  lon {w['lon_deg']:.7f}"
            )
    for path in d["outputs"]:
        lines.append(f"  wrote               {quote_untrusted(path)}")
    for path in d.get("assumptions", []):
        lines.append(f"  wrote               {quote_untrusted(path)} (the plan's assumptions)")
    if d["trajectory_csv"]:
        lines.append(f"  wrote               {quote_untrusted(d['trajectory_csv'])} (trajectory)")
    return "\n".join(lines)


def _warn_loiter_outside_goal(scenario) -> None:
    """A final loiter whose circle, as the autopilot flies it, is not inside the goal ball: the vehicle on it is
    never inside (`mavplan fly` ends the flight on that circle), whatever its error."""
    import warnings

    from ..common.errors import PlanWarning
    from ..mission.build import flown_loiter_radius_m

    flown = flown_loiter_radius_m(scenario)
    if flown is None or flown < scenario.goal_radius_m:
        return
    m = scenario.mission
    given = m.loiter_radius_m if m.loiter_radius_m is not None else scenario.vehicle.min_turn_radius_m
    how = f" ({given:g} m widened by EAS2TAS^2, as ArduPlane does)" if m.autopilot == "ardupilot" else ""
    warnings.warn(PlanWarning(
        f"{scenario.source}: the final loiter's circle, {flown:.0f} m{how}, is not inside the goal ball "
        f"(goal.radius_m {scenario.goal_radius_m:g}): on it the vehicle is never inside; lower "
        "mission.loiter_radius_m or raise goal.radius_m"), stacklevel=2)


def run(args) -> int:
    from ..common.atomic import check_writable, refuse_overwriting_inputs, write_atomic_all
    from ..common.progress import progress_for
    from ..formats import dumps_mission, format_of
    from ..formats.assumptions_file import assumptions_path, dumps_assumptions
    from ..formats.trajectory_csv import trajectory_csv_text
    from ..mission.assumptions import plan_assumptions
    from ..mission.build import mission_items
    from ..planners import plan_scenario
    from ..scenario.load import load_scenario

    # every output is checked before planning (extension, folder, not a device or FIFO) ...
    outputs = list(args.output) + ([args.trajectory] if args.trajectory else [])
    for path in args.output:
        format_of(path)
    if args.trajectory is not None and os.path.splitext(args.trajectory)[1].lower() != ".csv":
        raise UsageError(f"--trajectory {quote_untrusted(args.trajectory)}: the trajectory is written as CSV: "
                         "give a .csv name")
    sidecars = list(dict.fromkeys(assumptions_path(p) for p in args.output if format_of(p) in MISSION_FORMATS))
    refuse_overwriting_inputs(
        [("-o", p) for p in args.output] + [("--trajectory", args.trajectory)]
        + [("the assumptions file", p) for p in sidecars],
        [("SCENARIO", args.scenario), ("--vehicle", args.vehicle)],
    )
    for path in outputs + sidecars:
        check_writable(path)
    fitted = None
    if args.vehicle:
        from ..jobs.vehicle_source import read_vehicle
        from ..scenario.from_vehicle import fit_scenario
        from ..scenario.load import load_scenario_data

        data = load_scenario_data(args.scenario)  # a file that is not YAML is said before the vehicle is asked
        fitted = fit_scenario(data, read_vehicle(args.vehicle), source=args.scenario)
        scenario = fitted.scenario
    else:
        scenario = load_scenario(args.scenario)
    _warn_loiter_outside_goal(scenario)
    with progress_for(args, "plan") as bar:
        result = plan_scenario(scenario, seed=args.seed, progress=bar.update)

    write = result.feasible or args.allow_infeasible
    written: list[str] = []
    trajectory_path = None
    if write:  # ... and written all or nothing: no file is replaced unless every one can be
        items = mission_items(scenario, result.waypoints_en)
        files = [(path, dumps_mission(path, items, scenario=scenario, trajectory=result.trajectory))
                 for path in args.output]
        if args.trajectory:
            files.append((args.trajectory, trajectory_csv_text(result.trajectory, scenario.origin)))
        if sidecars:
            text = dumps_assumptions(plan_assumptions(scenario, items))
            files += [(path, text) for path in sidecars]
        write_atomic_all(files)
        written = list(args.output)
        trajectory_path = args.trajectory

    d = summary_dict(scenario, result, written, trajectory_path, fitted, sidecars if write else [])
    if args.json:
        print(json.dumps(d, indent=2, allow_nan=False))
    elif not args.quiet:
        print(format_summary(d, args.verbose))
    sys.stdout.flush()

    if not result.feasible:
        if not result.trajectory.arrived:
            why = "the best path found never reaches the goal ball"
        else:
            why = f"best max sigma reached {result.max_sigma_m:.2f} m > bound {result.bound_m:.2f} m"
            if scenario.navigation.gate_binds:
                why += (f" (navigation.fix_gate_m {scenario.navigation.fix_gate_m:g} m / 3: beyond its gate the "
                        "autopilot refuses the fixes)")
        files = "files written anyway (--allow-infeasible)" if write else \
            "no file written (--allow-infeasible writes the best path anyway)"
        if getattr(result, "min_feasible_bound_m", None) is not None:
            why += f"; the smallest bound a path meets is {result.min_feasible_bound_m:.2f} m"
        if getattr(result, "bottleneck", None):
            why += f" (bottleneck: {quote_untrusted(result.bottleneck[0])} -> {quote_untrusted(result.bottleneck[1])})"
        raise InfeasibleError(f"{scenario.source}: no feasible path: {why}; {files}")
    return 0
