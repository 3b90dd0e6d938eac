"""`MissionItem`: one MAVLink mission item, as MISSION_ITEM_INT carries it.

The one value every mission format, the link and the SITL stub share.
For global frames ``x``/``y`` are latitude/longitude in degE7 integers
(rounded, never truncated); ``z`` is altitude in metres in the frame's
reference.  Parameters are float32 on the wire; they are kept as Python
floats here and compared as float32 where the wire is involved.
"""

from __future__ import annotations

from dataclasses import dataclass

# MAV_FRAME values used by mavplan (common.xml)
MAV_FRAME_GLOBAL = 0
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11

# MAV_CMD values used by mavplan
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22

MAV_MISSION_TYPE_MISSION = 0


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0  # latitude degE7 for global frames
    y: int = 0  # longitude degE7 for global frames
    z: float = 0.0  # altitude, m
    mission_type: int = MAV_MISSION_TYPE_MISSION

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7


def deg_to_e7(value_deg: float) -> int:
    """Degrees -> degE7 integer, rounded half away from zero (never truncated)."""
    scaled = value_deg * 1e7
    return int(scaled + 0.5) if scaled >= 0 else -int(-scaled + 0.5)
