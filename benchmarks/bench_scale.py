"""Scale benchmark: plan with many towers, up to the 10 000 the scenario schema allows.

Run: ``python benchmarks/bench_scale.py [--cases all|region-500,corridor-2000,...] [--method hybrid]``

Cases (seeded):

* ``region-N`` (N = 500, 2000, 10000): a 300 km mission over a 360 x 240 km region
  whose towers stand in towns (clusters of ~25 sites, 2 km spread, ranges 1.5-4 km;
  about 8.6 km^2 per site at N = 10 000, as a dense cell network), gaps of a few km
  between towns; a 0.05 deg/sqrt(s) gyro and a 60 m bound (dead reckoning ~6.6 km at
  most), so the route must hop from town to town;
* ``corridor-N`` (N = 500, 2000, 10000): N sites in a 45 km x 12 km corridor (a cell database
  along a road: heavily overlapping coverage), ranges 1-5 km, a 30 m bound.

Each case runs in its own process (so that its peak memory is its own) and plans
with ``plan_scenario`` (the CLI's path: planner + certificate).  Printed per case:
towers, planning wall time [s] (the certificate's share), peak resident memory [MiB],
arrival, lower bound, feasible.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

REGION_BOUND_M = 60.0
CASES = ("region-500", "region-2000", "region-10000", "corridor-500", "corridor-2000", "corridor-10000")


def region(n_towers: int, seed: int = 1) -> dict:
    rng = np.random.default_rng([seed, n_towers])
    width, height = 360_000.0, 240_000.0
    n_towns = max(1, n_towers // 25)
    towns = np.column_stack([rng.uniform(0, width, n_towns), rng.uniform(0, height, n_towns)])
    which = rng.integers(0, n_towns, n_towers)
    pts = towns[which] + rng.normal(0.0, 2000.0, (n_towers, 2))
    ranges = rng.uniform(1500.0, 4000.0, n_towers)
    start = np.array([30_000.0, 120_000.0])
    goal = np.array([330_000.0, 120_000.0])
    return _scenario(f"region-{n_towers}", pts - start, ranges, goal - start, bound_m=REGION_BOUND_M, gyro=0.05, rng=rng)


def corridor(n_towers: int, seed: int = 1) -> dict:
    rng = np.random.default_rng([seed, n_towers, 2])
    length, width = 45_000.0, 12_000.0
    pts = np.column_stack([rng.uniform(-2000.0, length + 2000.0, n_towers), rng.uniform(-width / 2, width / 2, n_towers)])
    ranges = rng.uniform(1000.0, 5000.0, n_towers)
    return _scenario(f"corridor-{n_towers}", pts, ranges, np.array([length, 1500.0]), bound_m=30.0, gyro=0.05, rng=rng)


def _scenario(name, pts, ranges, goal, *, bound_m, gyro, rng) -> dict:
    towers = [{"id": f"S{i:05d}", "east_m": round(float(e), 1), "north_m": round(float(n), 1),
               "range_m": round(float(r), 1), "range_sigma_m": round(float(rng.uniform(10, 30)), 1),
               "bearing_sigma_deg": round(float(rng.uniform(2, 5)), 2)}
              for i, ((e, n), r) in enumerate(zip(pts, ranges))]
    return {
        "name": name, "origin": {"lat": 15.0, "lon": 76.0, "alt_m": 600},
        "start": {"east_m": 0.0, "north_m": 0.0, "heading_deg": 90.0},
        "goal": {"east_m": round(float(goal[0]), 1), "north_m": round(float(goal[1]), 1), "radius_m": 200},
        "vehicle": {"speed_mps": 20.0, "min_turn_radius_m": 130.0},
        "navigation": {"gyro_noise_deg_per_sqrt_s": gyro, "speed_noise_m_per_sqrt_s": 0.5,
                       "max_position_sigma_m": bound_m},
        "towers": towers,
        "planner": {"waypoints": 6, "particles": 64, "iterations": 200, "seed": 1},
    }


def build(case: str) -> dict:
    kind, n = case.rsplit("-", 1)
    return {"region": region, "corridor": corridor}[kind](int(n))


def run_case(case: str, method: str, certificate: bool = True) -> dict:
    """Plan one case in this process; the numbers the table prints."""
    import dataclasses

    from mavplan.planners import plan_scenario
    from mavplan.scenario.load import scenario_from_dict

    sc = scenario_from_dict(build(case), case)
    sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, method=method))
    t0 = time.perf_counter()
    plain = plan_scenario(sc, certify=False)
    t1 = time.perf_counter()
    from mavplan.planners.certificate import certify

    res = certify(sc, plain) if certificate else plain
    t2 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    return {"case": case, "towers": len(sc.towers), "method": method, "plan_s": t1 - t0, "certificate_s": t2 - t1,
            "wall_s": t2 - t0, "peak_rss_mib": peak, "feasible": bool(res.feasible),
            "arrival_s": float(res.arrival_time_s), "lower_bound_s": res.lower_bound_s,
            "km": float(np.hypot(sc.goal_east_m - sc.start_east_m, sc.goal_north_m - sc.start_north_m)) / 1000.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="all")
    ap.add_argument("--method", default="hybrid", choices=("pso", "graph", "hybrid"))
    ap.add_argument("--one", help=argparse.SUPPRESS)  # child process: run this case, print JSON
    ap.add_argument("--timeout-s", type=float, default=900.0)
    ap.add_argument("--no-certificate", action="store_true", help="plan only (no lower bound, no bisection)")
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_case(args.one, args.method, not args.no_certificate)))
        return 0
    cases = CASES if args.cases == "all" else tuple(args.cases.split(","))
    # warm the numba cache once, so that no case pays for compiling
    subprocess.run([sys.executable, __file__, "--one", "region-500", "--method", args.method], check=True,
                   capture_output=True, timeout=args.timeout_s, cwd=ROOT)
    print(f"{'case':>15} {'towers':>6} {'km':>5} {'wall s':>8} {'(cert s)':>8} {'peak MiB':>9} "
          f"{'arrival s':>9} {'lower bd s':>10} feasible")
    for case in cases:
        extra = ["--no-certificate"] if args.no_certificate else []
        p = subprocess.run([sys.executable, __file__, "--one", case, "--method", args.method, *extra], capture_output=True,
                           text=True, timeout=args.timeout_s, cwd=ROOT)
        if p.returncode != 0:
            print(f"{case:>15} FAILED: {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else p.returncode}")
            continue
        r = json.loads(p.stdout.strip().splitlines()[-1])
        lb = "-" if r["lower_bound_s"] is None else f"{r['lower_bound_s']:.0f}"
        print(f"{r['case']:>15} {r['towers']:>6} {r['km']:>5.0f} {r['wall_s']:>8.2f} {r['certificate_s']:>8.2f} "
              f"{r['peak_rss_mib']:>9.0f} {r['arrival_s']:>9.0f} {lb:>10} {r['feasible']}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
