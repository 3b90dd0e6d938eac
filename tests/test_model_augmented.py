"""The augmented EKF kernels (mavplan.model.augmented) against filterpy, the numpy reference and the 3-state kernel."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from mavplan.model import augmented as aug
from mavplan.model.estimation import fix_update_sym, predict_sym
from mavplan.model.params import ModelParams
from mavplan.model.reference import augmented_fix, augmented_initial, augmented_matrices

TOWER = np.array([900.0, -400.0, 3000.0, 15.0, math.radians(3.0)])


def _params(**kw) -> ModelParams:
    base = dict(speed_mps=18.0, max_turn_rate_rad_s=0.15, dt_s=1.0, heading_gain_per_s=1.0, carrot_distance_m=240.0,
                switch_radius_m=120.0, speed_psd_m2_per_s=0.25, gyro_psd_rad2_per_s=math.radians(0.05) ** 2,
                initial_sigma_m=5.0, initial_heading_sigma_rad=math.radians(2.0), towers=TOWER[None],
                fix_interval_steps=1, start=np.zeros(3), goal=np.array([5000.0, 0.0]), goal_radius_m=150.0,
                max_steps=1000, sigma_bound_m=60.0, wind_psd_m2_per_s=0.01)
    base.update(kw)
    return ModelParams(**base)


FULL = dict(wind_error_sigma_mps=1.2, wind_error_psd_m2_per_s3=0.02**2, airspeed_scale_sigma=0.05,
            heading_bias_sigma_rad=math.radians(3.0))


def _kernel_matrices(p, layout, psi):
    n = layout.n_state
    F, Q = np.empty((n, n)), np.empty((n, n))
    aug.process_jacobian(F, math.cos(psi), math.sin(psi), p.speed_mps, p.dt_s, layout.i_wind, layout.i_scale,
                         layout.i_bias, layout.i_vel)
    aug.process_noise(Q, math.cos(psi), math.sin(psi), p.dt_s, p.speed_psd_m2_per_s, p.gyro_psd_rad2_per_s,
                      p.wind_psd_m2_per_s, p.wind_error_psd_m2_per_s3, layout.i_wind)
    return F, Q


def _random_spd(rng, n):
    a = rng.standard_normal((n, n))
    return a @ a.T + n * np.eye(n)


@pytest.mark.parametrize("keys", [FULL, dict(wind_error_sigma_mps=1.0), dict(airspeed_scale_sigma=0.05),
                                  dict(heading_bias_sigma_rad=0.05), dict(wind_error_psd_m2_per_s3=1e-3)])
def test_the_layout_carries_only_the_states_whose_sigma_is_nonzero(keys):
    p = _params(**keys)
    layout = aug.AugmentedLayout.of(p)
    want = 3 + 2 * (layout.i_wind >= 0) + (layout.i_scale >= 0) + (layout.i_bias >= 0)
    assert layout.n_state == want > 3
    assert (layout.i_wind >= 0) == (p.wind_error_sigma_mps > 0 or p.wind_error_psd_m2_per_s3 > 0)
    assert (layout.i_scale >= 0) == (p.airspeed_scale_sigma > 0) and (layout.i_bias >= 0) == (p.heading_bias_sigma_rad > 0)
    assert list(layout.estimated[:3]) == [1, 1, 1]
    assert list(layout.estimated[3:]) == [0] * (layout.n_state - 3)  # consider states: never corrected


@pytest.mark.parametrize("psi", [0.3, -2.0, 1.7])
def test_the_kernel_matrices_are_the_documented_ones(psi):
    p = _params(**FULL)
    layout = aug.AugmentedLayout.of(p)
    F, Q = _kernel_matrices(p, layout, psi)
    F_ref, Q_ref = augmented_matrices(p, layout, psi)
    np.testing.assert_allclose(F, F_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(Q, Q_ref, rtol=0, atol=1e-15)
    P0 = np.empty((7, 7))
    aug.initial_covariance(P0, p.initial_sigma_m, p.initial_heading_sigma_rad, p.wind_error_sigma_mps,
                           p.airspeed_scale_sigma, p.heading_bias_sigma_rad, layout.i_wind, layout.i_scale,
                           layout.i_bias)
    np.testing.assert_array_equal(P0, augmented_initial(p, layout))


@pytest.mark.parametrize("seed", range(5))
def test_predict_and_fix_equal_filterpy_to_1e_9(seed):
    """Every state estimated (no consider rows): filterpy's KalmanFilter with the same F, Q, H, R (Joseph form)."""
    rng = np.random.default_rng(seed)
    p = _params(**FULL)
    layout = aug.AugmentedLayout(7, 3, 5, 6, np.ones(7, dtype=np.int8))
    P = _random_spd(rng, 7) * 10.0
    psi = float(rng.uniform(-math.pi, math.pi))
    F, Q = _kernel_matrices(p, layout, psi)
    kf = KalmanFilter(dim_x=7, dim_z=2)
    kf.x, kf.P, kf.F, kf.Q = np.zeros(7), P.copy(), F, Q
    kf.predict()
    ws = aug.Workspace.of(7)
    Pk = P.copy()
    aug.predict_cov(Pk, F, Q, ws.fp)
    np.testing.assert_allclose(Pk, kf.P, rtol=1e-9, atol=0)
    e, n = float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500))
    H = np.empty((2, 7))
    aug.fix_jacobian(H, e, n, TOWER[0], TOWER[1], layout.i_bias)
    R = np.diag([TOWER[3] ** 2, TOWER[4] ** 2])
    kf.update(np.zeros(2), R=R, H=H)
    aug.joseph_update(Pk, H, R, layout.estimated, ws.g, ws.k, ws.w, ws.s)
    np.testing.assert_allclose(Pk, kf.P, rtol=1e-9, atol=1e-9 * np.max(np.abs(kf.P)))
    assert np.array_equal(Pk, Pk.T)


@pytest.mark.parametrize("seed", range(5))
def test_consider_states_are_never_corrected_and_equal_the_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    p = _params(**FULL)
    layout = aug.AugmentedLayout.of(p)
    P = _random_spd(rng, 7)
    e, n = float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500))
    H = np.empty((2, 7))
    aug.fix_jacobian(H, e, n, TOWER[0], TOWER[1], layout.i_bias)
    ws = aug.Workspace.of(7)
    Pk = P.copy()
    aug.joseph_update(Pk, H, np.diag([TOWER[3] ** 2, TOWER[4] ** 2]), layout.estimated, ws.g, ws.k, ws.w, ws.s)
    np.testing.assert_allclose(Pk, augmented_fix(P, e, n, TOWER, layout), rtol=1e-9, atol=1e-12)
    for i in range(3, 7):
        assert Pk[i, i] == pytest.approx(P[i, i], rel=1e-12)
    assert np.all(np.linalg.eigvalsh(Pk) > 0)


def test_with_every_new_sigma_zero_the_position_covariance_is_the_three_state_kernels():
    """The whole 7-state layout with zero sigmas flies the 3-state covariance (turns, fixes, gaps)."""
    p = _params()
    layout = aug.AugmentedLayout(7, 3, 5, 6, np.array([1, 1, 1, 1, 1, 0, 0], dtype=np.int8))
    P = np.zeros((7, 7))
    aug.initial_covariance(P, p.initial_sigma_m, p.initial_heading_sigma_rad, 0.0, 0.0, 0.0, 3, 5, 6)
    sym = (P[0, 0], 0.0, 0.0, P[1, 1], 0.0, P[2, 2])
    ws = aug.Workspace.of(7)
    H = np.empty((2, 7))
    R = np.diag([TOWER[3] ** 2, TOWER[4] ** 2])
    e, n = -600.0, 300.0
    for t in range(200):
        psi = 0.01 * t
        F, Q = _kernel_matrices(p, layout, psi)
        Q[0, 0] -= p.wind_psd_m2_per_s * p.dt_s  # predict_sym has no known-wind noise: the rollout adds it
        Q[1, 1] -= p.wind_psd_m2_per_s * p.dt_s
        aug.predict_cov(P, F, Q, ws.fp)
        sym = predict_sym(*sym, psi, p.speed_mps, p.dt_s, p.speed_psd_m2_per_s, p.gyro_psd_rad2_per_s)
        e += 18.0 * math.cos(psi)
        n += 18.0 * math.sin(psi)
        if t % 50 < 20:
            aug.fix_jacobian(H, e, n, TOWER[0], TOWER[1], layout.i_bias)
            aug.joseph_update(P, H, R, layout.estimated, ws.g, ws.k, ws.w, ws.s)
            sym = fix_update_sym(*sym, e, n, TOWER[0], TOWER[1], TOWER[3], TOWER[4])
        want = np.array([[sym[0], sym[1], sym[2]], [sym[1], sym[3], sym[4]], [sym[2], sym[4], sym[5]]])
        np.testing.assert_allclose(P[:3, :3], want, rtol=1e-10, atol=1e-13)
        assert np.all(P[3:, :] == 0.0) and np.all(P[:, 3:] == 0.0)
    assert aug.position_sigma(P) == pytest.approx(math.sqrt(np.linalg.eigvalsh(P[:2, :2])[-1]), rel=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_the_lead_rows_predict_is_the_generic_one(seed):
    """F moves only the position rows: `predict_cov_lead` equals the dense `predict_cov` (any layout)."""
    rng = np.random.default_rng(seed)
    keys = [FULL, dict(wind_error_sigma_mps=1.0), dict(airspeed_scale_sigma=0.05, heading_bias_sigma_rad=0.05)]
    p = _params(**keys[seed % 3])
    layout = aug.AugmentedLayout.of(p)
    n = layout.n_state
    F, Q = _kernel_matrices(p, layout, float(rng.uniform(-3, 3)))
    P = _random_spd(rng, n)
    ws = aug.Workspace.of(n)
    a, b = P.copy(), P.copy()
    aug.predict_cov(a, F, Q, ws.fp)
    aug.predict_cov_lead(b, F, Q, aug.N_MOVING_ROWS, ws.fp, ws.col)
    np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13 * np.abs(a).max())
    assert np.array_equal(b, b.T)
