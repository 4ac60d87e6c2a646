"""Magnetic/viscous joint stops of the wrist, eq. (2), and their stored energy (12)–(13).

    tau_st = b0 (1 - exp(-b1 th_s)),      th_s = (th2 - th_stlim) / sigma          (2)

Clockwise stop (th2 < th_stlim = -120°): b0 < 0, th_s < 0, so tau_st > 0 pushes the club
counter-clockwise; counter-clockwise stop (th2 > +120°): b0 > 0, b1 < 0, tau_st < 0
(model R4). Inside ±120° the torque is zero.

Stored energy (model R3: the paper's (12)–(13) print exp(b0 th_s) and a wrong sign):

    E_st = -∫_0^th_s tau_st dth_s = -b0 th_s - (b0/b1) (exp(-b1 th_s) - 1)   >= 0

in the stop's normalised units (per unit th_s), which is how E_st enters the pseudo energy
(14). The physical stored energy is ``sigma * E_st`` [J].

The paper's shock absorber is not in eq. (2); ``c_stop`` adds an optional viscous torque
``-c_stop * dth2`` inside the stop regions (model R5, default 0).
"""

from __future__ import annotations

import math

#: Largest exponent evaluated; beyond it the stop torque is astronomically large anyway
#: (exp(200) ~ 1e87) and this keeps a diverging run from raising OverflowError mid-step.
_EXP_CAP = 200.0


def _stop_region(th2: float, p):
    """Return ``(th_s, b0, b1)`` of the stop ``th2`` is in, or ``None`` inside the free range."""
    if th2 < p.cw_theta_lim:
        return (th2 - p.cw_theta_lim) / p.sigma, p.cw_b0, p.cw_b1
    if th2 > p.ccw_theta_lim:
        return (th2 - p.ccw_theta_lim) / p.sigma, p.ccw_b0, p.ccw_b1
    return None


def stop_torque_elastic(th2: float, p) -> float:
    """Elastic (magnetic) stop torque of eq. (2) [N.m]."""
    r = _stop_region(th2, p)
    if r is None:
        return 0.0
    th_s, b0, b1 = r
    return b0 * (1.0 - math.exp(min(-b1 * th_s, _EXP_CAP)))


def stop_torque(th2: float, dth2: float, p) -> float:
    """Total passive stop torque tau_st [N.m]: eq. (2) plus the optional absorber."""
    r = _stop_region(th2, p)
    if r is None:
        return 0.0
    th_s, b0, b1 = r
    return b0 * (1.0 - math.exp(min(-b1 * th_s, _EXP_CAP))) - p.c_stop * dth2


def stop_energy(th2: float, p) -> float:
    """Stored elastic energy E_st of (12)–(13), corrected (R3), normalised units [N.m]."""
    r = _stop_region(th2, p)
    if r is None:
        return 0.0
    th_s, b0, b1 = r
    return -b0 * th_s - (b0 / b1) * math.expm1(min(-b1 * th_s, _EXP_CAP))


def stop_energy_phys(th2: float, p) -> float:
    """Physical elastic energy stored in the stops [J] = sigma * E_st."""
    return p.sigma * stop_energy(th2, p)
