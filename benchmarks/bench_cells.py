"""Cell-export benchmark: filtering a country-sized export, and planning on real tower density.

    python benchmarks/bench_cells.py [--rows 2000000] [--sites 1500] [--keep DIR] [--skip-plan]

1. Generates a synthetic export in the OpenCelliD/MLS column format
   (seeded): `--rows` rows over a country-sized box (India's, 8-35 N,
   68-97 E), of which a dense region along a 30 km route holds `--sites`
   masts with 1-4 cells each (GSM/UMTS/LTE/NR sectors scattered within
   15 m, export ranges GSM 1-8 km, UMTS 0.5-4, LTE 0.5-5, NR 0.2-1.5, a
   few missing, zero or absurd), written plain
   and gzip.
2. Times `mavplan scenario` on each (the whole command: stream, filter,
   merge, prune, write), each in its own process, and reports its peak
   resident memory.  Target: < 10 s for 2 million rows on 2 cores.
3. Times `mavplan plan` (the default planner, hybrid) on the scenario
   built, in its own process.  Target: < 15 s on 2 cores.

The numbers are this machine's; BENCHMARKS.md says which machine.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]

HEADER = "radio,mcc,net,area,cell,unit,lon,lat,range,samples,changeable,created,updated,averageSignal"
RADIOS = ("GSM", "UMTS", "LTE", "NR")
# the route: Tumakuru towards Gubbi and on, 30 km west-south-west
START = (13.3392, 77.1140)
GOAL = (13.2900, 76.8420)

TEMPLATE = """\
name: dense-corridor
origin: {lat: 13.3392, lon: 77.1140, alt_m: 822}
start: {lat: 13.3392, lon: 77.1140}
goal: {lat: 13.2900, lon: 76.8420, radius_m: 150}
vehicle: {speed_mps: 18, min_turn_radius_m: 120, altitude_m: 120}
navigation: {initial_heading_sigma_deg: 2, gyro_noise_deg_per_sqrt_s: 0.02, speed_noise_m_per_sqrt_s: 0.5,
             max_position_sigma_m: 60}
planner: {coverage_margin_m: 200, waypoints: 6, seed: 1}
"""


def _rows(rng: np.random.Generator, lat: np.ndarray, lon: np.ndarray, radio: np.ndarray, rng_m: np.ndarray,
          cell0: int) -> list[str]:
    n = len(lat)
    area = rng.integers(1, 65535, n)
    samples = rng.integers(1, 400, n)
    unit = rng.integers(0, 504, n)
    created = rng.integers(1_300_000_000, 1_700_000_000, n)
    out = []
    for i in range(n):
        r = RADIOS[radio[i]]
        rg = "" if rng_m[i] < 0 else str(int(rng_m[i]))
        out.append(f"{r},404,{10 + radio[i]},{area[i]},{cell0 + i},{unit[i]},{lon[i]:.6f},{lat[i]:.6f},{rg},"
                   f"{samples[i]},1,{created[i]},{created[i] + 86400},0")
    return out


def generate(path: pathlib.Path, rows: int, sites: int, seed: int = 1) -> dict:
    """Write the synthetic export; returns what is in it."""
    rng = np.random.default_rng(seed)
    # dense region: sites spread over a 40 x 20 km box around the route
    s_lat = rng.uniform(START[0] - 0.10, START[0] + 0.05, sites)
    s_lon = rng.uniform(GOAL[1] - 0.05, START[1] + 0.05, sites)
    per = rng.integers(1, 5, sites)
    site_of = np.repeat(np.arange(sites), per)
    n_dense = len(site_of)
    jitter_m = rng.normal(0.0, 6.0, (n_dense, 2)).clip(-15.0, 15.0)
    d_lat = s_lat[site_of] + jitter_m[:, 1] / 110_574.0
    d_lon = s_lon[site_of] + jitter_m[:, 0] / (111_320.0 * math.cos(math.radians(START[0])))
    d_radio = rng.integers(0, 4, n_dense)
    lo_m = np.array([1000.0, 500.0, 500.0, 200.0])[d_radio]  # GSM, UMTS, LTE, NR
    hi_m = np.array([8000.0, 4000.0, 5000.0, 1500.0])[d_radio]
    d_range = np.exp(rng.uniform(np.log(lo_m), np.log(hi_m)))
    odd = rng.random(n_dense)
    d_range[odd < 0.03] = -1.0  # missing
    d_range[(odd >= 0.03) & (odd < 0.05)] = 0.0
    d_range[(odd >= 0.05) & (odd < 0.06)] = 4_000_000.0  # absurd
    n_bg = max(0, rows - n_dense)
    b_lat = rng.uniform(8.0, 35.0, n_bg)
    b_lon = rng.uniform(68.0, 97.0, n_bg)
    far = np.hypot(b_lat - START[0], b_lon - START[1]) > 1.0  # keep the background out of the dense region
    b_lat, b_lon = b_lat[far], b_lon[far]
    b_lat = np.concatenate([b_lat, rng.uniform(20.0, 30.0, n_bg - len(b_lat))])
    b_lon = np.concatenate([b_lon, rng.uniform(80.0, 90.0, n_bg - len(b_lon))])
    b_radio = rng.integers(0, 4, n_bg)
    b_range = rng.integers(200, 8000, n_bg).astype(float)
    with open(path, "w", encoding="ascii") as fh:
        fh.write(HEADER + "\n")
        step = 200_000
        dense_at = rng.integers(0, max(1, n_bg))  # the dense rows sit somewhere in the middle of the file
        for lo in range(0, n_bg, step):
            hi = min(n_bg, lo + step)
            if lo <= dense_at < hi or (n_bg == 0 and lo == 0):
                fh.write("\n".join(_rows(rng, d_lat, d_lon, d_radio, d_range, 1_000_000)) + "\n")
            fh.write("\n".join(_rows(rng, b_lat[lo:hi], b_lon[lo:hi], b_radio[lo:hi], b_range[lo:hi],
                                     10_000_000 + lo)) + "\n")
        if n_bg == 0:
            fh.write("\n".join(_rows(rng, d_lat, d_lon, d_radio, d_range, 1_000_000)) + "\n")
    return {"rows": n_bg + n_dense, "dense_cells": n_dense, "dense_sites": sites}


def _child(cmd: list[str]) -> tuple[float, float, int, str]:
    """(wall s, CPU s, peak RSS MB, stdout) of one command in its own process.

    CPU time (user + system) is what the work costs when other jobs share
    the machine; wall time is what a user waits on a quiet one.
    """
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=out, stderr=err, env=env)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read().decode(), err.read().decode()
    if p.returncode not in (0, 4):
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}): {stderr.strip()}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss // 1024, stdout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=2_000_000)
    ap.add_argument("--sites", type=int, default=1500, help="masts in the dense region")
    ap.add_argument("--keep", metavar="DIR", help="keep the generated files here")
    ap.add_argument("--skip-plan", action="store_true")
    ap.add_argument("--coverage-depth", type=int, default=3)
    ap.add_argument("--keep-dominated", action="store_true")
    args = ap.parse_args()
    work = pathlib.Path(args.keep) if args.keep else pathlib.Path(tempfile.mkdtemp(prefix="bench_cells."))
    work.mkdir(parents=True, exist_ok=True)
    csv = work / "cells.csv"
    t0 = time.perf_counter()
    info = generate(csv, args.rows, args.sites)
    gz = work / "cells.csv.gz"
    with open(csv, "rb") as src, gzip.open(gz, "wb", compresslevel=1) as dst:
        while block := src.read(1 << 22):
            dst.write(block)
    print(f"generated {info['rows']} rows ({info['dense_cells']} cells of {info['dense_sites']} masts in the dense "
          f"region), {csv.stat().st_size / 1e6:.0f} MB plain, {gz.stat().st_size / 1e6:.0f} MB gzip, "
          f"in {time.perf_counter() - t0:.1f} s")
    (work / "template.yaml").write_text(TEMPLATE)
    py = sys.executable
    results = {}
    wall, cpu, rss, _ = _child([py, "-m", "mavplan", "--version"])
    print(f"baseline: `mavplan --version` {wall:.1f} s wall, {cpu:.1f} s CPU, peak RSS {rss} MB (imports)")
    for label, path in (("plain", csv), ("gzip", gz)):
        out = work / f"dense_{label}.yaml"
        cmd = [py, "-m", "mavplan", "scenario", str(path), "--from", str(work / "template.yaml"), "-o", str(out),
               "--coverage-depth", str(args.coverage_depth), "--json"] + (["--keep-dominated"] if args.keep_dominated else [])
        wall, cpu, rss, stdout = _child(cmd)
        d = json.loads(stdout)
        results[label] = d
        print(f"scenario ({label:5s}) {wall:6.1f} s wall, {cpu:.1f} s CPU (scan {d['scan_s']:.1f} s wall), "
              f"peak RSS {rss} MB: "
              f"{d['cells']['rows']} rows -> {d['in_corridor']} cells in the corridor -> {d['sites']} sites -> "
              f"{d['towers']} towers ({d['dominated']} dominated, {d['thinned']} beyond coverage depth "
              f"{args.coverage_depth})")
    if not args.skip_plan:
        scen = work / "dense_gzip.yaml"
        cmd = [py, "-m", "mavplan", "plan", str(scen), "--json", "-o", str(work / "dense.waypoints")]
        _child(cmd)  # warm the numba cache
        wall, cpu, rss, stdout = _child(cmd)
        d = json.loads(stdout)
        print(f"plan {results['gzip']['towers']} towers: {wall:.1f} s wall, {cpu:.1f} s CPU (planner {d['wall_s']:.1f} s "
              f"wall), peak RSS "
              f"{rss} MB: {'feasible' if d['feasible'] else 'INFEASIBLE'}, arrival {d['arrival_time_s']} s vs "
              f"straight line {d['straight_line_time_s']:.0f} s, max sigma {d['max_sigma_m']:.1f} m <= "
              f"{d['bound_m']:.0f} m")
    if not args.keep:
        for f in work.iterdir():
            f.unlink()
        work.rmdir()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
