"""Two-link arm dynamics, eq. (1) of the paper, as named pieces.

Conventions (docs/model.md): angles from the downward vertical, counter-clockwise
positive; ``th1`` is the shoulder (arm) angle, ``th2`` the wrist angle relative to the arm.

    M(th2) ddq + N(q, dq) = tau,     tau = [tau1, tau2 + tau_st]          (1)
    N = C(q, dq) + G(q) + D dq        (Coriolis/centrifugal, gravity, viscous friction)

with, for link i of mass m_i, centre of mass lc_i from its joint and inertia I_i about it,

    M11 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos th2)
    M12 = I2 + m2 (lc2^2 + l1 lc2 cos th2)
    M22 = I2 + m2 lc2^2
    C1  = -h (2 dth1 dth2 + dth2^2),   C2 = h dth1^2,     h = m2 l1 lc2 sin th2
    G1  = g (m1 lc1 + m2 l1) sin th1 + g m2 lc2 sin(th1 + th2),   G2 = g m2 lc2 sin(th1 + th2)

All functions take plain floats and a :class:`fmu_src.model.params.PlantParams` and use ``math``
only: they are the hot path of the plant FMU, the controller FMU and the references.

Non-ideal robot (issue 11; every parameter defaults to "off", and then the code paths below
are skipped, so the default run is bit-identical to the ideal plant):

* dry friction per joint i, added to N_i (regularised so a fixed-step RK4 can integrate it)::

      F_i = (tau_ci + max(tau_si - tau_ci, 0) exp(-(dth_i / w_stribeck)^2)) tanh(dth_i / w_stick)

  tau_ci is the Coulomb level, tau_si the breakaway (static) level near rest. ``w_stick``
  (default 0.01 rad/s) turns the sign into a steep slope: a joint "sticks" by creeping at
  less than w_stick under a load below tau_si. With the default 1 ms RK4 substep the slope
  (tau_s/w_stick = 50 N.m.s/rad on the wrist, inverse inertia up to ~32 1/(kg.m2)) gives
  h*lambda ~ 1.6, inside RK4's stability limit 2.8; use a smaller h_int_max for larger
  tau_s2 or smaller w_stick.
* first-order motor lag, T dtau_a/dt = tau_cmd - tau_a (:func:`motor_lag`), per RK4 substep
  integrated exactly; the joints see the substep's mean torque (the exact impulse).
* encoder quantisation of the *measured* angles, 2 pi / encoder_counts per count
  (:func:`quantise`); the state itself is not quantised.
"""

from __future__ import annotations

import math

from fmu_src.model.stops import stop_energy_phys, stop_torque

#: Physical bounds of a plant state (checked by the plant FMU on every committed step and
#: at the start): no joint of the robot turns faster than DTHETA_MAX, and no stop torque
#: beyond TAU_ST_MAX is physical. The default 27 m/s swing peaks at 31 rad/s (shoulder) and
#: 141 N.m of stop torque (rigs.plan.reference.simulate_sampled with the default tables); the
#: stiffest contact in integrate.py's accuracy study is ~500 N.m; the exponential law of
#: eq. (2) reaches 1e5 N.m ~25 deg into a stop and 1e16 N.m at 60 deg. Beyond the bounds the
#: model has left its domain, and a run went on with numbers like theta2 = 7e78 rad.
DTHETA_MAX = 1e4  # [rad/s]
TAU_ST_MAX = 1e5  # [N.m]


def physical_bound_violation(x, tau_st: float) -> str | None:
    """Why the state ``x = (th1, th2, dth1, dth2)`` with stop torque ``tau_st`` [N.m] is beyond
    the physical bounds (non-finite, |dth| > DTHETA_MAX, |tau_st| > TAU_ST_MAX), or None."""
    names = ("theta1 [rad]", "theta2 [rad]", "dtheta1 [rad/s]", "dtheta2 [rad/s]")
    for name, v in zip(names, x):
        if not math.isfinite(v):
            return f"{name} = {v!r} is not finite"
    for name, v in zip(names[2:], x[2:]):
        if abs(v) > DTHETA_MAX:
            return f"{name} = {v!r} is beyond the physical bound |dtheta| <= {DTHETA_MAX!r}"
    if not abs(tau_st) <= TAU_ST_MAX:  # also NaN
        return (f"stop torque tau_st [N.m] = {tau_st!r} at theta2 = {x[1]!r} rad is beyond the "
                f"physical bound |tau_st| <= {TAU_ST_MAX!r} (eq. 2 far inside a joint stop)")
    return None


def mass_matrix(th2: float, p) -> tuple[float, float, float]:
    """Inertia matrix M of eq. (1) as ``(M11, M12, M22)`` [kg.m2]; M21 = M12."""
    c2 = math.cos(th2)
    m22 = p.I2 + p.m2 * p.lc2 * p.lc2
    m12 = m22 + p.m2 * p.l1 * p.lc2 * c2
    m11 = p.I1 + p.m1 * p.lc1 * p.lc1 + m22 + p.m2 * (p.l1 * p.l1 + 2.0 * p.l1 * p.lc2 * c2)
    return m11, m12, m22


def inverse_mass_matrix(th2: float, p) -> tuple[float, float, float]:
    """M^-1 as ``(n11, n12, n22)`` [1/(kg.m2)], the n_ij of eq. (11); n21 = n12."""
    m11, m12, m22 = mass_matrix(th2, p)
    det = m11 * m22 - m12 * m12
    return m22 / det, -m12 / det, m11 / det


def coriolis(th2: float, dth1: float, dth2: float, p) -> tuple[float, float]:
    """Coriolis and centrifugal torques ``(C1, C2)`` [N.m]."""
    h = p.m2 * p.l1 * p.lc2 * math.sin(th2)
    return -h * (2.0 * dth1 * dth2 + dth2 * dth2), h * dth1 * dth1


def gravity(th1: float, th2: float, p) -> tuple[float, float]:
    """Gravity torques ``(G1, G2)`` = dV/dq [N.m]."""
    g2 = p.g * p.m2 * p.lc2 * math.sin(th1 + th2)
    return p.g * (p.m1 * p.lc1 + p.m2 * p.l1) * math.sin(th1) + g2, g2


def friction(dth1: float, dth2: float, p) -> tuple[float, float]:
    """Viscous friction torques ``(D1, D2)`` [N.m] (opposing motion when added to N)."""
    return p.d1 * dth1, p.d2 * dth2


def bias(th1: float, th2: float, dth1: float, dth2: float, p) -> tuple[float, float]:
    """``N(q, dq) = C + G + D dq`` of eq. (1), as ``(N1, N2)`` [N.m]."""
    c1, c2 = coriolis(th2, dth1, dth2, p)
    g1, g2 = gravity(th1, th2, p)
    return c1 + g1 + p.d1 * dth1, c2 + g2 + p.d2 * dth2


def saturate(tau1: float, tau2: float, p) -> tuple[float, float, bool]:
    """Actuator limits: clip to ``±tau1_max``, ``±tau2_max`` [N.m]; also return whether
    either motor saturated."""
    t1 = min(max(tau1, -p.tau1_max), p.tau1_max)
    t2 = min(max(tau2, -p.tau2_max), p.tau2_max)
    return t1, t2, (t1 != tau1) or (t2 != tau2)


def has_dry_friction(p) -> bool:
    """Whether any dry-friction level of ``p`` is non-zero."""
    return p.tau_c1 > 0.0 or p.tau_c2 > 0.0 or p.tau_s1 > 0.0 or p.tau_s2 > 0.0


def dry_friction(dth1: float, dth2: float, p) -> tuple[float, float]:
    """Regularised Coulomb + static friction torques ``(F1, F2)`` [N.m] (opposing motion
    when added to N); see the module docstring."""
    out = []
    for w, tc, ts in ((dth1, p.tau_c1, p.tau_s1), (dth2, p.tau_c2, p.tau_s2)):
        r = w / p.w_stribeck
        level = tc + max(ts - tc, 0.0) * math.exp(-r * r)
        out.append(level * math.tanh(w / p.w_stick))
    return out[0], out[1]


def motor_lag(tau_a: float, tau_cmd: float, dt: float, T: float) -> tuple[float, float]:
    """First-order lag ``T dtau_a/dt = tau_cmd - tau_a`` over ``dt`` [s] with the command
    held: ``(tau_a at the end, mean of tau_a over dt)`` [N.m], both exact."""
    e = math.exp(-dt / T)
    return tau_cmd + (tau_a - tau_cmd) * e, tau_cmd + (tau_a - tau_cmd) * (T / dt) * (1.0 - e)


def quantise(theta: float, counts: float) -> float:
    """Angle [rad] as an encoder of ``counts`` per turn reads it (nearest count); ``counts
    = 0``: the angle itself."""
    if counts <= 0.0:
        return theta
    q = 2.0 * math.pi / counts
    return round(theta / q) * q


def accelerations(th1, th2, dth1, dth2, tau1, tau2, p) -> tuple[float, float]:
    """Joint accelerations ``ddq = M^-1 (tau - N)`` [rad/s2] of eq. (4), joint stop included.

    ``tau1``, ``tau2`` are the motor torques actually applied (already saturated). Dry
    friction (:func:`dry_friction`) is added to N only when the plant has some.
    """
    n1, n2 = bias(th1, th2, dth1, dth2, p)
    if has_dry_friction(p):
        f1, f2 = dry_friction(dth1, dth2, p)
        n1, n2 = n1 + f1, n2 + f2
    r1 = tau1 - n1
    r2 = tau2 + stop_torque(th2, dth2, p) - n2
    i11, i12, i22 = inverse_mass_matrix(th2, p)
    return i11 * r1 + i12 * r2, i12 * r1 + i22 * r2


def rhs(x, tau1: float, tau2: float, p) -> tuple[float, float, float, float]:
    """State derivative of eq. (4) for ``x = (th1, th2, dth1, dth2)``."""
    th1, th2, dth1, dth2 = x
    dd1, dd2 = accelerations(th1, th2, dth1, dth2, tau1, tau2, p)
    return dth1, dth2, dd1, dd2


def kinetic_energy(th2, dth1, dth2, p) -> float:
    """Kinetic energy ½ dqᵀ M dq [J]."""
    m11, m12, m22 = mass_matrix(th2, p)
    return 0.5 * (m11 * dth1 * dth1 + 2.0 * m12 * dth1 * dth2 + m22 * dth2 * dth2)


def potential_energy(th1, th2, p) -> float:
    """Gravitational potential energy [J], zero with the arm and club hanging down."""
    return p.g * ((p.m1 * p.lc1 + p.m2 * p.l1) * (1.0 - math.cos(th1))
                  + p.m2 * p.lc2 * (1.0 - math.cos(th1 + th2)))


def total_energy(x, p) -> float:
    """Mechanical energy of the robot [J]: kinetic + gravity + joint-stop elastic energy."""
    th1, th2, dth1, dth2 = x
    return (kinetic_energy(th2, dth1, dth2, p) + potential_energy(th1, th2, p)
            + stop_energy_phys(th2, p))


def power_balance(x, tau1, tau2, p) -> float:
    """dH/dt predicted from the ports [W]: motor power minus friction and absorber losses."""
    _, th2, dth1, dth2 = x
    in_stop = th2 < p.cw_theta_lim or th2 > p.ccw_theta_lim
    loss = p.d1 * dth1 * dth1 + p.d2 * dth2 * dth2 + (p.c_stop * dth2 * dth2 if in_stop else 0.0)
    if has_dry_friction(p):
        f1, f2 = dry_friction(dth1, dth2, p)
        loss += f1 * dth1 + f2 * dth2
    return tau1 * dth1 + tau2 * dth2 - loss
