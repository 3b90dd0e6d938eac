"""Telemetry logs (``.tlog``): a flight's navigation as a ground station recorded it, read with pymavlink's mavutil.

A ``.tlog`` is what MAVProxy, Mission Planner and QGroundControl record:
every MAVLink message received, each behind an 8-byte big-endian time
stamp (microseconds since 1970).  `read_tlog_flight` reads the vehicle's
(the system that sends GLOBAL_POSITION_INT first):

- the estimate: ``GLOBAL_POSITION_INT`` vx/vy (its ground velocity, cm/s)
  and hdg; ``WIND`` (ArduPilot's wind estimate: the direction it blows
  from, and its speed);
- the reference: ``SIM_STATE`` vn/ve and yaw (a simulator's truth), else
  the simulator's ``SIMSTATE`` positions differentiated, else a second GPS
  (``GPS2_RAW`` with a 3D fix: vel along cog);
- aiding: ``GPS_RAW_INT`` fix_type >= 3 (a MAVLink GPS reports what its
  GPS_INPUT said), held from its last message;
- the airspeed: ``VFR_HUD`` airspeed.

Times are the log's own stamps (one clock for every message).  The file
is untrusted: a regular file of at most `MAX_LOG_BYTES` (`FileError`,
exit 5, otherwise); one that is not a telemetry log, or lacks a message
the fit needs, is a `MissionFormatError` (exit 3) that says what.
"""

from __future__ import annotations

import math
import os
import struct

import numpy as np
from pymavlink import mavutil

from ..common.errors import FileError, MissionFormatError
from ..common.textfile import quote_untrusted
from .flight_log import MAX_ROWS, FlightLog, check_log_file, hold_previous, interp_inside

MAVLINK_MAGIC = (0xFE, 0xFD)  # MAVLink 1, MAVLink 2
MAX_MESSAGES = 50_000_000  # messages read from one log at most
GPS_3D_FIX = 3
MIN_STAMP_US = 946_684_800_000_000  # 2000-01-01: a tlog's first stamp is a wall clock time
EARTH_RADIUS_M = 6_378_137.0
MAX_GAP_S = 2.0  # a message silent for longer than this: no value in between
_TYPES = ("GLOBAL_POSITION_INT", "WIND", "SIM_STATE", "SIMSTATE", "GPS_RAW_INT", "GPS2_RAW", "VFR_HUD")


def read_tlog_flight(path: str | os.PathLike) -> FlightLog:
    """A flight's estimate, reference, aiding and airspeed from a telemetry log (the module docstring)."""
    p = check_log_file(path, "telemetry log")
    q = quote_untrusted(p)
    try:
        with open(p, "rb") as fh:
            head = fh.read(9)
    except OSError as exc:
        raise FileError(f"{q}: cannot read the telemetry log: {exc.strerror}") from None
    if len(head) < 9 or struct.unpack(">Q", head[:8])[0] < MIN_STAMP_US or head[8] not in MAVLINK_MAGIC:
        raise MissionFormatError(f"{q}: not a telemetry log (a .tlog is MAVLink messages, each behind an "
                                 "8-byte time stamp)")
    rows = _read(p, q)
    gpi = rows["GLOBAL_POSITION_INT"]
    if gpi.shape[0] < 2:
        raise MissionFormatError(f"{q}: the log holds no GLOBAL_POSITION_INT messages (the autopilot's "
                                 "estimated position and velocity)")
    t = gpi[:, 0]
    ekf_vel = np.stack([gpi[:, 2], gpi[:, 1]], axis=1) / 100.0  # vy (east), vx (north) [cm/s]
    yaw = gpi[:, 3]
    if rows["WIND"].shape[0] < 2:
        raise MissionFormatError(f"{q}: the log holds no WIND messages (the autopilot's wind estimate)")
    w = rows["WIND"]
    from_rad = np.radians(w[:, 1])
    wind = np.stack([np.interp(t, w[:, 0], -w[:, 2] * np.sin(from_rad)),
                     np.interp(t, w[:, 0], -w[:, 2] * np.cos(from_rad))], axis=1)
    gps = rows["GPS_RAW_INT"]
    if gps.shape[0] == 0:
        raise MissionFormatError(f"{q}: the log holds no GPS_RAW_INT messages (the autopilot's GPS, its position "
                                 "aiding): without them no window without aiding can be told apart")
    aided = hold_previous(t, gps[:, 0], gps[:, 1] >= GPS_3D_FIX, False).astype(bool)
    ref_yaw = np.full(t.shape, np.nan)
    if rows["SIM_STATE"].shape[0] >= 2:
        s = rows["SIM_STATE"]
        ref = np.stack([_at(t, s[:, 0], s[:, 2]), _at(t, s[:, 0], s[:, 1])], axis=1)
        ref_yaw = _at(t, s[:, 0], np.degrees(np.unwrap(s[:, 3]))) % 360.0
        reference = "SIM_STATE (the simulator's truth)"
    elif rows["SIMSTATE"].shape[0] >= 3:
        s = rows["SIMSTATE"]
        lat0 = math.radians(float(s[0, 1]))
        north = np.radians(s[:, 1] - s[0, 1]) * EARTH_RADIUS_M
        east = np.radians(s[:, 2] - s[0, 2]) * EARTH_RADIUS_M * math.cos(lat0)
        ref = np.stack([_at(t, s[:, 0], np.gradient(east, s[:, 0])),
                        _at(t, s[:, 0], np.gradient(north, s[:, 0]))], axis=1)
        ref_yaw = _at(t, s[:, 0], np.degrees(np.unwrap(s[:, 3]))) % 360.0
        reference = "SIMSTATE (the simulator's truth, its positions differentiated)"
    else:
        g2 = rows["GPS2_RAW"]
        g2 = g2[g2[:, 1] >= GPS_3D_FIX]
        if g2.shape[0] < 2:
            raise MissionFormatError(f"{q}: the log holds no reference to measure the autopilot against: no "
                                     "SIM_STATE or SIMSTATE (a simulator's truth) and no GPS2_RAW with a 3D fix")
        cog = np.radians(g2[:, 3])
        ref = np.stack([_at(t, g2[:, 0], g2[:, 2] * np.sin(cog)),
                        _at(t, g2[:, 0], g2[:, 2] * np.cos(cog))], axis=1)
        reference = "GPS2_RAW (a GPS the autopilot did not use)"
    hud = rows["VFR_HUD"]
    if hud.shape[0] < 2:
        raise MissionFormatError(f"{q}: the log holds no VFR_HUD messages (the airspeed): the calibration fits "
                                 "airspeed dead reckoning")
    airspeed = _at(t, hud[:, 0], hud[:, 1])
    return FlightLog(p, t, ekf_vel, wind, ref, aided, airspeed, yaw, ref_yaw, reference,
                     "GPS_RAW_INT fix_type >= 3 (a 3D fix)", {})


def _read(p: str, q: str) -> dict[str, np.ndarray]:
    """Per message type, (N, width) rows of [time s, fields...] of the vehicle, sorted by time."""
    try:
        # the plain log reader, not mavlink_connection's memory-mapped one: that one parses the whole file in its
        # constructor, and when the file is junk it raises there and leaves the file open
        mavutil.set_dialect("ardupilotmega")
        conn = mavutil.mavlogfile(p, robust_parsing=True)
    except Exception as exc:  # the file is untrusted: whatever its parser raises
        raise MissionFormatError(f"{q}: not a readable telemetry log ({type(exc).__name__})") from None
    rows: dict[str, list[tuple[float, ...]]] = {name: [] for name in _TYPES}
    vehicle = None
    try:
        for _ in range(MAX_MESSAGES):
            m = conn.recv_match(type=list(_TYPES))
            if m is None:
                break
            name = m.get_type()
            if vehicle is None and name == "GLOBAL_POSITION_INT":
                vehicle = m.get_srcSystem()
            if vehicle is not None and m.get_srcSystem() != vehicle:
                continue
            kept = rows[name]
            if len(kept) < MAX_ROWS:
                kept.append((float(getattr(m, "_timestamp", math.nan)), *_fields(name, m)))
    except Exception as exc:  # a damaged tail: keep what came before it
        if not any(rows.values()):
            raise MissionFormatError(f"{q}: the telemetry log cannot be read ({type(exc).__name__})") from None
    finally:
        conn.close()
    out = {}
    for name, r in rows.items():
        arr = np.asarray(r, dtype=float).reshape(len(r), -1) if r else np.zeros((0, 1))
        if arr.shape[0]:
            arr = arr[np.isfinite(arr[:, 0])]
            arr = arr[np.argsort(arr[:, 0], kind="stable")]
            keep = np.r_[True, np.diff(arr[:, 0]) > 0] if arr.shape[0] else np.zeros(0, dtype=bool)
            arr = arr[keep]  # one row per stamp (np.interp wants increasing times)
        out[name] = arr
    return out


def _at(t: np.ndarray, tv: np.ndarray, v: np.ndarray) -> np.ndarray:
    """`v` at `t`, NaN where the message was silent for more than MAX_GAP_S."""
    return interp_inside(t, tv, v, MAX_GAP_S)


def _fields(name: str, m) -> tuple[float, ...]:
    if name == "GLOBAL_POSITION_INT":
        hdg = float(m.hdg)
        return float(m.vx), float(m.vy), (hdg / 100.0 if hdg != 65535 else math.nan)
    if name == "WIND":
        return float(m.direction), float(m.speed)
    if name == "SIM_STATE":
        return float(m.vn), float(m.ve), float(m.yaw)
    if name == "SIMSTATE":
        return float(m.lat) * 1e-7, float(m.lng) * 1e-7, float(m.yaw)
    if name in ("GPS_RAW_INT", "GPS2_RAW"):
        return float(m.fix_type), float(m.vel) / 100.0, float(m.cog) / 100.0
    if name == "VFR_HUD":
        return (float(m.airspeed),)
    raise AssertionError(name)
