"""`planner.method: hybrid`: the roadmap's route seeds the paper's PSO.

1. Graph: the label-setting search (`graph_search`) under the bound and a
   few tightened bounds gives candidate routes through the towers'
   coverage; each is flown by the real model rollout.
   When the roadmap has no route under the bound (and the lower bound
   does not prove that none exists), routes under a looser bound (x1.25,
   x1.6) are taken as seeds instead: near misses the swarm can repair.
2. PSO: the waypoint swarm (`waypoint_pso.plan_pso`) starts with those
   routes (resampled to K waypoints, K = max(planner.waypoints, the
   longest route's inner nodes)) among its seeds, and refines them against
   the real rollout: it rounds the corners the carrot guidance flies and
   cuts what the polyline model overpays.  When a route is rollout-feasible
   the swarm runs at most `HYBRID_ITERATIONS` iterations (the seeds start
   it near the answer), and as long when the certified lower bound proves
   that no flight meets the bound (the swarm then only looks for the
   best-effort path, within a tenth of `planner.time_budget_s`, and without a
   roadmap: no route of it can meet the bound either); otherwise it runs the scenario's full
   `planner.iterations`, as the plain PSO would (and from the same seeds).
3. The better of the two under the scenario's objective (by the rollout)
   is returned, so hybrid is never worse than the graph route it started from.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..model import ModelParams, rollout_batch, rollout_trajectory
from .bounds import lower_bound
from .graph_search import best_by_rollout, default_roadmap, graph_candidates
from .objectives import objective_cost
from .result import PlanResult
from .waypoint_pso import plan_pso, resample_polyline

HYBRID_ITERATIONS = 60
# when no flight can meet the bound (certified), the best-effort swarm gets this fraction of planner.time_budget_s
INFEASIBLE_BUDGET_FRACTION = 0.1
# when the roadmap has no route under the bound, seeds come from routes under these looser bounds
RELAXED_BOUNDS = (1.25, 1.6)


def plan_hybrid(
    scenario, *, rng: np.random.Generator, seed: int | None, progress=None, pso_iterations: int | None = None
) -> PlanResult:
    """Graph route, then PSO seeded with it; see the module doc.

    `pso_iterations` overrides the swarm's iteration cap (the benchmark's long runs).
    """
    t0 = time.perf_counter()
    params = ModelParams.from_scenario(scenario)
    planner = scenario.planner
    lb = lower_bound(params)
    # no flight meets the bound (certified): no roadmap route can, so none is built
    roadmap = None if lb.infeasible else default_roadmap(params, scenario, lb=lb)
    routes = [] if roadmap is None else graph_candidates(roadmap, params.sigma_bound_m, lb=lb)
    evaluations = 0
    graph_wp = None
    graph_ok = False
    if routes:
        i, graph_traj, evals = best_by_rollout(params, [r.waypoints_en for r in routes])
        evaluations += evals
        graph_wp = routes[i].waypoints_en
        graph_ok = bool(graph_traj.feasible)
    if not routes and roadmap is not None:
        # no route under the bound: routes under looser bounds are near misses the swarm can repair
        for relax in RELAXED_BOUNDS:
            routes = graph_candidates(roadmap, relax * params.sigma_bound_m, margins=(0.0,))
            if routes:
                break
    k = max([planner.waypoints] + [r.waypoints_en.shape[0] for r in routes])
    seeds = []
    for r in routes:
        poly = np.vstack([params.start[:2], r.waypoints_en, params.goal])
        seeds.append(resample_polyline(poly, k))
    if pso_iterations is not None:
        iterations = int(pso_iterations)
    elif graph_ok or lb.infeasible:
        # refine a flyable route; or, when no flight can meet the bound (certified), a short
        # swarm for the best-effort path
        iterations = min(planner.iterations, HYBRID_ITERATIONS)
    else:
        iterations = planner.iterations  # no flyable route to start from: the full swarm
    budget_s = planner.time_budget_s
    if lb.infeasible and pso_iterations is None:
        budget_s *= INFEASIBLE_BUDGET_FRACTION  # a best effort only: the verdict is already certified
    sub = dataclasses.replace(scenario, planner=dataclasses.replace(planner, waypoints=k, iterations=iterations,
                                                                    time_budget_s=budget_s))
    pso = plan_pso(sub, rng=rng, seed=seed, progress=progress, initial_paths=seeds)
    evaluations += pso.evaluations
    best_wp = pso.waypoints_en
    if graph_wp is not None:
        best_wp = _better(params, scenario, pso.waypoints_en, graph_wp)
        evaluations += 2
    traj = rollout_trajectory(params, best_wp)
    t_ref = max(scenario.straight_line_time_s, params.dt_s)
    return dataclasses.replace(PlanResult.from_rollout(
        scenario, params, best_wp, traj, method="hybrid", seed=seed, cost=traj.arrival_time_s / t_ref,
        evaluations=evaluations, wall_s=time.perf_counter() - t0, iterations=pso.iterations + len(routes),
        particles=planner.particles, history=pso.history,
    ), time_budget_hit=pso.time_budget_hit)


def _better(params: ModelParams, scenario, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The better of two paths under the scenario's objective (real rollout); a on ties."""
    planner = scenario.planner
    t_ref = max(scenario.straight_line_time_s, params.dt_s)
    costs = []
    for w in (a, b):
        batch = rollout_batch(params, w[None])
        costs.append(float(objective_cost(
            planner.objective, batch, bound_m=params.sigma_bound_m, reference_time_s=t_ref,
            max_time_s=params.max_steps * params.dt_s, sigma_weight=planner.sigma_weight,
        )[0]))
    return a if costs[0] <= costs[1] else b
