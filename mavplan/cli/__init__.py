"""The `mavplan` command line: parse, dispatch, map errors to exit codes.

Each subcommand lives in its own module of this package with two functions:
``register(subparsers)`` adds its parser (and sets ``func``), and the
function it sets runs it and returns the exit code.  Everything real is in
the library; these modules only parse, call and print.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import MavplanError
from .options import add_common_options  # noqa: F401  (the subcommands' shared options, re-exported)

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
            "14 verification failed, 15 command refused by the vehicle, 16 flight timed out (see README.md)"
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MavplanError as exc:
        print(f"mavplan: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("mavplan: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line, traceback only with -vv
        if getattr(args, "verbose", 0) >= 2:
            raise
        print(f"mavplan: internal error: {type(exc).__name__}: {exc} (run with -vv for the traceback)", file=sys.stderr)
        return 1
