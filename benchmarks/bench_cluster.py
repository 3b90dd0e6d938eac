"""Monte Carlo throughput on 1 vs 2 workers: in process, local process pool, Dask LocalCluster.

Run: ``python benchmarks/bench_cluster.py [--runs 4096] [--repeats 5] [--scenario missions/two_towns.yaml]``

Plans the scenario once, then flies the same `--runs` flights (same seed) on
every backend of `mavplan.jobs.cluster` and checks that every reduced report is
bit-for-bit the one computed in process.  For each backend it prints the
start-up (first call on a fresh pool/cluster: process start, imports, numba
cache load, first run), the best of `--repeats` warm runs in flights/s
(all backends stay up and the rounds go round them, so the load of other
jobs falls on each alike),
and the ratio of 2 workers to 1 worker of the same kind.  "flights per
CPU-s" divides by the CPU time of this process and its worker processes
(psutil): on a machine shared with other jobs it shows the overhead of each
backend where the wall times show the contention.  The Dask part is
skipped when dask is not installed.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import time

from mavplan.jobs.cluster import DaskBackend, ProcessPoolBackend, SerialBackend, available_cores, verify_on
from mavplan.jobs.verify import run_verification, spec_from_mission
from mavplan.mission.build import mission_items
from mavplan.planners import plan_scenario
from mavplan.scenario.load import load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _numbers(report) -> dict:
    d = report.as_dict()
    d.pop("wall_s")
    return d


def tree_cpu_s() -> float:
    """CPU seconds (user + system) of this process and all its live children (pool / Dask workers)."""
    try:
        import psutil
    except ImportError:
        return math.nan
    me = psutil.Process()
    total = 0.0
    for proc in [me, *me.children(recursive=True)]:
        try:
            t = proc.cpu_times()
        except psutil.Error:
            continue
        total += t.user + t.system
    return total


def _timed(backend, spec, runs: int, seed: int):
    c0 = tree_cpu_s()
    t0 = time.perf_counter()
    report = verify_on(backend, spec, runs, seed)
    return time.perf_counter() - t0, tree_cpu_s() - c0, _numbers(report)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=os.path.join(ROOT, "missions", "two_towns.yaml"))
    ap.add_argument("--runs", type=int, default=4096)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster rows")
    args = ap.parse_args(argv)

    import numba
    import numpy

    scenario = load_scenario(args.scenario)
    plan = plan_scenario(scenario)
    spec = spec_from_mission(scenario, mission_items(scenario, plan.waypoints_en))
    cores = available_cores()
    half = max(1, cores // 2)
    print(f"{os.path.basename(args.scenario)}: {args.runs} flights, seed {args.seed}, planned arrival "
          f"{plan.arrival_time_s:.0f} s; {cores} cores, Python {sys.version.split()[0]}, numpy {numpy.__version__}, "
          f"numba {numba.__version__}, load average {os.getloadavg()[0]:.1f}")
    reference = _numbers(run_verification(spec, args.runs, args.seed))

    rows = []
    with contextlib.ExitStack() as stack:
        # every backend up at once; the timed rounds go round all of them, so that the load of other jobs
        # on a shared machine falls on every backend alike
        def add(label, make):
            t0 = time.perf_counter()
            backend = stack.enter_context(make())
            _, _, numbers = _timed(backend, spec, args.runs, args.seed)  # the first call: start-up
            rows.append({"label": label, "backend": backend, "startup_s": time.perf_counter() - t0,
                         "walls": [], "cpus": [], "identical": numbers == reference})

        add(f"in process, numba {cores} threads", SerialBackend)
        for workers, threads in ((1, 1), (1, cores), (2, half)):
            add(f"local pool, {workers} process x {threads} threads",
                lambda w=workers, t=threads: ProcessPoolBackend(w, threads=t))
        if not args.no_dask:
            try:
                from distributed import LocalCluster
            except ImportError:
                print("(dask not installed: no Dask rows; pip install 'mavplan[cluster]')")
            else:
                for workers, threads in ((1, 1), (1, cores), (2, half)):
                    def make(w=workers, t=threads):
                        cluster = stack.enter_context(LocalCluster(
                            n_workers=w, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                            host="127.0.0.1"))
                        return DaskBackend(cluster.scheduler_address, threads_per_task=t)

                    add(f"Dask LocalCluster, {workers} worker x {threads} threads", make)
        for _ in range(args.repeats):
            for row in rows:
                wall, cpu, numbers = _timed(row["backend"], spec, args.runs, args.seed)
                row["walls"].append(wall)
                row["cpus"].append(cpu)
                row["identical"] = row["identical"] and numbers == reference
    for row in rows:
        row["best_s"] = min(row["walls"])
        row["median_s"] = sorted(row["walls"])[len(row["walls"]) // 2]
        row["flights_per_s"] = args.runs / row["best_s"]
        row["flights_per_cpu_s"] = args.runs / min(row["cpus"])

    print("\n| backend | start-up s | best s | median s | flights/s | flights per CPU-s | identical to in process |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['label']} | {r['startup_s']:.2f} | {r['best_s']:.3f} | {r['median_s']:.3f} | "
              f"{r['flights_per_s']:.0f} | {r['flights_per_cpu_s']:.0f} | {'yes' if r['identical'] else 'NO'} |")
    by = {r["label"]: r for r in rows}

    def ratio(two: str, one: str) -> None:
        if two in by and one in by:
            print(f"  {two} / {one}: {by[two]['flights_per_s'] / by[one]['flights_per_s']:.2f}x")

    print("\nratios (flights/s):")
    for kind in ("local pool, {w} process x {t} threads", "Dask LocalCluster, {w} worker x {t} threads"):
        ratio(kind.format(w=2, t=half), kind.format(w=1, t=1))
        ratio(kind.format(w=2, t=half), kind.format(w=1, t=cores))
    ratio(f"local pool, 2 process x {half} threads", f"in process, numba {cores} threads")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 0 if all(r["identical"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
