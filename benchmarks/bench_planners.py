"""Planner benchmark: pso vs graph vs hybrid on a seeded scenario suite.

Run: ``python benchmarks/bench_planners.py [--seed 6] [--quick] [--json out.json]``

For every scenario of `scenario_gen.suite` (5-100 towers, 20-200 km, bounds
loose to tight, some certified infeasible) each method plans once (seed 1,
the scenario's planner settings: 64 particles, 200 iterations for pso);
every reported figure is the real rollout's.  Then:

* best known: the best feasible arrival of all methods and of a *long run*:
  `LONG_RUNS` independent hybrid runs with seeds 1..R, R = 20 (20x the
  hybrid's work; R = `LONG_RUNS_LARGE` on the 100-tower instances, to keep
  the suite under ~15 minutes: the table says which);
* truth: "infeasible" when the certified lower bound proves no flight meets
  the bound, "feasible" when any run found a feasible path, else "unknown";
* per method: success rate on feasible instances, correct verdicts on the
  certified infeasible ones (infeasible reported, and certified), arrival
  relative to the best known and to the lower bound, wall time.

A scaling sweep follows (graph and hybrid wall time against towers at
100 km, and against distance at 50 towers).  Everything is measured in this
run on this machine; ratios, not absolute times, carry over.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time

import numpy as np
from scenario_gen import generate, suite

from mavplan.model import ModelParams
from mavplan.planners import plan_scenario
from mavplan.planners.bounds import lower_bound
from mavplan.planners.hybrid import plan_hybrid
from mavplan.scenario.load import scenario_from_dict

METHODS = ("pso", "graph", "hybrid")
LONG_RUNS = 20
LONG_RUNS_LARGE = 8
QUICK_SIZES = ((5, 20), (10, 30), (20, 30), (20, 60))
TIGHTNESS = (0.3, 0.7, -0.4)


def with_method(sc, method):
    return dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, method=method))


def run_method(sc, method):
    t0 = time.perf_counter()
    res = plan_scenario(with_method(sc, method), certify=False)
    return {"feasible": bool(res.feasible), "arrival_s": float(res.arrival_time_s),
            "sigma_m": float(res.max_sigma_m), "wall_s": time.perf_counter() - t0}


def run_long(sc, runs):
    t0 = time.perf_counter()
    best = None
    for s in range(1, runs + 1):
        res = plan_hybrid(sc, rng=np.random.default_rng(s), seed=s)
        key = (not res.feasible, res.arrival_time_s)
        if best is None or key < best[0]:
            best = (key, res)
    res = best[1]
    return {"feasible": bool(res.feasible), "arrival_s": float(res.arrival_time_s),
            "sigma_m": float(res.max_sigma_m), "wall_s": time.perf_counter() - t0, "runs": runs}


def bench_suite(seed: int, sizes, long_runs: bool) -> list[dict]:
    rows = []
    for label, data, _truth in suite(seed, sizes=sizes, tightness=TIGHTNESS):
        sc = scenario_from_dict(data, label)
        params = ModelParams.from_scenario(sc)
        t0 = time.perf_counter()
        lb = lower_bound(params)
        lb_wall = time.perf_counter() - t0
        row = {"label": label, "towers": len(sc.towers), "km": round(sc.straight_line_m / 1000.0),
               "bound_m": params.sigma_bound_m, "lower_bound_s": lb.time_s, "lb_wall_s": lb_wall,
               "certified_infeasible": lb.infeasible}
        for m in METHODS:
            row[m] = run_method(sc, m)
        if long_runs and not lb.infeasible:
            row["long"] = run_long(sc, LONG_RUNS if len(sc.towers) < 100 else LONG_RUNS_LARGE)
        feas = [row[k]["arrival_s"] for k in (*METHODS, "long") if k in row and row[k]["feasible"]]
        row["best_s"] = min(feas) if feas else math.inf
        row["truth"] = "infeasible" if lb.infeasible else ("feasible" if feas else "unknown")
        rows.append(row)
        print(f"  {label:22s} truth {row['truth']:10s} " + "  ".join(
            f"{m} {'ok' if row[m]['feasible'] else '--'} {row[m]['arrival_s']:8.0f} s {row[m]['wall_s']:6.2f} s"
            for m in METHODS) + (f"  long {row['long']['arrival_s']:8.0f} s {row['long']['wall_s']:6.1f} s"
                                 if "long" in row else ""), flush=True)
    return rows


def summarise(rows: list[dict]) -> str:
    feasible = [r for r in rows if r["truth"] == "feasible"]
    infeasible = [r for r in rows if r["truth"] == "infeasible"]
    unknown = [r for r in rows if r["truth"] == "unknown"]
    out = [(f"instances: {len(rows)} ({len(feasible)} feasible, {len(infeasible)} certified infeasible, "
           f"{len(unknown)} unknown: no run found a path, not certified)"), "",
           ("| method | success on feasible | infeasible verdicts correct | arrival vs best known: mean / max "
           "| arrival vs lower bound: mean / max | wall: median / max |"),
           "|---|---|---|---|---|---|"]
    for m in METHODS:
        ok = [r for r in feasible if r[m]["feasible"]]
        rel = [r[m]["arrival_s"] / r["best_s"] - 1.0 for r in ok]
        gap = [r[m]["arrival_s"] / r["lower_bound_s"] - 1.0 for r in ok]
        verdict = sum(1 for r in infeasible if not r[m]["feasible"])
        walls = [r[m]["wall_s"] for r in rows]
        out.append(
            f"| {m} | {len(ok)}/{len(feasible)} | {verdict}/{len(infeasible)} | "
            f"{100 * np.mean(rel):.2f}% / {100 * np.max(rel):.2f}% | "
            f"{100 * np.mean(gap):.2f}% / {100 * np.max(gap):.2f}% | "
            f"{np.median(walls):.2f} s / {np.max(walls):.2f} s |" if ok else
            f"| {m} | 0/{len(feasible)} | {verdict}/{len(infeasible)} | - | - | {np.median(walls):.2f} s |")
    longs = [r for r in rows if "long" in r]
    if longs:
        ratio = [r["long"]["wall_s"] / r["hybrid"]["wall_s"] for r in longs]
        out.append("")
        runs = sorted({r["long"]["runs"] for r in longs})
        out.append(f"long run: best of {' or '.join(map(str, runs))} hybrid runs (seeds 1..R); wall "
                   f"{np.median(ratio):.1f}x hybrid's (median)")
    out.append("")
    out.append("| instance | towers | km | bound m | lower bound s | best known s | " +
               " | ".join(f"{m} s (wall)" for m in METHODS) + " |")
    out.append("|---|---|---|---|---|---|" + "---|" * len(METHODS))
    for r in rows:
        cells = []
        for m in METHODS:
            t = f"{r[m]['arrival_s']:.0f}" if r[m]["feasible"] else "infeasible"
            cells.append(f"{t} ({r[m]['wall_s']:.2f})")
        lb = "inf (certified)" if r["certified_infeasible"] else f"{r['lower_bound_s']:.0f}"
        best = f"{r['best_s']:.0f}" if math.isfinite(r["best_s"]) else "-"
        out.append(f"| {r['label']} | {r['towers']} | {r['km']} | {r['bound_m']:.1f} | {lb} | {best} | "
                   + " | ".join(cells) + " |")
    return "\n".join(out)


def bench_scaling(seed: int, quick: bool) -> str:
    rng = np.random.default_rng(seed + 1000)
    towers = (10, 25, 50) if quick else (10, 25, 50, 100)
    dists = (25, 50) if quick else (25, 50, 100, 200)
    lines = ["| sweep | towers | km | graph wall s | hybrid wall s | hybrid feasible |", "|---|---|---|---|---|---|"]
    for kind, cases in (("towers @ 100 km", [(n, 100) for n in towers]),
                        ("distance @ 50 towers", [(50, d) for d in dists])):
        for n, km in cases:
            sc = scenario_from_dict(generate(rng, n, km, 0.75, name=f"scale-{n}-{km}"), "scale")
            g = run_method(sc, "graph")
            h = run_method(sc, "hybrid")
            lines.append(f"| {kind} | {n} | {km} | {g['wall_s']:.2f} | {h['wall_s']:.2f} | "
                         f"{'yes' if h['feasible'] else 'no'} |")
            print("  " + lines[-1], flush=True)
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--quick", action="store_true", help="small sizes only, no 100-tower cases")
    ap.add_argument("--no-long", action="store_true", help="skip the 20x long runs")
    ap.add_argument("--json", metavar="OUT", help="write the raw rows as JSON")
    args = ap.parse_args(argv)
    import numba

    print(f"numba threads: {numba.get_num_threads()}, cpus: {os.cpu_count()}")
    # warm the compiled kernels so that the first instance does not pay for compilation
    warm = scenario_from_dict(generate(np.random.default_rng(0), 5, 20, 0.5, name="warm"), "warm")
    for m in METHODS:
        run_method(warm, m)
    from scenario_gen import SIZES

    sizes = QUICK_SIZES if args.quick else SIZES
    print("suite:")
    rows = bench_suite(args.seed, sizes, not args.no_long)
    print()
    print(summarise(rows))
    print()
    print("scaling:")
    scaling = bench_scaling(args.seed, args.quick)
    print()
    print(scaling)
    if args.json:
        from mavplan.common.atomic import write_atomic

        write_atomic(args.json, json.dumps({"rows": rows, "scaling": scaling}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
