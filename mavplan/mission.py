"""A planned path -> the MAVLink mission items an autopilot flies.

The planner's path is the polyline ``S, W1 .. WK, G`` (docs/model.md).  It
becomes, for ``mission.autopilot: ardupilot`` (the default):

    seq 0     home at S: NAV_WAYPOINT, frame GLOBAL (0), z = home AMSL
              (``mission.home_altitude_m``, default ``origin.alt_m``).
              ArduPilot keeps home at seq 0 and replaces it with its own
              home on upload; ground stations draw it.
    seq 1     NAV_TAKEOFF (if ``mission.takeoff``): param1 = takeoff pitch,
              z = ``takeoff_altitude_m`` (default cruise altitude)
    ...       NAV_WAYPOINT for W1..WK, z = ``vehicle.altitude_m``,
              param2 = acceptance radius = ``guidance.switch_radius_m``
              (so the autopilot switches where the planner did)
    last      the end at G (``mission.end``):
              waypoint: NAV_WAYPOINT, acceptance radius = ``goal.radius_m``;
              loiter:   NAV_LOITER_UNLIM, param3 = ``loiter_radius_m``
                        (default ``vehicle.min_turn_radius_m``; positive =
                        clockwise, as ArduPilot and PX4 read it);
              land:     NAV_LAND, z = 0 (G assumed at home elevation).

Every item but home is in MAV_FRAME_GLOBAL_RELATIVE_ALT (3): altitudes are
above home, as both autopilots expect for a mission flown from its launch
point.  For ``px4`` the list differs in two ways: there is no home item
(PX4 takes home from where it armed; seq 0 is the takeoff or the first
waypoint), and param4 (yaw) is NaN, MAVLink's "keep the current yaw
behaviour", as QGroundControl writes PX4 missions; ArduPilot gets 0.

The takeoff item carries a position on both autopilots: the climb-out
point, on the start heading at the distance a climb at the takeoff pitch
needs to reach takeoff altitude (``alt / tan(pitch)``, pitch at least 5
degrees, at least ``min_turn_radius_m``).  PX4 fixed-wing climbs out on the
course from the launch point towards that position; ArduPlane ignores the
position (it climbs out on its current heading), and ground stations draw
the item in the right place instead of at 0, 0.

Parameters and altitudes are float32 on the wire; they are stored here
already rounded to float32, so what the item holds is what is sent.
`mavplan.mission_path.flown_path` reads a mission back to the path flown.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import UsageError
from .mission_item import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MissionItem,
    deg_to_e7,
)
from .scenario import Scenario

MAX_MISSION_ITEMS = 10_000
MIN_CLIMB_PITCH_DEG = 5.0


def f32(value: float) -> float:
    """`value` rounded to the nearest float32 (NaN stays NaN), as a Python float."""
    return float(np.float32(value))


def mission_items(scenario: Scenario, waypoints_en: np.ndarray) -> list[MissionItem]:
    """The mission for the planned waypoints ``W1..WK`` (a ``(K, 2)`` east/north array, metres)."""
    wps = np.asarray(waypoints_en, dtype=float)
    if wps.ndim == 1 and wps.size == 0:
        wps = wps.reshape(0, 2)
    if wps.ndim != 2 or wps.shape[1] != 2:
        raise UsageError(f"waypoints_en must have shape (K, 2), got {wps.shape}")
    if not np.all(np.isfinite(wps)):
        raise UsageError("waypoints_en holds a non-finite coordinate")
    if wps.shape[0] + 3 > MAX_MISSION_ITEMS:
        raise UsageError(f"{wps.shape[0]} waypoints make more than {MAX_MISSION_ITEMS} mission items")

    opts = scenario.mission
    px4 = opts.autopilot == "px4"
    yaw = math.nan if px4 else 0.0
    frame = scenario.origin
    cruise_alt = f32(scenario.vehicle.altitude_m)
    items: list[MissionItem] = []

    def add(command: int, x: int, y: int, z: float, p1=0.0, p2=0.0, p3=0.0, p4=0.0):
        items.append(
            MissionItem(
                seq=len(items),
                frame=MAV_FRAME_GLOBAL_RELATIVE_ALT,
                command=command,
                current=0,
                autocontinue=1,
                param1=f32(p1),
                param2=f32(p2),
                param3=f32(p3),
                param4=f32(p4),
                x=x,
                y=y,
                z=f32(z),
            )
        )

    def latlon_e7(east_m: float, north_m: float) -> tuple[int, int]:
        lat, lon = frame.latlon_from_en(east_m, north_m)
        return deg_to_e7(float(lat)), deg_to_e7(float(lon))

    if not px4:
        items.append(home_item(scenario))

    if opts.takeoff:
        takeoff_alt = opts.takeoff_altitude_m if opts.takeoff_altitude_m is not None else scenario.vehicle.altitude_m
        east, north = climb_out_point_en(scenario)
        t_lat, t_lon = latlon_e7(east, north)
        add(MAV_CMD_NAV_TAKEOFF, t_lat, t_lon, takeoff_alt, p1=opts.takeoff_pitch_deg, p4=yaw)

    if len(wps):
        lat, lon = frame.latlon_from_en(wps[:, 0], wps[:, 1])
        for lat_deg, lon_deg in zip(np.atleast_1d(lat), np.atleast_1d(lon)):
            add(
                MAV_CMD_NAV_WAYPOINT,
                deg_to_e7(float(lat_deg)),
                deg_to_e7(float(lon_deg)),
                cruise_alt,
                p2=scenario.guidance.switch_radius_m,
                p4=yaw,
            )

    g_lat, g_lon = latlon_e7(scenario.goal_east_m, scenario.goal_north_m)
    if opts.end == "waypoint":
        add(MAV_CMD_NAV_WAYPOINT, g_lat, g_lon, cruise_alt, p2=scenario.goal_radius_m, p4=yaw)
    elif opts.end == "loiter":
        radius = opts.loiter_radius_m if opts.loiter_radius_m is not None else scenario.vehicle.min_turn_radius_m
        add(MAV_CMD_NAV_LOITER_UNLIM, g_lat, g_lon, cruise_alt, p3=radius, p4=yaw)
    else:  # land
        add(MAV_CMD_NAV_LAND, g_lat, g_lon, 0.0, p4=yaw)
    return items


def climb_out_point_en(scenario: Scenario) -> tuple[float, float]:
    """Where the takeoff item sits: on the start heading, where the climb ends."""
    opts = scenario.mission
    alt = opts.takeoff_altitude_m if opts.takeoff_altitude_m is not None else scenario.vehicle.altitude_m
    pitch_rad = math.radians(max(opts.takeoff_pitch_deg, MIN_CLIMB_PITCH_DEG))
    distance_m = max(alt / math.tan(pitch_rad), scenario.vehicle.min_turn_radius_m)
    heading_rad = math.radians(scenario.start_heading_deg)  # compass: 0 = north, clockwise
    return (
        scenario.start_east_m + distance_m * math.sin(heading_rad),
        scenario.start_north_m + distance_m * math.cos(heading_rad),
    )


def home_item(scenario: Scenario) -> MissionItem:
    """The ArduPilot-style home item (seq 0) at S, also for PX4 files that need one."""
    lat, lon = scenario.origin.latlon_from_en(scenario.start_east_m, scenario.start_north_m)
    alt = scenario.mission.home_altitude_m
    return MissionItem(
        seq=0,
        frame=MAV_FRAME_GLOBAL,
        command=MAV_CMD_NAV_WAYPOINT,
        x=deg_to_e7(float(lat)),
        y=deg_to_e7(float(lon)),
        z=f32(alt if alt is not None else scenario.origin.alt_m),
    )


def is_home_item(item: MissionItem) -> bool:
    """True for exactly the home item `home_item` writes (frame GLOBAL, zero params, autocontinue).

    The file formats use it to move home into a file's home slot and back
    without losing a bit.  Whether a vehicle takes seq 0 as home (and does
    not fly it) is the looser `mavplan.mission_path.is_home`: any
    NAV_WAYPOINT at seq 0 in frame 0 or 5.
    """
    return (
        item.seq == 0
        and item.command == MAV_CMD_NAV_WAYPOINT
        and item.frame == MAV_FRAME_GLOBAL
        and item.autocontinue == 1
        and all(p == 0.0 and math.copysign(1.0, p) > 0 for p in (item.param1, item.param2, item.param3, item.param4))
    )
