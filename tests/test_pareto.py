"""The trade-off front: non-dominated, each point feasible at its own sigma, CLI outputs."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from mavplan.cli import main
from mavplan.model import ModelParams, rollout_trajectory
from mavplan.planners.pareto import ParetoPoint, non_dominated, pareto_front

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


@pytest.fixture(scope="module")
def front(two_towns):
    sc = two_towns
    return sc, pareto_front(sc, points=5)


def test_front_points_are_mutually_non_dominated(front):
    _, pts = front
    assert len(pts) >= 3
    for a in pts:
        for b in pts:
            if a is b:
                continue
            dominates = (a.arrival_time_s <= b.arrival_time_s and a.max_sigma_m <= b.max_sigma_m
                         and (a.arrival_time_s < b.arrival_time_s or a.max_sigma_m < b.max_sigma_m))
            assert not dominates
    times = [p.arrival_time_s for p in pts]
    sigmas = [p.max_sigma_m for p in pts]
    assert times == sorted(times) and sigmas == sorted(sigmas, reverse=True)


def test_each_point_is_feasible_at_its_own_sigma(front):
    sc, pts = front
    params = ModelParams.from_scenario(sc)
    for p in pts:
        at = dataclasses.replace(params, sigma_bound_m=p.max_sigma_m)
        traj = rollout_trajectory(at, p.waypoints_en)
        assert traj.feasible and traj.arrival_time_s == p.arrival_time_s
        assert p.lower_bound_s <= p.arrival_time_s
        # and not at a bound a hair tighter: the sigma reported is the path's true maximum
        assert not rollout_trajectory(dataclasses.replace(params, sigma_bound_m=0.999 * p.max_sigma_m),
                                      p.waypoints_en).feasible
    # the front spans the trade-off: the straight line (fastest) down to the scenario's bound and below
    assert pts[0].waypoints_en.shape[0] == 0
    assert pts[-1].max_sigma_m < sc.navigation.max_position_sigma_m


def test_non_dominated_filter_by_hand():
    def pt(t, s):
        return ParetoPoint(t, s, s, 0.0, np.zeros((0, 2)))

    got = non_dominated([pt(10, 5), pt(9, 7), pt(11, 5), pt(12, 3), pt(9, 7), pt(10, 8)])
    assert [(p.arrival_time_s, p.max_sigma_m) for p in got] == [(9, 7), (10, 5), (12, 3)]


def test_cli_json_csv_and_bad_extension(tmp_path, capsys):
    scen = str(MISSIONS / "latlon.yaml")
    out_json = tmp_path / "front.json"
    assert main(["pareto", scen, "--points", "3", "--json", "-o", str(out_json)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert isinstance(printed, list) and printed
    assert all({"arrival_time_s", "max_sigma_m"} <= set(d) for d in printed)
    assert json.loads(out_json.read_text()) == printed
    out_csv = tmp_path / "front.csv"
    assert main(["pareto", scen, "--points", "3", "-q", "-o", str(out_csv)]) == 0
    with out_csv.open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["max_sigma_m"]) for r in rows] == pytest.approx([d["max_sigma_m"] for d in printed], abs=1e-3)
    bad = tmp_path / "front.txt"
    assert main(["pareto", scen, "-o", str(bad)]) == 2
    assert not bad.exists() and "json or .csv" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["front.csv", "front.json"]
    assert main(["pareto", scen, "--points", "1"]) == 2
    assert main(["pareto", scen, "--seed", "-3", "--method", "hybrid"]) == 2
    assert main(["pareto", str(tmp_path / "missing.yaml")]) in (2, 5)
    err = capsys.readouterr().err
    assert "--points" in err and "--seed" in err and "Traceback" not in err
