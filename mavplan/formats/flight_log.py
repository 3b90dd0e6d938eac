"""A flight's navigation series as a log holds it: the autopilot's estimate beside a reference, one row per estimate.

`FlightLog` is what `mavplan calibrate` fits, whatever file it came from
(`mavplan.formats.dataflash.read_dataflash_flight` for an ArduPilot
DataFlash log, `mavplan.formats.tlog.read_tlog_flight` for a telemetry
log).  Every array has one row per estimator output, in the project's
east/north frame [m/s]:

- ``ekf_vel_en``: the autopilot's estimated ground velocity;
- ``ekf_wind_en``: its estimated wind, the velocity of the air mass (where
  the air goes, not where it comes from);
- ``ref_vel_en``: the reference ground velocity at the same instant (the
  simulator's truth, or a GPS the estimator did not use), interpolated;
- ``aided``: True where the estimator had position aiding (its GPS
  reported a 3D fix);
- ``airspeed_mps``: the measured (indicated/equivalent) airspeed;
- ``ekf_yaw_deg``, ``ref_yaw_deg``: the estimator's and the reference's
  compass heading (``ref_yaw_deg`` NaN where the reference has none).

Beside them, `PositionFixes` (``FlightLog.fixes``, None where the log
cannot hold it, e.g. a telemetry log): the estimator's own position
variance and the position fixes it got with their stated accuracy, what
`mavplan.jobs.autopilot_belief` fits the autopilot's fix gain to.

`check_log_file` is the untrusted-file gate both readers share: a regular
file of at most `MAX_LOG_BYTES`, or a `FileError` (exit 5) naming it.
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass, field

import numpy as np

from ..common.errors import FileError
from ..common.textfile import quote_untrusted

MAX_LOG_BYTES = 4 << 30
MAX_ROWS = 2_000_000  # rows of one message type kept from a log


@dataclass(frozen=True, eq=False)
class FlightLog:
    """One flight's navigation series (see the module docstring for each array)."""

    path: str
    time_s: np.ndarray  # (N,) increasing [s]
    ekf_vel_en: np.ndarray  # (N, 2) [m/s]
    ekf_wind_en: np.ndarray  # (N, 2) [m/s], where the air goes
    ref_vel_en: np.ndarray  # (N, 2) [m/s]
    aided: np.ndarray  # (N,) bool
    airspeed_mps: np.ndarray  # (N,)
    ekf_yaw_deg: np.ndarray  # (N,) compass
    ref_yaw_deg: np.ndarray  # (N,) compass, NaN without one
    reference: str  # what the reference is, in words ("SIM2 (the simulator's truth)")
    aiding: str  # what "aided" was read from
    params: dict[str, float] = field(default_factory=dict)  # the vehicle's parameters, as logged
    fixes: PositionFixes | None = None  # the estimator's position variance and its fixes; None: not in this log

    def __post_init__(self) -> None:
        n = self.time_s.shape[0]
        for name, shape in (("ekf_vel_en", (n, 2)), ("ekf_wind_en", (n, 2)), ("ref_vel_en", (n, 2)),
                            ("aided", (n,)), ("airspeed_mps", (n,)), ("ekf_yaw_deg", (n,)), ("ref_yaw_deg", (n,))):
            if getattr(self, name).shape != shape:
                raise ValueError(f"FlightLog.{name} has shape {getattr(self, name).shape}, expected {shape}")


@dataclass(frozen=True, eq=False)
class PositionFixes:
    """The estimator's own horizontal position variance over a flight and the position fixes it was given.

    Either part may be empty (the log lacks it); `missing` then says what, in words, else it is ""."""

    var_time_s: np.ndarray  # (N,) increasing [s], the clock of FlightLog.time_s
    var_n_m2: np.ndarray  # (N,) north position variance [m^2]
    var_e_m2: np.ndarray  # (N,) east position variance [m^2]
    fix_time_s: np.ndarray  # (M,) increasing [s]: each fix the estimator's position source reported
    fix_accuracy_m: np.ndarray  # (M,) its stated 1-sigma horizontal accuracy [m] (> 0), NaN: not logged
    missing: str = ""

    def __post_init__(self) -> None:
        n, m = self.var_time_s.shape[0], self.fix_time_s.shape[0]
        for name, shape in (("var_n_m2", (n,)), ("var_e_m2", (n,)), ("fix_accuracy_m", (m,))):
            if getattr(self, name).shape != shape:
                raise ValueError(f"PositionFixes.{name} has shape {getattr(self, name).shape}, expected {shape}")


def check_log_file(path: str | os.PathLike, what: str) -> str:
    """`path` as a string when it is a regular file of at most MAX_LOG_BYTES; else FileError (exit 5)."""
    p = os.fspath(path)
    q = quote_untrusted(p)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise FileError(f"{q}: cannot read the {what}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise FileError(f"{q}: cannot read the {what}: not a regular file")
    if st.st_size > MAX_LOG_BYTES:
        raise FileError(f"{q}: {st.st_size} bytes, more than the {MAX_LOG_BYTES} a {what} may have here")
    if not os.access(p, os.R_OK):
        raise FileError(f"{q}: cannot read the {what}: permission denied")
    return p


def hold_previous(t_rows: np.ndarray, t_values: np.ndarray, values: np.ndarray, before) -> np.ndarray:
    """The last of `values` (at increasing `t_values`) at or before each of `t_rows`; `before` ahead of the first."""
    values = np.asarray(values)
    i = np.searchsorted(t_values, t_rows, side="right") - 1
    out = np.full(np.shape(t_rows), before, dtype=values.dtype)
    ok = i >= 0
    out[ok] = values[i[ok]]
    return out


def interp_inside(t: np.ndarray, tv: np.ndarray, v: np.ndarray, max_gap_s: float = math.inf) -> np.ndarray:
    """`v` (at increasing `tv`) interpolated at `t`; NaN outside `tv`'s span and between rows more than
    `max_gap_s` apart (the source was silent there)."""
    out = np.interp(t, tv, v)
    out[(t < tv[0]) | (t > tv[-1])] = np.nan
    if math.isfinite(max_gap_s) and tv.size >= 2:
        i = np.clip(np.searchsorted(tv, t), 1, tv.size - 1)
        out[(tv[i] - tv[i - 1]) > max_gap_s] = np.nan
    return out
