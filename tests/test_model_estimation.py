"""The covariance kernels against filterpy's EKF, a closed form and EKF properties."""

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from mavplan.model import ModelParams, rollout_trajectory
from mavplan.model.estimation import (
    fix_jacobian,
    fix_measurement,
    fix_noise,
    fix_update,
    joseph_scalar_sym,
    predict_cov,
    process_jacobian,
    process_noise,
)

H_SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)


def make_params(**overrides) -> ModelParams:
    values = dict(
        speed_mps=18.0,
        max_turn_rate_rad_s=0.15,
        dt_s=1.0,
        heading_gain_per_s=1.0,
        carrot_distance_m=240.0,
        switch_radius_m=120.0,
        speed_psd_m2_per_s=0.25,
        gyro_psd_rad2_per_s=math.radians(0.05) ** 2,
        initial_sigma_m=5.0,
        initial_heading_sigma_rad=math.radians(2.0),
        towers=np.zeros((0, 5)),
        fix_interval_steps=1,
        start=np.array([0.0, 0.0, 0.3]),
        goal=np.array([8000.0, 3000.0]),
        goal_radius_m=150.0,
        max_steps=2000,
        sigma_bound_m=60.0,
    )
    values.update(overrides)
    return ModelParams(**values)


TOWERS = np.array(
    [
        [2500.0, 800.0, 2000.0, 15.0, math.radians(3.0)],
        [3000.0, 1500.0, 1800.0, 25.0, math.radians(1.0)],
        [6000.0, 2500.0, 2500.0, 8.0, math.radians(5.0)],
    ]
)


def spd(draw_values):
    """A random SPD 3x3 from a flat list of 9 numbers plus scales."""
    a = np.array(draw_values[:9]).reshape(3, 3)
    scales = np.array([50.0, 50.0, 0.05])
    return (a @ a.T + 0.1 * np.eye(3)) * np.outer(scales, scales)


matrices = st.lists(st.floats(-3, 3), min_size=9, max_size=9).map(spd)


def test_covariance_equals_filterpy_ekf_along_a_trajectory():
    params = make_params(towers=TOWERS)
    waypoints = np.array([[2800.0, 1600.0], [5200.0, 1200.0]])
    tr = rollout_trajectory(params, waypoints)
    assert tr.arrived and tr.fixes.sum() > 100 and (tr.fixes >= 2).sum() > 10

    ekf = ExtendedKalmanFilter(dim_x=3, dim_z=2)
    s0, sh = params.initial_sigma_m, params.initial_heading_sigma_rad
    ekf.P = np.diag([s0**2, s0**2, sh**2])
    v, dt = params.speed_mps, params.dt_s

    def h_jacobian(x, tower):
        de, dn = tower[0] - x[0, 0], tower[1] - x[1, 0]
        r = math.hypot(de, dn)
        return np.array([[-de / r, -dn / r, 0.0], [dn / r**2, -de / r**2, -1.0]])

    def hx(x, tower):
        de, dn = tower[0] - x[0, 0], tower[1] - x[1, 0]
        return np.array([[math.hypot(de, dn)], [math.atan2(dn, de) - x[2, 0]]])

    for t in range(tr.n_rows):
        state = np.array([[tr.east_m[t]], [tr.north_m[t]], [tr.psi_rad[t]]])
        if t > 0:
            psi = tr.psi_rad[t - 1]
            ekf.F = np.array([[1, 0, -v * dt * math.sin(psi)], [0, 1, v * dt * math.cos(psi)], [0, 0, 1.0]])
            g = np.array([[math.cos(psi), 0], [math.sin(psi), 0], [0, 1.0]])
            ekf.Q = g @ np.diag([params.speed_psd_m2_per_s, params.gyro_psd_rad2_per_s]) @ g.T * dt
            ekf.x = np.array([[tr.east_m[t - 1]], [tr.north_m[t - 1]], [psi]])
            ekf.predict()
        fixes = 0
        for tower in TOWERS:
            r = math.hypot(tower[0] - tr.east_m[t], tower[1] - tr.north_m[t])
            if 1.0 <= r <= tower[2]:
                ekf.x = state.copy()
                ekf.update(hx(state, tower), h_jacobian, hx, R=np.diag([tower[3] ** 2, tower[4] ** 2]),
                           args=(tower,), hx_args=(tower,))
                fixes += 1
        assert fixes == tr.fixes[t]
        scale = np.sqrt(np.diag(ekf.P))
        np.testing.assert_allclose(tr.covariance[t] / np.outer(scale, scale), ekf.P / np.outer(scale, scale),
                                   rtol=0, atol=1e-9)
        lam = np.linalg.eigvalsh(ekf.P[:2, :2])[-1]
        assert tr.sigma_m[t] == pytest.approx(math.sqrt(lam), rel=1e-9)


def test_straight_flight_without_towers_matches_closed_form():
    """psi = 0 along the east axis, u = 0: P has a closed form (sum of i^2 for the cross-track term)."""
    params = make_params(start=np.array([0.0, 0.0, 0.0]), goal=np.array([5000.0, 0.0]), goal_radius_m=100.0)
    tr = rollout_trajectory(params, np.zeros((0, 2)))
    v, dt = params.speed_mps, params.dt_s
    qv, qw = params.speed_psd_m2_per_s, params.gyro_psd_rad2_per_s
    s2, h2 = params.initial_sigma_m**2, params.initial_heading_sigma_rad**2
    b = v * dt
    k = np.arange(tr.n_rows, dtype=float)
    assert tr.n_rows - 1 == math.ceil((5000.0 - 100.0) / b)  # first row inside the goal ball
    np.testing.assert_array_equal(tr.psi_rad, 0.0)
    np.testing.assert_allclose(tr.east_m, k * b, rtol=1e-15, atol=1e-9)
    p00 = s2 + k * qv * dt
    p22 = h2 + k * qw * dt
    p12 = b * (k * h2 + qw * dt * k * (k - 1) / 2)
    p11 = s2 + b**2 * (h2 * k**2 + qw * dt * k * (k - 1) * (2 * k - 1) / 6)
    for got, want in ((tr.covariance[:, 0, 0], p00), (tr.covariance[:, 1, 1], p11),
                      (tr.covariance[:, 1, 2], p12), (tr.covariance[:, 2, 2], p22)):
        np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_array_equal(tr.covariance[:, 0, 1], 0.0)
    np.testing.assert_array_equal(tr.covariance[:, 0, 2], 0.0)
    np.testing.assert_allclose(tr.sigma_m, np.sqrt(np.maximum(p00, p11)), rtol=1e-12)


def test_matrix_builders_follow_model_md():
    psi, v, dt, qv, qw = 0.7, 20.0, 0.5, 0.3, 1e-5
    F = process_jacobian(psi, v, dt)
    np.testing.assert_allclose(F, [[1, 0, -v * dt * math.sin(psi)], [0, 1, v * dt * math.cos(psi)], [0, 0, 1]])
    g = np.array([[math.cos(psi), 0], [math.sin(psi), 0], [0, 1]])
    np.testing.assert_allclose(process_noise(psi, dt, qv, qw), g @ np.diag([qv, qw]) @ g.T * dt, rtol=1e-15)
    e, n, te, tn = 100.0, -50.0, 400.0, 350.0
    z = fix_measurement(e, n, psi, te, tn)
    assert z[0] == pytest.approx(500.0)
    assert z[1] == pytest.approx(math.atan2(400.0, 300.0) - psi)
    # H is the Jacobian of z: compare with central differences
    h = fix_jacobian(e, n, te, tn)
    eps = 1e-4
    for col, d in enumerate(np.eye(3) * eps):
        zp = fix_measurement(e + d[0], n + d[1], psi + d[2], te, tn)
        zm = fix_measurement(e - d[0], n - d[1], psi - d[2], te, tn)
        np.testing.assert_allclose(h[:, col], (zp - zm) / (2 * eps), rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(fix_noise(7.0, 0.5), np.diag([49.0, 0.25]))


@H_SETTINGS
@given(P=matrices, psi=st.floats(-math.pi, math.pi), v=st.floats(1, 100), dt=st.floats(0.05, 5))
def test_predict_equals_f_p_ft_plus_q(P, psi, v, dt):
    qv, qw = 0.3, 2e-6
    F = process_jacobian(psi, v, dt)
    want = F @ P @ F.T + process_noise(psi, dt, qv, qw)
    np.testing.assert_allclose(predict_cov(P, psi, v, dt, qv, qw), want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


@H_SETTINGS
@given(
    P=matrices,
    de=st.floats(-3000, 3000),
    dn=st.floats(-3000, 3000),
    range_sigma=st.floats(0.5, 100),
    bearing_sigma=st.floats(1e-3, 0.2),
)
def test_fix_update_is_the_joint_joseph_update_and_never_increases_the_trace(P, de, dn, range_sigma, bearing_sigma):
    if math.hypot(de, dn) < 1.0:
        de = 1.0
    e, n = 200.0, -300.0
    tower = np.array([e + de, n + dn, 1e9, range_sigma, bearing_sigma])
    got = fix_update(P, e, n, tower)
    H = fix_jacobian(e, n, tower[0], tower[1])
    R = fix_noise(range_sigma, bearing_sigma)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    A = np.eye(3) - K @ H
    want = A @ P @ A.T + K @ R @ K.T
    scale = np.sqrt(np.diag(want))
    np.testing.assert_allclose(got / np.outer(scale, scale), want / np.outer(scale, scale), atol=1e-9)
    assert np.trace(got) <= np.trace(P) * (1 + 1e-12)
    # R is diagonal: range then bearing as two scalar Joseph updates is the same update
    six = (P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2])
    six = joseph_scalar_sym(*six, *H[0], R[0, 0])
    six = joseph_scalar_sym(*six, *H[1], R[1, 1])
    seq = np.array(six)[[0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(3, 3)
    np.testing.assert_allclose(seq / np.outer(scale, scale), want / np.outer(scale, scale), atol=1e-9)
    # and it is still a covariance: symmetric, positive definite
    np.testing.assert_array_equal(got, got.T)
    np.linalg.cholesky(got)
    # a fix can only shrink P in the Loewner order: P - P+ is positive semi-definite
    assert np.linalg.eigvalsh(P - got).min() >= -1e-9 * np.abs(P).max()


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_towers=st.integers(0, 12),
    k=st.integers(0, 5),
    fix_interval=st.integers(1, 4),
    gain=st.floats(0.2, 5.0),
)
def test_covariance_stays_positive_definite_and_fixes_never_raise_the_trace(seed, n_towers, k, fix_interval, gain):
    rng = np.random.default_rng(seed)
    towers = np.column_stack(
        [
            rng.uniform(-1000, 9000, n_towers),
            rng.uniform(-2000, 5000, n_towers),
            rng.uniform(200, 3000, n_towers),
            rng.uniform(1, 50, n_towers),
            rng.uniform(1e-3, 0.1, n_towers),
        ]
    )
    params = make_params(towers=towers, fix_interval_steps=fix_interval, heading_gain_per_s=gain, max_steps=1500)
    tr = rollout_trajectory(params, rng.uniform([-1500, -2500], [9500, 5500], size=(k, 2)))
    cov = tr.covariance
    np.testing.assert_array_equal(cov, np.transpose(cov, (0, 2, 1)))
    assert np.all(np.linalg.eigvalsh(cov)[:, 0] > 0.0)
    # trace before the fixes of row t = trace of the prediction from row t-1
    v, dt = params.speed_mps, params.dt_s
    for t in np.flatnonzero(tr.fixes[1:]) + 1:
        prior = predict_cov(cov[t - 1], tr.psi_rad[t - 1], v, dt, params.speed_psd_m2_per_s, params.gyro_psd_rad2_per_s)
        assert np.trace(cov[t]) <= np.trace(prior) * (1 + 1e-12)
    # and the rows without a fix are the bare prediction
    for t in np.flatnonzero(tr.fixes[1:] == 0)[:50] + 1:
        prior = predict_cov(cov[t - 1], tr.psi_rad[t - 1], v, dt, params.speed_psd_m2_per_s, params.gyro_psd_rad2_per_s)
        np.testing.assert_allclose(cov[t], prior, rtol=1e-14, atol=1e-14 * np.abs(prior).max())
