"""ArduPlane SITL on a long straight leg with controlled fix gaps: what the firmware does without fixes.

    python benchmarks/bench_long_gap.py --out runs/calm-old \
        [--wind-mps 5 --wind-from-deg 65] [--parm extra.parm] [--gaps 60,180,360,600] \
        [--fix-s 240 --between-s 120] [--speedup 10]

ArduPlane runs in a private network namespace (testkit/arduplane.py) with
plane.parm, missions/arduplane-gps-denied.parm and the ``--parm`` files after
it.  The driver feeds GPS_INPUT itself, the way `mavplan fly --tower-fixes`
does (mavplan.link.stream: fix_type 3 at the simulator's truth plus 10 m of
Gaussian noise, ``--fix-sigma-m``, sent as horiz_accuracy; the vehicle's own ground velocity
echoed with 1 m/s accuracy, ignore_flags 148; "no fix" (fix_type 1) in a
gap), 10 Hz on the ground and 1 Hz in flight, on a schedule of vehicle time
since AUTO: ``--fix-s`` of fixes, then each gap followed by ``--between-s``
of fixes.  The mission is a takeoff and one waypoint ~80 km away along the
home heading, so the whole schedule is one straight line.  The DataFlash log
is copied to ``--out``/flight.BIN and analysed by
benchmarks/long_gap_report.py (true error per gap, AHRS source switches,
EKF3 lane switches).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()

MODE_AUTO = 10
GPS_EPOCH_UNIX_S = 315_964_800
SECONDS_PER_WEEK = 604_800
FIX_NOISE_M = 10.0
EARTH_R_M = 6378137.0


def schedule(fix_s: float, gaps: list[float], between_s: float) -> list[tuple[float, float, bool]]:
    """[(start, end, fixes?)] in seconds since AUTO."""
    out, t = [(0.0, fix_s, True)], fix_s
    for g in gaps:
        out.append((t, t + g, False))
        t += g
        out.append((t, t + between_s, True))
        t += between_s
    return out


def fly(sitl, out_dir: str, gaps: list[float], fix_s: float = 240.0, between_s: float = 120.0,
        wind_mps: float | None = None, wind_from_deg: float = 0.0, params: dict | None = None,
        velocity_mode: str = "echo", seed: int = 1, leg_km: float | None = None,
        triangle_km: float | None = None, fix_sigma_m: float = FIX_NOISE_M) -> dict:
    """Driver for testkit/arduplane.py (inside the namespace).  ``velocity_mode``: what a fix carries as
    velocity: "echo" (the vehicle's own, as mavplan does) or "ignore" (flagged ignored)."""
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import ardupilotmega as M

    from mavplan.formats import read_mission
    from testkit import arduplane

    rng = random.Random(seed)
    lat0, lon0, alt0, hdg = sitl.home
    k = math.pi / 180
    far = 80_000.0
    lat_f = lat0 + far * math.cos(hdg * k) / EARTH_R_M / k
    lon_f = lon0 + far * math.sin(hdg * k) / (EARTH_R_M * math.cos(lat0 * k)) / k
    lat_t = lat0 + 600 * math.cos(hdg * k) / EARTH_R_M / k
    lon_t = lon0 + 600 * math.sin(hdg * k) / (EARTH_R_M * math.cos(lat0 * k)) / k
    wp = Path(out_dir) / "leg.waypoints"
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    lines = ["QGC WPL 110",
             f"0\t0\t0\t16\t0\t0\t0\t0\t{lat0:.7f}\t{lon0:.7f}\t{alt0:g}\t1",
             f"1\t0\t3\t22\t12\t0\t0\t0\t{lat_t:.7f}\t{lon_t:.7f}\t60\t1"]
    if triangle_km is not None:
        # a triangle of sides triangle_km flown round and round: legs in three headings 120 deg apart
        c_e, c_n = 2000.0 * math.sin(hdg * k), 2000.0 * math.cos(hdg * k)
        corners = []
        for j in range(3):
            b = math.radians(hdg + 120.0 * j)
            c_e, c_n = c_e + triangle_km * 1000.0 * math.sin(b), c_n + triangle_km * 1000.0 * math.cos(b)
            corners.append((c_e, c_n))
        for i in range(60):
            e_m, n_m = corners[i % 3]
            la = lat0 + n_m / EARTH_R_M / k
            lo = lon0 + e_m / (EARTH_R_M * math.cos(lat0 * k)) / k
            lines.append(f"{i + 2}\t0\t3\t16\t0\t120\t0\t0\t{la:.7f}\t{lo:.7f}\t120\t1")
    elif leg_km is None:
        lines.append(f"2\t0\t3\t16\t0\t120\t0\t0\t{lat_f:.7f}\t{lon_f:.7f}\t120\t1")
    else:
        # out and back between 2 km and 2 km + leg_km along the home heading: a 180 deg turn every leg
        for i in range(40):
            dist = 2000.0 + (leg_km * 1000.0 if i % 2 == 0 else 0.0)
            la = lat0 + dist * math.cos(hdg * k) / EARTH_R_M / k
            lo = lon0 + dist * math.sin(hdg * k) / (EARTH_R_M * math.cos(lat0 * k)) / k
            lines.append(f"{i + 2}\t0\t3\t16\t0\t120\t0\t0\t{la:.7f}\t{lo:.7f}\t120\t1")
    wp.write_text("\n".join(lines) + "\n")
    items = list(read_mission(str(wp)))
    arduplane.upload_after_boot(sitl.connect, items)
    sched = schedule(fix_s, gaps, between_s)
    end_s = sched[-1][1]
    conn = mavutil.mavlink_connection(sitl.connect, source_system=255, source_component=190, dialect="ardupilotmega")
    conn.wait_heartbeat(timeout=30)
    set_ok = {}
    for name, value in {**({"SIM_WIND_SPD": wind_mps, "SIM_WIND_DIR": wind_from_deg} if wind_mps else {}),
                        **(params or {})}.items():
        for _ in range(5):
            conn.mav.param_set_send(conn.target_system, conn.target_component, name.encode(), float(value),
                                    M.MAV_PARAM_TYPE_REAL32)
            m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if m is not None and m.param_id == name:
                set_ok[name] = m.param_value
                break

    def interval(msg_id, hz):
        conn.mav.command_long_send(conn.target_system, conn.target_component, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                   msg_id, 1e6 / hz, 0, 0, 0, 0, 0)

    for mid in (M.MAVLINK_MSG_ID_SIMSTATE, M.MAVLINK_MSG_ID_SIM_STATE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        interval(mid, 10)
    gps_epoch = time.time() - GPS_EPOCH_UNIX_S + 18
    truth = None
    alt_true = alt0
    vel = (0.0, 0.0)
    armed = False
    auto_t = None
    last_boot_ms = -1
    next_fix_t = -math.inf
    next_arm = 0.0
    next_hb = 0.0
    texts = []
    sent = {"fix": 0, "nofix": 0}
    wall_cap = time.monotonic() + 120 + (end_s + 120) / sitl.speedup * 4
    t_vehicle = 0.0
    while time.monotonic() < wall_cap:
        now = time.monotonic()
        if now >= next_hb:
            conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_hb = now + 1.0
            if truth is None:
                for mid in (M.MAVLINK_MSG_ID_SIMSTATE, M.MAVLINK_MSG_ID_SIM_STATE,
                            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
                    interval(mid, 10)
        if not armed and now >= next_arm and last_boot_ms > 0:
            conn.mav.command_long_send(conn.target_system, conn.target_component,
                                       M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            next_arm = now + 2.0
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            if not sitl.alive():
                raise RuntimeError(f"ArduPlane exited: {sitl.log_tail()}")
            continue
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcComponent() == 1 and m.type != M.MAV_TYPE_GCS:
            armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed and m.custom_mode != MODE_AUTO:
                conn.mav.command_long_send(conn.target_system, conn.target_component, M.MAV_CMD_DO_SET_MODE, 0,
                                           M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_AUTO, 0, 0, 0, 0, 0)
            if armed and m.custom_mode == MODE_AUTO and auto_t is None:
                auto_t = t_vehicle
        elif kind == "STATUSTEXT":
            texts.append(f"{t_vehicle:.1f} {m.text}")
        elif kind == "SIMSTATE":
            truth = (m.lat, m.lng)
        elif kind == "SIM_STATE":
            if math.isfinite(m.alt):
                alt_true = m.alt
        elif kind == "GLOBAL_POSITION_INT":
            if m.time_boot_ms <= last_boot_ms:
                continue
            last_boot_ms = m.time_boot_ms
            t_vehicle = m.time_boot_ms / 1000.0
            vel = (m.vx / 100.0, m.vy / 100.0)
            if auto_t is not None and t_vehicle - auto_t > end_s:
                break
            if truth is None or t_vehicle < next_fix_t:
                continue
            step = 1.0 if armed else 0.1
            next_fix_t = (math.floor(t_vehicle / step + 1e-9) + 1) * step
            rel = None if auto_t is None else t_vehicle - auto_t
            fix = rel is None or any(a <= rel < b and f for a, b, f in sched)
            gps_s = gps_epoch + t_vehicle
            week = int(gps_s // SECONDS_PER_WEEK)
            week_ms = int(round((gps_s - week * SECONDS_PER_WEEK) * 1000.0))
            flags = (M.GPS_INPUT_IGNORE_FLAG_VDOP | M.GPS_INPUT_IGNORE_FLAG_VEL_VERT
                     | M.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY)
            if velocity_mode == "ignore":
                flags |= M.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ | M.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
            if fix:
                noise = fix_sigma_m if armed else 1.0
                dn, de = rng.gauss(0, noise), rng.gauss(0, noise)
                lat = truth[0] / 1e7 + dn / EARTH_R_M / k
                lon = truth[1] / 1e7 + de / (EARTH_R_M * math.cos(lat0 * k)) / k
                conn.mav.gps_input_send(int(t_vehicle * 1e6), 0, flags, week_ms, week, 3, int(round(lat * 1e7)),
                                        int(round(lon * 1e7)), float(alt_true), 0.8, 9999, vel[0], vel[1], 0.0,
                                        1.0, noise, 9999, 10)
                sent["fix"] += 1
            else:
                conn.mav.gps_input_send(int(t_vehicle * 1e6), 0, flags, week_ms, week, 1, 0, 0, 0.0, 99.99,
                                        99.99, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
                sent["nofix"] += 1
    conn.close()
    time.sleep(1.0)
    logs = sitl.workdir / "logs"
    try:
        last = (logs / "LASTLOG.TXT").read_text().strip()
        src = logs / f"{int(last):08d}.BIN"
        shutil.copy(src, Path(out_dir) / "flight.BIN")
    except (OSError, ValueError) as exc:
        texts.append(f"no log: {exc}")
    result = {"fix_sigma_m": fix_sigma_m, "seed": seed, "auto_t_s": auto_t, "end_t_s": t_vehicle, "schedule": sched, "sent": sent, "params_set": set_ok,
              "wind_mps": wind_mps, "wind_from_deg": wind_from_deg, "velocity_mode": velocity_mode,
              "statustext": texts[-300:]}
    (Path(out_dir) / "driver.json").write_text(json.dumps(result, indent=1))
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--gaps", default="60,180,360,600")
    ap.add_argument("--fix-s", type=float, default=240.0)
    ap.add_argument("--between-s", type=float, default=120.0)
    ap.add_argument("--wind-mps", type=float, default=None)
    ap.add_argument("--wind-from-deg", type=float, default=65.0)
    ap.add_argument("--parm", action="append", default=[], help="parameter files after arduplane-gps-denied.parm")
    ap.add_argument("--set", action="append", default=[], help="NAME=VALUE set by PARAM_SET before arming")
    ap.add_argument("--velocity", choices=("echo", "ignore"), default="echo")
    ap.add_argument("--leg-km", type=float, default=None, help="fly out and back along legs of this length "
                    "(a 180 deg turn every leg) instead of one straight line")
    ap.add_argument("--triangle-km", type=float, default=None, help="fly a triangle of this side round and round "
                    "(legs in three headings, what mavplan calibrate needs)")
    ap.add_argument("--fix-sigma-m", type=float, default=FIX_NOISE_M,
                    help="in-flight fix noise and the accuracy it is sent with [m] (default 10)")
    ap.add_argument("--seed", type=int, default=1, help="the fix noise's seed")
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--home", default="12.9716,77.5946,920,60")
    a = ap.parse_args(argv)
    from testkit import arduplane

    why = arduplane.skip_reason()
    if why:
        print(f"bench_long_gap: cannot run ArduPlane SITL: {why}", file=sys.stderr)
        return 1
    gaps = [float(g) for g in a.gaps.split(",") if g]
    end_s = schedule(a.fix_s, gaps, a.between_s)[-1][1]
    params = {kv.split("=")[0]: float(kv.split("=")[1]) for kv in a.set}
    r = arduplane.run_driver(HERE, "fly", {"out_dir": str(Path(a.out).resolve()), "gaps": gaps, "fix_s": a.fix_s,
                                           "between_s": a.between_s, "wind_mps": a.wind_mps,
                                           "wind_from_deg": a.wind_from_deg, "params": params,
                                           "velocity_mode": a.velocity, "leg_km": a.leg_km,
                                           "triangle_km": a.triangle_km,
                                           "fix_sigma_m": a.fix_sigma_m, "seed": a.seed},
                             timeout_s=300 + (end_s + 120) / a.speedup * 5,
                             home=tuple(float(v) for v in a.home.split(",")), speedup=a.speedup,
                             defaults=(str(arduplane.GPS_DENIED_PARM), *a.parm))
    print(json.dumps({k: v for k, v in r.items() if k != "statustext"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
