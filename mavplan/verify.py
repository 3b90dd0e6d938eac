"""Monte Carlo verification: fly a mission many times through the stub's vehicle, measure the truth.

Every flight is the simulated vehicle of `mavplan.sim` (the one the SITL
stub flies): truth with the scenario's dead-reckoning noise and optional
unknown drift, tower fixes on the true position, the on-board EKF, guidance
on the estimate.  Here the compiled batched form (`fly_batch`) flies them,
both cores through numba's ``prange``; the stub flies the same code with
filterpy's EKF.

Work is split in chunks of `CHUNK_RUNS` flights.  Chunk ``c`` draws its
flights' noise keys from ``numpy.random.default_rng([seed, c])``, so the
result depends on (seed, runs) only, never on threads or workers:
`run_chunk` is a pure function and `reduce_chunks` merges any set of chunk
results in chunk order (`mavplan.cluster` distributes the chunks).

What is measured (`VerifyReport`):

* **success**: the true position is within ``goal.radius_m`` of G at the step
  the vehicle believes it has arrived (its estimate inside the last item's
  acceptance radius);
* **true error** ``|p_true - p_est|``: per flight its maximum, then the
  50/90/99th percentile and the maximum over flights;
* **on-board sigma** (1-sigma semi-major axis of the EKF's position
  covariance): the maximum over all flights against the bound, and the
  fraction of flights that went over it;
* the fraction of (flight, step) samples whose true error exceeds 3 sigma
  (for a consistent Gaussian filter at most ``exp(-4.5) = 1.1 %``);
* **NEES** on the 2-D position, ``e^T P_pos^-1 e``: at every step where all N
  flights are still flying, the N-flight average is chi-square with 2N
  degrees of freedom over N; `nees_mean` is its mean over those steps,
  `nees_interval_95` the two-sided 95 % interval for one step
  (``chi2.ppf([0.025, 0.975], 2N) / N``) and `nees_steps_inside` the fraction
  of steps inside it (about 0.95 when the filter is consistent).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from . import sim as V
from .errors import UsageError, VerificationError
from .mission_item import MissionItem
from .model.params import ModelParams
from .model.rollout import rollout_trajectory
from .sim import N_OUT_F, N_OUT_I, Drift, FlightModel, flight_plan_from_items, fly_batch

CHUNK_RUNS = 256
SUB_BATCH_RUNS = 64  # flights flown at once inside a chunk (their NEES rows are kept until summed)
MAX_FLIGHT_STEPS = 1_000_000  # 64 x 1e6 x 8 bytes = 512 MB of NEES rows at most
MAX_RUNS = 10_000_000
NEES_DOF = 2
DEFAULT_MIN_SUCCESS = 0.95

ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True, eq=False)
class VerifySpec:
    """What to verify: the flight model (scenario numbers, drift, the mission's plan) and the promises."""

    model: FlightModel
    bound_m: float
    goal_radius_m: float
    planned_max_sigma_m: float
    planned_arrival_time_s: float
    source: str = ""


def spec_from_mission(scenario, items: Sequence[MissionItem], drift=None) -> VerifySpec:
    """The spec for flying `items` (a mission) in `scenario`'s world, with optional `drift`."""
    params = ModelParams.from_scenario(scenario, coverage_margin_m=0.0)  # the world: towers reach their full range
    plan = flight_plan_from_items(items, scenario)
    ge, gn = plan.goal_en
    miss = math.hypot(ge - scenario.goal_east_m, gn - scenario.goal_north_m)
    if miss > scenario.goal_radius_m:
        raise UsageError(f"the mission ends {miss:.0f} m from {scenario.source}'s goal (more than its "
                         f"{scenario.goal_radius_m:g} m radius): is it the mission of this scenario?")
    model = FlightModel(params, plan, drift if drift is not None else Drift())
    planned = rollout_trajectory(ModelParams.from_scenario(scenario), plan.waypoints_en)  # what the planner promised
    return VerifySpec(model=model, bound_m=params.sigma_bound_m, goal_radius_m=params.goal_radius_m,
                      planned_max_sigma_m=float(planned.max_sigma_m), planned_arrival_time_s=float(planned.arrival_time_s),
                      source=scenario.source)


@dataclass(frozen=True, eq=False)
class ChunkResult:
    """The flights of one chunk.

    out_f (F, N_OUT_F), out_i (F, N_OUT_I): per flight (see mavplan.sim.fly_batch)
    nees_sum, nees_count (max_steps + 1,): sum of the 2-D NEES over the chunk's
        flights still flying at each step, and how many they are
    """

    chunk_index: int
    out_f: np.ndarray
    out_i: np.ndarray
    nees_sum: np.ndarray
    nees_count: np.ndarray


def chunk_keys(seed: int, chunk_index: int, n_runs: int) -> np.ndarray:
    """The noise keys (uint64 (n_runs,)) of chunk `chunk_index`, from its own generator."""
    rng = np.random.default_rng([int(seed), int(chunk_index)])
    return rng.integers(0, np.iinfo(np.uint64).max, size=n_runs, dtype=np.uint64, endpoint=True)


def run_chunk(spec: VerifySpec, seed: int, chunk_index: int, n_runs: int) -> ChunkResult:
    """Fly `n_runs` flights of chunk `chunk_index` (a pure function of its arguments)."""
    if not 0 <= n_runs <= MAX_RUNS:
        raise UsageError(f"n_runs must be 0..{MAX_RUNS}, got {n_runs}")
    if seed < 0 or chunk_index < 0:
        raise UsageError(f"seed and chunk_index must be >= 0, got {seed}, {chunk_index}")
    rows = spec.model.params.max_steps + 1
    if rows > MAX_FLIGHT_STEPS:
        raise UsageError(f"{spec.source}: flights of up to {rows - 1} steps are more than the {MAX_FLIGHT_STEPS} "
                         "verify records; lower planner.max_time_s or raise navigation.dt_s")
    keys = chunk_keys(seed, chunk_index, n_runs)
    out_f, out_i = [], []
    nees_sum = np.zeros(rows)
    nees_count = np.zeros(rows, dtype=np.int64)
    for start in range(0, n_runs, SUB_BATCH_RUNS):  # bounded memory; a fixed order, so sums are reproducible
        f, i, nees = fly_batch(spec.model, keys[start:start + SUB_BATCH_RUNS])
        valid = ~np.isnan(nees)
        nees_sum += np.where(valid, nees, 0.0).sum(axis=0)
        nees_count += valid.sum(axis=0)
        out_f.append(f)
        out_i.append(i)
    return ChunkResult(chunk_index=int(chunk_index),
                       out_f=np.concatenate(out_f) if out_f else np.zeros((0, N_OUT_F)),
                       out_i=np.concatenate(out_i) if out_i else np.zeros((0, N_OUT_I), dtype=np.int64),
                       nees_sum=nees_sum, nees_count=nees_count)


def chunk_sizes(runs: int, chunk_runs: int = CHUNK_RUNS) -> list[int]:
    """How `runs` flights split into chunks (all `chunk_runs` but the last)."""
    if not 1 <= runs <= MAX_RUNS:
        raise UsageError(f"--runs must be 1..{MAX_RUNS}, got {runs}")
    full, rest = divmod(runs, chunk_runs)
    return [chunk_runs] * full + ([rest] if rest else [])


@dataclass(frozen=True)
class VerifyReport:
    """The outcome of N flights (every number the CLI prints; `as_dict` is its --json)."""

    runs: int
    seed: int
    arrived_rate: float
    success_rate: float
    goal_radius_m: float
    goal_miss_p50_m: float
    goal_miss_p99_m: float
    true_error_p50_m: float
    true_error_p90_m: float
    true_error_p99_m: float
    max_true_error_m: float
    final_true_error_p99_m: float
    max_sigma_m: float
    bound_m: float
    planned_max_sigma_m: float
    runs_over_bound_rate: float
    runs_true_error_over_bound_rate: float
    over_3sigma_fraction: float
    nees_dof: int
    nees_mean: float
    nees_interval_95: tuple[float, float]
    nees_steps: int
    nees_steps_inside: float
    nees_consistent: bool
    arrival_time_mean_s: float
    planned_arrival_time_s: float
    flight_steps: int
    wall_s: float

    def as_dict(self) -> dict:
        d = asdict(self)
        d["nees_interval_95"] = list(self.nees_interval_95)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def nees_interval(runs: int, dof: int = NEES_DOF, level: float = 0.95) -> tuple[float, float]:
    """Two-sided interval of the N-run average NEES of a consistent filter."""
    from scipy.stats import chi2  # here, not at import: scipy.stats costs ~1 s of every CLI start

    a = (1.0 - level) / 2.0
    return float(chi2.ppf(a, dof * runs) / runs), float(chi2.ppf(1.0 - a, dof * runs) / runs)


def reduce_chunks(spec: VerifySpec, chunks: Sequence[ChunkResult], seed: int, wall_s: float = 0.0) -> VerifyReport:
    """Merge chunk results (any order; merged in chunk order) into the report."""
    chunks = sorted(chunks, key=lambda c: c.chunk_index)
    if not chunks:
        raise UsageError("no flights to report on")
    out_f = np.concatenate([c.out_f for c in chunks])
    out_i = np.concatenate([c.out_i for c in chunks])
    nees_sum = np.sum([c.nees_sum for c in chunks], axis=0)
    nees_count = np.sum([c.nees_count for c in chunks], axis=0)
    runs = int(out_f.shape[0])
    arrived = out_i[:, V.O_ARRIVAL_STEP] >= 0
    miss = out_f[:, V.O_GOAL_MISS]
    success = arrived & (np.nan_to_num(miss, nan=np.inf) <= spec.goal_radius_m)
    max_err = out_f[:, V.O_MAX_TRUE_ERR]
    max_sig = out_f[:, V.O_MAX_SIGMA]
    samples = int(np.sum(out_i[:, V.O_STEPS] + 1))
    full = nees_count == runs
    lo, hi = nees_interval(runs)
    if np.any(full):
        per_step = nees_sum[full] / runs
        nees_mean = float(per_step.mean())
        inside = float(np.mean((per_step >= lo) & (per_step <= hi)))
    else:
        nees_mean, inside = math.nan, math.nan

    def pct(values, q):
        values = values[np.isfinite(values)]
        return float(np.percentile(values, q)) if values.size else math.nan

    dt = spec.model.params.dt_s
    return VerifyReport(
        runs=runs, seed=int(seed),
        arrived_rate=float(arrived.mean()), success_rate=float(success.mean()),
        goal_radius_m=spec.goal_radius_m,
        goal_miss_p50_m=pct(miss, 50), goal_miss_p99_m=pct(miss, 99),
        true_error_p50_m=pct(max_err, 50), true_error_p90_m=pct(max_err, 90), true_error_p99_m=pct(max_err, 99),
        max_true_error_m=float(max_err.max()),
        final_true_error_p99_m=pct(out_f[:, V.O_FINAL_TRUE_ERR], 99),
        max_sigma_m=float(max_sig.max()), bound_m=spec.bound_m, planned_max_sigma_m=spec.planned_max_sigma_m,
        runs_over_bound_rate=float(np.mean(max_sig > spec.bound_m)),
        runs_true_error_over_bound_rate=float(np.mean(max_err > spec.bound_m)),
        over_3sigma_fraction=float(out_i[:, V.O_EXCEED3].sum() / samples),
        nees_dof=NEES_DOF, nees_mean=nees_mean, nees_interval_95=(lo, hi), nees_steps=int(full.sum()),
        nees_steps_inside=inside, nees_consistent=bool(lo <= nees_mean <= hi),
        arrival_time_mean_s=float(out_i[arrived, V.O_ARRIVAL_STEP].mean() * dt) if arrived.any() else math.nan,
        planned_arrival_time_s=spec.planned_arrival_time_s,
        flight_steps=samples, wall_s=float(wall_s),
    )


def run_verification(spec: VerifySpec, runs: int, seed: int, *, chunk_runs: int = CHUNK_RUNS,
                     progress: ProgressFn | None = None) -> VerifyReport:
    """Fly `runs` flights in process (chunk by chunk, both cores inside each chunk) and reduce."""
    sizes = chunk_sizes(runs, chunk_runs)
    start = time.perf_counter()
    results = []
    done = 0
    for index, size in enumerate(sizes):
        results.append(run_chunk(spec, seed, index, size))
        done += size
        if progress is not None:
            progress(done, runs)
    return reduce_chunks(spec, results, seed, time.perf_counter() - start)


def check_success(report: VerifyReport, min_success: float) -> None:
    """VerificationError (exit 14) when fewer than `min_success` of the flights succeeded."""
    if report.success_rate < min_success:
        raise VerificationError(
            f"only {report.success_rate:.1%} of {report.runs} flights ended with the true position inside the "
            f"{report.goal_radius_m:g} m goal ball (required {min_success:.1%}); max true error "
            f"{report.max_true_error_m:.0f} m, on-board sigma up to {report.max_sigma_m:.0f} m vs bound "
            f"{report.bound_m:g} m")


def format_report(r: VerifyReport) -> str:
    """The human summary (the same numbers as --json)."""
    lo, hi = r.nees_interval_95
    verdict = "consistent" if r.nees_consistent else "NOT consistent"
    rel = "<=" if r.max_sigma_m <= r.bound_m else ">"
    lines = [
        f"{r.runs} flights (seed {r.seed}) in {r.wall_s:.2f} s",
        f"  success             {r.success_rate:.1%} true position inside the {r.goal_radius_m:g} m goal ball "
        f"on believed arrival (arrived {r.arrived_rate:.1%})",
        f"  goal miss           p50 {r.goal_miss_p50_m:.1f} m, p99 {r.goal_miss_p99_m:.1f} m",
        f"  true error (max)    p50 {r.true_error_p50_m:.1f} m, p90 {r.true_error_p90_m:.1f} m, "
        f"p99 {r.true_error_p99_m:.1f} m, max {r.max_true_error_m:.1f} m",
        f"  on-board sigma      max {r.max_sigma_m:.1f} m {rel} bound {r.bound_m:g} m (plan predicted "
        f"{r.planned_max_sigma_m:.1f} m); {r.runs_over_bound_rate:.1%} of flights over the bound",
        f"  true error > bound  in {r.runs_true_error_over_bound_rate:.1%} of flights",
        f"  true error > 3 sigma {r.over_3sigma_fraction:.2%} of the time (consistent filter: <= 1.1%)",
        f"  NEES (2-D position) mean {r.nees_mean:.3f}, 95% interval for {r.runs} runs [{lo:.3f}, {hi:.3f}], "
        f"{r.nees_steps_inside:.0%} of {r.nees_steps} steps inside: {verdict}",
        f"  arrival time        mean {r.arrival_time_mean_s:.0f} s (plan {r.planned_arrival_time_s:.0f} s)",
    ]
    return "\n".join(lines)
