"""Throughput of the model rollout: compiled batch (1 and 2 threads) vs the plain-Python reference.

Run: ``python benchmarks/bench_rollout.py [--particles 256] [--towers 2,40,400]``

Prints vehicle-steps per second (one step = one row of one particle) and
the ratio to the reference measured in the same run, plus the first-call
compile time (cold numba cache, in a fresh process) and the warm start.
`best_time_s` is a small helper other benchmarks may import.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

from mavplan.model import ModelParams, rollout_batch
from mavplan.model.reference import reference_rollout


def best_time_s(fn, *, repeat: int = 5, min_time_s: float = 0.2) -> float:
    """Best wall time of one call of fn() over `repeat` rounds, each of >= min_time_s of calls."""
    best = math.inf
    for _ in range(repeat):
        calls = 0
        t0 = time.perf_counter()
        while True:
            fn()
            calls += 1
            elapsed = time.perf_counter() - t0
            if elapsed >= min_time_s:
                break
        best = min(best, elapsed / calls)
    return best


def best_cpu_time_s(fn, *, repeat: int = 5, min_time_s: float = 0.2) -> float:
    """As `best_time_s`, in process CPU time (all threads): robust when other processes share the cores."""
    best = math.inf
    for _ in range(repeat):
        calls = 0
        t0 = time.process_time()
        w0 = time.perf_counter()
        while True:
            fn()
            calls += 1
            if time.perf_counter() - w0 >= min_time_s:
                break
        best = min(best, (time.process_time() - t0) / calls)
    return best


def bench_params(n_towers: int, seed: int = 0) -> ModelParams:
    """A 26 km leg (two-towns scale) with `n_towers` random towers of 1.5-4 km range."""
    rng = np.random.default_rng(seed)
    towers = np.column_stack(
        [
            rng.uniform(-2000, 26000, n_towers),
            rng.uniform(-6000, 15000, n_towers),
            rng.uniform(1500, 4000, n_towers),
            rng.uniform(5, 30, n_towers),
            np.radians(rng.uniform(1, 5, n_towers)),
        ]
    ).reshape(-1, 5)
    return ModelParams(
        speed_mps=18.0, max_turn_rate_rad_s=18.0 / 120.0, dt_s=1.0, heading_gain_per_s=1.0,
        carrot_distance_m=240.0, switch_radius_m=120.0, speed_psd_m2_per_s=0.25,
        gyro_psd_rad2_per_s=math.radians(0.05) ** 2, initial_sigma_m=5.0,
        initial_heading_sigma_rad=math.radians(2.0), towers=towers, fix_interval_steps=1,
        start=np.array([0.0, 0.0, math.radians(30.0)]), goal=np.array([24000.0, 9000.0]), goal_radius_m=150.0,
        max_steps=5700, sigma_bound_m=60.0,
    )


def with_law_and_wind(params: ModelParams, law: str, wind_mps: float) -> ModelParams:
    """`params` with the guidance law `law` and a known wind of `wind_mps` from 250 deg (noise 0.2 m/sqrt(s))."""
    from mavplan.model.guidance import guidance_law_id
    from mavplan.scenario.wind import wind_vector_en

    we, wn = wind_vector_en(wind_mps, 250.0)
    return dataclasses.replace(params, guidance_law=guidance_law_id(law), wind_e_mps=we, wind_n_mps=wn,
                               wind_psd_m2_per_s=0.04 if wind_mps > 0 else 0.0)


def bench_waypoints(params: ModelParams, particles: int, k: int = 6, seed: int = 1) -> np.ndarray:
    """PSO-like candidates: waypoints scattered around the straight line S -> G."""
    rng = np.random.default_rng(seed)
    s, g = params.start[:2], params.goal
    frac = np.sort(rng.uniform(0, 1, size=(particles, k)), axis=1)[..., None]
    return s + frac * (g - s) + rng.normal(0, 2500, size=(particles, k, 2))


COMPILE_SNIPPET = """
import time, numpy as np
t0 = time.perf_counter()
from bench_rollout import bench_params, bench_waypoints
from mavplan.model import rollout_batch, rollout_trajectory
t1 = time.perf_counter()
p = bench_params(3)
rollout_batch(p, bench_waypoints(p, 4))
rollout_trajectory(p, bench_waypoints(p, 1)[0])
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def first_call_times(cache_dir: str) -> tuple[float, float]:
    """(import s, first batch + trajectory call s) in a fresh process using `cache_dir` as numba's cache."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", COMPILE_SNIPPET], env=env, capture_output=True, text=True, timeout=600,
                         check=True, cwd=os.path.dirname(os.path.abspath(__file__)))  # `-c` imports from its cwd
    a, b = out.stdout.split()
    return float(a), float(b)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=256)
    ap.add_argument("--towers", default="2,40,400", help="comma-separated tower counts")
    ap.add_argument("--no-compile", action="store_true", help="skip the cold-compile measurement")
    ap.add_argument("--law", choices=("carrot", "l1"), default="carrot", help="guidance law (default carrot)")
    ap.add_argument("--wind-mps", type=float, default=0.0, help="known wind from 250 deg [m/s] (default calm)")
    args = ap.parse_args(argv)

    if not args.no_compile:
        with tempfile.TemporaryDirectory() as cache:
            cold = first_call_times(cache)
            warm = first_call_times(cache)
        print(f"compile: cold first call {cold[1]:.2f} s (import {cold[0]:.2f} s); "
              f"warm (cached) first call {warm[1]:.3f} s")

    max_threads = numba.config.NUMBA_NUM_THREADS
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs (other processes skew the wall-clock columns)")
    print(f"{'towers':>6} {'mean steps':>10} {'reference':>12} {'1 thread':>12} {'1t per CPU-s':>13} "
          f"{'2 threads':>12} {'x ref':>8} {'2t/1t':>6}")
    for n_towers in (int(x) for x in args.towers.split(",")):
        params = with_law_and_wind(bench_params(n_towers), args.law, args.wind_mps)
        w = bench_waypoints(params, args.particles)
        rollout_batch(params, w[:2])  # compiled already; warm the thread pool
        steps = rollout_batch(params, w).steps.sum()
        # reference: a few particles, steps/s
        ref_n = 3
        t0 = time.perf_counter()
        ref_steps = sum(reference_rollout(params, w[i]).n_rows - 1 for i in range(ref_n))
        ref_rate = ref_steps / (time.perf_counter() - t0)
        rates = {}
        for threads in (1, min(2, max_threads)):
            numba.set_num_threads(threads)
            rates[threads] = steps / best_time_s(lambda params=params, w=w: rollout_batch(params, w), repeat=3)
        numba.set_num_threads(1)
        cpu_rate = steps / best_cpu_time_s(lambda params=params, w=w: rollout_batch(params, w), repeat=3)
        numba.set_num_threads(max_threads)
        two = rates[min(2, max_threads)]
        print(f"{n_towers:>6} {steps / len(w):>10.0f} {ref_rate / 1e3:>10.1f} k {rates[1] / 1e6:>10.2f} M "
              f"{cpu_rate / 1e6:>11.2f} M {two / 1e6:>10.2f} M {rates[1] / ref_rate:>8.0f} {two / rates[1]:>6.2f}")
    print("units: vehicle-steps per second (one row of one particle); 'x ref' = 1 thread / reference (wall)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
