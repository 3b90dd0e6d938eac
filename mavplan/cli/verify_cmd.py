"""`mavplan verify`: Monte Carlo flights of a mission through the stub's vehicle (local cluster or Dask)."""

from __future__ import annotations

import argparse
import json
import sys

from .argtypes import FRACTION
from .options import (
    RUNS,
    add_cluster_options,
    add_common_options,
    add_drift_options,
    add_noise_seed_option,
    backend_from_args,
)

EPILOG = """\
examples:
  mavplan verify two_towns.waypoints --scenario missions/two_towns.yaml --runs 1000 --seed 1
  mavplan verify missions/two_towns.yaml --runs 500 --json            (plans the scenario first)
  mavplan verify two_towns.waypoints --scenario missions/two_towns.yaml --wind-mps 3 --wind-deg 270

Each flight is the SITL stub's vehicle: the true aircraft drifts with the
scenario's noise model (plus the optional gyro bias and wind the planner did
not know), takes tower fixes where its TRUE position is in range, estimates
its position with the on-board EKF and steers on that estimate.  Success: the
true position is inside the goal ball when the vehicle believes it arrived.
The same --seed gives the same numbers whatever the number of cores, and
whether the flights run in process (--workers 1, and the default below 50000
runs), on the local cluster of processes (the default) or on a Dask cluster
(--scheduler tcp://host:8786).

exit codes: 0 success rate >= --min-success, 14 below it, 2 bad input,
3 malformed mission file, 4 (scenario given as MISSION) no feasible plan.
"""


def register(subparsers) -> None:
    from ..verify import DEFAULT_MIN_SUCCESS

    p = subparsers.add_parser(
        "verify",
        help="Monte Carlo: fly the mission N times with drift, measure the true errors and filter consistency",
        description="Fly MISSION many times through the SITL stub's vehicle model (truth with drift, tower "
        "fixes, on-board EKF, guidance on the estimate) and report success rate, true errors, on-board sigma "
        "against the bound and the EKF's consistency (NEES).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("mission", metavar="MISSION", help="mission file (.waypoints, .plan) or a scenario .yaml to plan")
    p.add_argument("--scenario", metavar="S.yaml", help="the scenario the mission was planned in "
                   "(towers, noise model, goal); required unless MISSION is a scenario")
    p.add_argument("--runs", type=RUNS, default=1000, metavar="N", help="number of flights (default 1000)")
    add_noise_seed_option(p)
    p.add_argument("--min-success", type=FRACTION, default=DEFAULT_MIN_SUCCESS, metavar="F",
                   help=f"exit 14 when the success rate is below this (default {DEFAULT_MIN_SUCCESS})")
    add_drift_options(p)
    add_cluster_options(p)
    add_common_options(p)
    p.set_defaults(func=run)


def load_mission_and_scenario(mission: str, scenario_path: str | None):
    """(scenario, items) from the command line: a mission file with --scenario, or a scenario to plan."""
    from ..errors import InfeasibleError, UsageError
    from ..load import is_scenario_path, load_or_plan
    from ..scenario import load_scenario

    if not is_scenario_path(mission) and not scenario_path:
        raise UsageError(f"{mission}: a mission file needs --scenario S.yaml (its towers, noise model and goal)")
    flown_in = load_scenario(scenario_path) if scenario_path else None
    loaded = load_or_plan(mission)
    if loaded.planned and not loaded.result.feasible:
        raise InfeasibleError(f"{mission}: no feasible path (best max sigma {loaded.result.max_sigma_m:.1f} m); "
                              "plan with --allow-infeasible and verify the mission file to fly it anyway")
    return (flown_in if flown_in is not None else loaded.scenario), loaded.items()


def run(args) -> int:
    from ..progress import progress_for
    from ..sim import Drift
    from ..verify import check_success, format_report, spec_from_mission

    scenario, items = load_mission_and_scenario(args.mission, args.scenario)
    drift = Drift.from_user(args.gyro_bias_deg_per_s, args.wind_mps, args.wind_deg)
    spec = spec_from_mission(scenario, items, drift)
    from ..cluster import verify_on

    with backend_from_args(args, flights=args.runs) as backend, progress_for(args, "verify") as bar:
        report = verify_on(backend, spec, args.runs, args.seed, progress=bar.update)
    d = report.as_dict()
    d.update(mission=args.mission, scenario=scenario.source, min_success=args.min_success,
             passed=report.success_rate >= args.min_success,
             drift={"gyro_bias_deg_per_s": args.gyro_bias_deg_per_s, "wind_mps": args.wind_mps,
                    "wind_deg": args.wind_deg})
    if args.json:
        print(json.dumps(d, indent=2, allow_nan=False))
    elif not args.quiet:
        print(format_report(report))
    sys.stdout.flush()
    check_success(report, args.min_success)
    return 0
