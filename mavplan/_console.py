"""The `mavplan` console script and ``python -m mavplan``: Ctrl-C at any moment is exit 130 and one line.

`mavplan.cli` imports numpy, scipy and numba (about a second).  A Ctrl-C
while they load would raise KeyboardInterrupt inside the import machinery,
before `mavplan.cli.main` is there to catch it, and print a 30-line
traceback.  So this module, which imports nothing heavy, is the entry
point: it installs a SIGINT handler that prints ``mavplan: interrupted`` and
ends the process with 130 at once (nothing is open yet that needs closing),
imports the CLI, then gives SIGINT back to Python's default handler for
`mavplan.cli.main`, which turns KeyboardInterrupt into the same line and
code after its ``with`` blocks (worker pools, links, temp files) have
cleaned up.  After `main` returns, until the interpreter is gone, the
handler is the immediate one again.

Only where Python would raise KeyboardInterrupt at all (the main thread,
SIGINT not ignored, e.g. by ``nohup``) is a handler installed.  SIGTERM, at
its default there, is the same outside `main`: ``mavplan: terminated`` and
143 at once (inside, `mavplan.cli.main` has its own handler).
"""

from __future__ import annotations

import os
import signal
import sys
import threading

EXIT_INTERRUPTED = 130
INTERRUPTED_LINE = b"mavplan: interrupted\n"
EXIT_TERMINATED = 143
TERMINATED_LINE = b"mavplan: terminated\n"


def main(argv: list[str] | None = None) -> int:
    """Run the CLI (`mavplan.cli.main`) with Ctrl-C handled from the first instruction to the last."""
    ours = _install()
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:  # a Ctrl-C where no handler could be installed
        _write_line()
        return EXIT_INTERRUPTED
    try:
        if ours:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        code = cli_main(argv)
    except KeyboardInterrupt:  # between the handler given back and main's own try
        _write_line()
        return EXIT_INTERRUPTED
    if ours:
        signal.signal(signal.SIGINT, _exit_interrupted)
    _forget_caught_interrupt()
    return code


def _forget_caught_interrupt() -> None:
    """Keep CPython from ending an answered Ctrl-C with a SIGINT of its own after the exit code.

    CPython notes "KeyboardInterrupt unhandled" whenever code it runs through
    ``PyRun_String`` ends with one, and at exit kills itself with SIGINT when the
    note is set.  A C extension that runs code that way (one does while the
    planner loads its compiled kernels) and catches the interrupt leaves the
    note set although `mavplan.cli.main` answered the Ctrl-C: the process then
    died by SIGINT after its line instead of exiting 130 (1 run in ~10 at
    0.5-0.9 s).  Running an empty string the same way clears the note.
    """
    try:
        import ctypes

        ctypes.pythonapi.PyRun_SimpleString(b"pass")
    except (ImportError, AttributeError, OSError):  # not CPython: nothing to clear
        pass


def _install() -> bool:
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _exit_terminated)
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return False
    signal.signal(signal.SIGINT, _exit_interrupted)
    return True


def _exit_terminated(signum, frame) -> None:
    """SIGTERM outside `mavplan.cli.main`: one line, exit 143."""
    try:
        os.write(2, TERMINATED_LINE)
    except OSError:
        pass
    os._exit(EXIT_TERMINATED)


def _exit_interrupted(signum, frame) -> None:
    """SIGINT while nothing needs cleaning up: what was printed reaches its reader, one line, exit 130."""
    try:
        sys.stdout.flush()
    except BaseException:  # noqa: BLE001 - a closed or busy stdout: the line and the code are what matter
        pass
    _write_line()
    os._exit(EXIT_INTERRUPTED)


def _write_line() -> None:
    try:
        os.write(2, INTERRUPTED_LINE)
    except OSError:
        pass
