"""`ModelParams`: every number the model kernels need, in SI units and radians.

Built from a validated `Scenario` with `ModelParams.from_scenario`; any field
can be overridden with `dataclasses.replace` (the checks run again).  The
arrays are copied and made read-only, so a `ModelParams` is a value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from ..common.errors import ScenarioError
from ..mission.build import climb_out_point_en
from ..scenario.geo import psi_from_heading_deg
from ..scenario.limits import MAX_STEPS
from .guidance import guidance_law_id
from .towergrid import build_tower_grid

if TYPE_CHECKING:  # pragma: no cover
    from ..scenario.types import Scenario

# columns of ModelParams.towers
TOWER_EAST = 0
TOWER_NORTH = 1
TOWER_RANGE = 2
TOWER_RANGE_SIGMA = 3
TOWER_BEARING_SIGMA = 4
TOWER_COLUMNS = ("east_m", "north_m", "range_m", "range_sigma_m", "bearing_sigma_rad")

# what the estimator fuses from the towers (docs/model.md "Tower fixes: what the autopilot fuses"),
# by `ModelParams.fix_source`; the names are the scenario's navigation.fixes
FIX_RANGE_BEARING = 0  # each tower's range and bearing, one joint update per tower
FIX_GPS_INPUT = 1  # the towers of a step as one position fix with one isotropic accuracy (GPS_INPUT)
FIX_SOURCES = {"range_bearing": FIX_RANGE_BEARING, "gps_input": FIX_GPS_INPUT}

# bounds every rollout loop and a recorded trajectory's rows (the scenario checks its keys against it)
MAX_STEPS_LIMIT = MAX_STEPS


@dataclass(frozen=True, eq=False)
class ModelParams:
    """The reference model (docs/model.md), in kernel units.

    speed_mps               v, constant airspeed [m/s]
    max_turn_rate_rad_s     u_max = v / R_min [rad/s]
    dt_s                    Euler step [s]
    heading_gain_per_s      u = gain * wrap(psi_d - psi) before the clip [1/s]
    carrot_distance_m       carrot lead along the path [m]
    switch_radius_m         waypoint acceptance radius [m]
    speed_psd_m2_per_s      q_v = speed_noise_m_per_sqrt_s^2 [m^2/s]
    gyro_psd_rad2_per_s     q_w = radians(gyro_noise_deg_per_sqrt_s)^2 [rad^2/s]
    initial_sigma_m         P0 position sigma, isotropic [m]
    initial_heading_sigma_rad  P0 heading sigma [rad]
    towers                  (T, 5): east_m, north_m, range_m, range_sigma_m, bearing_sigma_rad
    fix_interval_steps      a tower gives at most one fix every this many steps
    start                   (3,): east_m, north_m, psi_rad
    goal                    (2,): east_m, north_m
    goal_radius_m           arrival ball radius [m]
    max_steps               steps simulated at most: ceil(max_time_s / dt_s)
    sigma_bound_m           feasibility bound on sigma(t) [m]
    guidance_law            a `mavplan.model.guidance` LAW_* id (LAW_CARROT = 0, LAW_L1 = 1)
    navl1_period_s          L1 period (ArduPlane NAVL1_PERIOD) [s]
    navl1_damping           L1 damping (NAVL1_DAMPING) [-]
    navl1_xtrack_i          L1 cross-track integrator gain (NAVL1_XTRACK_I) [1/s]
    roll_limit_rad          L1 bank limit (ROLL_LIMIT_DEG) [rad]; u is also clipped to u_max
    wind_e_mps, wind_n_mps  the known steady wind, where the air goes (east, north) [m/s]
    wind_psd_m2_per_s       q_wind = wind.noise_m_per_sqrt_s^2: position process noise [m^2/s]
    climb_out               (2,) the climb-out point T (east_m, north_m), or (0,): none
    wind_error_sigma_mps    sigma_b: 1-sigma of each component of the constant wind-estimate error [m/s]
    wind_error_psd_m2_per_s3  q_b = wind_error_noise_mps_per_sqrt_s^2: its random walk [m^2/s^3]
    airspeed_scale_sigma    sigma_k: true airspeed = (1 + k) x believed, k ~ N(0, sigma_k^2) [-]
    heading_bias_sigma_rad  sigma_beta: constant heading bias [rad]
    (the last four: docs/model.md "Airframe error sources: the augmented EKF"; all 0 = the 3-state model)
    fix_source              FIX_RANGE_BEARING (0) or FIX_GPS_INPUT (1): what a fix is (navigation.fixes)
    max_fix_accuracy_m      FIX_GPS_INPUT: a fix whose accuracy sqrt(lambda_max) exceeds this is withheld [m]
    autopilot_velocity_psd_m2_per_s3  FIX_GPS_INPUT: autopilot_velocity_noise_mps_per_sqrt_s^2, the velocity
                            random walk of the autopilot's own belief that sets its gain (docs/model.md "The
                            autopilot's own gain"); 0 = the optimal gain [m^2/s^3]
    autopilot_hold_var_m2   the largest position variance of that belief, where it stops growing in a gap
                            (navigation.autopilot_gap_sigma_m^2, docs/model.md "The autopilot's belief in a
                            gap"); 0 = no limit [m^2]
    """

    speed_mps: float
    max_turn_rate_rad_s: float
    dt_s: float
    heading_gain_per_s: float
    carrot_distance_m: float
    switch_radius_m: float
    speed_psd_m2_per_s: float
    gyro_psd_rad2_per_s: float
    initial_sigma_m: float
    initial_heading_sigma_rad: float
    towers: np.ndarray
    fix_interval_steps: int
    start: np.ndarray
    goal: np.ndarray
    goal_radius_m: float
    max_steps: int
    sigma_bound_m: float
    guidance_law: int = 0
    navl1_period_s: float = 15.0
    navl1_damping: float = 0.75
    navl1_xtrack_i: float = 0.02
    roll_limit_rad: float = math.radians(65.0)
    wind_e_mps: float = 0.0
    wind_n_mps: float = 0.0
    wind_psd_m2_per_s: float = 0.0
    climb_out: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wind_error_sigma_mps: float = 0.0
    wind_error_psd_m2_per_s3: float = 0.0
    airspeed_scale_sigma: float = 0.0
    heading_bias_sigma_rad: float = 0.0
    fix_source: int = FIX_RANGE_BEARING
    max_fix_accuracy_m: float = 100.0
    autopilot_velocity_psd_m2_per_s3: float = 0.0
    autopilot_hold_var_m2: float = 0.0

    def __post_init__(self) -> None:
        positive = (
            "speed_mps",
            "max_turn_rate_rad_s",
            "dt_s",
            "heading_gain_per_s",
            "carrot_distance_m",
            "switch_radius_m",
            "initial_sigma_m",
            "initial_heading_sigma_rad",
            "goal_radius_m",
            "sigma_bound_m",
            "navl1_period_s",
            "navl1_damping",
            "roll_limit_rad",
            "max_fix_accuracy_m",
        )
        non_negative = ("speed_psd_m2_per_s", "gyro_psd_rad2_per_s", "navl1_xtrack_i", "wind_psd_m2_per_s",
                        "wind_error_sigma_mps", "wind_error_psd_m2_per_s3", "airspeed_scale_sigma",
                        "heading_bias_sigma_rad", "autopilot_velocity_psd_m2_per_s3", "autopilot_hold_var_m2")
        for name in ("wind_e_mps", "wind_n_mps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(float(value)):
                raise ScenarioError(f"ModelParams.{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        for f in fields(self):
            name = f.name
            if name in positive or name in non_negative:
                value = getattr(self, name)
                if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                    raise ScenarioError(f"ModelParams.{name} must be a number, got {value!r}")
                value = float(value)
                if not math.isfinite(value) or value < 0.0 or (name in positive and value == 0.0):
                    word = "> 0" if name in positive else ">= 0"
                    raise ScenarioError(f"ModelParams.{name} must be a finite number {word}, got {value!r}")
                object.__setattr__(self, name, value)
        for name, low in (("fix_interval_steps", 1), ("max_steps", 0), ("guidance_law", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ScenarioError(f"ModelParams.{name} must be a whole number, got {value!r}")
            if not low <= int(value) <= MAX_STEPS_LIMIT:
                raise ScenarioError(f"ModelParams.{name} must be in [{low}, {MAX_STEPS_LIMIT}], got {value}")
            object.__setattr__(self, name, int(value))
        if isinstance(self.fix_source, bool) or self.fix_source not in FIX_SOURCES.values():
            raise ScenarioError(f"ModelParams.fix_source must be a FIX_* id (0 or 1), got {self.fix_source!r}")
        object.__setattr__(self, "fix_source", int(self.fix_source))
        if self.autopilot_velocity_psd_m2_per_s3 > 0.0 and self.fix_source != FIX_GPS_INPUT:
            raise ScenarioError("ModelParams.autopilot_velocity_psd_m2_per_s3 needs fix_source FIX_GPS_INPUT")
        if self.autopilot_hold_var_m2 > 0.0 and self.autopilot_velocity_psd_m2_per_s3 <= 0.0:
            raise ScenarioError("ModelParams.autopilot_hold_var_m2 needs autopilot_velocity_psd_m2_per_s3 > 0")
        if self.guidance_law > 1:
            raise ScenarioError(f"ModelParams.guidance_law must be a LAW_* id (0 or 1), got {self.guidance_law}")
        if not self.roll_limit_rad < 0.5 * math.pi:
            raise ScenarioError(f"ModelParams.roll_limit_rad must be below pi/2, got {self.roll_limit_rad!r}")
        if math.hypot(self.wind_e_mps, self.wind_n_mps) >= self.speed_mps:
            raise ScenarioError("ModelParams: the wind speed must be below speed_mps (the airspeed)")
        climb = np.zeros(0) if np.size(self.climb_out) == 0 else self.climb_out
        object.__setattr__(self, "climb_out", _frozen_array("climb_out", climb, (None,)))
        if self.climb_out.shape[0] not in (0, 2):
            raise ScenarioError(f"ModelParams.climb_out must have shape (2,) or (0,), got {self.climb_out.shape}")
        object.__setattr__(self, "start", _frozen_array("start", self.start, (3,)))
        object.__setattr__(self, "goal", _frozen_array("goal", self.goal, (2,)))
        raw_towers = np.zeros((0, 5)) if np.size(self.towers) == 0 else self.towers  # [] means no towers
        towers = _frozen_array("towers", raw_towers, (None, 5))
        if np.any(towers[:, TOWER_RANGE:] <= 0.0):
            raise ScenarioError("ModelParams.towers: range_m, range_sigma_m and bearing_sigma_rad must be > 0")
        object.__setattr__(self, "towers", towers)

    @classmethod
    def from_scenario(cls, scenario: Scenario, *, coverage_margin_m: float | None = None) -> ModelParams:
        """Convert a validated scenario (degrees, per-sqrt-second noise) to kernel units.

        This is the planner's model: each tower's range is shrunk by the
        scenario's ``planner.coverage_margin_m`` (default 0: the full
        range, docs/model.md "Estimator (EKF)"), so that a plan counts only on fixes the vehicle still gets
        when it flies off the planned line by about that much.  The flight
        simulator's truth passes ``coverage_margin_m=0``: real towers reach
        their full range.  A tower whose range is not more than the margin
        gives no fix in the plan at all (its range becomes 0.5 m, inside the
        1 m no-fix zone; rows stay aligned with ``scenario.towers``).
        """
        nav = scenario.navigation
        margin_m = scenario.planner.coverage_margin_m if coverage_margin_m is None else float(coverage_margin_m)
        if not margin_m >= 0.0:
            raise ScenarioError(f"coverage_margin_m must be >= 0, got {margin_m}")
        towers = np.array(
            [
                (t.east_m, t.north_m, max(t.range_m - margin_m, 0.5), t.range_sigma_m, math.radians(t.bearing_sigma_deg))
                for t in scenario.towers
            ],
            dtype=np.float64,
        ).reshape(-1, 5)
        # ceil, but 400.0000000001 steps (float noise in max_time / dt) is 400
        max_steps = math.ceil(round(scenario.max_time_s / nav.dt_s, 9))
        return cls(
            speed_mps=scenario.vehicle.speed_mps,
            max_turn_rate_rad_s=scenario.vehicle.max_turn_rate_rad_s,
            dt_s=nav.dt_s,
            heading_gain_per_s=scenario.guidance.heading_gain_per_s,
            carrot_distance_m=scenario.guidance.carrot_distance_m,
            switch_radius_m=scenario.guidance.switch_radius_m,
            speed_psd_m2_per_s=nav.speed_noise_m_per_sqrt_s**2,
            gyro_psd_rad2_per_s=math.radians(nav.gyro_noise_deg_per_sqrt_s) ** 2,
            initial_sigma_m=nav.initial_sigma_m,
            initial_heading_sigma_rad=math.radians(nav.initial_heading_sigma_deg),
            towers=towers,
            fix_interval_steps=nav.fix_interval_steps,
            start=np.array(
                [scenario.start_east_m, scenario.start_north_m, psi_from_heading_deg(scenario.start_heading_deg)]
            ),
            goal=np.array([scenario.goal_east_m, scenario.goal_north_m]),
            goal_radius_m=scenario.goal_radius_m,
            max_steps=max_steps,
            sigma_bound_m=nav.position_bound_m,
            guidance_law=guidance_law_id(scenario.guidance.law),
            navl1_period_s=scenario.guidance.navl1_period_s,
            navl1_damping=scenario.guidance.navl1_damping,
            navl1_xtrack_i=scenario.guidance.navl1_xtrack_i,
            roll_limit_rad=math.radians(scenario.guidance.roll_limit_deg),
            wind_e_mps=scenario.wind.east_mps,
            wind_n_mps=scenario.wind.north_mps,
            wind_psd_m2_per_s=scenario.wind.noise_m_per_sqrt_s**2,
            climb_out=np.array(climb_out_point_en(scenario)) if scenario.mission.takeoff else np.zeros(0),
            wind_error_sigma_mps=nav.wind_error_sigma_mps,
            wind_error_psd_m2_per_s3=nav.wind_error_noise_mps_per_sqrt_s**2,
            airspeed_scale_sigma=nav.airspeed_scale_sigma,
            heading_bias_sigma_rad=math.radians(nav.heading_bias_sigma_deg),
            fix_source=FIX_SOURCES[nav.fixes],
            max_fix_accuracy_m=nav.max_fix_accuracy_m,
            autopilot_velocity_psd_m2_per_s3=nav.autopilot_velocity_noise_mps_per_sqrt_s**2,
            autopilot_hold_var_m2=(nav.autopilot_gap_sigma_m or 0.0) ** 2,
        )

    @property
    def has_wind(self) -> bool:
        return self.wind_e_mps != 0.0 or self.wind_n_mps != 0.0

    @property
    def has_airframe_errors(self) -> bool:
        """True when any airframe error source is nonzero: the rollout runs the augmented EKF."""
        return (self.wind_error_sigma_mps > 0.0 or self.wind_error_psd_m2_per_s3 > 0.0
                or self.airspeed_scale_sigma > 0.0 or self.heading_bias_sigma_rad > 0.0)

    @property
    def has_autopilot_gain(self) -> bool:
        """True when a gps_input fix is weighed by the autopilot's own variance, not optimally."""
        return self.autopilot_velocity_psd_m2_per_s3 > 0.0

    @property
    def runs_augmented(self) -> bool:
        """True when the covariance is the augmented EKF's (`mavplan.model.augmented`): airframe error
        sources or the autopilot's own gain; the 3-state kernels otherwise."""
        return self.has_airframe_errors or self.has_autopilot_gain

    @property
    def n_towers(self) -> int:
        return int(self.towers.shape[0])

    @cached_property
    def tower_grid(self):
        """The towers' coverage grid (`mavplan.model.towergrid.TowerGrid`), built on first use."""
        return build_tower_grid(self.towers)


def _frozen_array(name: str, value, shape: tuple) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError):
        raise ScenarioError(f"ModelParams.{name} must be an array of numbers, got {type(value).__name__}") from None
    if arr.ndim != len(shape) or any(want is not None and got != want for got, want in zip(arr.shape, shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")
        raise ScenarioError(f"ModelParams.{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f"ModelParams.{name} must be finite, got {arr.tolist()}")
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr
