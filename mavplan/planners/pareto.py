"""The trade-off front: non-dominated (arrival time, max sigma) plans of one scenario.

Method (epsilon-constraint on the bound).  The fastest path under a bound
B gets slower as B tightens, so sweeping B traces the front:

1. ``B_min``: the smallest bound the graph planner meets (bisection,
   `graph_search.minimal_feasible_bound`); ``B_max``: the max sigma of the
   straight line, the fastest path there is (if it arrives; otherwise
   4 x B_min).
2. For `points` bounds spaced geometrically in ``[B_min, B_max]`` the
   planner (`graph`, or `hybrid` for the PSO refinement) plans under that
   bound; every plan is flown by the real model rollout, and its point is
   the rollout's ``(arrival_time_s, max_sigma_m)``.  The straight line,
   the B_min path and the plan `plan_scenario` makes of the scenario as it
   is (what ``mavplan plan`` finds, same seed) are candidates too, so the
   front contains or dominates that plan: the bound sweep alone can miss
   it (in a strong wind the graph's paths at the scenario's bound may all be
   slower or less accurate than the swarm's).  The bisection for B_min
   stops after ``planner.time_budget_s``, as the certificate's does.
3. Candidates that arrive are filtered to the non-dominated set (no other
   point is as fast and as accurate, and better in one), sorted by time.

Every point is feasible at its own sigma by construction: its path, flown
by the model, never exceeds `max_sigma_m` and arrives at `arrival_time_s`.
The front is the planner's, not a proof of optimality (each point's gap to
the certified lower bound at its own sigma is reported as `lower_bound_s`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..model import ModelParams, rollout_trajectory
from . import plan_scenario  # the package's entry point, which does not import this module
from .bounds import lower_bound
from .graph_search import graph_plan, minimal_feasible_bound
from .hybrid import plan_hybrid

MAX_POINTS = 200
METHODS = ("graph", "hybrid")


@dataclass(frozen=True)
class ParetoPoint:
    """One plan of the front: rollout figures, the bound it was planned under, its waypoints (K, 2)."""

    arrival_time_s: float
    max_sigma_m: float
    planned_bound_m: float
    lower_bound_s: float  # certified lower bound on arrival for a bound of max_sigma_m (NaN: dropped)
    waypoints_en: np.ndarray


def non_dominated(points: list[ParetoPoint]) -> list[ParetoPoint]:
    """The points no other point dominates (<= in both, < in one), by arrival time; duplicates once."""
    out: list[ParetoPoint] = []
    for p in sorted(points, key=lambda q: (q.arrival_time_s, q.max_sigma_m)):
        if out and p.max_sigma_m >= out[-1].max_sigma_m:
            continue  # as slow or slower, and no more accurate, than the last kept point
        out.append(p)
    return out


def pareto_front(scenario, *, points: int = 10, method: str = "graph", seed: int | None = None) -> list[ParetoPoint]:
    """The non-dominated (arrival, max sigma) plans of `scenario` (see the module doc)."""
    if not 2 <= points <= MAX_POINTS:
        raise ValueError(f"points must be in [2, {MAX_POINTS}], got {points}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    params = ModelParams.from_scenario(scenario)
    candidates: list[tuple[np.ndarray, float]] = []
    straight = rollout_trajectory(params, np.zeros((0, 2)))
    candidates.append((np.zeros((0, 2)), math.inf))
    candidates.append((plan_scenario(scenario, seed=seed).waypoints_en, float(params.sigma_bound_m)))
    mb = minimal_feasible_bound(params, scenario, time_budget_s=scenario.planner.time_budget_s)
    if mb is not None:
        candidates.append((mb.waypoints_en, mb.bound_m))
        b_min = mb.bound_m
        b_max = straight.max_sigma_m if straight.arrived else 4.0 * b_min
        if b_max > b_min:
            for bound in np.geomspace(b_min, b_max, points)[1:-1]:
                candidates.append((_plan_at(scenario, params, float(bound), method, seed), float(bound)))
    found = []
    for wp, bound in candidates:
        traj = rollout_trajectory(params, wp)
        if not traj.arrived:
            continue
        lb = lower_bound(params, max(traj.max_sigma_m, 1e-9)).time_s
        if not lb <= traj.arrival_time_s:  # the point's own flight contradicts it: never report it (NaN)
            lb = math.nan
        found.append(ParetoPoint(float(traj.arrival_time_s), float(traj.max_sigma_m), bound, float(lb), wp))
    return non_dominated(found)


def _plan_at(scenario, params: ModelParams, bound_m: float, method: str, seed: int | None) -> np.ndarray:
    if method == "graph":
        return graph_plan(dataclasses.replace(params, sigma_bound_m=bound_m), scenario).waypoints_en
    # the bound swept as it is (a fix gate would cap it: the graph branch takes params' bound as given too)
    nav = dataclasses.replace(scenario.navigation, max_position_sigma_m=bound_m, fix_gate_m=None)
    sc = dataclasses.replace(scenario, navigation=nav)
    s = scenario.planner.seed if seed is None else int(seed)
    return plan_hybrid(sc, rng=np.random.default_rng(s), seed=s).waypoints_en
