"""A first guess for the oracle: a crude bang-bang swing rolled out on fmu_src's own plant.

IPOPT needs a starting trajectory. This one is dynamically consistent (it is the plant
step of :func:`fmu_src.model.integrate.rk4` at 1 ms under a simple rule), not feasible
in general, and uses nothing of the planner, so the oracle does not lean on what it is
meant to judge:

* backswing: the shoulder pushes back at full torque until the arm is at ``back_share`` of
  its lower range end, then brakes at full torque until it turns; the wrist cocks towards
  ``theta2_cock`` (PD, clipped);
* downswing: full forward shoulder torque, the wrist's PD releases towards 0, until theta
  crosses 0 upward (the impact);
* finish: the shoulder brakes at full torque until it turns, then a clipped PD with gravity
  feedforward holds the arm up (theta1 = pi) and the wrist at the finish posture.

:func:`rollout` returns 1 ms samples ``(t, x, u, k_impact)``; the problem resamples them
onto its grid.
"""

from __future__ import annotations

import math

import numpy as np

from fmu_src.model.dynamics import gravity
from fmu_src.model.integrate import rk4
from fmu_src.model.kinematics import pseudo_link

DEG = math.pi / 180.0


def _clip(v: float, lim: float) -> float:
    return min(max(v, -lim), lim)


def _pd(err: float, speed: float, k: float, d: float, ff: float, lim: float) -> float:
    return _clip(ff + k * err - d * speed, lim)


def _command(phase: str, x, p, back_share: float, theta2_cock: float):
    th1, th2, dth1, dth2 = x
    u1, u2 = p.tau1_max, p.tau2_max
    g1, g2 = gravity(th1, th2, p)
    if phase == "back":
        t1 = -u1 if th1 > back_share * p.theta1_min else u1
        return t1, _pd(theta2_cock - th2, dth2, 40.0, 4.0, g2, u2)
    if phase == "down":
        return u1, _pd(-th2, dth2, 40.0, 4.0, g2, u2)
    if phase == "brake":
        return -u1, _pd(120 * DEG - th2, dth2, 40.0, 4.0, g2, u2)
    return (_pd(math.pi - th1, dth1, 400.0, 60.0, g1, u1),
            _pd(120 * DEG - th2, dth2, 40.0, 4.0, g2, u2))


def rollout(p, x0, *, back_share=0.45, theta2_cock=-60 * DEG, t_post=1.5, h=1e-3,
            t_max=4.0):
    """The guess swing of plant ``p`` from ``x0``: ``(t, x, u, k_impact)`` as arrays
    (``x``: (n, 4) [rad, rad/s]; ``u``: (n, 2) [N.m]); ``k_impact`` is the sample of the
    impact, or None when the rule never reached it by ``t_max`` [s]."""
    x = tuple(float(v) for v in x0[:4])
    phase, k_hit, k = "back", None, 0
    ts, xs, us = [], [], []
    while k * h <= t_max:
        theta, dtheta = pseudo_link(*x, p)
        if phase == "back" and x[2] > 0.0 and k > 10:
            phase = "down"
        elif phase == "down" and theta >= 0.0 and dtheta > 0.0:
            phase, k_hit = "brake", k
        elif phase == "brake" and x[2] <= 0.0:
            phase = "hold"
        if k_hit is not None and (k - k_hit) * h >= t_post:
            break
        u = _command(phase, x, p, back_share, theta2_cock)
        ts.append(k * h)
        xs.append(x)
        us.append(u)
        x = rk4(x, u[0], u[1], p, h, 1)
        if not all(math.isfinite(v) and abs(v) < 1e4 for v in x):
            break
        k += 1
    return np.array(ts), np.array(xs), np.array(us), k_hit
