"""The plan without GPS on the real autopilot: every bundled scenario flown GPS-denied by ArduPlane SITL.

    python benchmarks/bench_denied.py [--only two_towns] [--cases calm,wind] [--jobs 2] \
        [--json rows.json] [--figure docs/denied.png]

For each feasible scenario in missions/ and each case (calm; wind 5 m/s from
65 deg, planned in and set in SITL, with the bound raised to 100 m where the
scenario's own cannot be met, as benchmarks/bench_autopilot.py does), it
plans the scenario, uploads the mission to a fresh ArduPlane loaded with
missions/arduplane-gps-denied.parm, and flies it with ``mavplan fly
--tower-fixes`` (`testkit.arduplane_flights.fly_denied`, the driver of
tests/test_arduplane_denied.py): ArduPlane's only
position aiding is the scenario's tower fixes, sent as GPS_INPUT from the
simulator's truth.  two_towns is also flown on its straight line (no
waypoint: the mission the planner would have given without the bound),
under the same conditions, side by side.

It prints, per flight: planned and flown time, the true miss at the
autopilot's believed arrival, the true error (truth against ArduPlane's
GLOBAL_POSITION_INT) p50/p95/max, the share of the flight over 3 x the
plan's sigma(t) and the largest ratio, ArduPlane's own sigma (its DataFlash
XKV1) and the fixes sent / withheld.  With ``--figure`` it draws two_towns'
planned and straight flights (calm): truth, estimate and plan on the map,
error against sigma over time.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from testkit import arduplane, arduplane_flights

REPO = Path(__file__).resolve().parents[1]
FLIGHT_WALL_S = 3600.0  # wall seconds a flight may take: a loaded host slows the SITL down


def straight_mission(scenario_path: Path) -> Path:
    """The scenario's straight line S -> G as a mission (no waypoint), beside its plan."""
    import numpy as np

    from mavplan.formats import write_mission
    from mavplan.mission.build import mission_items
    from mavplan.scenario.load import load_scenario

    out = scenario_path.with_name(scenario_path.stem + "_straight.waypoints")
    write_mission(out, mission_items(load_scenario(scenario_path), np.zeros((0, 2))))
    return out


def run_case(src: Path, case: str, mission: str, tmp: Path) -> dict:
    from mavplan.scenario.load import load_scenario

    row: dict = {"scenario": src.stem, "case": case, "mission": mission}
    path = arduplane_flights.bundled_copy(src, tmp / f"{mission}", case, None)
    rc, wps, summary = arduplane_flights.plan(path)
    if rc == 4 and case == "wind":
        path = arduplane_flights.bundled_copy(src, tmp / f"{mission}", case, arduplane_flights.WIND_BOUND_M)
        rc, wps, summary = arduplane_flights.plan(path)
        row["bound_raised_to_m"] = arduplane_flights.WIND_BOUND_M
    if rc != 0:
        row["skipped"] = f"mavplan plan exit {rc}"
        return row
    if mission == "straight":
        wps = straight_mission(path)
    sc = load_scenario(path)
    home = arduplane_flights.scenario_home(sc)
    t0 = time.monotonic()
    r = arduplane.run_driver(arduplane_flights.__file__, "fly_denied",
                             {"scenario_path": str(path), "waypoints_path": str(wps),
                              "wind": arduplane_flights.WIND if case == "wind" else None, "flight_wall_s": FLIGHT_WALL_S,
                              "track": True},
                             timeout_s=FLIGHT_WALL_S + 240, home=home, defaults=(str(arduplane.GPS_DENIED_PARM),))
    row["wall_s"] = round(time.monotonic() - t0, 1)
    row.update(exit=r["exit"], report=r["report"], gps_fix_rows_outside_coverage=r.get("gps_fix_rows_outside_coverage"),
               track_csv=r.get("track_csv"), scenario_path=str(path))
    return row


def table(rows) -> str:
    head = (f"{'scenario':12} {'case':5} {'mission':8} {'exit':>4} {'plan s':>7} {'flown s':>7} {'miss m':>7} "
            f"{'p50 m':>6} {'p95 m':>6} {'max m':>6} {'>3sig':>6} {'max x':>6} {'AP sig':>6} {'fixes':>5} "
            f"{'withh':>5}")
    out = [head]
    for r in rows:
        rep = r.get("report")
        if not rep:
            out.append(f"{r['scenario']:12} {r['case']:5} {r['mission']:8} {r.get('skipped') or r.get('exit')}")
            continue
        e, v, f, a = rep["true_error_m"], rep["vs_plan_sigma"], rep["fixes"], rep.get("autopilot") or {}
        out.append(f"{r['scenario']:12} {r['case']:5} {r['mission']:8} {r['exit']:4d} {rep['planned_time_s']:7.0f} "
                   f"{rep['flight_time_s']:7.0f} {rep['true_miss_m']:7.1f} {e['p50']:6.1f} {e['p95']:6.1f} "
                   f"{e['max']:6.1f} {100 * v['share_over']['3']:5.1f}% {v['max_ratio']:6.1f} "
                   f"{a.get('sigma_max_m', float('nan')):6.1f} {f['sent_in_flight']:5d} {f['withheld_too_coarse']:5d}")
    return "\n".join(out)


def figure(rows, path: Path) -> None:
    """two_towns calm: planned and straight flights side by side (map; error against sigma over time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from mavplan.scenario.load import load_scenario

    pick = {r["mission"]: r for r in rows if r["scenario"] == "two_towns" and r["case"] == "calm" and r.get("track_csv")}
    if not pick:
        return
    fig, axes = plt.subplots(2, len(pick), figsize=(7 * len(pick), 10), squeeze=False)
    for col, name in enumerate(sorted(pick, key=lambda k: k != "plan")):
        r = pick[name]
        sc = load_scenario(r["scenario_path"])
        d = np.genfromtxt(io.StringIO(r["track_csv"]), delimiter=",", names=True)
        ax = axes[0, col]
        for t in sc.towers:
            ax.add_patch(plt.Circle((t.east_m / 1000, t.north_m / 1000), t.range_m / 1000, color="#0072B2", alpha=0.1))
            ax.plot(t.east_m / 1000, t.north_m / 1000, "^", color="#0072B2", ms=5)
        ax.plot(d["true_east_m"] / 1000, d["true_north_m"] / 1000, color="#009E73", lw=1.5, label="truth (SIMSTATE)")
        ax.plot(d["est_east_m"] / 1000, d["est_north_m"] / 1000, color="#D55E00", lw=1.0, ls="--",
                label="ArduPlane's estimate")
        ax.plot(sc.goal_east_m / 1000, sc.goal_north_m / 1000, "o", color="#CC79A7", ms=8, label="G")
        ax.set_aspect("equal")
        ax.set_xlabel("east [km]")
        ax.set_ylabel("north [km]")
        rep = r["report"]
        ax.set_title(f"two_towns, {name}: true miss {rep['true_miss_m']:.0f} m, error p95 "
                     f"{rep['true_error_m']['p95']:.0f} m")
        ax.legend(loc="upper left", fontsize=8)
        ax = axes[1, col]
        t = d["t_s"] / 60.0
        ax.plot(t, d["error_m"], color="#D55E00", lw=1.0, label="true error")
        ax.plot(t, d["plan_sigma_m"], color="#000000", lw=1.2, label="plan's sigma(t)")
        ax.plot(t, 3 * d["plan_sigma_m"], color="#000000", lw=0.8, ls=":", label="3 x plan's sigma")
        if np.isfinite(d["autopilot_sigma_m"]).any():
            ax.plot(t, d["autopilot_sigma_m"], color="#0072B2", lw=1.0, label="ArduPlane's own sigma (XKV1)")
        ax.axhline(rep["bound_m"], color="#C00000", lw=0.8, ls="--", label=f"bound {rep['bound_m']:g} m")
        ax.set_xlabel("time since the start of the mission [min]")
        ax.set_ylabel("[m]")
        ax.set_yscale("log")
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated scenario stems (default: all in missions/)")
    ap.add_argument("--cases", default="calm,wind")
    ap.add_argument("--jobs", type=int, default=2, help="flights at once (one ArduPlane each)")
    ap.add_argument("--json", default=None, help="write the rows here too")
    ap.add_argument("--figure", default=None, help="draw two_towns' planned and straight flights here (.png)")
    a = ap.parse_args(argv)
    why = arduplane.skip_reason()
    if why:
        print(f"bench_denied: cannot run ArduPlane SITL: {why}", file=sys.stderr)
        return 1
    names = a.only.split(",") if a.only else sorted(p.stem for p in (REPO / "missions").glob("*.yaml")
                                                    if p.stem != "infeasible")
    jobs = [(n, c, m) for n in names for c in a.cases.split(",") for m in (("plan", "straight") if n == "two_towns"
                                                                          else ("plan",))]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-denied-") as tmp, ThreadPoolExecutor(a.jobs) as pool:
        for sub in {m for _, _, m in jobs}:
            (Path(tmp) / sub).mkdir()
        futures = [pool.submit(run_case, REPO / "missions" / f"{n}.yaml", c, m, Path(tmp)) for n, c, m in jobs]
        for f in futures:
            row = f.result()
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k not in ("track_csv", "report")}), flush=True)
        if a.figure:  # while the scenario copies still exist
            figure(rows, Path(a.figure))
    print()
    print(table(rows))
    if a.json:
        Path(a.json).write_text(json.dumps([{k: v for k, v in r.items() if k != "track_csv"} for r in rows], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
