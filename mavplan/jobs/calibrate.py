"""The navigation error sources of an airframe fitted from one flight log: wind, airspeed scale, heading bias.

The vehicle's estimator dead-reckons on its *air velocity* ``a`` (its
airspeed along its heading: ``a = v_est - W_est``, its ground velocity less
its wind).  The aircraft truly moves through the air at ``(1 + k) R(b) a``
and with the true wind ``W``:

    v_ref = W + (1 + k) R(b) a = W + p a + q J a,     p = (1 + k) cos b,  q = -(1 + k) sin b

with ``k`` the airspeed scale error (true airspeed = (1 + k) x believed),
``b`` the heading bias (true compass heading = believed + b, clockwise
positive), ``R(b)`` the clockwise rotation by ``b`` and ``J`` the
anticlockwise quarter turn in the east/north frame.  The relation is
linear in ``(W_e, W_n, p, q)``, so the fit is an ordinary least-squares
fit, exact (no small-angle step): ``1 + k = |(p, q)|``, ``b = atan2(-q, p)``.

**Where.** In the windows where position aiding was withheld (the log's
GPS had no fix): there the estimator's velocity is pure dead reckoning and
its position error grows at ``v_est - v_ref = (W_est - W) - k a + b J a``
(to first order), which is what the planner's model must bound.  Rows whose
air speed is not the measured airspeed (ratio outside 0.7-1.6: the
estimator lost its wind, e.g. after a velocity reset) are left out.  Inside
a window only the *steady* seconds count (turn rate under
`MAX_TURN_RATE_DEG_S`: in a turn the estimator's and the reference's rows,
logged at different instants, and the sideslip disagree), averaged over
`SAMPLE_S` blocks, in *legs* (runs of steady seconds).  ``W`` is one
steady wind over the flight: the legs must point in at least
`MIN_HEADINGS` headings `MIN_HEADING_SEPARATION_DEG` apart, or wind, scale
and heading cannot be told apart (a wind and a scale error look alike on
one heading; two headings fit any of them exactly).

**Uncertainty.** The residuals are not independent from second to second:
what the model leaves out (the estimator's heading error changes with the
heading, its airspeed lags) is nearly constant along a leg.  The fit is
therefore made on the legs' means (two equations per leg; along a straight
leg ``a`` hardly changes, so nothing is lost), and its covariance is the
classical one with the residual variance on ``2 G - 4`` degrees of freedom
(G legs): exact for errors constant per leg and independent between legs.
The standard errors of ``k`` and ``b`` follow by the delta method.  A
flight of few legs has wide standard errors, honestly.

**From one flight to a sigma.** One flight shows one draw of ``k`` and
``b``: the airframe's.  The planner's model draws ``k ~ N(0, sigma^2)``;
the rule `sigma_rule` writes ``sigma = |estimate| + 2 SE`` (`SIGMA_SE_FACTOR`),
so that with ~97.5% confidence the airframe's own error is within the
model's 1 sigma (docs/calibrate.md says why and what else it could be).

**The wind-estimate error** (`wind_error_sigma_mps`, docs/model.md: estimated
wind minus true wind) is measured where the dead reckoning starts: the
estimator's wind at each window (ArduPilot's EKF3 holds it while it has no
aiding) less the fitted true wind; the key is its rms per axis over the
windows, plus 2 standard errors of the fitted wind.  It carries the part
of ``k`` and ``b`` the estimator absorbed into its wind while it had fixes
(the model counts those again in ``k`` and ``b``: on the safe side).

**Random walks** (`wind_error_noise_mps_per_sqrt_s`, and the model's
`speed_noise_m_per_sqrt_s` / `gyro_noise_deg_per_sqrt_s`) are read off the
residuals along each leg: a random walk of the wind makes the residual's
structure function ``D(tau) = mean |r(t + tau) - r(t)|^2 / 2`` grow as
``q^2 tau`` on both axes; a heading random walk only across the track;
white speed noise makes the along-track residual integrate to a position
random walk of density ``T Var(mean over T)``.  Each is *determined* only
when its estimate is more than 2 standard errors above 0 (jackknife over
the legs); otherwise the key is written as 0 (the wind's random walk) or
left to the scenario (speed, gyro), and the report says so.

**The autopilot's fix gain** (`autopilot_velocity_noise_mps_per_sqrt_s`) is
fitted from the same log where it holds the autopilot's position variances
and the fixes' accuracy (`mavplan.jobs.autopilot_belief`: in the aided
stretches, not the windows); where it does not, the key is left out with a
note, and the rest is fitted as ever.  With it the block says
``fixes: gps_input``, which the key needs.  Beside it, from the same rows,
its belief in a gap (`autopilot_gap_sigma_m`: the smallest sigma the
autopilot logged at the end of a gap in the fixes; left out, with a note,
where the log has no such gap).

Everything here is a pure function of a `mavplan.formats.flight_log.FlightLog`;
the errors are `CalibrationError` (exit 3: the log does not hold what the
fit needs, and the message says what is missing).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..common.errors import MissionFormatError
from ..common.textfile import quote_untrusted
from ..formats.dataflash import read_dataflash_flight
from ..formats.flight_log import FlightLog
from ..formats.tlog import read_tlog_flight
from .autopilot_belief import BeliefFit, GapHold, NotFitted, fit_autopilot_noise, fit_gap_hold

SAMPLE_S = 1.0  # the fit's samples: block means over this many seconds
MIN_WINDOW_S = 30.0  # a window without aiding shorter than this is not used
MIN_LEG_S = 15.0  # a steady run shorter than this is not a leg
MAX_TURN_RATE_DEG_S = 2.0  # steadier than this counts as straight flight
MAX_ROW_GAP_S = 1.0  # rows further apart than this split a window (the log lost rows)
MIN_AIRSPEED_MPS = 6.0  # below this (and below AIRBORNE_FRACTION of cruise) the aircraft is not flying
AIRBORNE_FRACTION = 0.6
MIN_HEADINGS = 3
MIN_HEADING_SEPARATION_DEG = 20.0
SIGMA_SE_FACTOR = 2.0
# the estimator's air speed over the measured (equivalent) airspeed: EAS2TAS and a scale error, not more
MIN_AIR_RATIO, MAX_AIR_RATIO = 0.7, 1.6
RANDOM_WALK_BLOCK_S = 30.0  # T of the speed noise's position random walk
RANDOM_WALK_LAGS_S = (5.0, 10.0, 20.0, 30.0, 45.0)  # tau of the structure functions
DETERMINED_SE = 2.0  # a random walk counts when its estimate is this many SE above 0


class CalibrationError(MissionFormatError):
    """The log does not hold what the fit needs (exit 3); the message says what is missing."""


@dataclass(frozen=True)
class Estimate:
    """A fitted value, its standard error, and the sigma written for the planner (NaN where none)."""

    value: float
    se: float
    sigma: float = math.nan
    determined: bool = True

    def as_dict(self, digits: int = 5) -> dict:
        d = {"estimate": _round(self.value, digits), "se": _round(self.se, digits)}
        if math.isfinite(self.sigma):
            d["sigma"] = _round(self.sigma, digits)
        d["determined"] = bool(self.determined)
        return d


@dataclass(frozen=True)
class Window:
    """A stretch of flight without position aiding, and what it showed."""

    start_s: float
    end_s: float
    legs: int
    wind_error_en_mps: tuple[float, float]  # the estimator's wind less the fitted true wind, over the window
    drift_m: float  # |integral of (v_est - v_ref)|: how far the estimate moved off the truth in the window


@dataclass(frozen=True)
class Leg:
    """A steady run of a window: where the fit's samples come from."""

    window: int
    start_s: float
    end_s: float
    heading_deg: float  # the estimator's air velocity's compass direction, mean


@dataclass(frozen=True)
class Calibration:
    """The fit of one flight (the module docstring)."""

    log: str
    reference: str
    aiding: str
    windows: tuple[Window, ...]
    legs: tuple[Leg, ...]
    samples: int
    wind_en_mps: tuple[float, float]  # the fitted true wind, where the air goes
    wind_se_mps: float  # per axis, the larger
    airspeed_scale: Estimate  # k
    heading_bias_deg: Estimate  # b, compass sense
    wind_error: Estimate  # rms per axis over the windows; sigma = the key
    wind_error_noise: Estimate  # [m/s/sqrt(s)]
    speed_noise: Estimate  # [m/sqrt(s)]
    gyro_noise: Estimate  # [deg/sqrt(s)]
    residual_rms_mps: float
    airspeed_mps: float  # mean of the estimator's air speed over the fit's samples
    # b's check, where the reference has a heading (a simulator's): the reference's yaw less the estimator's,
    # mean over the legs (each leg's mean, as the fit weighs them) [deg]; NaN without one
    logged_heading_bias_deg: float = math.nan
    # the autopilot's fix gain (mavplan.jobs.autopilot_belief), or None and why not
    autopilot_noise: BeliefFit | None = None
    autopilot_noise_note: str = ""
    # its belief in a gap (mavplan.jobs.autopilot_belief.fit_gap_hold), or None and why not
    gap_hold: GapHold | None = None
    gap_hold_note: str = ""

    def navigation(self) -> dict[str, float | str]:
        """The scenario's ``navigation:`` keys this fit sets (the model's key names), sigmas rounded up; the
        autopilot's noise is its estimate (a property of the autopilot's filter, not a spread to cover), with
        ``fixes: gps_input`` (the key needs it) unless the block chose its fixes already."""
        out: dict[str, float | str] = {
            "wind_error_sigma_mps": _ceil(self.wind_error.sigma, 3),
            "wind_error_noise_mps_per_sqrt_s": _ceil(self.wind_error_noise.value, 4)
            if self.wind_error_noise.determined else 0.0,
            "airspeed_scale_sigma": _ceil(self.airspeed_scale.sigma, 4),
            "heading_bias_sigma_deg": _ceil(self.heading_bias_deg.sigma, 2)}
        if self.speed_noise.determined:
            out["speed_noise_m_per_sqrt_s"] = _ceil(self.speed_noise.value, 3)
        if self.gyro_noise.determined:
            out["gyro_noise_deg_per_sqrt_s"] = _ceil(self.gyro_noise.value, 4)
        if self.autopilot_noise is not None:
            out["autopilot_velocity_noise_mps_per_sqrt_s"] = round(self.autopilot_noise.noise_mps_per_sqrt_s, 3)
            if self.gap_hold is not None:  # rounded down: a smaller hold is the cautious side
                out["autopilot_gap_sigma_m"] = max(math.floor(self.gap_hold.sigma_m * 10.0) / 10.0, 0.1)
            out.setdefault("fixes", "gps_input")
        return out

    def as_dict(self) -> dict:
        we, wn = self.wind_en_mps
        return {
            "log": self.log, "reference": self.reference, "aiding": self.aiding,
            "windows": [{"start_s": round(w.start_s, 2), "end_s": round(w.end_s, 2),
                         "duration_s": round(w.end_s - w.start_s, 2), "legs": w.legs,
                         "wind_error_east_mps": _round(w.wind_error_en_mps[0], 3),
                         "wind_error_north_mps": _round(w.wind_error_en_mps[1], 3),
                         "drift_m": _round(w.drift_m, 1)} for w in self.windows],
            "legs": [{"window": g.window, "start_s": round(g.start_s, 2), "end_s": round(g.end_s, 2),
                      "heading_deg": round(g.heading_deg, 1)} for g in self.legs],
            "samples": self.samples,
            "seconds_without_aiding": round(sum(w.end_s - w.start_s for w in self.windows), 1),
            "airspeed_mps": _round(self.airspeed_mps, 2),
            "wind": {"east_mps": _round(we, 3), "north_mps": _round(wn, 3), "se_mps": _round(self.wind_se_mps, 3),
                     "speed_mps": _round(math.hypot(we, wn), 3), "from_deg": _round(wind_from_deg(we, wn), 1)},
            "airspeed_scale": self.airspeed_scale.as_dict(),
            "heading_bias_deg": self.heading_bias_deg.as_dict(3),
            "logged_heading_bias_deg": _round(self.logged_heading_bias_deg, 3),
            "wind_error_mps": self.wind_error.as_dict(3),
            "wind_error_noise_mps_per_sqrt_s": self.wind_error_noise.as_dict(4),
            "speed_noise_m_per_sqrt_s": self.speed_noise.as_dict(4),
            "gyro_noise_deg_per_sqrt_s": self.gyro_noise.as_dict(4),
            "residual_rms_mps": _round(self.residual_rms_mps, 3),
            "autopilot_velocity_noise_mps_per_sqrt_s": dict(self.autopilot_noise.as_dict(), fitted=True)
            if self.autopilot_noise is not None else {"fitted": False, "note": self.autopilot_noise_note},
            "autopilot_gap_sigma_m": dict(self.gap_hold.as_dict(), fitted=True)
            if self.gap_hold is not None else {"fitted": False, "note": self.gap_hold_note},
            "navigation": self.navigation(),
        }


def read_flight_log(path) -> FlightLog:
    """The flight in `path`: a telemetry log (.tlog) or a DataFlash log (anything else: .bin, .BIN, a logs/
    folder; the reader checks its first bytes)."""
    p = os.fspath(path)
    return read_tlog_flight(p) if p.lower().endswith(".tlog") else read_dataflash_flight(p)


def navigation_yaml(cal: Calibration) -> str:
    """The ``navigation:`` block of `cal` as YAML text, with the fit's figures in comments."""
    d = cal.as_dict()
    k, b, we = cal.airspeed_scale, cal.heading_bias_deg, cal.wind_error
    w = d["wind"]
    lines = [
        f"# mavplan calibrate: the navigation error sources of {quote_untrusted(os.path.basename(cal.log))}",
        f"# reference: {cal.reference}; aiding: {cal.aiding}",
        f"# {len(cal.windows)} windows without aiding ({d['seconds_without_aiding']:.0f} s), {len(cal.legs)} straight "
        f"legs, headings {', '.join(str(round(g['heading_deg'])) for g in d['legs'])} deg",
        f"# true wind {w['speed_mps']:.2f} m/s from {w['from_deg']:.0f} deg (SE {w['se_mps']:.2f} m/s per axis)",
        f"# airspeed scale k = {k.value:+.4f} +- {k.se:.4f} (SE): sigma = |k| + 2 SE",
        f"# heading bias b = {b.value:+.2f} +- {b.se:.2f} deg (SE, true minus believed, clockwise): "
        "sigma = |b| + 2 SE",
        f"# wind-estimate error {we.value:.3f} m/s rms per axis at the windows: sigma = rms + 2 SE of the wind",
    ]
    if math.isfinite(cal.logged_heading_bias_deg):
        lines.insert(-1, f"# the log's own heading error on the legs (reference yaw less the estimator's): "
                         f"{cal.logged_heading_bias_deg:+.2f} deg")
    for key, e in (("wind_error_noise_mps_per_sqrt_s", cal.wind_error_noise),
                   ("speed_noise_m_per_sqrt_s", cal.speed_noise), ("gyro_noise_deg_per_sqrt_s", cal.gyro_noise)):
        if not e.determined:
            what = "0 (written as 0)" if key.startswith("wind") else "left to the scenario"
            lines.append(f"# {key}: not determined by this flight: {what}")
    ap = cal.autopilot_noise
    if ap is not None:
        lines.append(f"# autopilot's fix gain: its belief replayed on {len(ap.stretches)} aided stretches "
                     f"({ap.samples} s): {ap.text()}, replayed/logged sigma median {ap.median_sigma_ratio:.3f}, "
                     f"rms log ratio {ap.rms_log_ratio:.3f}")
    else:
        lines.append(f"# autopilot_velocity_noise_mps_per_sqrt_s: not fitted: {cal.autopilot_noise_note}")
    if cal.gap_hold is not None:
        lines.append(f"# autopilot's belief in a gap: {cal.gap_hold.text()}")
    elif ap is not None:
        lines.append(f"# autopilot_gap_sigma_m: not fitted: {cal.gap_hold_note}")
    lines.append("# Put these keys in a scenario's navigation: block; its other keys (the bound, dt_s, ...) stay.")
    lines.append("navigation:")
    lines += [f"  {key}: {value:g}" if isinstance(value, float) else f"  {key}: {value}"
              for key, value in cal.navigation().items()]
    return "\n".join(lines) + "\n"


def sigma_rule(estimate: float, se: float) -> float:
    """The sigma written for a constant of the airframe seen once: |estimate| + SIGMA_SE_FACTOR x SE."""
    return abs(estimate) + SIGMA_SE_FACTOR * se


def wind_from_deg(east_mps: float, north_mps: float) -> float:
    """The compass direction a wind (where the air goes: east, north) blows FROM, in [0, 360)."""
    if east_mps == 0.0 and north_mps == 0.0:
        return 0.0
    return math.degrees(math.atan2(-east_mps, -north_mps)) % 360.0


def calibrate(log: FlightLog, min_window_s: float = MIN_WINDOW_S) -> Calibration:
    """Fit wind, airspeed scale and heading bias (and the random walks) to the windows without aiding of `log`."""
    if not min_window_s > 0:
        raise ValueError(f"min_window_s must be > 0, got {min_window_s}")
    q = quote_untrusted(log.path)
    airborne = airborne_mask(log.airspeed_mps)
    if not airborne.any():
        raise CalibrationError(f"{q}: the aircraft never flew in this log (its airspeed never passed "
                               f"{MIN_AIRSPEED_MPS:g} m/s): nothing to calibrate")
    have_ref = np.all(np.isfinite(log.ref_vel_en), axis=1)
    if not (have_ref & airborne).any():
        raise CalibrationError(f"{q}: the reference ({log.reference}) has no rows while the aircraft flew")
    air_speed = np.hypot(*(log.ekf_vel_en - log.ekf_wind_en).T)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = air_speed / log.airspeed_mps
    on_airspeed = (ratio >= MIN_AIR_RATIO) & (ratio <= MAX_AIR_RATIO)
    free = airborne & have_ref & ~log.aided
    if free.any() and not (free & on_airspeed).any():
        raise CalibrationError(f"{q}: in the windows without aiding the estimator's air velocity (its velocity "
                               "less its wind) is not its airspeed (ratio outside "
                               f"{MIN_AIR_RATIO:g}-{MAX_AIR_RATIO:g}): it was not dead-reckoning on airspeed")
    free &= on_airspeed
    if not free.any():
        raise CalibrationError(f"{q}: no window without position aiding: {log.aiding} held all through the "
                               "flight, so its dead reckoning was never seen (fly with gaps in the fixes, e.g. "
                               "mavplan fly with tower fixes)")
    spans = windows_of(log.time_s, free, min_window_s)
    if not spans:
        longest = max((log.time_s[j] - log.time_s[i] for i, j in windows_of_index(log.time_s, free)), default=0.0)
        raise CalibrationError(f"{q}: every window without position aiding is too short: the longest is "
                               f"{longest:.1f} s, the fit needs {min_window_s:g} s or more (min_window_s)",
                               terms=("min_window_s",))
    samples = sample_windows(log, spans)
    if not samples.legs:
        raise CalibrationError(f"{q}: the windows without aiding hold no straight leg of {MIN_LEG_S:g} s or more "
                               f"(turn rate under {MAX_TURN_RATE_DEG_S:g} deg/s)")
    headings = distinct_headings([g.heading_deg for g in samples.legs])
    if len(headings) < MIN_HEADINGS or len(samples.legs) < MIN_HEADINGS:
        seen = ", ".join(f"{h:.0f}" for h in sorted(g.heading_deg for g in samples.legs))
        raise CalibrationError(f"{q}: the windows without aiding hold straight legs in {len(headings)} heading(s) "
                               f"({seen} deg): wind, airspeed scale and heading bias come apart only over legs in "
                               f"at least {MIN_HEADINGS} headings {MIN_HEADING_SEPARATION_DEG:g} deg apart (fly a "
                               "zig-zag or a box: missions/calibration_zigzag.yaml)")
    theta, cov, resid = fit_air_data(samples.ref_vel, samples.air_vel, samples.leg_of)
    k, b_deg, grad_k, grad_b = scale_and_heading(theta)
    k_se = math.sqrt(max(float(grad_k @ cov @ grad_k), 0.0))
    b_se = math.sqrt(max(float(grad_b @ cov @ grad_b), 0.0))
    wind = theta[:2]
    wind_se = math.sqrt(max(float(np.max(np.diag(cov)[:2])), 0.0))
    windows = []
    errors = []
    for j, (i0, i1) in enumerate(spans):
        sl = slice(i0, i1 + 1)
        err = log.ekf_wind_en[sl].mean(axis=0) - wind
        errors.append(err)
        dt = np.diff(log.time_s[sl])
        dv = (log.ekf_vel_en[sl] - log.ref_vel_en[sl])
        drift = np.sum(0.5 * (dv[1:] + dv[:-1]) * dt[:, None], axis=0)
        windows.append(Window(float(log.time_s[i0]), float(log.time_s[i1]),
                              sum(1 for g in samples.legs if g.window == j),
                              (float(err[0]), float(err[1])), float(np.hypot(*drift))))
    errors_arr = np.asarray(errors)
    rms = math.sqrt(float(np.mean(errors_arr ** 2)))  # per axis
    wind_error = Estimate(rms, wind_se, rms + SIGMA_SE_FACTOR * wind_se)
    speed = float(np.mean(np.hypot(samples.air_vel[:, 0], samples.air_vel[:, 1])))
    walk, speed_noise, gyro = random_walks(resid, samples.air_vel, samples.leg_of, speed)
    belief, belief_note = autopilot_belief(log)
    hold, hold_note = gap_hold(log)
    return Calibration(
        log=log.path, reference=log.reference, aiding=log.aiding, windows=tuple(windows),
        legs=tuple(samples.legs), samples=int(samples.ref_vel.shape[0]),
        wind_en_mps=(float(wind[0]), float(wind[1])), wind_se_mps=wind_se,
        airspeed_scale=Estimate(k, k_se, sigma_rule(k, k_se)),
        heading_bias_deg=Estimate(b_deg, b_se, sigma_rule(b_deg, b_se)),
        wind_error=wind_error, wind_error_noise=walk, speed_noise=speed_noise, gyro_noise=gyro,
        residual_rms_mps=math.sqrt(float(np.mean(resid ** 2))), airspeed_mps=speed,
        logged_heading_bias_deg=logged_heading_bias_deg(log, samples.legs),
        autopilot_noise=belief, autopilot_noise_note=belief_note, gap_hold=hold, gap_hold_note=hold_note)


def autopilot_belief(log: FlightLog) -> tuple[BeliefFit | None, str]:
    """The autopilot's fix gain fitted to `log` (mavplan.jobs.autopilot_belief), or (None, why not)."""
    if log.fixes is None:
        return None, ("a telemetry log holds no autopilot position variances in m^2 (fit EKF3's XKV1 from the "
                      "DataFlash log)")
    try:
        return fit_autopilot_noise(log.fixes, flying=(log.time_s, airborne_mask(log.airspeed_mps))), ""
    except NotFitted as exc:
        return None, str(exc)


def gap_hold(log: FlightLog) -> tuple[GapHold | None, str]:
    """The autopilot's belief in a gap fitted to `log` (mavplan.jobs.autopilot_belief.fit_gap_hold), or
    (None, why not)."""
    if log.fixes is None:
        return None, "a telemetry log holds no autopilot position variances in m^2"
    try:
        return fit_gap_hold(log.fixes, flying=(log.time_s, airborne_mask(log.airspeed_mps))), ""
    except NotFitted as exc:
        return None, str(exc)


def logged_heading_bias_deg(log: FlightLog, legs: Sequence[Leg]) -> float:
    """The heading bias the log itself shows: its reference's yaw less the estimator's (true minus believed,
    clockwise, wrapped to +-180), the mean of each leg's mean; NaN where no leg has a reference yaw.

    Independent of the fit's ``b`` (which comes from the velocities alone): the two agree when the
    estimator's heading error is what turns its dead reckoning, which is what `calibrate` assumes."""
    diff = (log.ref_yaw_deg - log.ekf_yaw_deg + 180.0) % 360.0 - 180.0
    means = []
    for g in legs:
        on = (log.time_s >= g.start_s) & (log.time_s <= g.end_s) & np.isfinite(diff)
        if on.any():
            means.append(float(np.mean(diff[on])))
    return float(np.mean(means)) if means else math.nan


def airborne_mask(airspeed_mps: np.ndarray) -> np.ndarray:
    """Rows where the aircraft flies: airspeed over MIN_AIRSPEED_MPS and over AIRBORNE_FRACTION of its cruise
    (the 90th percentile of the log's airspeed)."""
    ok = np.isfinite(airspeed_mps)
    if not ok.any():
        return ok
    cruise = float(np.percentile(airspeed_mps[ok], 90.0))
    with np.errstate(invalid="ignore"):
        return ok & (airspeed_mps >= max(MIN_AIRSPEED_MPS, AIRBORNE_FRACTION * cruise))


def windows_of_index(time_s: np.ndarray, mask: np.ndarray, max_gap_s: float = MAX_ROW_GAP_S) -> list[tuple[int, int]]:
    """(first, last) row of each run of `mask`, runs split where rows are more than `max_gap_s` apart."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero((np.diff(idx) > 1) | (np.diff(time_s[idx]) > max_gap_s)) + 1
    return [(int(r[0]), int(r[-1])) for r in np.split(idx, breaks)]


def windows_of(time_s: np.ndarray, mask: np.ndarray, min_window_s: float) -> list[tuple[int, int]]:
    """The runs of `windows_of_index` that last at least `min_window_s`."""
    return [(i, j) for i, j in windows_of_index(time_s, mask) if time_s[j] - time_s[i] >= min_window_s]


@dataclass(frozen=True)
class Samples:
    """The fit's samples: block means of the steady seconds of each window."""

    ref_vel: np.ndarray  # (n, 2)
    air_vel: np.ndarray  # (n, 2)
    leg_of: np.ndarray  # (n,) index into legs
    legs: list[Leg]


def sample_windows(log: FlightLog, spans: list[tuple[int, int]]) -> Samples:
    """Block means (SAMPLE_S) of reference and air velocity over the steady legs of each window."""
    air = log.ekf_vel_en - log.ekf_wind_en
    ref_out, air_out, leg_of, legs = [], [], [], []
    for j, (i0, i1) in enumerate(spans):
        t = log.time_s[i0:i1 + 1]
        a = air[i0:i1 + 1]
        v = log.ref_vel_en[i0:i1 + 1]
        block = np.floor((t - t[0]) / SAMPLE_S).astype(np.int64)
        nb = int(block[-1]) + 1
        count = np.bincount(block, minlength=nb).astype(float)
        has = count > 0
        a_b, v_b = _block_sum(block, a, nb)[has] / count[has, None], _block_sum(block, v, nb)[has] / count[has, None]
        t_b = np.bincount(block, t, nb)[has] / count[has]
        heading = np.degrees(np.unwrap(np.arctan2(a_b[:, 0], a_b[:, 1])))
        rate = np.abs(np.gradient(heading, t_b)) if t_b.size >= 2 else np.zeros(t_b.shape)
        steady = rate <= MAX_TURN_RATE_DEG_S
        for r0, r1 in windows_of_index(t_b, steady, 1.5 * SAMPLE_S):
            if t_b[r1] - t_b[r0] < MIN_LEG_S:
                continue
            sl = slice(r0, r1 + 1)
            mean_dir = a_b[sl].mean(axis=0)
            legs.append(Leg(j, float(t_b[r0]), float(t_b[r1]),
                            float(math.degrees(math.atan2(mean_dir[0], mean_dir[1])) % 360.0)))
            ref_out.append(v_b[sl])
            air_out.append(a_b[sl])
            leg_of.append(np.full(r1 - r0 + 1, len(legs) - 1))
    if not legs:
        return Samples(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=np.int64), [])
    return Samples(np.concatenate(ref_out), np.concatenate(air_out), np.concatenate(leg_of), legs)


def _block_sum(block: np.ndarray, x: np.ndarray, nb: int) -> np.ndarray:
    """(nb, 2) sums of the rows of `x` (n, 2) per block number."""
    return np.stack([np.bincount(block, x[:, c], nb) for c in range(2)], axis=1)


def distinct_headings(headings_deg: list[float], separation_deg: float = MIN_HEADING_SEPARATION_DEG) -> list[float]:
    """A greedy set of the headings at least `separation_deg` apart from each other (on the circle)."""
    kept: list[float] = []
    for h in sorted(headings_deg):
        if all(abs((h - k + 180.0) % 360.0 - 180.0) >= separation_deg for k in kept):
            kept.append(h)
    return kept


def design(air_vel: np.ndarray) -> np.ndarray:
    """(n, 2, 4) rows of ``v_ref = W + p a + q J a`` in (W_e, W_n, p, q); J a = (-a_n, a_e)."""
    n = air_vel.shape[0]
    x = np.zeros((n, 2, 4))
    x[:, 0, 0] = 1.0
    x[:, 1, 1] = 1.0
    x[:, :, 2] = air_vel
    x[:, 0, 3] = -air_vel[:, 1]
    x[:, 1, 3] = air_vel[:, 0]
    return x


def fit_air_data(ref_vel: np.ndarray, air_vel: np.ndarray, leg: np.ndarray):
    """Least squares of ``v_ref = W + p a + q J a`` over the legs' means: (theta (4,), its covariance (4, 4),
    the samples' residuals (n, 2)).

    `ref_vel`, `air_vel`: (n, 2) east/north [m/s]; `leg`: (n,) the leg of each sample.  Along a straight
    leg ``a`` hardly changes, so the leg's mean carries what its samples say about theta, and the error
    the model leaves out is nearly constant along a leg: the legs' means are the independent
    observations, two per leg, and the covariance is the classical one with the residual variance on
    ``2 G - 4`` degrees of freedom (G legs; at least 3).
    """
    if ref_vel.shape != air_vel.shape or ref_vel.ndim != 2 or ref_vel.shape[1] != 2:
        raise ValueError(f"ref_vel {ref_vel.shape} and air_vel {air_vel.shape} must both be (n, 2)")
    groups, inverse = np.unique(leg, return_inverse=True)
    if groups.size < 3:
        raise ValueError(f"the fit needs at least 3 legs, got {groups.size}")
    count = np.bincount(inverse).astype(float)[:, None]
    ref_mean = _block_sum(inverse, ref_vel, groups.size) / count
    air_mean = _block_sum(inverse, air_vel, groups.size) / count
    x = design(air_mean).reshape(-1, 4)
    y = ref_mean.reshape(-1)
    theta, *_ = np.linalg.lstsq(x, y, rcond=None)
    dof = x.shape[0] - 4
    s2 = float(np.sum((y - x @ theta) ** 2)) / dof
    cov = s2 * np.linalg.pinv(x.T @ x)
    resid = ref_vel - np.einsum("nij,j->ni", design(air_vel), theta)
    return theta, cov, resid


def scale_and_heading(theta: np.ndarray):
    """(k, b [deg], dk/dtheta, db/dtheta) from (W_e, W_n, p, q): 1 + k = |(p, q)|, b = atan2(-q, p)."""
    p, q = float(theta[2]), float(theta[3])
    r2 = p * p + q * q
    r = math.sqrt(r2)
    if r == 0.0:
        raise CalibrationError("the fit found no relation between the air velocity and the reference")
    k = r - 1.0
    b = math.degrees(math.atan2(-q, p))
    grad_k = np.array([0.0, 0.0, p / r, q / r])
    grad_b = np.degrees(np.array([0.0, 0.0, q / r2, -p / r2]))
    return k, b, grad_k, grad_b


def random_walks(resid: np.ndarray, air_vel: np.ndarray, leg_of: np.ndarray, speed_mps: float):
    """(wind random walk [m/s/sqrt(s)], speed noise [m/sqrt(s)], gyro noise [deg/sqrt(s)]) from the residuals.

    The residual is split along and across the air velocity.  Per leg: the
    structure functions ``D(tau)`` of both components at RANDOM_WALK_LAGS_S
    and the along-track block means over RANDOM_WALK_BLOCK_S.  The slope of
    D over tau is a random walk's density squared: the along-track slope is
    the wind's (it walks both axes alike), the cross-track slope less it is
    the heading's, times the speed squared.  Standard errors: jackknife over
    the legs.
    """
    u = air_vel / np.maximum(np.hypot(air_vel[:, 0], air_vel[:, 1]), 1e-9)[:, None]
    along = np.sum(resid * u, axis=1)
    across = u[:, 0] * resid[:, 1] - u[:, 1] * resid[:, 0]
    legs = [np.flatnonzero(leg_of == g) for g in np.unique(leg_of)]
    lags = np.array([round(t / SAMPLE_S) for t in RANDOM_WALK_LAGS_S], dtype=int)

    def stats(sel: list[np.ndarray]) -> tuple[float, float, float]:
        d_al, d_ac, m2, nb = np.zeros(lags.size), np.zeros(lags.size), 0.0, 0
        counts = np.zeros(lags.size)
        for ix in sel:
            for i, lag in enumerate(lags):
                if ix.size > lag:
                    d_al[i] += np.sum((along[ix][lag:] - along[ix][:-lag]) ** 2) / 2.0
                    d_ac[i] += np.sum((across[ix][lag:] - across[ix][:-lag]) ** 2) / 2.0
                    counts[i] += ix.size - lag
            block = int(round(RANDOM_WALK_BLOCK_S / SAMPLE_S))
            for s in range(0, ix.size - block + 1, block):
                m2 += float(np.mean(along[ix][s:s + block])) ** 2
                nb += 1
        use = counts > 0
        if use.sum() < 2:
            return math.nan, math.nan, math.nan
        taus = lags[use] * SAMPLE_S
        slope_al = float(np.polyfit(taus, d_al[use] / counts[use], 1)[0])
        slope_ac = float(np.polyfit(taus, d_ac[use] / counts[use], 1)[0])
        q_speed = RANDOM_WALK_BLOCK_S * m2 / nb if nb else math.nan
        return slope_al, slope_ac - slope_al, q_speed

    full = stats(legs)
    if len(legs) >= 3:
        jack = np.array([stats(legs[:i] + legs[i + 1:]) for i in range(len(legs))])
        n = len(legs)
        se = np.sqrt((n - 1) / n * np.nansum((jack - np.nanmean(jack, axis=0)) ** 2, axis=0))
    else:
        se = np.full(3, math.nan)
    wind_sq, gyro_sq, speed_sq = full
    v2 = max(speed_mps, 1e-9) ** 2
    return (_density(wind_sq, se[0]), _density(speed_sq, se[2]),
            _density(gyro_sq / v2, se[1] / v2, scale=math.degrees(1.0)))


def _density(value_sq: float, se_sq: float, scale: float = 1.0) -> Estimate:
    """A density from its square and the square's SE: determined when more than DETERMINED_SE SE above 0."""
    if not (math.isfinite(value_sq) and math.isfinite(se_sq)):
        return Estimate(math.nan, math.nan, determined=False)
    determined = value_sq > DETERMINED_SE * se_sq and value_sq > 0
    value = math.sqrt(max(value_sq, 0.0)) * scale
    # the SE of sqrt(x) by the delta method (x > 0), else the scale of sqrt(se)
    se = (se_sq / (2.0 * math.sqrt(value_sq)) if value_sq > 0 else math.sqrt(se_sq)) * scale
    return Estimate(value, se, determined=determined)


def _round(x: float, digits: int):
    return round(float(x), digits) if math.isfinite(x) else None


def _ceil(x: float, digits: int) -> float:
    """`x` rounded up at `digits` decimals: a written sigma never under the rule's value."""
    if not math.isfinite(x):
        return 0.0
    f = 10.0 ** digits
    return math.ceil(x * f - 1e-9) / f
