"""The mission-protocol messages the ground side deals with, as plain values.

The protocol state machines (`mavplan.link.protocol`) take and return these;
only `mavplan.link.transport` knows pymavlink's message classes.  Result
codes are named through pymavlink's generated MAV_MISSION_RESULT enum.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as _mavlink

from ..mission_item import MAV_MISSION_TYPE_MISSION, MissionItem

# MAV_MISSION_RESULT values the protocol logic branches on (common.xml)
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED_FRAME = 2
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15

# MAV_TYPE / MAV_AUTOPILOT values used to tell a vehicle from a ground station
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8

# non-INT frame each *_INT frame comes back as from ArduPilot
INT_FRAME_TO_FLOAT_FRAME = {5: 0, 6: 3, 11: 10}


def result_name(result: int) -> str:
    """MAV_MISSION_RESULT code -> its name, e.g. 13 -> 'MAV_MISSION_INVALID_SEQUENCE'."""
    entry = _mavlink.enums["MAV_MISSION_RESULT"].get(result)
    if entry is None or entry.name.endswith("_ENUM_END"):
        return f"unknown MAV_MISSION_RESULT {result}"
    return entry.name


def mission_type_name(mission_type: int) -> str:
    entry = _mavlink.enums["MAV_MISSION_TYPE"].get(mission_type)
    if entry is None or entry.name.endswith("_ENUM_END"):
        return f"unknown MAV_MISSION_TYPE {mission_type}"
    return entry.name


@dataclass(frozen=True)
class Heartbeat:
    type: int
    autopilot: int
    base_mode: int = 0
    system_status: int = 0

    @property
    def is_vehicle(self) -> bool:
        return self.type != MAV_TYPE_GCS and self.autopilot != MAV_AUTOPILOT_INVALID


@dataclass(frozen=True)
class MissionCount:
    count: int
    mission_type: int = MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True)
class MissionRequest:
    """MISSION_REQUEST_INT, or the legacy MISSION_REQUEST when ``legacy``."""

    seq: int
    mission_type: int = MAV_MISSION_TYPE_MISSION
    legacy: bool = False


@dataclass(frozen=True)
class MissionItemInt:
    """MISSION_ITEM_INT carrying one item (always sent as the INT message)."""

    item: MissionItem


@dataclass(frozen=True)
class MissionAck:
    result: int
    mission_type: int = MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True)
class MissionRequestList:
    mission_type: int = MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True)
class MissionClearAll:
    mission_type: int = MAV_MISSION_TYPE_MISSION


LinkMessage = Heartbeat | MissionCount | MissionRequest | MissionItemInt | MissionAck | MissionRequestList | MissionClearAll
