"""A GPS-denied flight on a simulator: tower fixes from its truth fed to the autopilot's EKF, the flight measured.

`fly_with_tower_fixes` flies a mission on a simulator (ArduPlane SITL with
``missions/arduplane-gps-denied.parm``, or the SITL stub with
``--gps-input``) while a companion on the same link (`mavplan.link.stream.GpsInputFeed`)
feeds the autopilot what a ranging modem would: the scenario's towers'
range and bearing at the simulator's *true* position, combined into one
position fix with its accuracy (`mavplan.sim.tower_fixes`), or "no fix"
where no tower covers the true position.  On the ground the start is a
surveyed point: the true position plus one survey error drawn from the
scenario's ``navigation.initial_sigma_m``, with that accuracy (the
autopilot aligns and arms on it); from the moment it is armed the tower
fixes are its only position aiding.

Fixes whose accuracy is worse than ``max_accuracy_m`` go out as "no fix":
ArduPilot's EKF3 takes GPS_INPUT's ``horiz_accuracy`` as the fix's noise
but clamps it at 100 m, so a worse fix would be trusted more than it
deserves (docs/autopilot.md).

Before anything is sent the vehicle must be a simulator at the scenario's
start whose first GPS is a MAVLink GPS (GPS1_TYPE 14), and it is armed only
once its EKF reports an absolute position (the surveyed fixes taken).

The report (`DeniedFlightReport`) holds what the flight showed: the
mission's end and arrival by the autopilot's own estimate, the true miss
at arrival, the true estimation error along the flight (the simulator's
truth against the autopilot's GLOBAL_POSITION_INT, both recorded by the
flight) beside the plan's sigma(t) (the planner's rollout of the mission,
time from the start of the mission) and beside the plan's sigma at the same
distance along the route (an aircraft slower than planned meets the plan's
gaps later: tower_chain's 4016 s plan was flown in 4145 s), the fixes sent,
and, given its
DataFlash log, the autopilot's own position variance (`mavplan.formats.dataflash`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..common.errors import VehicleSetupError
from ..formats.dataflash import EkfVariances, read_ekf_variances
from ..link.fly import FlightOutcome, fly_mission
from ..link.messages import SimState
from ..link.stream import FeedFix, FeedLog, GpsInputFeed
from ..mission.item import MissionItem, deg_to_e7
from ..mission.path import flown_path
from ..model.params import ModelParams
from ..model.rollout import rollout_trajectory
from ..sim.tower_fixes import TowerFixSource
from .flight_report import check_mission_in_scenario

ARDUPILOT_MAX_ACCURACY_M = 100.0  # EKF3 clamps GPS_INPUT horiz_accuracy here
MAX_HOME_OFFSET_M = 1000.0  # the vehicle this far from the scenario's start: not the scenario's world
SURVEY_SALT = 0x5E7  # the survey error's stream, apart from the towers'
SIGMA_LEVELS = (1.0, 2.0, 3.0)
# a 2-D Gaussian error is beyond k times the semi-major 1-sigma at most this often: exp(-k^2 / 2)
GAUSSIAN_EXCEEDANCE = {k: math.exp(-k * k / 2.0) for k in SIGMA_LEVELS}


class TowerFeedSource:
    """The `GpsInputFeed` source of a scenario: a surveyed start on the ground, tower fixes in flight."""

    def __init__(self, scenario, seed: int = 1, max_accuracy_m: float = ARDUPILOT_MAX_ACCURACY_M) -> None:
        if not max_accuracy_m > 0:
            raise ValueError(f"max_accuracy_m must be > 0, got {max_accuracy_m}")
        self.scenario = scenario
        params = ModelParams.from_scenario(scenario, coverage_margin_m=0.0)  # the towers' full range
        rng = np.random.default_rng([int(seed), SURVEY_SALT])
        key = int(rng.integers(0, np.iinfo(np.uint64).max, dtype=np.uint64, endpoint=True))
        self.towers = TowerFixSource(params.towers, params.dt_s, params.fix_interval_steps, key)
        self.survey_sigma_m = float(scenario.navigation.initial_sigma_m)
        self.survey_error_en = rng.normal(0.0, self.survey_sigma_m, 2)
        self.max_accuracy_m = float(max_accuracy_m)
        self.flight_start_s = math.nan  # vehicle time it was armed: the tower fixes' step 0
        self._flight_steps = 0  # fixes asked in flight
        self.towers_steps_per_fix = int(params.fix_interval_steps)
        self.fixes_too_coarse = 0  # tower fixes withheld: accuracy worse than max_accuracy_m
        self.fix_times_s: list[float] = []  # vehicle time of every tower fix sent
        self._warm_up(params)

    def _warm_up(self, params) -> None:
        """Compile the fix kernels now (numba), not when the vehicle takes off: a stall then loses the
        telemetry of its first seconds."""
        t = params.towers
        probe = TowerFixSource(t, params.dt_s, params.fix_interval_steps, 0, noise_scale=0.0)
        if t.shape[0]:
            probe.fix(float(t[0, 0]) + 0.5 * float(t[0, 2]), float(t[0, 1]), 0.0, 0)

    def __call__(self, truth: SimState, time_s: float, flying: bool) -> FeedFix | None:
        frame = self.scenario.origin
        e, n = (float(v) for v in frame.en_from_latlon(truth.lat_e7 * 1e-7, truth.lon_e7 * 1e-7))
        alt = truth.alt_m if math.isfinite(truth.alt_m) else float(frame.alt_m)
        if not flying:
            if math.isfinite(self.flight_start_s):
                return None  # landed after the flight: nothing surveyed here
            lat, lon = frame.latlon_from_en(e + self.survey_error_en[0], n + self.survey_error_en[1])
            return FeedFix(deg_to_e7(float(lat)), deg_to_e7(float(lon)), alt, self.survey_sigma_m)
        if not math.isfinite(self.flight_start_s):
            self.flight_start_s = time_s
        psi = math.pi / 2.0 - truth.yaw_rad if math.isfinite(truth.yaw_rad) else 0.0
        # the feed asks once per fix interval: each question is the next step of the towers' fixes
        step = self._flight_steps * self.towers_steps_per_fix
        self._flight_steps += 1
        fix = self.towers.fix(e, n, psi, step)
        if fix is None:
            return None
        if fix.accuracy_m > self.max_accuracy_m:
            self.fixes_too_coarse += 1
            return None
        self.fix_times_s.append(time_s)
        lat, lon = frame.latlon_from_en(fix.east_m, fix.north_m)
        return FeedFix(deg_to_e7(float(lat)), deg_to_e7(float(lon)), alt, fix.accuracy_m)


GPS_TYPE_MAV = 14  # ArduPilot's GPS1_TYPE (GPS_TYPE before 4.5) of a MAVLink GPS: its fixes are GPS_INPUT


def check_mavlink_gps(parameters: dict[str, float]) -> None:
    """`VehicleSetupError` unless the vehicle's first GPS takes GPS_INPUT (GPS1_TYPE, or GPS_TYPE, 14);
    a vehicle that does not list either (not ArduPilot) is taken at its word: its EKF's position decides."""
    for name in ("GPS1_TYPE", "GPS_TYPE"):
        if name in parameters:
            if int(parameters[name]) != GPS_TYPE_MAV:
                raise VehicleSetupError(
                    f"the vehicle's {name} is {parameters[name]:g}, not {GPS_TYPE_MAV} (a MAVLink GPS): it would not "
                    "take the tower fixes (load missions/arduplane-gps-denied.parm and reboot it)")
            return


def check_vehicle_at_start(scenario, truth: SimState) -> None:
    """`VehicleSetupError` when the simulator's vehicle is not where the scenario starts (its towers
    would not be where it flies)."""
    e, n = scenario.origin.en_from_latlon(truth.lat_e7 * 1e-7, truth.lon_e7 * 1e-7)
    off = math.hypot(float(e) - scenario.start_east_m, float(n) - scenario.start_north_m)
    if not off <= MAX_HOME_OFFSET_M:
        raise VehicleSetupError(
            f"the vehicle is {off / 1000.0:.1f} km from the scenario's start: the scenario's towers are not where "
            f"it flies (start the simulator at the scenario's start, or give the scenario of its world)")


@dataclass(frozen=True)
class ErrorAgainstSigma:
    """The true error along the flight against a sigma(t): shares of time over k sigma, the largest ratio."""

    rows: int
    share_over: dict[float, float]  # k -> share of the flight's rows with error > k sigma
    max_ratio: float
    max_ratio_time_s: float  # since the start of the mission
    nees_mean: float = math.nan  # mean of e^T P^-1 e over the rows (2 for a consistent 2-D error), P the plan's

    def as_dict(self) -> dict:
        return {"rows": self.rows, "share_over": {f"{k:g}": round(v, 4) for k, v in self.share_over.items()},
                "max_ratio": _num(self.max_ratio), "max_ratio_time_s": _num(self.max_ratio_time_s),
                "nees_mean": _num(self.nees_mean)}


def error_against_sigma(t_s: np.ndarray, error_m: np.ndarray, sigma_m: np.ndarray,
                        nees: np.ndarray | None = None) -> ErrorAgainstSigma:
    """The shares of rows over k sigma, the largest ratio and, given each row's NEES against the plan's
    position covariance, their mean."""
    ratio = error_m / sigma_m
    if ratio.size == 0:
        return ErrorAgainstSigma(0, {k: math.nan for k in SIGMA_LEVELS}, math.nan, math.nan)
    i = int(np.argmax(ratio))
    return ErrorAgainstSigma(int(ratio.size), {k: float(np.mean(ratio > k)) for k in SIGMA_LEVELS},
                             float(ratio[i]), float(t_s[i]),
                             float(np.mean(nees)) if nees is not None and nees.size else math.nan)


def plan_time_by_progress(true_en_m: np.ndarray, plan_en_m: np.ndarray, plan_t_s: np.ndarray) -> np.ndarray:
    """For each flight row (true east, north (N, 2), in time order) the plan's time at the same distance
    along its path as the aircraft has flown (both from the start): the plan's sigma where the aircraft is
    on its route, when it flies slower or faster than planned.  Clamped to the plan's ends."""
    flown = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(true_en_m, axis=0).T))]) if len(true_en_m) else \
        np.zeros(0)
    planned = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(plan_en_m, axis=0).T))])
    planned = planned + np.arange(planned.size) * 1e-9  # strictly increasing for the inverse
    return np.interp(flown, planned, plan_t_s)


def position_nees(t_s: np.ndarray, error_en_m: np.ndarray, plan_t_s: np.ndarray, plan_cov_m2: np.ndarray
                  ) -> np.ndarray:
    """Each row's NEES ``d^T P^-1 d`` of the true error ``d`` (N, 2) [m] against the plan's position
    covariance (plan rows (M, 2, 2) at ``plan_t_s``), its entries interpolated in time (a convex
    combination of covariances is one); a singular P gives +inf."""
    c00, c01, c11 = (np.interp(t_s, plan_t_s, plan_cov_m2[:, a, b]) for a, b in ((0, 0), (0, 1), (1, 1)))
    de, dn = error_en_m[:, 0], error_en_m[:, 1]
    det = c00 * c11 - c01 * c01
    with np.errstate(divide="ignore", invalid="ignore"):
        nees = (c11 * de * de - 2.0 * c01 * de * dn + c00 * dn * dn) / det
    return np.where(det > 0.0, nees, np.inf)


@dataclass(frozen=True)
class DeniedFlightReport:
    """A GPS-denied flight measured (see the module docstring); times from the start of the mission."""

    outcome: FlightOutcome
    arrived_by_estimate: bool
    true_miss_m: float  # the true distance to G when the autopilot believed it arrived
    goal_radius_m: float
    planned_time_s: float
    flight_time_s: float
    error_p50_m: float
    error_p95_m: float
    error_max_m: float
    vs_plan: ErrorAgainstSigma  # against the plan's sigma at the same time since the start
    vs_plan_by_progress: ErrorAgainstSigma  # ... at the same distance along the route (`plan_time_by_progress`)
    planned_max_sigma_m: float
    bound_m: float
    fixes: dict
    autopilot: dict | None  # the DataFlash log's view, None without a log
    track: dict  # t_s, true/est east/north, plan sigma: for figures (not in as_dict)
    variances: EkfVariances | None = None  # the autopilot's log (not in as_dict)

    def as_dict(self) -> dict:
        s = self.outcome.status
        return {"outcome": self.outcome.as_dict(), "arrived_by_estimate": self.arrived_by_estimate,
                "mission_start_boot_s": _num(s.auto_time_s) if s is not None else None,
                "true_miss_m": _num(self.true_miss_m), "goal_radius_m": self.goal_radius_m,
                "planned_time_s": _num(self.planned_time_s), "flight_time_s": _num(self.flight_time_s),
                "true_error_m": {"p50": _num(self.error_p50_m), "p95": _num(self.error_p95_m),
                                 "max": _num(self.error_max_m)},
                "vs_plan_sigma": self.vs_plan.as_dict(),
                "vs_plan_sigma_by_progress": self.vs_plan_by_progress.as_dict(),
                "gaussian_share_over": {f"{k:g}": round(v, 4) for k, v in GAUSSIAN_EXCEEDANCE.items()},
                "planned_max_sigma_m": _num(self.planned_max_sigma_m), "bound_m": self.bound_m,
                "fixes": self.fixes, "autopilot": self.autopilot}


TRACK_COLUMNS = ("t_s", "true_east_m", "true_north_m", "est_east_m", "est_north_m", "error_m", "plan_sigma_m",
                 "autopilot_sigma_m")


def track_csv_text(report: DeniedFlightReport) -> str:
    """The flight row by row as CSV (`TRACK_COLUMNS`, times from the start of the mission): the truth,
    the autopilot's estimate, their distance, the plan's sigma and, with its log, the autopilot's."""
    tr = report.track
    t = np.asarray(tr["t_s"])
    true_en, est_en = np.asarray(tr["true_en"]).reshape(-1, 2), np.asarray(tr["est_en"]).reshape(-1, 2)
    ap = np.full(t.shape, np.nan)
    v = report.variances
    start = report.outcome.status.auto_time_s if report.outcome.status is not None else math.nan
    if v is not None and v.time_s.size >= 2 and math.isfinite(start):
        ap = np.interp(t + start, v.time_s, v.sigma_m)
    err = np.hypot(true_en[:, 0] - est_en[:, 0], true_en[:, 1] - est_en[:, 1])
    rows = np.column_stack([t, true_en, est_en, err, tr["plan_sigma_m"], ap])
    lines = [",".join(TRACK_COLUMNS)]
    lines += [",".join("" if not math.isfinite(v) else f"{v:.3f}" for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def _num(x) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), 3)


def fly_with_tower_fixes(connect: str, scenario, items: Sequence[MissionItem] | None, *, seed: int = 1,
                         timeout_s: float = 900.0, heartbeat_timeout_s: float = 10.0,
                         arm_ready_timeout_s: float = 180.0, target_system: int | None = None,
                         max_accuracy_m: float = ARDUPILOT_MAX_ACCURACY_M, progress=None,
                         dataflash: str | None = None) -> DeniedFlightReport:
    """Fly ``items`` (already on the vehicle; None: read them back from it) on the simulator at
    ``connect`` with tower fixes from ``scenario``'s towers, and measure the flight (the module
    docstring).  ``dataflash``: the
    autopilot's DataFlash log (a file, or its ``logs/`` folder), read after the flight."""
    source = TowerFeedSource(scenario, seed, max_accuracy_m)
    p = ModelParams.from_scenario(scenario)
    feed = GpsInputFeed(source, flight_interval_s=p.dt_s * p.fix_interval_steps)
    outcome = fly_mission(connect, timeout_s=timeout_s, heartbeat_timeout_s=heartbeat_timeout_s,
                          target_system=target_system, progress=progress, arm_ready_timeout_s=arm_ready_timeout_s,
                          items=None if items is None else list(items), arrival_radius_m=scenario.goal_radius_m,
                          streams=(feed,),
                          simulator_check=lambda truth: check_vehicle_at_start(scenario, truth),
                          items_check=lambda mission: check_mission_in_scenario(scenario, mission),
                          arm_with_position_only=True,
                          preflight=lambda client, mission: check_mavlink_gps(client.read_parameters()))
    variances = read_ekf_variances(dataflash) if dataflash is not None else None
    return denied_flight_report(scenario, outcome, feed.log, source, variances)


def denied_flight_report(scenario, outcome: FlightOutcome, log: FeedLog, source: TowerFeedSource,
                         dataflash: EkfVariances | None = None) -> DeniedFlightReport:
    """What the flight showed (the module docstring), from its outcome, the feed's log and the source."""
    s = outcome.status
    assert s is not None
    start, end = s.auto_time_s, s.end_time_s
    frame = scenario.origin
    est = np.asarray(s.est_track, dtype=float).reshape(-1, 3)
    true = np.asarray(s.true_track, dtype=float).reshape(-1, 3)
    keep = (est[:, 0] >= start) & (est[:, 0] <= end) if math.isfinite(end) else est[:, 0] >= start
    est = est[keep]
    t_est = est[:, 0]
    ee, en = (np.asarray(v, dtype=float) for v in frame.en_from_latlon(est[:, 1] * 1e-7, est[:, 2] * 1e-7))
    te_all, tn_all = (np.asarray(v, dtype=float) for v in frame.en_from_latlon(true[:, 1] * 1e-7, true[:, 2] * 1e-7))
    tt = true[:, 0]
    order = np.argsort(tt, kind="stable")
    tt, te_all, tn_all = tt[order], te_all[order], tn_all[order]
    if tt.size >= 2 and t_est.size:
        te = np.interp(t_est, tt, te_all)
        tn = np.interp(t_est, tt, tn_all)
    else:
        te = tn = np.full(t_est.shape, np.nan)
    err = np.hypot(te - ee, tn - en)
    path = flown_path(outcome.items)
    waypoints = path.points_en(frame)[:-1]
    params = ModelParams.from_scenario(scenario)
    planned = rollout_trajectory(params, waypoints)
    t_rel = t_est - start
    sigma_plan = np.interp(t_rel, planned.t_s, planned.sigma_m)
    ok = np.isfinite(err)
    error_en = np.column_stack([te - ee, tn - en])[ok]
    nees = position_nees(t_rel[ok], error_en, planned.t_s, planned.covariance[:, :2, :2])
    vs_plan = error_against_sigma(t_rel[ok], err[ok], sigma_plan[ok], nees)
    # the same against the plan's sigma where the aircraft is along the route (not when)
    t_prog = plan_time_by_progress(np.column_stack([te, tn])[ok], np.column_stack([planned.east_m, planned.north_m]),
                                   planned.t_s)
    vs_progress = error_against_sigma(
        t_rel[ok], err[ok], np.interp(t_prog, planned.t_s, planned.sigma_m),
        position_nees(t_prog, error_en, planned.t_s, planned.covariance[:, :2, :2]))
    g_e, g_n = scenario.goal_east_m, scenario.goal_north_m
    miss = math.nan
    if math.isfinite(end) and tt.size >= 2:
        miss = math.hypot(float(np.interp(end, tt, te_all)) - g_e, float(np.interp(end, tt, tn_all)) - g_n)
    in_flight = [r for r in log.rows if r[1]]
    fixes = {"sent_in_flight": sum(1 for r in in_flight if r[2] is not None),
             "no_fix_in_flight": sum(1 for r in in_flight if r[2] is None),
             "withheld_too_coarse": source.fixes_too_coarse, "max_accuracy_m": source.max_accuracy_m,
             "sent_on_ground": sum(1 for r in log.rows if not r[1] and r[2] is not None),
             "truth_messages": log.truth_messages}
    autopilot = None
    if dataflash is not None:
        autopilot = dataflash.against(start, t_est, err, sigma_plan)
    return DeniedFlightReport(
        outcome=outcome, arrived_by_estimate=bool(s.reached_last), true_miss_m=miss,
        goal_radius_m=float(scenario.goal_radius_m), planned_time_s=float(planned.arrival_time_s),
        flight_time_s=float(end - start) if math.isfinite(end) and math.isfinite(start) else math.nan,
        error_p50_m=float(np.percentile(err[ok], 50)) if ok.any() else math.nan,
        error_p95_m=float(np.percentile(err[ok], 95)) if ok.any() else math.nan,
        error_max_m=float(err[ok].max()) if ok.any() else math.nan, vs_plan=vs_plan, vs_plan_by_progress=vs_progress,
        planned_max_sigma_m=float(planned.max_sigma_m), bound_m=float(params.sigma_bound_m), fixes=fixes,
        autopilot=autopilot, variances=dataflash,
        track={"t_s": t_rel, "true_en": np.stack([te, tn], axis=1), "est_en": np.stack([ee, en], axis=1),
               "plan_sigma_m": sigma_plan, "plan_en": np.stack([planned.east_m, planned.north_m], axis=1),
               "plan_t_s": planned.t_s, "plan_sigma_all_m": planned.sigma_m,
               "fix_t_s": np.asarray(source.fix_times_s) - start})
