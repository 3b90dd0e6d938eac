"""What the simulated autopilot commands at its estimate: mission phases, arrival, the turn rate.

En route the vehicle follows the path with the model's guidance
(`mavplan.model.guidance.path_turn_rate`, the law the planner's rollout
uses, picked by ``icfg[I_LAW]``), switching to the next mission item inside
that item's acceptance radius (NAV_WAYPOINT param2) or past its end, like an
autopilot.  The vehicle believes it has arrived when its estimate is within
the last item's acceptance radius of ``G``; then it does what the last item
says (`FlightPlan.end_kind`): loiter circles ``G``
(`mavplan.model.guidance.circle_turn_rate`), land stops, a plain waypoint
ends the mission and the vehicle keeps circling ``G``.
"""

from __future__ import annotations

from numba import njit

from ..model.guidance import circle_turn_rate, path_turn_rate
from .layout import (
    C_CARROT,
    C_GAIN,
    C_LOITER_R,
    C_UMAX,
    END_LAND,
    I_END,
    I_LAW,
    PHASE_CIRCLING,
    PHASE_ENROUTE,
    PHASE_LANDED,
)

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)


@njit(**_JIT)
def guidance_command(e, n, psi, phase, seg, path_e, path_n, seg_len, accept_m, cfg, icfg):
    """Turn-rate command [rad/s] and new (phase, seg, arrived_now) at the estimate (e, n, psi).

    Arrival (the vehicle *believes* it is at G): the estimate is within
    accept_m[-1] of G while en route.  Then the phase becomes CIRCLING
    (waypoint and loiter ends) or LANDED (land end).
    """
    arrived_now = False
    if phase == PHASE_ENROUTE:
        g = path_e.shape[0] - 1
        r = accept_m[g]
        if (e - path_e[g]) ** 2 + (n - path_n[g]) ** 2 <= r * r:
            arrived_now = True
            phase = PHASE_LANDED if icfg[I_END] == END_LAND else PHASE_CIRCLING
            seg = path_e.shape[0] - 2
    if phase == PHASE_ENROUTE:
        u, seg = path_turn_rate(icfg[I_LAW], e, n, psi, path_e, path_n, seg_len, accept_m, seg, cfg[C_CARROT],
                                cfg[C_GAIN], cfg[C_UMAX])
        return u, phase, seg, arrived_now
    if phase == PHASE_CIRCLING:
        g = path_e.shape[0] - 1
        radius = cfg[C_LOITER_R]
        u = circle_turn_rate(e, n, psi, path_e[g], path_n[g], abs(radius), radius > 0.0, cfg[C_GAIN], cfg[C_UMAX])
        return u, phase, seg, arrived_now
    return 0.0, phase, seg, arrived_now
