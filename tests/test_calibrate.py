"""`mavplan calibrate`: the fit on synthetic flights with known wind, airspeed scale and heading bias.

The flights are written by the test as an ArduPilot DataFlash log (FMT records,
then XKF1 / XKF2 / SIM / SIM2 / GPS / ARSP / PARM rows laid out as ArduPilot
logs them, and where asked GPA and XKV1 rows: an autopilot's fix belief,
tests/test_autopilot_belief.py fits it on arrays) and as a telemetry
log (MAVLink messages behind 8-byte stamps, as MAVProxy writes them).  The
synthetic vehicle is an estimator that dead-reckons on airspeed: in a window
without fixes it holds its wind, with fixes its wind absorbs whatever its
airspeed and heading get wrong (what ArduPilot's EKF3 did in SITL,
SPEC-18).  The truth flies (1 + k) x the believed airspeed, b clockwise of
the believed heading, in the wind W.  ArduPlane SITL's own logs are fitted
in tests/test_arduplane_calibrate.py.
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import subprocess
import sys
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest
import yaml
from pymavlink import DFReader

from mavplan.cli import main
from mavplan.common.errors import FileError, MissionFormatError
from mavplan.formats.dataflash import read_dataflash_flight
from mavplan.formats.tlog import read_tlog_flight
from mavplan.jobs.calibrate import (
    calibrate,
    distinct_headings,
    fit_air_data,
    sigma_rule,
    wind_from_deg,
)

REPO = Path(__file__).resolve().parents[1]
SPEC_KEYS = {"wind_error_sigma_mps", "wind_error_noise_mps_per_sqrt_s", "airspeed_scale_sigma",
             "heading_bias_sigma_deg", "speed_noise_m_per_sqrt_s", "gyro_noise_deg_per_sqrt_s",
             "autopilot_velocity_noise_mps_per_sqrt_s", "autopilot_gap_sigma_m", "fixes"}
ZIGZAG_DEG = (10.0, 110.0, 30.0, 130.0, 50.0)
RATE_HZ = 10.0

# message type numbers and layouts: (name, format, columns)
FORMATS = {
    129: ("XKF1", "QBccCff", "TimeUS,C,Roll,Pitch,Yaw,VN,VE"),
    130: ("XKF2", "QBff", "TimeUS,C,VWN,VWE"),
    131: ("SIM", "Qccf", "TimeUS,Roll,Pitch,Yaw"),
    132: ("SIM2", "Qff", "TimeUS,VN,VE"),
    133: ("GPS", "QBBff", "TimeUS,I,Status,Spd,GCrs"),
    134: ("ARSP", "QBf", "TimeUS,I,Airspeed"),
    135: ("PARM", "QNf", "TimeUS,Name,Value"),
    136: ("GPA", "QBC", "TimeUS,I,HAcc"),
    137: ("XKV1", "QBff", "TimeUS,C,V07,V08"),
}
_STRUCT = {"Q": "Q", "B": "B", "c": "h", "C": "H", "f": "f", "n": "4s", "N": "16s", "Z": "64s"}


def _fmt(msg_type: int, name: str, fmt: str, cols: str) -> bytes:
    length = 3 + struct.calcsize("<" + "".join(_STRUCT[c] for c in fmt))
    return b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", msg_type, length, name.encode(), fmt.encode(), cols.encode())


def _row(msg_type: int, *values) -> bytes:
    fmt = FORMATS[msg_type][1]
    return b"\xa3\x95" + bytes([msg_type]) + struct.pack("<" + "".join(_STRUCT[c] for c in fmt), *values)


def _compass(v_en: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(v_en[..., 0], v_en[..., 1])) % 360.0


def flight(k: float = 0.05, b_deg: float = -3.0, wind_en=(2.0, -3.0), headings=ZIGZAG_DEG, leg_s: float = 110.0,
           aided_s: float = 25.0, turn_s: float = 20.0, noise_mps: float = 0.05, seed: int = 1,
           tas_mps: float = 22.0, wind_walk: float = 0.0) -> dict:
    """A synthetic zig-zag: per leg `aided_s` with fixes, then a window without; turns (with fixes) between legs.

    Returns the rows (10 Hz): time, believed air velocity a, estimator velocity and wind, the truth velocity,
    aiding, airspeed and the yaws."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / RATE_HZ
    plan = []  # (duration, heading from, heading to, aided)
    prev = headings[0]
    plan.append((30.0, prev, prev, True))  # after take-off, with fixes
    for i, h in enumerate(headings):
        if i:
            plan.append((turn_s, prev, h, True))
        plan.append((aided_s, h, h, True))
        plan.append((leg_s - aided_s, h, h, False))
        prev = h
    psi, aided = [], []
    for dur, h0, h1, on in plan:
        n = int(round(dur * RATE_HZ))
        delta = (h1 - h0 + 180.0) % 360.0 - 180.0
        psi.append(h0 + delta * np.arange(n) / n)
        aided.append(np.full(n, on))
    psi_arr, aided_arr = np.concatenate(psi) % 360.0, np.concatenate(aided)
    n = psi_arr.size
    t = 100.0 + dt * np.arange(n)
    a = tas_mps * np.stack([np.sin(np.radians(psi_arr)), np.cos(np.radians(psi_arr))], axis=1)
    true_dir = np.radians(psi_arr + b_deg)
    true_air = (1.0 + k) * tas_mps * np.stack([np.sin(true_dir), np.cos(true_dir)], axis=1)
    wind = np.asarray(wind_en, dtype=float) + np.cumsum(rng.normal(0.0, wind_walk * math.sqrt(dt), (n, 2)), axis=0)
    v_true = wind + true_air
    w_est = np.zeros((n, 2))
    for i in range(n):  # with fixes the estimator's wind follows what makes its velocity right; without, it holds
        w_est[i] = v_true[i] - a[i] if aided_arr[i] or i == 0 else w_est[i - 1]
    v_est = w_est + a
    ref = v_true + rng.normal(0.0, noise_mps, (n, 2))
    return {"t": t, "a": a, "v_est": v_est, "w_est": w_est, "ref": ref, "aided": aided_arr, "psi": psi_arr,
            "yaw_true": (psi_arr + b_deg) % 360.0, "airspeed": np.full(n, tas_mps / 1.05)}


def write_dataflash(path, f: dict, *, sim: bool = True, gps2: bool = False, arsp: bool = True,
                    params: dict | None = None, belief_noise: float | None = None, gpa: bool = True,
                    hacc_m: float = 20.0, belief_hold_m: float | None = None) -> None:
    """The flight as a DataFlash log; without `sim` a second GPS (instance 1) carries the truth (`gps2`).

    With `belief_noise` [m/s/sqrt(s)] the autopilot's variance (XKV1, 2 Hz) is the fix belief (a position-velocity
    covariance whose velocity is a random walk of that density, in 2 x 2 matrices) run on its fixes (each aided
    GPS row, accuracy `hacc_m`, in a GPA row beside it when `gpa`); `belief_hold_m` [m]: without fixes it
    stops there, its velocity known (the model's belief in a gap)."""
    out = [_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")]
    belief = np.diag([25.0, 0.0])
    out += [_fmt(t, *v) for t, v in FORMATS.items()]
    for name, value in (params or {"EK3_PRIMARY": 0.0, "SIM_WIND_SPD": 3.6}).items():
        out.append(_row(135, 0, name.encode(), value))
    for i, t in enumerate(f["t"]):
        us = int(round(t * 1e6))
        ve, vn = f["v_est"][i]
        out.append(_row(129, us, 0, 0, 0, int(round(f["psi"][i] * 100)) % 36000, vn, ve))
        out.append(_row(129, us, 1, 0, 0, 0, 0.0, 0.0))  # a second core: not the primary one
        out.append(_row(130, us, 0, f["w_est"][i][1], f["w_est"][i][0]))
        if sim:
            out.append(_row(131, us, 0, 0, float((f["yaw_true"][i] + 180.0) % 360.0 - 180.0)))
            out.append(_row(132, us, float(f["ref"][i][1]), float(f["ref"][i][0])))
        if belief_noise is not None:
            dt = f["t"][i] - f["t"][i - 1] if i else 0.0
            F = np.array([[1.0, dt], [0.0, 1.0]])
            belief = F @ belief @ F.T + belief_noise ** 2 * np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
            if belief_hold_m is not None and not f["aided"][i] and belief[0, 0] > belief_hold_m ** 2:
                belief = np.diag([belief_hold_m ** 2, 0.0])
        if i % 2 == 0:
            out.append(_row(133, us, 0, 3 if f["aided"][i] else 1, 0.0, 0.0))
            if belief_noise is not None and gpa:
                out.append(_row(136, us, 0, int(round(hacc_m * 100)) if f["aided"][i] else 0))
            if belief_noise is not None and f["aided"][i]:
                k = belief[:, :1] / (belief[0, 0] + hacc_m ** 2)
                belief = belief - k @ belief[:1, :]
            if gps2:
                spd = float(np.hypot(*f["ref"][i]))
                out.append(_row(133, us, 1, 3, spd, float(_compass(f["ref"][i]))))
        if belief_noise is not None and i % 5 == 0:
            out.append(_row(137, us, 0, belief[0, 0], belief[0, 0]))
            out.append(_row(137, us, 1, 1e9, 1e9))  # another core's: not the primary one
        if arsp:
            out.append(_row(134, us, 0, float(f["airspeed"][i])))
    path.write_bytes(b"".join(out))


def write_tlog(path, f: dict, *, sim: bool = True) -> None:
    """The flight as a telemetry log: GLOBAL_POSITION_INT, WIND, SIM_STATE, GPS_RAW_INT, VFR_HUD at 10 Hz."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
    chunks = []
    for i, t in enumerate(f["t"]):
        stamp = struct.pack(">Q", int((1.7e9 + t) * 1e6))
        ve, vn = f["v_est"][i]
        w = f["w_est"][i]
        msgs = [mavlink.MAVLink_global_position_int_message(int(t * 1000), 0, 0, 0, 0, int(round(vn * 100)),
                                                             int(round(ve * 100)), 0, int(f["psi"][i] * 100)),
                mavlink.MAVLink_wind_message(float(wind_from_deg(w[0], w[1])), float(np.hypot(*w)), 0.0),
                mavlink.MAVLink_gps_raw_int_message(int(t * 1e6), 3 if f["aided"][i] else 1, 0, 0, 0, 0, 0,
                                                    0, 0, 10),
                mavlink.MAVLink_vfr_hud_message(float(f["airspeed"][i]), 0.0, 0, 0, 0.0, 0.0)]
        if sim:
            yaw = math.radians((f["yaw_true"][i] + 180.0) % 360.0 - 180.0)
            msgs.append(mavlink.MAVLink_sim_state_message(1, 0, 0, 0, 0, yaw, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                                                          float(f["ref"][i][1]), float(f["ref"][i][0]), 0.0))
        for m in msgs:
            chunks.append(stamp + m.pack(mav))
    path.write_bytes(b"".join(chunks))


def _json(argv) -> tuple[int, dict]:
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(argv)
    return code, (json.loads(buf.getvalue()) if buf.getvalue().strip() else {})


# ---------------------------------------------------------------------------- the fit recovers what was injected


@pytest.mark.parametrize("k, b_deg, wind", [(0.05, -3.0, (2.0, -3.0)), (0.0, 0.0, (0.0, 0.0)),
                                            (-0.08, 6.0, (-6.0, 4.0))])
def test_the_fit_recovers_the_injected_scale_heading_and_wind(tmp_path, k, b_deg, wind):
    f = flight(k=k, b_deg=b_deg, wind_en=wind)
    path = tmp_path / "f.BIN"
    write_dataflash(path, f)
    cal = calibrate(read_dataflash_flight(path))
    # the tolerance: 4 standard errors of the fit itself (noise 0.05 m/s over ~400 samples), and the rounding of
    # the logged yaw (0.01 deg) and of float32 rows
    assert abs(cal.airspeed_scale.value - k) <= 4 * cal.airspeed_scale.se + 1e-4, cal.airspeed_scale
    assert abs(cal.heading_bias_deg.value - b_deg) <= 4 * cal.heading_bias_deg.se + 0.01, cal.heading_bias_deg
    assert np.allclose(cal.wind_en_mps, wind, atol=4 * cal.wind_se_mps + 0.01), cal.wind_en_mps
    assert 0 < cal.airspeed_scale.se < 0.005 and 0 < cal.heading_bias_deg.se < 0.2
    # the log's own heading error (SIM yaw less XKF1 yaw on the legs), apart from the velocities' fit
    assert cal.logged_heading_bias_deg == pytest.approx(b_deg, abs=0.02)
    assert cal.as_dict()["logged_heading_bias_deg"] == pytest.approx(b_deg, abs=0.02)
    assert len(cal.windows) == len(ZIGZAG_DEG) and len(cal.legs) == len(ZIGZAG_DEG)
    # the wind-estimate error carried into each window: what the estimator's wind absorbed on that heading
    for w, h in zip(cal.windows, ZIGZAG_DEG):
        a = 22.0 * np.array([math.sin(math.radians(h)), math.cos(math.radians(h))])
        rot = np.radians(h + b_deg)
        absorbed = (1 + k) * 22.0 * np.array([math.sin(rot), math.cos(rot)]) - a
        assert np.allclose(w.wind_error_en_mps, absorbed, atol=0.05), (w, absorbed)
    # the sigma rule
    assert cal.airspeed_scale.sigma == pytest.approx(abs(cal.airspeed_scale.value) + 2 * cal.airspeed_scale.se)
    assert cal.airspeed_scale.sigma >= abs(k)


def test_the_fit_on_a_second_gps_as_on_the_simulators_truth(tmp_path):
    f = flight(k=0.04, b_deg=2.0)
    a, b = tmp_path / "sim.BIN", tmp_path / "gps.BIN"
    write_dataflash(a, f)
    write_dataflash(b, f, sim=False, gps2=True)
    log = read_dataflash_flight(b)
    assert log.reference.startswith("GPS 2")
    ca, cb = calibrate(read_dataflash_flight(a)), calibrate(log)
    assert cb.airspeed_scale.value == pytest.approx(ca.airspeed_scale.value, abs=1e-3)
    assert cb.heading_bias_deg.value == pytest.approx(ca.heading_bias_deg.value, abs=0.05)


def test_a_telemetry_log_gives_the_same_fit(tmp_path):
    f = flight(k=0.05, b_deg=-3.0)
    bin_path, tlog_path = tmp_path / "f.BIN", tmp_path / "f.tlog"
    write_dataflash(bin_path, f)
    write_tlog(tlog_path, f)
    t = read_tlog_flight(tlog_path)
    assert t.reference.startswith("SIM_STATE") and t.aided.any() and not t.aided.all()
    ct, cb = calibrate(t), calibrate(read_dataflash_flight(bin_path))
    # GLOBAL_POSITION_INT's velocity is in cm/s: the fits agree to that
    assert ct.airspeed_scale.value == pytest.approx(cb.airspeed_scale.value, abs=2e-3)
    assert ct.heading_bias_deg.value == pytest.approx(cb.heading_bias_deg.value, abs=0.1)
    assert np.allclose(ct.wind_en_mps, cb.wind_en_mps, atol=0.05)


def test_the_standard_error_is_honest_over_many_flights():
    """Over 400 flights with an error constant per leg the SE covers the error at its nominal rate."""
    from mavplan.jobs.calibrate import design

    rng = np.random.default_rng(7)
    z = []
    for _ in range(400):
        heads = np.radians(np.repeat(np.array(ZIGZAG_DEG), 40))
        a = 22.0 * np.stack([np.sin(heads), np.cos(heads)], axis=1)
        legs = np.repeat(np.arange(len(ZIGZAG_DEG)), 40)
        theta_true = np.array([1.0, -2.0, 1.05, 0.02])
        # noise with a constant part per leg (what the estimator's heading error does) and a white part
        per_leg = rng.normal(0.0, 0.1, (len(ZIGZAG_DEG), 2))[legs]
        ref = np.einsum("nij,j->ni", design(a), theta_true) + per_leg + rng.normal(0.0, 0.05, a.shape)
        theta, cov, _ = fit_air_data(ref, a, legs)
        z.append((theta[2] - theta_true[2]) / math.sqrt(cov[2, 2]))
    z_arr = np.abs(np.asarray(z))
    # 5 legs, 10 equations, 4 unknowns: t with 6 degrees of freedom, |t| > 2.447 in 5% (binomial SE 1.1%)
    assert 0.02 < np.mean(z_arr > 2.447) < 0.085


def test_a_random_walk_of_the_wind_is_seen_and_none_is_not(tmp_path):
    still = calibrate_flight(tmp_path / "still.BIN", flight(noise_mps=0.03))
    assert not still.wind_error_noise.determined
    walking = calibrate_flight(tmp_path / "walk.BIN", flight(noise_mps=0.03, wind_walk=0.05, leg_s=200.0))
    assert walking.wind_error_noise.determined
    assert walking.wind_error_noise.value == pytest.approx(0.05, rel=0.5)


def calibrate_flight(path, f):
    write_dataflash(path, f)
    return calibrate(read_dataflash_flight(path))


def test_helpers():
    assert wind_from_deg(0.0, -5.0) == pytest.approx(0.0)  # air going south: from the north
    assert wind_from_deg(-5.0, 0.0) == pytest.approx(90.0)  # going west: from the east
    assert sigma_rule(-0.03, 0.01) == pytest.approx(0.05)
    assert distinct_headings([10, 15, 100, 355, 200]) == [10, 100, 200]  # 355 is 15 deg from 10


def test_numpy_decoding_equals_dfreader(tmp_path):
    f = flight()
    path = tmp_path / "d.BIN"
    write_dataflash(path, f)
    log = read_dataflash_flight(path)
    reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
    rows = []
    while len(rows) < 50:
        m = reader.recv_match(type="XKF1")
        if m is None:
            break
        if m.C == 0:
            rows.append((m.TimeUS * 1e-6, m.VE, m.VN, m.Yaw))
    reader.close()
    got = np.asarray(rows)
    np.testing.assert_allclose(log.time_s[:50], got[:, 0])
    np.testing.assert_allclose(log.ekf_vel_en[:50], got[:, 1:3])
    np.testing.assert_allclose(log.ekf_yaw_deg[:50], got[:, 3] % 360.0)
    assert log.params["SIM_WIND_SPD"] == pytest.approx(3.6)


# ---------------------------------------------------------------------------- the command


def test_the_command_writes_the_navigation_block(tmp_path):
    f = flight(k=0.05, b_deg=-3.0)
    log, nav = tmp_path / "f.BIN", tmp_path / "nav.yaml"
    write_dataflash(log, f)
    code, d = _json(["calibrate", str(log), "-o", str(nav), "--json"])
    assert code == 0
    text = nav.read_text()
    block = yaml.safe_load(text)
    assert list(block) == ["navigation"] and set(block["navigation"]) <= SPEC_KEYS
    n = block["navigation"]
    assert {"wind_error_sigma_mps", "airspeed_scale_sigma", "heading_bias_sigma_deg"} <= set(n)
    assert n == d["navigation"]
    assert n["airspeed_scale_sigma"] >= d["airspeed_scale"]["sigma"] >= 0.05
    assert n["heading_bias_sigma_deg"] >= d["heading_bias_deg"]["sigma"] >= 3.0
    assert d["output"] == str(nav) and d["reference"].startswith("SIM2")
    # the block goes into a scenario's navigation as it is: the keys the loader knows load
    # (the keys this branch's loader knows yet: SPEC-18's new ones arrive with the model's branch)
    from mavplan.scenario.limits import LIMITS
    from mavplan.scenario.load import parse_scenario

    known = {row.key for row in LIMITS["navigation"]}
    scenario = yaml.safe_load((REPO / "missions" / "two_towns.yaml").read_text())
    scenario["navigation"].update({k: v for k, v in n.items() if k in known})
    parse_scenario(yaml.safe_dump(scenario), "two_towns+nav.yaml")
    # the text summary
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["calibrate", str(log), "-o", str(nav)]) == 0
    out = buf.getvalue()
    assert "airspeed scale k    +0.05" in out and "-> airspeed_scale_sigma" in out and "wrote" in out


def test_the_command_fits_the_autopilots_fix_belief_where_the_log_holds_it(tmp_path):
    f = flight(k=0.05, b_deg=-3.0)
    log, nav = tmp_path / "f.BIN", tmp_path / "nav.yaml"
    write_dataflash(log, f, belief_noise=0.8)
    fixes = read_dataflash_flight(log).fixes
    assert fixes is not None and fixes.missing == ""
    assert fixes.fix_time_s.size == int(f["aided"][::2].sum()) and np.all(fixes.fix_accuracy_m == 20.0)
    assert np.all(fixes.var_n_m2 < 1e8)  # the primary core's only
    code, d = _json(["calibrate", str(log), "-o", str(nav), "--json"])
    assert code == 0
    ap = d["autopilot_velocity_noise_mps_per_sqrt_s"]
    # the log is the belief itself, in float32; each stretch's replay after a gap starts from the growth over
    # the gap alone (the belief before it, small against that, left out): found within 5%
    assert ap["fitted"] and ap["estimate"] == pytest.approx(0.8, rel=0.05) and ap["rms_log_ratio"] < 0.05
    assert ap["stretches"] == len(ZIGZAG_DEG) and ap["samples"] > 100 and ap["se"] >= 0
    assert ap["median_sigma_ratio"] == pytest.approx(1.0, abs=0.02)
    block = yaml.safe_load(nav.read_text())["navigation"]
    assert block["autopilot_velocity_noise_mps_per_sqrt_s"] == pytest.approx(ap["estimate"], abs=1e-3)
    assert block["fixes"] == "gps_input" and block == d["navigation"]
    assert "# autopilot's fix gain: its belief replayed on 5 aided stretches" in nav.read_text()
    # the block loads into a scenario: the key needs gps_input, and has it
    from mavplan.scenario.load import parse_scenario

    scenario = yaml.safe_load((REPO / "missions" / "two_towns.yaml").read_text())
    scenario["navigation"].update(block)
    loaded = parse_scenario(yaml.safe_dump(scenario), "two_towns+nav.yaml").navigation
    assert loaded.fixes == "gps_input" and loaded.autopilot_velocity_noise_mps_per_sqrt_s == block["autopilot_velocity_noise_mps_per_sqrt_s"]
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["calibrate", str(log), "-o", str(nav)]) == 0
    assert f"autopilot fix gain  {ap['estimate']:.2f}" in buf.getvalue()
    assert "replayed/logged sigma median" in buf.getvalue()


def test_the_command_fits_the_belief_in_a_gap_where_the_log_shows_one(tmp_path):
    """The log's belief stops at 35 m in each gap: the key is that, each gap's end beside it; a belief that grows
    without limit gives the smallest of its gap ends, which is how far it grew in the shortest gap."""
    f = flight(k=0.05, b_deg=-3.0)
    log, nav = tmp_path / "f.BIN", tmp_path / "nav.yaml"
    write_dataflash(log, f, belief_noise=0.8, belief_hold_m=35.0)
    code, d = _json(["calibrate", str(log), "-o", str(nav), "--json"])
    assert code == 0
    hold = d["autopilot_gap_sigma_m"]
    gaps = len(ZIGZAG_DEG) - 1  # the last window ends the flight: no fix after it
    assert hold["fitted"] and hold["estimate"] == pytest.approx(35.0, abs=0.01) and len(hold["per_gap"]) == gaps
    assert all(g["end_sigma_m"] == pytest.approx(35.0, abs=0.01) and g["gap_s"] >= 85.0 for g in hold["per_gap"])
    block = yaml.safe_load(nav.read_text())["navigation"]
    assert block["autopilot_gap_sigma_m"] == pytest.approx(35.0, abs=0.1) and block == d["navigation"]
    assert "# autopilot's belief in a gap: 35.0 m, the smallest of 4 gap ends" in nav.read_text()
    from mavplan.scenario.load import parse_scenario

    scenario = yaml.safe_load((REPO / "missions" / "two_towns.yaml").read_text())
    scenario["navigation"].update(block)
    loaded = parse_scenario(yaml.safe_dump(scenario), "two_towns+nav.yaml").navigation
    assert loaded.autopilot_gap_sigma_m == block["autopilot_gap_sigma_m"]
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["calibrate", str(log), "-o", str(nav)]) == 0
    assert "belief in a gap     35.0 m, the smallest of 4 gap ends" in buf.getvalue()
    # unheld: each gap's end is the belief grown over the gap (85 s at 0.8 m/s/sqrt(s): ~380 m)
    write_dataflash(log, f, belief_noise=0.8)
    code, d = _json(["calibrate", str(log), "-o", str(nav), "--json"])
    ends = [g["end_sigma_m"] for g in d["autopilot_gap_sigma_m"]["per_gap"]]
    grown = math.sqrt(0.8 ** 2 * 85.0 ** 3 / 3.0)
    assert code == 0 and len(ends) == gaps and all(0.9 * grown < e < 1.3 * grown for e in ends)
    assert d["autopilot_gap_sigma_m"]["estimate"] == pytest.approx(min(ends), abs=0.01)


@pytest.mark.parametrize("case, note", [
    ("no_xkv1", "not fitted: the log holds no XKV1 rows of EKF3 core 0"),
    ("no_gpa", "not fitted: the log holds no GPA rows (HAcc, the fixes' accuracy) of GPS 1"),
    ("tlog", "not fitted: a telemetry log holds no autopilot position variances"),
])
def test_without_what_the_belief_needs_the_rest_is_fitted_and_a_note_says_so(tmp_path, case, note):
    f = flight(k=0.05, b_deg=-3.0)
    log, nav = tmp_path / ("f.tlog" if case == "tlog" else "f.BIN"), tmp_path / "nav.yaml"
    if case == "tlog":
        write_tlog(log, f)
    else:
        write_dataflash(log, f, belief_noise=None if case == "no_xkv1" else 4.0, gpa=case != "no_gpa")
    code, d = _json(["calibrate", str(log), "-o", str(nav), "--json"])
    assert code == 0 and "airspeed_scale_sigma" in d["navigation"]
    assert not d["autopilot_velocity_noise_mps_per_sqrt_s"]["fitted"]
    assert note.split(": ", 1)[1] in d["autopilot_velocity_noise_mps_per_sqrt_s"]["note"]
    text = nav.read_text()
    block = yaml.safe_load(text)["navigation"]
    assert "autopilot_velocity_noise_mps_per_sqrt_s" not in block and "fixes" not in block
    assert sum(1 for line in text.splitlines() if "autopilot_velocity_noise_mps_per_sqrt_s: not fitted" in line) == 1
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["calibrate", str(log), "-o", str(nav)]) == 0
    assert note in buf.getvalue()


@pytest.mark.parametrize("case, match", [
    ("no_truth", "no reference to measure the EKF against"),
    ("always_aided", "no window without position aiding"),
    ("short", "too short: the longest is"),
    ("no_airspeed", "no ARSP rows"),
    ("one_heading", "straight legs in 1 heading"),
    ("two_headings", "straight legs in 2 heading"),
    ("lost_wind", "not its airspeed"),
])
def test_a_log_without_what_the_fit_needs_says_what_is_missing(tmp_path, case, match, capsys):
    kwargs: dict = {}
    f = flight()
    if case == "always_aided":
        f["aided"][:] = True
    elif case == "short":
        f = flight(leg_s=40.0, aided_s=25.0)
    elif case == "one_heading":
        f = flight(headings=(40.0, 45.0, 50.0))
    elif case == "two_headings":
        f = flight(headings=(40.0, 130.0, 40.0))
    elif case == "lost_wind":  # the estimator's wind jumped to its velocity: no air velocity left (a reset)
        free = ~f["aided"]
        f["w_est"][free] = f["v_est"][free] - 0.1 * f["a"][free]
    write_dataflash(tmp_path / "x.BIN", f, sim=case != "no_truth", arsp=case != "no_airspeed", **kwargs)
    with pytest.raises(MissionFormatError, match=match):
        calibrate(read_dataflash_flight(tmp_path / "x.BIN"))
    assert main(["calibrate", str(tmp_path / "x.BIN"), "-o", str(tmp_path / "n.yaml")]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match.split(":")[0] in err and "Traceback" not in err
    assert not (tmp_path / "n.yaml").exists()


def test_bad_files_and_outputs(tmp_path, capsys):
    f = flight()
    log = tmp_path / "f.BIN"
    write_dataflash(log, f)
    nav = tmp_path / "n.yaml"
    # not a log, garbage, truncated
    text = tmp_path / "t.bin"
    text.write_text("hello\n")
    assert main(["calibrate", str(text), "-o", str(nav)]) == 3
    junk = tmp_path / "j.tlog"
    junk.write_bytes(os.urandom(4000))
    assert main(["calibrate", str(junk), "-o", str(nav)]) == 3
    cut = tmp_path / "cut.BIN"
    cut.write_bytes(log.read_bytes()[: len(log.read_bytes()) * 3 // 4 + 7])
    assert main(["calibrate", str(cut), "-o", str(nav)]) == 0  # the tail cut mid-row: what came before is fitted
    # unreadable: missing, a FIFO, a directory without logs
    assert main(["calibrate", str(tmp_path / "missing.BIN"), "-o", str(nav)]) == 5
    fifo = tmp_path / "p.tlog"
    os.mkfifo(fifo)
    assert main(["calibrate", str(fifo), "-o", str(nav)]) == 5
    with pytest.raises(FileError, match="not a regular file"):
        read_tlog_flight(fifo)
    # outputs: not YAML, the input itself, a folder that does not exist
    assert main(["calibrate", str(log), "-o", str(tmp_path / "n.txt")]) == 2
    same = tmp_path / "log.yaml"
    same.write_bytes(log.read_bytes())
    before = same.read_bytes()
    assert main(["calibrate", str(same), "-o", str(same)]) == 2
    assert same.read_bytes() == before
    assert main(["calibrate", str(log), "-o", str(tmp_path / "no" / "n.yaml")]) == 5
    err = capsys.readouterr().err
    assert "Traceback" not in err and all(line.startswith("mavplan: error: ") for line in err.splitlines())


def test_a_hostile_log_name_is_quoted(tmp_path, capsys):
    name = tmp_path / "x\nmavplan: error: forged.BIN"
    name.write_text("not a log")
    assert main(["calibrate", str(name), "-o", str(tmp_path / "n.yaml")]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "\\n" in err


def test_the_command_in_a_subprocess_has_no_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mavplan", "calibrate", str(tmp_path / "none.BIN"), "-o",
                        str(tmp_path / "n.yaml")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 5 and r.stderr.startswith("mavplan: error: ") and r.stdout == ""


def test_the_written_navigation_block_loads_into_a_scenario_with_every_key(tmp_path):
    """calibrate's navigation: block, every key of it, goes into two_towns and loads (the model knows the keys)."""
    from mavplan.scenario.load import parse_scenario

    f = flight(k=0.05, b_deg=-3.0)
    log, nav = tmp_path / "f.BIN", tmp_path / "nav.yaml"
    write_dataflash(log, f)
    assert main(["calibrate", str(log), "-o", str(nav)]) == 0
    block = yaml.safe_load(nav.read_text())["navigation"]
    assert {"wind_error_sigma_mps", "wind_error_noise_mps_per_sqrt_s", "airspeed_scale_sigma",
            "heading_bias_sigma_deg"} <= set(block)
    scenario = yaml.safe_load((REPO / "missions" / "two_towns.yaml").read_text())
    scenario["navigation"].update(block)
    loaded = parse_scenario(yaml.safe_dump(scenario), "two_towns+nav.yaml").navigation
    for key, value in block.items():
        assert getattr(loaded, key) == value
    assert loaded.has_airframe_errors
