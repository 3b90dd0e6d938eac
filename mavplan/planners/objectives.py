"""Planner objectives: a batch of rollouts in, one cost per candidate out.

Costs are dimensionless, normalised by the straight-line time ``T`` and the
covariance bound ``B`` (``max_position_sigma_m``), and ranked in three
tiers so that the swarm is always pulled toward feasibility:

    feasible (arrives, sigma <= B all the way)   cost < C    (see below)
    arrives but breaks the bound                 C + min(sigma_max / B, 1e6) + 0.01 t_f / T
    never arrives within max_time_s              C + 2e6 + min(sigma_max / B, 10)

with the tier ceiling ``C = 2 + max_time_s / T`` (no feasible cost reaches it).

Any feasible candidate beats any infeasible one; among those that break
the bound, the one that breaks it least wins (the time term only breaks
ties), so the swarm climbs toward the bound even when it starts far off.

Feasible costs, per `planner.objective`:

- ``time``: ``t_f / T`` (docs/model.md "Feasibility": minimise arrival time under the bound).
- ``covariance``: ``sigma_max / B + 0.001 t_f / T`` (minimise the worst
  sigma; the tiny time term prefers the quicker of two equally good paths).
  Under this objective a path that arrives but breaks the bound is still
  ranked by its sigma (it is the quantity minimised), in the second tier.
- ``weighted``: ``(1 - w) t_f / T + w sigma_max / B`` with ``w =
  planner.sigma_weight`` (0 = pure time, 1 = pure sigma), under the bound:
  the bound stays a hard constraint, the weight trades time for margin.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

_SIGMA_CAP = 1e6
_NOT_ARRIVED = 2e6
_TIE_TIME = 0.01
_TIE_TIME_COV = 0.001


def tier_ceiling(reference_time_s: float, max_time_s: float) -> float:
    """Every feasible cost is below this; every infeasible one above it."""
    return 2.0 + max_time_s / reference_time_s


def _parts(batch, bound_m: float, reference_time_s: float, max_time_s: float):
    t = np.asarray(batch.arrival_time_s, dtype=float)
    sigma = np.asarray(batch.max_sigma_m, dtype=float)
    arrived = np.asarray(batch.arrived, dtype=bool) & np.isfinite(t)
    feasible = np.asarray(batch.feasible, dtype=bool) & arrived
    if not (t.shape == sigma.shape == arrived.shape == feasible.shape and t.ndim == 1):
        raise ValueError("batch arrays must all have shape (particles,)")
    if not (bound_m > 0.0 and reference_time_s > 0.0 and max_time_s > 0.0):
        raise ValueError("bound_m, reference_time_s and max_time_s must be > 0")
    ceiling = tier_ceiling(reference_time_s, max_time_s)
    t_rel = np.where(arrived, t, 0.0) / reference_time_s
    s_rel = np.minimum(np.nan_to_num(sigma / bound_m, nan=_SIGMA_CAP, posinf=_SIGMA_CAP), _SIGMA_CAP)
    lost = ceiling + _NOT_ARRIVED + np.minimum(s_rel, 10.0)
    return t_rel, s_rel, arrived, feasible, lost, ceiling


def time_cost(
    batch, *, bound_m: float, reference_time_s: float, max_time_s: float, sigma_weight: float = 0.5
) -> np.ndarray:
    t_rel, s_rel, arrived, feasible, lost, ceiling = _parts(batch, bound_m, reference_time_s, max_time_s)
    broken = ceiling + s_rel + _TIE_TIME * t_rel
    return np.where(feasible, t_rel, np.where(arrived, broken, lost))


def covariance_cost(
    batch, *, bound_m: float, reference_time_s: float, max_time_s: float, sigma_weight: float = 0.5
) -> np.ndarray:
    t_rel, s_rel, arrived, feasible, lost, ceiling = _parts(batch, bound_m, reference_time_s, max_time_s)
    ranked = s_rel + _TIE_TIME_COV * t_rel
    return np.where(feasible, ranked, np.where(arrived, ceiling + ranked, lost))


def weighted_cost(
    batch, *, bound_m: float, reference_time_s: float, max_time_s: float, sigma_weight: float = 0.5
) -> np.ndarray:
    if not 0.0 <= sigma_weight <= 1.0:
        raise ValueError(f"sigma_weight must be in [0, 1], got {sigma_weight}")
    t_rel, s_rel, arrived, feasible, lost, ceiling = _parts(batch, bound_m, reference_time_s, max_time_s)
    mixed = (1.0 - sigma_weight) * t_rel + sigma_weight * s_rel
    broken = ceiling + s_rel + _TIE_TIME * t_rel
    return np.where(feasible, mixed, np.where(arrived, broken, lost))


OBJECTIVES: dict[str, Callable[..., np.ndarray]] = {
    "time": time_cost,
    "covariance": covariance_cost,
    "weighted": weighted_cost,
}


def objective_cost(
    name: str, batch, *, bound_m: float, reference_time_s: float, max_time_s: float, sigma_weight: float = 0.5
) -> np.ndarray:
    """Cost of each candidate of `batch` under objective `name` (see module doc)."""
    try:
        fn = OBJECTIVES[name]
    except KeyError:
        raise ValueError(f"unknown objective {name!r}; known: {', '.join(OBJECTIVES)}") from None
    return fn(
        batch, bound_m=bound_m, reference_time_s=reference_time_s, max_time_s=max_time_s, sigma_weight=sigma_weight
    )
