"""mavplan.formats.dataflash: the EKF3 position variances of an ArduPilot DataFlash log, through pymavlink's DFReader.

The logs here are written by the test in the DataFlash format (FMT records, then
XKV1 rows laid out as ArduPilot logs them); ArduPlane SITL's own logs are read in
tests/test_arduplane_denied.py.
"""

from __future__ import annotations

import os
import struct

import numpy as np
import pytest

from mavplan.common.errors import FileError, MissionFormatError
from mavplan.formats.dataflash import dataflash_path, read_ekf_variances

XKV1_TYPE = 200


def _fmt(msg_type: int, length: int, name: str, fmt: str, cols: str) -> bytes:
    return b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", msg_type, length, name.encode(), fmt.encode(), cols.encode())


def _log(path, rows, with_xkv1_format=True) -> None:
    data = _fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    if with_xkv1_format:
        cols = "TimeUS,C," + ",".join(f"V{i:02d}" for i in range(12))
        data += _fmt(XKV1_TYPE, 3 + 8 + 1 + 48, "XKV1", "QB" + "f" * 12, cols)
    for t_us, core, var_n, var_e in rows:
        values = [0.0] * 7 + [var_n, var_e] + [0.0] * 3
        data += b"\xa3\x95" + bytes([XKV1_TYPE]) + struct.pack("<QB12f", t_us, core, *values)
    path.write_bytes(data)


def test_primary_core_position_variances(tmp_path):
    path = tmp_path / "00000003.BIN"
    rows = [(1_000_000 * i, core, float(i * i) + core, 2.0 * i + core) for i in range(1, 8) for core in (0, 1)]
    _log(path, rows)
    v = read_ekf_variances(path)
    np.testing.assert_allclose(v.time_s, np.arange(1, 8))
    np.testing.assert_allclose(v.var_n_m2, np.arange(1, 8) ** 2)
    np.testing.assert_allclose(v.var_e_m2, 2.0 * np.arange(1, 8))
    np.testing.assert_allclose(v.sigma_m, np.sqrt(np.maximum(np.arange(1, 8) ** 2, 2.0 * np.arange(1, 8))))


XKF4_TYPE = 201


def test_a_lane_switch_follows_the_new_primary_core(tmp_path):
    """XKF4's PI names the primary core: after a lane switch (PI 0 -> 1 at 7.5 s) the variances are core 1's, as
    the autopilot's own position then is."""
    path = tmp_path / "switch.bin"
    rows = [(1_000_000 * i, core, 10.0 * core + i, 10.0 * core + i) for i in range(1, 8) for core in (0, 1)]
    _log(path, rows)
    data = path.read_bytes() + _fmt(XKF4_TYPE, 3 + 8 + 1 + 1, "XKF4", "QBB", "TimeUS,C,PI")
    data += b"\xa3\x95" + bytes([XKF4_TYPE]) + struct.pack("<QBB", 7_500_000, 0, 1)
    later = [(1_000_000 * i, core, 10.0 * core + i, 10.0 * core + i) for i in range(8, 10) for core in (0, 1)]
    for t_us, core, var_n, var_e in later:
        values = [0.0] * 7 + [var_n, var_e] + [0.0] * 3
        data += b"\xa3\x95" + bytes([XKV1_TYPE]) + struct.pack("<QB12f", t_us, core, *values)
    path.write_bytes(data)
    v = read_ekf_variances(path)
    np.testing.assert_allclose(v.time_s, np.arange(1, 10))
    np.testing.assert_allclose(v.var_n_m2, list(range(1, 8)) + [18.0, 19.0])  # core 0 up to 7 s, core 1 after


def test_against_the_flight(tmp_path):
    path = tmp_path / "a.bin"
    _log(path, [(1_000_000 * i, 0, 100.0, 25.0) for i in range(0, 20)])  # sigma 10 m throughout
    v = read_ekf_variances(path)
    t = np.arange(5.0, 15.0, 0.5)
    err = np.where(t < 10.0, 5.0, 40.0)  # over 3 sigma (30 m) in the second half
    d = v.against(5.0, t, err, np.full(t.shape, 8.0))
    assert d["rows"] == 10 and d["sigma_max_m"] == pytest.approx(10.0) and d["sigma_p50_m"] == pytest.approx(10.0)
    assert d["share_error_over_3_sigma"] == pytest.approx(0.5) and d["max_error_ratio"] == pytest.approx(4.0)
    assert d["share_sigma_over_plan_sigma"] == 1.0


def test_a_logs_folder(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    for n in (1, 2, 3):
        _log(logs / f"{n:08d}.BIN", [(1_000_000, 0, float(n), float(n))])
    (logs / "LASTLOG.TXT").write_text("2\r\n")
    assert dataflash_path(logs) == str(logs / "00000002.BIN")
    assert read_ekf_variances(logs).var_n_m2.tolist() == [2.0]
    (logs / "LASTLOG.TXT").unlink()
    newest = logs / "00000001.BIN"
    os.utime(newest, (2e9, 2e9))
    assert dataflash_path(logs) == str(newest)


def test_what_is_not_a_log(tmp_path):
    text = tmp_path / "x.bin"
    text.write_text("QGC WPL 110\n")
    with pytest.raises(MissionFormatError, match="not a DataFlash log"):
        read_ekf_variances(text)
    no_ekf = tmp_path / "y.bin"
    _log(no_ekf, [], with_xkv1_format=False)
    with pytest.raises(MissionFormatError, match="no XKV1 rows"):
        read_ekf_variances(no_ekf)
    with pytest.raises(FileError, match="cannot read"):
        read_ekf_variances(tmp_path / "missing.bin")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileError, match=r"no DataFlash log \(.BIN\)"):
        read_ekf_variances(empty)
    fifo = tmp_path / "fifo.bin"
    os.mkfifo(fifo)
    with pytest.raises(FileError, match="not a regular file"):
        read_ekf_variances(fifo)


def test_a_truncated_tail_keeps_what_came_before(tmp_path):
    path = tmp_path / "t.bin"
    _log(path, [(1_000_000 * i, 0, 1.0, 1.0) for i in range(1, 6)])
    path.write_bytes(path.read_bytes()[:-20])  # the last row cut in the middle
    v = read_ekf_variances(path)
    assert v.time_s.tolist() == [1.0, 2.0, 3.0, 4.0]
