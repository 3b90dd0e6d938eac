"""`mavplan fly`: arm, AUTO, start the mission, follow the flight live, report the outcome."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from functools import partial

from ..common.atomic import check_writable, refuse_overwriting_inputs, write_atomic
from ..common.errors import UsageError, VerificationError
from ..common.textfile import quote_untrusted
from .argtypes import MAV_ID, SEED, number
from .options import add_common_options, cli_flag

SECONDS = number(0.0, 86400.0, lo_open=True, unit="s")

EPILOG = """\
examples:
  python -m sitl_stub --connect udpout:127.0.0.1:14550 --scenario missions/two_towns.yaml --speedup 100 &
  mavplan upload two_towns.waypoints --connect udpin:127.0.0.1:14550
  mavplan fly --connect udpin:127.0.0.1:14550 --goal-radius-m 150
  mavplan fly --connect udpin:127.0.0.1:14550 --mission two_towns.waypoints --scenario missions/two_towns.yaml
  mavplan fly --connect udpin:127.0.0.1:14550 --mission two_towns.waypoints --tower-fixes missions/two_towns.yaml \
      --dataflash logs/

Waits for the vehicle's heartbeat, reads the mission back (or takes
--mission, the file that was uploaded), arms it (again every second for up
to --arm-timeout-s while it is not ready: ArduPlane's pre-arm checks take
about 50 s after boot), sets AUTO (ArduPlane custom mode 10, confirmed by
its HEARTBEAT), sends MAV_CMD_MISSION_START, then follows MISSION_CURRENT,
MISSION_ITEM_REACHED, the position and the simulator's EST_SIG / TRUE_ERR
values on a progress line (stderr, terminals only) until the mission is
complete or the vehicle is at the last item (within the scenario's goal
radius with --scenario; ArduPlane circles a final loiter for ever).  With
--scenario the flight is compared with the plan: time, distance from the
planned path (p50/p95/max) and the model's sigma along the flown track
(ArduPilot SITL's true track, SIMSTATE, when it sends it).  Before arming,
the vehicle's parameters are compared with what the mission assumed (the
preflight check of mavplan upload: NAME.assumptions.json beside --mission,
else the --scenario's plan) and every mismatch is reported; the flight goes
on (the mission is on the vehicle already: mavplan upload is where it is
refused), also when the parameters cannot be read (a warning says so).

GPS-denied, --tower-fixes SCENARIO: a simulator only (ArduPlane SITL with
missions/arduplane-gps-denied.parm, or python -m sitl_stub --gps-input).
Beside the flight mavplan sends the autopilot GPS_INPUT fixes from the
scenario's towers at the simulator's true position (SIMSTATE / SIM_STATE):
each tower in range measures its range and bearing with its own noise, the
measurements become one position fix with its accuracy, "no fix" where no
tower covers the true position; on the ground the start is surveyed.  The
report: the mission's end and arrival by the autopilot's own estimate, the
true miss at arrival, the true error along the flight against the plan's
sigma(t), the fixes sent, and with --dataflash the autopilot's own position
sigma from its log (XKV1).  A vehicle that reports no simulator truth is
refused (exit 17) before anything is sent: simulated fixes never go to a
real aircraft.  docs/autopilot.md has the details.

exit codes: 0 every item reached in order (and the true position inside
--goal-radius-m, if given; with --tower-fixes inside the scenario's goal
radius), 14 otherwise, 10 no heartbeat (or the link cannot be opened), 11
no command ACK, 15 a command was refused (MAV_CMD and MAV_RESULT named), 16
the mission did not end within --timeout-s, 17 --tower-fixes for a vehicle
that is not a simulator (or not at the scenario's start).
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
    p.add_argument("--target-system", type=MAV_ID, default=None, metavar="ID", help="the vehicle's system id (1..255)")
    p.add_argument("--arm-timeout-s", type=SECONDS, default=120.0, help="keep asking to arm this many wall-clock "
                   "seconds while the vehicle is not ready (default 120)")
    p.add_argument("--mission", default=None, metavar="FILE", help="the mission uploaded (.waypoints, .plan); "
                   "default: read it back from the vehicle")
    p.add_argument("--scenario", default=None, metavar="FILE", help="the plan's scenario: arrive within its goal "
                   "radius and compare the flight with the plan")
    p.add_argument("--tower-fixes", default=None, metavar="SCENARIO", help="fly GPS-denied on this scenario's "
                   "tower fixes, sent as GPS_INPUT from a simulator's truth (implies --scenario SCENARIO)")
    p.add_argument("--dataflash", default=None, metavar="LOG", help="with --tower-fixes: the autopilot's DataFlash "
                   "log (.BIN, or its logs/ folder), read after the flight for its own position variance")
    p.add_argument("--max-fix-accuracy-m", type=number(0.0, lo_open=True, unit="m"), default=None, metavar="M",
                   help="with --tower-fixes: send a tower fix only when its accuracy is within this, else \"no "
                   "fix\" (default: the scenario's navigation.max_fix_accuracy_m, itself 100 by default: "
                   "ArduPilot's EKF3 clamps GPS_INPUT accuracy at 100 m)")
    p.add_argument("--track", default=None, metavar="CSV", help="with --tower-fixes: write the flight row by row "
                   "(time, truth, estimate, error, the plan's and the autopilot's sigma) to this .csv")
    p.add_argument("--seed", type=SEED, default=1, metavar="K", help="with --tower-fixes: seed of the fixes' "
                   "noise and the survey error (default 1)")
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
    from ..jobs.preflight import summary_lines

    lines = summary_lines(o.preflight) if o.preflight is not None else []
    return "\n".join(lines + [_format_flight(o)])


def _format_flight(o) -> str:
    expected = o.expected_reached or tuple(range(1, o.total_items))
    got = sum(1 for seq in expected if seq in o.reached)
    lines = [
        f"mission {'complete' if o.completed else 'NOT complete'}: {got} of {len(expected)} navigation items reached"
        f"{' in order' if o.all_reached_in_order else ' (NOT every item in order)'}",
        f"  flight time         {o.flight_time_s:.0f} s simulated in {o.wall_s:.1f} s",
        f"  final true error    {o.final_true_error_m:.1f} m (max {o.max_true_error_m:.1f} m); "
        f"on-board sigma max {o.max_sigma_m:.1f} m",
    ]
    if math.isfinite(o.goal_miss_m):
        lines.append(f"  goal miss           {o.goal_miss_m:.1f} m (true distance to G on believed arrival)")
    if o.max_ekf_pos_horiz_variance is not None and math.isfinite(o.max_ekf_pos_horiz_variance):
        lines.append(f"  EKF pos. variance   max {o.max_ekf_pos_horiz_variance:.3f} (EKF_STATUS_REPORT, 1 = its limit)")
    c = o.plan
    if c is not None:
        lines += [
            f"  vs plan ({c.track} track, {c.rows} rows)",
            f"    flight time       {c.flight_time_s:.0f} s, plan {c.planned_time_s:.0f} s ({100 * c.time_error:+.1f}%)",
            f"    off planned path  p50 {c.path_p50_m:.1f} / p95 {c.path_p95_m:.1f} / max {c.path_max_m:.1f} m",
            f"    sigma on track    max {c.max_sigma_m:.1f} m (plan {c.planned_max_sigma_m:.1f} m, bound "
            f"{c.bound_m:g} m)",
        ]
    return "\n".join(lines)


def _pct(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f}%"


def format_denied(r) -> str:
    """The GPS-denied flight's report (`mavplan.jobs.denied_flight.DeniedFlightReport`) as text."""
    o = r.outcome
    expected = o.expected_reached or tuple(range(1, o.total_items))
    got = sum(1 for seq in expected if seq in o.reached)
    share = r.vs_plan.share_over
    gauss = "/".join(f"{100 * v:.1f}" for v in (math.exp(-k * k / 2.0) for k in share))
    late = (r.flight_time_s - r.planned_time_s) / r.planned_time_s if r.planned_time_s > 0 else math.nan
    f = r.fixes
    lines = [
        f"GPS-denied flight on tower fixes: mission {'complete' if o.completed else 'NOT complete'}, {got} of "
        f"{len(expected)} navigation items reached{' in order' if o.all_reached_in_order else ' (NOT in order)'}",
        f"  arrival             {'by the autopilot' + chr(39) + 's estimate' if r.arrived_by_estimate else 'NOT reached'}"
        f" after {r.flight_time_s:.0f} s (plan {r.planned_time_s:.0f} s, {100 * late:+.1f}%)",
        f"  true miss           {r.true_miss_m:.1f} m from G (goal radius {r.goal_radius_m:g} m)",
        f"  true error          p50 {r.error_p50_m:.1f} / p95 {r.error_p95_m:.1f} / max {r.error_max_m:.1f} m "
        "(truth against the autopilot's GLOBAL_POSITION_INT)",
        f"  vs plan sigma(t)    over 1/2/3 sigma {' / '.join(_pct(v) for v in share.values())} of the time (a "
        f"Gaussian at most {gauss}%); largest {r.vs_plan.max_ratio:.1f} x at {r.vs_plan.max_ratio_time_s:.0f} s; plan "
        f"max sigma {r.planned_max_sigma_m:.1f} m, bound {r.bound_m:g} m; NEES mean {r.vs_plan.nees_mean:.2f} against "
        "the plan's covariance (consistent: 2)",
        f"  by route progress  over 1/2/3 sigma {' / '.join(_pct(v) for v in r.vs_plan_by_progress.share_over.values())} "
        f"against the plan's sigma at the same distance along the route; NEES mean "
        f"{r.vs_plan_by_progress.nees_mean:.2f}",
        f"  fixes sent          {f['sent_in_flight']} tower fixes and {f['no_fix_in_flight']} \"no fix\" in flight "
        f"({f['withheld_too_coarse']} withheld: accuracy over {f['max_accuracy_m']:g} m); "
        f"{f['sent_on_ground']} surveyed on the ground",
    ]
    a = r.autopilot
    if a is not None and a.get("rows"):
        lines.append(f"  autopilot sigma     max {a['sigma_max_m']:.1f} m, p50 {a['sigma_p50_m']:.1f} m (XKV1 of "
                     f"{quote_untrusted(a['log'])}); true error over 3 x its own sigma "
                     f"{_pct(a['share_error_over_3_sigma'])} of the time")
    elif a is not None:
        lines.append(f"  autopilot sigma     no XKV1 rows during the flight in {quote_untrusted(a['log'])}")
    return "\n".join(lines)


def _run_tower_fixes(args, items) -> int:
    from ..jobs.denied_flight import fly_with_tower_fixes, track_csv_text
    from ..link.fly import check_outcome
    from ..scenario.load import load_scenario

    scenario = load_scenario(args.tower_fixes)
    if args.track is not None:
        if not args.track.lower().endswith(".csv"):
            raise UsageError(f"--track {quote_untrusted(args.track)}: the flight's track is a .csv")
        refuse_overwriting_inputs([("--track", args.track)],
                                  [("--tower-fixes", args.tower_fixes), ("--scenario", args.scenario),
                                   ("--mission", args.mission), ("--dataflash", args.dataflash)])
        check_writable(args.track)
    if args.scenario is not None and os.path.realpath(args.scenario) != os.path.realpath(args.tower_fixes):
        raise UsageError("--scenario and --tower-fixes name different scenarios: the towers are the plan's world")
    line = LiveLine(enabled=not (args.quiet or args.json))
    try:
        report = fly_with_tower_fixes(args.connect, scenario, items, seed=args.seed, timeout_s=args.timeout_s,
                                      heartbeat_timeout_s=args.heartbeat_timeout_s,
                                      arm_ready_timeout_s=args.arm_timeout_s, target_system=args.target_system,
                                      max_accuracy_m=(scenario.navigation.max_fix_accuracy_m
                                                      if args.max_fix_accuracy_m is None else args.max_fix_accuracy_m),
                                      progress=line,
                                      dataflash=args.dataflash)
    finally:
        line.close()
    if args.track is not None:
        write_atomic(args.track, track_csv_text(report))
    if args.json:
        print(json.dumps(report.as_dict(), indent=2, allow_nan=False))
    elif not args.quiet:
        print(format_denied(report))
        if args.track is not None:
            print(f"  wrote               {quote_untrusted(args.track)}")
    sys.stdout.flush()
    check_outcome(report.outcome)
    radius = args.goal_radius_m if args.goal_radius_m is not None else scenario.goal_radius_m
    if not report.arrived_by_estimate:
        raise VerificationError("the autopilot never believed it arrived at the goal")
    if not report.true_miss_m <= radius:
        raise VerificationError(f"the autopilot believed it arrived {report.true_miss_m:.1f} m from the goal, outside "
                                f"its {radius:g} m radius")
    return 0


def _preflight_hook(args, scenario):
    """The preflight check `fly_mission` runs before it arms: against the mission file's assumptions, else the
    scenario's plan of the mission on the vehicle."""
    from ..jobs.preflight import check_vehicle

    assumptions = None
    if args.mission is not None:
        from ..formats.assumptions_file import read_assumptions_beside

        assumptions = read_assumptions_beside(args.mission)

    def check(client, items):
        from ..common.errors import LinkError
        from ..common.textfile import one_line

        a = assumptions
        if a is None and scenario is not None:
            from ..mission.assumptions import plan_assumptions

            a = plan_assumptions(scenario, items)  # the mission on the vehicle is taken to be the scenario's plan
        try:
            return check_vehicle(client, items, a)
        except LinkError as exc:  # the flight is the job here: say so and fly
            print(f"mavplan: warning: {one_line(f'preflight check not done: {exc.in_terms(cli_flag)}')}", file=sys.stderr, flush=True)
            return None

    return check


def run(args) -> int:
    # imported here, not at the top: every command module is imported to build the parser
    from ..jobs.flight_report import check_mission_in_scenario, with_plan_comparison
    from ..link.fly import check_outcome, fly_mission

    items = scenario = None
    if args.mission is not None:
        from ..formats import read_mission

        items = list(read_mission(args.mission))
    if args.tower_fixes is not None:
        return _run_tower_fixes(args, items)
    for flag, value in (("--dataflash", args.dataflash), ("--track", args.track)):
        if value is not None:
            raise UsageError(f"{flag} goes with --tower-fixes")
    if args.scenario is not None:
        from ..scenario.load import load_scenario

        scenario = load_scenario(args.scenario)
    line = LiveLine(enabled=not (args.quiet or args.json))
    try:
        outcome = fly_mission(args.connect, timeout_s=args.timeout_s, heartbeat_timeout_s=args.heartbeat_timeout_s,
                              target_system=args.target_system, progress=line, arm_ready_timeout_s=args.arm_timeout_s,
                              items=items, arrival_radius_m=None if scenario is None else scenario.goal_radius_m,
                              items_check=None if scenario is None else partial(check_mission_in_scenario, scenario),
                              preflight=_preflight_hook(args, scenario))
    finally:
        line.close()
    if scenario is not None:
        outcome = with_plan_comparison(scenario, outcome)
    if args.json:
        print(json.dumps(outcome.as_dict(), indent=2, allow_nan=False))
    elif not args.quiet:
        print(format_outcome(outcome))
    sys.stdout.flush()
    check_outcome(outcome, args.goal_radius_m)
    return 0
