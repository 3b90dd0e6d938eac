"""A plain-Python rollout of the model (docs/model.md), written for clarity: the tests' oracle.

It shares no code with the compiled kernels (only the `Trajectory` value
type): guidance (both laws: the carrot law and ArduPlane's L1 law, written
again from the docstring of `mavplan.model.l1_guidance`), the climb-out
point, the wind, Euler step, covariance predict and the joint 2-D Joseph
fix update (and the gps_input fix: the towers of a step as one isotropic
position fix) are written out again from docs/model.md's text with the `math`
module and small numpy matrices.  It is ~300x slower than `rollout_batch`.
"""

from __future__ import annotations

import math

import numpy as np

from .augmented import AUTOPILOT_VELOCITY_RELAX_S, AugmentedLayout
from .params import FIX_GPS_INPUT, ModelParams
from .rollout import Trajectory, check_waypoints

MIN_FIX_DISTANCE_M = 1.0  # no fix closer than this to a tower (docs/model.md, "Estimator (EKF)")
GRAVITY_MPS2 = 9.80665


def wrap(angle_rad: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    w = math.remainder(angle_rad, 2.0 * math.pi)  # in [-pi, pi], exact
    return w + 2.0 * math.pi if w <= -math.pi else w


class _PathGuidance:
    """Follower of the polyline S, [T], W1..WK, G with a memory of the active segment (carrot or L1)."""

    def __init__(self, points: list[tuple[float, float]], accept: list[float], climb_pt: int, params: ModelParams):
        self.points = points
        self.accept = accept
        self.climb_pt = climb_pt
        self.lengths = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(points, points[1:])]
        # arc length at each vertex, used to place the carrot
        self.arc = [0.0]
        for length in self.lengths:
            self.arc.append(self.arc[-1] + length)
        self.last_segment = len(points) - 2
        self.segment = 0
        self.params = params
        self.xtrack_i = 0.0  # the L1 law's memory
        self.last_nu = 0.0

    def _projection(self, e: float, n: float) -> float:
        (ax, ay), (bx, by) = self.points[self.segment], self.points[self.segment + 1]
        length = self.lengths[self.segment]
        if length == 0.0:
            return 0.0
        s = ((e - ax) * (bx - ax) + (n - ay) * (by - ay)) / length
        return min(max(s, 0.0), length)

    def _point_at_arc(self, arc_m: float) -> tuple[float, float]:
        """Point at arc length `arc_m` from S, on segments >= the active one, clamped at G and at T."""
        i = self.segment
        while i < self.last_segment and arc_m > self.arc[i + 1] and i + 1 != self.climb_pt:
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
            if s >= self.lengths[self.segment] or math.hypot(e - bx, n - by) <= self.accept[self.segment + 1]:
                self.segment += 1
                s = self._projection(e, n)
            else:
                break
        ve = p.speed_mps * math.cos(psi) + p.wind_e_mps
        vn = p.speed_mps * math.sin(psi) + p.wind_n_mps
        if p.guidance_law == 1:
            u = self._l1(e, n, psi, ve, vn)
        else:
            course = psi if (p.wind_e_mps == 0.0 and p.wind_n_mps == 0.0) else math.atan2(vn, ve)
            ce, cn = self._point_at_arc(self.arc[self.segment] + s + p.carrot_distance_m)
            u = p.heading_gain_per_s * wrap(math.atan2(cn - n, ce - e) - course)
        return min(max(u, -p.max_turn_rate_rad_s), p.max_turn_rate_rad_s)

    def _l1(self, e: float, n: float, psi: float, ve: float, vn: float) -> float:
        """ArduPlane's L1 law (mavplan.model.l1_guidance's docstring), in vectors; returns u [rad/s]."""
        p = self.params
        b = np.array(self.points[self.segment + 1])
        pos = np.array([e, n])
        a = pos.copy() if self.segment == self.climb_pt else np.array(self.points[self.segment])
        vel = np.array([ve, vn])
        speed = float(np.linalg.norm(vel))
        if speed < 0.1:
            speed = 0.1
            vel = speed * np.array([math.cos(psi), math.sin(psi)])
        l1 = p.navl1_period_s * p.navl1_damping * speed / math.pi

        def cross(a2: np.ndarray, b2: np.ndarray) -> float:
            return float(a2[0] * b2[1] - a2[1] * b2[0])

        def angle_from_velocity(direction: np.ndarray) -> float:
            """Angle from the velocity to `direction`, positive clockwise (to the right)."""
            if float(np.linalg.norm(direction)) <= 0.0:
                return 0.0
            return -math.atan2(cross(vel, direction), float(vel @ direction))

        track = b - a
        ab = float(np.linalg.norm(track))
        if ab < 1e-6:
            track = b - pos
            if float(np.linalg.norm(track)) < 1e-6:
                track = np.array([math.cos(psi), math.sin(psi)])
        track = track / float(np.linalg.norm(track))
        rel = pos - a
        xtrack = cross(track, rel)  # left of A -> B positive
        along = float(rel @ track)
        dist_a = float(np.linalg.norm(rel))
        if dist_a > l1 and along / max(dist_a, 1.0) < -0.7071:
            nu = angle_from_velocity(a - pos)
        elif along > ab + 3.0 * speed:
            nu = angle_from_velocity(b - pos)
        else:
            nu2 = angle_from_velocity(track)
            nu1 = math.asin(min(max(xtrack / max(l1, 0.1), -0.7071), 0.7071))
            if p.navl1_xtrack_i <= 0.0:
                self.xtrack_i = 0.0
            elif abs(nu1) < math.radians(5.0):
                self.xtrack_i = min(max(self.xtrack_i + nu1 * p.navl1_xtrack_i * p.dt_s, -0.1), 0.1)
            nu = nu1 + self.xtrack_i + nu2
        if abs(nu) > 0.9 * math.pi and abs(self.last_nu) > 0.9 * math.pi and nu * self.last_nu < 0.0:
            bearing_b = math.atan2(b[1] - n, b[0] - e)
            if abs(wrap(bearing_b - psi)) > math.radians(120.0):
                nu = self.last_nu
        self.last_nu = nu
        nu = min(max(nu, -0.5 * math.pi), 0.5 * math.pi)
        lateral = 4.0 * p.navl1_damping**2 * speed**2 / l1 * math.sin(nu)
        bank = min(max(math.atan(lateral / GRAVITY_MPS2), -p.roll_limit_rad), p.roll_limit_rad)
        return -GRAVITY_MPS2 * math.tan(bank) / max(p.speed_mps, 1.0)


def _predict(P: np.ndarray, psi: float, p: ModelParams) -> np.ndarray:
    vdt = p.speed_mps * p.dt_s
    F = np.array([[1.0, 0.0, -vdt * math.sin(psi)], [0.0, 1.0, vdt * math.cos(psi)], [0.0, 0.0, 1.0]])
    G = np.array([[math.cos(psi), 0.0], [math.sin(psi), 0.0], [0.0, 1.0]])
    Q = G @ np.diag([p.speed_psd_m2_per_s, p.gyro_psd_rad2_per_s]) @ G.T * p.dt_s
    Q[:2, :2] += p.wind_psd_m2_per_s * p.dt_s * np.eye(2)  # the wind's uncertainty moves the position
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


def augmented_matrices(p: ModelParams, layout: AugmentedLayout, psi: float) -> tuple[np.ndarray, np.ndarray]:
    """F, Q (n, n) of the augmented model at heading `psi`, written from docs/model.md with numpy."""
    vdt = p.speed_mps * p.dt_s
    c, s = math.cos(psi), math.sin(psi)
    n = layout.n_state
    F = np.eye(n)
    F[:2, 2] = vdt * np.array([-s, c])  # d(e, n)/d psi
    if layout.i_wind >= 0:  # d(e, n)/d b = dt I
        F[:2, layout.i_wind:layout.i_wind + 2] += p.dt_s * np.eye(2)
    if layout.i_scale >= 0:  # k v (cos psi, sin psi)
        F[:2, layout.i_scale] = vdt * np.array([c, s])
    if layout.i_bias >= 0:  # a heading error: the same column as psi's
        F[:2, layout.i_bias] = vdt * np.array([-s, c])
    if layout.i_vel >= 0:  # the autopilot's velocity error u moves the position: dt I
        F[:2, layout.i_vel:layout.i_vel + 2] += p.dt_s * np.eye(2)
    G = np.zeros((n, 2))
    G[:3] = [[c, 0.0], [s, 0.0], [0.0, 1.0]]
    Q = G @ np.diag([p.speed_psd_m2_per_s, p.gyro_psd_rad2_per_s]) @ G.T * p.dt_s
    Q[:2, :2] += p.wind_psd_m2_per_s * p.dt_s * np.eye(2)
    if layout.i_wind >= 0:
        Q[layout.i_wind:layout.i_wind + 2, layout.i_wind:layout.i_wind + 2] += \
            p.wind_error_psd_m2_per_s3 * p.dt_s * np.eye(2)
    return F, Q


def augmented_fix(P: np.ndarray, e: float, n: float, tower: np.ndarray, layout: AugmentedLayout) -> np.ndarray:
    """The augmented Joseph fix: H with -1 in the heading bias' bearing column, consider rows of K zeroed."""
    de, dn = tower[0] - e, tower[1] - n
    r = math.hypot(de, dn)
    H = np.zeros((2, layout.n_state))
    H[:, :3] = [[-de / r, -dn / r, 0.0], [dn / r**2, -de / r**2, -1.0]]
    if layout.i_bias >= 0:
        H[1, layout.i_bias] = -1.0
    R = np.diag([tower[3] ** 2, tower[4] ** 2])
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    K[np.asarray(layout.estimated) == 0] = 0.0  # consider states: never corrected
    A = np.eye(layout.n_state) - K @ H
    P = A @ P @ A.T + K @ R @ K.T
    return 0.5 * (P + P.T)


def converted_fix_covariance(e: float, n: float, tower: np.ndarray) -> np.ndarray:
    """One tower's position fix seen from (e, n): the unbiased converted measurement's covariance (2, 2)
    [m^2] at the noise-free range r and absolute bearing b (docs/model.md "Tower fixes: what the
    autopilot fuses"), with lam = exp(-sb^2 / 2)::

        C = k u u^T + m (I + lam^4 [[cos 2b, sin 2b], [sin 2b, -cos 2b]]),  u = (cos b, sin b)
        k = (lam^-2 - 2) r^2,  m = (r^2 + sr^2) / 2
    """
    de, dn = tower[0] - e, tower[1] - n
    r, b = math.hypot(de, dn), math.atan2(dn, de)
    sr, sb = tower[3], tower[4]
    lam = math.exp(-0.5 * sb * sb)
    u = np.array([math.cos(b), math.sin(b)])
    k = (lam**-2 - 2.0) * r * r
    m = 0.5 * (r * r + sr * sr)
    turn = np.array([[math.cos(2 * b), math.sin(2 * b)], [math.sin(2 * b), -math.cos(2 * b)]])
    return k * np.outer(u, u) + m * (np.eye(2) + lam**4 * turn)


def gps_input_fix(P: np.ndarray, e: float, n: float, fused: list[np.ndarray], max_accuracy_m: float,
                  estimated: np.ndarray, autopilot_belief: np.ndarray | None = None, i_vel: int = -1
                  ) -> tuple[np.ndarray, bool, np.ndarray | None]:
    """The gps_input fix of the towers in `fused` (rows of ModelParams.towers): their converted covariances
    fused by information sum, ``C = (sum C_j^-1)^-1``, ``a = sqrt(lambda_max(C))``; withheld (P unchanged,
    False) when a > max_accuracy_m, else the Joseph update with ``H = [I_2, 0]``, ``R = a^2 I_2`` and
    the consider rows of K (``estimated == 0``) zeroed; with `autopilot_belief` (the autopilot's own
    position-velocity covariance B (2, 2), per axis) K's position rows are ``B00 / (B00 + a^2) I_2`` and,
    with ``i_vel >= 0``, the rows of its velocity error u ``B01 / (B00 + a^2) I_2``.
    Returns P, applied, B after the fix."""
    Y = sum(np.linalg.inv(converted_fix_covariance(e, n, tower)) for tower in fused)
    a2 = float(np.linalg.eigvalsh(np.linalg.inv(Y))[-1])
    if math.sqrt(a2) > max_accuracy_m:
        return P, False, autopilot_belief
    H = np.zeros((2, P.shape[0]))
    H[0, 0] = H[1, 1] = 1.0
    R = a2 * np.eye(2)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    K[estimated == 0] = 0.0
    if autopilot_belief is not None:  # the autopilot weighs the fix by its own belief B: its Kalman gain
        h = np.array([[1.0, 0.0]])
        kb = autopilot_belief @ h.T / (h @ autopilot_belief @ h.T + a2)
        K[:2, :] = kb[0, 0] * np.eye(2)
        if i_vel >= 0:
            K[i_vel:i_vel + 2, :] = kb[1, 0] * np.eye(2)
        autopilot_belief = (np.eye(2) - kb @ h) @ autopilot_belief
    A = np.eye(P.shape[0]) - K @ H
    P = A @ P @ A.T + K @ R @ K.T
    return 0.5 * (P + P.T), True, autopilot_belief


def augmented_initial(p: ModelParams, layout: AugmentedLayout) -> np.ndarray:
    """P0 of the augmented model."""
    d = np.zeros(layout.n_state)
    d[:3] = [p.initial_sigma_m**2, p.initial_sigma_m**2, p.initial_heading_sigma_rad**2]
    if layout.i_wind >= 0:
        d[layout.i_wind:layout.i_wind + 2] = p.wind_error_sigma_mps**2
    if layout.i_scale >= 0:
        d[layout.i_scale] = p.airspeed_scale_sigma**2
    if layout.i_bias >= 0:
        d[layout.i_bias] = p.heading_bias_sigma_rad**2
    return np.diag(d)


def _sigma(P: np.ndarray) -> float:
    return math.sqrt(max(np.linalg.eigvalsh(P[:2, :2])[-1], 0.0))


def reference_rollout(params: ModelParams, waypoints_en: np.ndarray) -> Trajectory:
    """Fly S, [T], W1..WK, G (waypoints_en (K, 2) [m]) step by step in plain Python."""
    p = params
    w = check_waypoints(waypoints_en, 2)
    points = [(float(p.start[0]), float(p.start[1]))]
    climb_pt = -1
    if p.climb_out.shape[0] == 2:  # the climb-out point T: fixed, right after S, switched at its finish line
        points.append((float(p.climb_out[0]), float(p.climb_out[1])))
        climb_pt = 1
    points += [(float(a), float(b)) for a, b in w]
    points.append((float(p.goal[0]), float(p.goal[1])))
    accept = [0.0] + [p.switch_radius_m] * (len(points) - 2) + [p.goal_radius_m]
    if climb_pt > 0:
        accept[climb_pt] = 0.0
    guidance = _PathGuidance(points, accept, climb_pt, p)
    towers = [np.asarray(row) for row in p.towers]
    last_fix_step: list[int | None] = [None] * len(towers)

    e, n, psi = float(p.start[0]), float(p.start[1]), float(p.start[2])
    layout = AugmentedLayout.of(p) if p.runs_augmented else None
    # the autopilot's own position variance when it weighs its fixes by it, else None (the optimal gain)
    belief = np.diag([p.initial_sigma_m**2, 0.0]) if p.has_autopilot_gain else None
    qv, dt = p.autopilot_velocity_psd_m2_per_s3, p.dt_s
    F_b = np.array([[1.0, dt], [0.0, 1.0]])  # its constant-velocity model, velocity a random walk of density qv
    Q_b = qv * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    P0 = np.diag([p.initial_sigma_m**2, p.initial_sigma_m**2, p.initial_heading_sigma_rad**2])
    P = P0 if layout is None else augmented_initial(p, layout)
    gps_input = p.fix_source == FIX_GPS_INPUT
    estimated = np.ones(3, dtype=np.int8) if layout is None else np.asarray(layout.estimated)
    i_vel = -1 if layout is None else layout.i_vel
    relax = math.exp(-dt / AUTOPILOT_VELOCITY_RELAX_S)  # u over a step of a gap
    last_position_fix = -p.fix_interval_steps
    rows: dict[str, list] = {k: [] for k in ("e", "n", "psi", "sigma", "fixes", "segment", "cov")}
    arrival_step: int | None = None
    u = 0.0  # the turn rate guidance sets at every row; flown from row 1 on
    for t in range(p.max_steps + 1):
        if t > 0:
            # step t-1 -> t: guidance and covariance at the state at t-1, then Euler
            gap = t - 1 - last_position_fix >= p.fix_interval_steps  # u relaxes, the belief is held
            if layout is None:
                P = _predict(P, psi, p)
            else:
                F, Q = augmented_matrices(p, layout, psi)
                P = F @ P @ F.T + Q
                if i_vel >= 0 and gap:  # u relaxes
                    D = np.eye(layout.n_state)
                    D[i_vel, i_vel] = D[i_vel + 1, i_vel + 1] = relax
                    P = D @ P @ D
            if belief is not None:
                belief = F_b @ belief @ F_b.T + Q_b
                if gap and 0.0 < p.autopilot_hold_var_m2 < belief[0, 0]:  # held, the velocity known
                    belief = np.diag([p.autopilot_hold_var_m2, 0.0])
            ve = p.speed_mps * math.cos(psi) + p.wind_e_mps  # ground velocity: airspeed along psi plus the wind
            vn = p.speed_mps * math.sin(psi) + p.wind_n_mps
            e, n, psi = e + ve * p.dt_s, n + vn * p.dt_s, wrap(psi + u * p.dt_s)
        fixes = 0
        fused = []  # gps_input: the towers measured at this step
        for j, tower in enumerate(towers):
            r = math.hypot(tower[0] - e, tower[1] - n)
            last = last_fix_step[j]
            spaced = last is None or t - last >= p.fix_interval_steps
            if MIN_FIX_DISTANCE_M <= r <= tower[2] and spaced:
                if gps_input:
                    fused.append(tower)
                else:
                    P = _joseph_fix(P, e, n, tower) if layout is None else augmented_fix(P, e, n, tower, layout)
                    fixes += 1
                last_fix_step[j] = t
        if fused:
            P, applied, belief = gps_input_fix(P, e, n, fused, p.max_fix_accuracy_m, estimated, belief, i_vel)
            fixes = len(fused) if applied else 0
            if applied:
                last_position_fix = t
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
        covariance=np.array(rows["cov"])[:, :3, :3],
        full_covariance=None if layout is None else np.array(rows["cov"]),
        arrived=arrived,
        arrival_time_s=arrival_step * p.dt_s if arrival_step is not None else math.inf,
        max_sigma_m=max_sigma,
        feasible=arrived and max_sigma <= p.sigma_bound_m,
    )
