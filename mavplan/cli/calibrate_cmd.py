"""`mavplan calibrate LOG -o NAV.yaml`: fit the navigation error sources to a flight log, write the navigation block."""

from __future__ import annotations

import argparse
import json
import math
import os

from ..common.atomic import check_writable, refuse_overwriting_inputs, write_atomic
from ..common.errors import UsageError
from ..common.textfile import quote_untrusted
from .argtypes import number
from .options import add_common_options

NAV_EXTENSIONS = (".yaml", ".yml")

EPILOG = """\
examples:
  mavplan calibrate logs/00000012.BIN -o nav.yaml
  mavplan calibrate flight.tlog -o nav.yaml --json
  mavplan calibrate logs/ -o nav.yaml            (a logs/ folder: LASTLOG.TXT's log, else the newest .BIN)

LOG is an ArduPilot DataFlash log (.bin, .BIN, or its logs/ folder) or a
telemetry log (.tlog).  It must hold the autopilot's estimate (EKF3's
XKF1/XKF2; GLOBAL_POSITION_INT and WIND in a .tlog), a reference (the
simulator's SIM2 / SIM_STATE in a SITL log; a second GPS the EKF did not
use on an aircraft), the GPS that aided the estimator (its fix status) and
the airspeed, and windows of 30 s or more (--min-window-s) where the GPS
had no fix, with straight legs in at least three headings.

The fit: over the windows without aiding, the reference velocity against
the estimator's air velocity (its velocity less its wind), v_ref = W +
(1 + k) R(b) a: the true wind W, the airspeed scale error k and the heading
bias b, with leg-clustered standard errors; then the wind-estimate error
the estimator carried into each window, and the random walks its residuals
show.  One flight shows one value of k and b, the airframe's: the sigma
written is |estimate| + 2 SE.  Where a DataFlash log holds EKF3's position
variances (XKV1) and its fixes' accuracy (GPA HAcc), the autopilot's fix
gain too: autopilot_velocity_noise_mps_per_sqrt_s (with fixes: gps_input),
fitted in the aided stretches, and its belief in a gap:
autopilot_gap_sigma_m (the smallest sigma it logged at a gap's end); else
they are left out with a note.  The
output is a navigation: block of the keys it fitted (docs/calibrate.md),
written atomically; put them in a scenario's navigation: block (its bound
and step stay the scenario's).

exit codes: 0 written, 2 bad command line (an output that is not .yaml or
.yml, or is the log itself), 3 the log is malformed or does not hold what
the fit needs (the message says what is missing), 5 the log cannot be read
or the output cannot be written.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="fit wind, airspeed-scale and heading errors to a flight log; write a navigation block",
        description="Fit the navigation error sources (wind-estimate error, airspeed scale, heading bias, random "
        "walks) to the windows without position aiding of an ArduPilot DataFlash or telemetry log, and write "
        "them as a scenario's navigation: block.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", metavar="LOG", help="DataFlash log (.bin / .BIN, or a logs/ folder) or telemetry log (.tlog)")
    p.add_argument("-o", "--output", required=True, metavar="NAV.yaml", help="the navigation block to write "
                   "(.yaml or .yml)")
    p.add_argument("--min-window-s", type=number(0.0, 86400.0, lo_open=True, unit="s"), default=30.0, metavar="S",
                   help="windows without aiding shorter than this are not used (default 30)")
    add_common_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..jobs.calibrate import calibrate, navigation_yaml, read_flight_log

    out = args.output
    if os.path.splitext(out)[1].lower() not in NAV_EXTENSIONS:
        raise UsageError(f"{quote_untrusted(out)}: the navigation block is YAML: give a .yaml or .yml name")
    refuse_overwriting_inputs([("-o", out)], [("LOG", args.log)])
    check_writable(out)
    log_path = args.log
    log = read_flight_log(log_path)
    fit = calibrate(log, min_window_s=args.min_window_s)
    write_atomic(out, navigation_yaml(fit))
    summary = dict(fit.as_dict(), output=out)
    if args.json:
        print(json.dumps(summary))
    elif not args.quiet:
        print(_text(fit, out))
    return 0


def _text(fit, out: str) -> str:
    d = fit.as_dict()
    k, b, we = fit.airspeed_scale, fit.heading_bias_deg, fit.wind_error
    w = d["wind"]
    headings = ", ".join(f"{g['heading_deg']:.0f}" for g in d["legs"])
    lines = [
        f"{quote_untrusted(fit.log)}: {len(fit.windows)} windows without aiding "
        f"({d['seconds_without_aiding']:.0f} s), {len(fit.legs)} straight legs (headings {headings} deg), "
        f"{fit.samples} samples",
        f"  reference           {fit.reference}",
        f"  airspeed            {fit.airspeed_mps:.2f} m/s (the estimator's, mean)",
        f"  true wind           {w['speed_mps']:.2f} m/s from {w['from_deg']:.0f} deg "
        f"(east {w['east_mps']:+.2f}, north {w['north_mps']:+.2f}, SE {w['se_mps']:.2f} m/s)",
        f"  airspeed scale k    {k.value:+.4f} +- {k.se:.4f} (SE)  -> airspeed_scale_sigma {k.sigma:.4f} "
        "(|k| + 2 SE)",
        f"  heading bias b      {b.value:+.2f} +- {b.se:.2f} deg (SE)  -> heading_bias_sigma_deg {b.sigma:.2f}",
        f"  wind-estimate error {we.value:.3f} m/s rms per axis over the windows (+ 2 x {we.se:.3f} SE of the "
        f"wind) -> wind_error_sigma_mps {we.sigma:.3f}",
    ]
    for label, e, unit in (("wind random walk", fit.wind_error_noise, "m/s/sqrt(s)"),
                           ("speed noise", fit.speed_noise, "m/sqrt(s)"),
                           ("gyro noise", fit.gyro_noise, "deg/sqrt(s)")):
        if not math.isfinite(e.value):
            lines.append(f"  {label:<19} not determined (too few legs)")
        else:
            verdict = "written" if e.determined else "not determined (within 2 SE of 0): not written"
            lines.append(f"  {label:<19} {e.value:.4f} +- {e.se:.4f} {unit}: {verdict}")
    lines.append(f"  residual            {fit.residual_rms_mps:.3f} m/s rms")
    ap = fit.autopilot_noise
    if ap is not None:
        lines.append(f"  autopilot fix gain  {ap.text()} "
                     f"-> autopilot_velocity_noise_mps_per_sqrt_s {ap.noise_mps_per_sqrt_s:.3f} (fixes: gps_input)")
        lines.append(f"                      its belief replayed on {len(ap.stretches)} aided stretches ({ap.samples} "
                     f"samples): replayed/logged sigma median {ap.median_sigma_ratio:.3f}, rms log ratio "
                     f"{ap.rms_log_ratio:.3f}")
    else:
        lines.append(f"  autopilot fix gain  not fitted: {fit.autopilot_noise_note}")
    if fit.gap_hold is not None and ap is not None:
        lines.append(f"  belief in a gap     {fit.gap_hold.text()} -> autopilot_gap_sigma_m "
                     f"{fit.navigation()['autopilot_gap_sigma_m']:g}")
    elif ap is not None:
        lines.append(f"  belief in a gap     not fitted: {fit.gap_hold_note}")
    lines.append(f"  wrote               {quote_untrusted(out)}")
    return "\n".join(lines)
