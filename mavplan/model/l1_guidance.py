"""ArduPlane's L1 path following and waypoint switching, numba-compilable.

This is the lateral guidance a fixed-wing ArduPilot autopilot flies a
mission with (the L1 law of Park, Deyst and How, 2004, as ArduPilot's
``AP_L1_Control`` modifies it), written from its published behaviour so that
a plan can be rolled out the way the autopilot will fly it.  Frame: local
east/north [m]; headings and track angles counter-clockwise from east [rad]
(the convention of `mavplan.model.guidance`); a positive turn rate turns
left.  ArduPilot's own sign (positive lateral acceleration = right turn) is
converted at the output.

One step of `l1_turn_rate`, for the aircraft at ``p = (e, n)`` with ground
velocity ``v = (ve, vn)`` tracking the line from ``A`` to ``B``:

1. ``L1 = period * damping * |v| / pi``: the look-ahead distance grows with
   ground speed so that the loop keeps the period and damping it is tuned
   for.
2. Branch on where ``p`` is:
   - more than ``L1`` from ``A`` and behind it (outside a +-135 deg cone
     ahead of ``A`` along ``AB``): fly to ``A``;
   - more than 3 s of ground speed beyond ``B`` along the track: fly to ``B``;
   - otherwise follow the line: ``Nu2`` = angle of ``v`` relative to ``AB``,
     ``Nu1 = asin(clip(xtrack / L1, -sin 45 deg, sin 45 deg))`` (capture at
     45 deg at most), plus the cross-track integrator (grows by ``gain * Nu1 *
     dt`` while ``|Nu1| < 5 deg``, clipped to +-0.1 rad, reset when ``dt_s``
     exceeds 0.1 s), ``Nu = Nu1 + Nu2``.
   "Fly to X" uses ``Nu`` = angle of ``v`` relative to the direction from
   ``p`` to ``X``.
3. Indecision guard: when ``|Nu|`` and the previous ``|Nu|`` both exceed
   0.9 pi, the bearing to ``B`` is more than 120 deg off the heading and the
   sign flipped, keep the previous ``Nu``.
4. ``Nu`` clipped to +-pi/2; lateral acceleration ``a = 4 damping^2 |v|^2 /
   L1 * sin(Nu)`` [m/s^2].
5. Bank ``phi = atan(a / g)`` clipped to +-roll limit (ArduPlane also scales
   by cos(pitch), about 1 in cruise, and lowers the limit only below
   ``AIRSPEED_MIN`` times a load factor, which a cruising plane never
   reaches); a coordinated turn at airspeed ``V`` turns at ``g tan(phi) / V``.

``A`` is the previous waypoint on a cross-tracked leg.  ArduPlane does not
cross-track the first leg after a takeoff (nor a leg it was sent to
directly): there it passes its current position as ``A`` on every update,
which makes the law a pure pursuit of ``B`` (the cross-track error is 0).

Waypoint switching (`waypoint_reached`): a NAV_WAYPOINT completes when the
aircraft is within its acceptance distance of ``B`` or past the line through
``B`` perpendicular to ``AB`` (its "finish line").  `acceptance_distance_m`:
the item's own radius (param2, stored in one byte: 1..255 m) when set;
otherwise ``min(WP_RADIUS * EAS2TAS^2, L1)`` scaled down linearly by
``|turn| / 90 deg`` for turns gentler than 90 deg (``turn`` = the change of
course at ``B``; 90 deg when the next item has no course).
"""

from __future__ import annotations

import math

from numba import njit

from .angles import wrap_pi_scalar

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}

SIN_CAPTURE = 0.7071  # sin(45 deg): largest track-capture angle Nu1
XTRACK_I_MAX_RAD = 0.1  # cross-track integrator clip
XTRACK_I_BAND_RAD = math.radians(5.0)  # the integrator only runs while |Nu1| is below this
DT_RESET_S = 0.1  # a longer step resets the integrator (and counts as 0.1 s)
BEHIND_COS = -0.7071  # cos(135 deg): "behind A"
PAST_B_S = 3.0  # beyond B by this many seconds of ground speed: fly back to B
NU_INDECISION_RAD = 0.9 * math.pi
INDECISION_BEARING_RAD = math.radians(120.0)
MIN_GROUNDSPEED_MPS = 0.1


@njit(inline="always", **_JIT)
def l1_distance_m(period_s, damping, groundspeed_mps):
    """L1 look-ahead distance [m] for NAVL1_PERIOD [s], NAVL1_DAMPING [-] and ground speed [m/s]."""
    return period_s * damping * max(groundspeed_mps, MIN_GROUNDSPEED_MPS) / math.pi


@njit(**_JIT)
def l1_turn_rate(e, n, psi, ve, vn, airspeed_mps, ae, an, be, bn, xtrack_i, last_nu, dt_s,
                 period_s, damping, xtrack_i_gain, roll_limit_rad, g_mps2):
    """One L1 step towards the line A -> B.

    e, n [m]: position; psi [rad]: heading (CCW from east; used when the ground
    speed is below 0.1 m/s and by the indecision guard); ve, vn [m/s]: ground
    velocity; airspeed_mps [m/s]: for the coordinated turn rate; ae, an, be, bn
    [m]: A and B; xtrack_i [rad], last_nu [rad]: state from the previous step
    (0, 0 at the start of a flight); dt_s [s]: time since the previous step;
    period_s [s], damping [-], xtrack_i_gain [1/s]: NAVL1_PERIOD, NAVL1_DAMPING,
    NAVL1_XTRACK_I; roll_limit_rad [rad]; g_mps2 [m/s^2].

    Returns ``(u, bank, xtrack_i, nu, l1_m, xtrack_m)``: turn-rate command
    [rad/s] (positive = left), commanded bank [rad] (positive = right wing
    down, ArduPilot's sign), the integrator and ``Nu`` (before its +-pi/2 clip)
    to pass back next step, the L1 distance [m] and the cross-track error [m]
    (positive = left of the track).
    """
    if dt_s > DT_RESET_S:
        dt_s = DT_RESET_S
        xtrack_i = 0.0
    gs = math.hypot(ve, vn)
    if gs < MIN_GROUNDSPEED_MPS:
        gs = MIN_GROUNDSPEED_MPS
        ve = gs * math.cos(psi)
        vn = gs * math.sin(psi)
    l1_m = l1_distance_m(period_s, damping, gs)
    k_l1 = 4.0 * damping * damping
    # unit vector along the track (to B directly if A and B coincide)
    tx = be - ae
    ty = bn - an
    ab_len = math.hypot(tx, ty)
    if ab_len < 1e-6:
        tx = be - e
        ty = bn - n
        if math.hypot(tx, ty) < 1e-6:
            tx = math.cos(psi)
            ty = math.sin(psi)
    t_len = math.hypot(tx, ty)
    tx /= t_len
    ty /= t_len
    # aircraft relative to A; cross-track positive on the left (CCW side) of A->B
    rx = e - ae
    ry = n - an
    xtrack_m = tx * ry - ty * rx
    along_m = rx * tx + ry * ty
    dist_a = math.hypot(rx, ry)
    if dist_a > l1_m and along_m / max(dist_a, 1.0) < BEHIND_COS:
        nu = _angle_of_velocity_to(ve, vn, ae - e, an - n)  # fly to A
    elif along_m > ab_len + gs * PAST_B_S:
        nu = _angle_of_velocity_to(ve, vn, be - e, bn - n)  # fly back to B
    else:
        # Nu2: how far the velocity points left of the track, so that a positive Nu turns right (ArduPilot's sign)
        nu2 = math.atan2(vn * tx - ve * ty, ve * tx + vn * ty)
        s1 = xtrack_m / max(l1_m, 0.1)
        if s1 > SIN_CAPTURE:
            s1 = SIN_CAPTURE
        elif s1 < -SIN_CAPTURE:
            s1 = -SIN_CAPTURE
        nu1 = math.asin(s1)
        if xtrack_i_gain <= 0.0:
            xtrack_i = 0.0
        elif abs(nu1) < XTRACK_I_BAND_RAD:
            xtrack_i += nu1 * xtrack_i_gain * dt_s
            if xtrack_i > XTRACK_I_MAX_RAD:
                xtrack_i = XTRACK_I_MAX_RAD
            elif xtrack_i < -XTRACK_I_MAX_RAD:
                xtrack_i = -XTRACK_I_MAX_RAD
        nu = nu1 + xtrack_i + nu2
    # indecision guard: pointing away from B with a sign flip of a near-reverse Nu
    if abs(nu) > NU_INDECISION_RAD and abs(last_nu) > NU_INDECISION_RAD and nu * last_nu < 0.0:
        bearing_b = math.atan2(bn - n, be - e)
        if abs(wrap_pi_scalar(bearing_b - psi)) > INDECISION_BEARING_RAD:
            nu = last_nu
    nu_out = nu
    if nu > 0.5 * math.pi:
        nu = 0.5 * math.pi
    elif nu < -0.5 * math.pi:
        nu = -0.5 * math.pi
    lat_acc = k_l1 * gs * gs / l1_m * math.sin(nu)
    bank = math.atan(lat_acc / g_mps2)
    if bank > roll_limit_rad:
        bank = roll_limit_rad
    elif bank < -roll_limit_rad:
        bank = -roll_limit_rad
    u = -g_mps2 * math.tan(bank) / max(airspeed_mps, 1.0)
    return u, bank, xtrack_i, nu_out, l1_m, xtrack_m


@njit(inline="always", **_JIT)
def _angle_of_velocity_to(ve, vn, dx, dy):
    """Angle [rad] from the velocity to the direction (dx, dy), positive when the direction is to the right."""
    d = math.hypot(dx, dy)
    if d <= 0.0:
        return 0.0
    ux = dx / d
    uy = dy / d
    return math.atan2(vn * ux - ve * uy, ve * ux + vn * uy)


@njit(**_JIT)
def acceptance_distance_m(item_radius_m, wp_radius_m, l1_m, turn_rad, eas2tas):
    """Distance [m] from B at which ArduPlane counts a NAV_WAYPOINT as reached.

    item_radius_m [m]: the item's acceptance radius (param2; 0 = unset; the
    vehicle keeps its integer part modulo 256); wp_radius_m [m]: WP_RADIUS;
    l1_m [m]: the current L1 distance; turn_rad [rad]: course change at B (pass
    pi/2 when unknown); eas2tas [-]: true/equivalent airspeed ratio (1 at sea
    level, ~1.05 at 1000 m).
    """
    r = float(int(item_radius_m) % 256) if item_radius_m >= 1.0 else 0.0
    if r > 0.0:
        return r
    d90 = min(wp_radius_m * eas2tas * eas2tas, l1_m)
    a = abs(turn_rad)
    if a >= 0.5 * math.pi:
        return d90
    return d90 * a / (0.5 * math.pi)


@njit(inline="always", **_JIT)
def past_finish_line(e, n, ae, an, be, bn):
    """True when (e, n) [m] projects onto A -> B at or beyond B (or A == B)."""
    dx = be - ae
    dy = bn - an
    len2 = dx * dx + dy * dy
    if len2 <= 0.0:
        return True
    return ((e - ae) * dx + (n - an) * dy) / len2 >= 1.0


@njit(**_JIT)
def waypoint_reached(e, n, ae, an, be, bn, acceptance_m):
    """ArduPlane's verify_nav_wp: within ``acceptance_m`` [m] of B, or past B's finish line."""
    if math.hypot(be - e, bn - n) <= acceptance_m:
        return True
    return past_finish_line(e, n, ae, an, be, bn)


@njit(inline="always", **_JIT)
def bank_lag(bank_rad, bank_cmd_rad, dt_s, tau_s):
    """First-order roll response [rad]: ``bank`` moves toward the command with time constant ``tau_s`` [s]."""
    if tau_s <= 0.0:
        return bank_cmd_rad
    k = min(dt_s / tau_s, 1.0)
    return bank_rad + k * (bank_cmd_rad - bank_rad)
