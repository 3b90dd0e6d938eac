"""The generic PSO on analytic functions with known optima."""

import numpy as np
import pytest

from mavplan.planners.pso import PsoOptions, minimise, refine


def sphere(x):
    return np.sum((x - 0.3) ** 2, axis=1)


def rosenbrock(x):
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def rastrigin(x):
    return 10.0 * x.shape[1] + np.sum(x**2 - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


def test_sphere_reaches_the_optimum():
    d = 5
    res = minimise(sphere, -5 * np.ones(d), 5 * np.ones(d), particles=30, iterations=200, rng=np.random.default_rng(1))
    np.testing.assert_allclose(res.best_x, 0.3, atol=1e-4)
    assert res.best_cost < 1e-8
    assert res.evaluations == 30 * 201
    assert res.iterations == 200
    assert np.all(np.diff(res.history) <= 0.0)  # the global best never gets worse
    assert res.history[-1] == res.best_cost


def test_rosenbrock_reaches_the_valley_floor_minimum():
    res = minimise(rosenbrock, [-2.0, -1.0], [2.0, 3.0], particles=40, iterations=400, rng=np.random.default_rng(7))
    np.testing.assert_allclose(res.best_x, [1.0, 1.0], atol=1e-3)
    assert res.best_cost < 1e-6


def test_rastrigin_2d_finds_the_global_minimum_among_many_local_ones():
    res = minimise(rastrigin, [-5.12] * 2, [5.12] * 2, particles=40, iterations=300, rng=np.random.default_rng(3))
    np.testing.assert_allclose(res.best_x, 0.0, atol=1e-3)


def test_same_seed_same_result_bit_for_bit_and_other_seed_differs():
    kw = dict(particles=20, iterations=50)
    a = minimise(rosenbrock, [-2.0] * 3, [2.0] * 3, rng=np.random.default_rng(42), **kw)
    b = minimise(rosenbrock, [-2.0] * 3, [2.0] * 3, rng=np.random.default_rng(42), **kw)
    c = minimise(rosenbrock, [-2.0] * 3, [2.0] * 3, rng=np.random.default_rng(43), **kw)
    assert a.best_x.tobytes() == b.best_x.tobytes()
    assert a.history.tobytes() == b.history.tobytes()
    assert a.best_x.tobytes() != c.best_x.tobytes()


def test_every_evaluated_point_is_inside_the_box_and_a_boundary_optimum_is_found():
    lower = np.array([1.0, -3.0])
    upper = np.array([2.0, -2.5])
    seen = []

    def cost(x):
        seen.append(x.copy())
        return np.sum(x**2, axis=1)  # unconstrained optimum (0, 0) lies outside the box

    res = minimise(cost, lower, upper, particles=16, iterations=60, rng=np.random.default_rng(0))
    allx = np.concatenate(seen)
    assert np.all(allx >= lower) and np.all(allx <= upper)
    np.testing.assert_allclose(res.best_x, [1.0, -2.5], atol=1e-9)


def test_initial_particles_seed_the_swarm():
    lower, upper = -10 * np.ones(4), 10 * np.ones(4)
    initial = np.array([[0.3, 0.3, 0.3, 0.3], [50.0, 0.0, 0.0, 0.0]])  # second is clipped into the box
    first = []

    def cost(x):
        if not first:
            first.append(x.copy())
        return sphere(x)

    res = minimise(cost, lower, upper, particles=8, iterations=0, rng=np.random.default_rng(5), initial=initial)
    assert res.best_cost == 0.0
    np.testing.assert_array_equal(first[0][1], [10.0, 0.0, 0.0, 0.0])
    assert res.evaluations == 8


def test_stall_stops_early_and_progress_is_reported():
    calls = []
    opts = PsoOptions(stall_iterations=5)

    def flat(x):
        return np.ones(x.shape[0])

    res = minimise(flat, [0.0], [1.0], particles=4, iterations=100, rng=np.random.default_rng(0),
                   options=opts, progress=lambda done, total: calls.append((done, total)))
    assert res.iterations == 5
    assert calls == [(i, 100) for i in range(1, 6)]


def test_nan_costs_count_as_worst():
    def cost(x):
        c = np.sum(x**2, axis=1)
        c[x[:, 0] < 0] = np.nan
        return c

    res = minimise(cost, [-1.0, -1.0], [1.0, 1.0], particles=10, iterations=50, rng=np.random.default_rng(2))
    assert np.isfinite(res.best_cost) and res.best_x[0] >= 0.0


def test_refine_improves_a_rough_point_and_never_worsens():
    x0 = np.array([1.0, 1.2, -0.4])
    c0 = float(sphere(x0[None])[0])
    res = refine(sphere, x0, c0, -5 * np.ones(3), 5 * np.ones(3), radius=1.0, rounds=80, batch=16,
                 rng=np.random.default_rng(9))
    assert res.best_cost < 1e-3 * c0
    assert np.all(np.diff(res.history) <= 0.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(lower=[0.0, 1.0], upper=[1.0, 0.0]), "lower <= upper"),
        (dict(lower=[0.0], upper=[1.0, 2.0]), "one shape"),
        (dict(lower=[0.0], upper=[np.inf]), "finite"),
        (dict(particles=0), "particles"),
        (dict(iterations=-1), "iterations"),
        (dict(initial=np.zeros((5, 1))), "initial"),
    ],
)
def test_bad_arguments_are_rejected(kwargs, match):
    args = dict(lower=[0.0], upper=[1.0], particles=4, iterations=1, rng=np.random.default_rng(0))
    args.update(kwargs)
    lower, upper = args.pop("lower"), args.pop("upper")
    with pytest.raises(ValueError, match=match):
        minimise(sphere, lower, upper, **args)


def test_cost_of_wrong_shape_is_rejected_and_bad_options_too():
    with pytest.raises(ValueError, match="cost must return shape"):
        minimise(lambda x: np.zeros((x.shape[0], 2)), [0.0], [1.0], particles=3, iterations=1,
                 rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="max_velocity_fraction"):
        PsoOptions(max_velocity_fraction=0.0)
    with pytest.raises(ValueError, match="cognitive"):
        PsoOptions(cognitive=-1.0)
