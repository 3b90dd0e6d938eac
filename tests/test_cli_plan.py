"""`mavplan plan` end to end: files, --json, the human summary, exit codes, and
the trajectory CSV recomputed with an independent EKF written from docs/model.md."""

import contextlib
import csv
import io
import json
import math
import pathlib
import re

import numpy as np
import pytest

from mavplan.cli import main
from mavplan.formats import read_mission
from mavplan.mission.item import MAV_CMD_NAV_WAYPOINT
from mavplan.scenario.geo import LocalFrame
from mavplan.scenario.load import load_scenario

ROOT = pathlib.Path(__file__).resolve().parents[1]
TWO_TOWNS = str(ROOT / "missions" / "two_towns.yaml")
INFEASIBLE = str(ROOT / "missions" / "infeasible.yaml")


def run(capsys, *argv):
    code = main(["plan", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def two_towns_run(tmp_path_factory):
    """One --json run writing every output, shared by the tests below."""
    d = tmp_path_factory.mktemp("plan")
    paths = {ext: d / f"two_towns{ext}" for ext in (".waypoints", ".plan", ".csv")}



    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["plan", TWO_TOWNS, "-o", str(paths[".waypoints"]), "-o", str(paths[".plan"]),
                     "--trajectory", str(paths[".csv"]), "--json"])
    return code, out.getvalue(), err.getvalue(), paths


def test_json_has_the_required_fields_and_nothing_else_on_stdout(two_towns_run, two_towns):
    code, out, err, paths = two_towns_run
    assert code == 0 and err == ""
    d = json.loads(out)  # the whole of stdout is one object
    for key in ("arrival_time_s", "straight_line_time_s", "max_sigma_m", "bound_m", "feasible", "evaluations",
                "wall_s", "waypoints"):
        assert key in d
    assert d["feasible"] is True and d["max_sigma_m"] <= d["bound_m"] == 60.0
    assert d["arrival_time_s"] <= 1.15 * d["straight_line_time_s"]
    assert d["outputs"] == [str(paths[".waypoints"]), str(paths[".plan"])]
    assert d["trajectory_csv"] == str(paths[".csv"])
    sc = two_towns
    assert 1 <= len(d["waypoints"]) <= sc.planner.waypoints
    for w in d["waypoints"]:
        lat, lon = sc.origin.latlon_from_en(w["east_m"], w["north_m"])
        assert (w["lat_deg"], w["lon_deg"]) == pytest.approx((lat, lon), abs=1e-12)


def test_human_summary_prints_the_same_numbers_as_json(two_towns_run, capsys):
    d = json.loads(two_towns_run[1])
    code, out, err = run(capsys, TWO_TOWNS)
    assert code == 0 and err == ""
    num = r"([0-9.]+)"
    assert float(re.search(rf"arrival time\s+{num} s", out).group(1)) == pytest.approx(d["arrival_time_s"], abs=0.05)
    assert float(re.search(rf"straight-line time\s+{num} s", out).group(1)) == pytest.approx(
        d["straight_line_time_s"], abs=0.05)
    m = re.search(rf"max sigma\s+{num} m <= bound {num} m", out)
    assert float(m.group(1)) == pytest.approx(d["max_sigma_m"], abs=0.005)
    assert float(m.group(2)) == d["bound_m"]
    assert re.search(r"feasible\s+yes", out)
    assert int(re.search(r"evaluations\s+(\d+)", out).group(1)) == d["evaluations"]
    assert re.search(r"wall time\s+[0-9.]+ s", out)
    pct = float(re.search(r"\(([+-][0-9.]+)%\)", out).group(1))
    assert pct == pytest.approx((d["arrival_time_s"] / d["straight_line_time_s"] - 1) * 100, abs=0.05)


def test_mission_file_holds_the_planned_waypoints(two_towns_run):
    d = json.loads(two_towns_run[1])
    for ext in (".waypoints", ".plan"):
        items = read_mission(two_towns_run[3][ext])
        wps = [it for it in items if it.command == MAV_CMD_NAV_WAYPOINT and it.seq > 0]
        planned = wps[: len(d["waypoints"])]
        assert len(planned) == len(d["waypoints"])
        for it, w in zip(planned, d["waypoints"]):
            assert it.lat_deg == pytest.approx(w["lat_deg"], abs=1e-7)
            assert it.lon_deg == pytest.approx(w["lon_deg"], abs=1e-7)


def _fixes_and_ekf(rows, sc):
    """Recompute fixes and sigma from the CSV alone (docs/model.md's F, Q, H, R; Joseph update).

    The plan counts on fixes only `planner.coverage_margin_m` inside each tower's range.
    """
    nav = sc.navigation
    v, dt = sc.vehicle.speed_mps, nav.dt_s
    qv, qw = nav.speed_noise_m_per_sqrt_s**2, math.radians(nav.gyro_noise_deg_per_sqrt_s) ** 2
    P = np.diag([nav.initial_sigma_m**2, nav.initial_sigma_m**2, math.radians(nav.initial_heading_sigma_deg) ** 2])
    sigmas, fixes = [], []
    for t, row in enumerate(rows):
        e, n = float(row["east_m"]), float(row["north_m"])
        if t > 0:
            prev = rows[t - 1]
            pp = math.pi / 2 - math.radians(float(prev["heading_deg"]))
            F = np.array([[1, 0, -v * dt * math.sin(pp)], [0, 1, v * dt * math.cos(pp)], [0, 0, 1]])
            G = np.array([[math.cos(pp), 0], [math.sin(pp), 0], [0, 1]])
            P = F @ P @ F.T + G @ np.diag([qv, qw]) @ G.T * dt
        count = 0
        for tw in sc.towers:
            de, dn = tw.east_m - e, tw.north_m - n
            r = math.hypot(de, dn)
            if 1.0 <= r <= tw.range_m - sc.planner.coverage_margin_m:
                H = np.array([[-de / r, -dn / r, 0.0], [dn / r**2, -de / r**2, -1.0]])
                R = np.diag([tw.range_sigma_m**2, math.radians(tw.bearing_sigma_deg) ** 2])
                K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
                A = np.eye(3) - K @ H
                P = A @ P @ A.T + K @ R @ K.T
                count += 1
        fixes.append(count)
        sigmas.append(math.sqrt(np.linalg.eigvalsh(P[:2, :2])[-1]))
    return np.array(fixes), np.array(sigmas)


def test_trajectory_csv_recomputed_independently(two_towns_run, two_towns):
    d = json.loads(two_towns_run[1])
    sc = two_towns
    with open(two_towns_run[3][".csv"], newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert reader.fieldnames[:6] == ["t_s", "east_m", "north_m", "heading_deg", "sigma_m", "fixes"]
    assert {"lat_deg", "lon_deg"} <= set(reader.fieldnames)
    assert len(rows) == round(d["arrival_time_s"] / sc.navigation.dt_s) + 1
    t = np.array([float(r["t_s"]) for r in rows])
    np.testing.assert_allclose(np.diff(t), sc.navigation.dt_s)
    e = np.array([float(r["east_m"]) for r in rows])
    n = np.array([float(r["north_m"]) for r in rows])
    assert (e[0], n[0]) == (sc.start_east_m, sc.start_north_m)
    step = np.hypot(np.diff(e), np.diff(n))
    np.testing.assert_allclose(step, sc.vehicle.speed_mps * sc.navigation.dt_s, atol=1e-5)
    goal_d = np.hypot(e - sc.goal_east_m, n - sc.goal_north_m)
    assert goal_d[-1] <= sc.goal_radius_m < goal_d[:-1].min()
    sigma = np.array([float(r["sigma_m"]) for r in rows])
    assert sigma.max() <= sc.navigation.max_position_sigma_m
    assert sigma.max() == pytest.approx(d["max_sigma_m"], abs=1e-6)
    fixes, my_sigma = _fixes_and_ekf(rows, sc)
    np.testing.assert_array_equal(fixes, [int(r["fixes"]) for r in rows])
    np.testing.assert_allclose(my_sigma, sigma, rtol=1e-6, atol=1e-6)
    frame = LocalFrame(sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m)
    lat, lon = frame.latlon_from_en(e[::100], n[::100])
    np.testing.assert_allclose([float(r["lat_deg"]) for r in rows[::100]], lat, atol=2e-9)
    np.testing.assert_allclose([float(r["lon_deg"]) for r in rows[::100]], lon, atol=2e-9)


def test_infeasible_exits_4_with_the_best_sigma_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x.waypoints"
    csv_path = tmp_path / "x.csv"
    code, stdout, err = run(capsys, INFEASIBLE, "-o", out, "--trajectory", csv_path)
    assert code == 4
    m = re.search(r"no feasible path: best max sigma reached ([0-9.]+) m > bound 40\.00 m", err)
    assert m and float(m.group(1)) > 40.0
    assert err.count("\n") == 1 and "no file written" in err
    assert "INFEASIBLE" in stdout
    assert not out.exists() and not csv_path.exists()
    assert list(tmp_path.iterdir()) == []  # no temp files either


def test_allow_infeasible_writes_the_best_path_and_still_exits_4(tmp_path, capsys):
    out = tmp_path / "x.waypoints"
    code, stdout, err = run(capsys, INFEASIBLE, "-o", out, "--allow-infeasible", "--json")
    assert code == 4 and out.exists()
    d = json.loads(stdout)
    assert d["feasible"] is False and d["max_sigma_m"] > d["bound_m"] and d["outputs"] == [str(out)]
    assert "files written anyway" in err
    assert len(read_mission(out)) >= 4


def test_unknown_output_format_is_refused_before_planning(tmp_path, capsys):
    out = tmp_path / "x.docx"
    code, stdout, err = run(capsys, TWO_TOWNS, "-o", out)
    assert code == 2 and "cannot write '.docx'" in err and stdout == "" and not out.exists()


def test_unwritable_output_is_a_file_error(tmp_path, capsys):
    out = tmp_path / "missing-dir" / "x.waypoints"
    code, _, err = run(capsys, str(ROOT / "missions" / "latlon.yaml"), "-o", out)
    assert code == 5 and "cannot write" in err and not out.exists()


def test_seed_override_quiet_and_verbose(capsys):
    latlon = str(ROOT / "missions" / "latlon.yaml")
    code, out, err = run(capsys, latlon, "--seed", "7", "--json")
    assert code == 0 and json.loads(out)["seed"] == 7
    code, out, err = run(capsys, latlon, "-q")
    assert code == 0 and out == "" and err == ""
    code, out, err = run(capsys, latlon, "-v")
    assert code == 0 and re.search(r"W1\s+east\s+-?[0-9.]+ m", out)


def test_help_has_an_example(capsys):
    with pytest.raises(SystemExit) as info:
        main(["plan", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "mavplan plan missions/two_towns.yaml -o" in out and "--allow-infeasible" in out


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_goes_to_a_terminal_stderr_but_never_with_json(monkeypatch):
    latlon = str(ROOT / "missions" / "latlon.yaml")
    for flags, drawn in ((["--json"], False), ([], True)):
        out, err = io.StringIO(), _Tty()
        monkeypatch.setattr("sys.stderr", err)
        with contextlib.redirect_stdout(out):
            assert main(["plan", latlon, *flags]) == 0
        assert ("plan [" in err.getvalue()) == drawn, err.getvalue()
        assert "plan [" not in out.getvalue()
        if flags:
            json.loads(out.getvalue())


def test_trajectory_csv_without_an_origin_has_the_model_columns_only():
    from mavplan.formats.trajectory_csv import COLUMNS, trajectory_csv_text
    from mavplan.model import ModelParams, rollout_trajectory

    sc = load_scenario(str(ROOT / "missions" / "latlon.yaml"))
    tr = rollout_trajectory(ModelParams.from_scenario(sc), np.zeros((0, 2)))
    lines = trajectory_csv_text(tr).splitlines()
    assert lines[0] == ",".join(COLUMNS) and len(lines) == tr.n_rows + 1
    last = lines[-1].split(",")
    assert float(last[0]) == tr.t_s[-1] and int(last[5]) == tr.fixes[-1]
    assert float(last[4]) == pytest.approx(tr.sigma_m[-1], abs=1e-6)


@pytest.mark.parametrize("bad", ["-1", "x", str(2**63)])
def test_bad_seed_is_a_usage_error(capsys, bad):
    with pytest.raises(SystemExit) as info:
        main(["plan", TWO_TOWNS, f"--seed={bad}"])
    assert info.value.code == 2
    assert "--seed" in capsys.readouterr().err


def test_a_path_that_never_arrives_is_reported_as_such(tmp_path, capsys):
    text = pathlib.Path(ROOT / "missions" / "latlon.yaml").read_text()
    text = text.replace("  waypoints: 6\n", "  waypoints: 2\n  iterations: 3\n  max_time_s: 60\n")
    path = tmp_path / "short.yaml"
    path.write_text(text)
    code, out, err = run(capsys, path, "--json", "-o", tmp_path / "x.waypoints")
    d = json.loads(out)
    assert code == 4 and d["arrival_time_s"] is None and d["arrived"] is False and d["time_ratio"] is None
    assert "never reaches the goal ball" in err and not (tmp_path / "x.waypoints").exists()
    code, out, err = run(capsys, path)
    assert code == 4 and re.search(r"arrival time\s+never", out)


def test_a_final_loiter_outside_the_goal_ball_is_warned_of(tmp_path, capsys, two_towns_run):
    """ArduPlane flies the loiter item's radius widened by EAS2TAS^2: 140 m at two_towns' 920 m is a 155 m
    circle, outside the 150 m ball (the vehicle on it is never inside); the bundled 120 m (147 m flown) is
    inside, and PX4 flies the radius as given."""
    import yaml

    from mavplan.mission.build import eas2tas, flown_loiter_radius_m

    data = yaml.safe_load(pathlib.Path(TWO_TOWNS).read_text())
    data.setdefault("mission", {})["loiter_radius_m"] = 140.0
    path = tmp_path / "wide_loiter.yaml"
    path.write_text(yaml.safe_dump(data))
    code, out, err = run(capsys, path, "-q")
    assert code == 0 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mavplan: warning: ") and "wide_loiter.yaml" in lines[0]
    scenario = load_scenario(str(path))
    flown = flown_loiter_radius_m(scenario)
    assert flown == pytest.approx(140.0 * eas2tas(scenario) ** 2) and flown > 150.0
    assert f"{flown:.0f} m (140 m widened by EAS2TAS^2" in lines[0]
    assert "warning" not in two_towns_run[2]  # the bundled plan: 120 m, flown inside
    data["mission"]["autopilot"] = "px4"
    assert flown_loiter_radius_m(load_scenario_from(data, tmp_path)) == 140.0


def load_scenario_from(data: dict, folder: pathlib.Path):
    import yaml

    path = folder / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_scenario(str(path))
