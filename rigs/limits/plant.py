"""The plant of :mod:`fmu_src.model` written once on CasADi symbols, for the oracle.

:mod:`fmu_src.model` computes with ``math`` on floats (its hot paths must stay plain), so its
functions cannot take CasADi symbols. This module is the one CasADi copy of the same
equations, term by term and in the same order:

* :func:`mass_matrix`, :func:`bias` (``C + G + D dq``), :func:`dry_friction` --
  :mod:`fmu_src.model.dynamics`;
* :func:`stop_torque` -- eq. (2) plus the optional absorber, :mod:`fmu_src.model.stops`, with
  the same exponent cap;
* :func:`accelerations` -- ``ddq = M^-1 (tau - N)`` of eq. (4) with the same explicit 2x2
  inverse, and :func:`required_torques` its inverse; :func:`motor_lag` -- the exact
  first-order lag of one substep;
* :func:`pseudo_theta`, :func:`pseudo_dtheta`, :func:`club_head` --
  :mod:`fmu_src.model.kinematics` (eq. 5).

``tests/limits/test_limits_plant.py`` evaluates every function here and its ``fmu_src.model``
counterpart at random states and parameter sets and requires agreement to 1e-12
(relative): that test is what keeps this a copy in meaning, so a change of the physics in
``fmu_src.model`` that is not made here fails it.

The joint stops' piecewise law is used as it is, not smoothed: at the stop's start the
torque is continuous and its slope jumps by only ``|b0 b1| / sigma`` (0.1 N.m/rad on the
light plant), which IPOPT's Newton steps do not notice. It is *bounded* instead: the
problem (:mod:`rigs.limits.problem`) keeps ``|tau_st|`` below the stop-peak limit at every
integration point, which forbids deep penetration (300 N.m is ~17 deg into the clockwise
stop of the light plant).

The state is ``x = (th1, th2, dth1, dth2)``; with ``motor_lag > 0`` two more states, the
lagged torques ``(tau_a1, tau_a2)`` of ``T dtau_a/dt = tau_cmd - tau_a``, advanced as the
plant does (:func:`fmu_src.model.integrate.lagged_rk4`): per RK4 substep the lag exactly,
the joints under its mean torque (a lag of a few ms is far too stiff for an explicit step).
"""

from __future__ import annotations

import casadi as ca

from fmu_src.model.dynamics import has_dry_friction
from fmu_src.model.stops import _EXP_CAP


def mass_matrix(th2, p):
    """``(M11, M12, M22)`` [kg.m2] of eq. (1) (:func:`fmu_src.model.dynamics.mass_matrix`)."""
    c2 = ca.cos(th2)
    m22 = p.I2 + p.m2 * p.lc2 * p.lc2
    m12 = m22 + p.m2 * p.l1 * p.lc2 * c2
    m11 = p.I1 + p.m1 * p.lc1 * p.lc1 + m22 + p.m2 * (p.l1 * p.l1 + 2.0 * p.l1 * p.lc2 * c2)
    return m11, m12, m22


def bias(th1, th2, dth1, dth2, p):
    """``N = C + G + D dq`` of eq. (1) as ``(N1, N2)`` [N.m]
    (:func:`fmu_src.model.dynamics.bias`)."""
    h = p.m2 * p.l1 * p.lc2 * ca.sin(th2)
    c1, c2 = -h * (2.0 * dth1 * dth2 + dth2 * dth2), h * dth1 * dth1
    g2 = p.g * p.m2 * p.lc2 * ca.sin(th1 + th2)
    g1 = p.g * (p.m1 * p.lc1 + p.m2 * p.l1) * ca.sin(th1) + g2
    return c1 + g1 + p.d1 * dth1, c2 + g2 + p.d2 * dth2


def dry_friction(dth1, dth2, p):
    """Regularised Coulomb + static friction ``(F1, F2)`` [N.m]
    (:func:`fmu_src.model.dynamics.dry_friction`)."""
    out = []
    for w, tc, ts in ((dth1, p.tau_c1, p.tau_s1), (dth2, p.tau_c2, p.tau_s2)):
        r = w / p.w_stribeck
        level = tc + max(ts - tc, 0.0) * ca.exp(-r * r)
        out.append(level * ca.tanh(w / p.w_stick))
    return out[0], out[1]


def _stop_branch(th2, dth2, lim, b0, b1, p):
    th_s = (th2 - lim) / p.sigma
    return b0 * (1.0 - ca.exp(ca.fmin(-b1 * th_s, _EXP_CAP))) - p.c_stop * dth2


def stop_torque(th2, dth2, p):
    """Passive stop torque tau_st [N.m] of eq. (2) plus the absorber
    (:func:`fmu_src.model.stops.stop_torque`): zero inside the free range."""
    cw = _stop_branch(th2, dth2, p.cw_theta_lim, p.cw_b0, p.cw_b1, p)
    ccw = _stop_branch(th2, dth2, p.ccw_theta_lim, p.ccw_b0, p.ccw_b1, p)
    return ca.if_else(th2 < p.cw_theta_lim, cw, ca.if_else(th2 > p.ccw_theta_lim, ccw, 0.0))


def accelerations(th1, th2, dth1, dth2, tau1, tau2, p):
    """``(ddth1, ddth2)`` [rad/s2] of eq. (4), stop and dry friction included
    (:func:`fmu_src.model.dynamics.accelerations`)."""
    n1, n2 = bias(th1, th2, dth1, dth2, p)
    if has_dry_friction(p):
        f1, f2 = dry_friction(dth1, dth2, p)
        n1, n2 = n1 + f1, n2 + f2
    r1 = tau1 - n1
    r2 = tau2 + stop_torque(th2, dth2, p) - n2
    m11, m12, m22 = mass_matrix(th2, p)
    det = m11 * m22 - m12 * m12
    i11, i12, i22 = m22 / det, -m12 / det, m11 / det
    return i11 * r1 + i12 * r2, i12 * r1 + i22 * r2


def required_torques(th1, th2, dth1, dth2, ddth1, ddth2, p):
    """``(tau1, tau2)`` [N.m]: the motor torques robot ``p`` needs for the joint
    accelerations ``(ddth1, ddth2)`` at the state -- :func:`accelerations` solved for the
    torques (``tau = M ddq + N - (0, tau_st)``, the same terms). The robust optimal plan
    (:mod:`rigs.limits.optimal_style`) asks it of each uncertain robot along the
    model's trajectory."""
    n1, n2 = bias(th1, th2, dth1, dth2, p)
    if has_dry_friction(p):
        f1, f2 = dry_friction(dth1, dth2, p)
        n1, n2 = n1 + f1, n2 + f2
    m11, m12, m22 = mass_matrix(th2, p)
    return (m11 * ddth1 + m12 * ddth2 + n1,
            m12 * ddth1 + m22 * ddth2 + n2 - stop_torque(th2, dth2, p))


def motor_lag(tau_a, tau_cmd, dt, T):
    """First-order lag over ``dt`` [s] with the command held: ``(tau_a at the end, mean of
    tau_a over dt)`` [N.m], exact (:func:`fmu_src.model.dynamics.motor_lag`)."""
    e = ca.exp(-dt / T)
    return tau_cmd + (tau_a - tau_cmd) * e, tau_cmd + (tau_a - tau_cmd) * (T / dt) * (1.0 - e)


def pseudo_theta(th1, th2, p):
    """Pseudo-link angle theta = th1 + alpha(th2) [rad] of eq. (5)
    (:func:`fmu_src.model.kinematics.pseudo_link`)."""
    return th1 + ca.atan2(p.l2 * ca.sin(th2), p.l1 + p.l2 * ca.cos(th2))


def pseudo_dtheta(th2, dth1, dth2, p):
    """dtheta = dth1 + k dth2 [rad/s], k = l2 (l2 + l1 cos th2) / l^2 (model R2;
    :func:`fmu_src.model.kinematics.pseudo_link`)."""
    l_sq = p.l1 * p.l1 + p.l2 * p.l2 + 2.0 * p.l1 * p.l2 * ca.cos(th2)
    return dth1 + p.l2 * (p.l2 + p.l1 * ca.cos(th2)) / l_sq * dth2


def club_head(th1, th2, dth1, dth2, p):
    """Club-head ``(x, y, vx, vy)`` [m, m/s] (:func:`fmu_src.model.kinematics.club_head`)."""
    s1, c1 = ca.sin(th1), ca.cos(th1)
    s12, c12 = ca.sin(th1 + th2), ca.cos(th1 + th2)
    w12 = dth1 + dth2
    return (p.l1 * s1 + p.l2 * s12, -p.l1 * c1 - p.l2 * c12,
            p.l1 * c1 * dth1 + p.l2 * c12 * w12, p.l1 * s1 * dth1 + p.l2 * s12 * w12)


class TwoLink:
    """The robot of ``p`` (:class:`fmu_src.model.params.PlantParams`) as the problem sees it.

    ``rhs(x, tau)``: derivative of the joint state under the applied torques ``tau =
    (tau1, tau2)`` [N.m] (with ``lag``: the problem advances the lag states ``x[4:6]`` by
    :func:`motor_lag` and applies their mean); ``u_max``, ``rate_max``: the torque
    and slew limits of the table; ``theta(x)``, ``dtheta(x)``: the impact variable (impact:
    theta = 0 crossed upward); ``v_x(x)``: the objective (horizontal head speed);
    ``path(x)``: the signals bounded along the swing (theta1, tau_st), with
    :attr:`path_limits`; ``rest(x, u)``: zero when the robot rests, held by ``u``;
    ``start``: the start set as bounds ``(lo, hi)`` on the start state (the problem's
    ``start_set``). :class:`SingleLink` is the same interface for the hand-checked case.
    """

    def __init__(self, p, *, stop_peak_max: float, start):
        self.p = p
        self.lag = p.motor_lag > 0.0
        self.nx, self.nu = (6 if self.lag else 4), 2
        self.u_names = ("tau1", "tau2")
        self.u_max = (p.tau1_max, p.tau2_max)
        self.rate_max = (p.tau1_rate_max, p.tau2_rate_max)
        #: (name at the lower bound, name at the upper bound, lower, upper) per path signal
        self.path_limits = (("theta1_min", "theta1_max", p.theta1_min, p.theta1_max),
                            ("stop_peak", "stop_peak", -stop_peak_max, stop_peak_max))
        lo, hi = list(start[0]), list(start[1])
        if self.lag:  # the motors start from rest, like the plant FMU's lag states
            lo, hi = lo + [0.0, 0.0], hi + [0.0, 0.0]
        #: the start set: bounds of the start state
        self.start = (lo, hi)

    def rhs(self, x, tau):
        """Derivative of the joint state ``x[:4]`` under the applied torques ``tau`` [N.m]."""
        th1, th2, dth1, dth2 = x[0], x[1], x[2], x[3]
        dd1, dd2 = accelerations(th1, th2, dth1, dth2, tau[0], tau[1], self.p)
        return ca.vertcat(dth1, dth2, dd1, dd2)

    def theta(self, x):
        return pseudo_theta(x[0], x[1], self.p)

    def dtheta(self, x):
        return pseudo_dtheta(x[1], x[2], x[3], self.p)

    def v_x(self, x):
        return club_head(x[0], x[1], x[2], x[3], self.p)[2]

    def path(self, x):
        return ca.vertcat(x[0], stop_torque(x[1], x[3], self.p))

    def rest(self, x, u):
        """Residual of "at rest and held there by the command ``u``": joint speeds and
        accelerations (and, with the lag, the motors at the command)."""
        dd = self.rhs(x, u)
        out = [x[2], x[3], dd[2], dd[3]]
        if self.lag:
            out += [u[0] - x[4], u[1] - x[5]]
        return ca.vertcat(*out)


class SingleLink:
    """One rigid link on a motor, the oracle's hand-checkable case (tests, docs/limits.md).

    ``I ddth = tau - m g lc sin th - d dth``; the "head" at ``l`` from the joint, impact at
    th = 0 crossed upward, range ``th_min <= th <= th_max``, torque ``|tau| <= tau_max``,
    slew ``|dtau/dt| <= rate_max``, start at rest at th = 0. With g = d = 0 the best swing
    is bang-bang (back at -tau_max to th_min / 2, +tau_max from there on) and
    ``v_max = l sqrt(2 tau_max |th_min| / I)``.
    """

    def __init__(self, *, I, tau_max, th_min, th_max, l=1.0, m=0.0, lc=0.0, g=0.0, d=0.0,
                 rate_max=1e9):
        self.I, self.m, self.lc, self.g, self.d, self.l = I, m, lc, g, d, l
        self.lag, self.nx, self.nu = False, 2, 1
        self.u_names, self.u_max, self.rate_max = ("tau",), (tau_max,), (rate_max,)
        self.path_limits = (("th_min", "th_max", th_min, th_max),)
        self.start = ([0.0, 0.0], [0.0, 0.0])

    def rhs(self, x, u):
        return ca.vertcat(x[1], (u[0] - self.m * self.g * self.lc * ca.sin(x[0])
                                 - self.d * x[1]) / self.I)

    def theta(self, x):
        return x[0]

    def dtheta(self, x):
        return x[1]

    def v_x(self, x):
        return self.l * ca.cos(x[0]) * x[1]

    def path(self, x):
        return x[0]

    def rest(self, x, u):
        return ca.vertcat(x[1], self.rhs(x, u)[1])
