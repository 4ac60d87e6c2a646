"""The plant's internal integrator: classical RK4 on fixed substeps.

Over one communication step of length ``h`` the motor torques are held (zero-order hold)
and the state is advanced with ``n = ceil(h / h_int_max)`` RK4 substeps. The default
``h_int_max`` is 1 ms, one substep per 1 ms macro step: the stiffest contact of the swing
(~500 N.m in the clockwise stop, ~620 rad/s) gives omega*h ~ 0.6, well inside RK4's
stability limit 2.8, and against 0.25 ms substeps the joint angles of the paper's swing
differ by < 1e-4 rad and the impact speed by < 1e-4 m/s (tests/model/test_integrator.py and
the lead's measurement in docs/model.md). Use a smaller ``h_int_max`` for stiffer stops.

Sensing (issue 23; the plant FMU applies it around the step, it holds the buffers and the
estimator's state): :func:`delay_steps` turns the ``sensor_delay`` and ``command_delay``
parameters into whole macro steps, and :func:`estimate_velocity` is the measured speed
(``velocity_estimate`` = 1: the backward difference of the encoder angles through a
first-order filter; 2: an alpha-beta observer). Bound of the difference estimate, after
its start transient: with ``|ddtheta| <= A``, encoder resolution ``dq = 2 pi / counts``
and filter time constant ``T``,

    |v_est - v| <= A (T + h/2) + dq / h

(the difference is the mean speed over the step, ``A h / 2`` from the speed at its end, and
off by at most ``dq / h`` from the two readings' rounding; the filter is a weighted mean of
past differences, weights summing to 1 and with a mean age ``h / (exp(h/T) - 1) <= T``).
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
    saturated (:func:`fmu_src.model.dynamics.saturate`), scaled by ``1 + motor_constant_error*``
    (the motor's torque constant is off) and held over ``h`` [s], the state ``x``
    advanced in ``n`` RK4 substeps, through the motor lag when ``p.motor_lag > 0``
    (:func:`lagged_rk4`; ``lag`` = the lagged torques, unchanged
    otherwise). Returns ``(x, lag, (tau1, tau2, saturated))`` with the torques that acted
    (the step's means under the lag). The native FMU and the compiled core are generated
    from this function (``native/codegen.py``)."""
    tau1, tau2, sat = saturate(tau1_cmd, tau2_cmd, p)
    if p.motor_constant_error1 != 0.0 or p.motor_constant_error2 != 0.0:
        # the drive limits the current; the torque is k_t i, and k_t is off by the error
        tau1 = tau1 * (1.0 + p.motor_constant_error1)
        tau2 = tau2 * (1.0 + p.motor_constant_error2)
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


def delay_steps(delay: float, h: float, name: str) -> int:
    """``delay`` [s] as a whole number of macro steps ``h`` [s]; a ``ValueError`` naming
    ``name`` if it is not one (within 1e-6 of a step)."""
    if delay <= 0.0:
        return 0
    n = round(delay / h)
    if abs(n * h - delay) > 1e-6 * h:
        raise ValueError(f"{name} = {delay!r} s is not a whole number of macro steps h = "
                         f"{h!r} s; use a multiple of h (e.g. {max(n, 1) * h!r} s)")
    return n


def observer_gains(h: float, w: float) -> tuple[float, float]:
    """``(alpha, beta)`` of the alpha-beta observer whose error recursion has the double
    pole ``z0 = exp(-w h)``: ``z^2 - (2 - alpha - beta) z + (1 - alpha)``, so ``alpha = 1 -
    z0^2`` and ``beta = (1 - z0)^2``."""
    z0 = math.exp(-w * h)
    return 1.0 - z0 * z0, (1.0 - z0) * (1.0 - z0)


def estimate_velocity(est, m1: float, m2: float, h: float, p):
    """One sample of the speed estimate from the encoder angles ``m1``, ``m2`` [rad] read
    ``h`` [s] after the last ones. ``est = (q1, q2, v1, v2)``: the last readings and
    estimates (``p.velocity_estimate`` = 1: backward difference, filtered with time constant
    ``p.velocity_filter``), or the observer's angle and speed estimates (2: predict ``q + h
    v``, correct by ``alpha`` and ``beta / h`` times the residual). Returns the new ``est``;
    its last two entries are the measured speeds."""
    q1, q2, v1, v2 = est
    if p.velocity_estimate >= 1.5:
        alpha, beta = observer_gains(h, p.observer_bandwidth)
        r1, r2 = m1 - (q1 + h * v1), m2 - (q2 + h * v2)
        return (q1 + h * v1 + alpha * r1, q2 + h * v2 + alpha * r2,
                v1 + beta / h * r1, v2 + beta / h * r2)
    a = 1.0 - math.exp(-h / p.velocity_filter) if p.velocity_filter > 0.0 else 1.0
    return m1, m2, v1 + a * ((m1 - q1) / h - v1), v2 + a * ((m2 - q2) / h - v2)


def velocity_lag(h: float, p) -> float:
    """The speed estimate's lag [s] behind a constant acceleration (after its transient):
    0 for exact speeds; the difference's mean age ``h/2 + h / (exp(h/T) - 1)`` (``T`` =
    ``p.velocity_filter``; ``h/2`` without a filter); the observer's ``2/w - h/2`` (``w`` =
    ``p.observer_bandwidth``; the continuous ``2/w`` less the half step, within 2 % at
    ``w h`` = 0.3). A controller that knows its estimator compares the speeds with the
    reference of that long ago."""
    if p.velocity_estimate < 0.5:
        return 0.0
    if p.velocity_estimate >= 1.5:
        return 2.0 / p.observer_bandwidth - 0.5 * h
    T = p.velocity_filter
    return 0.5 * h + (h / math.expm1(h / T) if T > 0.0 else 0.0)
