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

Planned mode (``mode = 1``) adds golfrig's documented fixes (docs/model.md):

* fix 1, target energy margin: the pre-impact E_i* is multiplied by ``E_margin`` (found
  offline by :func:`rigs.plan.planner.plan_energy_margin` so the simulated impact speed equals
  v_x). The post-impact polynomial starts at ``E_post_margin`` times E_i* (default 1:
  the energy the arm really has at impact). Starting it at the margined level, as
  before, left E - E_f* ~ -(E_margin - 1) E_i* right after impact, and the energy term
  then *accelerated* the follow-through (K_ef * 40 * 25 ~ 760 rad/s2 on the heavy club
  at E_margin = 1.2) until the arm overshot theta_f by 2.5 rad.
* fix 2, posture term in the null space of the output: ``dtau1 = -a2 u / det(M^-1)``
  with ``u = -K_post (th2 - theta2_post) - D_post dth2`` a desired wrist acceleration.
  Because tau2 is computed *after* tau1 from the implicit law, tau2 absorbs
  ``-(a1/a2) dtau1`` and ddtheta is unchanged (see :func:`null_space_torque`).

* fix 4, the start posture: at theta = 0 exactly the paper's "otherwise" picks the
  post-impact law (20). The law is continuous-time and a swing starts there moving
  backward, so theta is negative at once: both modes use (15) when theta = 0 and
  dtheta <= 0 (with (20) the first 1 ms step gave a push 11 times R8's and an impact
  ~20 ms early). This is the printed law's continuous-time meaning (model R7).
* fix 5, torque allocation (planned mode): the law gives the value R of
  a1 tau1 + a2 tau2 that makes ddtheta equal its target, and a preferred tau1 (PCH term
  plus posture term). :func:`allocate` picks (tau1, tau2) inside the box of the magnitude
  limits and the slew limits ``tau1_rate_max``, ``tau2_rate_max`` around the previous
  command (:func:`slew_box`): first |a1 tau1 + a2 tau2 - R| as small as the box allows,
  then tau1 closest to the preferred one (along the null space). This replaces (22) and
  the clip of R9 in planned mode; without slew limits and with a1 > 0 it equals them.
  Literal mode keeps (22) exactly and ignores the slew limits.
* fix 6, a finish that only damps (planned mode, after impact): the energy error of (18)
  is at least ``err_floor_share * dE_finish`` (:func:`target_acceleration`), and past
  theta_f the finish level follows the pseudo potential (:func:`target_energy_post`).

* fix 11, the head-speed loop (planned mode, ``speed_loop``, default on; issue 21): before
  impact the target and the factor on the energy error come from
  :func:`speed_loop_target`. While theta falls the target is at most
  omega^2 theta_top^2 / 2 (unless fix 7's ``theta_back`` is set) and the pump from rest is
  at least ``pump_ratio`` times the critical rate 2 omega, so the top is where E reaches
  it on any robot; in the downswing the target is the energy v_x needs at impact with the
  measured pseudo-link length, E_pre (l1 + l2)^2 / l_w^2 + E_st, with the gain ``K_v``;
  over the last ``theta_m`` of the downswing the target blends into the energy v_x needs
  with the wrist extrapolated to impact, compared with the kinetic part of E (the trim),
  so a robot ahead of the model's swing brakes before impact (``theta_m = 0``: off).

* fix 12, a start the law defines (planned mode, ``start_push``; issue 21 item 7): while
  theta falls or rests and E < start_push^2, the target acceleration of (6) is at most
  -start_rate (start_push + dtheta): from rest the backswing starts at
  start_rate start_push rad/s2 and hands over to the pump where dtheta = -start_push,
  so the swing no longer hangs on the start state's push (theta = dtheta = 0 is an
  equilibrium of (6), and static friction can swallow a small push).

Literal mode (``mode = 0``) uses the paper's printed a, b, c (``abc_given`` is implied).

The controller knows the plant model (R12): ``pm`` is a PlantParams of its model.
"""

from __future__ import annotations

import math
from collections import namedtuple

from fmu_src.model.dynamics import bias, inverse_mass_matrix
from fmu_src.model.kinematics import (
    a3_term,
    alpha,
    alpha_inverse,
    dalpha,
    pseudo_length_sq,
    pseudo_link,
)
from fmu_src.model.stops import stop_energy, stop_torque

ControlOutput = namedtuple(
    "ControlOutput",
    "tau1 tau2 theta dtheta E E_star phase comp_active tau2_over tau1_unlimited "
    "ddtheta_err")
ControlOutput.__doc__ = """Result of :func:`control_law`.

tau1, tau2 : commanded motor torques after compensation and limits [N.m]
theta, dtheta : pseudo-link angle [rad] and speed [rad/s] (eq. 5)
E, E_star : pseudo energy (14) and its current target (10)/(17) [rad2/s2]
phase : 0 before impact (law 15), 1 after (law 20)
comp_active : 1.0 when the torque compensation (22) moved torque to the shoulder (literal
    mode) or the allocation moved the law's torques (planned mode, fix 5)
tau2_over : the part of tau2 beyond its limit that was moved (literal); the law's tau2
    minus the allocated one (planned) [N.m]
tau1_unlimited : tau1' before the shoulder clip (literal); the law's tau1 before the
    allocation (planned) [N.m]
ddtheta_err : the achieved minus the target pseudo-link acceleration of (6)/(18) caused by
    the limits [rad/s2] (0 whenever the limits allow the target)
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
    """E_f*(theta) of (17) and its derivative dE_f*/dtheta, for ``poly = (E_post, a, b, c,
    E_fin, E_pre, w2_over)`` from :func:`polynomial`.

    Beyond the finish (theta >= theta_f) the level is held at E_fin (R7, literal mode:
    ``w2_over = 0``) or, in planned mode (fix 6, ``w2_over = omega^2``), follows the pseudo
    potential: E_fin + omega^2 (theta^2 - theta_f^2) / 2. Held, an overshoot past theta_f
    leaves E - E_f* ~ omega^2 (theta^2 - theta_f^2) / 2, and the energy term of (18) then
    acts as a damper of K_ef times that (~200 1/s at 2.4 rad past theta_f): the arm creeps
    back at 0.25 rad/s and needs ~10 s. Following, the error stays the kinetic part plus
    dE_finish, a plain damped return. Both are continuous at theta_f.
    """
    E_i, a, b, c, E_fin = poly[:5]
    if theta >= theta_f:
        w2 = poly[6] if len(poly) > 6 else 0.0
        return E_fin + 0.5 * w2 * (theta * theta - theta_f * theta_f), w2 * theta
    return (E_i - ((a * theta + b) * theta + c) * theta,
            -((3.0 * a * theta + 2.0 * b) * theta + c))


def target_acceleration(theta: float, dtheta: float, E: float, E_star: float, phase: int,
                        pc) -> float:
    """The target dynamics' ddtheta [rad/s2]: eq. (6) before impact (phase 0), eq. (18)
    after (phase 1), for pseudo energy ``E`` and target ``E_star`` [rad2/s2].

    Planned mode, after impact (fix 6): the energy error in (18) is taken as at least
    ``err_floor_share * dE_finish``, so the energy term always damps (at least 3.8 1/s at
    the defaults) and never pumps. As printed, an arm that comes back below theta_f meets
    E < E_f* (E_f* rises toward theta = 0 while E falls) and the term accelerates it
    further back until it falls below theta = 0 (measured on the light club once the
    overshoot past theta_f returns, and on the heavy club). Continuous in dtheta (the
    term is proportional to it); at rest the error is dE_finish - 0.02, above the floor
    (share < 1), so the linearised finish is unchanged. The spring term
    still pulls theta to theta_f when the arm arrives short of energy.
    """
    w2 = pc.omega * pc.omega
    if phase == 0:
        return -w2 * theta - pc.K_e * (E - E_star) * dtheta
    err = E - E_star
    floor = pc.err_floor_share * pc.dE_finish
    if pc.mode >= 0.5 and err < floor:
        err = floor
    return (-w2 * (theta - pc.theta_f * (1.0 - math.exp(-pc.q * theta)))
            - pc.K_ef * err * dtheta)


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
    Downswing (phase 0, dtheta >= 0): off (the paper's tau1 and a free release) unless
    ``K_rel`` or ``D_rel`` is set (fix 10, the controlled release): PD to theta2 = 0, the
    club in line with the arm at impact.
    Follow-through (phase 1): PD to ``theta2_post`` with ``K_post``, ``D_post`` (the finish
    posture).
    """
    if phase == 0:
        if dtheta >= 0.0:  # the downswing: fix 10's controlled release, or free
            if pc.K_rel == 0.0 and pc.D_rel == 0.0:
                return None
            return -pc.K_rel * th2 - pc.D_rel * dth2
        if pc.K_pre == 0.0 and pc.D_pre == 0.0:
            return None
        alpha_ref = max(min(0.0, theta - (pm.theta1_min + pc.theta1_margin)),
                        alpha(pc.theta2_pre, pm))
        return -pc.K_pre * (th2 - alpha_inverse(alpha_ref, pm)) - pc.D_pre * dth2
    if pc.K_post == 0.0 and pc.D_post == 0.0:
        return None
    return -pc.K_post * (th2 - pc.theta2_post) - pc.D_post * dth2


def speed_loop_target(theta: float, th2: float, dtheta: float, dth2: float, E_star: float,
                      gain: float, E_pre: float, pc, pm) -> tuple[float, float]:
    """Fix 11, the head-speed loop (planned mode, ``speed_loop``): the pre-impact target
    and the factor on its energy error, ``(E_star, gain)``, from fix 7's.

    Backswing (dtheta < 0): the target is at most omega^2 theta_top^2 / 2 (where fix 7's
    ``theta_back`` is 0), and the error is scaled so the pump from rest runs at least at
    ``pump_ratio`` times the critical rate: K_e gain E_star >= 2 pump_ratio omega. The
    linearised (6) at rest, s^2 - K_e gain E* s + omega^2, then has two real roots: theta
    grows without turning until E nears E_star, so the top is where E = E_star, whatever
    the robot's inertia and gravity. (Below the critical rate the backswing is the first
    half-cycle of a growing oscillation whose amplitude a 10 % heavier club cut from 2.07
    to 0.78 rad.)

    Downswing (dtheta >= 0): the target is the energy the measured state needs at impact,
    E_pre (l1 + l2)^2 / l_w^2 + E_st, with the gain K_v instead of K_e: at theta = 0 the
    head's horizontal speed is l dtheta, so with E = E_i* (l1 + l2)^2 / l^2 it is v_x.
    l_w^2 = (l1 + l2)^2 + w (l^2 - (l1 + l2)^2) blends in the measured pseudo-link length
    over the last ``theta_w`` of the downswing, w = max(0, 1 + theta / theta_w) (earlier
    the wrist is still cocked: its l says nothing of the impact's).

    The trim (``theta_m > 0``, issue 21): over the last ``theta_m`` of the downswing the
    target blends, with w_m = max(0, 1 + theta / theta_m), into the predicted impact's:
    E_i* (l1 + l2)^2 / l(th2_p)^2 + E_st + omega^2 theta^2 / 2, E_i* of (10) without fix
    1's margin and th2_p = th2 + dth2 t_left the wrist extrapolated to impact
    (t_left = -theta / dtheta, at most 0.1 s). E - E* is then the kinetic part
    dtheta^2 / 2 + E_st less the energy v_x needs at the predicted wrist angle: in the
    last radian of a saturated downswing dtheta is nearly constant (its potential
    omega^2 theta^2 / 2 is the target oscillator's, which the motors never follow) and
    the impact speed is l dtheta at theta = 0. The gain K_v rises over the window to
    ``trim_gain`` K_v at impact (1 + (trim_gain - 1) w_m): the error left at impact is
    what the loop could not close (light club, m2 x1.3: E 0.7 % short at K_v = 0.21).
    Without the trim E_margin > 1 lifts the target above what the impact needs where the
    saturated motors never reach it (the heavy club's 1.2-1.3): the loop pumps to impact
    whatever the robot, open loop, and a lighter club overshoots (heavy, m2 x0.8:
    +3.4 %); with it a robot ahead of the model's swing meets E > E* and brakes (+0.9 %,
    docs/model.md).
    """
    if dtheta < 0.0:
        if pc.theta_back <= 0.0 and pc.theta_top > 0.0:
            E_top = 0.5 * pc.omega * pc.omega * pc.theta_top * pc.theta_top
            if E_top < E_star:
                gain, E_star = gain * E_star / E_top, E_top
        rate = pc.K_e * gain * E_star
        need = 2.0 * pc.pump_ratio * pc.omega
        if 0.0 < rate < need:
            gain = gain * need / rate
        return E_star, gain
    L_sq = (pm.l1 + pm.l2) * (pm.l1 + pm.l2)
    w = max(0.0, 1.0 + theta / pc.theta_w) if pc.theta_w > 0.0 else 0.0
    l_sq = L_sq + w * (pseudo_length_sq(th2, pm) - L_sq)
    E_v = E_pre * L_sq / l_sq + stop_energy(th2, pm)
    wm = max(0.0, 1.0 + theta / pc.theta_m) if pc.theta_m > 0.0 else 0.0
    if wm > 0.0:
        t_left = min(-theta / dtheta, 0.1) if dtheta > 0.0 else 0.1
        th2_p = th2 + dth2 * t_left
        E_p = (impact_energy(pc.v_x, pm) * L_sq / pseudo_length_sq(th2_p, pm)
               + stop_energy(th2, pm) + 0.5 * pc.omega * pc.omega * theta * theta)
        E_v += wm * (E_p - E_v)
    return E_v, (pc.K_v / pc.K_e if pc.K_e > 0.0 else 1.0) * (1.0 + (pc.trim_gain - 1.0) * wm)


def polynomial(pc, pm) -> tuple[float, float, float, float, float, float, float]:
    """``(E_post, a, b, c, E_fin, E_pre, w2_over)`` in force for controller parameters ``pc``
    and model ``pm``: E_post is where the polynomial (17) starts at theta = 0, E_pre the
    pre-impact target of (15), w2_over the slope of E_f* past theta_f (0: held, literal;
    omega^2 in planned mode, fix 6; see :func:`target_energy_post`).

    Literal mode: E_pre = E_post = E_i* of (10), the paper's printed a, b, c (b = 5.7847
    by default) and E_fin = omega^2 theta_f^2 / 2; the constraint of (17) then holds only
    at L = 1.0494 m (at 1.05 m E_f* steps down by 0.35 rad2/s2 at theta_f). Planned mode:
    E_pre = E_i* times ``E_margin`` (fix 1), E_post = E_i* times ``E_post_margin`` (the
    energy the arm really has at impact, fix 1) and E_fin lowered by ``dE_finish``
    (fix 3), with ``b`` derived by :func:`derive_b` so E_f* is continuous at theta_f,
    unless ``abc_given``.
    """
    planned = pc.mode >= 0.5
    E_i = impact_energy(pc.v_x, pm)
    E_pre = E_i * (pc.E_margin if planned else 1.0)
    E_post = E_i * (pc.E_post_margin if planned else 1.0)
    E_fin = finish_energy(pc.omega, pc.theta_f) - (pc.dE_finish if planned else 0.0)
    given = pc.abc_given >= 0.5 or not planned
    b = pc.b if given else derive_b(E_post, E_fin, pc.theta_f, pc.a, pc.c)
    w2_over = pc.omega * pc.omega if planned else 0.0
    return E_post, pc.a, b, pc.c, E_fin, E_pre, w2_over


def slew_box(prev, pm):
    """Box ``(lo1, hi1, lo2, hi2)`` [N.m] of the torques a drive can apply next.

    ``prev = (tau1, tau2, dt)``: the torques commanded at the previous communication point
    and the time ``dt`` [s] since then; ``None`` (no previous command): the magnitude
    limits only. A motor moves at most ``tau*_rate_max * dt`` from its previous torque.
    """
    t1m, t2m = pm.tau1_max, pm.tau2_max
    if prev is None:
        return -t1m, t1m, -t2m, t2m
    p1, p2, dt = prev
    r1, r2 = pm.tau1_rate_max * dt, pm.tau2_rate_max * dt
    lo1, hi1 = max(-t1m, p1 - r1), min(t1m, p1 + r1)
    lo2, hi2 = max(-t2m, p2 - r2), min(t2m, p2 + r2)
    if lo1 > hi1:  # a previous torque beyond today's limit: the nearest reachable value
        lo1 = hi1 = min(max(p1, -t1m), t1m)
    if lo2 > hi2:
        lo2 = hi2 = min(max(p2, -t2m), t2m)
    return lo1, hi1, lo2, hi2


def allocate(R: float, a1: float, a2: float, pref1: float, pref2: float, box):
    """Torques ``(tau1, tau2)`` in ``box`` with a1 tau1 + a2 tau2 as close to ``R`` as
    the box allows (priority on the target acceleration), then tau1 closest to ``pref1``.

    ``R`` [rad/s2] is the value of ``a1 tau1 + a2 tau2`` that makes ddtheta equal the
    target of (6)/(18). On the line ``a1 tau1 + a2 tau2 = R`` a change of tau1 is a move
    along the null space of the output (fix 2), so "tau1 closest to the preferred torque"
    is "wrist acceleration closest to the posture target". ``(pref1, pref2)`` is the law's
    unconstrained choice; ``pref2`` is used only when the line does not fix tau2
    (a2 = 0). There is no division by a1: any sign of a1 is fine (model R11 does not
    apply). Without a rate limit and with a1 > 0 this is the paper's (22) followed by the
    shoulder clip of R9, computed as one projection.
    """
    lo1, hi1, lo2, hi2 = box
    # the range of a1 tau1 + a2 tau2 over the box, and the corners that attain it
    c1_hi, c1_lo = (hi1, lo1) if a1 >= 0.0 else (lo1, hi1)
    c2_hi, c2_lo = (hi2, lo2) if a2 >= 0.0 else (lo2, hi2)
    s_max = a1 * c1_hi + a2 * c2_hi
    s_min = a1 * c1_lo + a2 * c2_lo
    if R >= s_max or R <= s_min:  # out of reach: the best corner (an edge if a = 0)
        t1, t2 = (c1_hi, c2_hi) if R >= s_max else (c1_lo, c2_lo)
        if a1 == 0.0:
            t1 = min(max(pref1, lo1), hi1)
        if a2 == 0.0:
            t2 = min(max(pref2, lo2), hi2)
        return t1, t2
    if a2 == 0.0:  # the line fixes tau1 only
        return min(max(R / a1, lo1), hi1), min(max(pref2, lo2), hi2)
    # the tau1 interval where tau2 = (R - a1 tau1) / a2 stays inside [lo2, hi2]
    if a1 == 0.0:
        i_lo, i_hi = lo1, hi1
    else:
        u, w = (R - a2 * lo2) / a1, (R - a2 * hi2) / a1
        i_lo, i_hi = max(lo1, min(u, w)), min(hi1, max(u, w))
    if i_lo > i_hi:  # round-off at a corner of the box
        i_lo = i_hi = 0.5 * (i_lo + i_hi)
    t1 = min(max(pref1, i_lo), i_hi)
    t2 = min(max((R - a1 * t1) / a2, lo2), hi2)
    return t1, t2


def control_law(th1: float, th2: float, dth1: float, dth2: float, pc, pm,
                poly=None, prev=None) -> ControlOutput:
    """Torque commands of the energy controller, eqs. (15), (20), (22).

    Parameters
    ----------
    th1, th2 : float [rad]        measured shoulder and wrist angles
    dth1, dth2 : float [rad/s]    measured joint speeds
    pc : ControllerParams         gains and targets
    pm : PlantParams              the controller's model of the plant
    poly : tuple, optional        ``polynomial(pc, pm)``, precomputed by the caller
    prev : tuple, optional        planned mode: ``(tau1, tau2, dt)``, the torques commanded
                                  at the previous communication point and the time since
                                  then [N.m, N.m, s]; the slew limits ``tau*_rate_max``
                                  bound the change from them (fix 5). ``None``: no previous
                                  command (the first step), magnitude limits only.

    Raises
    ------
    ModelError
        literal mode: if a1 is too small for the compensation (22) (model R11).
    """
    poly = poly if poly is not None else polynomial(pc, pm)
    w2 = pc.omega * pc.omega
    theta, dtheta = pseudo_link(th1, th2, dth1, dth2, pm)
    E = pseudo_energy(theta, dtheta, th2, pc.omega, pm)
    a1, a2, detinv = law_coefficients(th2, pm)
    n1, n2 = bias(th1, th2, dth1, dth2, pm)
    tau_st = stop_torque(th2, dth2, pm)
    planned = pc.mode >= 0.5

    # R7: memoryless switch on the sign of theta. The law is continuous-time: at the start
    # (theta = 0 moving backward, dtheta <= 0) theta is negative at once, so that instant
    # belongs to (15) in both modes (fix 4, model R7); any other theta >= 0 gets (20).
    if theta < 0.0 or (theta == 0.0 and dtheta <= 0.0):
        phase = 0
        E_star = poly[5]
        gain = 1.0
        if planned and dtheta < 0.0 and pc.theta_back > 0.0:  # fix 7: the backswing's top
            E_back = 0.5 * w2 * pc.theta_back * pc.theta_back
            if E_back < E_star:
                gain, E_star = E_star / E_back, E_back
        if planned and pc.speed_loop >= 0.5:  # fix 11: the head-speed loop
            E_star, gain = speed_loop_target(theta, th2, dtheta, dth2, E_star, gain, poly[5],
                                             pc, pm)
        err = gain * (E - E_star)
        v = target_acceleration(theta, dtheta, E_star + err, E_star, 0, pc)
        if planned and pc.start_push > 0.0 and dtheta <= 0.0 \
                and E < pc.start_push * pc.start_push:  # fix 12: a start the law defines
            v = min(v, -pc.start_rate * (pc.start_push + dtheta))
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
        # fix 5: allocate inside the magnitude and slew box, theta'' first
        R = rhs_law - a2 * tau_st  # the a1 tau1 + a2 tau2 that gives ddtheta = v
        tau2 = (R - a1 * tau1) / a2
        pref1 = tau1
        if prev is not None and u is None and pc.alloc_hold_T > 0.0:
            # no posture target (the downswing): along the null space, stay near the last
            # command instead of the PCH torque (the least torque change), with a memory
            # of time constant alloc_hold_T, so the preference does not depend on h
            pref1 += math.exp(-prev[2] / pc.alloc_hold_T) * (prev[0] - tau1)
        box = slew_box(prev, pm)
        if u is not None and ((phase == 0 and pc.pre_posture_first >= 0.5)
                              or (phase == 1 and pc.post_posture_first >= 0.5)):
            # fix 8: the wrist's acceleration u first (n12 tau1 + n22 tau2 = R2), then
            # the law's tau1, which on that line is theta'' closest to its target
            R2 = u + n12 * n1 + n22 * (n2 - tau_st)
            t1, t2 = allocate(R2, n12, n22, pref1, tau2, box)
        else:
            t1, t2 = allocate(R, a1, a2, pref1, tau2, box)
        moved = t1 != tau1 or t2 != tau2
        return ControlOutput(t1, t2, theta, dtheta, E, E_star, phase, 1.0 if moved else 0.0,
                             tau2 - t2, tau1, (a1 * t1 + a2 * t2) - R)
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
                         tau1_unlimited, a1 * (tau1 - tau1_unlimited))
