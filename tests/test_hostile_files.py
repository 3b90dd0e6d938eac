"""Files and processes under hostile input: outputs all or nothing, special files
refused (never replaced, never read), untrusted text escaped and cut, and the CLI's
exits on Ctrl-C and on a closed stdout."""

from __future__ import annotations

import copy
import errno
import json
import os
import signal
import stat
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mavplan.cli import main
from mavplan.common.atomic import write_atomic, write_atomic_all
from mavplan.common.errors import FileError, ScenarioError
from mavplan.common.textfile import one_line, quote_untrusted
from mavplan.formats import geojson as geojson_format
from mavplan.formats import kml, read_mission
from mavplan.scenario.load import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "formats"
SCENARIO = ROOT / "missions" / "two_towns.yaml"
WAYPOINTS = DATA / "two_towns.waypoints"


def run_mavplan(*args, timeout=60, **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "mavplan", *args], env=env, cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, **kwargs)


# ----------------------------------------------------------- outputs


def test_plan_checks_every_output_before_planning_and_writes_none(tmp_path, capsys):
    old = tmp_path / "a.waypoints"
    old.write_text("old")
    started = time.monotonic()
    code = main(["plan", str(SCENARIO), "-o", str(old), "-o", str(tmp_path / "missing" / "b.plan")])
    assert code == 5
    assert time.monotonic() - started < 5.0  # refused before planning
    err = capsys.readouterr().err
    assert err == f"mavplan: error: {tmp_path / 'missing' / 'b.plan'}: cannot write: folder {tmp_path / 'missing'} does not exist\n"
    assert old.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.waypoints"]


def _spellings(tmp_path: Path, victim: Path) -> list[str]:
    """The same file under other names: ./relative, a symbolic link, a hard link."""
    (tmp_path / "link.yaml").symlink_to(victim)
    os.link(victim, tmp_path / "hard.yaml")
    return [os.path.relpath(victim), str(tmp_path / "sub" / ".." / victim.name), str(tmp_path / "link.yaml"),
            str(tmp_path / "hard.yaml")]


@pytest.mark.parametrize("role", ["cells", "template"])
def test_scenario_never_writes_over_its_inputs(tmp_path, capsys, monkeypatch, role):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    cells = tmp_path / "cells.yaml"  # an export under a .yaml name, so that only the input check refuses it
    cells.write_bytes((ROOT / "missions" / "cells" / "excerpt.csv").read_bytes())
    template = tmp_path / "t.yaml"
    template.write_bytes((ROOT / "missions" / "cells" / "template.yaml").read_bytes())
    victim = cells if role == "cells" else template
    before = {p: p.read_bytes() for p in (cells, template)}
    for out in [str(victim), *_spellings(tmp_path, victim)]:
        assert main(["scenario", str(cells), "--from", str(template), "-o", out]) == 2, out
        err = capsys.readouterr().err
        assert err.startswith("mavplan: error: -o ") and "refusing to write over an input" in err
        assert err.count("\n") == 1
        assert {p: p.read_bytes() for p in (cells, template)} == before


def test_plan_never_writes_over_its_scenario(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_bytes(SCENARIO.read_bytes())
    (tmp_path / "s.csv").symlink_to(scenario)
    os.link(scenario, tmp_path / "s.waypoints")
    before = scenario.read_bytes()
    for argv in (["--trajectory", str(tmp_path / "s.csv")], ["-o", str(tmp_path / "s.waypoints")],
                 ["-o", str(tmp_path / "ok.plan"), "--trajectory", str(tmp_path / "." / "s.csv")]):
        started = time.monotonic()
        assert main(["plan", str(scenario), *argv]) == 2, argv
        assert time.monotonic() - started < 5.0  # refused before planning
        err = capsys.readouterr().err
        assert "refusing to write over an input" in err and err.count("\n") == 1
        assert scenario.read_bytes() == before
    assert not (tmp_path / "ok.plan").exists()


def test_convert_and_pareto_never_write_over_their_inputs(tmp_path, capsys):
    mission = tmp_path / "m.waypoints"
    mission.write_bytes(WAYPOINTS.read_bytes())
    os.link(mission, tmp_path / "m.plan")
    scenario = tmp_path / "s.yaml"
    scenario.write_bytes(SCENARIO.read_bytes())
    (tmp_path / "s.json").symlink_to(scenario)
    before = mission.read_bytes(), scenario.read_bytes()
    assert main(["convert", str(mission), str(tmp_path / "m.plan")]) == 2
    assert main(["pareto", str(scenario), "-o", str(tmp_path / "s.json")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all("refusing to write over an input" in line for line in err)
    assert (mission.read_bytes(), scenario.read_bytes()) == before


@pytest.mark.parametrize("argv, words", [
    (["plan", str(SCENARIO), "--trajectory", "t.yaml"], "--trajectory 't.yaml': the trajectory is written as CSV"),
    (["scenario", str(ROOT / "missions" / "cells" / "excerpt.csv"), "--from",
      str(ROOT / "missions" / "cells" / "template.yaml"), "-o", "out.csv"], "-o 'out.csv': the scenario is YAML"),
])
def test_an_output_extension_must_match_what_is_written(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_write_atomic_all_is_all_or_nothing(tmp_path, monkeypatch):
    (tmp_path / "a.txt").write_text("old a")
    calls = []

    def fsync_fails_second(fd):
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", fsync_fails_second)
    with pytest.raises(FileError, match=r"b\.txt: cannot write: No space left on device"):
        write_atomic_all([(tmp_path / "a.txt", "new a"), (tmp_path / "b.txt", "new b")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]  # no b, no temp files
    assert (tmp_path / "a.txt").read_text() == "old a"
    monkeypatch.undo()
    with pytest.raises(FileError, match="given twice"):
        write_atomic_all([(tmp_path / "a.txt", "1"), (tmp_path / "." / "a.txt", "2")])
    write_atomic_all([(tmp_path / "a.txt", "new a"), (tmp_path / "b.txt", "new b")])
    assert [(tmp_path / n).read_text() for n in ("a.txt", "b.txt")] == ["new a", "new b"]


def test_a_rename_that_fails_rolls_back_the_renames_before(tmp_path, monkeypatch, capsys):
    """z.plan cannot be replaced (an immutable file, a folder root may write but the file system refuses):
    exit 5 and a.waypoints, its assumptions and z.plan are all as they were; nothing kept aside is left."""
    a, z = tmp_path / "a.waypoints", tmp_path / "z.plan"
    a.write_text("old a")
    z.write_text("old z")
    real_replace = os.replace

    def replace(src, dst):
        if os.fspath(dst) == str(z):
            raise PermissionError(errno.EPERM, "Operation not permitted")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    assert main(["plan", str(SCENARIO), "-o", str(a), "-o", str(z), "-q"]) == 5
    err = capsys.readouterr().err
    assert err.startswith(f"mavplan: error: {z}: cannot write: Operation not permitted") and err.count("\n") == 1
    assert (a.read_text(), z.read_text()) == ("old a", "old z")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.waypoints", "z.plan"]  # no sidecar, temp, or old copy
    # where hard links are refused, the old file is copied aside instead
    monkeypatch.setattr(os, "link", lambda *_: (_ for _ in ()).throw(PermissionError(errno.EPERM, "no links")))
    with pytest.raises(FileError, match="none of the outputs was replaced"):
        write_atomic_all([(a, "new a"), (tmp_path / "new.txt", "new"), (z, "new z")])
    assert (a.read_text(), z.read_text()) == ("old a", "old z")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.waypoints", "z.plan"]
    monkeypatch.undo()
    write_atomic_all([(a, "new a"), (tmp_path / "b.txt", "new b")])
    assert (a.read_text(), (tmp_path / "b.txt").read_text()) == ("new a", "new b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.waypoints", "b.txt", "z.plan"]


@pytest.mark.parametrize("kind", ["device", "fifo", "directory"])
def test_special_targets_are_refused_not_replaced(tmp_path, capsys, kind):
    out = tmp_path / "out.plan"
    if kind == "device":
        out.symlink_to(os.devnull)
    elif kind == "fifo":
        os.mkfifo(out)
    else:
        out.mkdir()
    mode_before = os.stat(out).st_mode
    assert main(["convert", str(WAYPOINTS), str(out)]) == 5
    err = capsys.readouterr().err
    assert "not a regular file" in err and err.count("\n") == 1
    assert os.stat(out).st_mode == mode_before
    if kind == "device":
        assert out.is_symlink() and stat.S_ISCHR(os.stat(os.devnull).st_mode)
    with pytest.raises(FileError, match="not a regular file"):
        write_atomic(out, "x")


def test_a_symlink_is_written_through(tmp_path):
    real = tmp_path / "real" / "m.plan"
    real.parent.mkdir()
    real.write_text("old")
    link = tmp_path / "m.plan"
    link.symlink_to(real)
    assert main(["convert", str(WAYPOINTS), str(link), "-q"]) == 0
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert json.loads(real.read_text())["fileType"] == "Plan"
    assert sorted(p.name for p in real.parent.iterdir()) == ["m.plan"]  # no temp left beside the target


# ------------------------------------------------------------ inputs


@pytest.mark.parametrize("role", ["scenario", "mission"])
def test_a_fifo_as_input_is_refused_without_blocking(tmp_path, role):
    fifo = tmp_path / ("s.yaml" if role == "scenario" else "m.waypoints")
    os.mkfifo(fifo)
    args = ["plan", str(fifo)] if role == "scenario" else ["convert", str(fifo), str(tmp_path / "o.plan")]
    done = run_mavplan(*args, timeout=30)  # the old reader blocked here for ever
    assert done.returncode == 5  # an unreadable file, scenario or mission
    assert done.stderr == f"mavplan: error: {fifo}: cannot read{' scenario' if role == 'scenario' else ''}: " \
                          "not a regular file (a FIFO)\n"


# ------------------------------------------------------ untrusted text


def test_quote_untrusted_escapes_and_cuts():
    assert quote_untrusted("ok") == "'ok'"
    assert quote_untrusted("a\nmavplan: error: forged") == "'a\\nmavplan: error: forged'"
    assert quote_untrusted("\x1b[31mred") == "'\\x1b[31mred'"
    assert quote_untrusted("x" * 3_000_000, 10) == "'xxxxxxxxxx'... (3000000 characters)"
    assert one_line("two\nlines\r") == "two\\nlines\\r"


BASE = {
    "name": "t",
    "origin": {"lat": 12.9716, "lon": 77.5946, "alt_m": 920},
    "start": {"east_m": 0, "north_m": 0},
    "goal": {"east_m": 24000, "north_m": 9000},
    "vehicle": {"speed_mps": 18, "min_turn_radius_m": 120},
    "towers": [{"id": "T1", "east_m": 6000, "north_m": 1500, "range_m": 3000}],
}


def test_scenario_errors_quote_keys_and_values_on_one_short_line():
    data = copy.deepcopy(BASE)
    data["vehicle"]["speed\nmavplan: error: forged"] = 1
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source="s.yaml")
    assert "\n" not in str(info.value) and "vehicle.'speed\\nmavplan: error: forged' is not a known key" in str(info.value)
    data = copy.deepcopy(BASE)
    data["vehicle"]["speed_mps"] = "9" * 3_000_000
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source="s.yaml")
    assert len(str(info.value)) < 200 and "(3000000 characters)" in str(info.value)
    data = copy.deepcopy(BASE)
    data["towers"].append({**data["towers"][0]})
    data["towers"][0]["id"] = data["towers"][1]["id"] = "T\n1"
    with pytest.raises(ScenarioError, match=r"towers\[1\]\.id 'T\\n1' repeats towers\[0\]\.id"):
        scenario_from_dict(data, source="s.yaml")


def test_mission_file_text_is_cut_in_errors(tmp_path, capsys):
    plan = tmp_path / "m.plan"
    plan.write_text(json.dumps({"fileType": "P\n" + "A" * 3_000_000, "version": 1}))
    assert main(["convert", str(plan), str(tmp_path / "o.waypoints")]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and len(err) < 300 and "'P\\nAAAA" in err


def test_every_error_line_is_one_line(tmp_path, capsys):
    missing = tmp_path / "no\nmavplan: error: forged.waypoints"
    assert main(["convert", str(missing), str(tmp_path / "o.plan")]) == 5
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mavplan: error: ") and "no\\nmavplan: error: forged" in err


def test_maps_hold_control_characters_from_the_scenario():
    data = copy.deepcopy(BASE)
    data["name"] = "two\x0btowns\x00"
    data["towers"][0]["id"] = "T\x01\x1b[31m\ud800<&>"
    scenario = scenario_from_dict(data, source="s.yaml")
    items = read_mission(WAYPOINTS)
    text = kml.dumps(items, scenario=scenario)
    root = ET.fromstring(text.encode("utf-8"))  # the file parses: no raw control character in it
    names = [el.text for el in root.iter(f"{{{kml.KML_NS}}}name")]
    assert "two\\x0btowns\\x00" in names and any(n.startswith("T\\x01\\x1b[31m\\ud800<&>") for n in names)
    doc = json.loads(geojson_format.dumps(items, scenario=scenario))
    assert any(f["properties"].get("id") == "T\x01\x1b[31m\ud800<&>" for f in doc["features"])


# --------------------------------------------------------- processes


FORGED = "\nmavplan: error: forged"


def test_names_ids_and_paths_cannot_forge_a_line_of_plan_s_summary(tmp_path, capsys):
    """A scenario name, a tower id and an output path holding a newline are quoted on stdout and stderr."""
    text = (ROOT / "tests" / "data" / "batch" / "no_cover.yaml").read_text()  # infeasible: the bottleneck is named
    text = text.replace("name: no-cover", f"name: {json.dumps('n' + FORGED)}").replace("id: TA", f"id: {json.dumps('TA' + FORGED)}")
    scenario = tmp_path / "s.yaml"
    scenario.write_text(text)
    out = tmp_path / f"m{FORGED}.waypoints"
    csv_out = tmp_path / f"t{FORGED}.csv"
    assert main(["plan", str(scenario), "-o", str(out), "--trajectory", str(csv_out), "--allow-infeasible"]) == 4
    captured = capsys.readouterr()
    assert out.exists() and csv_out.exists()
    for stream in (captured.out, captured.err):
        assert not any(line.startswith("mavplan: error: forged") for line in stream.splitlines()), stream
    assert captured.err.count("\n") == 1
    lines = captured.out.splitlines()
    assert lines[0].startswith(repr("n" + FORGED) + ": INFEASIBLE path")
    assert any(line.startswith("  bottleneck          " + repr("TA" + FORGED) + " -> 'goal'") for line in lines), lines
    wrote = [line for line in lines if line.startswith("  wrote")]
    assert wrote and all("\\n" in line for line in wrote)
    assert repr("TA" + FORGED) in captured.err


def _console_script() -> list[str]:
    """What the installed `mavplan` script runs: pyproject's [project.scripts] entry, called as pip's wrapper does."""
    import tomllib

    entry = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["mavplan"]
    module, func = entry.split(":")
    return [sys.executable, "-c", f"import sys; from {module} import {func}; sys.exit({func}())"]


@pytest.mark.parametrize("entry", ["console_script", "python_m"])
def test_ctrl_c_in_the_first_moments_exits_130_without_a_traceback(entry):
    """SIGINT at moments from 0 to 1 s after start (the interpreter starting, numpy and numba importing,
    the parser, planning): exit 130 and ``mavplan: interrupted`` alone, never a traceback."""
    command = _console_script() if entry == "console_script" else [sys.executable, "-m", "mavplan"]
    delays_s = (0.0, 0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 1.0) if entry == "python_m" else (0.0, 0.3, 0.6, 0.9)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for delay_s in delays_s:
        proc = subprocess.Popen([*command, "plan", str(SCENARIO), "-q"], env=env, cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        time.sleep(delay_s)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        assert "Traceback" not in err and out == "", (delay_s, err)
        if proc.returncode == -signal.SIGINT:
            # only before the interpreter has installed any handler (its first milliseconds): killed
            # outright, as a shell reports 130, and nothing printed
            assert err == "" and delay_s < 0.25, (delay_s, err)
            continue
        assert (proc.returncode, err) == (130, "mavplan: interrupted\n"), (delay_s, proc.returncode, err)


def test_a_closed_stdout_exits_141_quietly(tmp_path):
    """`mavplan ... | head -1` where head is gone before mavplan writes: no traceback, no
    internal error, exit 141 (128 + SIGPIPE); the same command with a reader exits 0."""
    args = ["convert", str(WAYPOINTS), str(tmp_path / "o.plan"), "--json"]
    assert json.loads(run_mavplan(*args).stdout)["items"] == len(read_mission(WAYPOINTS))
    read_fd, write_fd = os.pipe()
    os.close(read_fd)
    try:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        proc = subprocess.run([sys.executable, "-m", "mavplan", *args], env=env, cwd=ROOT, stdout=write_fd,
                              stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(write_fd)
    assert (proc.returncode, proc.stderr) == (141, "")


def _children(pid: int) -> set[int]:
    """Live processes whose parent is `pid` (from /proc)."""
    kids = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            kids.add(int(entry))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGKILL, signal.SIGINT], ids=["SIGTERM", "SIGKILL", "Ctrl-C"])
def test_verify_workers_die_with_their_parent(how):
    """SIGTERM to verify, SIGKILL to verify, Ctrl-C to its whole process group (as a terminal
    sends it): within seconds no worker process is left."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "mavplan", "verify", str(WAYPOINTS), "--scenario", str(SCENARIO), "--runs", "200000",
         "--workers", "2", "--yes", "-q"],
        env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # a background runner may ignore it
    try:
        deadline = time.monotonic() + 90
        workers: set[int] = set()
        while time.monotonic() < deadline and proc.poll() is None:
            # the pool's workers run `multiprocessing.spawn` (the resource tracker is another child)
            workers = {p for p in _children(proc.pid)
                       if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()}
            if len(workers) == 2:
                break
            time.sleep(0.2)
        assert len(workers) == 2, "the pool did not start"
        time.sleep(1.0)  # the workers are flying their chunks now
        if how == signal.SIGINT:
            os.killpg(proc.pid, how)
        else:
            proc.send_signal(how)
        err = proc.communicate(timeout=30)[1]
        if how == signal.SIGTERM:
            assert (proc.returncode, err) == (143, "mavplan: terminated\n")
        if how == signal.SIGINT:
            assert (proc.returncode, err) == (130, "mavplan: interrupted\n")
        gone_by = time.monotonic() + 5.0
        while time.monotonic() < gone_by and any(_alive(p) for p in workers):
            time.sleep(0.1)
        assert not any(_alive(p) for p in workers), "worker processes outlived mavplan verify"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


@pytest.mark.parametrize("command", ["upload", "convert", "verify"])
def test_a_latitude_beyond_90_is_refused_before_anything_is_sent(tmp_path, capsys, command):
    import socket

    lines = WAYPOINTS.read_text().splitlines()
    row = next(i for i, line in enumerate(lines) if i >= 2 and line.split("\t")[3] == "16")  # the first waypoint
    cols = lines[row].split("\t")
    cols[8] = "95.0000000"  # its latitude (its frame is global)
    lines[row] = "\t".join(cols)
    bad = tmp_path / "bad.waypoints"
    bad.write_text("\n".join(lines) + "\n")
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(0.5)
    try:
        args = {
            "upload": ["upload", str(bad), "--connect", f"udpout:127.0.0.1:{vehicle.getsockname()[1]}",
                       "--timeout-s", "2"],
            "convert": ["convert", str(bad), str(tmp_path / "o.plan")],
            "verify": ["verify", str(bad), "--scenario", str(SCENARIO), "--runs", "10"],
        }[command]
        assert main(args) == 3
        with pytest.raises(socket.timeout):
            vehicle.recv(4096)  # not one byte reached the vehicle
    finally:
        vehicle.close()
    assert capsys.readouterr().err == (f"mavplan: error: {bad}:{row + 1}: latitude 95.0000000 is beyond +-90 deg "
                                       "(frame 3 is global: x is latitude)\n")
    assert not (tmp_path / "o.plan").exists()


LOST_INTERRUPT = r'''
import ctypes, signal, sys, time
from mavplan import cli

def body():
    try:
        previous = cli._catch_lost_interrupts() if sys.argv[1] == "hook" else None

        @ctypes.CFUNCTYPE(None)
        def callback():  # as llvmlite's object-cache callback, when Ctrl-C lands in it
            raise KeyboardInterrupt

        callback()  # CPython cannot raise out of it: "unraisable"
        time.sleep(2.0)
        print("ran on")
    except KeyboardInterrupt:
        print("interrupted")

signal.signal(signal.SIGINT, signal.default_int_handler)
body()
'''


@pytest.mark.parametrize("hook", ["hook", "none"])
def test_ctrl_c_dropped_by_a_callback_is_sent_again(hook):
    """A KeyboardInterrupt raised in a ctypes callback (where numba's LLVM cache calls Python) is
    printed with a traceback and lost by CPython; the CLI's hook sends it again, quietly."""
    r = subprocess.run([sys.executable, "-c", LOST_INTERRUPT, hook], capture_output=True, text=True, timeout=60,
                       cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    if hook == "hook":
        assert r.stdout == "interrupted\n" and "Traceback" not in r.stderr, r.stderr
    else:  # what happens without it: the reason for the hook
        assert r.stdout == "ran on\n" and "KeyboardInterrupt" in r.stderr


_BATCH = ["batch", str(ROOT / "missions" / "two_towns.yaml"), "--runs", "10000000", "-q"]


def _terminate_batch(tmp_path: Path, delay_s: float, prelude: str = "") -> tuple[int, str, float]:
    """Start `mavplan batch` (10 million Monte Carlo runs: it is still running), SIGTERM it `delay_s` after the
    console script's `main` is called (a marker file written just before: before it the interpreter itself
    may still be starting, which no program can answer, and on a loaded machine that takes longer than
    0.05 s); (exit code, stderr, seconds from the signal to the exit)."""
    marker = tmp_path / "main-called"
    code = (f"{prelude}\nimport sys\nfrom mavplan._console import main\n"
            f"open({str(marker)!r}, 'w').close()\n"
            f"sys.exit(main({[*_BATCH, '--out', str(tmp_path / 'out')]!r}))")
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60.0
        while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        assert marker.exists(), "the console script never started"
        time.sleep(delay_s)
        proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        err = proc.communicate(timeout=60)[1]
        return proc.returncode, err, time.monotonic() - sent
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.mark.parametrize("delay_s", [0.05, 0.6, 1.5, 3.0, 5.0])
def test_batch_ends_on_sigterm_at_any_moment(tmp_path, delay_s):
    """SIGTERM while the console script imports, plans, or runs its workers: 143 and one line, promptly."""
    code, err, took_s = _terminate_batch(tmp_path, delay_s)
    assert (code, err) == (143, "mavplan: terminated\n"), (delay_s, code, err)
    assert took_s < 15.0


def test_sigterm_ends_the_process_even_when_the_way_out_hangs(tmp_path):
    """A signal raised between a lock's acquire and its ``with`` leaves the lock held (CPython), and the
    pool's shutdown then waits for ever: simulated by a shutdown that never returns.  The process still
    ends, within the CLI's grace period, with 143 and the one line."""
    from mavplan.cli import TERMINATE_GRACE_S

    hang = ("import threading\nfrom mavplan.jobs import cluster\n"
            "cluster.ProcessPoolBackend._drop_pool = lambda self, kill=False: threading.Event().wait()")
    code, err, took_s = _terminate_batch(tmp_path, 4.0, prelude=hang)
    assert (code, err) == (143, "mavplan: terminated\n"), (code, err)
    assert TERMINATE_GRACE_S - 1.0 < took_s < TERMINATE_GRACE_S + 10.0
