"""The `mavplan` command line: parse, dispatch, map errors to exit codes.

Each subcommand lives in its own module of this package with two functions:
``register(subparsers)`` adds its parser (and sets ``func``), and the
function it sets runs it and returns the exit code.  Everything real is in
the library; these modules only parse, call and print.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys
import threading
import time
import warnings

from ..common.errors import MavplanError, MissionFileWarning, PlanWarning, TerminatedError
from ..common.textfile import one_line
from .options import add_common_options, cli_flag  # noqa: F401  (add_common_options: re-exported)

# subcommand modules, in the order `mavplan --help` lists them
COMMAND_MODULES = (
    "demo_cmd",
    "plan_cmd",
    "pareto_cmd",
    "plot_cmd",
    "convert_cmd",
    "link_cmd",
    "fly_cmd",
    "verify_cmd",
    "batch_cmd",
    "scenario_cmd",
    "calibrate_cmd",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mavplan",
        description="Plan, export, upload and verify MAVLink missions a fixed-wing UAV can fly without GPS.",
        epilog=(
            "examples:\n"
            "  mavplan demo                      plan, upload to the SITL stub, fly and verify the bundled demo\n"
            "  mavplan plan missions/two_towns.yaml -o two_towns.waypoints\n"
            "  mavplan COMMAND --help            options and examples of one command\n"
            "\nexit codes: 0 ok, 1 internal error, 2 bad input, 3 malformed mission file, 4 infeasible,\n"
            "5 file error, 6 worker pool / cluster error, 10 no heartbeat (or link not opened),\n"
            "11 link timeout, 12 mission rejected by the vehicle, 13 read-back mismatch,\n"
            "14 verification failed, 15 command refused by the vehicle, 16 flight timed out,\n"
            "17 preflight check failed (the vehicle's parameters contradict the plan; nothing uploaded),\n"
            "130 interrupted (Ctrl-C), 141 stdout closed early (piped into head; no message),\n"
            "143 terminated (SIGTERM; worker processes stopped first) (see README.md)"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"mavplan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


_NEGATIVE_PAIR = re.compile(r"-\d+(\.\d*)?,")


def _joined_coordinates(argv: list[str]) -> list[str]:
    """``--goal -33.9,151.0`` as ``--goal=-33.9,151.0``: argparse takes a value that starts with '-' and is
    not a plain number for an option, so a southern or western coordinate pair needs the '=' form."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token == "--":  # the rest is positional
            return out + argv[i:]
        if (token.startswith("--") and "=" not in token and i + 1 < len(argv)
                and _NEGATIVE_PAIR.match(argv[i + 1])):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """Run one command; every outcome is an exit code and at most one line per message on stderr.

    Ctrl-C at any point (parsing and imports included) exits 130 with
    ``mavplan: interrupted``.  A closed stdout (``mavplan plan ... | head
    -1``) exits 141 (128 + SIGPIPE, what a shell reports for a command a
    pipe killed) without a message: the reader wanted no more.  SIGTERM
    raises `TerminatedError` where the program is, so the worker pool and
    links shut down on the way out, and exits 143 (``mavplan: terminated``).
    """
    args = None
    previous_sigterm = _on_sigterm_raise()
    previous_unraisable = _catch_lost_interrupts()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", MissionFileWarning)
            warnings.simplefilter("always", PlanWarning)
            warnings.showwarning = _print_warning
            args = build_parser().parse_args(_joined_coordinates(sys.argv[1:] if argv is None else argv))
            code = int(args.func(args) or 0)
            sys.stdout.flush()
            return code
    except MavplanError as exc:
        _print_error(f"mavplan: error: {one_line(exc.in_terms(cli_flag))}")
        return exc.exit_code
    except KeyboardInterrupt:
        _print_error("mavplan: interrupted")
        return 130
    except TerminatedError as exc:
        _print_error("mavplan: terminated")
        _terminated_said.set()
        return exc.exit_code
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except Exception as exc:  # a bug: one line, traceback only with -vv
        if getattr(args, "verbose", 0) >= 2:
            raise
        _print_error(f"mavplan: internal error: {type(exc).__name__}: {one_line(str(exc))} (run with -vv for the traceback)")
        return 1
    finally:
        if previous_sigterm is not None:
            signal.signal(signal.SIGTERM, previous_sigterm)
        if previous_unraisable is not None:
            sys.unraisablehook = previous_unraisable


EXIT_BROKEN_PIPE = 141
LOST_INTERRUPT_RESENDS = 20  # Ctrl-Cs dropped by callbacks in a row before one is given up
LOST_INTERRUPT_DELAY_S = 0.05


def _catch_lost_interrupts():
    """Ctrl-C that lands in a callback is sent again instead of being lost with a traceback.

    CPython cannot raise out of some callbacks (a ctypes callback, such as
    the one llvmlite calls while numba loads or writes its cache; a
    ``__del__``): a KeyboardInterrupt raised there is "unraisable", printed
    as ``Exception ignored ... Traceback ... KeyboardInterrupt`` and
    dropped, and the command runs on.  This hook prints nothing for it and
    sends SIGINT again a moment later, from a thread, so that it lands in
    the main flow and exits 130 like any Ctrl-C.  Other unraisable
    exceptions go to the previous hook.  Only where Ctrl-C raises at all
    (the main thread, SIGINT not ignored).  Returns the previous hook to put
    back, or None where nothing was installed.
    """
    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return None
    previous = sys.unraisablehook
    if getattr(previous, "mavplan_lost_interrupts", False):
        return None
    resends = [0]

    def resend() -> None:
        time.sleep(LOST_INTERRUPT_DELAY_S)  # after the callback returns
        # not once main is over: a Ctrl-C it caught meanwhile was answered, and a SIGINT sent while the
        # interpreter shuts down (its handlers back to the default) would kill the process after its line
        if sys.unraisablehook is hook:
            os.kill(os.getpid(), signal.SIGINT)

    def hook(unraisable) -> None:
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            if resends[0] < LOST_INTERRUPT_RESENDS:
                resends[0] += 1
                threading.Thread(target=resend, name="mavplan-ctrl-c", daemon=True).start()
            return
        previous(unraisable)

    hook.mavplan_lost_interrupts = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook
    return previous


TERMINATE_GRACE_S = 10.0  # after SIGTERM the way out (worker pool, links, exit handlers) gets this long
_terminating = threading.Event()
_terminated_said = threading.Event()


def _raise_terminated(signum, frame) -> None:
    """SIGTERM: TerminatedError here, and the process ends within TERMINATE_GRACE_S whatever the way out
    does (a signal raised between a lock's acquire and its ``with`` leaves the lock held, and the pool's
    shutdown then waits for it for ever); a second SIGTERM ends it at once."""
    if _terminating.is_set():
        _exit_terminated()
    _terminating.set()
    timer = threading.Timer(TERMINATE_GRACE_S, _exit_terminated)
    timer.daemon = True
    timer.start()
    raise TerminatedError()


def _exit_terminated() -> None:
    """The last resort of SIGTERM: say it (once), end the worker processes and multiprocessing's resource
    tracker (which would print its own warning about what the pool left), and end this process now, 143."""
    if not _terminated_said.is_set():
        _print_error("mavplan: terminated")
    try:
        import multiprocessing
        from multiprocessing import resource_tracker

        for child in multiprocessing.active_children():
            child.kill()
        tracker_pid = getattr(resource_tracker._resource_tracker, "_pid", None)
        if tracker_pid:
            os.kill(tracker_pid, signal.SIGKILL)
    except Exception:  # noqa: BLE001 - the exit is what matters now
        pass
    os._exit(TerminatedError.exit_code)


def _on_sigterm_raise():
    """SIGTERM -> TerminatedError in the main thread (its ``with`` blocks shut the worker pool
    down); the previous handler, or None where handlers cannot be set (not the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    try:
        return signal.signal(signal.SIGTERM, _raise_terminated)
    except (ValueError, OSError):
        return None


def _print_warning(message, category, filename, lineno, file=None, line=None) -> None:
    text = message.in_terms(cli_flag) if hasattr(message, "in_terms") else str(message)
    _print_error(f"mavplan: warning: {one_line(text)}")


def _print_error(text: str) -> None:
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr closed too: the exit code is all there is
        pass


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's last flush cannot fail again (the Python docs' recipe)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
