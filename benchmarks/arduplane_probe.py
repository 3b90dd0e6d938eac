"""Fly a planned mission on ArduPlane SITL and record what the autopilot really does.

    mavplan plan missions/two_towns.yaml -o /tmp/x.waypoints
    python benchmarks/arduplane_probe.py /tmp/x.waypoints --out track.csv \
        [--speed-mps 18] [--wind-mps 5 --wind-from-deg 65] [--speedup 10]

Runs ArduPlane in a private network namespace (testkit/arduplane.py), reads its
navigation parameters, optionally sets the simulated wind, uploads the mission
with mavplan's link client (with ``--speed-mps`` a DO_CHANGE_SPEED airspeed
item right after NAV_TAKEOFF), arms, switches to AUTO and records at 5 Hz
(simulated) one CSV row per SIMSTATE: the true position, ArduPlane's estimate,
the current item, air/ground speed and the L1 controller's outputs, until the
aircraft is within ``--goal-radius-m`` of the last item.  Prints a JSON summary.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()

PARAMS = ["NAVL1_PERIOD", "NAVL1_DAMPING", "NAVL1_XTRACK_I", "NAVL1_LIM_BANK", "WP_RADIUS", "WP_MAX_RADIUS",
          "WP_LOITER_RAD", "TKOFF_ALT", "TKOFF_DIST", "TKOFF_LVL_ALT", "TKOFF_LVL_PITCH", "TKOFF_ROTATE_SPD",
          "TKOFF_THR_MINSPD", "LEVEL_ROLL_LIMIT", "ROLL_LIMIT_DEG", "AIRSPEED_CRUISE", "TRIM_ARSPD_CM",
          "AIRSPEED_MIN", "AIRSPEED_MAX", "ARSPD_USE", "TRIM_THROTTLE", "PTCH_LIM_MAX_DEG", "PTCH_LIM_MIN_DEG",
          "TECS_CLMB_MAX", "TECS_SINK_MAX", "RLL2SRV_TCONST", "SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_TURB"]
STREAMS_HZ = {"SIMSTATE": 5, "GLOBAL_POSITION_INT": 5, "MISSION_CURRENT": 5, "VFR_HUD": 5,
              "NAV_CONTROLLER_OUTPUT": 5, "ATTITUDE": 5}
COLUMNS = ["t_s", "true_lat_deg", "true_lon_deg", "true_roll_deg", "true_yaw_deg", "est_lat_deg", "est_lon_deg",
           "est_alt_rel_m", "seq", "airspeed_mps", "groundspeed_mps", "heading_deg", "climb_mps", "nav_roll_deg",
           "nav_bearing_deg", "target_bearing_deg", "wp_dist_m", "xtrack_error_m", "roll_deg"]
MODE_AUTO = 10
EARTH_R_M = 6378137.0


def _dist_m(lat1, lon1, lat2, lon2) -> float:
    k = math.pi / 180
    de = (lon2 - lon1) * k * EARTH_R_M * math.cos(lat1 * k)
    dn = (lat2 - lat1) * k * EARTH_R_M
    return math.hypot(de, dn)


def _read_params(conn, names, timeout_s: float = 3.0) -> dict:
    """PARAM_REQUEST_READ each name (3 tries); the ones the vehicle does not know are left out."""
    got = {}
    for name in names:
        for _ in range(3):
            conn.mav.param_request_read_send(conn.target_system, conn.target_component, name.encode(), -1)
            deadline = time.monotonic() + timeout_s / 3
            while time.monotonic() < deadline:
                m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
                if m is not None and m.param_id == name:
                    got[name] = round(float(m.param_value), 6)
                    break
            if name in got:
                break
    return got


def _set_param(conn, name: str, value: float, timeout_s: float = 3.0) -> float | None:
    from pymavlink.dialects.v20 import ardupilotmega as M

    for _ in range(3):
        conn.mav.param_set_send(conn.target_system, conn.target_component, name.encode(), value,
                                M.MAV_PARAM_TYPE_REAL32)
        deadline = time.monotonic() + timeout_s / 3
        while time.monotonic() < deadline:
            m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if m is not None and m.param_id == name and abs(m.param_value - value) < 1e-3:
                return float(m.param_value)
    return None


def _command(conn, command: int, *params: float, timeout_s: float = 1.0) -> int | None:
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, conn.target_component, command, 0, *p)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if m is not None and m.command == command:
            return int(m.result)
    return None


def _items(path: str, speed_mps: float | None):
    from mavplan.formats import read_mission
    from mavplan.mission.item import MissionItem

    items = list(read_mission(path))
    if speed_mps is not None:
        at = next(i for i, it in enumerate(items) if it.command == 22) + 1  # after NAV_TAKEOFF
        items.insert(at, MissionItem(seq=at, frame=0, command=178, param1=0.0, param2=float(speed_mps),
                                     param3=-1.0))
        items = [MissionItem(**{**it.__dict__, "seq": i}) for i, it in enumerate(items)]
    return items


def fly(sitl, waypoints: str, out_csv: str, speed_mps: float | None = None, wind_mps: float | None = None,
        wind_from_deg: float = 0.0, goal_radius_m: float = 150.0, max_sim_s: float = 2400.0) -> dict:
    """Driver for testkit/arduplane.py: runs inside the namespace next to ArduPlane."""
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import ardupilotmega as M

    from mavplan.link.client import LinkOptions, MissionClient
    from mavplan.link.transport import MavlinkTransport

    items = _items(waypoints, speed_mps)
    result: dict = {"items": len(items), "speed_mps": speed_mps, "wind_mps": wind_mps, "wind_from_deg": wind_from_deg,
                    "speedup": sitl.speedup}
    with MavlinkTransport(sitl.connect) as tr:
        client = MissionClient(tr, LinkOptions(heartbeat_timeout_s=30.0))
        client.wait_heartbeat()
        result["upload"] = client.upload(items).as_dict()
    conn = mavutil.mavlink_connection(sitl.connect, source_system=255, source_component=190, dialect="ardupilotmega")
    conn.wait_heartbeat(timeout=30)
    result["params"] = _read_params(conn, PARAMS)
    if wind_mps is not None:
        result["wind_set"] = [_set_param(conn, "SIM_WIND_SPD", wind_mps), _set_param(conn, "SIM_WIND_DIR", wind_from_deg)]
    for name, hz in STREAMS_HZ.items():
        msg_id = getattr(M, f"MAVLINK_MSG_ID_{name}")
        _command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
    texts: list[str] = []
    last = items[-1]
    goal = (last.x / 1e7, last.y / 1e7)
    latest: dict = {}
    rows: list[list] = []
    reached: dict[int, float] = {}
    armed = False
    auto_t_s = None
    arrival_t_s = None
    next_try = 0.0
    wall_cap = time.monotonic() + max_sim_s / sitl.speedup * 3 + 120
    hb_next = 0.0
    while time.monotonic() < wall_cap:
        now = time.monotonic()
        if now >= hb_next:
            conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb_next = now + 1.0
        if not armed and now >= next_try:  # prearm checks pass after 30-60 simulated s
            _command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout_s=0.3)
            next_try = now + 2.0
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            if not sitl.alive():
                raise RuntimeError(f"ArduPlane exited: {sitl.log_tail()}")
            continue
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcComponent() == 1 and m.type != M.MAV_TYPE_GCS:
            was = armed
            armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed and not was:
                result["armed_at_s"] = latest.get("t_s")
            if armed and m.custom_mode != MODE_AUTO:
                _command(conn, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_AUTO, timeout_s=0.3)
            if armed and m.custom_mode == MODE_AUTO and auto_t_s is None:
                auto_t_s = latest.get("t_s", 0.0)
        elif kind == "STATUSTEXT":
            texts.append(f"{latest.get('t_s', 0):.1f} {m.text}")
        elif kind in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            latest["t_s"] = m.time_boot_ms / 1000.0
            if kind == "GLOBAL_POSITION_INT":
                latest.update(est_lat_deg=m.lat / 1e7, est_lon_deg=m.lon / 1e7, est_alt_rel_m=m.relative_alt / 1e3)
            else:
                latest["roll_deg"] = math.degrees(m.roll)
        elif kind == "MISSION_CURRENT":
            latest["seq"] = m.seq
        elif kind == "MISSION_ITEM_REACHED":
            reached.setdefault(m.seq, latest.get("t_s"))
        elif kind == "VFR_HUD":
            latest.update(airspeed_mps=m.airspeed, groundspeed_mps=m.groundspeed, heading_deg=m.heading,
                          climb_mps=m.climb)
        elif kind == "NAV_CONTROLLER_OUTPUT":
            latest.update(nav_roll_deg=m.nav_roll, nav_bearing_deg=m.nav_bearing, target_bearing_deg=m.target_bearing,
                          wp_dist_m=m.wp_dist, xtrack_error_m=m.xtrack_error)
        elif kind == "SIMSTATE":
            latest.update(true_lat_deg=m.lat / 1e7, true_lon_deg=m.lng / 1e7, true_roll_deg=math.degrees(m.roll),
                          true_yaw_deg=math.degrees(m.yaw))
            if auto_t_s is not None and "t_s" in latest:
                rows.append([latest.get(c, "") for c in COLUMNS])
                if latest.get("seq") == len(items) - 1 and _dist_m(latest["true_lat_deg"], latest["true_lon_deg"],
                                                                   *goal) <= goal_radius_m:
                    arrival_t_s = latest["t_s"]
                    break
                if latest["t_s"] - auto_t_s > max_sim_s:
                    break
    conn.close()
    Path(out_csv).parent.mkdir(parents=True, exist_ok=True)
    with open(out_csv, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)
    result.update(auto_t_s=auto_t_s, arrival_t_s=arrival_t_s,
                  flight_s=None if arrival_t_s is None or auto_t_s is None else round(arrival_t_s - auto_t_s, 2),
                  reached_s={str(k): v for k, v in sorted(reached.items())}, rows=len(rows),
                  statustext=texts[-40:], csv=str(out_csv))
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("waypoints")
    ap.add_argument("--out", required=True, help="CSV track to write")
    ap.add_argument("--speed-mps", type=float, default=None)
    ap.add_argument("--wind-mps", type=float, default=None)
    ap.add_argument("--wind-from-deg", type=float, default=0.0)
    ap.add_argument("--goal-radius-m", type=float, default=150.0, help="arrival: this close to the last item (the scenario goal radius) [m]")
    ap.add_argument("--max-sim-s", type=float, default=2400.0)
    ap.add_argument("--speedup", type=int, default=None)
    ap.add_argument("--home", default=None, help="LAT,LON,ALT,HDG (default: the mission's item 0, heading 60)")
    a = ap.parse_args(argv)
    from mavplan.formats import read_mission
    from testkit import arduplane

    if a.home:
        home = tuple(float(v) for v in a.home.split(","))
    else:
        h = read_mission(a.waypoints)[0]
        home = (h.x / 1e7, h.y / 1e7, h.z, 60.0)
    why = arduplane.skip_reason()
    if why:
        print(f"arduplane_probe: cannot run ArduPlane SITL: {why}", file=sys.stderr)
        return 1
    r = arduplane.run_driver(HERE, "fly", {"waypoints": str(Path(a.waypoints).resolve()),
                                           "out_csv": str(Path(a.out).resolve()), "speed_mps": a.speed_mps,
                                           "wind_mps": a.wind_mps, "wind_from_deg": a.wind_from_deg,
                                           "goal_radius_m": a.goal_radius_m, "max_sim_s": a.max_sim_s},
                             timeout_s=a.max_sim_s / (a.speedup or arduplane.SPEEDUP) * 3 + 300, home=home,
                             speedup=a.speedup or arduplane.SPEEDUP)
    print(json.dumps(r, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
