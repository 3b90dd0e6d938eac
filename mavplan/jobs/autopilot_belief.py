"""The autopilot's belief of its own position on position fixes, fitted to its log.

The model (docs/model.md "The autopilot's own gain",
``navigation.autopilot_velocity_noise_mps_per_sqrt_s``): per axis the
autopilot believes its position and velocity errors have the covariance
``B = [[pp, pv], [pv, vv]]`` of a constant-velocity model whose velocity is
a random walk of density ``q_a = autopilot_velocity_noise_mps_per_sqrt_s ** 2``
[m^2/s^3]: over ``dt``, ``pp += 2 pv dt + vv dt^2 + q_a dt^3 / 3``,
``pv += vv dt + q_a dt^2 / 2``, ``vv += q_a dt``.  At a fix of stated
accuracy ``a`` (1-sigma [m], GPS_INPUT's ``horiz_accuracy``) it takes the
gain ``g = pp / (pp + a^2)`` on its position and updates B as a Kalman
filter does.  EKF3, whose position uncertainty grows from its velocity
states, follows each fix much more than an optimal filter would; ``q_a`` is
how much.

**The fit.** The recursion is replayed on the log's own fix times and
accuracies and compared with the variance the autopilot logged (EKF3's
XKV1: the mean of its north and east variances), in the *aided stretches*
only: runs of fixes no more than `MAX_FIX_GAP_S` apart, while the aircraft
flies (where the caller says when it flies: on the ground before take-off
EKF3 holds its variance otherwise: with the random-walk belief first tried,
0.8 m/sqrt(s) against 2.9 in flight on one SITL log).  The first stretch's
replay starts from the logged variance of the last row before its first
scored fix (its velocity taken as known, grown from there to the fix); a
stretch after a gap starts at its first fix from what the belief grows
over the gap from nothing, as the model's belief does (EKF3's own variance
in a gap, reset a few seconds after the fixes stop, is not the model's).
The first `SKIP_S` seconds of a stretch are not scored: on its first fixes
after a gap EKF3's variance falls by what its whole covariance says
(attitude, wind, biases).  The samples are `SAMPLE_S` block means of the
logged and of the replayed
variance at the logged rows' instants; the residual of a sample is the log
ratio of the replayed to the logged sigma.  ``q_a`` minimises the sum of
their squares, one-dimensional over ``log q_a`` (a coarse grid over the
whole range `Q_RANGE_M2_PER_S3`, then `scipy.optimize.minimize_scalar`,
bounded, around the grid's best); a fit at the range's edge is none.

**Uncertainty.** A log holds few stretches (the calibration zig-zag: two),
too few to resample stretches, and the residuals are correlated from sample
to sample (the logged sawtooth's phase, the autopilot's velocity states).
A block bootstrap sees the noise within the stretches: the samples cut in
blocks of `BLOCK_S` seconds (a block never spans two stretches), `RESAMPLES`
resamples of the blocks with replacement, the fit repeated on each, the
spread of the fitted key.  What differs between stretches (EKF3 is not the
belief: on the zig-zag the stretch after take-off fits 0.64, the one after
its gap 0.14 m/s/sqrt(s)) it does not see; each stretch is therefore also fitted alone, and the spread of
those fits over sqrt(n) is the standard error of their mean (n - 1 degrees
of freedom, itself rough for few stretches).  The SE stated is the larger
of the two.

**The belief in a gap** (``navigation.autopilot_gap_sigma_m``, docs/model.md
"The autopilot's belief in a gap"): where the fixes stop for `MIN_HOLD_GAP_S`
or longer (in the air), the autopilot's logged sigma at the end of the gap
(its last variance row before the fix that ends it) is what it believes as
the fixes return.  EKF3's is not one number (it resets its covariance in
mid-gap: 14-89 m at the ends of one route's gaps); the key is the smallest
of the log's gap ends, the slowest recovery it showed (a smaller belief
weighs the first fixes less: the model's error after the gap falls more
slowly), with each gap's figure beside it.

Everything here is a pure function of arrays
(`mavplan.formats.flight_log.PositionFixes` holds them); what the log lacks
is a `NotFitted` whose message says what.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ..formats.flight_log import PositionFixes, hold_previous
from ..model.augmented import N_BELIEF, autopilot_replay

MAX_FIX_GAP_S = 3.0  # fixes further apart than this end an aided stretch
SKIP_S = 10.0  # the first seconds of a stretch, not scored (the module docstring)
SAMPLE_S = 1.0  # the fit's samples: block means over this many seconds
MIN_SAMPLES = 5  # a stretch with fewer scored samples is not used
BLOCK_S = 10.0  # the bootstrap's blocks
RESAMPLES = 400
Q_RANGE_M2_PER_S3 = (1e-6, 1e2)  # q_a searched in this range: the key from 0.001 to 10 m/s/sqrt(s)
COARSE_POINTS = 81  # the coarse grid over log(q_a)
BOOT_HALF_WIDTH = 3.0  # the bootstrap's grid: log(q_a) within this of the fit, in steps of BOOT_STEP
BOOT_STEP = 0.005
EDGE = 0.01  # a fit within this of the range's ends (in log q_a) ran into them: not a fit
MIN_BLOCKS = 2  # fewer blocks than this: no bootstrap SE


MIN_HOLD_GAP_S = 30.0  # fixes this far apart or further: a gap whose end shows the autopilot's belief in a gap


class NotFitted(Exception):
    """The log does not hold what the fit needs; the message says what is missing."""


@dataclass(frozen=True)
class Stretch:
    """One aided stretch: its fixes, its scored samples and its own fit."""

    start_s: float  # its first scored fix (after the skip)
    end_s: float  # its last fix
    fixes: int  # all of the stretch's, the skipped ones too
    samples: int
    noise_mps_per_sqrt_s: float  # this stretch's own fit
    median_sigma_ratio: float  # replayed over logged sigma, with the flight's fit


@dataclass(frozen=True)
class BeliefFit:
    """The fit of ``autopilot_velocity_noise_mps_per_sqrt_s`` to one log (the module docstring)."""

    noise_mps_per_sqrt_s: float  # sqrt(q_a): the key
    se_mps_per_sqrt_s: float  # the larger of the two below; NaN where neither is (one stretch of one block)
    se_bootstrap_mps_per_sqrt_s: float  # block bootstrap over BLOCK_S blocks; NaN for fewer than MIN_BLOCKS
    se_stretches_mps_per_sqrt_s: float  # the stretches' own fits' spread / sqrt(n); NaN for one stretch
    stretches: tuple[Stretch, ...]
    samples: int
    rms_log_ratio: float  # rms of log(replayed / logged sigma) over the samples
    median_sigma_ratio: float  # median of replayed / logged sigma
    logged_sigma_p50_m: float  # the logged sigma over the samples, median
    skip_s: float

    @property
    def q_m2_per_s3(self) -> float:
        return self.noise_mps_per_sqrt_s ** 2

    def text(self) -> str:
        """'3.907 +- 0.779 m/s/sqrt(s) (SE)', or without an SE where the samples give none."""
        if math.isfinite(self.se_mps_per_sqrt_s):
            return f"{self.noise_mps_per_sqrt_s:.3f} +- {self.se_mps_per_sqrt_s:.3f} m/s/sqrt(s) (SE)"
        return f"{self.noise_mps_per_sqrt_s:.3f} m/s/sqrt(s) (no SE: one stretch of under {BLOCK_S * MIN_BLOCKS:g} s)"

    def as_dict(self) -> dict:
        return {"estimate": round(self.noise_mps_per_sqrt_s, 4), "se": _round(self.se_mps_per_sqrt_s),
                "se_bootstrap": _round(self.se_bootstrap_mps_per_sqrt_s),
                "se_stretches": _round(self.se_stretches_mps_per_sqrt_s),
                "q_m2_per_s3": round(self.q_m2_per_s3, 4), "stretches": len(self.stretches),
                "samples": self.samples, "rms_log_ratio": round(self.rms_log_ratio, 4),
                "median_sigma_ratio": round(self.median_sigma_ratio, 4),
                "logged_sigma_p50_m": round(self.logged_sigma_p50_m, 3), "skip_s": self.skip_s,
                "per_stretch": [{"start_s": round(s.start_s, 2), "end_s": round(s.end_s, 2), "fixes": s.fixes,
                                 "samples": s.samples, "estimate": round(s.noise_mps_per_sqrt_s, 4),
                                 "median_sigma_ratio": round(s.median_sigma_ratio, 4)} for s in self.stretches]}


def replay_variance(fix_time_s: np.ndarray, fix_accuracy_m: np.ndarray, p0_m2: float, q_m2_per_s3,
                    at_s: np.ndarray, start_s: float | None = None, after_gap_s: float | None = None) -> np.ndarray:
    """The belief's position variance ``pp`` at the instants `at_s` (>= the first fix), for each of the
    velocity random walks `q_m2_per_s3`.

    `fix_time_s` (m,) increasing [s], `fix_accuracy_m` (m,) > 0 [m]; `p0_m2` is the position variance at
    `start_s` (<= the first fix; default: just before it), the velocity known; or, with `after_gap_s`, the
    belief just before the first fix is what the model grows from nothing over a gap of that many seconds
    (as after a long gap, whatever the belief was before it).  `q_m2_per_s3` a scalar or (k,).  A fix at an
    instant of `at_s` counts at it.  Returns (k, n) [m^2] (k = 1 for a scalar q)."""
    f = np.asarray(fix_time_s, dtype=float)
    a2 = np.asarray(fix_accuracy_m, dtype=float) ** 2
    at = np.asarray(at_s, dtype=float)
    q = np.atleast_1d(np.asarray(q_m2_per_s3, dtype=float))
    if f.ndim != 1 or f.shape != a2.shape or f.size == 0:
        raise ValueError(f"fix_time_s {f.shape} and fix_accuracy_m {a2.shape} must be the same (m,), m >= 1")
    if at.ndim != 1 or (at.size and at.min() < f[0]):
        raise ValueError("at_s must be (n,) instants at or after the first fix")
    if start_s is not None and start_s > f[0]:
        raise ValueError(f"start_s {start_s} is after the first fix {f[0]}")
    if after_gap_s is None:  # p0 at start_s, the velocity known
        belief0, start = np.array([float(p0_m2), 0.0, 0.0]), f[0] if start_s is None else float(start_s)
    else:  # grown from nothing over the gap: from zero at its start
        belief0, start = np.zeros(N_BELIEF), f[0] - float(after_gap_s)
    last = np.searchsorted(f, at, side="right") - 1
    out = np.empty((q.size, at.size))
    for k in range(q.size):
        autopilot_replay(f, a2, belief0.copy(), start, float(q[k]), last, at, out[k])
    return out


def aided_stretches(fix_time_s: np.ndarray, fix_accuracy_m: np.ndarray,
                    max_gap_s: float = MAX_FIX_GAP_S) -> list[tuple[int, int]]:
    """(first, last) fix of each run of fixes with an accuracy, consecutive fixes at most `max_gap_s` apart
    (a fix of unknown accuracy ends a run: the replay could not apply it)."""
    known = np.isfinite(fix_accuracy_m) & (fix_accuracy_m > 0)
    runs: list[tuple[int, int]] = []
    start = None
    for j in range(fix_time_s.size):
        if not known[j]:
            if start is not None:
                runs.append((start, j - 1))
            start = None
            continue
        if start is None:
            start = j
        elif fix_time_s[j] - fix_time_s[j - 1] > max_gap_s:
            runs.append((start, j - 1))
            start = j
    if start is not None:
        runs.append((start, fix_time_s.size - 1))
    return runs


@dataclass(frozen=True)
class _Part:
    """One stretch's replay inputs and scored samples."""

    fix_time_s: np.ndarray
    fix_accuracy_m: np.ndarray
    p0_m2: float
    p0_time_s: float  # the logged row p0 is, the last before the first fix
    after_gap_s: float | None  # or: the replay starts at the stretch's first fix, after a gap this long
    scored_from_s: float  # the first scored fix (after the skip)
    row_time_s: np.ndarray  # the logged rows scored
    sample_of_row: np.ndarray  # their sample
    sample_time_s: np.ndarray  # each sample's start, from the replay's start
    logged_m2: np.ndarray  # each sample's mean logged variance
    fixes_total: int

    def log_ratio(self, q: np.ndarray) -> np.ndarray:
        """(k, samples): log(replayed / logged sigma) for each q."""
        rep = replay_variance(self.fix_time_s, self.fix_accuracy_m, self.p0_m2, q, self.row_time_s,
                              start_s=self.p0_time_s, after_gap_s=self.after_gap_s)
        n = self.logged_m2.size
        count = np.bincount(self.sample_of_row, minlength=n).astype(float)
        mean = np.stack([np.bincount(self.sample_of_row, r, n) for r in rep]) / count
        with np.errstate(divide="ignore", invalid="ignore"):
            return 0.5 * np.log(np.maximum(mean, 1e-300) / self.logged_m2)


def _parts(fixes: PositionFixes, skip_s: float) -> list[_Part]:
    var = 0.5 * (fixes.var_n_m2 + fixes.var_e_m2)
    good = np.isfinite(var) & (var > 0)
    t_var, var = fixes.var_time_s[good], var[good]
    parts = []
    for i0, i1 in aided_stretches(fixes.fix_time_s, fixes.fix_accuracy_m):
        f = fixes.fix_time_s[i0:i1 + 1]
        acc = fixes.fix_accuracy_m[i0:i1 + 1]
        first = int(np.searchsorted(f, f[0] + skip_s, side="left"))
        if first >= f.size:
            continue
        scored_from = f[first]
        gap = float(f[0] - fixes.fix_time_s[i0 - 1]) if i0 > 0 else None
        if gap is None:  # the first stretch: from the logged variance of the row before its first scored fix
            before = np.searchsorted(t_var, f[first], side="left") - 1
            if before < 0:
                continue
            first = int(np.searchsorted(f, t_var[before], side="right"))  # every fix after that row is replayed
            f, acc = f[first:], acc[first:]
            p0, p0_t = float(var[before]), float(t_var[before])
        else:  # after a gap: from its first fix, the belief grown over the gap
            p0, p0_t = math.nan, float(f[0])
        end = f[-1] + SAMPLE_S
        rows = (t_var >= scored_from) & (t_var < end)
        t_rows = t_var[rows]
        if t_rows.size == 0:
            continue
        sample = np.floor((t_rows - f[0]) / SAMPLE_S).astype(np.int64)
        _, sample = np.unique(sample, return_inverse=True)
        n = int(sample.max()) + 1
        if n < MIN_SAMPLES:
            continue
        count = np.bincount(sample, minlength=n).astype(float)
        logged = np.bincount(sample, var[rows], n) / count
        start_of = np.bincount(sample, t_rows - f[0], n) / count
        parts.append(_Part(f, acc, p0, p0_t, gap, float(scored_from), t_rows, sample, start_of, logged, i1 - i0 + 1))
    return parts


def _fit(parts: list[_Part]) -> float:
    """log(q_a) minimising the sum of squared log ratios over `parts`: a coarse grid, then bounded Brent."""
    lo, hi = math.log(Q_RANGE_M2_PER_S3[0]), math.log(Q_RANGE_M2_PER_S3[1])
    grid = np.linspace(lo, hi, COARSE_POINTS)
    cost = sum(np.sum(p.log_ratio(np.exp(grid)) ** 2, axis=1) for p in parts)
    k = int(np.argmin(cost))
    step = grid[1] - grid[0]

    def objective(x: float) -> float:
        return float(sum(np.sum(p.log_ratio(np.exp([x])) ** 2) for p in parts))

    res = minimize_scalar(objective, bounds=(max(lo, grid[k] - step), min(hi, grid[k] + step)), method="bounded",
                          options={"xatol": 1e-5})
    return float(res.x)


def fit_autopilot_noise(fixes: PositionFixes, skip_s: float = SKIP_S, rng: np.random.Generator | None = None,
                        flying: tuple[np.ndarray, np.ndarray] | None = None) -> BeliefFit:
    """Fit ``autopilot_velocity_noise_mps_per_sqrt_s`` to a log's variances and fixes (the module docstring).

    `rng` draws the bootstrap's resamples (default: seeded, so the SE is reproducible).  `flying`:
    (time_s (N,) increasing, airborne (N,) bool): only the fixes while airborne count (a stretch starts
    again at the first fix in the air); None: all of them."""
    if not skip_s >= 0:
        raise ValueError(f"skip_s must be >= 0, got {skip_s}")
    if flying is not None:
        acc = np.where(_in_the_air(fixes.fix_time_s, flying), fixes.fix_accuracy_m, np.nan)  # a fix on the ground: a break, as an unknown one
        fixes = PositionFixes(fixes.var_time_s, fixes.var_n_m2, fixes.var_e_m2, fixes.fix_time_s, acc,
                              fixes.missing)
    if fixes.missing:
        raise NotFitted(f"the log holds {fixes.missing}")
    if fixes.var_time_s.size == 0:
        raise NotFitted("the log holds no position variances of the autopilot")
    if not np.isfinite(fixes.fix_accuracy_m).any():
        raise NotFitted("the log holds no fix with its accuracy")
    parts = _parts(fixes, skip_s)
    if not parts:
        raise NotFitted(f"no aided stretch holds {MIN_SAMPLES} s of fixes (no more than {MAX_FIX_GAP_S:g} s "
                        f"apart) after its first {skip_s:g} s")
    x = _fit(parts)
    lo, hi = (math.log(q) for q in Q_RANGE_M2_PER_S3)
    if min(x - lo, hi - x) < EDGE:
        raise NotFitted(f"the fit ran to the edge of its range ({math.exp(x / 2.0):.3g} m/s/sqrt(s)): the logged "
                        "variance does not behave as the belief does")
    r = np.concatenate([p.log_ratio(np.exp([x]))[0] for p in parts])
    logged_sigma = np.sqrt(np.concatenate([p.logged_m2 for p in parts]))
    stretches = []
    for p in parts:
        own = _fit([p])
        stretches.append(Stretch(p.scored_from_s, float(p.fix_time_s[-1]), p.fixes_total,
                                 int(p.logged_m2.size), math.exp(own / 2.0),
                                 float(np.median(np.exp(p.log_ratio(np.exp([x]))[0])))))
    se_boot = _bootstrap_se(parts, x, rng if rng is not None else np.random.default_rng(0))
    own_fits = np.array([s.noise_mps_per_sqrt_s for s in stretches])
    se_between = float(np.std(own_fits, ddof=1) / math.sqrt(own_fits.size)) if own_fits.size >= 2 else math.nan
    se = float(np.nanmax([se_boot, se_between])) if np.isfinite([se_boot, se_between]).any() else math.nan
    return BeliefFit(noise_mps_per_sqrt_s=math.exp(x / 2.0), se_mps_per_sqrt_s=se, se_bootstrap_mps_per_sqrt_s=se_boot,
                     se_stretches_mps_per_sqrt_s=se_between, stretches=tuple(stretches),
                     samples=int(r.size), rms_log_ratio=math.sqrt(float(np.mean(r ** 2))),
                     median_sigma_ratio=float(np.median(np.exp(r))),
                     logged_sigma_p50_m=float(np.median(logged_sigma)), skip_s=float(skip_s))


def _in_the_air(t_s: np.ndarray, flying: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Whether the aircraft flew at each of the instants `t_s`, by `flying` (time_s (N,) increasing, airborne
    (N,) bool: the last row at or before each instant; before the first, not); all True without it."""
    if flying is None:
        return np.ones(np.shape(t_s), dtype=bool)
    t_fly, airborne = flying
    if t_fly.shape != airborne.shape or t_fly.ndim != 1:
        raise ValueError(f"flying: time_s {t_fly.shape} and airborne {airborne.shape} must be the same (N,)")
    return hold_previous(t_s, t_fly, np.asarray(airborne, dtype=bool), False)


def _bootstrap_se(parts: list[_Part], x: float, rng: np.random.Generator) -> float:
    """The SE of sqrt(q_a) by a block bootstrap over BLOCK_S blocks of the samples (the module docstring)."""
    grid = np.arange(x - BOOT_HALF_WIDTH, x + BOOT_HALF_WIDTH + BOOT_STEP / 2, BOOT_STEP)
    r2 = np.concatenate([p.log_ratio(np.exp(grid)) for p in parts], axis=1) ** 2  # (grid, samples)
    block = np.concatenate([np.floor(p.sample_time_s / BLOCK_S).astype(np.int64) + 100_000 * i
                            for i, p in enumerate(parts)])
    _, block = np.unique(block, return_inverse=True)
    nb = int(block.max()) + 1
    if nb < MIN_BLOCKS:
        return math.nan
    counts = rng.multinomial(nb, np.full(nb, 1.0 / nb), size=RESAMPLES).astype(float)  # (RESAMPLES, nb)
    cost = counts[:, block] @ r2.T  # (RESAMPLES, grid)
    k = np.clip(np.argmin(cost, axis=1), 1, grid.size - 2)
    rows = np.arange(RESAMPLES)
    c0, c1, c2 = cost[rows, k - 1], cost[rows, k], cost[rows, k + 1]
    curv = c0 - 2.0 * c1 + c2
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(curv > 0, 0.5 * (c0 - c2) / curv, 0.0)
    xb = grid[k] + np.clip(shift, -1.0, 1.0) * BOOT_STEP
    return float(np.std(np.exp(xb / 2.0), ddof=1))


def _round(x: float, digits: int = 4) -> float | None:
    return round(float(x), digits) if math.isfinite(x) else None


@dataclass(frozen=True)
class GapHold:
    """The fit of ``autopilot_gap_sigma_m`` to one log (the module docstring)."""

    sigma_m: float  # the key: the smallest of the gap ends' sigmas
    gap_end_sigma_m: tuple[float, ...]  # the autopilot's logged sigma at each gap's end, in time order
    gap_start_s: tuple[float, ...]  # each gap's last fix before it
    gap_s: tuple[float, ...]  # each gap's length

    def text(self) -> str:
        ends = ", ".join(f"{s:.1f}" for s in self.gap_end_sigma_m)
        return f"{self.sigma_m:.1f} m, the smallest of {len(self.gap_s)} gap ends ({ends} m)"

    def as_dict(self) -> dict:
        return {"estimate": round(self.sigma_m, 2), "rule": "smallest gap end",
                "per_gap": [{"start_s": round(t, 2), "gap_s": round(g, 2), "end_sigma_m": round(s, 2)}
                            for t, g, s in zip(self.gap_start_s, self.gap_s, self.gap_end_sigma_m)]}


def fit_gap_hold(fixes: PositionFixes, flying: tuple[np.ndarray, np.ndarray] | None = None,
                 min_gap_s: float = MIN_HOLD_GAP_S) -> GapHold:
    """Fit ``autopilot_gap_sigma_m`` to a log's variances and fixes (the module docstring): the smallest
    sigma the autopilot logged at the end of a gap of `min_gap_s` or more between fixes with an accuracy.
    `flying` as for `fit_autopilot_noise`: a gap counts when both its fixes are in the air."""
    if not min_gap_s > 0:
        raise ValueError(f"min_gap_s must be > 0, got {min_gap_s}")
    if fixes.missing:
        raise NotFitted(f"the log holds {fixes.missing}")
    var = 0.5 * (fixes.var_n_m2 + fixes.var_e_m2)
    good = np.isfinite(var) & (var >= 0)
    t_var, var = fixes.var_time_s[good], var[good]
    known = np.isfinite(fixes.fix_accuracy_m) & (fixes.fix_accuracy_m > 0)
    t_fix = fixes.fix_time_s[known]
    in_air = _in_the_air(t_fix, flying)
    starts, lengths, ends = [], [], []
    for j in np.flatnonzero(np.diff(t_fix) >= min_gap_s):
        if not (in_air[j] and in_air[j + 1]):
            continue
        row = int(np.searchsorted(t_var, t_fix[j + 1], side="left")) - 1  # the last row before the fix
        if row < 0 or t_var[row] <= t_fix[j]:
            continue  # no variance logged inside the gap
        starts.append(float(t_fix[j]))
        lengths.append(float(t_fix[j + 1] - t_fix[j]))
        ends.append(math.sqrt(float(var[row])))
    if not ends:
        raise NotFitted(f"no gap of {min_gap_s:g} s or more between fixes in the air, with the autopilot's "
                        "variance logged in it")
    return GapHold(sigma_m=min(ends), gap_end_sigma_m=tuple(ends), gap_start_s=tuple(starts),
                   gap_s=tuple(lengths))
