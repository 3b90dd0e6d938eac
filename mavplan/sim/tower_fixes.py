"""Tower fixes for an autopilot: the towers' range and bearing at the true position, combined into one position fix.

What a companion computer with a ranging modem would hand the autopilot,
simulated from a simulator's truth.  At each step of ``dt_s`` (the
scenario's model step) every tower whose coverage holds the *true*
position (and that is at least 1 m away) measures its range and relative
bearing with its own noise, at most once per ``fix_interval_steps``:
exactly the fixes of the simulated vehicle (`mavplan.sim.fixes.measure_fixes`,
the same counter-based draws for a key and a step).

The autopilot fuses positions, not ranges and bearings, so the
measurements are combined into one fix with its covariance (`combine`):

* each tower alone gives a position, ``p_j = T_j - r_j (cos b_j, sin b_j)``
  with ``b_j`` the absolute bearing (the relative bearing turned by the
  vehicle's heading), debiased, with the covariance of that conversion
  (`tower_position`: the unbiased converted measurement);
* the first tower's position is the prior and the others are fused one at
  a time by the vehicle's own estimator (`mavplan.sim.estimator.Estimator`,
  its linear position update), which is the least-squares combination of
  the towers' positions;
* with two towers or more, fused again with each tower's covariance taken
  at the first fusion's position, not at its own measurement. A covariance
  computed from the measured range and bearing turns with the bearing's own
  noise, and two long ellipses nearly parallel (two towers ~3 km away on
  either side of the route, as tower_chain has them) are then weighed by
  their own errors: the fused fix came out biased by up to 30 m (about half
  its stated sigma), the same way at every step, so that a filter averaging
  fixes grew over-confident (`mavplan verify` on tower_chain: NEES 6.9). At
  the first fusion's position the bias is 2-3 m and the spread smaller.

The heading used is the simulator's true one: the fix then carries exactly
the noise the scenario states for its towers.  A real companion computer
turns bearings with the autopilot's heading, whose error would add to the
fix (see docs/autopilot.md).  The fix's accuracy for a receiver that
takes one number (GPS_INPUT ``horiz_accuracy``) is the square root of the
covariance's largest eigenvalue: never better than the fix is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.angles import wrap_pi_scalar
from .estimator import Estimator
from .fixes import TowerFixes

HEADING_PRIOR_SIGMA_RAD = 1.0  # the combiner's unused heading state: uncorrelated, never updated


@dataclass(frozen=True)
class TowerMeasurement:
    """One tower's fix at a step: its index in the tower table, range [m] and relative bearing [rad]."""

    tower: int
    range_m: float
    bearing_rad: float


@dataclass(frozen=True)
class PositionFix:
    """Towers' measurements combined: position (east, north) [m], covariance (2, 2) [m^2], the towers."""

    east_m: float
    north_m: float
    cov_m2: tuple[tuple[float, float], tuple[float, float]]
    towers: tuple[int, ...]

    @property
    def accuracy_m(self) -> float:
        """sqrt(lambda_max(cov)) [m]: one number no smaller than the error along any axis."""
        (a, b), (_, d) = self.cov_m2
        half_sum = 0.5 * (a + d)
        half_diff = 0.5 * (a - d)
        return math.sqrt(half_sum + math.sqrt(half_diff * half_diff + b * b))


def tower_position(tower_row, range_m: float, bearing_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """One tower's position fix: (east, north) [m] and its covariance (2, 2) [m^2] from a measured range
    and absolute bearing (math convention, the direction from the vehicle to the tower) [rad].
    ``tower_row``: east_m, north_m, range_m, range_sigma_m, bearing_sigma_rad.

    The unbiased converted measurement (Mo, Song, Zhou, Sun and Bar-Shalom, "Unbiased converted
    measurements for tracking", IEEE Trans. AES 34(3), 1998): a noisy bearing shortens the mean of
    ``r (cos b, sin b)`` by ``lambda = exp(-sb^2 / 2)``, so the vector is divided by it, and the
    covariance is the conversion's own, not the linearised ``J R J^T`` (which a 5 deg bearing at
    1.2 km, with a 10 m range sigma, already makes 30% over-confident)."""
    sr, sb = float(tower_row[3]), float(tower_row[4])
    c, s = math.cos(bearing_rad), math.sin(bearing_rad)
    lam = math.exp(-0.5 * sb * sb)
    pos = np.array([tower_row[0] - range_m * c / lam, tower_row[1] - range_m * s / lam])
    k = (lam ** -2 - 2.0) * range_m * range_m
    m = 0.5 * (range_m * range_m + sr * sr)
    lam4 = lam ** 4
    c2, s2 = math.cos(2.0 * bearing_rad), math.sin(2.0 * bearing_rad)
    cov = np.array([[k * c * c + m * (1.0 + lam4 * c2), k * c * s + m * lam4 * s2],
                    [k * c * s + m * lam4 * s2, k * s * s + m * (1.0 - lam4 * c2)]])
    if not (cov[0, 0] > 0 and cov[0, 0] * cov[1, 1] > cov[0, 1] ** 2):  # rounding at tiny sigmas: linearise
        J = np.array([[-c, range_m * s], [-s, -range_m * c]])
        cov = J @ np.diag([sr * sr, sb * sb]) @ J.T
    return pos, cov


def _fuse(converted: list[tuple[np.ndarray, np.ndarray]]) -> Estimator:
    """The towers' converted positions fused by the vehicle's own estimator: the first is the prior."""
    pos, cov = converted[0]
    P0 = np.zeros((3, 3))
    P0[:2, :2] = cov
    P0[2, 2] = HEADING_PRIOR_SIGMA_RAD ** 2
    est = Estimator(np.array([pos[0], pos[1], 0.0]), P0)
    for pos, cov in converted[1:]:
        est.position(pos[0], pos[1], cov)
    return est


def _covariance_at(tower_row, east_m: float, north_m: float) -> np.ndarray:
    """A tower's converted-measurement covariance for a vehicle at (east_m, north_m)."""
    de, dn = float(tower_row[0]) - east_m, float(tower_row[1]) - north_m
    return tower_position(tower_row, math.hypot(de, dn), math.atan2(dn, de))[1]


def combine(towers: np.ndarray, measurements: list[TowerMeasurement], heading_rad: float) -> PositionFix | None:
    """The measurements of one step as one position fix (the module docstring), None without any.

    ``heading_rad``: the vehicle's heading (math convention) that turns relative bearings absolute."""
    if not measurements:
        return None
    converted = [tower_position(towers[m.tower], m.range_m, wrap_pi_scalar(m.bearing_rad + heading_rad))
                 for m in measurements]
    est = _fuse(converted)
    if len(measurements) >= 2:  # again, each tower's covariance taken at the first fusion's position
        e, n = float(est.x[0]), float(est.x[1])
        converted = [(pos, _covariance_at(towers[m.tower], e, n)) for (pos, _), m in zip(converted, measurements)]
        est = _fuse(converted)
    P = est.P
    return PositionFix(float(est.x[0]), float(est.x[1]), ((float(P[0, 0]), float(P[0, 1])),
                                                          (float(P[1, 0]), float(P[1, 1]))),
                       tuple(m.tower for m in measurements))


class TowerFixSource:
    """The towers' fixes of one flight, step by step from a simulator's truth.

    ``towers`` (T, 5): east_m, north_m, range_m, range_sigma_m, bearing_sigma_rad (the model's tower
    table, `mavplan.model.params.ModelParams.towers`); ``dt_s``: the step; ``fix_interval_steps``: a
    tower answers at most this often; ``key``: the noise stream (uint64); ``noise_scale`` 0 turns the
    noise off."""

    def __init__(self, towers, dt_s: float, fix_interval_steps: int, key: int, noise_scale: float = 1.0) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self.dt_s = float(dt_s)
        self._fixes = TowerFixes(towers, key, fix_interval_steps, noise_scale)
        self.towers = self._fixes.towers
        self.last_step = -1

    def step_of(self, time_s: float) -> int:
        """The model step a time [s] falls in."""
        return int(math.floor(time_s / self.dt_s))

    def measure(self, true_e_m: float, true_n_m: float, true_psi_rad: float, step: int) -> list[TowerMeasurement]:
        """The towers that answer at this true state and step (once per step: a repeated or earlier
        step gives nothing)."""
        if step <= self.last_step:
            return []
        self.last_step = step
        return [TowerMeasurement(j, r, b) for j, r, b in self._fixes.measure(true_e_m, true_n_m, true_psi_rad, step)]

    def fix(self, true_e_m: float, true_n_m: float, true_psi_rad: float, step: int) -> PositionFix | None:
        """The step's position fix at the true state (heading: the true one), or None: no tower covers it."""
        return combine(self.towers, self.measure(true_e_m, true_n_m, true_psi_rad, step), true_psi_rad)


__all__ = ["PositionFix", "TowerFixSource", "TowerMeasurement", "combine", "tower_position"]
