"""mavplan.jobs.autopilot_belief: the autopilot's fix belief fitted to its logged variance, on synthetic flights.

A synthetic autopilot runs the model's belief itself (a 2 x 2 position-velocity
covariance per axis, its velocity a random walk of density q_a, a fix of accuracy a
its Kalman update, in plain numpy) on fixes at about 1 Hz with
accuracies of 15-95 m in aided stretches between gaps, and logs its variance at
2 Hz with a multiplicative log-normal error that is correlated over a few
seconds (what EKF3's own dynamics do to the real log).  The fit must recover
q_a, and its SE must cover the truth at about the rate it claims.  ArduPlane
SITL's log (the calibration zig-zag) is not a test input; its figure is in
docs/calibrate.md.  The DataFlash side (XKV1, GPS, GPA rows) and the command are
in tests/test_calibrate.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavplan.formats.flight_log import PositionFixes
from mavplan.jobs.autopilot_belief import (
    SKIP_S,
    NotFitted,
    aided_stretches,
    fit_autopilot_noise,
    fit_gap_hold,
    replay_variance,
)

ROW_S = 0.52  # XKV1's interval in ArduPlane SITL


def _grow(B: np.ndarray, q: float, dt: float) -> np.ndarray:
    F = np.array([[1.0, dt], [0.0, 1.0]])
    return F @ B @ F.T + q * np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])


def _fix(B: np.ndarray, a: float) -> np.ndarray:
    k = B[:, :1] / (B[0, 0] + a * a)
    return B - k @ B[:1, :]


def synthetic(noise_mps_per_sqrt_s: float, seed: int, stretches: int = 6, stretch_s: float = 60.0,
              gap_s: float = 90.0, log_sigma: float = 0.05, tau_s: float = 2.0) -> PositionFixes:
    """A flight of `stretches` aided stretches; the logged variance is the belief x exp(2 e), e an AR(1) error of
    the log sigma with sd `log_sigma` and time constant `tau_s`."""
    rng = np.random.default_rng(seed)
    q = noise_mps_per_sqrt_s ** 2
    fixes, acc = [], []
    t0 = 20.0
    for _ in range(stretches):
        n = int(stretch_s)
        times = t0 + np.arange(n) + rng.uniform(-0.1, 0.1, n)
        keep = rng.random(n) > 0.05  # a fix missed now and then: no update that second
        keep[0] = True
        level = rng.uniform(15.0, 95.0)  # the towers' accuracy changes along a stretch
        a = np.clip(level + np.cumsum(rng.normal(0.0, 3.0, n)), 15.0, 95.0)
        fixes.append(times[keep])
        acc.append(a[keep])
        t0 += stretch_s + gap_s
    f, a = np.concatenate(fixes), np.concatenate(acc)
    t = np.arange(10.0, t0, ROW_S)
    p = np.empty(t.size)
    B, j, prev = np.diag([400.0, 0.0]), 0, t[0]
    for i, ti in enumerate(t):  # the autopilot's own belief, fixes applied as they come
        while j < f.size and f[j] <= ti:
            B = _fix(_grow(B, q, f[j] - prev), a[j])
            prev = f[j]
            j += 1
        p[i] = _grow(B, q, ti - prev)[0, 0]
    rho = math.exp(-ROW_S / tau_s)
    e = np.empty(t.size)
    e[0] = rng.normal(0.0, log_sigma)
    for i in range(1, t.size):
        e[i] = rho * e[i - 1] + rng.normal(0.0, log_sigma * math.sqrt(1.0 - rho * rho))
    logged = p * np.exp(2.0 * e)
    return PositionFixes(t, logged, logged.copy(), f, a)


def test_the_replay_is_the_models_recursion():
    """The replay against the belief worked with 2 x 2 matrices (its velocity known at the start)."""
    f = np.array([0.0, 1.0, 2.0, 5.0])
    a = np.array([10.0, 20.0, 10.0, 30.0])
    q = 0.7
    at = np.array([0.0, 0.5, 1.0, 3.5, 5.0, 6.0])
    got = replay_variance(f, a, 50.0, q, at)[0]
    B, prev, post = np.diag([50.0, 0.0]), 0.0, []
    for tj, aj in zip(f, a):
        B = _fix(_grow(B, q, tj - prev), aj)
        post.append(B)
        prev = tj
    want = [_grow(post[int(np.searchsorted(f, x, side="right")) - 1], q, x - f[np.searchsorted(f, x, side="right") - 1])[0, 0]
            for x in at]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # many q at once, each the scalar replay
    qs = np.array([0.05, 0.7, 4.0])
    many = replay_variance(f, a, 50.0, qs, np.array([0.3, 4.0]))
    for k, qk in enumerate(qs):
        np.testing.assert_allclose(many[k], replay_variance(f, a, 50.0, qk, np.array([0.3, 4.0]))[0])
    with pytest.raises(ValueError, match="at or after the first fix"):
        replay_variance(f, a, 50.0, q, np.array([-1.0]))


def test_stretches_split_at_gaps_and_at_fixes_of_unknown_accuracy():
    f = np.array([0.0, 1.0, 2.0, 10.0, 11.0, 12.0, 13.0])
    a = np.array([5.0, 5.0, 5.0, 5.0, np.nan, 5.0, 5.0])
    assert aided_stretches(f, a) == [(0, 2), (3, 3), (5, 6)]


@pytest.mark.parametrize("noise", [0.3, 0.8, 2.0])
def test_the_fit_recovers_the_autopilots_noise(noise):
    fit = fit_autopilot_noise(synthetic(noise, seed=3))
    # the noise: 5% on the logged sigma, correlated over 2 s, over ~6 x 50 one-second samples; the steady
    # belief's sigma goes about as q_a^(1/8) (a constant-velocity filter's position variance as q^(1/4)), so
    # each sample knows log q_a only to ~8 x 0.05, and the belief settles over (a^2 / q_a)^(1/4) s (a minute
    # at 0.3 m/s/sqrt(s) and 50 m fixes): few independent samples at small q_a, the SE up to ~10%
    assert fit.noise_mps_per_sqrt_s == pytest.approx(noise, rel=0.15), fit
    assert abs(fit.noise_mps_per_sqrt_s - noise) <= 4.0 * fit.se_mps_per_sqrt_s
    assert 0.0 < fit.se_mps_per_sqrt_s < 0.12 * noise
    assert len(fit.stretches) == 6 and fit.samples > 250
    # the replayed belief against the logged one: centred, and about as rough as the noise put in (0.05;
    # a stretch's replay starts from the growth over its gap alone, not from the belief before it)
    assert fit.median_sigma_ratio == pytest.approx(1.0, abs=0.02)
    assert 0.03 < fit.rms_log_ratio < 0.10
    d = fit.as_dict()
    assert d["estimate"] == pytest.approx(fit.noise_mps_per_sqrt_s, abs=1e-4) and d["stretches"] == 6
    assert d["q_m2_per_s3"] == pytest.approx(fit.noise_mps_per_sqrt_s ** 2, rel=1e-3)
    assert len(d["per_stretch"]) == 6


def test_the_standard_error_covers_the_truth_at_its_rate():
    """Over 200 seeded flights of 4 stretches |fit - truth| <= 2 SE in about 90% or more, <= 3 SE in 95% or more.

    Neither SE alone is exact: the block bootstrap is low (the noise of the logged variance a stretch's
    replay starts from lasts longer than a block: 87% within 2 of it), the 4 stretches' spread is a t with
    3 degrees of freedom (|t| <= 2 in 86%); the larger of the two covers 92% here."""
    z = []
    for seed in range(200):
        fit = fit_autopilot_noise(synthetic(0.8, seed=1000 + seed, stretches=4, stretch_s=40.0))
        z.append((fit.noise_mps_per_sqrt_s - 0.8) / fit.se_mps_per_sqrt_s)
    z_arr = np.abs(np.asarray(z))
    # the binomial SE of a 90% rate over 200 flights is 2.1%
    assert np.mean(z_arr <= 2.0) >= 0.87, np.mean(z_arr <= 2.0)
    assert np.mean(z_arr <= 3.0) >= 0.94, np.mean(z_arr <= 3.0)
    # and the SE is not inflated beyond use: within 1 SE not nearly always (a Gaussian: 68%)
    assert np.mean(z_arr <= 1.0) <= 0.85, np.mean(z_arr <= 1.0)


def test_neither_the_gaps_nor_the_first_seconds_of_a_stretch_enter():
    pf = synthetic(0.8, seed=4)
    starts = [pf.fix_time_s[i0] for i0, _ in aided_stretches(pf.fix_time_s, pf.fix_accuracy_m)]
    ends = [pf.fix_time_s[i1] for _, i1 in aided_stretches(pf.fix_time_s, pf.fix_accuracy_m)]
    in_gap = np.ones(pf.var_time_s.size, dtype=bool)
    entry = np.zeros(pf.var_time_s.size, dtype=bool)
    for t0, t1 in zip(starts, ends):
        in_gap &= ~((pf.var_time_s >= t0 - 1.0) & (pf.var_time_s <= t1 + 1.0))
        entry |= (pf.var_time_s >= t0) & (pf.var_time_s < t0 + 4.0)
    wild = pf.var_n_m2.copy()
    wild[in_gap] = 0.3  # what EKF3 does in a gap: a reset of its variance
    wild[entry] *= 0.2  # and on its first fixes after one: a fall the belief cannot replay
    a = fit_autopilot_noise(pf)
    b = fit_autopilot_noise(PositionFixes(pf.var_time_s, wild, wild.copy(), pf.fix_time_s, pf.fix_accuracy_m))
    assert b.noise_mps_per_sqrt_s == pytest.approx(a.noise_mps_per_sqrt_s, rel=1e-9)
    assert all(s.start_s >= t0 + SKIP_S - 0.2 for s, t0 in zip(a.stretches, starts))
    # scored from the first fix, the entry's fall is a residual the fit cannot explain
    c = fit_autopilot_noise(PositionFixes(pf.var_time_s, wild, wild.copy(), pf.fix_time_s, pf.fix_accuracy_m),
                            skip_s=0.0)
    assert c.rms_log_ratio > 2.0 * a.rms_log_ratio


@pytest.mark.parametrize("case, match", [
    ("no_variances", "no XKV1"),
    ("no_accuracy", "no fix with its accuracy"),
    ("short", "no aided stretch holds 5 s"),
])
def test_what_the_log_lacks_is_said(case, match):
    pf = synthetic(0.8, seed=1)
    if case == "no_variances":
        pf = PositionFixes(np.zeros(0), np.zeros(0), np.zeros(0), pf.fix_time_s, pf.fix_accuracy_m,
                           missing="no XKV1 rows of EKF3 core 0 (its position variances)")
    elif case == "no_accuracy":
        pf = PositionFixes(pf.var_time_s, pf.var_n_m2, pf.var_e_m2, pf.fix_time_s,
                           np.full(pf.fix_time_s.shape, np.nan))
    else:
        f = np.arange(100.0, 113.0)  # 13 s of fixes: 3 left after the skip
        pf = PositionFixes(pf.var_time_s, pf.var_n_m2, pf.var_e_m2, f, np.full(f.shape, 20.0))
    with pytest.raises(NotFitted, match=match):
        fit_autopilot_noise(pf)


def test_only_the_fixes_in_the_air_count():
    pf = synthetic(0.8, seed=6)
    (i0, i1), *_ = aided_stretches(pf.fix_time_s, pf.fix_accuracy_m)
    t_ground = pf.fix_time_s[i1] + 0.5  # on the ground until after the first stretch
    ground = pf.var_time_s <= t_ground
    odd = pf.var_n_m2.copy()
    odd[ground] *= 0.05  # EKF3 on the ground holds its variance otherwise
    t_fly = np.arange(0.0, pf.var_time_s[-1] + 1.0, 0.1)
    flying = (t_fly, t_fly > t_ground)
    a = fit_autopilot_noise(pf, flying=flying)
    b = fit_autopilot_noise(PositionFixes(pf.var_time_s, odd, odd.copy(), pf.fix_time_s, pf.fix_accuracy_m),
                            flying=flying)
    assert len(a.stretches) == 5 and b.noise_mps_per_sqrt_s == pytest.approx(a.noise_mps_per_sqrt_s, rel=1e-9)
    assert len(fit_autopilot_noise(pf).stretches) == 6


def test_a_variance_the_belief_cannot_follow_is_no_fit():
    pf = synthetic(0.8, seed=1)
    flat = np.full(pf.var_time_s.shape, 1e6)  # never moved by a fix of 15-95 m: the belief would need q -> inf
    with pytest.raises(NotFitted, match="edge of its range"):
        fit_autopilot_noise(PositionFixes(pf.var_time_s, flat, flat.copy(), pf.fix_time_s, pf.fix_accuracy_m))


def test_one_short_stretch_has_no_standard_error():
    pf = synthetic(0.8, seed=2, stretches=1, stretch_s=18.0)
    fit = fit_autopilot_noise(pf)
    assert len(fit.stretches) == 1 and fit.samples < 10
    assert math.isnan(fit.se_mps_per_sqrt_s) and fit.as_dict()["se"] is None and "no SE" in fit.text()


def test_the_belief_in_a_gap_is_the_smallest_logged_at_a_gaps_end():
    """Fixes at 1 Hz with gaps of 100, 20 (too short) and 200 s, the last on the ground; the variance logged at
    2 Hz: the key is the smallest sigma at the end of a long gap in the air, the short and the grounded ones
    left out, a gap with no row inside it too."""
    fix_t = np.concatenate([np.arange(0.0, 50.0), np.arange(150.0, 200.0), np.arange(220.0, 260.0),
                            np.arange(460.0, 500.0)])
    var_t = np.arange(0.0, 500.0, 0.5)
    sigma = np.full(var_t.shape, 5.0)
    sigma[(var_t > 49.0) & (var_t < 150.0)] = 40.0
    sigma[(var_t > 120.0) & (var_t < 150.0)] = 22.0  # a reset in mid-gap: what the gap's end shows
    sigma[(var_t > 259.0) & (var_t < 460.0)] = 9.0  # the grounded gap: smaller, not counted
    fixes = PositionFixes(var_t, sigma ** 2, sigma ** 2, fix_t, np.full(fix_t.shape, 30.0))
    airborne = (var_t < 300.0)
    hold = fit_gap_hold(fixes, flying=(var_t, airborne))
    assert hold.sigma_m == pytest.approx(22.0) and hold.gap_end_sigma_m == (pytest.approx(22.0),)
    assert hold.gap_start_s == (49.0,) and hold.gap_s == (101.0,)
    everywhere = fit_gap_hold(fixes)  # no flying mask: the grounded gap counts
    assert everywhere.sigma_m == pytest.approx(9.0) and len(everywhere.gap_s) == 2
    assert "the smallest of 2 gap ends (22.0, 9.0 m)" in everywhere.text()
    with pytest.raises(NotFitted, match="no gap of 300 s or more"):
        fit_gap_hold(fixes, min_gap_s=300.0)
    sparse = PositionFixes(var_t[var_t < 40.0], (sigma ** 2)[var_t < 40.0], (sigma ** 2)[var_t < 40.0], fix_t,
                           np.full(fix_t.shape, 30.0))
    with pytest.raises(NotFitted, match="variance logged in it"):
        fit_gap_hold(sparse)
