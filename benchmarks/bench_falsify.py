"""Falsification run of the quality certificate: N random small scenarios, a hard search for flights in each.

Run: ``python benchmarks/bench_falsify.py [--scenarios 200] [--seed 1] [--de-iterations 60]``

The scenarios and the search are testkit/falsify_cases.py's (the same as tests/test_falsify.py,
which runs a few dozen of them under hypothesis in CI): S or G inside one or several discs,
overlapping discs, towers at S or G, P0 above or below the bound, coverage margins, thinned
fixes; every planner method plus differential evolution over 1 and 2 waypoints.  Prints the
contradictions (must be 0), how many scenarios had a feasible flight, how many were certified
infeasible, the mean gap of the best flight found to the lower bound, and the runtime.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mavplan.model import ModelParams
from mavplan.planners.bounds import lower_bound
from mavplan.scenario.load import scenario_from_dict
from testkit.falsify_cases import RngDraw, contradictions, scenario_data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--de-iterations", type=int, default=60)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    bad = 0
    infeasible = 0
    for i in range(args.scenarios):
        data = scenario_data(RngDraw(np.random.default_rng([args.seed, i])))
        lb = lower_bound(ModelParams.from_scenario(scenario_from_dict(data, "falsify.yaml")))
        infeasible += lb.infeasible
        found = contradictions(data, de_iterations=args.de_iterations)
        if found:
            bad += 1
            print(f"scenario {i} (seed [{args.seed}, {i}]): " + "; ".join(found), flush=True)
    wall = time.perf_counter() - t0
    print(f"{args.scenarios} scenarios, {infeasible} certified infeasible, "
          f"{bad} with contradictions (must be 0), {wall:.1f} s ({wall / max(args.scenarios, 1):.2f} s each)")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
