"""Every limit of a scenario file in one table: per section, one row per key (kind, unit, range).

The ranges are physical or practical: beyond them the model's numbers
under- or overflow float64, or the input cannot be what was meant.  The
defaults are the dataclasses' own (mavplan.scenario.types); the loader
(mavplan.scenario.load) reads each section by its rows.
"""

from __future__ import annotations

from .types import AUTOPILOTS, FIX_SOURCES, GUIDANCE_LAWS, MISSION_ENDS, OBJECTIVES, PLANNER_METHODS
from .validate import Limit

MAX_FILE_BYTES = 2_000_000
MAX_TOWERS = 10_000
MAX_PLANNER_WAYPOINTS = 200
# steps one rollout may take: ceil(max_time_s / dt_s) (mavplan.model.params uses this too)
MAX_STEPS = 10_000_000
MAX_OFFSET_M = 2_000_000.0  # a point this far from the origin at most (the local frame's reach)

# Physical ranges of the noise model's inputs.  Beyond them the covariance
# under- or overflows float64 (1e100 m squared is 1e200; a 1e-300 m sigma
# squared is 0 and a fix divides by it): refused here, named by key.
MIN_SIGMA_M = 1e-3  # initial_sigma_m, max_position_sigma_m, range_sigma_m [m]
MAX_SIGMA_M = 1_000_000.0
MIN_ANGLE_SIGMA_DEG = 1e-3  # initial_heading_sigma_deg, bearing_sigma_deg
MAX_SPEED_NOISE = 100.0  # speed_noise_m_per_sqrt_s [m/s/sqrt(s)]
MAX_GYRO_NOISE = 100.0  # gyro_noise_deg_per_sqrt_s [deg/sqrt(s)]
# the airframe's error sources (navigation.wind_error_*, airspeed_scale_sigma, heading_bias_sigma_deg)
MAX_WIND_ERROR_SIGMA_MPS = 50.0  # a wind estimate off by more is no estimate
MAX_WIND_ERROR_NOISE = 10.0  # [m/s/sqrt(s)]
MAX_AIRSPEED_SCALE_SIGMA = 0.5  # 50% of the airspeed: past it the linearised model means nothing
MAX_HEADING_BIAS_SIGMA_DEG = 45.0  # likewise, for the small-angle linearisation of the heading bias
MAX_AUTOPILOT_VELOCITY_NOISE = 10.0  # navigation.autopilot_velocity_noise_mps_per_sqrt_s [m/s/sqrt(s)]: ArduPlane SITL's ~0.8
MIN_DT_S = 1e-3
MIN_SPEED_MPS = 0.1


def _number(key: str, unit: str, *, gt: float | None = None, ge: float | None = None,
            le: float | None = None) -> Limit:
    return Limit(key, "number", unit, gt=gt, ge=ge, le=le)


def _integer(key: str, *, ge: int, le: int) -> Limit:
    return Limit(key, "integer", ge=ge, le=le)


def _choice(key: str, choices: tuple[str, ...]) -> Limit:
    return Limit(key, "choice", choices=choices)


LIMITS: dict[str, tuple[Limit, ...]] = {
    "origin": (
        _number("lat", "deg", ge=-90.0, le=90.0),
        _number("lon", "deg", ge=-180.0, le=180.0),
        _number("alt_m", "m", ge=-500.0, le=10_000.0),
    ),
    # a point (start, goal, a tower): lat/lon, or east/north about the origin
    "geodetic": (
        _number("lat", "deg", ge=-90.0, le=90.0),
        _number("lon", "deg", ge=-180.0, le=180.0),
    ),
    "metric": (
        _number("east_m", "m", ge=-MAX_OFFSET_M, le=MAX_OFFSET_M),
        _number("north_m", "m", ge=-MAX_OFFSET_M, le=MAX_OFFSET_M),
    ),
    "start": (_number("heading_deg", "deg"),),
    "goal": (_number("radius_m", "m", gt=0.0, le=100_000.0),),
    "vehicle": (
        _number("speed_mps", "m/s", ge=MIN_SPEED_MPS, le=400.0),
        _number("min_turn_radius_m", "m", gt=0.0, le=100_000.0),
        _number("altitude_m", "m", gt=0.0, le=20_000.0),
        _number("eas2tas", "", ge=0.5, le=3.0),
        _number("climb_angle_deg", "deg", ge=1.0, le=60.0),
    ),
    "navigation": (
        _number("dt_s", "s", ge=MIN_DT_S, le=60.0),
        _number("initial_sigma_m", "m", ge=MIN_SIGMA_M, le=MAX_SIGMA_M),
        _number("initial_heading_sigma_deg", "deg", ge=MIN_ANGLE_SIGMA_DEG, le=180.0),
        _number("speed_noise_m_per_sqrt_s", "m/s/sqrt(s)", ge=0.0, le=MAX_SPEED_NOISE),
        _number("gyro_noise_deg_per_sqrt_s", "deg/sqrt(s)", ge=0.0, le=MAX_GYRO_NOISE),
        _number("max_position_sigma_m", "m", ge=MIN_SIGMA_M, le=MAX_SIGMA_M),
        _number("fix_interval_s", "s", gt=0.0, le=86_400.0),
        _number("wind_error_sigma_mps", "m/s", ge=0.0, le=MAX_WIND_ERROR_SIGMA_MPS),
        _number("wind_error_noise_mps_per_sqrt_s", "m/s/sqrt(s)", ge=0.0, le=MAX_WIND_ERROR_NOISE),
        _number("airspeed_scale_sigma", "", ge=0.0, le=MAX_AIRSPEED_SCALE_SIGMA),
        _number("heading_bias_sigma_deg", "deg", ge=0.0, le=MAX_HEADING_BIAS_SIGMA_DEG),
        _choice("fixes", FIX_SOURCES),
        _number("max_fix_accuracy_m", "m", gt=0.0, le=MAX_SIGMA_M),
        _number("fix_gate_m", "m", gt=0.0, le=MAX_SIGMA_M),
        _number("autopilot_velocity_noise_mps_per_sqrt_s", "m/s/sqrt(s)", ge=0.0, le=MAX_AUTOPILOT_VELOCITY_NOISE),
        _number("autopilot_gap_sigma_m", "m", ge=MIN_SIGMA_M, le=MAX_SIGMA_M),
    ),
    "towers": (
        _number("range_m", "m", gt=0.0, le=1_000_000.0),
        _number("range_sigma_m", "m", ge=MIN_SIGMA_M, le=MAX_SIGMA_M),
        _number("bearing_sigma_deg", "deg", ge=MIN_ANGLE_SIGMA_DEG, le=180.0),
    ),
    "guidance": (
        _number("carrot_distance_m", "m", gt=0.0, le=1_000_000.0),
        _number("heading_gain_per_s", "1/s", gt=0.0, le=100.0),
        _number("switch_radius_m", "m", gt=0.0, le=1_000_000.0),
        _choice("law", GUIDANCE_LAWS),
        _number("navl1_period_s", "s", ge=1.0, le=60.0),
        _number("navl1_damping", "", ge=0.6, le=1.0),
        _number("navl1_xtrack_i", "1/s", ge=0.0, le=0.1),
        _number("roll_limit_deg", "deg", gt=0.0, le=89.0),
    ),
    "wind": (
        _number("speed_mps", "m/s", ge=0.0, le=400.0),
        _number("from_deg", "deg", ge=-360.0, le=360.0),
        _number("noise_m_per_sqrt_s", "m/sqrt(s)", ge=0.0, le=100.0),
    ),
    "planner": (
        _choice("objective", OBJECTIVES),
        _choice("method", PLANNER_METHODS),
        _integer("waypoints", ge=0, le=MAX_PLANNER_WAYPOINTS),
        _integer("particles", ge=2, le=100_000),
        _integer("iterations", ge=0, le=1_000_000),
        _integer("seed", ge=0, le=2**63 - 1),
        _number("sigma_weight", "", ge=0.0, le=1.0),
        _number("max_time_s", "s", gt=0.0, le=10 * 86_400.0),
        _number("coverage_margin_m", "m", ge=0.0, le=1_000_000.0),
        _number("time_budget_s", "s", gt=0.0, le=86_400.0),
    ),
    "mission": (
        _choice("autopilot", AUTOPILOTS),
        Limit("takeoff", "boolean"),
        _number("takeoff_altitude_m", "m", gt=0.0, le=20_000.0),
        _number("takeoff_pitch_deg", "deg", ge=0.0, le=90.0),
        _choice("end", MISSION_ENDS),
        _number("loiter_radius_m", "m", gt=0.0, le=100_000.0),
        _number("home_altitude_m", "m", ge=-500.0, le=10_000.0),
    ),
}
