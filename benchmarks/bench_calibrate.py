"""`mavplan calibrate` against ArduPlane SITL flights with known injected errors: injected vs recovered.

    python benchmarks/bench_calibrate.py [--cases calm,wind,airspeed,heading] [--out DIR]

Each case plans missions/calibration_zigzag.yaml, flies it GPS-denied on a
fresh ArduPlane SITL (`testkit.arduplane_flights.calibration_flight`, as
tests/test_arduplane_calibrate.py: `mavplan fly --tower-fixes`, one flight
at a time) with the case's parameters loaded
after plane.parm and missions/arduplane-gps-denied.parm, runs `mavplan
calibrate` on its DataFlash log and prints what was injected beside what
the fit recovered, with the tolerance (3 standard errors of the fit: with
five legs the t distribution has 6 degrees of freedom, 3 SE holds 97.6%):

* calm: nothing injected; the truth is ArduPlane SITL's own airspeed error
  (its plane flies TAS = EAS x EAS2TAS^2, the autopilot believes EAS x
  EAS2TAS: k = EAS2TAS / sqrt(ARSPD_RATIO / SIM_ARSPD_RATIO) - 1 = +4.9% at
  1040 m), no wind, no heading bias;
* wind: SIM_WIND_SPD 6, SIM_WIND_DIR 300 (the simulator's steady wind);
* airspeed: ARSPD_RATIO 1.81 against the simulated sensor's SIM_ARSPD_RATIO
  1.99: the pitot reads sqrt(1.81 / 1.99) = 0.954 of the true EAS, k on top
  of the built-in one;
* heading: COMPASS_AUTODEC 0 and COMPASS_DEC 5 deg more than the field's
  declination at home (the simulator's field, -1.18 deg): the autopilot's
  heading is 5 deg clockwise of the truth, b = -5 deg.

Figures: BENCHMARKS.md "Calibration".
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

from testkit import arduplane, arduplane_flights

CRUISE_AMSL_M = 1040.0  # the zig-zag's home 920 m + 120 m
CASES = {
    "calm": {"params": {}, "wind": None},
    "wind": {"params": {"SIM_WIND_SPD": 6.0, "SIM_WIND_DIR": 300.0}, "wind": None},
    "airspeed": {"params": {"ARSPD_RATIO": 1.81}, "wind": None},
    "heading": {"params": arduplane_flights.HEADING_PARAMS, "wind": None},
}
TOLERANCE_SE = 3.0


def expected(case: str) -> dict:
    """What the case injects, in the fit's terms: k, b [deg], the wind (east, north) [m/s]."""
    params = CASES[case]["params"]
    k = arduplane_flights.expected_scale_error(params, CRUISE_AMSL_M)
    b = -arduplane_flights.HEADING_INJECTED_DEG if case == "heading" else 0.0
    spd, frm = params.get("SIM_WIND_SPD", 0.0), math.radians(params.get("SIM_WIND_DIR", 0.0))
    return {"k": k, "b_deg": b, "wind_en": (-spd * math.sin(frm), -spd * math.cos(frm))}


def run_case(case: str, out: Path) -> dict:
    from mavplan.jobs.calibrate import calibrate, navigation_yaml, read_flight_log

    t0 = time.monotonic()
    result, log = arduplane_flights.calibration_flight(out, case, dict(CASES[case]["params"]), CASES[case]["wind"])
    wall = time.monotonic() - t0
    cal = calibrate(read_flight_log(log))
    (out / f"{case}_nav.yaml").write_text(navigation_yaml(cal))
    d = cal.as_dict()
    e = expected(case)
    # b's truth is the heading error the autopilot dead-reckons with: its own yaw against the simulator's on
    # the legs (EKF3 corrects part of an injected declination error while it has fixes)
    logged = cal.logged_heading_bias_deg
    b_truth = logged if math.isfinite(logged) else e["b_deg"]
    rows = [("k (airspeed scale)", e["k"], cal.airspeed_scale.value, cal.airspeed_scale.se),
            ("b (heading bias, deg)", b_truth, cal.heading_bias_deg.value, cal.heading_bias_deg.se),
            ("wind east (m/s)", e["wind_en"][0], cal.wind_en_mps[0], cal.wind_se_mps),
            ("wind north (m/s)", e["wind_en"][1], cal.wind_en_mps[1], cal.wind_se_mps)]
    print(f"\n{case}: flight exit {result['exit']}, {wall:.0f} s wall; {len(cal.windows)} windows, "
          f"{len(cal.legs)} legs (headings {', '.join(str(round(g['heading_deg'])) for g in d['legs'])} deg), "
          f"residual {cal.residual_rms_mps:.3f} m/s")
    print(f"  b injected {e['b_deg']:+.2f} deg; the autopilot's own heading error on the legs (SIM yaw less "
          f"XKF1 yaw), b's truth: {logged:+.2f} deg")
    print(f"  {'quantity':<24}{'truth':>10}{'recovered':>11}{'SE':>9}{'|err|/SE':>10}  within {TOLERANCE_SE:g} SE")
    ok = True
    for name, want, got, se in rows:
        z = abs(got - want) / se if se > 0 else math.inf
        ok &= z <= TOLERANCE_SE
        print(f"  {name:<24}{want:>+10.4f}{got:>+11.4f}{se:>9.4f}{z:>10.2f}  {'yes' if z <= TOLERANCE_SE else 'NO'}")
    print(f"  navigation: {json.dumps(cal.navigation())}")
    return {"case": case, "ok": ok, "exit": result["exit"], "wall_s": round(wall, 1), "fit": d,
            "expected": e}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: " + ", ".join(CASES))
    ap.add_argument("--out", default=None, help="keep the logs and blocks here (default: a temp folder)")
    args = ap.parse_args(argv)
    why = arduplane.skip_reason()
    if why is not None:
        print(f"ArduPlane SITL cannot run here: {why}")
        return 1
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {unknown}: choose from {list(CASES)}")
    with tempfile.TemporaryDirectory(prefix="bench-calibrate-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        results = [run_case(c, out) for c in cases]  # one ArduPlane at a time
    print("\nsummary: " + ", ".join(f"{r['case']} {'ok' if r['ok'] else 'OUT OF TOLERANCE'}" for r in results))
    return 0 if all(r["ok"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
