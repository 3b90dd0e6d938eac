"""Falsification of the quality certificate: small scenarios that stress it, and a hard search for flights.

`scenario_data(draw)` builds a scenario dict from a `Draw` (hypothesis in tests/test_falsify.py,
a seeded numpy generator in benchmarks/bench_falsify.py), drawn to include what the argument of
`mavplan.planners.bounds` must survive: S or G inside one or several discs, overlapping discs,
towers at S or G, P0 above or below the bound (with fixes at S that bring it back under),
coverage margins, thinned fixes, coarse steps, no gyro noise, a known wind, either guidance
law, bounds around the edge of feasibility.

`contradictions(scenario)` searches hard for feasible flights - every planner method, and an
optimiser of its own (scipy's differential evolution over K waypoints on the same rollout,
max sigma over the bound as a penalty) - and returns every disagreement with the certificate:
a feasible flight that arrives before the certified lower bound, a feasible flight where the
certificate says no flight is feasible, or a plan printed with a certificate it contradicts.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import differential_evolution

from mavplan.model import ModelParams, rollout_batch
from mavplan.planners import plan_scenario
from mavplan.planners.bounds import lower_bound
from mavplan.scenario.load import scenario_from_dict

METHODS = ("pso", "graph", "hybrid")
TOWER_KINDS = ("covers_s", "covers_g", "covers_both", "at_s", "at_g", "near_line", "overlap_prev", "anywhere")


class RngDraw:
    """`Draw` from a numpy Generator."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def uniform(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def integer(self, lo: int, hi: int) -> int:
        return int(self.rng.integers(lo, hi + 1))

    def choice(self, options):
        return options[int(self.rng.integers(0, len(options)))]


def _tower(draw, kind: str, s, g, prev) -> dict:
    sg = np.asarray(g) - np.asarray(s)
    length = float(np.hypot(*sg))
    if kind == "covers_s":
        c = np.asarray(s) + draw.uniform(0.0, 0.9) * draw.uniform(500.0, 6000.0) * _unit(draw)
        r = float(np.hypot(*(c - s))) + draw.uniform(50.0, 4000.0)
    elif kind == "covers_g":
        c = np.asarray(g) + draw.uniform(0.0, 0.9) * draw.uniform(500.0, 6000.0) * _unit(draw)
        r = float(np.hypot(*(c - g))) + draw.uniform(50.0, 4000.0)
    elif kind == "covers_both":
        c = np.asarray(s) + draw.uniform(0.2, 0.8) * sg + draw.uniform(-0.5, 0.5) * length * _unit(draw)
        r = max(float(np.hypot(*(c - s))), float(np.hypot(*(c - g)))) + draw.uniform(10.0, 3000.0)
    elif kind == "at_s":
        c = np.asarray(s) + draw.choice((0.0, 0.5, 3.0)) * _unit(draw)
        r = draw.uniform(300.0, 6000.0)
    elif kind == "at_g":
        c = np.asarray(g) + draw.choice((0.0, 0.5, 3.0)) * _unit(draw)
        r = draw.uniform(300.0, 6000.0)
    elif kind == "near_line":
        c = np.asarray(s) + draw.uniform(-0.1, 1.1) * sg + draw.uniform(-3000.0, 3000.0) * _unit(draw)
        r = draw.uniform(300.0, 5000.0)
    elif kind == "overlap_prev" and prev is not None:
        pc = np.array([prev["east_m"], prev["north_m"]])
        c = pc + draw.uniform(0.2, 1.8) * prev["range_m"] * _unit(draw)
        r = draw.uniform(300.0, 5000.0)
    else:
        c = np.asarray(s) + draw.uniform(-0.3, 1.3) * sg + draw.uniform(-0.6, 0.6) * length * _unit(draw)
        r = draw.uniform(300.0, 5000.0)
    return {"east_m": round(float(c[0]), 3), "north_m": round(float(c[1]), 3), "range_m": round(float(r), 3),
            "range_sigma_m": round(draw.uniform(3.0, 30.0), 3), "bearing_sigma_deg": round(draw.uniform(0.5, 5.0), 3)}


def _unit(draw) -> np.ndarray:
    a = draw.uniform(0.0, 2.0 * math.pi)
    return np.array([math.cos(a), math.sin(a)])


def scenario_data(draw) -> dict:
    """A small scenario dict (see the module doc); the bound is set last, around the straight line's sigma."""
    length = draw.uniform(1500.0, 9000.0)
    bearing = draw.uniform(0.0, 2.0 * math.pi)
    s = np.array([0.0, 0.0])
    g = length * np.array([math.cos(bearing), math.sin(bearing)])
    towers = []
    prev = None
    for i in range(draw.integer(0, 4)):
        t = _tower(draw, draw.choice(TOWER_KINDS), s, g, prev)
        t["id"] = f"T{i}"
        towers.append(t)
        prev = t
    speed = draw.choice((12.0, 20.0, 35.0))
    dt = draw.choice((1.0, 1.0, 0.5, 2.0, 5.0))
    nav = {
        "dt_s": dt,
        "initial_sigma_m": round(draw.uniform(1.0, 80.0), 3),
        "initial_heading_sigma_deg": round(draw.uniform(0.2, 5.0), 3),
        "speed_noise_m_per_sqrt_s": round(draw.choice((0.0, 0.5, 1.0)), 3),
        "gyro_noise_deg_per_sqrt_s": round(draw.choice((0.0, 0.02, 0.05, 0.1, 0.3)), 4),
        "max_position_sigma_m": 100.0,  # set below
    }
    if draw.choice((False, False, True)):
        nav["fix_interval_s"] = dt * draw.integer(1, 5)
    data = {
        "name": "falsify",
        "origin": {"lat": 12.0, "lon": 77.0},
        "start": {"east_m": 0.0, "north_m": 0.0, "heading_deg": round(draw.uniform(0.0, 360.0), 2)},
        "goal": {"east_m": round(float(g[0]), 3), "north_m": round(float(g[1]), 3),
                 "radius_m": round(draw.uniform(30.0, min(400.0, 0.4 * length)), 3)},
        "vehicle": {"speed_mps": speed, "min_turn_radius_m": round(draw.uniform(40.0, 250.0), 3)},
        "navigation": nav,
        "towers": towers,
        "planner": {"waypoints": 3, "particles": 16, "iterations": 12, "seed": draw.integer(0, 1000),
                    "coverage_margin_m": draw.choice((0.0, 0.0, round(draw.uniform(0.0, 1500.0), 3)))},
    }
    if draw.choice((False, False, True)):  # a known wind, up to 0.6 of the airspeed
        data["wind"] = {"speed_mps": round(draw.uniform(0.5, 0.6 * speed), 3),
                        "from_deg": round(draw.uniform(0.0, 360.0), 2)}
    if draw.choice((False, False, True)):
        data["guidance"] = {"law": "l1"}
    if draw.choice((False, True)):  # airborne at S: no climb-out leg
        data["mission"] = {"takeoff": False}
    sc = scenario_from_dict(data, "falsify.yaml")
    params = ModelParams.from_scenario(sc)
    straight = float(rollout_batch(params, np.zeros((1, 0, 2))).max_sigma_m[0])
    # around the straight line's sigma: where a wrong certificate would show
    bound = max(0.05, straight * draw.uniform(0.3, 1.3))
    data["navigation"]["max_position_sigma_m"] = round(bound, 4)
    # P0 above or below the bound (the fixes at S may bring it back under)
    if draw.choice((False, True)):
        data["navigation"]["initial_sigma_m"] = round(bound * draw.uniform(0.3, 3.0), 4)
    return data


def _search_box(params: ModelParams):
    s = params.start[:2]
    g = params.goal
    pts = np.vstack([s, g, params.towers[:, :2]]) if params.n_towers else np.vstack([s, g])
    lo = pts.min(axis=0) - 3000.0
    hi = pts.max(axis=0) + 3000.0
    return lo, hi


def evolve(params: ModelParams, k: int, *, seed: int, maxiter: int = 40, popsize: int = 12):
    """Differential evolution over k waypoints: the earliest feasible arrival it finds (inf if none)."""
    lo, hi = _search_box(params)
    bounds = [(float(lo[i % 2]), float(hi[i % 2])) for i in range(2 * k)]
    bound_m = params.sigma_bound_m
    t_max = params.max_steps * params.dt_s
    best = {"t": math.inf, "w": None}

    def cost(x):  # vectorized: x (2k, P)
        w = np.ascontiguousarray(x.T.reshape(-1, k, 2))
        b = rollout_batch(params, w)
        arr = np.where(np.isfinite(b.arrival_time_s), b.arrival_time_s, 2.0 * t_max + 1.0)
        over = np.maximum(0.0, b.max_sigma_m - bound_m) / bound_m
        c = np.where(b.feasible, arr, 2.0 * t_max + 1.0 + 1000.0 * over)
        if b.feasible.any():
            i = int(np.argmin(np.where(b.feasible, b.arrival_time_s, np.inf)))
            if b.arrival_time_s[i] < best["t"]:
                best["t"], best["w"] = float(b.arrival_time_s[i]), w[i].copy()
        return c

    # seeds: the straight line's points and tower centres, so that feasible regions are found
    rng = np.random.default_rng(seed)
    pop = rng.uniform([b[0] for b in bounds], [b[1] for b in bounds], (popsize * 2 * k, 2 * k))
    anchors = [params.start[:2] + f * (params.goal - params.start[:2]) for f in np.linspace(0.1, 0.9, k)]
    pop[0] = np.concatenate(anchors)
    for j in range(min(params.n_towers, pop.shape[0] - 1)):
        pop[j + 1] = np.tile(params.towers[j, :2], k)
    pop = np.clip(pop, [b[0] for b in bounds], [b[1] for b in bounds])
    differential_evolution(cost, bounds, maxiter=maxiter, init=pop, seed=seed, vectorized=True,
                           updating="deferred", polish=False, tol=0.0)
    return best["t"], best["w"]


def contradictions(data: dict, *, de_iterations: int = 40, methods=METHODS) -> list[str]:
    """Every disagreement between the certificate and a feasible flight found (module doc)."""
    sc = scenario_from_dict(data, "falsify.yaml")
    params = ModelParams.from_scenario(sc)
    lb = lower_bound(params)
    found = []
    out = []
    straight = rollout_batch(params, np.zeros((1, 0, 2)))
    if straight.feasible[0]:
        found.append(("straight", float(straight.arrival_time_s[0])))
    for method in methods:
        sub = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, method=method))
        res = plan_scenario(sub)
        if res.feasible:
            found.append((method, float(res.arrival_time_s)))
            # what the plan prints: never a certificate that its own flight contradicts
            if res.lower_bound_s is not None and not math.isfinite(res.lower_bound_s):
                out.append(f"{method}: feasible plan printed as certified infeasible")
            if res.lower_bound_s is not None and res.arrival_time_s < res.lower_bound_s:
                out.append(f"{method}: plan arrives at {res.arrival_time_s} s, printed lower bound {res.lower_bound_s} s")
            if res.gap is not None and res.gap < 0.0:
                out.append(f"{method}: negative optimality gap {res.gap}")
    for k in (1, 2):
        t, _ = evolve(params, k, seed=int(data["planner"]["seed"]) + k, maxiter=de_iterations)
        if math.isfinite(t):
            found.append((f"de{k}", t))
    for who, t in found:
        if lb.infeasible:
            out.append(f"{who}: feasible flight arriving at {t} s, certified infeasible")
        elif t < lb.time_s:
            out.append(f"{who}: feasible flight arriving at {t} s before the lower bound {lb.time_s} s")
    return out
