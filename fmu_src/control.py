"""The energy controller: target dynamics + PCH energy control (paper section III).

Pseudo energy (14), with the stop energy in normalised units (model R3)::

    E = dtheta^2/2 + omega^2 theta^2/2 + E_st

Target levels: before impact E_i* = v_x^2 / (2 L^2), L = l1 + l2 (10); after impact the
smoothed level (17) with the finish value omega^2 theta_f^2 / 2 (model R1)::

    E_f*(theta) = E_i* - a theta^3 - b theta^2 - c theta    (0 <= theta < theta_f)
    E_f*(theta) = omega^2 theta_f^2 / 2                       (theta >= theta_f, R7)

Implicit law (11)/(19): the pseudo-link acceleration ddtheta = a1 (tau1 - N1) +
a2 (tau2 + tau_st - N2) - a3 is made equal to the target dynamics ``v``::

    pre  (15), theta < 0 :  v = -omega^2 theta - K_e (E - E_i*) dtheta
                            tau1 = -K_H (E - E_i*)(dth1 - dth2) + omega^2 theta
    post (20), theta >= 0:  v = -omega^2 (theta - theta_f (1 - exp(-q theta)))
                                - K_ef (E - E_f*) dtheta
                            tau1 = -K_Hf (E - E_f*)(dth1 - dth2) + omega^2 theta - dE_f*/dtheta
    both:                   tau2 = (v + a1 N1 + a2 N2 + a3 - a1 tau1) / a2 - tau_st

(R6: the "gravity item" is d(E - E*)/dth1.) Torque limitation and compensation (22), in
the order of model R9: if |tau2| > tau2_max, tau2over = tau2 - sign(tau2) tau2_max,
tau1' = tau1 + a2 tau2over / a1, tau2' = sign(tau2) tau2_max; then tau1' is clipped to
±tau1_max (the only step that changes ddtheta).

Planned mode (``mode = 1``) adds golfrig's documented fixes (docs/planner.md):

* fix 1, target energy margin: E_i* is multiplied by ``E_margin`` (found offline by
  :func:`rigs.planner.plan_energy_margin` so the simulated impact speed equals v_x);
  the post-impact polynomial starts at the same level, so E* stays continuous at theta=0.
* fix 2, posture term in the null space of the output: ``dtau1 = -a2 u / det(M^-1)``
  with ``u = -K_post (th2 - theta2_post) - D_post dth2`` a desired wrist acceleration.
  Because tau2 is computed *after* tau1 from the implicit law, tau2 absorbs
  ``-(a1/a2) dtau1`` and ddtheta is unchanged (see :func:`null_space_torque`).

* fix 4, the start posture: at theta = 0 exactly the paper's switch picks the post-impact
  law (20). A swing starts there, moving backward, so planned mode uses (15) when
  theta = 0 and dtheta <= 0 (with (20) the first 1 ms step gave a push 11 times R8's and
  an impact ~20 ms early; literal mode keeps the paper's switch as printed).

The controller knows the plant model (R12): ``pm`` is a PlantParams of its model.
"""

from __future__ import annotations

import math
from collections import namedtuple

from .dynamics import bias, inverse_mass_matrix
from .kinematics import a3_term, alpha, alpha_inverse, dalpha, pseudo_link
from .stops import stop_energy, stop_torque

ControlOutput = namedtuple(
    "ControlOutput",
    "tau1 tau2 theta dtheta E E_star phase comp_active tau2_over tau1_unlimited")
ControlOutput.__doc__ = """Result of :func:`control_law`.

tau1, tau2 : commanded motor torques after compensation and limits [N.m]
theta, dtheta : pseudo-link angle [rad] and speed [rad/s] (eq. 5)
E, E_star : pseudo energy (14) and its current target (10)/(17) [rad2/s2]
phase : 0 before impact (law 15), 1 after (law 20)
comp_active : 1.0 when the torque compensation (22) moved torque to the shoulder
tau2_over : the part of tau2 beyond its limit that was moved [N.m]
tau1_unlimited : tau1' before the shoulder clip [N.m]
"""


class ModelError(ValueError):
    """The controller's plant model violates an assumption of the law (e.g. a1 <= 0)."""


#: Smallest |a1| [1/(kg.m2)] for which the compensation (22) is attempted (model R11).
A1_MIN = 1e-6


def impact_energy(v_x: float, pm) -> float:
    """E_i* of eq. (10) [rad2/s2] for hitting speed ``v_x`` [m/s], L = l1 + l2."""
    L = pm.l1 + pm.l2
    return v_x * v_x / (2.0 * L * L)


def finish_energy(omega: float, theta_f: float) -> float:
    """Pseudo potential energy at the finish, omega^2 theta_f^2 / 2 (model R1)."""
    return 0.5 * omega * omega * theta_f * theta_f


def derive_b(E_i: float, E_fin: float, theta_f: float, a: float, c: float) -> float:
    """The quadratic coefficient b of (17) from its constraint.

    Rule: ``a`` and ``c`` are inputs (paper: a = 0, c = 1.7611) and ``b`` makes
    ``E_i* - a theta_f^3 - b theta_f^2 - c theta_f = E_fin`` hold exactly, with the finish
    level ``E_fin`` = omega^2 theta_f^2 / 2 (R1; minus ``dE_finish`` in planned mode).
    """
    return (E_i - E_fin - a * theta_f ** 3 - c * theta_f) / theta_f ** 2


def target_energy_post(theta: float, poly, theta_f: float) -> tuple[float, float]:
    """E_f*(theta) of (17) and its derivative dE_f*/dtheta; held at E_fin for
    theta >= theta_f (R7). ``poly = (E_i, a, b, c, E_fin)`` from :func:`polynomial`."""
    E_i, a, b, c, E_fin = poly
    if theta >= theta_f:
        return E_fin, 0.0
    return (E_i - ((a * theta + b) * theta + c) * theta,
            -((3.0 * a * theta + 2.0 * b) * theta + c))


def target_acceleration(theta: float, dtheta: float, E: float, E_star: float, phase: int,
                        pc) -> float:
    """The target dynamics' ddtheta [rad/s2]: eq. (6) before impact (phase 0), eq. (18)
    after (phase 1), for pseudo energy ``E`` and target ``E_star`` [rad2/s2]."""
    w2 = pc.omega * pc.omega
    if phase == 0:
        return -w2 * theta - pc.K_e * (E - E_star) * dtheta
    return (-w2 * (theta - pc.theta_f * (1.0 - math.exp(-pc.q * theta)))
            - pc.K_ef * (E - E_star) * dtheta)


def pseudo_energy(theta: float, dtheta: float, th2: float, omega: float, pm) -> float:
    """E of eq. (14) [rad2/s2]; E_st in normalised units (R3)."""
    return 0.5 * dtheta * dtheta + 0.5 * omega * omega * theta * theta + stop_energy(th2, pm)


def law_coefficients(th2: float, pm) -> tuple[float, float, float]:
    """``(a1, a2, detinv)`` of eq. (11): a1 = n11 + k n21, a2 = n12 + k n22, det(M^-1)."""
    n11, n12, n22 = inverse_mass_matrix(th2, pm)
    k = dalpha(th2, pm)
    return n11 + k * n12, n12 + k * n22, n11 * n22 - n12 * n12


def null_space_torque(u: float, a2: float, detinv: float) -> float:
    """Shoulder torque that gives wrist acceleration ``u`` [rad/s2] without changing ddtheta.

    With tau2 following from the implicit law, a shoulder torque ``d`` comes with
    ``-(a1/a2) d`` on the wrist, and ddth2 changes by ``-det(M^-1) d / a2``.
    """
    return -a2 * u / detinv


def posture_acceleration(theta: float, th2: float, dth2: float, phase: int, dtheta: float,
                         pc, pm):
    """Planned-mode wrist acceleration target u [rad/s2] of fix 2, or ``None`` (off).

    Backswing (phase 0, dtheta < 0): PD with ``K_pre``, ``D_pre`` to the wrist angle whose
    alpha keeps the shoulder at ``theta1_min + theta1_margin`` (alpha_ref = theta - that,
    never positive), cocking no deeper than ``theta2_pre`` (into the clockwise stop).
    Downswing (phase 0, dtheta >= 0): off, the paper's tau1 and a free release.
    Follow-through (phase 1): PD to ``theta2_post`` with ``K_post``, ``D_post`` (the finish
    posture).
    """
    if phase == 0:
        if dtheta >= 0.0 or (pc.K_pre == 0.0 and pc.D_pre == 0.0):
            return None
        alpha_ref = max(min(0.0, theta - (pm.theta1_min + pc.theta1_margin)),
                        alpha(pc.theta2_pre, pm))
        return -pc.K_pre * (th2 - alpha_inverse(alpha_ref, pm)) - pc.D_pre * dth2
    if pc.K_post == 0.0 and pc.D_post == 0.0:
        return None
    return -pc.K_post * (th2 - pc.theta2_post) - pc.D_post * dth2


def polynomial(pc, pm) -> tuple[float, float, float, float, float]:
    """``(E_i*, a, b, c, E_fin)`` in force for controller parameters ``pc`` and model ``pm``.

    Literal mode: E_i* of (10), E_fin = omega^2 theta_f^2 / 2. Planned mode: E_i* times
    ``E_margin`` (fix 1) and E_fin lowered by ``dE_finish`` (fix 3). ``b`` is derived by
    :func:`derive_b` unless ``abc_given``.
    """
    planned = pc.mode >= 0.5
    E_i = impact_energy(pc.v_x, pm) * (pc.E_margin if planned else 1.0)
    E_fin = finish_energy(pc.omega, pc.theta_f) - (pc.dE_finish if planned else 0.0)
    b = pc.b if pc.abc_given >= 0.5 else derive_b(E_i, E_fin, pc.theta_f, pc.a, pc.c)
    return E_i, pc.a, b, pc.c, E_fin


def control_law(th1: float, th2: float, dth1: float, dth2: float, pc, pm,
                poly=None) -> ControlOutput:
    """Torque commands of the energy controller, eqs. (15), (20), (22).

    Parameters
    ----------
    th1, th2 : float [rad]        measured shoulder and wrist angles
    dth1, dth2 : float [rad/s]    measured joint speeds
    pc : ControllerParams         gains and targets
    pm : PlantParams              the controller's model of the plant
    poly : tuple, optional        ``polynomial(pc, pm)``, precomputed by the caller

    Raises
    ------
    ModelError
        if a1 is too small for the compensation (22) (model R11).
    """
    poly = poly if poly is not None else polynomial(pc, pm)
    w2 = pc.omega * pc.omega
    theta, dtheta = pseudo_link(th1, th2, dth1, dth2, pm)
    E = pseudo_energy(theta, dtheta, th2, pc.omega, pm)
    a1, a2, detinv = law_coefficients(th2, pm)
    n1, n2 = bias(th1, th2, dth1, dth2, pm)
    tau_st = stop_torque(th2, dth2, pm)
    planned = pc.mode >= 0.5

    # R7: memoryless switch on the sign of theta; at theta = 0 the paper's "otherwise" is
    # (20). Planned mode (fix 4) reads theta = 0 moving backward (dtheta <= 0, the start
    # posture) as before impact: the first step of a swing from rest gets (15), not (20).
    if theta < 0.0 or (planned and theta == 0.0 and dtheta <= 0.0):
        phase = 0
        E_star = poly[0]
        err = E - E_star
        v = target_acceleration(theta, dtheta, E, E_star, 0, pc)
        tau1 = -pc.K_H * err * (dth1 - dth2) + w2 * theta
    else:
        phase = 1
        E_star, dE_star = target_energy_post(theta, poly, pc.theta_f)
        err = E - E_star
        v = target_acceleration(theta, dtheta, E, E_star, 1, pc)
        tau1 = -pc.K_Hf * err * (dth1 - dth2) + w2 * theta - dE_star

    rhs_law = v + a1 * n1 + a2 * n2 + a3_term(th2, dth2, pm)  # = a1 tau1 + a2 (tau2 + tau_st)
    if planned:
        u = posture_acceleration(theta, th2, dth2, phase, dtheta, pc, pm)
        if u is not None:  # fix 2: set ddth2 = u along the null space of the output
            n11, n12, n22 = inverse_mass_matrix(th2, pm)
            ddth2 = n12 * (tau1 - n1) + n22 * ((rhs_law - a1 * tau1) / a2 - n2)
            tau1 += null_space_torque(u - ddth2, a2, detinv)
    tau2 = (rhs_law - a1 * tau1) / a2 - tau_st

    tau2_over = 0.0
    comp = 0.0
    if abs(tau2) > pm.tau2_max:
        if a1 < A1_MIN:
            raise ModelError(
                f"a1 = {a1!r} 1/(kg.m2) at theta2 = {th2!r} rad: the torque compensation (22) "
                f"needs a1 > {A1_MIN} (model R11: add inertia at the wrist)")
        lim = math.copysign(pm.tau2_max, tau2)
        tau2_over = tau2 - lim
        tau1 = tau1 + a2 * tau2_over / a1
        tau2 = lim
        comp = 1.0
    tau1_unlimited = tau1
    tau1 = min(max(tau1, -pm.tau1_max), pm.tau1_max)
    return ControlOutput(tau1, tau2, theta, dtheta, E, E_star, phase, comp, tau2_over,
                         tau1_unlimited)
