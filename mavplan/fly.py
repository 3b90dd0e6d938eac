"""Fly the mission on the vehicle: arm, AUTO, start, follow the telemetry to the end.

The ground side of `mavplan fly` and `mavplan demo`: the `Flight` state
machine of `mavplan.link.flight` (every step and every time limit is
described there) driven by `MissionClient.fly` over the one
`MavlinkTransport` of the link package.  Every wait is bounded: the
heartbeat by ``heartbeat_timeout_s``, each command by ``COMMAND_RETRIES``
x ``COMMAND_TIMEOUT_S``, getting ready to arm by ``arm_ready_timeout_s``,
the flight by ``timeout_s`` (wall clock).

The vehicle's telemetry that is read (what the SITL stub and ArduPlane send):
HEARTBEAT (armed, custom mode), MISSION_CURRENT (seq, total, mission state),
MISSION_ITEM_REACHED, STATUSTEXT, and NAMED_VALUE_FLOAT ``EST_SIG``
(on-board 1-sigma, m), ``TRUE_ERR`` (true position error, m) and
``GOAL_MISS`` (true distance to the goal on arrival, m), ``ARR_ERR`` (true
error on arrival, m) and ``FLT_TIME`` (s since launch), where the vehicle is
a simulator that knows its truth.  The flight is over when the mission is
complete (MISSION_CURRENT COMPLETE or a STATUSTEXT "Mission complete"), the
vehicle reached the last item, or it disarmed after it started.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from .errors import UsageError, VerificationError
from .link.client import LinkOptions, MissionClient
from .link.flight import Flight, FlightPolicy, FlightStatus
from .link.transport import MavlinkTransport, check_connect_string
from .mission_item import MissionItem

__all__ = ["FlightOutcome", "FlightStatus", "check_outcome", "fly_mission", "reached_in_order"]

COMMAND_TIMEOUT_S = 1.0
COMMAND_RETRIES = 3
GCS_SYSTEM = 255
GCS_COMPONENT = 190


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


def reached_in_order(reached: list[int] | tuple[int, ...], total_items: int) -> bool:
    """True when MISSION_ITEM_REACHED came for every item 1..total-1, each once, in order
    (seq 0 is home; a mission flown by the stub has only navigation items after it)."""
    return total_items > 1 and list(reached) == list(range(1, total_items))


def fly_mission(connect: str, timeout_s: float = 600.0, heartbeat_timeout_s: float = 10.0,
                target_system: int | None = None,
                progress: Callable[[FlightStatus], None] | None = None,
                arm_ready_timeout_s: float = 60.0, last_item: MissionItem | None = None) -> FlightOutcome:
    """Arm, AUTO, start, and follow the flight to the end of the mission.

    ``arm_ready_timeout_s``: how long to keep asking to ARM while the vehicle
    answers TEMPORARILY_REJECTED / FAILED (not ready yet).  ``last_item``: the
    mission's last item, if known; then being at it (within its acceptance
    radius) ends the flight too.
    """
    check_connect_string(connect)
    if not heartbeat_timeout_s > 0:
        raise UsageError(f"--heartbeat-timeout-s must be > 0, got {heartbeat_timeout_s}")
    try:
        policy = FlightPolicy(command_timeout_s=COMMAND_TIMEOUT_S, command_retries=COMMAND_RETRIES,
                              arm_ready_timeout_s=arm_ready_timeout_s, flight_timeout_s=timeout_s)
    except ValueError as exc:
        raise UsageError(f"fly: {exc}") from None
    start = time.monotonic()
    with MavlinkTransport(connect, source_system=GCS_SYSTEM, source_component=GCS_COMPONENT) as transport:
        client = MissionClient(transport, LinkOptions(heartbeat_timeout_s=heartbeat_timeout_s,
                                                      target_system=target_system))
        client.wait_heartbeat()
        s = client.fly(Flight(policy, last_item), progress)
    total = s.total_items
    return FlightOutcome(
        completed=s.complete or s.reached_last, reached=tuple(s.reached), total_items=total,
        all_reached_in_order=reached_in_order(s.reached, total),
        final_true_error_m=s.arrival_error_m if math.isfinite(s.arrival_error_m) else s.true_error_m,
        goal_miss_m=s.goal_miss_m, max_true_error_m=s.max_true_error_m, max_sigma_m=s.max_sigma_m,
        flight_time_s=s.arrival_time_s if math.isfinite(s.arrival_time_s) else s.flight_time_s,
        wall_s=time.monotonic() - start, texts=tuple(s.texts))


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
