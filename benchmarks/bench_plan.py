"""Planning benchmark: batched model vs reference, and planning each bundled scenario.

    python benchmarks/bench_plan.py [--repeats N] [--reference-paths N]

Measured in one run, on this machine:

1. Rollout throughput on two_towns: `rollout_batch` over a swarm-like batch
   of candidate paths (random waypoints in the planner's search box) vs
   the plain-Python `reference_rollout` on the first few of the same paths.
   Rollouts/s and vehicle-steps/s (one step = one model time step of one
   vehicle) and their ratio (target >= 50x).
2. Planning each bundled scenario with the PSO (``method: pso``) and the
   scenario's other settings (after one
   warm-up run that loads the numba cache): median wall time, evaluations,
   arrival time vs straight-line time, max sigma vs bound.  Target for
   two_towns: < 2 s.

Prints a plain table, then the same figures as a Markdown section for
BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import platform
import statistics
import time

import numba
import numpy as np

from mavplan.model import ModelParams, rollout_batch, rollout_trajectory
from mavplan.model.reference import reference_rollout
from mavplan.planners import plan_scenario
from mavplan.planners.waypoint_pso import CorridorFrame, decode, search_box
from mavplan.scenario.load import load_scenario

ROOT = pathlib.Path(__file__).resolve().parents[1]

SCENARIOS = ("two_towns", "tower_chain", "latlon", "infeasible")


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def swarm_like_paths(scenario, particles: int, rng: np.random.Generator) -> np.ndarray:
    params = ModelParams.from_scenario(scenario)
    k = scenario.planner.waypoints
    corridor = CorridorFrame.between(params.start[:2], params.goal)
    lo, hi, _ = search_box(corridor, params.towers, scenario.vehicle.min_turn_radius_m)
    x = np.tile(lo, k) + rng.random((particles, 2 * k)) * np.tile(hi - lo, k)
    return decode(corridor, x, k)


def bench_rollouts(repeats: int, n_reference: int) -> dict:
    sc = load_scenario(ROOT / "missions" / "two_towns.yaml")
    params = ModelParams.from_scenario(sc)
    paths = swarm_like_paths(sc, 256, np.random.default_rng(0))
    rollout_batch(params, paths[:2])  # load / compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = rollout_batch(params, paths)
        times.append(time.perf_counter() - t0)
    batch_s = min(times)
    batch_steps = int(np.sum(res.steps + 1))
    t0 = time.perf_counter()
    ref_steps = 0
    for p in paths[:n_reference]:
        ref_steps += reference_rollout(params, p).t_s.shape[0]
    ref_s = time.perf_counter() - t0
    # the reference paths are a subset: compare per-step rates, and rollouts/s at the batch's mean length
    batch_rate = batch_steps / batch_s
    ref_rate = ref_steps / ref_s
    return {
        "paths": paths.shape[0],
        "reference_paths": n_reference,
        "mean_steps": batch_steps / paths.shape[0],
        "batch_rollouts_per_s": paths.shape[0] / batch_s,
        "batch_steps_per_s": batch_rate,
        "reference_rollouts_per_s": n_reference / ref_s,
        "reference_steps_per_s": ref_rate,
        "ratio_steps": batch_rate / ref_rate,
        "ratio_rollouts": (paths.shape[0] / batch_s) / (n_reference / ref_s),
        "threads": numba.get_num_threads(),
    }


def bench_plans(repeats: int) -> list[dict]:
    rows = []
    for name in SCENARIOS:
        sc = load_scenario(ROOT / "missions" / f"{name}.yaml")
        # the paper's planner, the waypoint PSO, whatever the scenario or the default names
        # (benchmarks/bench_planners.py compares the planners)
        sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, method="pso"))
        plan_scenario(sc)  # warm-up: numba cache, first-touch allocations
        walls, res = [], None
        for _ in range(repeats):
            res = plan_scenario(sc)
            walls.append(res.wall_s)
        straight = rollout_trajectory(ModelParams.from_scenario(sc), np.zeros((0, 2)))
        rows.append({
            "name": name,
            "line_sigma_m": straight.max_sigma_m,
            "waypoints": sc.planner.waypoints,
            "particles": sc.planner.particles,
            "towers": len(sc.towers),
            "length_km": sc.straight_line_m / 1000.0,
            "wall_s": statistics.median(walls),  # of the planner itself (PlanResult.wall_s)
            "wall_min_s": min(walls),
            "evaluations": res.evaluations,
            "arrival_time_s": res.arrival_time_s,
            "straight_line_time_s": res.straight_line_time_s,
            "ratio": res.time_ratio,
            "max_sigma_m": res.max_sigma_m,
            "bound_m": res.bound_m,
            "feasible": res.feasible,
        })
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per measurement (median / best)")
    ap.add_argument("--reference-paths", type=int, default=6, help="paths flown by the plain-Python reference")
    args = ap.parse_args()

    machine = (f"{len(os.sched_getaffinity(0))} cores (nproc), {cpu_model()}, Python {platform.python_version()}, "
               f"numpy {np.__version__}, numba {numba.__version__}")
    print(f"machine: {machine}")
    r = bench_rollouts(args.repeats, args.reference_paths)
    print(f"\nrollouts on two_towns ({r['paths']} swarm-like paths, ~{r['mean_steps']:.0f} steps each, "
          f"{r['threads']} numba threads):")
    print(f"  batched   {r['batch_rollouts_per_s']:10.0f} rollouts/s  {r['batch_steps_per_s'] / 1e6:8.2f} M steps/s")
    print(f"  reference {r['reference_rollouts_per_s']:10.1f} rollouts/s  "
          f"{r['reference_steps_per_s'] / 1e6:8.4f} M steps/s")
    print(f"  speed-up  {r['ratio_steps']:.0f}x per step, {r['ratio_rollouts']:.0f}x per rollout (target >= 50x)")

    rows = bench_plans(args.repeats)
    print("\nplanning with the PSO (scenario settings), median of", args.repeats, "runs after a warm-up:")
    head = f"  {'scenario':12s} {'km':>5s} {'towers':>6s} {'K':>3s} {'wall s':>7s} {'evals':>6s} " \
           f"{'arrival s':>9s} {'line s':>7s} {'ratio':>6s} {'sigma m':>8s} {'line sig':>8s} {'bound':>5s} feasible"
    print(head)
    for w in rows:
        print(f"  {w['name']:12s} {w['length_km']:5.1f} {w['towers']:6d} {w['waypoints']:3d} {w['wall_s']:7.3f} "
              f"{w['evaluations']:6d} {w['arrival_time_s']:9.0f} {w['straight_line_time_s']:7.0f} {w['ratio']:6.3f} "
              f"{w['max_sigma_m']:8.1f} {w['line_sigma_m']:8.1f} {w['bound_m']:5.0f} {w['feasible']}")
    two = next(w for w in rows if w["name"] == "two_towns")
    print(f"  two_towns wall {two['wall_s']:.3f} s median, {two['wall_min_s']:.3f} s best "
          f"(target < 2 s): {'met' if two['wall_s'] < 2.0 else 'NOT met'}")

    print("\n--- Markdown for BENCHMARKS.md ---")
    print("## Planning\n")
    print(f"Machine: {machine}; load average {os.getloadavg()[0]:.1f} at the end of the run "
          "(other jobs share the 2 cores).  Command: `python benchmarks/bench_plan.py`.\n")
    print(f"Rollouts (two_towns, {r['paths']} random paths in the planner's search box, ~{r['mean_steps']:.0f} "
          f"steps each; reference on {r['reference_paths']} of them):\n")
    print("| model | rollouts/s | vehicle-steps/s |")
    print("|---|---:|---:|")
    print(f"| batched (numba, {r['threads']} threads) | {r['batch_rollouts_per_s']:.0f} | "
          f"{r['batch_steps_per_s'] / 1e6:.2f} M |")
    print(f"| reference (plain Python) | {r['reference_rollouts_per_s']:.1f} | "
          f"{r['reference_steps_per_s'] / 1e3:.1f} k |")
    print(f"| ratio | {r['ratio_rollouts']:.0f}x | {r['ratio_steps']:.0f}x (target >= 50x) |\n")
    print(f"Planning with the PSO (scenario settings), median of {args.repeats} runs after a warm-up:\n")
    print("| scenario | km | towers | K | wall s median (best) | evaluations | arrival s | straight line s | ratio | "
          "max sigma m | straight-line sigma m | bound m | feasible |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for w in rows:
        print(f"| {w['name']} | {w['length_km']:.1f} | {w['towers']} | {w['waypoints']} | {w['wall_s']:.2f} ({w['wall_min_s']:.2f}) | "
              f"{w['evaluations']} | {w['arrival_time_s']:.0f} | {w['straight_line_time_s']:.0f} | "
              f"{w['ratio']:.3f} | {w['max_sigma_m']:.1f} | {w['line_sigma_m']:.1f} | {w['bound_m']:.0f} | "
              f"{'yes' if w['feasible'] else 'no'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
