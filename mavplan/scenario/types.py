"""The scenario as values: frozen dataclasses for each section, and the choices their fields allow.

`mavplan.scenario.load` builds them from YAML (every check there); the rest
of mavplan reads them.  Units are in the names; positions are local
east/north metres about `Scenario.origin`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .geo import LocalFrame
from .wind import ground_speed_mps

# wall time the planner's swarm may take (planner.time_budget_s) [s]
DEFAULT_TIME_BUDGET_S = 120.0

OBJECTIVES = ("time", "covariance", "weighted")
PLANNER_METHODS = ("pso", "graph", "hybrid")
AUTOPILOTS = ("ardupilot", "px4")
MISSION_ENDS = ("waypoint", "loiter", "land")
GUIDANCE_LAWS = ("carrot", "l1")  # mavplan.model.guidance.GUIDANCE_LAWS
# what the estimator fuses from the towers (docs/model.md "Tower fixes: what the autopilot fuses"):
# range_bearing: each tower's range and bearing; gps_input: one isotropic position fix a step, as GPS_INPUT
FIX_SOURCES = ("range_bearing", "gps_input")  # mavplan.model.params.FIX_SOURCES


@dataclass(frozen=True)
class VehicleSpec:
    """The aircraft as the scenario's `vehicle:` section gives it: cruise airspeed, turn radius, altitude."""

    speed_mps: float
    min_turn_radius_m: float
    altitude_m: float = 120.0
    eas2tas: float | None = None  # TAS / EAS of the airspeed command; None: standard atmosphere (mavplan.scenario.atmosphere)
    climb_angle_deg: float | None = None  # climb-out flight-path angle; None: mission.takeoff_pitch_deg

    @property
    def max_turn_rate_rad_s(self) -> float:
        """u_max = v / R_min."""
        return self.speed_mps / self.min_turn_radius_m


FIX_GATE_SIGMAS = 3.0  # the error a plan admits at a fix: this many sigma, inside the autopilot's gate


@dataclass(frozen=True)
class Navigation:
    dt_s: float = 1.0
    initial_sigma_m: float = 5.0
    initial_heading_sigma_deg: float = 2.0
    speed_noise_m_per_sqrt_s: float = 0.5
    gyro_noise_deg_per_sqrt_s: float = 0.05
    max_position_sigma_m: float = 60.0
    fix_interval_s: float | None = None  # None: one fix per tower per step
    # the airframe's error sources (docs/model.md "Airframe error sources"; `mavplan calibrate` fits them)
    wind_error_sigma_mps: float = 0.0  # 1-sigma of each horizontal component of the wind-estimate error [m/s]
    wind_error_noise_mps_per_sqrt_s: float = 0.0  # its random walk [m/s/sqrt(s)]
    airspeed_scale_sigma: float = 0.0  # 1-sigma of k: true airspeed = (1 + k) x believed [-]
    heading_bias_sigma_deg: float = 0.0  # 1-sigma of a constant heading bias [deg]
    fixes: str = "range_bearing"  # one of FIX_SOURCES
    max_fix_accuracy_m: float = 100.0  # gps_input: a fix less accurate than this is withheld [m]
    # the largest position error the autopilot still corrects with a fix (its innovation gate); beyond it
    # the fixes are refused: the bound becomes at most fix_gate_m / FIX_GATE_SIGMAS (None: no gate) [m]
    fix_gate_m: float | None = None
    # gps_input: the autopilot weighs a fix by its own belief of its position, whose velocity is a random
    # walk of this density (docs/model.md "The autopilot's own gain"); 0: the optimal filter [m/s/sqrt(s)]
    autopilot_velocity_noise_mps_per_sqrt_s: float = 0.0
    # that belief's position sigma stops growing here in a long gap (docs/model.md "The autopilot's belief
    # in a gap"; `mavplan calibrate` fits it); None: it grows without limit [m]
    autopilot_gap_sigma_m: float | None = None

    @property
    def position_bound_m(self) -> float:
        """The bound on sigma(t) the plan must meet: max_position_sigma_m, or the fix gate's share if smaller."""
        if self.fix_gate_m is None:
            return self.max_position_sigma_m
        return min(self.max_position_sigma_m, self.fix_gate_m / FIX_GATE_SIGMAS)

    @property
    def gate_binds(self) -> bool:
        """The fix gate, not max_position_sigma_m, sets the bound."""
        return self.position_bound_m < self.max_position_sigma_m

    @property
    def has_airframe_errors(self) -> bool:
        """True when any of the four airframe error sources is nonzero (the augmented model runs)."""
        return (self.wind_error_sigma_mps > 0.0 or self.wind_error_noise_mps_per_sqrt_s > 0.0
                or self.airspeed_scale_sigma > 0.0 or self.heading_bias_sigma_deg > 0.0)

    @property
    def fix_interval_steps(self) -> int:
        """Fixes from one tower are taken at most every this many steps."""
        if self.fix_interval_s is None:
            return 1
        return max(1, round(self.fix_interval_s / self.dt_s))


@dataclass(frozen=True)
class Tower:
    id: str
    east_m: float
    north_m: float
    range_m: float
    range_sigma_m: float = 15.0
    bearing_sigma_deg: float = 3.0


@dataclass(frozen=True)
class Guidance:
    carrot_distance_m: float
    heading_gain_per_s: float
    switch_radius_m: float
    law: str = "carrot"  # carrot: the rabbit-carrot law; l1: ArduPlane's L1 law (docs/model.md "Guidance laws")
    navl1_period_s: float = 15.0  # ArduPlane NAVL1_PERIOD
    navl1_damping: float = 0.75  # NAVL1_DAMPING
    navl1_xtrack_i: float = 0.02  # NAVL1_XTRACK_I [1/s]
    roll_limit_deg: float = 65.0  # ROLL_LIMIT_DEG (the turn rate is also clipped to v / min_turn_radius_m)


@dataclass(frozen=True)
class Wind:
    """The known steady wind (docs/model.md "Wind"): speed, the compass direction it blows FROM, its noise."""

    speed_mps: float = 0.0
    from_deg: float = 0.0
    noise_m_per_sqrt_s: float = 0.0  # wind uncertainty as position process noise: q_wind = noise^2 [m^2/s]

    @property
    def east_mps(self) -> float:
        """East component of the wind vector (where the air goes) [m/s]: -speed sin(from)."""
        return -self.speed_mps * math.sin(math.radians(self.from_deg))

    @property
    def north_mps(self) -> float:
        """North component [m/s]: -speed cos(from)."""
        return -self.speed_mps * math.cos(math.radians(self.from_deg))


@dataclass(frozen=True)
class Planner:
    objective: str = "time"
    method: str = "hybrid"  # better than pso on benchmarks/bench_planners.py
    waypoints: int = 6
    particles: int = 64
    iterations: int = 200
    seed: int = 1
    sigma_weight: float = 0.5  # objective "weighted": 0 = pure time, 1 = pure sigma
    max_time_s: float | None = None  # None: 4 x straight-line time
    coverage_margin_m: float = 0.0  # plan on fixes only this far inside each tower's range
    time_budget_s: float = DEFAULT_TIME_BUDGET_S  # the swarm stops after this much wall time (best so far); so does the certificate's bisection


@dataclass(frozen=True)
class MissionOptions:
    """How a plan becomes MAVLink mission items (see mavplan.mission.build)."""

    autopilot: str = "ardupilot"  # ardupilot: home at seq 0; px4: no home item
    takeoff: bool = True
    takeoff_altitude_m: float | None = None  # None: vehicle.altitude_m
    takeoff_pitch_deg: float = 15.0
    end: str = "loiter"  # waypoint | loiter | land
    loiter_radius_m: float | None = None  # None: vehicle.min_turn_radius_m
    home_altitude_m: float | None = None  # AMSL; None: origin.alt_m


@dataclass(frozen=True)
class Scenario:
    name: str
    origin: LocalFrame
    start_east_m: float
    start_north_m: float
    start_heading_deg: float
    goal_east_m: float
    goal_north_m: float
    goal_radius_m: float
    vehicle: VehicleSpec
    navigation: Navigation
    towers: tuple[Tower, ...]
    guidance: Guidance
    planner: Planner
    mission: MissionOptions = field(default_factory=MissionOptions)
    source: str = "<scenario>"
    wind: Wind = field(default_factory=Wind)
    override_vehicle: tuple[str, ...] = ()  # keys whose value wins over the vehicle's parameters (plan --vehicle)

    @property
    def straight_line_m(self) -> float:
        return math.hypot(self.goal_east_m - self.start_east_m, self.goal_north_m - self.start_north_m)

    @property
    def straight_line_time_s(self) -> float:
        """Time to fly the straight line S -> G at cruise speed (ground speed in the wind), minus the goal radius."""
        return max(0.0, self.straight_line_m - self.goal_radius_m) / self.ground_speed_to_goal_mps

    @property
    def ground_speed_to_goal_mps(self) -> float:
        """Ground speed [m/s] along S -> G in the scenario's wind (the airspeed in calm air)."""
        de = self.goal_east_m - self.start_east_m
        dn = self.goal_north_m - self.start_north_m
        return float(ground_speed_mps(self.vehicle.speed_mps, self.wind.east_mps, self.wind.north_mps, de, dn))

    @property
    def max_time_s(self) -> float:
        if self.planner.max_time_s is not None:
            return self.planner.max_time_s
        return 4.0 * max(self.straight_line_time_s, self.navigation.dt_s)

