"""The link client against the real autopilot: ArduPlane SITL in a private network namespace.

The drivers (``_...`` functions) run inside the namespace next to ArduPlane
(see testkit/arduplane.py); the tests check what they return.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from testkit import arduplane, arduplane_flights

_SKIP = arduplane.skip_reason()
pytestmark = [pytest.mark.arduplane, pytest.mark.skipif(_SKIP is not None, reason=_SKIP or "")]

N_ITEMS = 200


def _mission(n: int, home_e7: tuple[int, int], do_frame: int = 0):
    """Home, NAV_TAKEOFF, DO_CHANGE_SPEED (in ``do_frame``), waypoints with acceptance radii, NAV_LOITER_UNLIM: n items."""
    from mavplan.mission.item import MissionItem

    lat, lon = home_e7
    items = [MissionItem(seq=0, frame=0, command=16, x=lat, y=lon, z=920.0),
             MissionItem(seq=1, frame=3, command=22, param1=15.0, x=lat + 2000, y=lon + 3500, z=120.0),
             MissionItem(seq=2, frame=do_frame, command=178, param1=0.0, param2=18.0, param3=-1.0)]
    for i in range(3, n - 1):  # a zig-zag eastwards, ~400 m per leg, values exact in float32
        items.append(MissionItem(seq=i, frame=6, command=16, param2=float(60 + i % 90),
                                 x=lat + 3600 * (i % 2), y=lon + 4100 * i, z=100.0 + 0.5 * (i % 40)))
    items.append(MissionItem(seq=n - 1, frame=6, command=17, param3=80.0, x=lat, y=lon + 4100 * n, z=120.0))
    return items


def _upload_and_read_back(sitl, n: int, do_frame: int = 0) -> dict:
    from mavplan.common.errors import LinkError
    from mavplan.link.client import LinkOptions, MissionClient
    from mavplan.link.compare import mission_differences
    from mavplan.link.transport import MavlinkTransport

    lat, lon = round(sitl.home[0] * 1e7), round(sitl.home[1] * 1e7)
    items = _mission(n, (lat, lon), do_frame)
    out: dict = {"sent": len(items)}
    with MavlinkTransport(sitl.connect) as tr:
        client = MissionClient(tr, LinkOptions(heartbeat_timeout_s=30.0))
        try:
            out["target"] = list(client.wait_heartbeat())
            report = client.upload(items)  # verify=True: reads back and compares
            out["report"] = report.as_dict()
            got = client.download()
        except LinkError as exc:
            out["error"] = f"{type(exc).__name__}: {exc}"
            return out
    out["got"] = len(got)
    out["differences"] = mission_differences(items, got)
    out["home_back"] = [got[0].seq, got[0].command, got[0].frame, got[0].x, got[0].y]
    out["frames_back"] = sorted({g.frame for g in got[1:]})
    out["frames_sent"] = sorted({s.frame for s in items[1:]})
    out["commands_back"] = [g.command for g in got[:3]] + [got[-1].command]
    return out


def test_upload_200_items_and_read_them_back():
    r = arduplane.run_driver(__file__, "_upload_and_read_back", {"n": N_ITEMS}, timeout_s=240.0)
    assert "error" not in r, r.get("error")
    assert r["target"] == [1, 1]
    assert r["report"]["verified"] and r["report"]["result"] == "MAV_MISSION_ACCEPTED"
    assert r["report"]["items"] == N_ITEMS
    # ArduPlane asks with the float MISSION_REQUEST for every item
    assert r["report"]["legacy_requests"] >= N_ITEMS - 1
    assert r["got"] == N_ITEMS and r["differences"] == []
    # item 0 comes back as ArduPlane's own home (absolute frame), not what was sent
    seq, command, frame, lat_e7, lon_e7 = r["home_back"]
    assert (seq, command, frame) == (0, 16, 0)
    assert abs(lat_e7 - round(arduplane.HOME[0] * 1e7)) < 100 and abs(lon_e7 - round(arduplane.HOME[1] * 1e7)) < 100
    # frames come back as the non-INT ones (6 -> 3), which the compare treats as equal; the DO_ item in 0
    assert r["frames_sent"] == [0, 3, 6] and r["frames_back"] == [0, 3]
    assert r["commands_back"] == [16, 22, 178, 17]


def test_do_item_in_mission_frame_verifies():
    """ArduPlane answers frame 0 for a DO_ item whatever frame was sent (here 2, MAV_FRAME_MISSION, as
    QGroundControl and mavplan write it); the read-back compare ignores frame and x/y/z of such items."""
    r = arduplane.run_driver(__file__, "_upload_and_read_back", {"n": 10, "do_frame": 2}, timeout_s=120.0)
    assert "error" not in r, r.get("error")
    assert r["report"]["verified"] and r["differences"] == []
    assert r["frames_sent"] == [2, 3, 6] and r["frames_back"] == [0, 3]


# -- flying the bundled plan ------------------------------------------------------------------------
#
# The flights fly copies of two_towns with ArduPlane SITL's airspeed conversion (testkit.arduplane_flights,
# SITL_EAS2TAS), calm and in the wind the plan knows.
MAX_TIME_ERROR = 0.03
MAX_P95_PATH_M = 40.0
FLIGHT_WALL_S = arduplane_flights.FLIGHT_WALL_S


# the preflight check on the real autopilot: each of these alone makes `mavplan upload` refuse the plan
REFUSING = (("NAVL1_PERIOD", 20.0), ("AIRSPEED_MAX", 15.0), ("ROLL_LIMIT_DEG", 10.0))


def _mavplan(*args: str) -> tuple[int, str, str]:
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "mavplan", *args], cwd=arduplane.REPO, capture_output=True, text=True,
                       timeout=300, env=arduplane.checkout_env())
    return r.returncode, r.stdout, r.stderr


def _refuse_then_fly_for_the_vehicle(sitl, scenario_path: str, out_dir: str) -> dict:
    """Plan for the live ArduPlane (`plan --vehicle`), see `upload` refuse it once NAVL1_PERIOD, AIRSPEED_MAX or
    ROLL_LIMIT_DEG is changed (and send nothing), --force it with all three changed, then put the parameters back
    and fly the plan."""
    from pathlib import Path

    from mavplan.link.client import LinkOptions, MissionClient
    from mavplan.link.transport import MavlinkTransport

    waypoints = str(Path(out_dir) / "for_the_vehicle.waypoints")
    out: dict = {}
    code, stdout, stderr = _mavplan("plan", scenario_path, "--vehicle", sitl.connect, "-o", waypoints, "--json")
    out["plan"] = {"code": code, "stderr": stderr[-2000:], "summary": json.loads(stdout) if code == 0 else None}
    if code != 0:
        return out

    def on_vehicle(action):
        with MavlinkTransport(sitl.connect) as tr:
            client = MissionClient(tr, LinkOptions(heartbeat_timeout_s=30.0))
            client.wait_heartbeat()
            return action(client)

    def upload(*extra: str) -> dict:
        code, _, stderr = _mavplan("upload", waypoints, "--connect", sitl.connect, *extra)
        return {"code": code, "stderr": stderr.strip()}

    out["agrees"] = upload()
    from sitl_stub.params import PLANE_SITL, stored

    every = on_vehicle(lambda c: c.read_parameters())
    original = {name: every[name] for name, _ in REFUSING}
    out["original"] = original
    # the SITL stub's parked vehicle claims to be this one: the same parameters, the same values
    out["stub_not_on_arduplane"] = [n for n in PLANE_SITL if n not in every]
    out["stub_differs"] = {n: [stored(v, t), every[n]] for n, (v, t) in PLANE_SITL.items()
                           if n in every and stored(v, t) != every[n]}
    on_vehicle(lambda c: c.clear())
    out["refused"] = {}
    for name, value in REFUSING:
        echoed = on_vehicle(lambda c, n=name, v=value: c.set_parameter(n, v))
        out["refused"][name] = {**upload(), "echoed": echoed}
        on_vehicle(lambda c, n=name: c.set_parameter(n, original[n]))
    out["held_after_refusals"] = len(on_vehicle(lambda c: c.download()))  # ArduPlane keeps home at seq 0
    for name, value in REFUSING:
        on_vehicle(lambda c, n=name, v=value: c.set_parameter(n, v))
    out["forced"] = upload("--force")  # all three changed: every mismatch listed, uploaded anyway
    out["held_after_force"] = len(on_vehicle(lambda c: c.download()))
    out["restored"] = on_vehicle(lambda c: {n: c.set_parameter(n, original[n]) for n, _ in REFUSING})
    out.update(arduplane_flights.fly_plan(sitl, scenario_path, waypoints, None))
    return out


def _vehicle_scenario_copy(tmp_path) -> Path:
    """two_towns for ArduPlane SITL, planned for the live vehicle: everything it leaves open comes from the
    vehicle's parameters; its stated EAS2TAS (the SITL's flight model, see SITL_EAS2TAS) overrides the air the
    SITL's barometer reports (its board temperature, 27.6 degC at 920 m)."""
    import yaml

    path = arduplane_flights.scenario_copy(tmp_path, "calm_for_the_vehicle", None, None)
    data = yaml.safe_load(path.read_text())
    data["override_vehicle"] = ["vehicle.eas2tas"]
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _calm_flight() -> dict:
    """The calm flight of two_towns, planned in its namespace for its live ArduPlane (`plan --vehicle`) after
    the preflight refusals on that vehicle (one boot for both)."""
    tmp = arduplane.session_dir("ardu_calm")
    calm = _vehicle_scenario_copy(tmp)
    return arduplane.run_driver(__file__, "_refuse_then_fly_for_the_vehicle",
                                {"scenario_path": str(calm), "out_dir": str(tmp)}, FLIGHT_WALL_S + 300.0)


def _wind_flight() -> dict:
    """The windy flight of two_towns, planned for the scenario's vehicle."""
    wind = arduplane_flights.WIND
    scenario = arduplane_flights.scenario_copy(arduplane.session_dir("ardu_wind"), "wind", wind,
                                               arduplane_flights.WIND_BOUND_M)
    code, waypoints, summary = arduplane_flights.plan(scenario)
    assert code == 0, summary
    return arduplane.run_driver(arduplane_flights.__file__, "fly_plan",
                              {"scenario_path": str(scenario), "waypoints_path": str(waypoints), "wind": wind},
                              FLIGHT_WALL_S + 120.0)


BACKGROUND = {"flights": (_calm_flight, _wind_flight)}  # flown beside the suite (tests/conftest.py)


@pytest.fixture(scope="module")
def flights():
    """The calm and the windy flight of two_towns (two namespaces, two ArduPlanes)."""
    return {"calm": arduplane.flown(_calm_flight), "wind": arduplane.flown(_wind_flight)}


def test_plan_for_the_live_arduplane_takes_its_parameters(flights):
    r = flights["calm"]
    assert r["plan"]["code"] == 0, r["plan"]["stderr"]
    v = r["plan"]["summary"]["vehicle"]
    assert v["autopilot"] == "ardupilot" and v["parameters"] > 1000
    filled = {f["key"]: f["value"] for f in v["filled"]}
    # plane.parm's values, read from the vehicle
    assert filled["guidance.switch_radius_m"] == 50 and filled["mission.loiter_radius_m"] == 80
    assert filled["guidance.navl1_period_s"] == 15 and filled["guidance.roll_limit_deg"] == 65
    assert [o["key"] for o in v["overridden"]] == ["vehicle.eas2tas"]


def test_upload_refuses_what_the_changed_arduplane_would_fly_differently(flights):
    r = flights["calm"]
    assert r["agrees"]["code"] == 0, r["agrees"]["stderr"]
    for name, value in REFUSING:
        got = r["refused"][name]
        assert got["echoed"] == value
        assert got["code"] == 17 and got["stderr"].count("\n") == 0, got
        assert f"{name} " in got["stderr"] and "nothing uploaded" in got["stderr"]
    assert r["stub_not_on_arduplane"] == [] and r["stub_differs"] == {}, (r["stub_not_on_arduplane"], r["stub_differs"])
    assert r["held_after_refusals"] == 1  # cleared before, and nothing was sent since: home only
    forced = r["forced"]
    assert forced["code"] == 0 and "uploading anyway (--force)" in forced["stderr"], forced
    assert all(f"{name} " in forced["stderr"] for name, _ in REFUSING), forced  # every mismatch, in one line
    assert r["held_after_force"] > 3
    assert r["restored"] == r["original"]


@pytest.mark.parametrize("case", ["calm", "wind"])
def test_arduplane_flies_the_plan(flights, case):
    r = flights[case]
    o = r["outcome"]
    if case == "wind":
        wind = arduplane_flights.WIND
        assert r["wind_set"] == {"SIM_WIND_SPD": wind["speed_mps"], "SIM_WIND_DIR": wind["from_deg"]}
    assert o["completed"] and o["ended_by"] == "reached last item", o
    assert o["all_reached_in_order"], o["reached"]
    plan = o["plan"]
    assert plan["track"] == "true" and plan["rows"] > 1000  # SIMSTATE at 5 Hz
    # the sigma the scenario's navigation would have had along ArduPlane's TRUE track stays under the bound
    assert plan["max_sigma_m"] < plan["bound_m"], plan
    assert abs(plan["time_error"]) <= MAX_TIME_ERROR, plan
    assert plan["path_p95_m"] < MAX_P95_PATH_M, plan
