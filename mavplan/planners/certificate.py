"""The quality certificate of a plan: lower bound and gap, or how far from feasible it is.

`certify` combines the two halves of the planners package: the certified
lower bound (`bounds.lower_bound`, `bounds.certified_min_bound_m`), which
holds for every flight, and the graph planner's bisection on the bound
(`graph_search.minimal_feasible_bound`) with the bottleneck of the path it
finds (`graph_search.bottleneck_of`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..model import ModelParams
from .bounds import certified_min_bound_m, lower_bound
from .graph_search import bottleneck_of, minimal_feasible_bound
from .result import PlanResult


def certify(scenario, result: PlanResult) -> PlanResult:
    """`result` with its quality certificate (see `PlanResult`): lower bound and gap, and
    for an infeasible plan the smallest bound a path meets (the graph planner's bisection,
    or the plan's own max sigma when lower) and the bottleneck gap of that path."""
    params = ModelParams.from_scenario(scenario)
    lb = lower_bound(params)
    gap = None
    if result.feasible and math.isfinite(lb.time_s) and lb.time_s > 0.0:
        gap = float(result.arrival_time_s / lb.time_s - 1.0)
    fields: dict[str, Any] = {"lower_bound_s": float(lb.time_s), "gap": gap, "certified_min_bound_m": certified_min_bound_m(params)}
    if not result.feasible:
        mb = minimal_feasible_bound(params, scenario)
        ids = [t.id for t in scenario.towers]
        # the plan's own path is feasible under a bound of its own max sigma, if it arrives
        own = result.max_sigma_m if result.trajectory.arrived else math.inf
        if mb is not None and mb.bound_m <= own:
            fields["min_feasible_bound_m"] = float(mb.bound_m)
            fields["bottleneck"] = bottleneck_of(params, mb.trajectory, ids)
        elif math.isfinite(own):
            fields["min_feasible_bound_m"] = float(own)
            fields["bottleneck"] = bottleneck_of(params, result.trajectory, ids)
    return dataclasses.replace(result, **fields)
