"""Fly the mission on the vehicle: arm, AUTO, start, follow the telemetry to the end.

The ground side of `mavplan fly` and `mavplan demo`.  One pymavlink link,
decoded with a MAVLink 2 codec of its own (as `mavplan.link.transport`
does).  Every wait is bounded: the heartbeat by ``heartbeat_timeout_s``,
each command by ``COMMAND_RETRIES`` x ``COMMAND_TIMEOUT_S``, the whole
flight by ``timeout_s`` (wall clock).

The vehicle's telemetry that is read (what the SITL stub and ArduPlane send):
HEARTBEAT (armed, custom mode), MISSION_CURRENT (seq, total, mission state),
MISSION_ITEM_REACHED, STATUSTEXT, and NAMED_VALUE_FLOAT ``EST_SIG``
(on-board 1-sigma, m), ``TRUE_ERR`` (true position error, m) and
``GOAL_MISS`` (true distance to the goal on arrival, m), ``ARR_ERR`` (true
error on arrival, m) and ``FLT_TIME`` (s since launch), where the vehicle is
a simulator that knows its truth.  The mission has ended when
MISSION_CURRENT says COMPLETE or a STATUSTEXT says "Mission complete", or
the vehicle disarmed after it started.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .errors import MissionRejectedError, NoHeartbeatError, TransferTimeoutError, UsageError, VerificationError
from .link.transport import check_connect_string

M = mavlink2
PLANE_MODE_AUTO = 10
COMMAND_TIMEOUT_S = 1.0
COMMAND_RETRIES = 3
MAX_READS_PER_POLL = 256
MISSION_STATE_COMPLETE = 5
GCS_SYSTEM = 255
GCS_COMPONENT = 190
MAX_STATUS_TEXTS = 100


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
    reached: list[int] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    complete: bool = False


@dataclass(frozen=True)
class FlightOutcome:
    """The end of a flight, for the summary and --json."""

    completed: bool
    reached: tuple[int, ...]
    total_items: int
    all_reached_in_order: bool
    final_true_error_m: float
    goal_miss_m: float
    max_true_error_m: float
    max_sigma_m: float
    flight_time_s: float
    wall_s: float
    texts: tuple[str, ...]

    def as_dict(self) -> dict:
        def num(x):
            return None if not math.isfinite(x) else round(float(x), 3)

        return {"completed": self.completed, "reached": list(self.reached), "total_items": self.total_items,
                "all_reached_in_order": self.all_reached_in_order, "final_true_error_m": num(self.final_true_error_m),
                "goal_miss_m": num(self.goal_miss_m), "max_true_error_m": num(self.max_true_error_m),
                "max_sigma_m": num(self.max_sigma_m), "flight_time_s": num(self.flight_time_s),
                "wall_s": round(self.wall_s, 3), "texts": list(self.texts)}


class _Writer:
    def __init__(self, conn) -> None:
        self._conn = conn

    def write(self, buf: bytes) -> None:
        self._conn.write(buf)


def reached_in_order(reached: list[int] | tuple[int, ...], total_items: int) -> bool:
    """True when MISSION_ITEM_REACHED came for every item 1..total-1, each once, in order
    (seq 0 is home; a mission flown by the stub has only navigation items after it)."""
    return total_items > 1 and list(reached) == list(range(1, total_items))


class FlightLink:
    """One ground station following one vehicle."""

    def __init__(self, connect: str, heartbeat_timeout_s: float = 10.0, target_system: int | None = None) -> None:
        device, baud = check_connect_string(connect)
        if not heartbeat_timeout_s > 0:
            raise UsageError(f"--heartbeat-timeout-s must be > 0, got {heartbeat_timeout_s}")
        self.connect = connect
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.target_system = target_system
        try:
            self._conn = mavutil.mavlink_connection(device, baud=baud or 57600, source_system=GCS_SYSTEM,
                                                    source_component=GCS_COMPONENT, autoreconnect=False, retries=1)
        except (OSError, ValueError) as exc:
            raise NoHeartbeatError(f"cannot open link {connect}: {getattr(exc, 'strerror', None) or exc}") from None
        self._mav = mavlink2.MAVLink(_Writer(self._conn), srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
        self._mav.robust_parsing = True
        self._conn.mav = self._mav
        self._conn.first_byte = False
        self.target: tuple[int, int] | None = None
        self.status = FlightStatus()
        self._next_hb = 0.0
        self._acks: dict[int, int] = {}

    def close(self) -> None:
        try:
            self._conn.close()
        except OSError:
            pass

    def __enter__(self) -> FlightLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- plumbing ---------------------------------------------------------------------------------
    def _gcs_heartbeat(self, now: float) -> None:
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            self._mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)

    def _poll(self, timeout_s: float) -> None:
        self._gcs_heartbeat(time.monotonic())
        if timeout_s > 0 and not self._conn.select(timeout_s):
            return
        for _ in range(MAX_READS_PER_POLL):
            try:
                data = self._conn.recv()
            except OSError:
                data = b""
            if not data:
                break
            if isinstance(data, str):
                data = data.encode("latin-1")
            for m in self._mav.parse_buffer(data) or []:
                self._on_message(m)

    def _on_message(self, m) -> None:
        kind = m.get_type()
        if kind == "BAD_DATA":
            return
        src = (m.get_srcSystem(), m.get_srcComponent())
        if kind == "HEARTBEAT":
            if m.type == M.MAV_TYPE_GCS:
                return
            if self.target is None and (self.target_system is None or src[0] == self.target_system):
                self.target = src
            if src == self.target:
                self.status.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                self.status.mode = int(m.custom_mode)
            return
        if self.target is None or src != self.target:
            return
        s = self.status
        if kind == "COMMAND_ACK":
            self._acks[int(m.command)] = int(m.result)
        elif kind == "MISSION_CURRENT":
            s.current_seq = int(m.seq)
            s.total_items = int(getattr(m, "total", 0) or s.total_items)
            s.mission_state = int(getattr(m, "mission_state", 0))
            if s.mission_state == MISSION_STATE_COMPLETE:
                s.complete = True
        elif kind == "MISSION_ITEM_REACHED":
            if len(s.reached) < 100_000:
                s.reached.append(int(m.seq))
        elif kind == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode("ascii", "replace")
            text = text.rstrip("\x00")
            if len(s.texts) < MAX_STATUS_TEXTS:
                s.texts.append(text)
            if text.lower().startswith("mission complete"):
                s.complete = True
        elif kind == "GLOBAL_POSITION_INT":
            s.time_boot_s = m.time_boot_ms / 1000.0
        elif kind == "NAMED_VALUE_FLOAT":
            name = m.name if isinstance(m.name, str) else m.name.decode("ascii", "replace")
            name = name.rstrip("\x00")
            value = float(m.value)
            if name == "EST_SIG":
                s.est_sigma_m = value
                s.max_sigma_m = max(s.max_sigma_m, value)
            elif name == "TRUE_ERR":
                s.true_error_m = value
                s.max_true_error_m = max(s.max_true_error_m, value)
            elif name == "GOAL_MISS":
                s.goal_miss_m = value
            elif name == "ARR_ERR":
                s.arrival_error_m = value
            elif name == "FLT_TIME":
                s.flight_time_s = value
            elif name == "ARR_TIME":
                s.arrival_time_s = value
            s.time_boot_s = m.time_boot_ms / 1000.0

    # -- steps ------------------------------------------------------------------------------------
    def wait_heartbeat(self) -> tuple[int, int]:
        deadline = time.monotonic() + self.heartbeat_timeout_s
        while self.target is None:
            now = time.monotonic()
            if now >= deadline:
                raise NoHeartbeatError(f"no HEARTBEAT from a vehicle on {self.connect} within "
                                       f"{self.heartbeat_timeout_s:g} s")
            self._poll(min(0.25, deadline - now))
        return self.target

    def command(self, command: int, *params: float) -> None:
        """COMMAND_LONG with retries until its COMMAND_ACK; MissionRejectedError unless ACCEPTED."""
        assert self.target is not None
        p = list(params) + [0.0] * (7 - len(params))
        name = M.enums["MAV_CMD"][command].name if command in M.enums["MAV_CMD"] else str(command)
        self._acks.pop(command, None)
        for attempt in range(COMMAND_RETRIES):
            self._mav.command_long_send(self.target[0], self.target[1], command, attempt, *p)
            deadline = time.monotonic() + COMMAND_TIMEOUT_S
            while time.monotonic() < deadline:
                self._poll(min(0.1, max(0.0, deadline - time.monotonic())))
                if command in self._acks:
                    result = self._acks[command]
                    if result != M.MAV_RESULT_ACCEPTED:
                        rname = M.enums["MAV_RESULT"][result].name if result in M.enums["MAV_RESULT"] else str(result)
                        raise MissionRejectedError(f"the vehicle answered {name} with {rname}")
                    return
        raise TransferTimeoutError(f"no COMMAND_ACK for {name} after {COMMAND_RETRIES} tries of "
                                   f"{COMMAND_TIMEOUT_S:g} s")

    def start_mission(self) -> None:
        """Arm, mode AUTO, MISSION_START (ArduPlane's order)."""
        self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        self.command(M.MAV_CMD_DO_SET_MODE, float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(PLANE_MODE_AUTO))
        self.command(M.MAV_CMD_MISSION_START, 0.0, 0.0)

    def follow(self, timeout_s: float, progress: Callable[[FlightStatus], None] | None = None) -> None:
        """Read telemetry until the mission ended (or TransferTimeoutError after `timeout_s`)."""
        deadline = time.monotonic() + timeout_s
        started_armed = False
        end_seen_at = None
        while True:
            now = time.monotonic()
            if now >= deadline:
                raise TransferTimeoutError(
                    f"the mission did not end within {timeout_s:g} s (at item {self.status.current_seq} of "
                    f"{self.status.total_items}); the vehicle is still flying it")
            self._poll(min(0.1, deadline - now))
            s = self.status
            started_armed = started_armed or s.armed
            if progress is not None:
                progress(s)
            ended = s.complete or (started_armed and not s.armed)
            if ended and end_seen_at is None:
                end_seen_at = time.monotonic()
            # after the end, wait a moment for the last telemetry (GOAL_MISS, TRUE_ERR) to arrive
            arrival_known = all(math.isfinite(x) for x in (s.goal_miss_m, s.arrival_error_m, s.arrival_time_s))
            if end_seen_at is not None and (arrival_known or time.monotonic() - end_seen_at > 1.0):
                return


def fly_mission(connect: str, timeout_s: float = 600.0, heartbeat_timeout_s: float = 10.0,
                target_system: int | None = None,
                progress: Callable[[FlightStatus], None] | None = None) -> FlightOutcome:
    """Arm, AUTO, start, and follow the flight to the end of the mission."""
    start = time.monotonic()
    with FlightLink(connect, heartbeat_timeout_s, target_system) as link:
        link.wait_heartbeat()
        link.start_mission()
        link.follow(timeout_s, progress)
        s = link.status
        total = s.total_items
        return FlightOutcome(
            completed=s.complete, reached=tuple(s.reached), total_items=total,
            all_reached_in_order=reached_in_order(s.reached, total), final_true_error_m=s.arrival_error_m if math.isfinite(s.arrival_error_m) else s.true_error_m,
            goal_miss_m=s.goal_miss_m, max_true_error_m=s.max_true_error_m, max_sigma_m=s.max_sigma_m,
            flight_time_s=s.arrival_time_s if math.isfinite(s.arrival_time_s) else s.flight_time_s, wall_s=time.monotonic() - start, texts=tuple(s.texts))


def check_outcome(outcome: FlightOutcome, goal_radius_m: float | None = None) -> None:
    """VerificationError (exit 14) when the mission did not end, skipped items, or missed the goal."""
    if not outcome.completed:
        raise VerificationError("the vehicle stopped before the mission ended (disarmed or landed early)")
    if not outcome.all_reached_in_order:
        raise VerificationError(f"items reached {list(outcome.reached)} are not every item 1..{outcome.total_items - 1} "
                                "in order")
    if goal_radius_m is not None and math.isfinite(outcome.goal_miss_m) and outcome.goal_miss_m > goal_radius_m:
        raise VerificationError(f"the vehicle believed it arrived {outcome.goal_miss_m:.1f} m from the goal, outside "
                                f"its {goal_radius_m:g} m radius")
