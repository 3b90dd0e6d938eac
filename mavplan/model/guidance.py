"""Path following (docs/model.md "Path following"), numba-compilable: one law for planner and vehicle.

The path is the polyline ``W0 = S, W1 .. WK, W(K+1) = G`` given as
``path_e, path_n`` (K+2,) [m] with the segment lengths ``seg_len_m`` (K+1,)
[m] (`path_arrays` builds all three) and the acceptance radius of every
point ``accept_m`` (K+2,) [m] (`accept_radii` builds the planner's: the
switch radius everywhere).  Segment ``i`` runs from ``Wi`` to ``W(i+1)``;
the last segment ``K`` ends at ``G``.

`path_turn_rate` is called once per step with the active segment and
returns the turn-rate command and the (possibly advanced) active segment.
It is the one guidance of mavplan: the planner's rollout calls it on the
model state, the simulated vehicle (`mavplan.sim`) on its *estimate*.  It
does two things:

1. *Switching* (`switch_segment`, the same for every law): ``s`` =
   along-segment distance of the projection of ``p = (e, n)`` onto segment
   ``i``, clamped to ``[0, L_i]``.  Unless ``W(i+1)`` is ``G``: if ``s >=
   L_i`` or ``|p - W(i+1)| <= accept_m[i+1]``, advance ``i``, recompute
   ``s`` and test again.
2. *Steering* with the law named by its id (``law``):

   ``LAW_CARROT`` (rabbit-carrot, `carrot_steer`): carrot = the point at arc
   length ``s + carrot_m`` along the polyline from segment ``i`` on, clamped
   at ``G``; ``u = clip(gain * wrap(atan2(carrot - p) - psi), -u_max, u_max)``.

   A second law sits beside it: a ``LAW_*`` id, a ``*_steer`` function
   with the same inputs (the state, the path, the active segment and ``s``),
   and one more branch in `path_turn_rate`.

Degenerate paths: a zero-length segment (two equal consecutive points) has
``s = 0 = L_i`` and is therefore switched past at once; the carrot walk
steps over it.  If ``WK == G`` the last segment has zero length and the
carrot is ``G``.  If the carrot coincides with ``p``, ``atan2(0, 0) = 0``.

`circle_turn_rate` is the loiter law: the vehicle circles G with it once it
believes it has arrived (the planner's rollout ends at arrival).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import ScenarioError
from .angles import wrap_pi_scalar

_JIT = dict(cache=True, fastmath=False, error_model="numpy")

# guidance law ids (`path_turn_rate`'s `law`)
LAW_CARROT = 0
GUIDANCE_LAWS = {"carrot": LAW_CARROT}


def guidance_law_id(name: str) -> int:
    """The id of the law called `name` ("carrot"), or a ScenarioError naming the known ones."""
    try:
        return GUIDANCE_LAWS[name]
    except KeyError:
        raise ScenarioError(f"unknown guidance law {name!r}; known: {', '.join(GUIDANCE_LAWS)}") from None


@njit(inline="always", **_JIT)
def _clip(u, u_max):
    if u > u_max:
        return u_max
    if u < -u_max:
        return -u_max
    return u


@njit(inline="always", **_JIT)
def switch_segment(e, n, path_e, path_n, seg_len_m, accept_m, seg):
    """Switch past every point reached at (e [m], n [m]): inside its acceptance radius or projected past it.

    accept_m[i] is the acceptance radius of point i [m].  Never advances past
    the last segment (the one that ends at G).  Returns ``(seg, s)``: the
    active segment and the along-segment distance [m] of the projection
    onto it, clamped to ``[0, seg_len_m[seg]]``.
    """
    last = path_e.shape[0] - 2  # index of the segment that ends at G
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
            return seg, s
        r = accept_m[seg + 1]
        if s >= length or (e - bx) * (e - bx) + (n - by) * (n - by) <= r * r:
            seg += 1
            continue
        return seg, s


@njit(inline="always", **_JIT)
def carrot_steer(e, n, psi, path_e, path_n, seg_len_m, seg, s, carrot_m, gain, u_max):
    """Rabbit-carrot turn rate [rad/s]: steer at the point `carrot_m` [m] ahead of the projection `s` on `seg`."""
    last = path_e.shape[0] - 2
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
    psi_d = math.atan2(cn - n, ce - e)
    return _clip(gain * wrap_pi_scalar(psi_d - psi), u_max)


@njit(inline="always", **_JIT)
def path_turn_rate(law, e, n, psi, path_e, path_n, seg_len_m, accept_m, seg, carrot_m, gain, u_max):
    """Turn-rate command [rad/s] and active segment at state (e [m], n [m], psi [rad]).

    law: a ``LAW_*`` id; path_e, path_n, accept_m: (K+2,) [m]; seg_len_m:
    (K+1,) [m]; seg: active segment on entry (0 at the start); carrot_m [m];
    gain [1/s]; u_max [rad/s].  Returns ``(u, seg)``.  An unknown law id
    (callers check names with `guidance_law_id`) commands no turn.
    """
    seg, s = switch_segment(e, n, path_e, path_n, seg_len_m, accept_m, seg)
    if law == LAW_CARROT:
        return carrot_steer(e, n, psi, path_e, path_n, seg_len_m, seg, s, carrot_m, gain, u_max), seg
    return 0.0, seg


@njit(**_JIT)
def carrot_turn_rate(e, n, psi, path_e, path_n, seg_len_m, seg, carrot_m, switch_m, gain, u_max):
    """`path_turn_rate` with the carrot law and one acceptance radius `switch_m` [m] for every point.

    Allocates the radii on every call: for hand cases, not for step loops
    (those pass `accept_radii` once).  Returns ``(u, seg)``.
    """
    accept_m = np.full(path_e.shape[0], switch_m)
    return path_turn_rate(LAW_CARROT, e, n, psi, path_e, path_n, seg_len_m, accept_m, seg, carrot_m, gain, u_max)


@njit(**_JIT)
def circle_turn_rate(e, n, psi, ce, cn, radius_m, clockwise, gain, u_max):
    """Turn rate [rad/s] that flies a circle of `radius_m` [m] about (ce, cn) [m].

    Vector-field loiter: the desired course is the circle's tangent turned
    towards the circle by ``atan(k (d - R))``, ``k = 4 / R`` (d: distance
    from the centre); at ``d >> R`` it points at the centre.
    """
    d = math.sqrt((e - ce) ** 2 + (n - cn) ** 2)
    gamma = math.atan2(n - cn, e - ce)
    turn_in = math.pi / 2.0 + math.atan(4.0 * (d - radius_m) / radius_m)
    psi_d = gamma - turn_in if clockwise else gamma + turn_in
    return _clip(gain * wrap_pi_scalar(psi_d - psi), u_max)


def path_arrays(start_en, waypoints_en, goal_en):
    """Polyline arrays for `path_turn_rate`.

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


def accept_radii(n_points: int, switch_m: float, goal_m: float) -> np.ndarray:
    """The planner's acceptance radii (n_points,) [m]: 0 at S, `switch_m` at W1..WK, `goal_m` at G.

    Switching reads points 1..K only (S is never switched to, G ends the
    path); S and G get the values the simulated vehicle's plan gives them.
    """
    accept = np.full(int(n_points), float(switch_m))
    accept[0] = 0.0
    accept[-1] = float(goal_m)
    return accept
