"""mavplan.mission: plan -> MAVLink mission items, ArduPilot and PX4."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from mavplan.errors import UsageError
from mavplan.mission import climb_out_point_en, home_item, is_home_item, mission_items
from mavplan.mission_item import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MissionItem,
)
from mavplan.scenario import load_scenario

DATA = Path(__file__).parent / "data" / "formats"
DEG_E7_M = 0.0112  # one degE7 of latitude, metres (upper bound for longitude too)


@pytest.fixture(scope="module")
def scenario():  # overrides conftest.scenario: the golden-file scenario
    return load_scenario(DATA / "scenario.yaml")


@pytest.fixture(scope="module")
def waypoints_en():
    return np.loadtxt(DATA / "waypoints.csv", delimiter=",", skiprows=1)


def with_mission(scenario, **changes):
    return dataclasses.replace(scenario, mission=dataclasses.replace(scenario.mission, **changes))


def en_of(scenario, item: MissionItem) -> tuple[float, float]:
    e, n = scenario.origin.en_from_latlon(item.x / 1e7, item.y / 1e7)
    return float(e), float(n)


def test_ardupilot_layout(scenario, waypoints_en):
    items = mission_items(scenario, waypoints_en)
    k = len(waypoints_en)
    assert [it.seq for it in items] == list(range(k + 3))
    assert [it.command for it in items] == (
        [MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_TAKEOFF] + [MAV_CMD_NAV_WAYPOINT] * k + [MAV_CMD_NAV_LOITER_UNLIM]
    )
    home, takeoff, wps, end = items[0], items[1], items[2:-1], items[-1]

    assert home.frame == MAV_FRAME_GLOBAL and is_home_item(home)
    assert not is_home_item(dataclasses.replace(home, param1=-0.0))  # -0 is another float32 on the wire
    assert not is_home_item(dataclasses.replace(home, frame=MAV_FRAME_GLOBAL_RELATIVE_ALT))
    assert home.z == scenario.origin.alt_m  # home_altitude_m not set: origin.alt_m
    assert math.dist(en_of(scenario, home), (scenario.start_east_m, scenario.start_north_m)) < DEG_E7_M

    assert takeoff.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert takeoff.param1 == scenario.mission.takeoff_pitch_deg == 12
    assert takeoff.z == scenario.mission.takeoff_altitude_m == 60
    assert takeoff.param4 == 0.0

    for it, (e, n) in zip(wps, waypoints_en):
        assert it.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT
        assert it.z == scenario.vehicle.altitude_m
        assert it.param2 == scenario.guidance.switch_radius_m  # acceptance radius = switch radius
        assert (it.param1, it.param3, it.param4) == (0.0, 0.0, 0.0)
        assert math.dist(en_of(scenario, it), (e, n)) < DEG_E7_M

    assert end.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert end.param3 == scenario.mission.loiter_radius_m == 150  # positive: clockwise
    assert end.z == scenario.vehicle.altitude_m
    assert math.dist(en_of(scenario, end), (scenario.goal_east_m, scenario.goal_north_m)) < DEG_E7_M
    assert all(it.current == 0 and it.autocontinue == 1 for it in items)


def test_px4_has_no_home_and_nan_yaw(scenario, waypoints_en):
    ardu = mission_items(scenario, waypoints_en)
    px4 = mission_items(with_mission(scenario, autopilot="px4"), waypoints_en)
    assert len(px4) == len(ardu) - 1
    assert px4[0].command == MAV_CMD_NAV_TAKEOFF and px4[0].seq == 0
    assert [it.seq for it in px4] == list(range(len(px4)))
    for a, p in zip(ardu[1:], px4):
        assert (a.command, a.frame, a.x, a.y, a.z, a.param1, a.param2, a.param3) == (
            p.command, p.frame, p.x, p.y, p.z, p.param1, p.param2, p.param3)
        assert a.param4 == 0.0 and math.isnan(p.param4)


def test_takeoff_sits_on_the_start_heading_where_the_climb_ends(scenario, waypoints_en):
    takeoff = mission_items(scenario, waypoints_en)[1]
    e, n = en_of(scenario, takeoff)
    de, dn = e - scenario.start_east_m, n - scenario.start_north_m
    bearing = math.degrees(math.atan2(de, dn)) % 360.0
    assert bearing == pytest.approx(scenario.start_heading_deg, abs=0.01)
    expected = 60.0 / math.tan(math.radians(12.0))  # takeoff alt / tan(pitch)
    assert math.hypot(de, dn) == pytest.approx(expected, abs=0.05)
    # a flat pitch still gives a finite point (pitch clamped to 5 deg), never closer than R_min
    flat = with_mission(scenario, takeoff_pitch_deg=0.0, takeoff_altitude_m=5.0)
    e, n = climb_out_point_en(flat)
    assert math.hypot(e, n) == pytest.approx(scenario.vehicle.min_turn_radius_m)


@pytest.mark.parametrize("end", ["waypoint", "loiter", "land"])
def test_each_end(scenario, waypoints_en, end):
    items = mission_items(with_mission(scenario, end=end), waypoints_en)
    last = items[-1]
    if end == "waypoint":
        assert last.command == MAV_CMD_NAV_WAYPOINT and last.param2 == scenario.goal_radius_m
        assert last.z == scenario.vehicle.altitude_m
    elif end == "loiter":
        assert last.command == MAV_CMD_NAV_LOITER_UNLIM and last.param3 == 150
    else:
        assert last.command == MAV_CMD_NAV_LAND and last.z == 0.0
    assert math.dist(en_of(scenario, last), (scenario.goal_east_m, scenario.goal_north_m)) < DEG_E7_M


def test_defaults_come_from_the_vehicle(scenario, waypoints_en):
    sc = with_mission(scenario, loiter_radius_m=None, takeoff_altitude_m=None, home_altitude_m=931.5)
    items = mission_items(sc, waypoints_en)
    assert items[0].z == 931.5
    assert items[1].z == scenario.vehicle.altitude_m
    assert items[-1].param3 == scenario.vehicle.min_turn_radius_m
    assert home_item(sc) == items[0]


def test_no_takeoff_no_waypoints(scenario):
    items = mission_items(with_mission(scenario, takeoff=False), np.zeros((0, 2)))
    assert [it.command for it in items] == [MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_UNLIM]
    px4 = mission_items(with_mission(scenario, takeoff=False, autopilot="px4"), np.zeros((0, 2)))
    assert [(it.seq, it.command) for it in px4] == [(0, MAV_CMD_NAV_LOITER_UNLIM)]


def test_params_are_float32(scenario, waypoints_en):
    sc = dataclasses.replace(scenario, guidance=dataclasses.replace(scenario.guidance, switch_radius_m=0.1))
    it = mission_items(sc, waypoints_en)[2]
    assert it.param2 == float(np.float32(0.1)) != 0.1


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((3, 3)), "shape (K, 2)"),
        (np.zeros(4), "shape (K, 2)"),
        (np.array([[0.0, math.nan]]), "non-finite"),
        (np.zeros((10_000, 2)), "more than 10000"),
    ],
)
def test_bad_waypoint_arrays(scenario, bad, message):
    with pytest.raises(UsageError, match=message.replace("(", r"\(").replace(")", r"\)")):
        mission_items(scenario, bad)
