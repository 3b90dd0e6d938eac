"""Monte Carlo verification speed: compiled batched flights vs the stub's flight stepped from Python.

Run: ``python benchmarks/bench_verify.py [--runs 1000] [--filterpy-flights 10]``

Flies the two-towns demo mission (planned with the bundled scenario) and
prints, measured in the same run:

* flights/s of `mavplan.jobs.verify.run_verification` (compiled `fly_batch`, numba
  prange) with 1 thread and with all threads, and of the SITL stub's
  `SimulatedFlight` loop (stepped from Python: the same truth,
  fixes and guidance), and the ratio;
* the wall time of 1000 flights (target < 60 s on a 2-core machine), and
  of the whole ``mavplan verify`` command in a fresh process (imports,
  scenario, mission and warm numba cache included), in process and on the
  default local process pool (`mavplan.jobs.cluster`).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time

import numba

from mavplan.formats import write_mission
from mavplan.jobs.verify import run_verification, spec_from_mission
from mavplan.mission.build import mission_items
from mavplan.planners import plan_scenario
from mavplan.scenario.load import load_scenario
from mavplan.sim import SimulatedFlight
from sitl_stub.flying_vehicle import flight_key

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SCENARIO = os.path.join(ROOT, "missions", "two_towns.yaml")


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--filterpy-flights", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    scenario = load_scenario(SCENARIO)
    plan = plan_scenario(scenario)
    items = mission_items(scenario, plan.waypoints_en)
    spec = spec_from_mission(scenario, items)
    run_verification(spec, 8, seed=1)  # compile (or load the numba cache)

    threads = numba.get_num_threads()
    rows = []
    for n_threads in sorted({1, threads}):
        numba.set_num_threads(n_threads)
        wall = _best(lambda: run_verification(spec, args.runs, seed=1), args.repeat)
        rows.append((f"compiled fly_batch, {n_threads} thread(s)", args.runs / wall, wall))
    numba.set_num_threads(threads)
    report = run_verification(spec, args.runs, seed=1)

    def filterpy_loop():
        for i in range(args.filterpy_flights):
            sim = SimulatedFlight(spec.model, flight_key(1, i))
            while not sim.arrived and sim.t < spec.model.params.max_steps:
                sim.step()

    filterpy_loop_wall = _best(filterpy_loop, 1)
    filterpy_rate = args.filterpy_flights / filterpy_loop_wall

    with tempfile.TemporaryDirectory() as tmp:
        mission = os.path.join(tmp, "two_towns.waypoints")
        write_mission(mission, items, scenario=scenario)
        cli_wall = {}
        for label, extra in (("in process (--workers 1)", ["--workers", "1"]), ("default local pool", [])):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "mavplan", "verify", mission, "--scenario", SCENARIO, "--runs",
                            str(args.runs), "-q", *extra], check=True, cwd=ROOT)
            cli_wall[label] = time.perf_counter() - t0

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba "
          f"{numba.__version__}, {threads} threads; python {platform.python_version()}")
    print(f"mission: {scenario.name}, {len(plan.waypoints_en)} waypoints, {report.flight_steps / args.runs:.0f} "
          f"steps per flight")
    print(f"{'estimator':44s} {'flights/s':>10s} {'ratio':>8s}")
    print(f"{'SimulatedFlight loop (the stub, Python)':44s} {filterpy_rate:10.1f} {1.0:8.1f}")
    for name, rate, _ in rows:
        print(f"{name:44s} {rate:10.1f} {rate / filterpy_rate:8.0f}")
    print(f"{args.runs} flights in process: {rows[-1][2]:.2f} s (target < 60 s)")
    for label, wall in cli_wall.items():
        print(f"`mavplan verify --runs {args.runs}` as a command, {label}: {wall:.2f} s (imports, process start)")
    print(f"result: success {report.success_rate:.1%}, NEES {report.nees_mean:.3f} in "
          f"[{report.nees_interval_95[0]:.3f}, {report.nees_interval_95[1]:.3f}]")


if __name__ == "__main__":
    main()
