"""Seeded generator of planner benchmark scenarios.

`generate(rng, n_towers, length_km, tightness)` returns a scenario dict
(the YAML schema of docs/model.md, so `scenario_from_dict` validates it) with:

* S at the origin, G `length_km` away on a random bearing;
* a *chain* of towers along a meandering corridor from S to G (a random
  walk of the cross-track offset, up to ~15 % of the length), spaced so that
  the coverage gaps between consecutive discs are 0.2-3 km with a few
  wider ones, and the rest of the towers scattered as distractors over the
  box around S-G;
* ranges 3-5 km, range sigma 10-20 m, bearing sigma 2-4 deg; a 20 m/s,
  130 m turn-radius aircraft with a 0.03-0.05 deg/sqrt(s) gyro;
* the covariance bound set from the scenario's own certified minimal bound
  ``B_cert`` (`planners.bounds.certified_min_bound_m`, below which no flight
  is feasible) and the straight line's sigma: ``tightness`` 0 is loose (the
  straight line's sigma), 1 tight (just above B_cert); a negative tightness
  gives a bound *below* B_cert: certified infeasible.

`suite(seed)` is the benchmark's list of (label, scenario dict, truth) with
truth "infeasible" (certified) or "unknown" (feasible if any planner finds
a path).  Run as a script to write the suite's YAML files to a folder.
"""

from __future__ import annotations

import argparse
import math
import os

import numpy as np

from mavplan.model import ModelParams, rollout_trajectory
from mavplan.planners.bounds import certified_min_bound_m
from mavplan.scenario.load import scenario_from_dict

SPEED_MPS = 20.0
TURN_RADIUS_M = 130.0


def _chain(rng: np.random.Generator, length_m: float, n_chain: int) -> list[tuple[float, float, float]]:
    """Towers (along, cross, range) along a meandering corridor, S to G."""
    if n_chain <= 0:
        return []
    along = np.sort(rng.uniform(0.0, 1.0, n_chain)) * length_m
    # spread them: blend random positions with even spacing
    even = (np.arange(n_chain) + 0.5) / n_chain * length_m
    along = 0.4 * along + 0.6 * even
    amp = 0.15 * length_m
    cross = np.cumsum(rng.normal(0.0, amp / max(2.0, math.sqrt(n_chain)), n_chain))
    cross -= np.linspace(0.0, 1.0, n_chain) * cross[-1] * 0.5
    cross = np.clip(cross, -amp, amp)
    ranges = rng.uniform(3000.0, 5000.0, n_chain)
    return list(zip(along.tolist(), cross.tolist(), ranges.tolist()))


def generate(rng: np.random.Generator, n_towers: int, length_km: float, tightness: float, name: str = "bench") -> dict:
    """One scenario dict; see the module doc."""
    if not 1 <= n_towers <= 10_000 or not 1.0 <= length_km <= 2000.0:
        raise ValueError("n_towers in [1, 10000] and length_km in [1, 2000]")
    length = 1000.0 * length_km
    bearing = rng.uniform(0.0, 2.0 * math.pi)
    along_u = np.array([math.cos(bearing), math.sin(bearing)])
    left_u = np.array([-along_u[1], along_u[0]])
    # towers on the chain: about one per 8 km, at most the towers available
    n_chain = min(n_towers, max(2, round(length / 8000.0)))
    towers = _chain(rng, length, n_chain)
    for _ in range(n_towers - n_chain):
        towers.append((rng.uniform(-0.1, 1.1) * length, rng.uniform(-0.3, 0.3) * length, rng.uniform(3000.0, 5000.0)))
    t_list = []
    for i, (a, c, r) in enumerate(towers):
        en = a * along_u + c * left_u
        t_list.append({
            "id": f"T{i + 1:03d}", "east_m": round(float(en[0]), 1), "north_m": round(float(en[1]), 1),
            "range_m": round(float(r), 1), "range_sigma_m": round(float(rng.uniform(10.0, 20.0)), 1),
            "bearing_sigma_deg": round(float(rng.uniform(2.0, 4.0)), 2),
        })
    goal = length * along_u
    data = {
        "name": name,
        "origin": {"lat": 15.0, "lon": 76.0, "alt_m": 600},
        "start": {"east_m": 0.0, "north_m": 0.0, "heading_deg": round(float(rng.uniform(0, 360)), 1)},
        "goal": {"east_m": round(float(goal[0]), 1), "north_m": round(float(goal[1]), 1), "radius_m": 200},
        "vehicle": {"speed_mps": SPEED_MPS, "min_turn_radius_m": TURN_RADIUS_M},
        "navigation": {
            "gyro_noise_deg_per_sqrt_s": round(float(rng.uniform(0.03, 0.05)), 4),
            "speed_noise_m_per_sqrt_s": 0.5,
            "max_position_sigma_m": 1000.0,  # replaced below
        },
        "towers": t_list,
        "planner": {"waypoints": 6, "particles": 64, "iterations": 200, "seed": 1},
    }
    sc = scenario_from_dict(data, name)
    params = ModelParams.from_scenario(sc)
    b_cert = max(certified_min_bound_m(params), params.initial_sigma_m * 1.5)
    straight = rollout_trajectory(params, np.zeros((0, 2))).max_sigma_m
    hi = max(straight, 1.05 * b_cert)
    if tightness < 0.0:
        bound = b_cert * (1.0 + 0.5 * tightness)  # below the certified minimum
    else:
        t = min(tightness, 1.0)
        bound = math.exp((1.0 - t) * math.log(hi) + t * math.log(1.3 * b_cert)) if hi > 1.3 * b_cert else hi
    data["navigation"]["max_position_sigma_m"] = round(float(bound), 3)
    return data


# (towers, km) sizes of the suite; the two targets of the planner benchmark are (20, 30) and (100, 200)
SIZES = ((5, 20), (10, 30), (20, 30), (20, 60), (40, 100), (100, 200))
TIGHTNESS = (0.3, 0.75, 0.95, -0.4)


def suite(seed: int = 6, sizes=SIZES, tightness=TIGHTNESS) -> list[tuple[str, dict, str]]:
    """(label, scenario dict, truth) for every size x tightness; truth "infeasible" or "unknown"."""
    rng = np.random.default_rng(seed)
    out = []
    for n, km in sizes:
        for t in tightness:
            label = f"{n}t-{km}km-{'inf' if t < 0 else f'b{t:.2f}'}"
            out.append((label, generate(rng, n, km, t, name=label), "infeasible" if t < 0 else "unknown"))
    return out


def main(argv=None) -> int:
    import yaml

    from mavplan.common.atomic import write_atomic

    ap = argparse.ArgumentParser(description="write the benchmark suite's scenarios as YAML files")
    ap.add_argument("folder")
    ap.add_argument("--seed", type=int, default=6)
    args = ap.parse_args(argv)
    os.makedirs(args.folder, exist_ok=True)
    for label, data, truth in suite(args.seed):
        write_atomic(os.path.join(args.folder, f"{label}.yaml"), f"# truth: {truth}\n" + yaml.safe_dump(data, sort_keys=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
