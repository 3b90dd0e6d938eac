"""ArduPlane SITL, the real autopilot, in a private network namespace: start it, run a driver beside it.

The SITL binary (``../shared/ardupilot-sitl/arduplane`` next to the repository)
opens UDP and TCP ports on every interface, so it only ever runs inside a
private network namespace, where nothing outside this machine can reach it.
The test code that talks MAVLink to it has to live in that namespace too, so
a test does not talk to the vehicle itself.  It names a *driver*, a plain
function ``driver(sitl, **args) -> dict`` in some file, and `run_driver`
runs this module (``python -m testkit.arduplane``) inside ``unshare -n``
(root; the loopback interface brought up with ``ip link set lo up``) or
``unshare -rn`` (an unprivileged user namespace).  There the module starts ArduPlane in a temporary directory,
calls the driver with a `Sitl` (its ``connect`` string is what
`mavplan.link.transport.MavlinkTransport` wants), stops ArduPlane and prints
the driver's result as one JSON line on stdout, which `run_driver` returns to
the test::

    from testkit import arduplane
    pytestmark = [pytest.mark.arduplane, pytest.mark.skipif(arduplane.skip_reason() is not None,
                                                            reason=arduplane.skip_reason() or "")]

    def _driver(sitl, n):            # runs in the namespace, next to ArduPlane
        ...                          # MissionClient(MavlinkTransport(sitl.connect)) ...
        return {"items": n}

    def test_x():
        assert arduplane.run_driver(__file__, "_driver", {"n": 3})["items"] == 3

A script can use the same entry point from the command line:
``python -m testkit.arduplane FILE FUNCTION '{"n": 3}'`` run inside a namespace.
The driver runs with the checkout (`REPO`) as its working folder and first on
its PYTHONPATH, so it imports the mavplan the caller imported from there.

Timing: ArduPlane runs ``SPEEDUP`` times faster than real time; its own
timeouts run in simulated time, ours in wall time.  10 holds on a loaded
2-core machine (the simulation falls behind the wall clock there at 20 and
more when other jobs run).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path


def _checkout() -> Path:
    """The mavplan checkout the flights are about (its missions/, the shared folder beside it): the folder this
    package sits in (an editable install, or run from the checkout), else the current folder (an installed
    copy, run from the checkout as the README's commands are)."""
    here = Path(__file__).resolve().parents[1]
    return here if (here / "missions").is_dir() else Path.cwd()


REPO = _checkout()
# ../shared next to the checkout; a worktree one folder deeper finds it one level up
SITL_DIR = next((d for d in (REPO.parent / "shared" / "ardupilot-sitl", REPO.parents[1] / "shared" / "ardupilot-sitl")
                 if d.is_dir()), REPO.parent / "shared" / "ardupilot-sitl")
BINARY = SITL_DIR / "arduplane"
DEFAULTS = SITL_DIR / "plane.parm"
SPEEDUP = 10
PORT = 14550  # inside the namespace nothing else uses it
# two_towns' start, heading 60 deg (the README's example)
HOME = (12.9716, 77.5946, 920.0, 60.0)
STOP_TIMEOUT_S = 10.0
GPS_DENIED_PARM = REPO / "missions" / "arduplane-gps-denied.parm"


class HarnessError(RuntimeError):
    """The driver or ArduPlane failed; the message carries the tail of their output."""


@lru_cache(maxsize=1)
def namespace_prefix() -> tuple[tuple[str, ...] | None, str]:
    """(argv prefix that runs a command in a fresh network namespace, "") or (None, why not)."""
    if shutil.which("unshare") is None:
        return None, "no unshare(1) on this machine"
    if shutil.which("ip") is None:
        return None, "no ip(8) to bring up loopback in a network namespace"
    tried = []
    candidates = [("unshare", "-n")] if os.geteuid() == 0 else []
    candidates.append(("unshare", "-rn"))
    for prefix in candidates:
        try:
            r = subprocess.run([*prefix, "ip", "link", "set", "lo", "up"], check=False, capture_output=True,
                               text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired) as exc:
            tried.append(f"{' '.join(prefix)}: {exc}")
            continue
        if r.returncode == 0:
            return prefix, ""
        tried.append(f"{' '.join(prefix)}: {(r.stderr or r.stdout).strip() or f'exit {r.returncode}'}")
    return None, "cannot create a private network namespace (" + "; ".join(tried) + ")"


def skip_reason() -> str | None:
    """Why ArduPlane SITL tests cannot run here, or None when they can."""
    if not BINARY.is_file():
        return f"ArduPlane SITL binary not found at ../shared/ardupilot-sitl/{BINARY.name}"
    if not os.access(BINARY, os.X_OK):
        return "ArduPlane SITL binary is not executable"
    if not DEFAULTS.is_file():
        return "plane.parm missing next to the ArduPlane SITL binary"
    prefix, why = namespace_prefix()
    if prefix is None:
        return why
    return None


def run_driver(file: str | Path, function: str, args: dict | None = None, timeout_s: float = 300.0,
               home: tuple[float, float, float, float] = HOME, speedup: int = SPEEDUP,
               defaults: tuple[str, ...] = ()) -> dict:
    """Run ``function(sitl, **args)`` from ``file`` next to a fresh ArduPlane in a private namespace
    (``defaults``: parameter files loaded after plane.parm).

    Returns the driver's dict (JSON round trip).  Raises `HarnessError` when the
    namespace cannot be made, the driver raises, or nothing comes back within
    ``timeout_s`` wall seconds.
    """
    prefix, why = namespace_prefix()
    if prefix is None:
        raise HarnessError(why)
    payload = json.dumps({"args": args or {}, "home": list(home), "speedup": speedup,
                          "defaults": [str(Path(d).resolve()) for d in defaults]})
    # bring loopback up, then become the driver; "$0" "$@" keep the arguments intact
    argv = [*prefix, "sh", "-c", 'ip link set lo up && exec "$0" "$@"',
            sys.executable, "-m", "testkit.arduplane", str(Path(file).resolve()), function, payload]
    # its own process group: the driver, its ArduPlane and what it starts end together (`_kill`)
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            text=True, env=checkout_env(), cwd=REPO, start_new_session=True)
    _running.add(proc)
    try:
        stdout, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _kill(proc)
        stdout, stderr = proc.communicate()
        raise HarnessError(f"driver {function} gave no answer within {timeout_s:.0f} s; stderr: "
                           f"{_tail(stderr)}") from None
    finally:
        _kill(proc)
        _running.discard(proc)
    lines = [ln for ln in stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise HarnessError(f"driver {function} failed (exit {proc.returncode}): {_tail(stderr)}")
    return json.loads(lines[-1])


def checkout_env() -> dict[str, str]:
    """The environment with the checkout first on PYTHONPATH: a child process (a driver, ``python -m mavplan``)
    imports mavplan and this package from it."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))


_running: set[subprocess.Popen] = set()


def _kill(proc: subprocess.Popen) -> None:
    """End the driver's process group (the driver and its ArduPlane), if anything of it is left."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


# -- flights beside the rest of the suite -----------------------------------------------------------
#
# A flight takes minutes of wall time and a third of a core (ArduPlane at SPEEDUP 10 and its driver), so
# the suite flies them while the other tests run: at the end of collection, conftest.py starts each flight
# a selected test's fixtures name in a module's BACKGROUND ({fixture name: flight functions}), and moves
# the ArduPlane tests last; the fixture then takes the flight's result with `flown`.  A flight no
# fixture started beforehand flies when asked for.

BACKGROUND_WORKERS = 2  # ArduPlanes flying at once beside the suite
_pool: ThreadPoolExecutor | None = None
_started: dict[Callable[[], dict], Future] = {}
_session_dirs: list[Path] = []


def in_background(flight: Callable[[], dict]) -> None:
    """Start `flight()` (a function of no arguments that flies and returns its driver's dict) now."""
    global _pool
    if flight in _started:
        return
    if _pool is None:
        _pool = ThreadPoolExecutor(BACKGROUND_WORKERS, thread_name_prefix="arduplane")
    _started[flight] = _pool.submit(flight)


def flown(flight: Callable[[], dict]) -> dict:
    """`flight()`'s result: the one flying in the background since collection, else flown now."""
    future = _started.get(flight)
    return future.result() if future is not None else flight()


def session_dir(name: str) -> Path:
    """A fresh directory for one flight's files, removed at the end of the session (`shutdown`)."""
    path = Path(tempfile.mkdtemp(prefix=f"mavplan-{name}-"))
    _session_dirs.append(path)
    return path


def shutdown() -> None:
    """End the session's flights (interrupted ones too) and remove their directories."""
    if _pool is not None:
        _pool.shutdown(wait=False, cancel_futures=True)
    for proc in list(_running):
        _kill(proc)
    for path in _session_dirs:
        shutil.rmtree(path, ignore_errors=True)


def _tail(text, n: int = 2000) -> str:
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    return (text or "")[-n:]


@dataclass
class Sitl:
    """A running ArduPlane (inside the namespace).  ``connect`` is for pymavlink/MavlinkTransport."""

    process: subprocess.Popen
    workdir: Path
    connect: str
    speedup: int
    home: tuple[float, float, float, float]

    def alive(self) -> bool:
        return self.process.poll() is None

    def log_tail(self, n: int = 2000) -> str:
        try:
            return (self.workdir / "arduplane.out").read_text(errors="replace")[-n:]
        except OSError:
            return ""


def start_sitl(workdir: Path, home: tuple[float, float, float, float] = HOME, speedup: int = SPEEDUP,
               port: int = PORT, defaults: tuple[str, ...] = ()) -> Sitl:
    """Start ArduPlane in ``workdir`` (wiped eeprom), sending MAVLink to 127.0.0.1:``port``;
    ``defaults``: parameter files loaded after plane.parm (e.g. missions/arduplane-gps-denied.parm).

    Call this only inside a private network namespace (see `run_driver`).
    """
    lat, lon, alt, hdg = home
    files = ",".join([str(DEFAULTS), *(str(Path(d).resolve()) for d in defaults)])
    argv = [str(BINARY), "-w", "--model", "plane", "--speedup", str(int(speedup)), "--defaults", files,
            "-I0", "--home", f"{lat:.7f},{lon:.7f},{alt:g},{hdg:g}",
            "--serial0", f"udpclient:127.0.0.1:{port}", "--serial1", "none", "--serial2", "none"]
    with open(workdir / "arduplane.out", "wb") as out:  # the child keeps its own descriptor
        proc = subprocess.Popen(argv, cwd=workdir, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    return Sitl(proc, workdir, f"udpin:127.0.0.1:{port}", int(speedup), tuple(home))


def upload_after_boot(connect: str, items) -> None:
    """Upload `items` to the ArduPlane at `connect` (in a driver), as soon as it takes them: right after
    boot it answers MAV_MISSION_NO_SPACE for a while."""
    from mavplan.common.errors import MissionRejectedError
    from mavplan.link.client import LinkOptions, MissionClient
    from mavplan.link.transport import MavlinkTransport

    with MavlinkTransport(connect) as tr:
        client = MissionClient(tr, LinkOptions(heartbeat_timeout_s=30.0))
        client.wait_heartbeat()
        for attempt in range(10):
            try:
                client.upload(items)
                return
            except MissionRejectedError:
                if attempt == 9:
                    raise
                time.sleep(1.0)


def stop_sitl(sitl: Sitl) -> None:
    if sitl.process.poll() is None:
        sitl.process.terminate()
        try:
            sitl.process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            sitl.process.kill()
            sitl.process.wait(STOP_TIMEOUT_S)


def _load(file: str):
    spec = importlib.util.spec_from_file_location(f"_arduplane_driver_{Path(file).stem}", file)
    if spec is None or spec.loader is None:
        raise HarnessError(f"cannot load driver file {file}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str]) -> int:
    """``python -m testkit.arduplane FILE FUNCTION JSON``: start ArduPlane, run the driver, print its dict
    as JSON."""
    if len(argv) != 3:
        print("usage: python -m testkit.arduplane FILE FUNCTION "
              "'{\"args\": {...}, \"home\": [...], \"speedup\": N}'", file=sys.stderr)
        return 2
    file, function, payload = argv
    spec = json.loads(payload)
    driver = getattr(_load(file), function)
    with tempfile.TemporaryDirectory(prefix="arduplane-") as tmp:
        sitl = start_sitl(Path(tmp), tuple(spec.get("home", HOME)), int(spec.get("speedup", SPEEDUP)),
                          defaults=tuple(spec.get("defaults", ())))
        t0 = time.monotonic()
        try:
            result = driver(sitl, **spec.get("args", {}))
        except BaseException:
            print(f"ArduPlane output (tail): {sitl.log_tail()}", file=sys.stderr)
            raise
        finally:
            stop_sitl(sitl)
        result = dict(result, driver_wall_s=round(time.monotonic() - t0, 3))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
