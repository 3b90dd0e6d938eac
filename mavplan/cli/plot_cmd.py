"""`mavplan plot`: a scenario (planned on the fly) or a mission file in, a route figure out."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

from ..common.errors import FileError, UsageError
from ..common.textfile import quote_untrusted
from ..jobs.mission_source import SCENARIO_EXTENSIONS, is_scenario_path
from ..jobs.verify_tracks import MAX_MC_RUNS
from .argtypes import SEED, whole
from .options import add_common_options, add_drift_options

EPILOG = """\
examples:
  mavplan plot missions/two_towns.yaml -o route.png
  mavplan plot two_towns.waypoints --scenario missions/two_towns.yaml -o route.svg
  mavplan plot two_towns.plan --scenario missions/two_towns.yaml -o route.pdf --json
  mavplan plot missions/two_towns.yaml -o verified.png --verify-runs 200 --wind-mps 3 --wind-deg 270

A scenario (.yaml) is planned first, as `mavplan plan` would (--seed
overrides planner.seed).  A mission file (.waypoints, .txt, .plan) has no
towers or noise model: --scenario names the scenario it is flown in; its
NAV_WAYPOINT items between S and G become the path, and the trajectory and
sigma(t) are predicted again with the scenario's model.  The figure's
format follows the output's extension (.png, .svg, .pdf).  An infeasible
path is drawn too (its title says INFEASIBLE); the exit code is 0 when the
figure was written.  --verify-runs N flies the first N flights of
`mavplan verify --runs N --seed K` (same noise draws, same drift options)
and adds their true tracks to the map and a third panel with their final
true positions about G.  Needs matplotlib: pip install 'mavplan[plot]'.
"""

def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plot",
        help="draw a route: towers, path, sigma ellipses, and sigma(t) against the bound",
        description="Draw a planned route (from a scenario) or a mission file's route: the map with the "
        "towers' coverage, the path and its 1-sigma ellipses, and the predicted sigma(t) against the bound.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", metavar="PLAN_OR_SCENARIO",
                   help="scenario (.yaml) to plan, or mission file (.waypoints, .txt, .plan) to draw")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="figure to write (.png, .svg or .pdf)")
    p.add_argument("--scenario", metavar="S.yaml", help="the scenario a mission file is flown in (towers, noise)")
    p.add_argument("--seed", type=int, default=None, metavar="N", help="override planner.seed (scenario input)")
    p.add_argument("--verify-runs", type=whole(0, MAX_MC_RUNS), default=0, metavar="N",
                   help="also fly N Monte Carlo flights (as `mavplan verify`) and draw their true tracks and "
                   "final positions (default 0: none)")
    p.add_argument("--verify-seed", type=SEED, default=1, metavar="K",
                   help="seed of the Monte Carlo noise draws (default 1, as `mavplan verify`)")
    add_drift_options(p)
    add_common_options(p)
    p.set_defaults(func=run)


def input_kind(path: str) -> str:
    """'scenario' or 'mission' from the input's extension, or a UsageError."""
    from ..formats import FORMATS

    if is_scenario_path(path):
        return "scenario"
    ext = os.path.splitext(path)[1].lower()
    if ext in FORMATS and FORMATS[ext][1]:
        return "mission"
    readable = [e for e, (_, can_read) in FORMATS.items() if can_read]
    got = f"'{ext}'" if ext else "no extension"
    raise UsageError(
        f"{path}: cannot plot {got}; give a scenario ({', '.join(SCENARIO_EXTENSIONS)}) "
        f"or a mission file ({', '.join(readable)})"
    )


def summary_dict(args, route, drawn, fmt: str, n_bytes: int, monte_carlo=None) -> dict:
    """The --json object (also the source of every number the human summary prints)."""
    from ..jobs.plot import coverage_runs, towers_in_range

    sc = route.scenario
    tr = route.trajectory
    st = route.straight_trajectory
    fig = drawn.figure
    width_in, height_in = fig.get_size_inches()
    arrival = tr.arrival_time_s if tr.arrived else None
    straight_s = sc.straight_line_time_s
    ratio = arrival / straight_s if arrival is not None and straight_s > 0 else None
    return {
        "input": args.input,
        "input_kind": route.kind,
        "scenario": sc.source,
        "name": sc.name,
        "source": route.source,
        "seed": route.plan.seed if route.plan is not None else None,
        "output": args.output,
        "format": fmt,
        "bytes": n_bytes,
        "width_in": float(width_in),
        "height_in": float(height_in),
        "dpi": float(fig.dpi),
        "width_px": int(round(width_in * fig.dpi)),
        "height_px": int(round(height_in * fig.dpi)),
        "layout": drawn.layout,
        "waypoints": len(route.waypoints_en),
        "feasible": bool(tr.feasible),
        "arrived": bool(tr.arrived),
        "arrival_time_s": arrival,
        "straight_line_time_s": straight_s,
        "time_ratio": ratio,
        "max_sigma_m": float(tr.max_sigma_m),
        "straight_line_max_sigma_m": float(st.max_sigma_m),
        "bound_m": sc.navigation.position_bound_m,
        "coverage_intervals": [
            {"start_s": float(tr.t_s[a]), "end_s": float(tr.t_s[b]),
             "towers": towers_in_range(sc, tr.east_m[a : b + 1], tr.north_m[a : b + 1])}
            for a, b in coverage_runs(tr.fixes)
        ],
        "waypoints_en": [{"east_m": float(e), "north_m": float(n)} for e, n in route.waypoints_en],
        "ellipse_scale": drawn.ellipse_scale,
        "ellipse_interval_s": drawn.ellipse_interval_s,
        "ellipses": drawn.ellipses,
        "monte_carlo": None if monte_carlo is None else {
            **monte_carlo.report.as_dict(),
            "tracks_drawn": len(monte_carlo.tracks_en),
            "drift": {"gyro_bias_deg_per_s": args.gyro_bias_deg_per_s, "wind_mps": args.wind_mps,
                      "wind_deg": args.wind_deg},
        },
    }


def _seconds(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "never"
    return f"{value:.1f} s ({value / 60.0:.1f} min)"


def _size(d: dict) -> str:
    if d["format"] == "png":
        return f"{d['width_px']}x{d['height_px']} px"
    return f"{d['width_in']:g}x{d['height_in']:g} in"


def format_summary(d: dict, verbose: int = 0) -> str:
    verdict = "feasible" if d["feasible"] else "INFEASIBLE"
    extra = f" ({(d['time_ratio'] - 1.0) * 100.0:+.1f}%)" if d["time_ratio"] is not None else ""
    relation = "<=" if d["max_sigma_m"] <= d["bound_m"] else ">"
    scale = f" x{d['ellipse_scale']:g}" if d["ellipse_scale"] != 1.0 else ""
    lines = [
        f"{d['name']}: {verdict} path with {d['waypoints']} waypoint{'' if d['waypoints'] == 1 else 's'} "
        f"({d['source']})",
        f"  arrival time        {_seconds(d['arrival_time_s'])}{extra}",
        f"  straight-line time  {_seconds(d['straight_line_time_s'])}",
        f"  max sigma           {d['max_sigma_m']:.2f} m {relation} bound {d['bound_m']:.2f} m "
        f"(straight line {d['straight_line_max_sigma_m']:.2f} m)",
        f"  feasible            {'yes' if d['feasible'] else 'no'}",
        f"  ellipses            {d['ellipses']} 1-sigma{scale}, every {d['ellipse_interval_s'] / 60.0:g} min",
    ]
    if verbose:
        for i, w in enumerate(d["waypoints_en"], start=1):
            lines.append(f"  W{i:<3d} east {w['east_m']:10.1f} m  north {w['north_m']:10.1f} m")
        for c in d["coverage_intervals"]:
            lines.append(f"  fixes {c['start_s'] / 60.0:6.1f} - {c['end_s'] / 60.0:6.1f} min  "
                         f"from {', '.join(c['towers']) or '-'}")
    mc = d["monte_carlo"]
    if mc is not None:
        lines.append(
            f"  monte carlo         {mc['runs']} flights (seed {mc['seed']}): {mc['success_rate']:.1%} end inside "
            f"the goal ball; max true error {mc['max_true_error_m']:.1f} m, on-board sigma up to "
            f"{mc['max_sigma_m']:.1f} m; {mc['tracks_drawn']} tracks drawn"
        )
    lines.append(f"  wrote               {quote_untrusted(d['output'])} ({d['format'].upper()}, {_size(d)}, {d['bytes']} bytes)")
    return "\n".join(lines)


def run(args) -> int:
    from ..common.atomic import refuse_overwriting_inputs
    from ..common.progress import progress_for
    from ..jobs.mission_source import load_or_plan
    from ..jobs.plot import figure_format, plot_route, require_matplotlib, write_figure
    from ..jobs.route_view import route_from_mission, route_from_plan
    from ..jobs.verify_tracks import monte_carlo_flights
    from ..scenario.load import load_scenario

    require_matplotlib()  # refuse before any work
    fmt = figure_format(args.output)
    folder = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(folder):
        raise FileError(f"{args.output}: cannot write: folder {folder} does not exist")
    refuse_overwriting_inputs([("-o", args.output)], [("PLAN_OR_SCENARIO", args.input), ("--scenario", args.scenario)])
    kind = input_kind(args.input)
    if kind == "scenario":
        if args.scenario:
            raise UsageError(f"--scenario is for mission-file input; {args.input} is a scenario already")
        with progress_for(args, "plan") as bar:
            loaded = load_or_plan(args.input, seed=args.seed, progress=bar.update)
        scenario = loaded.scenario
        route = route_from_plan(scenario, loaded.result)
        items = None
    else:
        if args.seed is not None:
            raise UsageError(f"--seed is the planner's seed and {args.input} is not planned; "
                             "--verify-seed seeds the Monte Carlo flights")
        if not args.scenario:
            raise UsageError(
                f"{args.input}: a mission file has no towers or noise model; "
                "name the scenario it is flown in with --scenario S.yaml"
            )
        scenario = load_scenario(args.scenario)
        items = load_or_plan(args.input).items()
        route = route_from_mission(scenario, items, source=args.input)

    monte_carlo = None
    if args.verify_runs:
        from ..mission.build import mission_items
        from ..sim import Drift

        drift = Drift.from_user(args.gyro_bias_deg_per_s, args.wind_mps, args.wind_deg)
        if items is None:
            items = mission_items(scenario, route.waypoints_en)
        with progress_for(args, "verify") as bar:
            monte_carlo = monte_carlo_flights(scenario, items, args.verify_runs, args.verify_seed, drift=drift,
                                              progress=bar.update)

    drawn = plot_route(route, monte_carlo=monte_carlo)
    n_bytes = write_figure(args.output, drawn.figure)

    d = summary_dict(args, route, drawn, fmt, n_bytes, monte_carlo)
    if args.json:
        print(json.dumps(d, indent=2, allow_nan=False))
    elif not args.quiet:
        print(format_summary(d, args.verbose))
    sys.stdout.flush()
    return 0
