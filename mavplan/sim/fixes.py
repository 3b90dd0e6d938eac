"""Tower fixes on the true position: which towers answer at a step, and the noisy range and bearing.

Tower ``j`` gives a fix when the *true* position is within its range (and
>= 1 m from it, `mavplan.model.estimation.fix_in_range`), at most one every
``fix_interval_steps``; the measured range and relative bearing are the
true ones plus ``N(0, range_sigma_m^2)`` and ``N(0, bearing_sigma_rad^2)``
(the tower's columns 3 and 4), drawn from the flight's counter-based stream.

`fuse_tower_positions` turns one step's measurements into the one position
fix a GPS_INPUT autopilot gets (`mavplan.sim.tower_fixes.combine`, compiled:
what a flight with ``navigation.fixes: gps_input`` fuses).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model.angles import wrap_pi_scalar
from ..model.estimation import fix_in_range
from .noise import draw_counter, normal_draw

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)


@njit(**_JIT)
def measure_fixes(e, n, psi, t, key, towers, last_fix, fix_interval, noise_scale, out_tower, out_z):
    """Fixes available at true state (e, n, psi) at step t; returns how many.

    Writes tower indices to out_tower (T,) and measured [range_m, bearing_rad]
    to out_z (T, 2), in tower order; updates last_fix (T,) int64.
    """
    count = 0
    n_towers = towers.shape[0]
    for j in range(n_towers):
        if t - last_fix[j] < fix_interval:
            continue
        te = towers[j, 0]
        tn = towers[j, 1]
        if not fix_in_range(e, n, te, tn, towers[j, 2]):
            continue
        de = te - e
        dn = tn - n
        r = math.sqrt(de * de + dn * dn) + noise_scale * towers[j, 3] * normal_draw(
            key, draw_counter(t, n_towers, 2 + 2 * j))
        b = math.atan2(dn, de) - psi + noise_scale * towers[j, 4] * normal_draw(
            key, draw_counter(t, n_towers, 3 + 2 * j))
        out_tower[count] = j
        out_z[count, 0] = r
        out_z[count, 1] = wrap_pi_scalar(b)
        last_fix[j] = t
        count += 1
    return count


@njit(inline="always", **_JIT)
def _converted_cov(r, b, sr, sb):
    """The unbiased converted measurement's covariance (`mavplan.sim.tower_fixes.tower_position`) at range r
    [m] and absolute bearing b [rad] of a tower with sigmas sr [m], sb [rad]: (c_ee, c_en, c_nn) [m^2]."""
    c = math.cos(b)
    s = math.sin(b)
    lam = math.exp(-0.5 * sb * sb)
    k = (lam ** -2 - 2.0) * r * r
    m = 0.5 * (r * r + sr * sr)
    lam4 = lam ** 4
    c2 = math.cos(2.0 * b)
    s2 = math.sin(2.0 * b)
    a00 = k * c * c + m * (1.0 + lam4 * c2)
    a01 = k * c * s + m * lam4 * s2
    a11 = k * s * s + m * (1.0 - lam4 * c2)
    if not (a00 > 0 and a00 * a11 > a01 * a01):  # rounding at tiny sigmas: linearise (as tower_position)
        a00 = c * c * sr * sr + r * r * s * s * sb * sb
        a01 = c * s * sr * sr - r * r * s * c * sb * sb
        a11 = s * s * sr * sr + r * r * c * c * sb * sb
    return a00, a01, a11


@njit(inline="always", **_JIT)
def _fuse_pass(towers, fix_tower, fix_z, count, nose_psi, noise_scale, at_e, at_n, at_fix):
    """One information fusion of the towers' converted positions, each weighed by its covariance taken at
    its own measurement (``at_fix``) or at the point (at_e, at_n).  Returns (east, north, c_ee, c_en, c_nn)."""
    y00 = 0.0
    y01 = 0.0
    y11 = 0.0
    b0 = 0.0
    b1 = 0.0
    for q in range(count):
        j = fix_tower[q]
        r = fix_z[q, 0]
        sr = towers[j, 3]
        sb = towers[j, 4]
        b = fix_z[q, 1] + nose_psi
        lam_drawn = math.exp(-0.5 * (noise_scale * sb) ** 2)
        pe = towers[j, 0] - r * math.cos(b) / lam_drawn
        pn = towers[j, 1] - r * math.sin(b) / lam_drawn
        if at_fix:
            a00, a01, a11 = _converted_cov(r, b, sr, sb)
        else:
            de = towers[j, 0] - at_e
            dn = towers[j, 1] - at_n
            a00, a01, a11 = _converted_cov(math.sqrt(de * de + dn * dn), math.atan2(dn, de), sr, sb)
        inv_det = 1.0 / (a00 * a11 - a01 * a01)
        i00 = a11 * inv_det
        i01 = -a01 * inv_det
        i11 = a00 * inv_det
        y00 += i00
        y01 += i01
        y11 += i11
        b0 += i00 * pe + i01 * pn
        b1 += i01 * pe + i11 * pn
    inv_det = 1.0 / (y00 * y11 - y01 * y01)
    c00 = y11 * inv_det
    c01 = -y01 * inv_det
    c11 = y00 * inv_det
    return c00 * b0 + c01 * b1, c01 * b0 + c11 * b1, c00, c01, c11


@njit(**_JIT)
def fuse_tower_positions(towers, fix_tower, fix_z, count, nose_psi, noise_scale):
    """The `count` measurements of `measure_fixes` (fix_tower, fix_z) as one position fix, as
    `mavplan.sim.tower_fixes.combine` makes it: each tower's unbiased converted position and its
    covariance (`tower_position`, the relative bearing turned by the nose heading `nose_psi` [rad]),
    fused by information (the least-squares combination); with two towers or more, fused again with
    each tower's covariance taken at the first fusion's position (`combine` says why).  Returns (east,
    north, c_ee, c_en, c_nn) [m, m^2]; needs count >= 1.

    The position is debiased for the bearing noise the flight draws (``noise_scale`` x the tower's
    sigma: with 1, exactly `combine`; with the noise off, the exact position), the covariance is the
    tower's stated one, as the filter assumes."""
    e, n, c00, c01, c11 = _fuse_pass(towers, fix_tower, fix_z, count, nose_psi, noise_scale, 0.0, 0.0, True)
    if count >= 2:
        e, n, c00, c01, c11 = _fuse_pass(towers, fix_tower, fix_z, count, nose_psi, noise_scale, e, n, False)
    return e, n, c00, c01, c11


@njit(inline="always", **_JIT)
def largest_eigenvalue(c00, c01, c11):
    """lambda_max of [[c00, c01], [c01, c11]]: a position fix's accuracy, squared [m^2]."""
    half_sum = 0.5 * (c00 + c11)
    half_diff = 0.5 * (c00 - c11)
    return half_sum + math.sqrt(half_diff * half_diff + c01 * c01)


class TowerFixes:
    """The towers' fixes of one flight at the true position, step by step from Python (`measure_fixes`).

    ``towers`` (T, 5): east_m, north_m, range_m, range_sigma_m, bearing_sigma_rad; a tower answers at
    most every ``fix_interval_steps``; ``noise_scale`` scales the noise (0: exact measurements)."""

    def __init__(self, towers, key, fix_interval_steps: int, noise_scale: float = 1.0) -> None:
        self.towers = np.ascontiguousarray(towers, dtype=float)
        n = self.towers.shape[0]
        self.key = np.uint64(key)
        self.fix_interval_steps = int(fix_interval_steps)
        self.noise_scale = float(noise_scale)
        self._last_fix = np.full(n, -self.fix_interval_steps, dtype=np.int64)
        self._tower = np.empty(n, dtype=np.int64)
        self._z = np.empty((n, 2))

    def measure(self, e_m: float, n_m: float, psi_rad: float, step: int) -> list[tuple[int, float, float]]:
        """(tower index, range_m, relative bearing_rad) of every tower that answers at this true state."""
        count = measure_fixes(e_m, n_m, psi_rad, step, self.key, self.towers, self._last_fix,
                              self.fix_interval_steps, self.noise_scale, self._tower, self._z)
        return [(int(self._tower[q]), float(self._z[q, 0]), float(self._z[q, 1])) for q in range(count)]
