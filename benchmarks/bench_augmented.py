"""Throughput of the rollout: the 3-state kernel vs the augmented EKF (airframe error sources), same paths.

Run: ``python benchmarks/bench_augmented.py [--particles 256] [--threads 1]``

Prints vehicle-steps per second (one step = one row of one particle) on the
bundled two_towns scenario, for the 3-state model and for each layout of
the augmented one (5 states: the wind error; 7: all four sources).  Timed
in process CPU time, best of 7 (on a shared machine wall time varies 2x
from run to run; CPU time of one thread much less).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import numba
import numpy as np

from mavplan.model import ModelParams, rollout_batch
from mavplan.scenario.load import load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

LAYOUTS = {
    "3-state": {},
    "wind error (5)": dict(wind_error_sigma_mps=1.2),
    "all four (7)": dict(wind_error_sigma_mps=1.2, wind_error_psd_m2_per_s3=0.02**2, airspeed_scale_sigma=0.05,
                         heading_bias_sigma_rad=math.radians(3.0)),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    base = ModelParams.from_scenario(load_scenario(os.path.join(ROOT, "missions", "two_towns.yaml")))
    rng = np.random.default_rng(1)
    span = base.goal - base.start[:2]
    w = base.start[:2] + rng.uniform(0.1, 0.9, (args.particles, 4, 1)) * span + rng.normal(0, 2000, (args.particles, 4, 2))
    w.sort(axis=1)
    for name, errors in LAYOUTS.items():
        params = dataclasses.replace(base, **errors)
        steps = int(rollout_batch(params, w).steps.sum() + args.particles)
        t = math.inf
        for _ in range(7):
            t0 = time.process_time()
            rollout_batch(params, w)
            t = min(t, time.process_time() - t0)
        print(f"{name:16s} {steps / t:12.3e} vehicle-steps/s  ({args.particles} particles, {args.threads} thread, CPU time)")


if __name__ == "__main__":
    main()
