"""What ArduPlane did in each fix gap of a bench_long_gap.py flight, from its own DataFlash log.

    python benchmarks/long_gap_report.py runs/calm-old [more dirs...] [--events] [--markdown]

Per gap (vehicle time since AUTO from driver.json): the true error of the AHRS
position (POS, what navigation flies on) against the simulator (SIM) at the
gap's start and end, its largest value in the gap and the mean growth rate
(end - start) / duration; the same for the DCM estimate (AHR2) and for EKF3's
primary lane (XKF1 PN/PE about its origin, ORGN); the number of "AHRS: DCM
active" messages, EKF3 lane switches (XKF4 PI changes), EKF3 faults (XKF4 FS
nonzero: bit 5 is "badly conditioned airspeed fusion", which re-initialises
the covariance) and position resets in and just after the gap; EKF3's wind
(XKF2) against the simulated wind (driver.json).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

EARTH_R_M = 6378137.0
AFTER_S = 30.0  # what happens in the seconds after the fixes return counts with the gap


def _en(lat, lon, lat0, lon0):
    k = math.pi / 180
    return ((np.asarray(lon) - lon0) * k * EARTH_R_M * math.cos(lat0 * k), (np.asarray(lat) - lat0) * k * EARTH_R_M)


def read(log_path: Path) -> dict:
    from pymavlink import DFReader

    log = DFReader.DFReader_binary(str(log_path), zero_time_base=False)
    d = {k: [] for k in ("SIM", "POS", "AHR2", "XKF1", "XKF2", "XKF4", "MSG", "ORGN", "GPS", "ARSP", "DCM", "XKV1")}
    while True:
        m = log.recv_match(type=list(d))
        if m is None:
            break
        t = m.TimeUS / 1e6
        k = m.get_type()
        if k == "SIM":
            d[k].append((t, m.Lat, m.Lng, m.Yaw))
        elif k in ("POS", "AHR2"):
            d[k].append((t, m.Lat, m.Lng))
        elif k == "XKF1":
            d[k].append((t, m.C, m.PN, m.PE, m.VN, m.VE))
        elif k == "XKF2":
            d[k].append((t, m.C, m.VWN, m.VWE))
        elif k == "XKF4":
            d[k].append((t, m.C, m.TS, m.SS, m.FS, m.PI))
        elif k == "MSG":
            d[k].append((t, m.Message))
        elif k == "ORGN" and m.Type == 0:
            d[k].append((t, m.Lat, m.Lng))
        elif k == "GPS":
            d[k].append((t, m.Status))
        elif k == "ARSP":
            d[k].append((t, m.I, m.Airspeed, m.H, m.Pri))
        elif k == "DCM":
            d[k].append((t, m.VWN, m.VWE))
        elif k == "XKV1":
            d[k].append((t, m.C, m.V07, m.V08))
    return d


def _load(run_dir: Path):
    """The run's driver record, its log's rows, the AUTO time, the truth (SIM), its first position and its
    east/north track from there."""
    drv = json.loads((run_dir / "driver.json").read_text())
    d = read(run_dir / "flight.BIN")
    sim = np.array(d["SIM"])
    lat0, lon0 = sim[0, 1], sim[0, 2]
    se, sn = _en(sim[:, 1], sim[:, 2], lat0, lon0)
    return drv, d, drv["auto_t_s"], sim, lat0, lon0, se, sn


def analyse(run_dir: Path, events: bool = False) -> dict:
    drv, d, auto, sim, lat0, lon0, se, sn = _load(run_dir)

    def err_track(rows):
        a = np.array(rows)
        e, n = _en(a[:, 1], a[:, 2], lat0, lon0)
        te, tn = np.interp(a[:, 0], sim[:, 0], se), np.interp(a[:, 0], sim[:, 0], sn)
        return a[:, 0], np.hypot(e - te, n - tn), e - te, n - tn

    tracks = {"ahrs": err_track(d["POS"]), "dcm": err_track(d["AHR2"])}
    # EKF3 primary lane: XKF1 of the lane XKF4 names primary, about the EKF origin
    xk1 = np.array(d["XKF1"])
    xk4 = np.array(d["XKF4"])
    org = d["ORGN"][-1] if d["ORGN"] else None
    if org is not None and len(xk1):
        oe, on = _en(org[1], org[2], lat0, lon0)
        pri_t, pri = xk4[xk4[:, 1] == 0][:, 0], xk4[xk4[:, 1] == 0][:, 5]
        rows = []
        for lane in (0, 1):
            sel = xk1[xk1[:, 1] == lane]
            rows.append(sel)
        t0 = rows[0][:, 0]
        p_at = np.interp(t0, pri_t, pri) if len(pri_t) else np.zeros_like(t0)
        pn = np.where(p_at < 0.5, rows[0][:, 2], np.interp(t0, rows[1][:, 0], rows[1][:, 2]))
        pe = np.where(p_at < 0.5, rows[0][:, 3], np.interp(t0, rows[1][:, 0], rows[1][:, 3]))
        te, tn = np.interp(t0, sim[:, 0], se), np.interp(t0, sim[:, 0], sn)
        tracks["ekf3"] = (t0, np.hypot(pe + oe - te, pn + on - tn), pe + oe - te, pn + on - tn)
    msgs = d["MSG"]
    out = {"run": run_dir.name, "wind_mps": drv.get("wind_mps"), "gaps": []}
    w_true = None
    if drv.get("wind_mps"):
        # SIM_WIND_DIR: where the wind blows FROM; the air moves the other way
        a = math.radians(drv["wind_from_deg"])
        w_true = (-drv["wind_mps"] * math.cos(a), -drv["wind_mps"] * math.sin(a))  # north, east
    xk2 = np.array(d["XKF2"])
    xk2 = xk2[xk2[:, 1] == 0]
    for a, b, fix in drv["schedule"]:
        if fix:
            continue
        ga, gb = auto + a, auto + b
        g = {"gap_s": round(b - a)}
        for name, (t, err, ee, en) in tracks.items():
            i0, i1 = np.searchsorted(t, ga), min(np.searchsorted(t, gb), len(t) - 1)
            seg = err[i0:i1 + 1]
            g[name] = {"start_m": round(float(err[i0]), 1), "end_m": round(float(err[i1]), 1),
                       "max_m": round(float(seg.max()), 1),
                       "rate_mps": round(float(err[i1] - err[i0]) / (b - a), 3),
                       "end_en_m": [round(float(ee[i1]), 1), round(float(en[i1]), 1)]}
        ys = sim[(sim[:, 0] >= ga) & (sim[:, 0] < gb)][:, 3]
        g["turned_deg"] = round(float(np.abs(np.diff(np.unwrap(np.radians(ys)))).sum() * 180 / math.pi)) if len(ys) > 1 else 0
        win = [(t, s) for t, s in msgs if ga <= t < gb + AFTER_S]
        g["dcm_active_msgs"] = sum("DCM active" in s for _, s in win)
        g["lane_switch_msgs"] = sum("lane switch" in s.lower() for _, s in win)
        sel = (xk4[:, 0] >= ga) & (xk4[:, 0] < gb + AFTER_S)
        pri = xk4[sel & (xk4[:, 1] == 0)][:, 5]
        g["primary_changes"] = int(np.count_nonzero(np.diff(pri))) if len(pri) > 1 else 0
        g["fault_rows"] = int(np.count_nonzero(xk4[sel][:, 4]))
        fr = xk4[sel & (xk4[:, 4] != 0)]
        g["first_fault_s_into_gap"] = round(float(fr[0, 0] - ga), 1) if len(fr) else None
        ws = xk2[(xk2[:, 0] >= ga) & (xk2[:, 0] < gb)]
        if len(ws):
            g["ekf_wind_ne_start"] = [round(float(ws[0, 2]), 2), round(float(ws[0, 3]), 2)]
            g["ekf_wind_ne_end"] = [round(float(ws[-1, 2]), 2), round(float(ws[-1, 3]), 2)]
        if events:
            g["msgs"] = [f"{t - auto:.1f} {s}" for t, s in win]
        out["gaps"].append(g)
    out["true_wind_ne"] = w_true
    out["all_msgs_dcm"] = sum("DCM active" in s for _, s in msgs)
    return out


def markdown(results: list[dict]) -> str:
    lines = ["| run | gap s | sum abs dyaw deg | AHRS start m | AHRS end m | AHRS rate m/s | AHRS max m | EKF3 end m | "
             "DCM end m | DCM-active msgs | EKF3 fault rows | lane switches | 1st fault s |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        for g in r["gaps"]:
            lines.append(f"| {r['run']} | {g['gap_s']} | {g['turned_deg']} | {g['ahrs']['start_m']} | {g['ahrs']['end_m']} | "
                         f"{g['ahrs']['rate_mps']} | "
                         f"{g['ahrs']['max_m']} | {g.get('ekf3', {}).get('end_m', '')} | {g['dcm']['end_m']} | "
                         f"{g['dcm_active_msgs']} | {g['fault_rows']} | {g['primary_changes']} | "
                         f"{g['first_fault_s_into_gap']} |")
    return "\n".join(lines)


def velocity_errors(run_dir: Path, step_s: float = 60.0) -> list[str]:
    """Per gap, every ``step_s``: the AHRS position error's mean rate (east, north m/s), the truth's mean heading
    and the error at the end of the step: where in a gap the error grew, and on which heading."""
    drv, d, auto, sim, lat0, lon0, se, sn = _load(run_dir)
    pos = np.array(d["POS"])
    pe, pn = _en(pos[:, 1], pos[:, 2], lat0, lon0)
    ee, en = pe - np.interp(pos[:, 0], sim[:, 0], se), pn - np.interp(pos[:, 0], sim[:, 0], sn)
    out = []
    for a, b, fix in drv["schedule"]:
        if fix:
            continue
        out.append(f"{run_dir.name}: gap {b - a:.0f} s")
        for s in np.arange(a, b, step_s):
            e = min(s + step_s, b)
            i, j = np.searchsorted(pos[:, 0], auto + s), min(np.searchsorted(pos[:, 0], auto + e), len(pos) - 1)
            ys = np.radians(sim[(sim[:, 0] >= auto + s) & (sim[:, 0] < auto + e)][:, 3])
            hdg = math.degrees(math.atan2(np.sin(ys).mean(), np.cos(ys).mean())) % 360 if len(ys) else float("nan")
            dt = max(pos[j, 0] - pos[i, 0], 1e-9)
            out.append(f"  +{s - a:5.0f} s  heading {hdg:4.0f} deg  error rate E {(ee[j] - ee[i]) / dt:6.2f} "
                       f"N {(en[j] - en[i]) / dt:6.2f} m/s  error {math.hypot(ee[j], en[j]):8.1f} m")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--events", action="store_true")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--rates", type=float, default=None, metavar="S",
                    help="print the error's rate every S seconds of each gap instead")
    a = ap.parse_args(argv)
    if a.rates:
        for r in a.runs:
            print("\n".join(velocity_errors(Path(r), a.rates)))
        return 0
    res = [analyse(Path(r), a.events) for r in a.runs]
    print(markdown(res) if a.markdown else json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
