"""`mavplan fly`: arm, AUTO, start the mission, follow the flight live, report the outcome."""

from __future__ import annotations

import argparse
import json
import math
import sys

from .argtypes import number
from .options import add_common_options

SECONDS = number(0.0, 86400.0, lo_open=True, unit="s")

EPILOG = """\
examples:
  python -m sitl_stub --connect udpout:127.0.0.1:14550 --scenario missions/two_towns.yaml --speedup 100 &
  mavplan upload two_towns.waypoints --connect udpin:127.0.0.1:14550
  mavplan fly --connect udpin:127.0.0.1:14550 --goal-radius-m 150

Waits for the vehicle's heartbeat, arms it (again every second for up to
60 s while it is not ready), sets AUTO (ArduPlane custom mode 10, confirmed
by its HEARTBEAT), sends MAV_CMD_MISSION_START, then follows MISSION_CURRENT,
MISSION_ITEM_REACHED and the simulator's EST_SIG / TRUE_ERR values on a
progress line (stderr, terminals only) until the mission is complete or the
last item is reached.

exit codes: 0 every item reached in order (and the true position inside
--goal-radius-m, if given), 14 otherwise, 10 no heartbeat (or the link
cannot be opened), 11 no command ACK, 15 a command was refused (MAV_CMD and
MAV_RESULT named), 16 the mission did not end within --timeout-s.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fly", help="arm, start the uploaded mission in AUTO and follow the flight to its end",
        description="Arm the vehicle, set AUTO, start the uploaded mission and follow its telemetry live "
        "until the mission ends; report the items reached and the final true error.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", default="udpin:127.0.0.1:14550", metavar="CONN",
                   help="pymavlink connection string (default udpin:127.0.0.1:14550, where SITL sends)")
    p.add_argument("--timeout-s", type=SECONDS, default=900.0, help="give up when the mission has not ended "
                   "after this many wall-clock seconds (default 900)")
    p.add_argument("--heartbeat-timeout-s", type=SECONDS, default=10.0, help="wait this long for a heartbeat")
    p.add_argument("--target-system", type=int, default=None, metavar="ID", help="the vehicle's system id")
    p.add_argument("--goal-radius-m", type=number(0.0, lo_open=True, unit="m"), default=None,
                   help="also require the true position within this of the goal on arrival (simulators only)")
    add_common_options(p)
    p.set_defaults(func=run)


class LiveLine:
    """One progress line on stderr, redrawn in place (terminals only)."""

    def __init__(self, enabled: bool, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.enabled = enabled and bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = ""

    def __call__(self, s) -> None:
        if not self.enabled:
            return
        total = max(s.total_items - 1, 0)
        line = (f"\rfly: item {s.current_seq}/{total}  est sigma {s.est_sigma_m:6.1f} m  "
                f"true error {s.true_error_m:6.1f} m  t {s.time_boot_s:7.0f} s")
        if line != self._last:
            self.stream.write(line)
            self.stream.flush()
            self._last = line

    def close(self) -> None:
        if self.enabled and self._last:
            self.stream.write("\n")
            self.stream.flush()


def format_outcome(o) -> str:
    items = max(o.total_items - 1, 0)
    lines = [
        f"mission {'complete' if o.completed else 'NOT complete'}: {len(o.reached)} of {items} items reached"
        f"{' in order' if o.all_reached_in_order else ' (NOT every item in order)'}",
        f"  flight time         {o.flight_time_s:.0f} s simulated in {o.wall_s:.1f} s",
        f"  final true error    {o.final_true_error_m:.1f} m (max {o.max_true_error_m:.1f} m); "
        f"on-board sigma max {o.max_sigma_m:.1f} m",
    ]
    if math.isfinite(o.goal_miss_m):
        lines.append(f"  goal miss           {o.goal_miss_m:.1f} m (true distance to G on believed arrival)")
    return "\n".join(lines)


def run(args) -> int:
    from ..fly import check_outcome, fly_mission

    line = LiveLine(enabled=not (args.quiet or args.json))
    try:
        outcome = fly_mission(args.connect, timeout_s=args.timeout_s, heartbeat_timeout_s=args.heartbeat_timeout_s,
                              target_system=args.target_system, progress=line)
    finally:
        line.close()
    if args.json:
        print(json.dumps(outcome.as_dict(), indent=2, allow_nan=False))
    elif not args.quiet:
        print(format_outcome(outcome))
    sys.stdout.flush()
    check_outcome(outcome, args.goal_radius_m)
    return 0
