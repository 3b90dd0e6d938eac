"""The fixed two_towns plan that the flight tests fly, and the scenario it was planned in.

The waypoints are fixed so that planner changes do not move the flight tests.
They were planned without a coverage margin, so the scenario they belong to is
missions/two_towns.yaml with ``planner.coverage_margin_m = 0``: the planner's
model and the flight's world are then the same (towers at full range).  They
were also planned for an airborne start at S (before the climb-out leg S -> T
was part of the model), so the scenario has ``mission.takeoff: false``, and
with the rabbit-carrot law (the bundled scenario flies ArduPlane's L1 law now),
so the scenario has ``guidance.law: carrot``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mavplan.scenario.load import load_scenario
from mavplan.scenario.types import Scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = str(ROOT / "missions" / "two_towns.yaml")
PLAN_WAYPOINTS = np.loadtxt(ROOT / "tests" / "data" / "vehicle" / "two_towns_waypoints.txt")


def fixed_plan_scenario(takeoff: bool = False) -> Scenario:
    """The scenario of the fixed plan; `takeoff` True for tests about missions with a takeoff item."""
    sc = load_scenario(SCENARIO)
    return dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, coverage_margin_m=0.0),
                               mission=dataclasses.replace(sc.mission, takeoff=takeoff),
                               guidance=dataclasses.replace(sc.guidance, law="carrot"))


def fixed_plan_data() -> dict:
    """The scenario of `fixed_plan_scenario` (no takeoff) as the YAML mapping of a scenario file."""
    import yaml

    data = yaml.safe_load(Path(SCENARIO).read_text())
    data.setdefault("planner", {})["coverage_margin_m"] = 0.0
    data.setdefault("mission", {})["takeoff"] = False
    data.setdefault("guidance", {})["law"] = "carrot"
    return data


def fly_stepped(flight) -> dict[str, np.ndarray]:
    """Step a `mavplan.sim.SimulatedFlight` until it arrives (or runs out of steps): its estimate, covariance,
    truth and fixes of every step, the start's first, as arrays (what `fly_record` records of the same flight)."""
    rows: dict[str, list] = {"estimate": [], "covariance": [], "truth": [], "fixes": []}

    def keep() -> None:
        rows["estimate"].append(flight.estimate)
        rows["covariance"].append(flight.covariance)
        rows["truth"].append(flight.truth)
        rows["fixes"].append(flight.fixes_last_step)

    keep()
    while flight.arrival_step < 0 and flight.t < flight.model.params.max_steps:
        flight.step()
        keep()
    return {name: np.array(values) for name, values in rows.items()}
