"""`PlanResult`: what every planner returns, whatever its method."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class PlanResult:
    """A planned path and its predicted performance.

    `waypoints_en` is the ``(K, 2)`` array of planned waypoints (east, north,
    metres) between start and goal, in flying order; `trajectory` is the
    model's full rollout of that path (a ``mavplan.model.Trajectory``).
    `arrival_time_s` is ``inf`` when the path never reaches the goal ball.
    `feasible` means: arrives, and sigma stays <= `bound_m` all the way.
    `evaluations` counts candidate paths rolled out; `wall_s` the planner's
    wall time.
    """

    waypoints_en: np.ndarray
    trajectory: Any
    arrival_time_s: float
    straight_line_time_s: float
    max_sigma_m: float
    bound_m: float
    feasible: bool
    evaluations: int
    wall_s: float
    method: str
    objective: str
    seed: int | None  # None when the caller passed its own Generator
    cost: float
    iterations: int = 0
    particles: int = 0
    history: np.ndarray = field(default_factory=lambda: np.zeros(0))  # best cost after each round
    # quality certificate (planners.certificate.certify); None when not computed
    lower_bound_s: float | None = None  # no flight meeting bound_m arrives sooner (inf: none can meet it)
    gap: float | None = None  # arrival_time_s / lower_bound_s - 1, for feasible plans
    min_feasible_bound_m: float | None = None  # infeasible plans: smallest bound a path is known to meet
    certified_min_bound_m: float | None = None  # no flight at all meets a smaller bound
    bottleneck: tuple | None = None  # infeasible plans: (from tower id, to tower id, uncovered_m)
    certificate_note: str | None = None  # why the certificate was dropped (it contradicted the plan's flight)
    time_budget_hit: bool = False  # the swarm stopped at planner.time_budget_s, before its iterations

    def __post_init__(self) -> None:
        wp = np.asarray(self.waypoints_en, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2:
            raise ValueError(f"waypoints_en must have shape (K, 2), got {wp.shape}")
        wp = wp.copy()
        wp.flags.writeable = False
        object.__setattr__(self, "waypoints_en", wp)

    @classmethod
    def from_rollout(
        cls,
        scenario,
        params,
        waypoints_en: np.ndarray,
        trajectory,
        *,
        method: str,
        seed: int | None,
        cost: float,
        evaluations: int,
        wall_s: float,
        iterations: int = 0,
        particles: int = 0,
        history: np.ndarray | None = None,
    ) -> PlanResult:
        """The result of a planner that picked `waypoints_en` and rolled them out into `trajectory`.

        Arrival time, max sigma and feasibility come from the trajectory; the bound from
        `params` (a ``mavplan.model.ModelParams``); the straight-line time and the objective
        from `scenario`.  The certificate fields stay None (`planners.certificate.certify`).
        """
        return cls(
            waypoints_en=waypoints_en,
            trajectory=trajectory,
            arrival_time_s=float(trajectory.arrival_time_s),
            straight_line_time_s=float(scenario.straight_line_time_s),
            max_sigma_m=float(trajectory.max_sigma_m),
            bound_m=params.sigma_bound_m,
            feasible=bool(trajectory.feasible),
            evaluations=int(evaluations),
            wall_s=float(wall_s),
            method=method,
            objective=scenario.planner.objective,
            seed=seed,
            cost=float(cost),
            iterations=int(iterations),
            particles=int(particles),
            history=np.zeros(0) if history is None else history,
        )

    @property
    def time_ratio(self) -> float:
        """Arrival time over straight-line time (1.0 = as fast as the straight line)."""
        if self.straight_line_time_s <= 0.0:
            return float("nan")
        return self.arrival_time_s / self.straight_line_time_s
