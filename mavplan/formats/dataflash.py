"""ArduPilot DataFlash logs (``.bin``), read with pymavlink's DFReader: EKF3's variances, and a flight's navigation.

An ArduPilot autopilot logs its EKF3 state variances in ``XKV1`` (states
0-11) and ``XKV2`` (12-23), one row per EKF core ``C`` about once a
second; the horizontal position is states 7 (north) and 8 (east), in m^2.
`read_ekf_variances` keeps the primary core's position variances (``EK3_PRIMARY``,
default 0, and after a lane switch the core ``XKF4``'s ``PI`` names)
against the log's time since boot (``TimeUS``, the clock of the vehicle's
``time_boot_ms``).  A path that is a directory is a SITL or SD-card
``logs/`` folder: the log ``LASTLOG.TXT`` names, else the newest ``.BIN``.

`read_dataflash_flight` reads what `mavplan calibrate` fits
(`mavplan.formats.flight_log.FlightLog`), one row per ``XKF1`` of the
primary core (``EK3_PRIMARY``, default 0):

- the estimate: ``XKF1`` VN/VE (ground velocity), Yaw; ``XKF2`` VWN/VWE
  (the wind, where the air goes);
- the reference: ``SIM2`` VN/VE and ``SIM`` Yaw (the simulator's truth,
  in a SITL log), else a second GPS (``GPS`` rows of an instance other
  than ``GPS_PRIMARY``, with a 3D fix: Spd along GCrs), which the EKF did
  not use;
- aiding: the primary GPS's ``Status`` >= 3 (a 3D fix) at the row, held
  from its last ``GPS`` row;
- the airspeed: ``ARSP`` Airspeed of sensor 0;
- ``PARM`` rows: the parameters (the simulator's ``SIM_*`` among them);
- `PositionFixes`: the primary core's ``XKV1`` position variances (as
  `read_ekf_variances`) and the primary GPS's fixes with their accuracy:
  its ``GPS`` rows with ``Status`` >= 3 and the ``GPA`` row of the same
  instance and ``TimeUS`` (ArduPilot writes the two together), ``HAcc``
  [m].  A MAVLink GPS (``GPS1_TYPE`` 14) logs one such pair per GPS_INPUT,
  ``HAcc`` its ``horiz_accuracy``.  What the log lacks of these is said in
  ``PositionFixes.missing``, not raised: they are optional for the fit.

The file is untrusted: it must be a regular file of at most
`MAX_LOG_BYTES`; what does not parse as DataFlash, or lacks what is asked
for, is a `MissionFormatError` (exit 3) that says what is missing.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import stat
from dataclasses import dataclass

import numpy as np
from pymavlink import DFReader

from ..common.errors import FileError, MissionFormatError
from ..common.textfile import quote_untrusted
from .flight_log import (
    MAX_LOG_BYTES,
    MAX_ROWS,
    FlightLog,
    PositionFixes,
    check_log_file,
    hold_previous,
    interp_inside,
)

__all__ = ["MAX_LOG_BYTES", "EkfVariances", "dataflash_path", "read_dataflash_flight", "read_ekf_variances"]
POS_N_VAR, POS_E_VAR = "V07", "V08"
PRIMARY_CORE = 0
MAX_CORES = 16  # an XKF4 PI beyond this is not a core index


@dataclass(frozen=True, eq=False)
class EkfVariances:
    """The primary EKF3 core's horizontal position variances over a flight."""

    path: str
    time_s: np.ndarray  # (N,) since boot
    var_n_m2: np.ndarray  # (N,)
    var_e_m2: np.ndarray  # (N,)

    @property
    def sigma_m(self) -> np.ndarray:
        """sqrt of the larger of the two variances: the EKF's own 1-sigma, comparable to the plan's."""
        return np.sqrt(np.maximum(self.var_n_m2, self.var_e_m2))

    def against(self, start_s: float, time_s: np.ndarray, error_m: np.ndarray, plan_sigma_m: np.ndarray) -> dict:
        """The autopilot's sigma beside the true error and the plan's sigma at ``time_s`` (since boot)."""
        inside = (self.time_s >= time_s.min()) & (self.time_s <= time_s.max()) if time_s.size else \
            np.zeros(self.time_s.shape, dtype=bool)
        if self.time_s.size < 2 or time_s.size == 0 or not inside.any():
            return {"log": self.path, "rows": 0}
        sig = np.interp(time_s, self.time_s, self.sigma_m)
        ratio = error_m / np.maximum(sig, 1e-9)
        i = int(np.argmax(self.sigma_m[inside]))
        return {"log": self.path, "rows": int(inside.sum()),
                "sigma_max_m": round(float(self.sigma_m[inside].max()), 3),
                "sigma_max_time_s": round(float(self.time_s[inside][i] - start_s), 1),
                "sigma_p50_m": round(float(np.median(self.sigma_m[inside])), 3),
                "share_error_over_3_sigma": round(float(np.mean(ratio > 3.0)), 4),
                "max_error_ratio": round(float(ratio.max()), 3),
                "share_sigma_over_plan_sigma": round(float(np.mean(sig > plan_sigma_m)), 4)}


def dataflash_path(path: str | os.PathLike) -> str:
    """The log file `path` names: itself, or in a ``logs/`` folder the one LASTLOG.TXT names, else the newest."""
    p = os.fspath(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise FileError(f"{quote_untrusted(p)}: cannot read the DataFlash log: {exc.strerror}") from None
    if not stat.S_ISDIR(st.st_mode):
        return p
    last = os.path.join(p, "LASTLOG.TXT")
    try:
        with open(last, encoding="ascii", errors="replace") as fh:
            number = fh.read(32).strip()
        if number.isdigit():
            for name in (f"{int(number):08d}.BIN", f"{int(number)}.BIN"):
                if os.path.isfile(os.path.join(p, name)):
                    return os.path.join(p, name)
    except OSError:
        pass
    logs = sorted((e for e in os.scandir(p) if e.name.upper().endswith(".BIN") and e.is_file()),
                  key=lambda e: e.stat().st_mtime)
    if not logs:
        raise FileError(f"{quote_untrusted(p)}: no DataFlash log (.BIN) in this folder")
    return logs[-1].path


def read_ekf_variances(path: str | os.PathLike) -> EkfVariances:
    """The primary EKF3 core's position variances from a DataFlash log (the module docstring): the core
    ``EK3_PRIMARY`` names (default 0) until an ``XKF4`` row's ``PI`` says another is primary (a lane switch),
    then that one's, as the autopilot's own position follows it."""
    p, q, log = _open(path)
    t, vn, ve = [], [], []
    primary = PRIMARY_CORE
    try:
        while len(t) < MAX_ROWS:
            with contextlib.redirect_stdout(io.StringIO()):  # DFReader prints what it cannot parse on stdout
                m = log.recv_match(type=["XKV1", "XKF4", "PARM"])
            if m is None:
                break
            kind = m.get_type()
            if kind == "PARM":
                if getattr(m, "Name", "") == "EK3_PRIMARY" and math.isfinite(float(getattr(m, "Value", math.nan))):
                    primary = int(m.Value)
                continue
            if kind == "XKF4":
                index = getattr(m, "PI", None)
                if index is not None and 0 <= int(index) < MAX_CORES:
                    primary = int(index)
                continue
            if int(getattr(m, "C", 0)) != primary:
                continue
            row = (float(m.TimeUS) * 1e-6, float(getattr(m, POS_N_VAR)), float(getattr(m, POS_E_VAR)))
            if all(math.isfinite(x) for x in row):
                t.append(row[0])
                vn.append(row[1])
                ve.append(row[2])
    except Exception as exc:  # a truncated or damaged tail: keep what was read before it
        if not t:
            raise MissionFormatError(f"{q}: the DataFlash log cannot be read ({type(exc).__name__})") from None
    finally:
        _close(log)
    if not t:
        raise MissionFormatError(f"{q}: the log holds no XKV1 rows (EKF3 variances): log the EKF with "
                                 "LOG_BITMASK (ArduPlane SITL's plane.parm logs everything)")
    order = np.argsort(np.asarray(t), kind="stable")
    return EkfVariances(p, np.asarray(t)[order], np.asarray(vn)[order], np.asarray(ve)[order])


# the message types and columns read_dataflash_flight keeps, per type
_FLIGHT_COLUMNS = {
    "XKF1": ("C", "VN", "VE", "Yaw"),
    "XKF2": ("C", "VWN", "VWE"),
    "SIM": ("Yaw",),
    "SIM2": ("VN", "VE"),
    "GPS": ("I", "Status", "Spd", "GCrs"),
    "ARSP": ("I", "Airspeed"),
    "XKV1": ("C", POS_N_VAR, POS_E_VAR),
    "GPA": ("I", "HAcc"),
}
GPS_3D_FIX = 3


def read_dataflash_flight(path: str | os.PathLike) -> FlightLog:
    """A flight's estimate, reference, aiding and airspeed from a DataFlash log (the module docstring)."""
    p, q, log = _open(path)
    try:
        a = {name: _decode(log, name, cols) for name, cols in _FLIGHT_COLUMNS.items()}
        params = _params(log)
    finally:
        _close(log)
    core = int(params.get("EK3_PRIMARY", PRIMARY_CORE))
    xkf1 = a["XKF1"][a["XKF1"][:, 1] == core]
    xkf2 = a["XKF2"][a["XKF2"][:, 1] == core]
    if xkf1.shape[0] < 2:
        raise MissionFormatError(f"{q}: the log holds no XKF1 rows of EKF3 core {core} (its position and "
                                 "velocity): log the EKF with LOG_BITMASK, with EKF3 running (AHRS_EKF_TYPE 3)")
    if xkf2.shape[0] < 2:
        raise MissionFormatError(f"{q}: the log holds no XKF2 rows of EKF3 core {core} (its wind estimate)")
    t = xkf1[:, 0]
    ekf_vel = np.stack([xkf1[:, 3], xkf1[:, 2]], axis=1)  # VE, VN
    wind = np.stack([np.interp(t, xkf2[:, 0], xkf2[:, 3]), np.interp(t, xkf2[:, 0], xkf2[:, 2])], axis=1)
    gps = a["GPS"]
    primary_gps = int(params.get("GPS_PRIMARY", 0))
    own = gps[gps[:, 1] == primary_gps]
    if own.shape[0] == 0:
        raise MissionFormatError(f"{q}: the log holds no GPS rows of GPS {primary_gps + 1} (the EKF's position "
                                 "source): without them no window without position aiding can be told apart")
    aided = hold_previous(t, own[:, 0], own[:, 2] >= GPS_3D_FIX, False).astype(bool)
    aiding = f"GPS {primary_gps + 1} Status >= 3 (a 3D fix)"
    ref_yaw = np.full(t.shape, np.nan)
    if a["SIM2"].shape[0] >= 2:
        s2 = a["SIM2"]
        ref = np.stack([interp_inside(t, s2[:, 0], s2[:, 2]), interp_inside(t, s2[:, 0], s2[:, 1])], axis=1)
        if a["SIM"].shape[0] >= 2:
            sim = a["SIM"]
            ref_yaw = interp_inside(t, sim[:, 0], np.degrees(np.unwrap(np.radians(sim[:, 1])))) % 360.0
        reference = "SIM2 (the simulator's truth)"
    else:
        other = gps[(gps[:, 1] != primary_gps) & (gps[:, 2] >= GPS_3D_FIX)]
        if other.shape[0] < 2:
            raise MissionFormatError(f"{q}: the log holds no reference to measure the EKF against: no SIM2 rows "
                                     "(a simulator's truth) and no second GPS with a 3D fix")
        course = np.radians(other[:, 4])
        ve, vn = other[:, 3] * np.sin(course), other[:, 3] * np.cos(course)
        ref = np.stack([interp_inside(t, other[:, 0], ve, max_gap_s=1.0),
                        interp_inside(t, other[:, 0], vn, max_gap_s=1.0)], axis=1)
        reference = f"GPS {int(other[0, 1]) + 1} (a GPS the EKF did not use)"
    arsp = a["ARSP"][a["ARSP"][:, 1] == 0]
    if arsp.shape[0] < 2:
        raise MissionFormatError(f"{q}: the log holds no ARSP rows (airspeed): the calibration fits airspeed "
                                 "dead reckoning, which needs an airspeed sensor")
    airspeed = interp_inside(t, arsp[:, 0], arsp[:, 2], max_gap_s=1.0)
    fixes = _position_fixes(a["XKV1"][a["XKV1"][:, 1] == core], own, a["GPA"], primary_gps, core)
    return FlightLog(p, t, ekf_vel, wind, ref, aided, airspeed, xkf1[:, 4] % 360.0, ref_yaw, reference, aiding,
                     params, fixes)


SAME_ROW_S = 1e-3  # a GPA row belongs to the GPS row of its instance logged within this of it (the same TimeUS)


def _position_fixes(xkv1: np.ndarray, own_gps: np.ndarray, gpa: np.ndarray, instance: int, core: int
                    ) -> PositionFixes:
    """The primary core's XKV1 variances and the primary GPS's 3D fixes with their GPA HAcc (NaN where the log
    has no HAcc > 0 for the fix: a fix the estimator got, of an accuracy the log does not say)."""
    fixes = own_gps[own_gps[:, 2] >= GPS_3D_FIX, 0]
    acc_rows = gpa[gpa[:, 1] == instance]
    accuracy = np.full(fixes.shape, np.nan)
    if acc_rows.shape[0] and fixes.size:
        i = np.clip(np.searchsorted(acc_rows[:, 0], fixes), 1, acc_rows.shape[0]) - 1
        j = np.minimum(i + 1, acc_rows.shape[0] - 1)
        near = np.where(np.abs(acc_rows[j, 0] - fixes) < np.abs(acc_rows[i, 0] - fixes), j, i)
        same = np.abs(acc_rows[near, 0] - fixes) <= SAME_ROW_S
        accuracy[same] = acc_rows[near[same], 2]
    accuracy[~(accuracy > 0.0)] = np.nan
    missing = []
    if xkv1.shape[0] == 0:
        missing.append(f"no XKV1 rows of EKF3 core {core} (its position variances)")
    if fixes.size == 0:
        missing.append(f"no 3D fix of GPS {instance + 1}")
    elif not np.isfinite(accuracy).any():
        missing.append(f"no GPA rows (HAcc, the fixes' accuracy) of GPS {instance + 1}")
    return PositionFixes(xkv1[:, 0], xkv1[:, 2], xkv1[:, 3], fixes, accuracy, "; ".join(missing))


def _records(log, name: str) -> tuple[np.ndarray, object] | None:
    """The raw records of message type `name` as a numpy structured array (DFReader's index), or None."""
    tid = log.name_to_id.get(name)
    if tid is None:
        return None
    fmt = log.formats[tid]
    try:
        dtype = np.dtype([(col, _NUMPY_OF_STRUCT[DFReader.FORMAT_TO_STRUCT[c][0]])
                          for col, c in zip(fmt.columns, fmt.msg_fmts)])
    except (KeyError, TypeError, ValueError):
        raise MissionFormatError(f"{quote_untrusted(log.filename if hasattr(log, 'filename') else '')}: "
                                 f"the log's FMT of {name} cannot be read") from None
    if dtype.itemsize != fmt.len - 3:
        return None
    offsets = np.asarray(log.offsets[tid][: min(int(log.counts[tid]), MAX_ROWS)], dtype=np.int64)
    offsets = offsets[offsets + fmt.len <= log.data_len]
    data = np.frombuffer(log.data_map, dtype=np.uint8)
    body = data[offsets[:, None] + 3 + np.arange(dtype.itemsize)]
    return np.ascontiguousarray(body).view(dtype).reshape(-1), fmt


def _decode(log, name: str, columns: tuple[str, ...]) -> np.ndarray:
    """(N, 1 + len(columns)) floats of message type `name`: time since boot [s], then `columns` scaled as
    DFReader scales them; rows with a NaN dropped, sorted by time.  (0, ...) when the log has none."""
    width = 1 + len(columns)
    got = _records(log, name)
    if got is None:
        return np.zeros((0, width))
    rec, fmt = got
    if "TimeUS" not in rec.dtype.names or any(c not in rec.dtype.names for c in columns):
        return np.zeros((0, width))
    cols = [rec["TimeUS"].astype(float) * 1e-6]
    for c in columns:
        mult = fmt.msg_mults[fmt.colhash[c]]  # type: ignore[attr-defined]
        cols.append(rec[c].astype(float) * (mult if mult is not None else 1.0))
    arr = np.stack(cols, axis=1)
    arr = arr[np.all(np.isfinite(arr), axis=1)]
    return arr[np.argsort(arr[:, 0], kind="stable")]


def _params(log) -> dict[str, float]:
    """The PARM rows' names and values (the last of each name)."""
    got = _records(log, "PARM")
    if got is None:
        return {}
    rec, _ = got
    if "Name" not in rec.dtype.names or "Value" not in rec.dtype.names:
        return {}
    out: dict[str, float] = {}
    for name, value in zip(rec["Name"][:MAX_PARAMS], rec["Value"][:MAX_PARAMS]):
        if math.isfinite(float(value)):
            out[name.split(b"\0")[0].decode("ascii", "replace")] = float(value)
    return out


_NUMPY_OF_STRUCT = {"b": "i1", "B": "u1", "e": "<f2", "h": "<i2", "H": "<u2", "i": "<i4", "I": "<u4", "f": "<f4",
                    "d": "<f8", "q": "<i8", "Q": "<u8", "4s": "S4", "16s": "S16", "64s": "S64"}
MAX_PARAMS = 5000


def _open(path: str | os.PathLike):
    """(path, its quoted name, a DFReader on it), or FileError / MissionFormatError saying why not."""
    p = check_log_file(dataflash_path(path), "DataFlash log")
    q = quote_untrusted(p)
    try:
        with open(p, "rb") as fh:
            head = fh.read(3)
    except OSError as exc:
        raise FileError(f"{q}: cannot read the DataFlash log: {exc.strerror}") from None
    if head[:2] != b"\xa3\x95":
        raise MissionFormatError(f"{q}: not a DataFlash log (a binary ArduPilot log starts with bytes A3 95)")
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # DFReader prints what it cannot parse on stdout
            log = DFReader.DFReader_binary(p, zero_time_base=False)
    except Exception as exc:  # DFReader raises what its parser meets; the file is untrusted
        raise MissionFormatError(f"{q}: not a readable DataFlash log ({type(exc).__name__})") from None
    return p, q, log


def _close(log) -> None:
    close = getattr(log, "close", None)
    if close is not None:
        close()
