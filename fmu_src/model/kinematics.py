"""Pseudo link (Fig. 4, eq. 5) and the club head.

The pseudo link runs from the shoulder to the club head (docs/model.md "Conventions", R2):

    l^2   = l1^2 + l2^2 + 2 l1 l2 cos th2
    alpha = atan2(l2 sin th2, l1 + l2 cos th2)
    theta = th1 + alpha                                                    (5)
    k     = d alpha / d th2 = l2 (l2 + l1 cos th2) / l^2                   (R2: not l1)
    dtheta = dth1 + k dth2
    ddtheta = ddth1 + k ddth2 - a3,   a3 = (l1^2 - l2^2) l1 l2 dth2^2 sin th2 / l^4

Impact is theta crossing 0 upward, where the head is straight below the shoulder.

Singular posture: with l1 = l2 and th2 = ±pi the head is on the shoulder, l = 0, and the
pseudo link has no direction (k and a3 divide by l^2 and l^4). :func:`dalpha` and
:func:`a3_term` raise :class:`SingularPostureError` (naming l1, l2, th2 and l) when
l^2 < ``L_SQ_MIN_REL * (l1 + l2)^2`` instead of dividing by zero or returning ~1e200.
"""

from __future__ import annotations

import math

#: [m] shortest pseudo link of a start posture (the head 1 mm from the shoulder, where the
#: pseudo-link angle is undefined)
L_START_MIN = 1e-3

#: Smallest (l / (l1 + l2))^2 for which k and a3 are evaluated: l >= 1e-6 (l1 + l2), a
#: head within a micrometre of the shoulder; closer, a3 ~ 1/l^4 leaves the float range.
L_SQ_MIN_REL = 1e-12


class SingularPostureError(ValueError):
    """The pseudo link has (almost) zero length: l1 = l2 and th2 = ±pi (see the module)."""


def pseudo_length_sq(th2: float, p) -> float:
    """l^2 [m2], squared length of the pseudo link."""
    return p.l1 * p.l1 + p.l2 * p.l2 + 2.0 * p.l1 * p.l2 * math.cos(th2)


def singular_posture_message(th2: float, p, l_sq: float) -> str:
    """Why the pseudo link of ``th2`` is singular: names l1, l2, theta2 and l."""
    ell = math.sqrt(max(l_sq, 0.0))
    return (f"pseudo-link length l = {ell!r} m with l1 = {p.l1!r} m, l2 = {p.l2!r} m, "
            f"theta2 = {th2!r} rad: the club head is on the shoulder (l1 = l2 and "
            f"theta2 = ±pi) and the pseudo link of eq. (5) has no direction; allowed: "
            f"l >= {math.sqrt(L_SQ_MIN_REL) * (p.l1 + p.l2)!r} m")


def _checked_length_sq(th2: float, p) -> float:
    l_sq = pseudo_length_sq(th2, p)
    if not l_sq >= L_SQ_MIN_REL * (p.l1 + p.l2) ** 2:  # also NaN
        raise SingularPostureError(singular_posture_message(th2, p, l_sq))
    return l_sq


def alpha(th2: float, p) -> float:
    """Angle of the pseudo link relative to the arm [rad]."""
    return math.atan2(p.l2 * math.sin(th2), p.l1 + p.l2 * math.cos(th2))


def alpha_inverse(alpha_: float, p) -> float:
    """Wrist angle th2 [rad] in (-pi, pi) with alpha(th2) = ``alpha_`` (the branch through 0).

    From l1 sin(alpha) = l2 sin(th2 - alpha); ``alpha_`` is clipped to the reachable range
    |alpha| <= asin(l2/l1) when l2 < l1.
    """
    s = p.l1 * math.sin(alpha_) / p.l2
    s = max(-1.0, min(1.0, s))
    return alpha_ + math.asin(s)


def dalpha(th2: float, p) -> float:
    """k = d alpha / d th2 [1] (model R2); :class:`SingularPostureError` at l ~ 0."""
    return p.l2 * (p.l2 + p.l1 * math.cos(th2)) / _checked_length_sq(th2, p)


def a3_term(th2: float, dth2: float, p) -> float:
    """a3 of eq. (11) [rad/s2]: minus the velocity-product part of ddtheta;
    :class:`SingularPostureError` at l ~ 0."""
    l_sq = _checked_length_sq(th2, p)
    return ((p.l1 * p.l1 - p.l2 * p.l2) * p.l1 * p.l2 * dth2 * dth2 * math.sin(th2)
            / (l_sq * l_sq))


def pseudo_link(th1: float, th2: float, dth1: float, dth2: float, p) -> tuple[float, float]:
    """Output map Y(x) of eq. (5): ``(theta [rad], dtheta [rad/s])``."""
    return th1 + alpha(th2, p), dth1 + dalpha(th2, p) * dth2


def club_head(th1, th2, dth1, dth2, p) -> tuple[float, float, float, float]:
    """Club-head position and velocity ``(x [m], y [m], vx [m/s], vy [m/s])``.

    Origin at the shoulder, x horizontal (positive in the downswing direction at impact),
    y up.
    """
    s1, c1 = math.sin(th1), math.cos(th1)
    s12, c12 = math.sin(th1 + th2), math.cos(th1 + th2)
    w12 = dth1 + dth2
    return (p.l1 * s1 + p.l2 * s12, -p.l1 * c1 - p.l2 * c12,
            p.l1 * c1 * dth1 + p.l2 * c12 * w12, p.l1 * s1 * dth1 + p.l2 * s12 * w12)


def head_speed(th1, th2, dth1, dth2, p) -> float:
    """Club-head speed |v| [m/s]."""
    _, _, vx, vy = club_head(th1, th2, dth1, dth2, p)
    return math.hypot(vx, vy)
