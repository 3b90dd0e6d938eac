"""mavplan.sim.tower_fixes: the fix source for autopilots, against the model's fixes and their statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from mavplan.model.angles import wrap_pi_scalar
from mavplan.model.estimation import MIN_FIX_DISTANCE_M
from mavplan.sim.tower_fixes import TowerFixSource, TowerMeasurement, combine, tower_position

# east, north, range, range sigma, bearing sigma
TOWERS = np.array([
    [0.0, 0.0, 3000.0, 15.0, math.radians(3.0)],
    [4000.0, 500.0, 2500.0, 30.0, math.radians(2.0)],
    [2000.0, 3000.0, 1500.0, 10.0, math.radians(5.0)],
])


def _in_coverage(e, n):
    d = np.hypot(TOWERS[:, 0] - e, TOWERS[:, 1] - n)
    return (d >= MIN_FIX_DISTANCE_M) & (d <= TOWERS[:, 2])


def test_fixes_only_where_the_true_position_is_covered():
    src = TowerFixSource(TOWERS, dt_s=1.0, fix_interval_steps=1, key=42)
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-4000, 8000, 3000), rng.uniform(-4000, 6000, 3000)])
    # and points right at the edges and on top of a tower
    points = np.vstack([points, [[2999.9, 0.0], [3000.1, 0.0], [0.5, 0.0], [0.0, 1.0], [4000.0, 3000.0]]])
    for step, (e, n) in enumerate(points):
        psi = rng.uniform(-math.pi, math.pi)
        ms = src.measure(e, n, psi, step)
        covered = np.flatnonzero(_in_coverage(e, n))
        assert [m.tower for m in ms] == list(covered)
        fix = combine(TOWERS, ms, psi)
        assert (fix is None) == (covered.size == 0)


def test_one_measurement_per_step_and_tower_interval():
    src = TowerFixSource(TOWERS, dt_s=1.0, fix_interval_steps=3, key=7)
    got = [len(src.measure(100.0, 100.0, 0.0, step)) for step in range(10)]
    assert got == [1, 0, 0, 1, 0, 0, 1, 0, 0, 1]
    assert src.measure(100.0, 100.0, 0.0, 9) == []  # the same step again: nothing
    assert src.step_of(12.7) == 12


@pytest.mark.parametrize("tower", [0, 1, 2])
def test_noise_has_the_towers_statistics(tower):
    """Range and bearing residuals at a fixed true state are N(0, sigma^2) with the tower's sigmas."""
    te, tn, rng_m, sr, sb = TOWERS[tower]
    e, n, psi = te + 0.6 * rng_m, tn - 0.3 * rng_m, 0.4
    src = TowerFixSource(TOWERS, dt_s=1.0, fix_interval_steps=1, key=1000 + tower)
    true_r = math.hypot(te - e, tn - n)
    true_b = wrap_pi_scalar(math.atan2(tn - n, te - e) - psi)
    dr, db = [], []
    for step in range(4000):
        for m in src.measure(e, n, psi, step):
            if m.tower == tower:
                dr.append(m.range_m - true_r)
                db.append(wrap_pi_scalar(m.bearing_rad - true_b))
    dr, db = np.array(dr) / sr, np.array(db) / sb
    assert len(dr) == 4000
    assert stats.kstest(dr, "norm").pvalue > 1e-3 and stats.kstest(db, "norm").pvalue > 1e-3
    assert abs(np.corrcoef(dr, db)[0, 1]) < 0.05


def _information_fusion(converted):
    info = np.zeros((2, 2))
    vec = np.zeros(2)
    for p, c in converted:
        ci = np.linalg.inv(c)
        info += ci
        vec += ci @ p
    cov = np.linalg.inv(info)
    return cov @ vec, cov


def test_combined_fix_is_the_least_squares_of_the_towers():
    """Fused one at a time by the estimator = the information-form combination computed directly: first
    with each tower's covariance at its measurement, then (two towers or more) again with each tower's
    covariance at the first fusion's position."""
    ms = [TowerMeasurement(0, 1800.0, 0.3), TowerMeasurement(1, 2100.0, -2.0), TowerMeasurement(2, 900.0, 1.1)]
    heading = 0.25
    fix = combine(TOWERS, ms, heading)
    converted = [tower_position(TOWERS[m.tower], m.range_m, m.bearing_rad + heading) for m in ms]
    first, _ = _information_fusion(converted)
    at_first = []
    for (p, _), m in zip(converted, ms):
        t = TOWERS[m.tower]
        at_first.append((p, tower_position(t, math.hypot(t[0] - first[0], t[1] - first[1]),
                                           math.atan2(t[1] - first[1], t[0] - first[0]))[1]))
    want, cov = _information_fusion(at_first)
    np.testing.assert_allclose([fix.east_m, fix.north_m], want, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.array(fix.cov_m2), cov, rtol=1e-9)
    one = combine(TOWERS, ms[:1], heading)  # one tower: its own conversion, nothing to weigh
    np.testing.assert_allclose([one.east_m, one.north_m], converted[0][0], atol=1e-9)
    np.testing.assert_allclose(np.array(one.cov_m2), converted[0][1], rtol=1e-12)


def test_one_tower_position_inverts_the_measurement():
    te, tn = TOWERS[1, :2]
    e, n = 3100.0, -1200.0
    r = math.hypot(te - e, tn - n)
    b = math.atan2(tn - n, te - e)
    p, c = tower_position(TOWERS[1], r, b)
    # debiased: the measured vector is lengthened by exp(sb^2 / 2) (1.0006 at 2 deg)
    lam = math.exp(-0.5 * TOWERS[1, 4] ** 2)
    np.testing.assert_allclose(p, [te - (te - e) / lam, tn - (tn - n) / lam], atol=1e-9)
    # along the line of sight about the range sigma, across it about range x bearing sigma
    w = np.sqrt(np.linalg.eigvalsh(c))
    np.testing.assert_allclose(w, sorted([TOWERS[1, 3], r * TOWERS[1, 4]]), rtol=0.02)
    # and exactly the linearised covariance as the bearing noise vanishes
    tiny = TOWERS[1].copy()
    tiny[4] = 1e-4
    p, c = tower_position(tiny, r, b)
    J = np.array([[-math.cos(b), r * math.sin(b)], [-math.sin(b), -r * math.cos(b)]])
    np.testing.assert_allclose(c, J @ np.diag([tiny[3] ** 2, tiny[4] ** 2]) @ J.T, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("range_sigma_m, bearing_sigma_deg", [(10.0, 5.0), (5.0, 10.0), (30.0, 20.0)])
def test_one_tower_fix_is_unbiased_and_consistent(range_sigma_m, bearing_sigma_deg):
    """Monte Carlo of one tower's fix with wide bearing noise: mean error ~0 and NEES ~2, where the
    linearised conversion is biased towards the tower and over-confident."""
    row = np.array([2000.0, 3000.0, 5000.0, range_sigma_m, math.radians(bearing_sigma_deg)])
    e, n = 1800.0, 1800.0
    r_t = math.hypot(row[0] - e, row[1] - n)
    b_t = math.atan2(row[1] - n, row[0] - e)
    rng = np.random.default_rng(5)
    err, nees = [], []
    for _ in range(20000):
        p, c = tower_position(row, r_t + rng.normal() * row[3], b_t + rng.normal() * row[4])
        d = p - [e, n]
        err.append(d)
        nees.append(d @ np.linalg.solve(c, d))
    err = np.array(err)
    sem = err.std(axis=0) / math.sqrt(len(err))
    assert np.all(np.abs(err.mean(axis=0)) < 4.5 * sem)
    assert 1.9 < np.mean(nees) < 2.1


def _true_conversion_covariance(row, r, b):
    """The debiased conversion's covariance at the *true* range and bearing, from its moments:
    x = r_m cos(b_m) / lambda, E[r_m^2] = r^2 + sr^2, E[cos 2 b_m] = lambda^4 cos 2b (independent of
    `tower_position`'s formula, which is the form for *measured* values)."""
    sr, sb = row[3], row[4]
    lam = math.exp(-0.5 * sb * sb)
    q = (r * r + sr * sr) / (2.0 * lam * lam)
    c2, s2 = math.cos(2 * b), math.sin(2 * b)
    c, s = math.cos(b), math.sin(b)
    return np.array([[q * (1 + lam**4 * c2) - r * r * c * c, q * lam**4 * s2 - r * r * c * s],
                     [q * lam**4 * s2 - r * r * c * s, q * (1 - lam**4 * c2) - r * r * s * s]])


def test_fix_errors_are_consistent_with_their_covariance():
    """Over many steps the combined fix is unbiased and its 2-D NEES averages what the fusion's weights make
    it: each tower weighed by `tower_position`'s covariance at about the true position (the form for
    measured values, on the cautious side there), the actual spread the conversion's own at the truth.
    Never over-confident (under the chi-square 2 of an exact covariance)."""
    e, n, psi = 1800.0, 1800.0, -0.7  # inside towers 0 and 2
    covering = list(np.flatnonzero(_in_coverage(e, n)))
    assert covering == [0, 2]
    W, actual = [], []
    for j in covering:
        t = TOWERS[j]
        r, b = math.hypot(t[0] - e, t[1] - n), math.atan2(t[1] - n, t[0] - e)
        W.append(np.linalg.inv(tower_position(t, r, b)[1]))
        actual.append(_true_conversion_covariance(t, r, b))
    C = np.linalg.inv(sum(W))
    spread = C @ sum(w @ a @ w for w, a in zip(W, actual)) @ C
    expected = float(np.trace(np.linalg.solve(C, spread)))
    src = TowerFixSource(TOWERS, dt_s=1.0, fix_interval_steps=1, key=99)
    nees, err = [], []
    for step in range(3000):
        fix = src.fix(e, n, psi, step)
        d = np.array([fix.east_m - e, fix.north_m - n])
        err.append(d)
        nees.append(d @ np.linalg.solve(np.array(fix.cov_m2), d))
    nees, err = np.array(nees), np.array(err)
    assert np.all(np.abs(err.mean(axis=0)) < 4.5 * err.std(axis=0) / math.sqrt(len(err)))
    assert nees.mean() == pytest.approx(expected, rel=0.08)
    _, hi = stats.chi2.ppf([0.001, 0.999], 2 * len(nees)) / len(nees)
    assert expected < 2.0 and nees.mean() <= hi


def test_two_far_towers_on_either_side_give_an_unbiased_fix():
    """Two towers ~3 km away on either side of the vehicle, their ellipses long and nearly parallel (as
    tower_chain's): weighed by covariances taken at their own measurements the fused fix was biased by 19 m
    (its sigma across ~105 m) the same way at every step; taken at the first fusion's position it is not."""
    towers = np.array([[6240.0, 3080.0, 4500.0, 15.0, math.radians(3.0)],
                       [13330.0, 5560.0, 5000.0, 15.0, math.radians(3.0)]])
    e, n, psi = 9000.0, 4400.0, 0.3
    src = TowerFixSource(towers, dt_s=1.0, fix_interval_steps=1, key=17)
    err = []
    for step in range(4000):
        fix = src.fix(e, n, psi, step)
        assert fix is not None and len(fix.towers) == 2
        err.append((fix.east_m - e, fix.north_m - n))
    err = np.array(err)
    sem = err.std(axis=0) / math.sqrt(len(err))
    assert np.all(np.abs(err.mean(axis=0)) < 4.5 * sem) and np.hypot(*err.mean(axis=0)) < 5.0, (err.mean(axis=0), sem)
