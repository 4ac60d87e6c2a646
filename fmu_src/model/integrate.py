"""The plant's internal integrator: classical RK4 on fixed substeps.

Over one communication step of length ``h`` the motor torques are held (zero-order hold)
and the state is advanced with ``n = ceil(h / h_int_max)`` RK4 substeps. The default
``h_int_max`` is 1 ms, one substep per 1 ms macro step: the stiffest contact of the swing
(~500 N.m in the clockwise stop, ~620 rad/s) gives omega*h ~ 0.6, well inside RK4's
stability limit 2.8, and against 0.25 ms substeps the joint angles of the paper's swing
differ by < 1e-4 rad and the impact speed by < 1e-4 m/s (tests/model/test_integrator.py and
the lead's measurement in docs/model.md). Use a smaller ``h_int_max`` for stiffer stops.
"""

from __future__ import annotations

import math

from fmu_src.model.dynamics import motor_lag, quantise, rhs, saturate
from fmu_src.model.kinematics import club_head
from fmu_src.model.stops import stop_torque


def substeps(h: float, h_int_max: float) -> int:
    """Number of RK4 substeps for a communication step ``h`` [s]."""
    return max(1, math.ceil(h / h_int_max - 1e-9))


#: bounds the work of one plant step (100 s at the default h_int_max of 1 ms)
MAX_SUBSTEPS = 100_000


def rk4(x, tau1: float, tau2: float, p, h: float, n: int):
    """Advance ``x = (th1, th2, dth1, dth2)`` by ``h`` [s] in ``n`` RK4 substeps, torques held."""
    dt = h / n
    half = 0.5 * dt
    x0, x1, x2, x3 = x
    for _ in range(n):
        k1 = rhs((x0, x1, x2, x3), tau1, tau2, p)
        k2 = rhs((x0 + half * k1[0], x1 + half * k1[1], x2 + half * k1[2], x3 + half * k1[3]),
                 tau1, tau2, p)
        k3 = rhs((x0 + half * k2[0], x1 + half * k2[1], x2 + half * k2[2], x3 + half * k2[3]),
                 tau1, tau2, p)
        k4 = rhs((x0 + dt * k3[0], x1 + dt * k3[1], x2 + dt * k3[2], x3 + dt * k3[3]),
                 tau1, tau2, p)
        s = dt / 6.0
        x0 += s * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        x1 += s * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        x2 += s * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        x3 += s * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
    return x0, x1, x2, x3


def lagged_rk4(x, lag, tau1: float, tau2: float, p, h: float, n: int):
    """Advance state ``x`` and lagged motor torques ``lag = (tau_a1, tau_a2)`` [N.m] by ``h``
    [s] in ``n`` RK4 substeps with the commands ``tau1``, ``tau2`` held (``p.motor_lag >
    0``): per substep the lag is exact and the joints get its mean torque. Returns
    ``(x, lag, (mean tau1, mean tau2) over h)``."""
    dt, T = h / n, p.motor_lag
    a1, a2 = lag
    s1 = s2 = 0.0
    for _ in range(n):
        a1, m1 = motor_lag(a1, tau1, dt, T)
        a2, m2 = motor_lag(a2, tau2, dt, T)
        x = rk4(x, m1, m2, p, dt, 1)
        s1, s2 = s1 + m1, s2 + m2
    return x, (a1, a2), (s1 / n, s2 / n)


def plant_step(x, lag, tau1_cmd: float, tau2_cmd: float, p, h: float, n: int):
    """One communication step of the plant: the commands ``tau1_cmd``, ``tau2_cmd`` [N.m]
    saturated (:func:`fmu_src.model.dynamics.saturate`) and held over ``h`` [s], the state ``x``
    advanced in ``n`` RK4 substeps, through the motor lag when ``p.motor_lag > 0``
    (:func:`lagged_rk4`; ``lag`` = the lagged torques, unchanged
    otherwise). Returns ``(x, lag, (tau1, tau2, saturated))`` with the torques that acted
    (the step's means under the lag). The native FMU and the compiled core are generated
    from this function (``native/codegen.py``)."""
    tau1, tau2, sat = saturate(tau1_cmd, tau2_cmd, p)
    if p.motor_lag > 0.0:
        x, lag, (tau1, tau2) = lagged_rk4(x, lag, tau1, tau2, p, h, n)
    else:
        x = rk4(x, tau1, tau2, p, h, n)
    return x, lag, (tau1, tau2, sat)


def plant_outputs(x, p):
    """The plant's Real outputs of state ``x`` except the applied torques: ``(theta1,
    theta2, dtheta1, dtheta2, tau_st, v_head, v_head_x)``; the angles as the encoders read
    them (:func:`fmu_src.model.dynamics.quantise`, ``p.encoder_counts > 0``)."""
    th1, th2, dth1, dth2 = x
    tau_st = stop_torque(th2, dth2, p)
    _, _, vx, vy = club_head(th1, th2, dth1, dth2, p)
    m1, m2 = th1, th2
    if p.encoder_counts > 0.0:  # the encoders' reading of the angles (state untouched)
        m1, m2 = quantise(th1, p.encoder_counts), quantise(th2, p.encoder_counts)
    return m1, m2, dth1, dth2, tau_st, math.hypot(vx, vy), vx
