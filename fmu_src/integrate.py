"""The plant's internal integrator: classical RK4 on fixed substeps.

Over one communication step of length ``h`` the motor torques are held (zero-order hold)
and the state is advanced with ``n = ceil(h / h_int_max)`` RK4 substeps. The default
``h_int_max`` is 1 ms, one substep per 1 ms macro step: the stiffest contact of the swing
(~500 N.m in the clockwise stop, ~620 rad/s) gives omega*h ~ 0.6, well inside RK4's
stability limit 2.8, and against 0.25 ms substeps the joint angles of the paper's swing
differ by < 1e-4 rad and the impact speed by < 1e-4 m/s (tests/test_integrator.py and
the lead's measurement in docs/model.md). Use a smaller ``h_int_max`` for stiffer stops.
"""

from __future__ import annotations

import math

from .dynamics import rhs


def substeps(h: float, h_int_max: float) -> int:
    """Number of RK4 substeps for a communication step ``h`` [s]."""
    return max(1, math.ceil(h / h_int_max - 1e-9))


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
