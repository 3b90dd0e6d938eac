"""The error budget: what each of the airframe's error sources does to the plan's sigma, per bundled scenario.

    python benchmarks/bench_error_budget.py [--nav NAV.yaml] [--json rows.json]

For each feasible bundled scenario it plans with the scenario's own
navigation block (the paper's model: speed and gyro random walks, no
airframe terms), then rolls that same path out again with the airframe's
error sources of ``--nav`` (a ``navigation:`` block as `mavplan calibrate`
writes it; default: the block fitted from ArduPlane SITL's calibration
zig-zag, docs/calibrate.md), one source at a time and all together, and
prints the path's max sigma under each.  Then it plans again with all the
sources: the best path's max sigma, and for an infeasible one the smallest
bound a path is known to meet (the certificate's figure).  With a block that
has ``fixes`` and ``autopilot_velocity_noise_mps_per_sqrt_s`` (calibrate
writes both) one more column: the fixes as the autopilot gets them, weighed
by its own gain (docs/model.md "The autopilot's own gain"; with
``autopilot_gap_sigma_m`` its belief held in a gap too).  No flight here: the flown errors
are benchmarks/bench_denied.py's.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import yaml

from mavplan.model.params import ModelParams
from mavplan.model.rollout import rollout_trajectory
from mavplan.planners import plan_scenario
from mavplan.scenario.load import load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]

# fitted by `mavplan calibrate` from ArduPlane SITL's GPS-denied calibration zig-zag (BENCHMARKS "Calibration")
SITL_FIT = {"wind_error_sigma_mps": 1.506, "wind_error_noise_mps_per_sqrt_s": 0.0, "airspeed_scale_sigma": 0.0834,
            "heading_bias_sigma_deg": 2.33}
SOURCES = (("wind error", ("wind_error_sigma_mps", "wind_error_noise_mps_per_sqrt_s")),
           ("airspeed scale", ("airspeed_scale_sigma",)), ("heading bias", ("heading_bias_sigma_deg",)),
           # the fixes the autopilot gets (one GPS_INPUT position a step) and its own gain on them: a block
           # without these keys leaves the column at the paper model's
           ("gps_input + gain", ("fixes", "autopilot_velocity_noise_mps_per_sqrt_s", "autopilot_gap_sigma_m")))
BUNDLED = ("two_towns", "latlon", "cell_route", "tower_chain")


def with_sources(data: dict, nav: dict, keys) -> dict:
    out = json.loads(json.dumps(data))
    out["navigation"].update({k: nav[k] for k in keys if k in nav})
    return out


def max_sigma_m(data: dict, source: str, waypoints) -> float:
    scenario = scenario_from_dict(data, source=source)
    return float(rollout_trajectory(ModelParams.from_scenario(scenario), waypoints).sigma_m.max())


def row(name: str, nav: dict) -> dict:
    path = ROOT / "missions" / f"{name}.yaml"
    data = yaml.safe_load(path.read_text())
    plan = plan_scenario(load_scenario(path))
    out = {"scenario": name, "bound_m": data["navigation"].get("max_position_sigma_m", 60.0),
           "paper_model_m": float(plan.max_sigma_m)}
    for label, keys in SOURCES:
        out[label] = max_sigma_m(with_sources(data, nav, keys), str(path), plan.waypoints_en)
    every = [k for _, keys in SOURCES for k in keys]
    out["all sources"] = max_sigma_m(with_sources(data, nav, every), str(path), plan.waypoints_en)
    replan = plan_scenario(scenario_from_dict(with_sources(data, nav, every), source=str(path)))
    out["replanned_m"] = float(replan.max_sigma_m)
    out["replanned_feasible"] = bool(replan.feasible)
    out["smallest_bound_m"] = math.nan if replan.min_feasible_bound_m is None else float(replan.min_feasible_bound_m)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nav", default=None, help="a navigation: block (mavplan calibrate -o); default: the SITL fit")
    ap.add_argument("--only", default=",".join(BUNDLED))
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    nav = dict(SITL_FIT) if a.nav is None else yaml.safe_load(Path(a.nav).read_text())["navigation"]
    rows = [row(name, nav) for name in a.only.split(",")]
    cols = ["paper_model_m", *(label for label, _ in SOURCES), "all sources", "replanned_m", "smallest_bound_m"]
    print(f"{'scenario':12s} {'bound':>6s} " + " ".join(f"{c[:14]:>14s}" for c in cols))
    for r in rows:
        print(f"{r['scenario']:12s} {r['bound_m']:6.0f} " + " ".join(f"{r[c]:14.1f}" for c in cols))
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
