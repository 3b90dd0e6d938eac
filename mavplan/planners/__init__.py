"""Planners: a validated `Scenario` in, a `PlanResult` out.

`plan_scenario` dispatches on ``scenario.planner.method``:

    pso      the paper's particle swarm over waypoint positions (`waypoint_pso`)
    graph    fastest route on the belief roadmap, flown by the real rollout (`graph_search`)
    hybrid   the graph route seeds the PSO (`hybrid`)

Every plan carries the quality certificate of `certificate.certify`: a lower
bound on the arrival time for the bound and the optimality gap, and for an
infeasible plan the smallest bound the graph planner meets (bisection) and
the bottleneck gap between towers.

Before any planner, the straight line S -> G is flown through the model
(`straight_if_optimal`): under the time objective, when that rollout is
feasible and arrives at the straight line's bound (no flight of any shape
arrives sooner, `bounds.straight_line_bound_s`), it is the plan and no
roadmap or swarm is built (dense coverage along the route: seconds, not
minutes, at 10 000 towers).

Every planner is seeded: ``planner.seed`` from the scenario unless the
caller overrides it with `seed`, or passes its own `rng`.  The same seed
gives the same plan bit for bit.  `progress(done, total)`, if given, is
called as the work advances (the CLI draws a bar from it).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..common.errors import UsageError
from ..model import ModelParams, rollout_trajectory
from .bounds import straight_line_bound_s
from .certificate import certify as add_certificate
from .graph_search import plan_graph
from .hybrid import plan_hybrid
from .result import PlanResult
from .waypoint_pso import plan_pso

ProgressFn = Callable[[int, int], None]


def _plan_pso(scenario, *, rng, seed, progress):
    return plan_pso(scenario, rng=rng, seed=seed, progress=progress)


def _plan_graph(scenario, *, rng, seed, progress):
    return plan_graph(scenario, rng=rng, seed=seed, progress=progress)


def _plan_hybrid(scenario, *, rng, seed, progress):
    return plan_hybrid(scenario, rng=rng, seed=seed, progress=progress)


PLANNERS: dict[str, Callable[..., PlanResult]] = {
    "pso": _plan_pso,
    "graph": _plan_graph,
    "hybrid": _plan_hybrid,
}


def plan_scenario(
    scenario,
    *,
    seed: int | None = None,
    rng: np.random.Generator | None = None,
    progress: ProgressFn | None = None,
    certify: bool = True,
) -> PlanResult:
    """Plan `scenario` with the method its ``planner.method`` names (`certify`: add the certificate)."""
    method = scenario.planner.method
    try:
        planner = PLANNERS[method]
    except KeyError:
        raise UsageError(
            f"{scenario.source}: planner.method {method!r} is not available yet (available: {', '.join(PLANNERS)})"
        ) from None
    if rng is not None and seed is not None:
        raise ValueError("give seed or rng, not both")
    if rng is None:
        seed = scenario.planner.seed if seed is None else int(seed)
        rng = np.random.default_rng(seed)
    result = straight_if_optimal(scenario, method=method, seed=seed)
    if result is None:
        result = planner(scenario, rng=rng, seed=seed, progress=progress)
    elif progress is not None:
        progress(1, 1)
    if not certify:
        return result
    return add_certificate(scenario, result)


def straight_if_optimal(scenario, *, method: str, seed: int | None) -> PlanResult | None:
    """The straight line S -> G as the plan, when it is provably optimal; else None.

    Only under the time objective: the model's rollout of no waypoint must be feasible and
    arrive no later than `bounds.straight_line_bound_s` (a lower bound for every flight).
    """
    if scenario.planner.objective != "time":
        return None
    t0 = time.perf_counter()
    params = ModelParams.from_scenario(scenario)
    waypoints = np.zeros((0, 2))
    traj = rollout_trajectory(params, waypoints)
    if not (traj.feasible and traj.arrival_time_s <= straight_line_bound_s(params)):
        return None
    return PlanResult.from_rollout(
        scenario, params, waypoints, traj, method=method, seed=seed,
        cost=traj.arrival_time_s / max(scenario.straight_line_time_s, params.dt_s),
        evaluations=1, wall_s=time.perf_counter() - t0,
    )


__all__ = ["PlanResult", "PLANNERS", "plan_scenario", "straight_if_optimal"]
