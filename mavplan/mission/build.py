"""A planned path -> the MAVLink mission items an autopilot flies.

The planner's path is the polyline ``S, W1 .. WK, G`` (docs/model.md).  It
becomes, for ``mission.autopilot: ardupilot`` (the default):

    seq 0     home at S: NAV_WAYPOINT, frame GLOBAL (0), z = home AMSL
              (``mission.home_altitude_m``, default ``origin.alt_m``).
              ArduPilot keeps home at seq 0 and replaces it with its own
              home on upload; ground stations draw it.
    seq 1     NAV_TAKEOFF (if ``mission.takeoff``): param1 = takeoff pitch,
              z = ``takeoff_altitude_m`` (default cruise altitude)
    next      DO_CHANGE_SPEED: param1 = 0 (airspeed), param2 = the airspeed
              to hold, param3 = -1 (throttle unchanged), param4 = 0; frame
              MAV_FRAME_MISSION (2), no position, as QGroundControl writes
              it; in the same place for PX4.  ArduPlane 4.7 (SITL,
              measured) starts it when the takeoff completes: it climbs
              out at full throttle whatever the speed (the plan's climb-out
              leg at cruise speed is the approximation), and holds the
              speed from there to the end.
    ...       NAV_WAYPOINT for W1..WK, z = ``vehicle.altitude_m``,
              param2 = acceptance radius = ``guidance.switch_radius_m``
              (so the autopilot switches where the planner did)
    last      the end at G (``mission.end``):
              waypoint: NAV_WAYPOINT, acceptance radius = ``goal.radius_m``;
              loiter:   NAV_LOITER_UNLIM, param3 = ``loiter_radius_m``
                        (default ``vehicle.min_turn_radius_m``; positive =
                        clockwise, as ArduPilot and PX4 read it);
              land:     NAV_LAND, z = 0 (G assumed at home elevation).

The speed item: autopilots hold the airspeed the pitot measures, the
equivalent airspeed (EAS); the planner's ``vehicle.speed_mps`` is the true
airspeed (TAS), the speed through the air.  The item says
``speed_mps / EAS2TAS`` with EAS2TAS from the standard atmosphere at the
cruise altitude AMSL (home AMSL + ``vehicle.altitude_m``;
`mavplan.scenario.atmosphere`), or ``vehicle.eas2tas`` when the scenario gives it.
`flown_speed_mps` turns a mission's speed item back into the true
airspeed the simulated vehicle flies.

Every item but home and the speed item is in MAV_FRAME_GLOBAL_RELATIVE_ALT (3): altitudes are
above home, as both autopilots expect for a mission flown from its launch
point.  For ``px4`` the list differs in two ways: there is no home item
(PX4 takes home from where it armed; seq 0 is the takeoff or the first
waypoint), and param4 (yaw) is NaN, MAVLink's "keep the current yaw
behaviour", as QGroundControl writes PX4 missions; ArduPilot gets 0.

The takeoff item carries a position on both autopilots: the climb-out
point, on the start heading at the distance a climb at the airframe's
climb angle (``vehicle.climb_angle_deg``, else the takeoff pitch) needs to
reach takeoff altitude (``alt / tan(angle)``, angle at least 5 degrees, at
least ``min_turn_radius_m``).  PX4 fixed-wing climbs out on the
course from the launch point towards that position; ArduPlane ignores the
position (it climbs out on its current heading), and ground stations draw
the item in the right place instead of at 0, 0.

Parameters and altitudes are float32 on the wire; they are stored here
already rounded to float32, so what the item holds is what is sent.
`mavplan.mission.path.flown_path` reads a mission back to the path flown.
"""

from __future__ import annotations

import math

import numpy as np

from ..common.errors import ScenarioError, UsageError
from ..scenario import atmosphere
from ..scenario.types import Scenario
from .item import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
    MissionItem,
    deg_to_e7,
)
from .path import flown_path

MAX_MISSION_ITEMS = 10_000
MIN_CLIMB_PITCH_DEG = 5.0
SPEED_TYPE_AIRSPEED = 0.0  # DO_CHANGE_SPEED param1
THROTTLE_UNCHANGED = -1.0  # DO_CHANGE_SPEED param3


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
    if wps.shape[0] + 4 > MAX_MISSION_ITEMS:
        raise UsageError(f"{wps.shape[0]} waypoints make more than {MAX_MISSION_ITEMS} mission items")

    opts = scenario.mission
    px4 = opts.autopilot == "px4"
    yaw = math.nan if px4 else 0.0
    frame = scenario.origin
    cruise_alt = f32(scenario.vehicle.altitude_m)
    items: list[MissionItem] = []

    def add(command: int, x: int, y: int, z: float, p1=0.0, p2=0.0, p3=0.0, p4=0.0, item_frame=None):
        items.append(
            MissionItem(
                seq=len(items),
                frame=MAV_FRAME_GLOBAL_RELATIVE_ALT if item_frame is None else item_frame,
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
    add(MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0.0, p1=SPEED_TYPE_AIRSPEED, p2=commanded_airspeed_mps(scenario),
        p3=THROTTLE_UNCHANGED, item_frame=MAV_FRAME_MISSION)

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


def flown_loiter_radius_m(scenario: Scenario) -> float | None:
    """The radius of the circle the autopilot flies at the final loiter (None: the mission does not end in one):
    the item's radius (``mission.loiter_radius_m``, else ``vehicle.min_turn_radius_m``), which ArduPlane widens
    by EAS2TAS squared; PX4 flies it as given."""
    opts = scenario.mission
    if opts.end != "loiter":
        return None
    radius = opts.loiter_radius_m if opts.loiter_radius_m is not None else scenario.vehicle.min_turn_radius_m
    return radius * eas2tas(scenario) ** 2 if opts.autopilot == "ardupilot" else radius


def eas2tas(scenario: Scenario) -> float:
    """TAS / EAS at the cruise altitude: ``vehicle.eas2tas``, else the standard atmosphere's."""
    try:
        return atmosphere.scenario_eas2tas(scenario)
    except ValueError as exc:
        raise ScenarioError(f"{scenario.source}: {exc}; set vehicle.eas2tas") from None


def commanded_airspeed_mps(scenario: Scenario) -> float:
    """The airspeed (EAS) the speed item commands: ``vehicle.speed_mps / eas2tas`` [m/s]."""
    return scenario.vehicle.speed_mps / eas2tas(scenario)


def flown_speed_mps(scenario: Scenario, commanded_mps: float | None) -> float:
    """The true airspeed a vehicle flies on a mission whose speed item says ``commanded_mps``
    (EAS; None: the mission has none, the vehicle flies ``vehicle.speed_mps``) [m/s].

    The speed item is float32 on the wire, so the speed back from a mission
    this module wrote differs from ``vehicle.speed_mps`` in the 7th digit:
    within 1e-6 relative it is ``vehicle.speed_mps`` exactly, and the
    simulator and the planner fly the same numbers.
    """
    planned = scenario.vehicle.speed_mps
    if commanded_mps is None:
        return planned
    tas = float(commanded_mps) * eas2tas(scenario)
    return planned if abs(tas - planned) <= 1e-6 * planned else tas


def params_for_mission(params, scenario: Scenario, items):
    """`params` (a `mavplan.model.params.ModelParams`) with the true airspeed the vehicle flies on
    `items`: `flown_speed_mps` of its speed item, and the turn rate limit of ``min_turn_radius_m``
    at that speed.  The same `params` when the mission flies the planned speed (mavplan's own)."""
    import dataclasses


    speed = flown_speed_mps(scenario, flown_path(items).speed_mps)
    if speed == params.speed_mps:
        return params
    return dataclasses.replace(params, speed_mps=speed, max_turn_rate_rad_s=speed / scenario.vehicle.min_turn_radius_m)


def climb_out_point_en(scenario: Scenario) -> tuple[float, float]:
    """Where the takeoff item sits: on the start heading, where the climb ends.

    The climb's flight-path angle is ``vehicle.climb_angle_deg`` (what the
    airframe climbs at; ArduPlane climbs out at full throttle, steeper than
    the takeoff item's minimum pitch), else ``mission.takeoff_pitch_deg``;
    at least `MIN_CLIMB_PITCH_DEG`.
    """
    opts = scenario.mission
    alt = opts.takeoff_altitude_m if opts.takeoff_altitude_m is not None else scenario.vehicle.altitude_m
    angle = scenario.vehicle.climb_angle_deg
    pitch_rad = math.radians(max(opts.takeoff_pitch_deg if angle is None else angle, MIN_CLIMB_PITCH_DEG))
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
    not fly it) is the looser `mavplan.mission.path.is_home`: any
    NAV_WAYPOINT at seq 0 in frame 0 or 5.
    """
    return (
        item.seq == 0
        and item.command == MAV_CMD_NAV_WAYPOINT
        and item.frame == MAV_FRAME_GLOBAL
        and item.autocontinue == 1
        and all(p == 0.0 and math.copysign(1.0, p) > 0 for p in (item.param1, item.param2, item.param3, item.param4))
    )
