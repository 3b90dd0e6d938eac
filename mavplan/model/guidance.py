"""Rabbit-carrot path following (MODEL.md "Path following"), numba-compilable.

The path is the polyline ``W0 = S, W1 .. WK, W(K+1) = G`` given as
``path_e, path_n`` (K+2,) [m] with the segment lengths ``seg_len_m`` (K+1,)
[m] (`path_arrays` builds all three).  Segment ``i`` runs from ``Wi`` to
``W(i+1)``; the last segment ``K`` ends at ``G``.

`carrot_turn_rate` is called once per step with the active segment and
returns the turn-rate command and the (possibly advanced) active segment:

1. ``s`` = along-segment distance of the projection of ``p = (e, n)`` onto
   segment ``i``, clamped to ``[0, L_i]``.
2. Unless ``W(i+1)`` is ``G``: if ``s >= L_i`` or ``|p - W(i+1)| <=
   switch_m``, advance ``i``, recompute ``s`` and test again.
3. Carrot = the point at arc length ``s + carrot_m`` along the polyline
   from segment ``i`` on, clamped at ``G``.
4. ``u = clip(gain * wrap(atan2(carrot - p) - psi), -u_max, u_max)``.

Degenerate paths: a zero-length segment (two equal consecutive points) has
``s = 0 = L_i`` and is therefore switched past at once; the carrot walk
steps over it.  If ``WK == G`` the last segment has zero length and the
carrot is ``G``.  If the carrot coincides with ``p``, ``atan2(0, 0) = 0``.

The SITL vehicle calls the same function on its *estimated* state.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .angles import wrap_pi_scalar

_JIT = dict(cache=True, fastmath=False, error_model="numpy")


@njit(inline="always", **_JIT)
def carrot_turn_rate(e, n, psi, path_e, path_n, seg_len_m, seg, carrot_m, switch_m, gain, u_max):
    """Turn-rate command [rad/s] and active segment at state (e [m], n [m], psi [rad]).

    path_e, path_n: (K+2,) polyline S, W1..WK, G [m]; seg_len_m: (K+1,) [m];
    seg: active segment index on entry (0 at the start); carrot_m, switch_m [m];
    gain [1/s]; u_max [rad/s].  Returns ``(u, seg)``.
    """
    last = path_e.shape[0] - 2  # index of the segment that ends at G
    switch2 = switch_m * switch_m
    # 1-2: projection and switching
    while True:
        ax = path_e[seg]
        ay = path_n[seg]
        bx = path_e[seg + 1]
        by = path_n[seg + 1]
        length = seg_len_m[seg]
        s = 0.0
        if length > 0.0:
            s = ((e - ax) * (bx - ax) + (n - ay) * (by - ay)) / length
            if s < 0.0:
                s = 0.0
            elif s > length:
                s = length
        if seg == last:
            break
        if s >= length or (e - bx) * (e - bx) + (n - by) * (n - by) <= switch2:
            seg += 1
            continue
        break
    # 3: carrot, walking along the polyline from the projection
    remaining = s + carrot_m
    j = seg
    while j < last and remaining > seg_len_m[j]:
        remaining -= seg_len_m[j]
        j += 1
    if remaining >= seg_len_m[j]:
        ce = path_e[j + 1]
        cn = path_n[j + 1]
    else:
        f = remaining / seg_len_m[j]
        ce = path_e[j] + f * (path_e[j + 1] - path_e[j])
        cn = path_n[j] + f * (path_n[j + 1] - path_n[j])
    # 4: heading error -> clipped turn rate
    psi_d = math.atan2(cn - n, ce - e)
    u = gain * wrap_pi_scalar(psi_d - psi)
    if u > u_max:
        u = u_max
    elif u < -u_max:
        u = -u_max
    return u, seg


def path_arrays(start_en, waypoints_en, goal_en):
    """Polyline arrays for `carrot_turn_rate`.

    start_en (2,), waypoints_en (K, 2) or batched (P, K, 2), goal_en (2,) [m]
    -> path_e, path_n: (K+2,) or (P, K+2); seg_len_m: (K+1,) or (P, K+1).
    """
    w = np.asarray(waypoints_en, dtype=np.float64)
    lead = w.shape[:-2]
    s = np.broadcast_to(np.asarray(start_en, dtype=np.float64)[:2], lead + (1, 2))
    g = np.broadcast_to(np.asarray(goal_en, dtype=np.float64)[:2], lead + (1, 2))
    pts = np.concatenate([s, w, g], axis=-2)
    path_e = np.ascontiguousarray(pts[..., 0])
    path_n = np.ascontiguousarray(pts[..., 1])
    seg_len = np.ascontiguousarray(np.hypot(np.diff(path_e, axis=-1), np.diff(path_n, axis=-1)))
    return path_e, path_n, seg_len
