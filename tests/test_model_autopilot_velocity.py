"""The autopilot's own velocity (docs/model.md "The autopilot's own velocity"): with its own gain, the
autopilot's velocity follows the fixes too (the belief's velocity gain on the state u) and relaxes to
its dead reckoning in a gap.  Checked against a plain numpy Monte Carlo of a constant-velocity filter
with those gains (nothing of the project's code but the scenario), and the gap's relaxation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scenario_dicts import BASE  # tests/scenario_dicts.py

from mavplan.model.augmented import AUTOPILOT_VELOCITY_RELAX_S, AugmentedLayout
from mavplan.model.covariance import covariance_along_states
from mavplan.model.params import ModelParams
from mavplan.scenario.load import scenario_from_dict

NOISE = 0.53  # m/s/sqrt(s): what calibrate fitted on ArduPlane 4.7 SITL (docs/calibrate.md)
TOWER_E, TOWER_N = 6000.0, 1500.0


def _hover_params() -> ModelParams:
    """gps_input fixes weighed by the autopilot's belief, and no other error source: no speed or gyro noise,
    heading known (1e-9 rad), no airframe source.  The vehicle's error is then the fixes' noise through the
    autopilot's gains alone."""
    data = {**BASE, "navigation": {"fixes": "gps_input", "autopilot_velocity_noise_mps_per_sqrt_s": NOISE,
                                   "initial_sigma_m": 5.0}}
    p = ModelParams.from_scenario(scenario_from_dict(data, "s.yaml"), coverage_margin_m=0.0)
    return dataclasses.replace(p, speed_psd_m2_per_s=0.0, gyro_psd_rad2_per_s=0.0, initial_heading_sigma_rad=1e-9)


def _states(n_rows: int, e: float, n: float) -> np.ndarray:
    return np.column_stack([np.full(n_rows, e), np.full(n_rows, n), np.zeros(n_rows)])


def _monte_carlo(a2: float, q: float, dt: float, steps: int, sigma0: float, runs: int, seed: int):
    """Per axis: the truth at rest at 0; the autopilot's estimate p, v, its belief B a constant-velocity
    Kalman filter with velocity random walk q, fed a fix z = N(0, a2) every step (the first at row 0,
    before any motion).  Returns the variance of p and v after each row's fix over `runs` runs."""
    rng = np.random.default_rng(seed)
    p = rng.normal(0.0, sigma0, runs)
    v = np.zeros(runs)
    B = np.diag([sigma0**2, 0.0])
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Qb = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    var_p, var_v = [], []
    for t in range(steps):
        if t > 0:
            p = p + v * dt
            B = F @ B @ F.T + Qb
        z = rng.normal(0.0, math.sqrt(a2), runs)
        k = B[:, 0] / (B[0, 0] + a2)  # the belief's Kalman gain on a position fix
        innovation = z - p
        p = p + k[0] * innovation
        v = v + k[1] * innovation
        B = B - np.outer(k, B[0, :])
        var_p.append(np.var(p))
        var_v.append(np.var(v))
    return np.array(var_p), np.array(var_v)


def test_the_velocity_error_is_that_of_a_constant_velocity_filter_with_the_belief_gains():
    """Hovering at one point in a tower's coverage (one fix a step of a fixed accuracy), the model's
    position and velocity-error variances are those of a plain Monte Carlo of the autopilot's filter."""
    p = _hover_params()
    lay = AugmentedLayout.of(p)
    assert lay.i_vel >= 0 and lay.estimated[lay.i_vel] == 0 and lay.estimated[lay.i_vel + 1] == 0
    e, n = TOWER_E - 1500.0, TOWER_N
    steps = 80
    track = covariance_along_states(p, _states(steps, e, n))
    assert np.all(track.fixes > 0)
    P = track.full_covariance
    # the step's fix accuracy: the model's own (one tower, its converted covariance's largest eigenvalue)
    a2 = float(np.linalg.eigvalsh(_converted(p, e, n))[-1])
    var_p, var_v = _monte_carlo(a2, p.autopilot_velocity_psd_m2_per_s3, p.dt_s, steps, p.initial_sigma_m,
                                runs=40_000, seed=11)
    i = lay.i_vel
    for rows in (slice(5, 15), slice(60, 80)):
        np.testing.assert_allclose(P[rows, i, i], var_v[rows], rtol=0.04)
        np.testing.assert_allclose(P[rows, i + 1, i + 1], var_v[rows], rtol=0.04)
        np.testing.assert_allclose(P[rows, 0, 0], var_p[rows], rtol=0.04)
    assert var_v[-1] > 0.05  # the velocity follows the fixes: not a negligible term
    # without the velocity state the same filter's position error would be the fixes' white part only
    g = P[-1, 0, 0]
    assert g > 1.05 * _white_position_variance(p, a2)


def _converted(p: ModelParams, e: float, n: float) -> np.ndarray:
    from mavplan.model.reference import converted_fix_covariance

    return converted_fix_covariance(e, n, np.asarray(p.towers[0]))


def _white_position_variance(p: ModelParams, a2: float) -> float:
    """The steady position variance of the filter whose velocity never moves: gain g on white noise,
    g a2 / (2 - g), with g the belief's steady position gain."""
    B = np.diag([p.initial_sigma_m**2, 0.0])
    dt, q = p.dt_s, p.autopilot_velocity_psd_m2_per_s3
    F = np.array([[1.0, dt], [0.0, 1.0]])
    g = 0.0
    for _ in range(500):
        B = F @ B @ F.T + q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        k = B[:, 0] / (B[0, 0] + a2)
        g = k[0]
        B = B - np.outer(k, B[0, :])
    return g * a2 / (2.0 - g)


def test_the_velocity_error_relaxes_in_a_gap():
    """Out of coverage the autopilot's velocity error decays to its dead reckoning's: u's variance by
    exp(-2 dt / tau) a step, its covariance with the position by exp(-dt / tau), and it no longer grows."""
    p = _hover_params()
    i = AugmentedLayout.of(p).i_vel
    covered, gap = 40, 12
    far_e = TOWER_E + 20_000.0  # out of every tower's range
    states = np.vstack([_states(covered, TOWER_E - 1500.0, TOWER_N), _states(gap, far_e, TOWER_N)])
    track = covariance_along_states(p, states)
    assert np.all(track.fixes[:covered] > 0) and np.all(track.fixes[covered:] == 0)
    P = track.full_covariance
    f = math.exp(-p.dt_s / AUTOPILOT_VELOCITY_RELAX_S)
    # row covered: the first without a fix, predicted from the last fixed row (not yet a gap step)
    np.testing.assert_allclose(P[covered, i, i], P[covered - 1, i, i], rtol=1e-12)
    for t in range(covered + 1, covered + gap):  # every step from a row without a fix relaxes u
        np.testing.assert_allclose(P[t, i, i], f * f * P[t - 1, i, i], rtol=1e-9)
    assert P[-1, i, i] < 1e-6 * P[covered - 1, i, i]
    # the position keeps what u put into it, and grows no more (no other source is on)
    np.testing.assert_allclose(P[-1, 0, 0], P[-2, 0, 0], rtol=1e-3)


def test_the_layout_has_u_only_with_the_autopilots_gain():
    p = _hover_params()
    assert AugmentedLayout.of(p).i_vel == 3  # no airframe source: [e, n, psi, u_e, u_n]
    optimal = dataclasses.replace(p, autopilot_velocity_psd_m2_per_s3=0.0)
    assert AugmentedLayout.of(optimal).i_vel == -1
