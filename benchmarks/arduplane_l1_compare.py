"""Fly the mission with mavplan's L1 kernel and compare with ArduPlane's recorded flight.

    python benchmarks/arduplane_l1_compare.py MISSION.waypoints TRACK.csv \
        [--wind-mps 5 --wind-from-deg 65] [--period-s 15 --damping 0.75 --xtrack-i 0.02]

TRACK.csv comes from benchmarks/arduplane_probe.py.  The simulation starts
where ArduPlane completed its takeoff (the first row whose current item is
past NAV_TAKEOFF: true position, heading and airspeed from the recording),
flies a Dubins vehicle at the recorded mean cruise airspeed with the
`mavplan.model.l1_guidance` law (10 Hz like ArduPlane's navigation loop, a
first-order bank lag) through the remaining NAV items with ArduPlane's leg
rules: the first leg after the takeoff is flown direct (no cross-track), the
later ones along the line from the previous waypoint; a waypoint switches at
its acceptance distance or its finish line.  It stops within
``--goal-radius-m`` of the last item, as the probe does.

Prints the distance from each recorded true position to the simulated track
(p50/p95/max) and the flight-time difference, as JSON.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys

import numpy as np

from mavplan.formats import read_mission
from mavplan.model.l1_guidance import (
    acceptance_distance_m,
    bank_lag,
    l1_turn_rate,
    past_finish_line,
    waypoint_reached,
)

LATLON_TO_M = 0.011131884502145034  # ArduPilot's metres per 1e-7 degree of latitude
NAV_COMMANDS = {16, 17, 18, 19, 21, 22, 31}
G_MPS2 = 9.80665


def _en(lat_deg, lon_deg, lat0_deg, lon0_deg):
    """ArduPilot's flat-earth offsets [m] (east, north) of lat/lon from the origin."""
    n = (np.asarray(lat_deg) - lat0_deg) * 1e7 * LATLON_TO_M
    e = (np.asarray(lon_deg) - lon0_deg) * 1e7 * LATLON_TO_M * math.cos(math.radians(lat0_deg))
    return e, n


def _track(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))

    def col(name):
        return np.array([float(r[name]) if r[name] not in ("", None) else np.nan for r in rows])

    return {k: col(k) for k in rows[0]}


def _polyline_distance(px, py, qx, qy):
    """Distance [m] from each point (px, py) to the polyline (qx, qy)."""
    ax, ay, bx, by = qx[:-1], qy[:-1], qx[1:], qy[1:]
    dx, dy = bx - ax, by - ay
    len2 = np.maximum(dx * dx + dy * dy, 1e-12)
    out = np.empty(px.shape[0])
    for i in range(px.shape[0]):
        t = np.clip(((px[i] - ax) * dx + (py[i] - ay) * dy) / len2, 0.0, 1.0)
        out[i] = np.sqrt(np.min((ax + t * dx - px[i]) ** 2 + (ay + t * dy - py[i]) ** 2))
    return out


def simulate(start, legs, airspeed_mps, wind_en, period_s, damping, xtrack_i_gain, roll_limit_rad, tau_s,
             goal_radius_m, wp_radius_m, dt_s=0.02, nav_dt_s=0.1, max_s=4000.0, speed_profile=None, turn_efficiency=1.0):
    """Dubins flight with the L1 kernel at true airspeed ``airspeed_mps``; returns (t_s, e, n) and the switch times.

    start: (e, n, psi); legs: list of (e, n, item_radius_m) for the NAV items after the takeoff, the
    last being the goal.  speed_profile: optional (t_s, true airspeed [m/s]) arrays that replace the
    constant ``airspeed_mps`` (the recorded speeds, to test the lateral law alone).  turn_efficiency:
    the fraction of the coordinated turn rate g tan(bank) / V the airframe achieves.
    """
    e, n, psi = start
    bank = 0.0
    xi = 0.0
    last_nu = 0.0
    u_bank = 0.0
    leg = 0
    ae, an = e, n
    crosstrack = False  # the first leg after a takeoff is not cross-tracked
    steps_per_nav = max(1, round(nav_dt_s / dt_s))
    t = 0.0
    ts, es, ns, switches = [0.0], [e], [n], []
    l1_m = 0.0
    for k in range(int(max_s / dt_s)):
        be, bn, radius = legs[leg]
        if speed_profile is not None:
            airspeed_mps = float(np.interp(t, speed_profile[0], speed_profile[1]))
        ve = airspeed_mps * math.cos(psi) + wind_en[0]
        vn = airspeed_mps * math.sin(psi) + wind_en[1]
        if k % steps_per_nav == 0:
            a_e, a_n = (ae, an) if crosstrack else (e, n)
            _, u_bank, xi, last_nu, l1_m, _ = l1_turn_rate(e, n, psi, ve, vn, airspeed_mps, a_e, a_n, be, bn, xi,
                                                           last_nu, nav_dt_s, period_s, damping, xtrack_i_gain,
                                                           roll_limit_rad, G_MPS2)
            if leg == len(legs) - 1:
                if math.hypot(be - e, bn - n) <= goal_radius_m:
                    break
            else:
                nxt = legs[leg + 1]
                turn = (math.atan2(nxt[1] - bn, nxt[0] - be) - math.atan2(bn - an, be - ae)
                        if crosstrack else math.pi / 2)
                turn = (turn + math.pi) % (2 * math.pi) - math.pi
                acc = acceptance_distance_m(radius, wp_radius_m, l1_m, turn, 1.0)
                if waypoint_reached(e, n, a_e, a_n, be, bn, acc):
                    switches.append(round(t, 2))
                    ae, an = be, bn  # the next leg runs from this waypoint
                    crosstrack = True
                    leg += 1
                    nb = legs[leg]
                    if past_finish_line(e, n, ae, an, nb[0], nb[1]):
                        ae, an = e, n  # ArduPlane: "Resetting previous waypoint"
        bank = bank_lag(bank, u_bank, dt_s, tau_s)
        psi += -turn_efficiency * G_MPS2 * math.tan(bank) / airspeed_mps * dt_s
        e += ve * dt_s
        n += vn * dt_s
        t += dt_s
        ts.append(t)
        es.append(e)
        ns.append(n)
    return np.array(ts), np.array(es), np.array(ns), switches


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("waypoints")
    ap.add_argument("track")
    ap.add_argument("--wind-mps", type=float, default=0.0)
    ap.add_argument("--wind-from-deg", type=float, default=0.0)
    ap.add_argument("--period-s", type=float, default=15.0)
    ap.add_argument("--damping", type=float, default=0.75)
    ap.add_argument("--xtrack-i", type=float, default=0.02)
    ap.add_argument("--roll-limit-deg", type=float, default=65.0)
    ap.add_argument("--wp-radius-m", type=float, default=50.0)
    ap.add_argument("--tau-s", type=float, default=0.5, help="bank lag time constant [s]")
    ap.add_argument("--goal-radius-m", type=float, default=150.0, help="arrival: this close to the last item (the scenario goal radius) [m]")
    ap.add_argument("--airspeed-mps", type=float, default=None,
                    help="equivalent airspeed [m/s]; default: the recorded mean (VFR_HUD) after the takeoff")
    ap.add_argument("--eas2tas", type=float, default=None,
                    help="true/equivalent airspeed ratio; default: recorded ground/air speed (right without wind)")
    ap.add_argument("--recorded-speed", action="store_true",
                    help="fly the recorded ground speed (no wind) instead of a constant airspeed")
    ap.add_argument("--turn-efficiency", type=float, default=1.0,
                    help="fraction of g tan(bank)/V the airframe turns at (ArduPilot's SITL plane: ~0.75)")
    ap.add_argument("--profile", action="store_true", help="print the distances every 50 s on stderr")
    a = ap.parse_args(argv)
    items = read_mission(a.waypoints)
    home = items[0]
    lat0, lon0 = home.x / 1e7, home.y / 1e7
    nav = [it for it in items[1:] if it.command in NAV_COMMANDS]
    takeoff_seq = next(it.seq for it in nav if it.command == 22)
    tr = _track(a.track)
    # the recording may come from a mission with a DO_CHANGE_SPEED inserted: match NAV items by position
    seq = tr["seq"]
    i0 = int(np.argmax(seq > takeoff_seq))
    te, tn = _en(tr["true_lat_deg"], tr["true_lon_deg"], lat0, lon0)
    yaw = math.radians(tr["true_yaw_deg"][i0])
    start = (float(te[i0]), float(tn[i0]), math.pi / 2 - yaw)
    ge, gn = _en(nav[-1].x / 1e7, nav[-1].y / 1e7, lat0, lon0)
    near = np.nonzero(np.hypot(te - ge, tn - gn) <= a.goal_radius_m)[0]
    i1 = int(near[near > i0][0]) if np.any(near > i0) else len(te) - 1  # arrival, as the probe counts it
    after = slice(i0, i1 + 1)
    cruise = slice(i0 + 100, i1 + 1)  # 20 s after the takeoff: the speed has settled
    airspeed = a.airspeed_mps or float(np.nanmean(tr["airspeed_mps"][cruise]))
    eas2tas = a.eas2tas or float(np.nanmean(tr["groundspeed_mps"][cruise]) / np.nanmean(tr["airspeed_mps"][cruise]))
    tas = airspeed * eas2tas
    legs = []
    for it in nav:
        if it.command == 22:
            continue
        le, ln = _en(it.x / 1e7, it.y / 1e7, lat0, lon0)
        legs.append((float(le), float(ln), float(it.param2) if it.command == 16 else 0.0))
    wdir = math.radians(a.wind_from_deg)
    wind_en = (-a.wind_mps * math.sin(wdir), -a.wind_mps * math.cos(wdir))
    ts, se, sn, switches = simulate(start, legs, tas, wind_en, a.period_s, a.damping, a.xtrack_i,
                                    math.radians(a.roll_limit_deg), a.tau_s, a.goal_radius_m, a.wp_radius_m,
                                    speed_profile=(tr["t_s"][after] - tr["t_s"][i0], tr["groundspeed_mps"][after])
                                    if a.recorded_speed else None, turn_efficiency=a.turn_efficiency)
    d = _polyline_distance(te[after], tn[after], se, sn)
    t_after = tr["t_s"][after] - tr["t_s"][i0]
    same_t = np.hypot(np.interp(t_after, ts, se) - te[after], np.interp(t_after, ts, sn) - tn[after])
    t_rec = tr["t_s"]
    # ArduPlane's switch times: when the current item changes, after the takeoff
    changes = [round(float(t_rec[j] - t_rec[i0]), 2) for j in range(i0 + 1, i1 + 1) if seq[j] != seq[j - 1]]
    out = {
        "start_en_m": [round(start[0], 1), round(start[1], 1)], "start_heading_deg_ccw_east": round(math.degrees(start[2]), 1),
        "takeoff_done_s": round(float(t_rec[i0] - t_rec[0]), 2), "arrival_s": round(float(t_rec[i1] - t_rec[0]), 2),
        "takeoff_done_dist_from_home_m": round(float(math.hypot(te[i0] - te[0], tn[i0] - tn[0])), 1), "airspeed_mps": round(airspeed, 2),
        "eas2tas": round(eas2tas, 4), "true_airspeed_mps": round(tas, 2),
        "distance_m": {"p50": round(float(np.percentile(d, 50)), 1), "p95": round(float(np.percentile(d, 95)), 1),
                       "max": round(float(d.max()), 1)},
        "distance_same_time_m": {"p50": round(float(np.percentile(same_t, 50)), 1),
                                 "p95": round(float(np.percentile(same_t, 95)), 1), "max": round(float(same_t.max()), 1)},
        "worst_at_s": round(float(t_after[int(np.argmax(d))]), 1),
        "flight_after_takeoff_s": {"arduplane": round(float(t_rec[i1] - t_rec[i0]), 2), "l1_sim": round(float(ts[-1]), 2)},
        "switch_s": {"arduplane": changes, "l1_sim": switches},
    }
    out["flight_after_takeoff_s"]["difference"] = round(out["flight_after_takeoff_s"]["l1_sim"]
                                                        - out["flight_after_takeoff_s"]["arduplane"], 2)
    if a.profile:
        for k in range(0, len(d), 250):
            print(f"t={t_after[k]:7.1f} s  off-track {d[k]:6.1f} m  same-time {same_t[k]:6.1f} m", file=sys.stderr)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
