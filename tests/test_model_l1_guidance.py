"""ArduPlane's L1 law (mavplan.model.l1_guidance): signs, capture, convergence, switching."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavplan.model.l1_guidance import (
    acceptance_distance_m,
    bank_lag,
    l1_distance_m,
    l1_turn_rate,
    past_finish_line,
    waypoint_reached,
)

G = 9.80665
ROLL = math.radians(65.0)
V = 18.0


def step(e, n, psi, ae, an, be, bn, xi=0.0, last_nu=0.0, dt=0.1, gain=0.02):
    return l1_turn_rate(e, n, psi, V * math.cos(psi), V * math.sin(psi), V, ae, an, be, bn, xi, last_nu, dt,
                        15.0, 0.75, gain, ROLL, G)


def fly(e, n, psi, ae, an, be, bn, seconds, dt=0.1):
    xi = last = 0.0
    for _ in range(int(seconds / dt)):
        u, _, xi, last, _, xt = step(e, n, psi, ae, an, be, bn, xi, last, dt)
        psi += u * dt
        e += V * math.cos(psi) * dt
        n += V * math.sin(psi) * dt
    return e, n, psi, xt


def test_l1_distance_is_period_damping_speed_over_pi():
    assert l1_distance_m(15.0, 0.75, 18.0) == pytest.approx(15 * 0.75 * 18 / math.pi)


def test_left_of_track_turns_right_and_captures_at_45_deg():
    # eastbound line, aircraft far north (left) of it flying east: right turn, Nu1 saturated at 45 deg
    u, bank, _, nu, _, xtrack = step(0.0, 500.0, 0.0, -100.0, 0.0, 5000.0, 0.0)
    assert u < 0 and bank > 0 and xtrack == pytest.approx(500.0)
    assert nu == pytest.approx(math.asin(0.7071))


def test_on_track_and_aligned_commands_nothing():
    u, bank, _, nu, _, xtrack = step(100.0, 0.0, 0.0, 0.0, 0.0, 5000.0, 0.0)
    assert u == 0.0 and bank == 0.0 and nu == 0.0 and xtrack == 0.0


def test_bank_is_limited():
    u, bank, *_ = l1_turn_rate(0.0, 0.0, math.pi, -V, 0.0, V, 0.0, 0.0, 5000.0, 0.0, 0.0, 0.0, 0.1,
                               15.0, 0.75, 0.0, math.radians(20.0), G)
    assert abs(bank) == pytest.approx(math.radians(20.0))
    assert abs(u) == pytest.approx(G * math.tan(math.radians(20.0)) / V)


@settings(max_examples=25, deadline=None)
@given(offset=st.floats(-800.0, 800.0), heading=st.floats(-1.2, 1.2))
def test_converges_onto_the_line(offset, heading):
    # a 60 s flight from any offset / intercept angle ends on the line, heading along it
    _, n, psi, _ = fly(0.0, offset, heading, -500.0, 0.0, 50000.0, 0.0, 120.0)
    assert abs(n) < 3.0 and abs(math.remainder(psi, 2 * math.pi)) < 0.02


def test_behind_start_flies_to_start_first():
    # 1 km behind A (west of it) heading west: turns around towards A
    _, _, _, nu, _, _ = step(-1000.0, 0.0, math.pi, 0.0, 0.0, 5000.0, 0.0)
    assert abs(nu) > 3.0  # velocity points almost opposite to A


def test_acceptance_distance_rules():
    l1 = l1_distance_m(15.0, 0.75, V)
    assert acceptance_distance_m(120.0, 50.0, l1, 0.2, 1.0) == 120.0  # the item's own radius wins
    assert acceptance_distance_m(300.0, 50.0, l1, 0.2, 1.0) == 44.0  # kept in one byte
    assert acceptance_distance_m(0.0, 50.0, l1, math.pi, 1.0) == pytest.approx(min(50.0, l1))
    assert acceptance_distance_m(0.0, 50.0, l1, math.pi / 4, 1.0) == pytest.approx(min(50.0, l1) / 2)
    assert acceptance_distance_m(0.0, 50.0, 100.0, math.pi, 1.1) == pytest.approx(60.5)  # EAS2TAS^2 scaling


def test_finish_line_and_radius():
    assert not waypoint_reached(900.0, 300.0, 0.0, 0.0, 1000.0, 0.0, 50.0)
    assert waypoint_reached(960.0, 20.0, 0.0, 0.0, 1000.0, 0.0, 50.0)  # within the radius
    assert waypoint_reached(1000.5, -800.0, 0.0, 0.0, 1000.0, 0.0, 50.0)  # past the finish line, far off
    assert past_finish_line(3.0, 4.0, 1.0, 1.0, 1.0, 1.0)  # A == B


def test_bank_lag_is_first_order():
    assert bank_lag(0.0, 1.0, 0.1, 0.5) == pytest.approx(0.2)
    assert bank_lag(0.0, 1.0, 1.0, 0.5) == 1.0 and bank_lag(0.3, 1.0, 0.1, 0.0) == 1.0
