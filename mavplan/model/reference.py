"""A plain-Python rollout of the model (docs/model.md), written for clarity: the tests' oracle.

It shares no code with the compiled kernels (only the `Trajectory` value
type): guidance, Euler step, covariance predict and the joint 2-D Joseph
fix update are written out again from docs/model.md's text with the `math`
module and small numpy matrices.  It is ~300x slower than `rollout_batch`.
"""

from __future__ import annotations

import math

import numpy as np

from .params import ModelParams
from .rollout import Trajectory, check_waypoints

MIN_FIX_DISTANCE_M = 1.0  # no fix closer than this to a tower (docs/model.md, "Estimator (EKF)")


def wrap(angle_rad: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    w = math.remainder(angle_rad, 2.0 * math.pi)  # in [-pi, pi], exact
    return w + 2.0 * math.pi if w <= -math.pi else w


class _CarrotGuidance:
    """Rabbit-carrot follower of the polyline S, W1..WK, G with a memory of the active segment."""

    def __init__(self, points: list[tuple[float, float]], params: ModelParams):
        self.points = points
        self.lengths = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(points, points[1:])]
        # arc length at each vertex, used to place the carrot
        self.arc = [0.0]
        for length in self.lengths:
            self.arc.append(self.arc[-1] + length)
        self.last_segment = len(points) - 2
        self.segment = 0
        self.params = params

    def _projection(self, e: float, n: float) -> float:
        (ax, ay), (bx, by) = self.points[self.segment], self.points[self.segment + 1]
        length = self.lengths[self.segment]
        if length == 0.0:
            return 0.0
        s = ((e - ax) * (bx - ax) + (n - ay) * (by - ay)) / length
        return min(max(s, 0.0), length)

    def _point_at_arc(self, arc_m: float) -> tuple[float, float]:
        """Point at arc length `arc_m` from S, on segments >= the active one, clamped at G."""
        i = self.segment
        while i < self.last_segment and arc_m > self.arc[i + 1]:
            i += 1
        length = self.lengths[i]
        into = arc_m - self.arc[i]
        if into >= length:
            return self.points[i + 1]
        (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
        f = into / length
        return ax + f * (bx - ax), ay + f * (by - ay)

    def turn_rate(self, e: float, n: float, psi: float) -> float:
        p = self.params
        s = self._projection(e, n)
        while self.segment < self.last_segment:
            bx, by = self.points[self.segment + 1]
            if s >= self.lengths[self.segment] or math.hypot(e - bx, n - by) <= p.switch_radius_m:
                self.segment += 1
                s = self._projection(e, n)
            else:
                break
        ce, cn = self._point_at_arc(self.arc[self.segment] + s + p.carrot_distance_m)
        psi_d = math.atan2(cn - n, ce - e)
        u = p.heading_gain_per_s * wrap(psi_d - psi)
        return min(max(u, -p.max_turn_rate_rad_s), p.max_turn_rate_rad_s)


def _predict(P: np.ndarray, psi: float, p: ModelParams) -> np.ndarray:
    vdt = p.speed_mps * p.dt_s
    F = np.array([[1.0, 0.0, -vdt * math.sin(psi)], [0.0, 1.0, vdt * math.cos(psi)], [0.0, 0.0, 1.0]])
    G = np.array([[math.cos(psi), 0.0], [math.sin(psi), 0.0], [0.0, 1.0]])
    Q = G @ np.diag([p.speed_psd_m2_per_s, p.gyro_psd_rad2_per_s]) @ G.T * p.dt_s
    return F @ P @ F.T + Q


def _joseph_fix(P: np.ndarray, e: float, n: float, tower: np.ndarray) -> np.ndarray:
    de, dn = tower[0] - e, tower[1] - n
    r = math.hypot(de, dn)
    H = np.array([[-de / r, -dn / r, 0.0], [dn / r**2, -de / r**2, -1.0]])
    R = np.diag([tower[3] ** 2, tower[4] ** 2])
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    A = np.eye(3) - K @ H
    P = A @ P @ A.T + K @ R @ K.T
    return 0.5 * (P + P.T)


def _sigma(P: np.ndarray) -> float:
    return math.sqrt(max(np.linalg.eigvalsh(P[:2, :2])[-1], 0.0))


def reference_rollout(params: ModelParams, waypoints_en: np.ndarray) -> Trajectory:
    """Fly S, W1..WK, G (waypoints_en (K, 2) [m]) step by step in plain Python."""
    p = params
    w = check_waypoints(waypoints_en, 2)
    points = [(float(p.start[0]), float(p.start[1]))] + [(float(a), float(b)) for a, b in w]
    points.append((float(p.goal[0]), float(p.goal[1])))
    guidance = _CarrotGuidance(points, p)
    towers = [np.asarray(row) for row in p.towers]
    last_fix_step: list[int | None] = [None] * len(towers)

    e, n, psi = float(p.start[0]), float(p.start[1]), float(p.start[2])
    P = np.diag([p.initial_sigma_m**2, p.initial_sigma_m**2, p.initial_heading_sigma_rad**2])
    rows: dict[str, list] = {k: [] for k in ("e", "n", "psi", "sigma", "fixes", "segment", "cov")}
    arrival_step: int | None = None
    u = 0.0  # the turn rate guidance sets at every row; flown from row 1 on
    for t in range(p.max_steps + 1):
        if t > 0:
            # step t-1 -> t: guidance and covariance at the state at t-1, then Euler
            P = _predict(P, psi, p)
            e, n, psi = e + p.speed_mps * p.dt_s * math.cos(psi), n + p.speed_mps * p.dt_s * math.sin(psi), wrap(
                psi + u * p.dt_s
            )
        fixes = 0
        for j, tower in enumerate(towers):
            r = math.hypot(tower[0] - e, tower[1] - n)
            last = last_fix_step[j]
            spaced = last is None or t - last >= p.fix_interval_steps
            if MIN_FIX_DISTANCE_M <= r <= tower[2] and spaced:
                P = _joseph_fix(P, e, n, tower)
                last_fix_step[j] = t
                fixes += 1
        u = guidance.turn_rate(e, n, psi)
        for key, value in zip(rows, (e, n, psi, _sigma(P), fixes, guidance.segment, P.copy())):
            rows[key].append(value)
        if math.hypot(e - p.goal[0], n - p.goal[1]) <= p.goal_radius_m:
            arrival_step = t
            break

    sigma = np.array(rows["sigma"])
    arrived = arrival_step is not None
    max_sigma = float(sigma.max())
    return Trajectory(
        t_s=np.arange(len(sigma)) * p.dt_s,
        east_m=np.array(rows["e"]),
        north_m=np.array(rows["n"]),
        psi_rad=np.array(rows["psi"]),
        sigma_m=sigma,
        fixes=np.array(rows["fixes"], dtype=np.int64),
        segment=np.array(rows["segment"], dtype=np.int64),
        covariance=np.array(rows["cov"]),
        arrived=arrived,
        arrival_time_s=arrival_step * p.dt_s if arrival_step is not None else math.inf,
        max_sigma_m=max_sigma,
        feasible=arrived and max_sigma <= p.sigma_bound_m,
    )
