"""The ground side of flying a mission as a state machine, without sockets.

`Flight` arms the vehicle, sets AUTO, sends MAV_CMD_MISSION_START and then
follows the telemetry until the flight is over.  It is driven like the
mission transfers of `mavplan.link.protocol`:

    out = f.start(now_s)            # first message(s)
    out = f.on_message(msg, now_s)  # a message from the vehicle
    out = f.on_timer(now_s)         # call when now_s >= f.deadline_s

until ``f.done``; then ``f.error`` is None (``f.status`` holds what was
seen) or the `LinkError` to raise.  Time is whatever monotonic clock the
caller passes in (`MissionClient.fly` drives it on the real one).

The steps, each bounded:

0. With ``arm_with_position_only`` (a vehicle on fixes from outside: the
   GPS-denied flight), wait until its EKF_STATUS_REPORT says it has an
   absolute horizontal position, within ``arm_ready_timeout_s``
   (`VehicleSetupError` otherwise): ArduPlane accepts ARM before its EKF has
   set its origin, and would fly off on no position at all.
1. ARM (MAV_CMD_COMPONENT_ARM_DISARM 1).  A vehicle that is not ready yet
   (ArduPlane's pre-arm checks take tens of seconds after boot) answers
   MAV_RESULT_TEMPORARILY_REJECTED or FAILED: ARM is sent again every
   ``arm_retry_interval_s`` until ``arm_ready_timeout_s`` has passed.
2. MAV_CMD_DO_SET_MODE AUTO, then wait until a HEARTBEAT's custom_mode
   says AUTO (``mode_confirm_timeout_s``).
3. MAV_CMD_MISSION_START.
4. Follow HEARTBEAT (armed, mode), MISSION_CURRENT (seq, total, state),
   MISSION_ITEM_REACHED, STATUSTEXT, GLOBAL_POSITION_INT and the
   simulator's NAMED_VALUE_FLOAT values (see `FlightStatus`) until the
   flight is over, or `FlightTimeoutError` after ``flight_timeout_s``.

Every command is COMMAND_LONG, sent at most ``command_retries`` times
``command_timeout_s`` apart while no COMMAND_ACK comes
(`TransferTimeoutError`); an ACK other than ACCEPTED is a
`CommandRefusedError` naming the command and the MAV_RESULT.

The flight is over when the mission is complete (MISSION_CURRENT state
COMPLETE, or a STATUSTEXT "Mission complete"), when the vehicle reached the
last item (MISSION_ITEM_REACHED of seq total-1; or, given ``last_item``,
MISSION_CURRENT at it and the vehicle within its acceptance radius; given
an arrival radius (the goal's), a final loiter is reached inside it and on
the loiter's circle, not at the ball's edge: ArduPlane loiters for ever at
a final NAV_LOITER_UNLIM and never reports the mission complete), or when
the vehicle disarmed after it was armed.
After that the machine waits up to ``telemetry_grace_s`` for the arrival
values a simulator sends (GOAL_MISS, ARR_ERR, ARR_TIME).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as _mavlink

from ..common.errors import (
    CommandRefusedError,
    FlightTimeoutError,
    LinkError,
    TransferTimeoutError,
    VehicleSetupError,
)
from ..mission.item import GLOBAL_FRAMES, MissionItem
from .messages import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_MISSION_START,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_FAILED,
    MAV_RESULT_IN_PROGRESS,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MISSION_STATE_COMPLETE,
    CommandAck,
    CommandLong,
    EkfStatusReport,
    GlobalPositionInt,
    Heartbeat,
    LinkMessage,
    MissionCurrent,
    MissionItemReached,
    NamedValueFloat,
    SimState,
    StatusText,
    command_name,
    command_result_name,
)
from .vehicle_clock import VehicleClock

PLANE_MODE_AUTO = _mavlink.PLANE_MODE_AUTO  # ArduPlane's custom mode number of AUTO
MAX_STATUS_TEXTS = 100
EKF_POS_HORIZ_ABS = _mavlink.EKF_POS_HORIZ_ABS  # EKF_STATUS_FLAGS: an absolute horizontal position
EKF_UNINITIALIZED = _mavlink.EKF_UNINITIALIZED
MAX_REACHED = 100_000
MAX_TRACK = 1_000_000  # rows of each recorded track (a 10 h flight at 25 Hz)
MAV_CMD_SET_MESSAGE_INTERVAL = _mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_CMD_NAV_WAYPOINT = _mavlink.MAV_CMD_NAV_WAYPOINT
MAV_CMD_NAV_LOITER_UNLIM = _mavlink.MAV_CMD_NAV_LOITER_UNLIM
MAV_CMD_NAV_LOITER_TURNS = _mavlink.MAV_CMD_NAV_LOITER_TURNS
MAV_CMD_NAV_LOITER_TIME = _mavlink.MAV_CMD_NAV_LOITER_TIME
LOITER_COMMANDS = (MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_LOITER_TIME)
EARTH_RADIUS_M = 6_371_008.8
ARM_RETRY_RESULTS = (MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_FAILED)

PHASE_WAIT_POSITION = "wait for the vehicle's position"
PHASE_ARM = "arm"
PHASE_MODE = "set mode AUTO"
PHASE_CONFIRM_MODE = "confirm mode AUTO"
PHASE_START = "mission start"
PHASE_FOLLOW = "follow"
PHASE_ENDING = "ending"
PHASE_DONE = "done"


@dataclass(frozen=True)
class FlightPolicy:
    """The time limits of one flight (defaults for a real radio and ArduPlane)."""

    command_timeout_s: float = 1.0  # wait this long for a COMMAND_ACK before sending again
    command_retries: int = 3  # sends of one command without an answer
    # keep asking to ARM while the vehicle is not ready, this long (wall clock: ArduPlane's pre-arm checks
    # pass after ~50 s of its own time, which is 50 s on a real vehicle and at SITL speedup 1)
    arm_ready_timeout_s: float = 120.0
    arm_retry_interval_s: float = 1.0
    mode_confirm_timeout_s: float = 5.0  # a HEARTBEAT must say AUTO within this after the ACK
    flight_timeout_s: float = 600.0  # from MISSION_START accepted to the end of the flight
    telemetry_grace_s: float = 1.0  # after the end, wait this long for the arrival values
    auto_mode: int = PLANE_MODE_AUTO
    default_acceptance_radius_m: float = 90.0  # ArduPlane's WP_RADIUS default, when the item has none
    arrival_radius_m: float | None = None  # at the last item: this close counts as arrived (None: its own radius)
    # (MAVLink message id, interval [us]) asked for with MAV_CMD_SET_MESSAGE_INTERVAL at the start, unacknowledged
    message_intervals: tuple[tuple[int, float], ...] = ()
    # ARM only once the vehicle's estimator reports an absolute horizontal position (EKF_STATUS_REPORT):
    # a vehicle on fixes from outside must not fly off before it took them (within arm_ready_timeout_s)
    arm_with_position_only: bool = False

    def __post_init__(self) -> None:
        for name in ("command_timeout_s", "arm_retry_interval_s", "mode_confirm_timeout_s", "flight_timeout_s",
                     "default_acceptance_radius_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value}")
        for name in ("arm_ready_timeout_s", "telemetry_grace_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0, got {value}")
        if self.arrival_radius_m is not None and not (math.isfinite(self.arrival_radius_m)
                                                      and self.arrival_radius_m > 0):
            raise ValueError(f"arrival_radius_m must be > 0, got {self.arrival_radius_m}")
        if not 1 <= self.command_retries <= 100:
            raise ValueError(f"command_retries must be in 1..100, got {self.command_retries}")


@dataclass
class FlightStatus:
    """What the ground knows of the flight so far (handed to the progress callback)."""

    armed: bool = False
    mode: int = -1
    current_seq: int = 0
    total_items: int = 0
    mission_state: int = 0
    est_sigma_m: float = math.nan
    true_error_m: float = math.nan
    goal_miss_m: float = math.nan
    arrival_error_m: float = math.nan
    flight_time_s: float = math.nan
    arrival_time_s: float = math.nan
    max_sigma_m: float = 0.0
    max_true_error_m: float = 0.0
    time_boot_s: float = 0.0
    lat_e7: int | None = None
    lon_e7: int | None = None
    reached: list[int] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    true_lat_e7: int | None = None  # SIMSTATE (a simulator's truth), if sent
    true_lon_e7: int | None = None
    auto_time_s: float = math.nan  # time_boot_s of the launch: AUTO accepted while armed (a simulator's FLT_TIME)
    end_time_s: float = math.nan  # time_boot_s when the flight was over
    ekf_flags: int = 0  # EKF_STATUS_REPORT (ArduPilot), the last one
    ekf_pos_horiz_variance: float = math.nan
    max_ekf_pos_horiz_variance: float = 0.0
    # from the launch on: (time_boot_s, lat_e7, lon_e7) of each GLOBAL_POSITION_INT (estimate) and SIMSTATE (truth)
    est_track: list[tuple[float, int, int]] = field(default_factory=list)
    true_track: list[tuple[float, int, int]] = field(default_factory=list)
    complete: bool = False  # the vehicle said the mission is complete
    reached_last: bool = False  # the vehicle reached the last item
    arm_attempts: int = 0

    @property
    def arrival_known(self) -> bool:
        return all(math.isfinite(x) for x in (self.goal_miss_m, self.arrival_error_m, self.arrival_time_s))


# the simulator's values that belong to one flight (the others describe the vehicle now)
_FLIGHT_VALUES = frozenset({"goal_miss_m", "arrival_error_m", "flight_time_s", "arrival_time_s"})
_NAMED_VALUES = {"EST_SIG": "est_sigma_m", "TRUE_ERR": "true_error_m", "GOAL_MISS": "goal_miss_m",
                 "ARR_ERR": "arrival_error_m", "FLT_TIME": "flight_time_s", "ARR_TIME": "arrival_time_s"}


LOITER_CIRCLE_SLACK = 1.1  # on a loiter's circle: within this times its radius of its centre
# or settled on whatever circle the autopilot flies (ArduPlane widens a loiter by EAS2TAS squared): inside
# the arrival ball, the distance to the centre fell by less than ARRIVAL_SETTLE_M in ARRIVAL_SETTLE_S
ARRIVAL_SETTLE_S = 3.0
ARRIVAL_SETTLE_M = 1.0
MAX_APPROACH_SAMPLES = 4096  # the approach's (time, distance) kept: ARRIVAL_SETTLE_S at 5 Hz is 15


def distance_m(lat1_e7: int, lon1_e7: int, lat2_e7: int, lon2_e7: int) -> float:
    """Great-circle distance between two degE7 positions (haversine, spherical Earth) [m]."""
    p1, p2 = math.radians(lat1_e7 * 1e-7), math.radians(lat2_e7 * 1e-7)
    dp, dl = p2 - p1, math.radians((lon2_e7 - lon1_e7) * 1e-7)
    h = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


def acceptance_radius_m(item: MissionItem, default_m: float) -> float:
    """How close to `item` counts as there: a loiter's radius (param3) plus `default_m`, a
    waypoint's acceptance radius (param2), else `default_m`."""
    if item.command in LOITER_COMMANDS:
        return abs(item.param3) + default_m
    if item.command == MAV_CMD_NAV_WAYPOINT and item.param2 > 0:
        return float(item.param2)
    return default_m


class _Command:
    """One COMMAND_LONG until its COMMAND_ACK."""

    def __init__(self, command: int, params: tuple[float, ...], policy: FlightPolicy) -> None:
        self.command = command
        self.params = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        self.policy = policy
        self.sends = 0  # since the last answer
        self.confirmation = 0

    @property
    def name(self) -> str:
        return command_name(self.command)

    def message(self) -> CommandLong:
        msg = CommandLong(self.command, self.params, min(self.confirmation, 255))  # type: ignore[arg-type]
        self.sends += 1
        self.confirmation += 1
        return msg

    def timeout_error(self) -> LinkError:
        return TransferTimeoutError(f"no COMMAND_ACK for {self.name} after {self.sends} tries of "
                                    f"{self.policy.command_timeout_s:g} s")


class Flight:
    """Arm, AUTO, MISSION_START, then follow the flight to its end (see the module docstring)."""

    name = "flight"

    def __init__(self, policy: FlightPolicy | None = None, last_item: MissionItem | None = None) -> None:
        self.policy = policy or FlightPolicy()
        self.last_item = last_item
        self.status = FlightStatus()
        self.phase = PHASE_ARM
        self.deadline_s = math.inf
        self.done = False
        self.error: LinkError | None = None
        self.ended_by = ""  # "complete", "reached last item", "disarmed"
        self._cmd: _Command | None = None
        self._arm_ready_deadline_s = math.inf
        self._phase_deadline_s = math.inf  # mode confirmation, flight end, telemetry grace
        self._retry_at_s = math.inf  # ARM again at this time (vehicle not ready yet)
        self._was_armed = False
        self._last_refusal = ""
        # since this flight started the vehicle showed it flies it: the mission active, an item reached,
        # or away from the last item (before, it may still be at the end of a mission flown before)
        self._seen_under_way = False
        self.clock = VehicleClock()  # dates the messages that carry no time (a simulator's truth)
        self._launch_from_simulator = False  # auto_time_s refined by a simulator's FLT_TIME
        self._launched = False  # AUTO accepted while armed: this flight started
        self._time_seen = False  # a time-stamped message (GLOBAL_POSITION_INT, NAMED_VALUE_FLOAT) arrived
        self._auto_pending = False  # launched before that: the launch time is the first such message's
        self._approach: list[tuple[float, float]] = []  # (time_boot_s, m to a final loiter's centre) inside the ball

    # -- the driver's three calls -----------------------------------------------------------------
    def start(self, now_s: float) -> list[LinkMessage]:
        self._arm_ready_deadline_s = now_s + self.policy.arm_ready_timeout_s
        streams: list[LinkMessage] = [CommandLong(MAV_CMD_SET_MESSAGE_INTERVAL, (float(mid), float(us), 0.0, 0.0, 0.0,
                                                                                 0.0, 0.0), 0)
                                      for mid, us in self.policy.message_intervals]
        if self.policy.arm_with_position_only:
            self.phase = PHASE_WAIT_POSITION
            self.deadline_s = self._arm_ready_deadline_s
            return streams
        return streams + self._command(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), now_s)

    def _position_known(self) -> bool:
        flags = self.status.ekf_flags
        return bool(flags & EKF_POS_HORIZ_ABS) and not flags & EKF_UNINITIALIZED

    def on_message(self, msg: LinkMessage, now_s: float) -> list[LinkMessage]:
        if self.done:
            return []
        self._observe(msg, now_s)
        if self.phase == PHASE_WAIT_POSITION:
            if isinstance(msg, EkfStatusReport) and self._position_known():
                return self._command(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), now_s, PHASE_ARM)
            return []
        if isinstance(msg, CommandAck):
            return self._on_ack(msg, now_s)
        if self.phase == PHASE_CONFIRM_MODE and isinstance(msg, Heartbeat) and self.status.mode == self.policy.auto_mode:
            return self._command(MAV_CMD_MISSION_START, (0.0, 0.0), now_s, PHASE_START)
        if self.phase == PHASE_FOLLOW:
            self._check_end(now_s)
        if self.phase == PHASE_ENDING and self.status.arrival_known:
            self._finish()
        return []

    def on_timer(self, now_s: float) -> list[LinkMessage]:
        if self.done or now_s < self.deadline_s:
            return []
        cmd = self._cmd
        if cmd is not None:
            if now_s >= self._retry_at_s:  # the vehicle was not ready: ask again
                self._retry_at_s = math.inf
                cmd.sends = 0
                return self._send(cmd, now_s)
            if cmd.sends >= self.policy.command_retries:
                self._finish(cmd.timeout_error())
                return []
            return self._send(cmd, now_s)
        if self.phase == PHASE_WAIT_POSITION:
            s = self.status
            self._finish(VehicleSetupError(
                f"the vehicle's estimator has no absolute position after {self.policy.arm_ready_timeout_s:g} s "
                f"(EKF_STATUS_REPORT flags {s.ekf_flags:#x}): it takes none of the fixes sent (is its GPS a MAVLink "
                "GPS, GPS1_TYPE 14?); not armed"))
        elif self.phase == PHASE_CONFIRM_MODE:
            self._finish(CommandRefusedError(
                f"the vehicle accepted {command_name(MAV_CMD_DO_SET_MODE)} {self.policy.auto_mode} but its "
                f"HEARTBEAT still says mode {self.status.mode} after {self.policy.mode_confirm_timeout_s:g} s"))
        elif self.phase == PHASE_FOLLOW:
            s = self.status
            self._finish(FlightTimeoutError(
                f"the mission did not end within {self.policy.flight_timeout_s:g} s (at item {s.current_seq} of "
                f"{s.total_items}); the vehicle is still flying it"))
        elif self.phase == PHASE_ENDING:
            self._finish()  # the arrival values did not come (a real autopilot does not send them)
        return []

    # -- commands ---------------------------------------------------------------------------------
    def _command(self, command: int, params: tuple[float, ...], now_s: float, phase: str | None = None) -> list[LinkMessage]:
        if phase is not None:
            self.phase = phase
        self._cmd = _Command(command, params, self.policy)
        return self._send(self._cmd, now_s)

    def _send(self, cmd: _Command, now_s: float) -> list[LinkMessage]:
        if cmd.command == MAV_CMD_COMPONENT_ARM_DISARM:
            self.status.arm_attempts += 1
        self.deadline_s = now_s + self.policy.command_timeout_s
        return [cmd.message()]

    def _on_ack(self, ack: CommandAck, now_s: float) -> list[LinkMessage]:
        cmd = self._cmd
        if cmd is None or ack.command != cmd.command:
            return []  # a late ACK of an earlier command
        if ack.result == MAV_RESULT_IN_PROGRESS:
            cmd.sends = 0  # the vehicle is on it: wait for the final ACK
            self.deadline_s = now_s + self.policy.command_timeout_s
            return []
        if ack.result != MAV_RESULT_ACCEPTED:
            if self._retry_at_s < math.inf:
                return []  # a repeated refusal of the same try
            rname = command_result_name(ack.result)
            if cmd.command == MAV_CMD_COMPONENT_ARM_DISARM and ack.result in ARM_RETRY_RESULTS:
                retry_at = now_s + self.policy.arm_retry_interval_s
                if retry_at <= self._arm_ready_deadline_s:
                    self._last_refusal = rname
                    self._retry_at_s = retry_at
                    self.deadline_s = retry_at
                    return []
                self._finish(CommandRefusedError(
                    f"the vehicle answered {cmd.name} with {rname} for {self.policy.arm_ready_timeout_s:g} s "
                    f"({self.status.arm_attempts} tries): it is not ready to arm (pre-arm checks)"))
                return []
            self._finish(CommandRefusedError(f"the vehicle answered {cmd.name} with {rname}"))
            return []
        self._cmd = None
        self._retry_at_s = math.inf
        self.deadline_s = math.inf
        if cmd.command == MAV_CMD_COMPONENT_ARM_DISARM:
            return self._command(MAV_CMD_DO_SET_MODE, (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                                       float(self.policy.auto_mode)), now_s, PHASE_MODE)
        if cmd.command == MAV_CMD_DO_SET_MODE:
            # armed (ARM came first) and now in AUTO: the flight starts here, not at the next HEARTBEAT
            # (up to a heartbeat period later: at a simulator's speedup, many seconds of flight)
            self._launch()
            if self.status.mode == self.policy.auto_mode:
                return self._command(MAV_CMD_MISSION_START, (0.0, 0.0), now_s, PHASE_START)
            self.phase = PHASE_CONFIRM_MODE
            self.deadline_s = now_s + self.policy.mode_confirm_timeout_s
            return []
        # MISSION_START accepted: follow the flight
        self.phase = PHASE_FOLLOW
        self.deadline_s = now_s + self.policy.flight_timeout_s
        self._check_end(now_s)
        return []

    # -- telemetry --------------------------------------------------------------------------------
    def _observe(self, msg: LinkMessage, now_s: float) -> None:
        s = self.status
        if isinstance(msg, Heartbeat):
            if msg.is_vehicle:
                s.armed = msg.armed
                s.mode = int(msg.custom_mode)
                self._was_armed = self._was_armed or (s.armed and self.phase in (PHASE_FOLLOW, PHASE_ENDING))
        elif isinstance(msg, MissionCurrent):
            s.current_seq = msg.seq
            s.total_items = msg.total or s.total_items
            s.mission_state = msg.mission_state
            # what the vehicle says before this flight started belongs to its last one (a mission flown
            # before): complete only once it said the mission was under way again, after MISSION_START
            # was accepted (between AUTO and that, a vehicle at the end of its last flight still says so)
            if self._following():
                last = self.last_item.seq if self.last_item is not None else -1
                if msg.mission_state not in (0, MISSION_STATE_COMPLETE) or (msg.mission_state == 0
                                                                              and msg.seq != last):
                    self._seen_under_way = True
                elif msg.mission_state == MISSION_STATE_COMPLETE and self._seen_under_way:
                    s.complete = True
        elif isinstance(msg, MissionItemReached):
            if self._started() and len(s.reached) < MAX_REACHED:
                s.reached.append(msg.seq)
                self._seen_under_way = True
        elif isinstance(msg, StatusText):
            if len(s.texts) < MAX_STATUS_TEXTS:
                s.texts.append(msg.text)
            if self._following() and msg.text.lower().startswith("mission complete"):
                s.complete = True
        elif isinstance(msg, GlobalPositionInt):
            self._clock(msg.time_boot_ms)
            self.clock.stamp(s.time_boot_s, now_s)
            s.lat_e7, s.lon_e7 = msg.lat_e7, msg.lon_e7
            if self._following() and not self._seen_under_way and not self._near_last_item():
                self._seen_under_way = True  # away from the end: whatever it said before, it flies now
            if self._recording() and len(s.est_track) < MAX_TRACK:
                s.est_track.append((s.time_boot_s, msg.lat_e7, msg.lon_e7))
        elif isinstance(msg, SimState):
            s.true_lat_e7, s.true_lon_e7 = msg.lat_e7, msg.lon_e7
            if self._recording() and len(s.true_track) < MAX_TRACK:
                # the truth carries no time: the vehicle's clock when it came, not the last stamp
                t = self.clock.at(now_s)
                s.true_track.append((t if math.isfinite(t) else s.time_boot_s, msg.lat_e7, msg.lon_e7))
        elif isinstance(msg, EkfStatusReport):
            s.ekf_flags = msg.flags
            s.ekf_pos_horiz_variance = msg.pos_horiz_variance
            s.max_ekf_pos_horiz_variance = max(s.max_ekf_pos_horiz_variance, msg.pos_horiz_variance)
        elif isinstance(msg, NamedValueFloat):
            self._clock(msg.time_boot_ms)
            attr = _NAMED_VALUES.get(msg.name)
            if attr in _FLIGHT_VALUES and not (self._started() and self._seen_under_way):
                attr = None  # a simulator's values of the flight before this one
            if attr is not None:
                setattr(s, attr, msg.value)
                if attr == "est_sigma_m":
                    s.max_sigma_m = max(s.max_sigma_m, msg.value)
                elif attr == "true_error_m":
                    s.max_true_error_m = max(s.max_true_error_m, msg.value)
                elif attr == "flight_time_s" and self._started() and not self._launch_from_simulator:
                    # a simulator's own time since launch: the launch to the step, not to the telemetry
                    s.auto_time_s = s.time_boot_s - msg.value
                    self._launch_from_simulator = True
                    self._auto_pending = False

    def _clock(self, time_boot_ms: int) -> None:
        """The vehicle's time from a time-stamped message; a launch seen before any such message takes it."""
        s = self.status
        s.time_boot_s = time_boot_ms / 1000.0
        self._time_seen = True
        if self._auto_pending:
            s.auto_time_s = s.time_boot_s
            self._auto_pending = False

    def _launch(self) -> None:
        """AUTO accepted while armed: the flight starts now (ArduPlane flies its mission from this moment),
        at the vehicle's time, or at its first time stamp when none came yet."""
        self._launched = True
        if self._time_seen:
            self.status.auto_time_s = self.status.time_boot_s
        else:  # no vehicle time yet (its position stream starts later): the next time-stamped message
            self._auto_pending = True

    def _started(self) -> bool:
        """This flight started: AUTO accepted while armed."""
        return self._launched and self.phase != PHASE_DONE

    def _following(self) -> bool:
        """MISSION_START accepted: what the vehicle says of its mission is of this flight."""
        return self.phase in (PHASE_FOLLOW, PHASE_ENDING)

    def _recording(self) -> bool:
        return math.isfinite(self.status.auto_time_s) and self.phase not in (PHASE_ENDING, PHASE_DONE)

    def _last_item_distance_m(self) -> float:
        """The vehicle's distance from the last item (nan: unknown)."""
        s, item = self.status, self.last_item
        if item is None or item.frame not in GLOBAL_FRAMES or s.lat_e7 is None or s.lon_e7 is None:
            return math.nan
        return distance_m(s.lat_e7, s.lon_e7, item.x, item.y)

    def _near_last_item(self) -> bool:
        """The vehicle's position is within the arrival radius of the last item (False: unknown)."""
        item = self.last_item
        if item is None:
            return False
        radius = self.policy.arrival_radius_m
        if radius is None:
            radius = acceptance_radius_m(item, self.policy.default_acceptance_radius_m)
        elif item.command in LOITER_COMMANDS:
            # a final loiter whose circle lies on or outside the arrival ball never enters it: on its circle
            # (joined from outside, with ArduPlane's L1 overshoot) is as near as the vehicle will come
            radius = max(radius, LOITER_CIRCLE_SLACK * abs(item.param3))
        return self._last_item_distance_m() <= radius

    def _on_final_circle(self) -> bool:
        """Inside the arrival ball of a final loiter, the vehicle is on its circle (True for any other end).

        Given an arrival radius (the scenario's goal), the goal is reached where the autopilot takes it:
        on the loiter's circle (within `LOITER_CIRCLE_SLACK` x its radius), or, on a wider circle than the
        item's (ArduPlane scales it by EAS2TAS squared) or a radius left to the autopilot, once the
        distance to the centre stopped falling (`ARRIVAL_SETTLE_M` in `ARRIVAL_SETTLE_S`).  Not at the
        ball's edge: there the truth is the radius plus the error along the approach away, which is
        outside half of the time however small the error.
        """
        item = self.last_item
        if item is None or self.policy.arrival_radius_m is None or item.command not in LOITER_COMMANDS:
            return True
        d_m, t_s = self._last_item_distance_m(), self.status.time_boot_s
        if d_m <= LOITER_CIRCLE_SLACK * abs(item.param3):
            return True
        a = self._approach
        if not a or t_s > a[-1][0]:
            a.append((t_s, d_m))
        old = [i for i, (t, _) in enumerate(a) if t <= t_s - ARRIVAL_SETTLE_S]
        if old:  # keep the newest sample at least ARRIVAL_SETTLE_S old and what came after it
            del a[:old[-1]]
        del a[1:-MAX_APPROACH_SAMPLES]
        return bool(old) and a[0][1] - d_m < ARRIVAL_SETTLE_M

    def _at_last_item(self) -> bool:
        """Reached the last item: its MISSION_ITEM_REACHED, or MISSION_CURRENT at it and within its radius.

        The last seq is ``last_item.seq`` when known.  Without it, MISSION_CURRENT's total says it,
        and vehicles count it differently: the SITL stub counts every item (last seq = total - 1),
        ArduPilot leaves its home out (last seq = total, as MAVLink's "on last item, sequence ==
        total" says): only the stub's reading is safe to assume there (ArduPilot's total - 1 is a
        real waypoint), so ``fly_mission`` always passes the last item.
        """
        s = self.status
        item = self.last_item
        last = item.seq if item is not None else s.total_items - 1
        if last >= 1 and s.reached and s.reached[-1] == last:
            return True
        # at the last item and near it, in THIS flight: a vehicle still circling the end of the
        # mission it flew before is there too, before it starts again
        if item is None or s.current_seq != item.seq or not (self._seen_under_way and self._near_last_item()):
            self._approach.clear()
            return False
        return self._on_final_circle()

    def _check_end(self, now_s: float) -> None:
        s = self.status
        if self._at_last_item():
            s.reached_last = True
        if s.complete:
            self.ended_by = "complete"
        elif s.reached_last:
            self.ended_by = "reached last item"
        elif self._was_armed and not s.armed:
            self.ended_by = "disarmed"
        else:
            return
        s.end_time_s = s.time_boot_s
        self.phase = PHASE_ENDING
        if s.arrival_known:
            self._finish()
        else:
            self.deadline_s = now_s + self.policy.telemetry_grace_s

    def _finish(self, error: LinkError | None = None) -> None:
        self.done = True
        self.error = error
        self.phase = PHASE_DONE
        self.deadline_s = math.inf
        self._cmd = None
