"""Particle swarm optimisation over a box, vectorised over the swarm.

Generic: this module knows nothing of waypoints, MAVLink or the vehicle
model.  It minimises a cost ``cost(x) -> c`` where ``x`` is a ``(particles,
dims)`` array of candidates and ``c`` the ``(particles,)`` array of their
costs (lower is better; ``inf`` allowed), inside the box ``lower <= x <=
upper``.  The cost is called once per iteration for the whole swarm, so a
batched (compiled, parallel) cost function sees large batches.

The update is the classic global-best PSO (Kennedy & Eberhart 1995 with
the inertia weight of Shi & Eberhart 1998)::

    v <- w v + c1 r1 (pbest - x) + c2 r2 (gbest - x)      r1, r2 ~ U(0, 1)
    v <- clip(v, -vmax, vmax),  vmax = max_velocity_fraction * (upper - lower)
    x <- clip(x + v, lower, upper)   (the velocity component that hit the wall is zeroed)

with ``w`` decreasing linearly from `inertia_start` to `inertia_end` over
the iterations.  All randomness comes from the `numpy.random.Generator`
passed in, drawn in a fixed order: the same generator state gives the same
result bit for bit.

`refine` is an optional local search for after the swarm: a batch of
Gaussian samples around the best point, the radius halved whenever a batch
brings no improvement.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

CostFn = Callable[[np.ndarray], np.ndarray]
ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True)
class PsoOptions:
    """Swarm coefficients (dimensionless)."""

    inertia_start: float = 0.9
    inertia_end: float = 0.4
    cognitive: float = 1.5
    social: float = 1.5
    max_velocity_fraction: float = 0.2
    # stop when the global best has not improved by more than `stall_tolerance`
    # (relative) for this many iterations; None: always run every iteration
    stall_iterations: int | None = None
    stall_tolerance: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("inertia_start", "inertia_end", "cognitive", "social"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"PsoOptions.{name} must be a finite number >= 0, got {value!r}")
        if not 0.0 < self.max_velocity_fraction <= 1.0:
            raise ValueError(f"PsoOptions.max_velocity_fraction must be in (0, 1], got {self.max_velocity_fraction!r}")
        if self.stall_iterations is not None and self.stall_iterations < 1:
            raise ValueError(f"PsoOptions.stall_iterations must be >= 1, got {self.stall_iterations!r}")


@dataclass(frozen=True)
class PsoResult:
    best_x: np.ndarray  # (dims,)
    best_cost: float
    evaluations: int  # number of candidates evaluated (rows passed to cost)
    iterations: int  # swarm updates done (excluding the initial evaluation)
    history: np.ndarray  # (iterations + 1,) global best cost after each evaluation round
    budget_exhausted: bool = False  # stopped by `time_budget_s` before `iterations`


def _check_box(lower, upper) -> tuple[np.ndarray, np.ndarray]:
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if lower.ndim != 1 or lower.shape != upper.shape or lower.size == 0:
        raise ValueError(f"lower and upper must be 1-D arrays of one shape, got {lower.shape} and {upper.shape}")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower <= upper)):
        raise ValueError("bounds must be finite with lower <= upper")
    return lower, upper


def _evaluate(cost: CostFn, x: np.ndarray) -> np.ndarray:
    c = np.asarray(cost(x), dtype=float)
    if c.shape != (x.shape[0],):
        raise ValueError(f"cost must return shape ({x.shape[0]},), got {c.shape}")
    return np.where(np.isnan(c), np.inf, c)


def minimise(
    cost: CostFn,
    lower,
    upper,
    *,
    particles: int,
    iterations: int,
    rng: np.random.Generator,
    initial: np.ndarray | None = None,
    options: PsoOptions = PsoOptions(),
    progress: ProgressFn | None = None,
    time_budget_s: float | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> PsoResult:
    """Minimise `cost` over the box [lower, upper] with a swarm of `particles`.

    `initial` (m, dims), m <= particles, seeds the first m particles (clipped
    into the box); the others start uniformly at random in the box.
    `progress(done, total)` is called after each iteration.  `time_budget_s`
    (wall seconds by `clock`, from the call) stops the swarm after the
    iteration that reaches it, with ``budget_exhausted`` set; the result is
    the best found so far.  (A budget makes the iteration count depend on
    the machine: runs that must repeat bit for bit finish within it.)
    """
    started = clock()
    lower, upper = _check_box(lower, upper)
    dims = lower.size
    if particles < 1:
        raise ValueError(f"particles must be >= 1, got {particles}")
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    span = upper - lower

    x = lower + rng.random((particles, dims)) * span
    if initial is not None:
        initial = np.asarray(initial, dtype=float)
        if initial.ndim != 2 or initial.shape[1] != dims or initial.shape[0] > particles:
            raise ValueError(f"initial must have shape (m <= {particles}, {dims}), got {initial.shape}")
        x[: initial.shape[0]] = np.clip(initial, lower, upper)
    vmax = options.max_velocity_fraction * span
    v = (2.0 * rng.random((particles, dims)) - 1.0) * vmax

    c = _evaluate(cost, x)
    evaluations = particles
    pbest_x = x.copy()
    pbest_c = c.copy()
    g = int(np.argmin(pbest_c))
    gbest_x = pbest_x[g].copy()
    gbest_c = float(pbest_c[g])
    history = [gbest_c]
    stall = 0
    budget_exhausted = False

    done = 0
    for it in range(iterations):
        frac = it / max(1, iterations - 1)
        w = options.inertia_start + (options.inertia_end - options.inertia_start) * frac
        r1 = rng.random((particles, dims))
        r2 = rng.random((particles, dims))
        v = w * v + options.cognitive * r1 * (pbest_x - x) + options.social * r2 * (gbest_x - x)
        np.clip(v, -vmax, vmax, out=v)
        x = x + v
        hit = (x < lower) | (x > upper)
        np.clip(x, lower, upper, out=x)
        v[hit] = 0.0

        c = _evaluate(cost, x)
        evaluations += particles
        better = c < pbest_c
        pbest_x[better] = x[better]
        pbest_c[better] = c[better]
        g = int(np.argmin(pbest_c))
        improved = pbest_c[g] < gbest_c - options.stall_tolerance * max(1.0, abs(gbest_c))
        if pbest_c[g] < gbest_c:
            gbest_x = pbest_x[g].copy()
            gbest_c = float(pbest_c[g])
        history.append(gbest_c)
        done = it + 1
        if progress is not None:
            progress(done, iterations)
        stall = 0 if improved else stall + 1
        if options.stall_iterations is not None and stall >= options.stall_iterations:
            break
        if time_budget_s is not None and done < iterations and clock() - started >= time_budget_s:
            budget_exhausted = True
            break

    return PsoResult(
        best_x=gbest_x,
        best_cost=gbest_c,
        evaluations=evaluations,
        iterations=done,
        history=np.asarray(history),
        budget_exhausted=budget_exhausted,
    )


def refine(
    cost: CostFn,
    x0,
    cost0: float,
    lower,
    upper,
    *,
    radius,
    rounds: int,
    batch: int,
    rng: np.random.Generator,
    min_radius_fraction: float = 1e-3,
) -> PsoResult:
    """Shrinking-radius local search around `x0` (whose cost is `cost0`).

    Each round evaluates `batch` points ``x_best + radius * N(0, 1)`` clipped
    into the box; the best replaces `x_best` if it is better, otherwise the
    radius (a scalar or a per-dimension array) is halved.  Stops after
    `rounds` rounds or when the radius falls below `min_radius_fraction` of
    its start.
    """
    lower, upper = _check_box(lower, upper)
    best_x = np.clip(np.asarray(x0, dtype=float), lower, upper)
    if best_x.shape != lower.shape:
        raise ValueError(f"x0 must have shape {lower.shape}, got {best_x.shape}")
    best_c = float(cost0)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), lower.shape).copy()
    r0 = radius.copy()
    history = [best_c]
    evaluations = 0
    done = 0
    for _ in range(rounds):
        if np.all(radius < min_radius_fraction * r0):
            break
        cand = np.clip(best_x + radius * rng.standard_normal((batch, lower.size)), lower, upper)
        c = _evaluate(cost, cand)
        evaluations += batch
        i = int(np.argmin(c))
        if c[i] < best_c:
            best_x, best_c = cand[i].copy(), float(c[i])
        else:
            radius *= 0.5
        history.append(best_c)
        done += 1
    return PsoResult(
        best_x=best_x, best_cost=best_c, evaluations=evaluations, iterations=done, history=np.asarray(history)
    )
