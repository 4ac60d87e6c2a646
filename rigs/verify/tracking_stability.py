"""Stability of the feedforward + PD tracking loop at the finish (issue 11, item 6).

Tuning rule (:func:`fmu_src.model.tracking.pd_gains`): each joint alone, with the model's inertia
M_ii at the finish posture (wrist at ``theta2_post``), gets critically damped error dynamics
of natural frequency ``BANDWIDTH``: Kp_i = M_ii w^2, Kd_i = 2 zeta M_ii w.

Check: the tracking-error dynamics linearised at the finish posture q* (the plan's last
sample, at rest; the feedforward is the plan's holding torque tau*), with the motors' lag
and the sampling of the co-simulation. With e = x - x*, x = (th1, th2, dth1, dth2), and the
lagged torques tau_a::

    de/dt      = A e + B (tau_a - tau*)                      A, B: d rhs / d(x, tau) at x*
    dtau_a/dt  = (tau_cmd - tau_a) / T_m                      (fmu_src.model.dynamics.motor_lag)
    tau_cmd,k  = tau* - K e_k,   K = [[Kp1, 0, Kd1, 0], [0, Kp2, 0, Kd2]]

held over each macro step h (ZOH, ``control.sample_system``), Gauss-Seidel coupling (no
delay): z_(k+1) = (Phi(h) - Gamma(h) [K 0]) z_k with z = (e, tau_a - tau*). Reported: the
continuous poles (no sampling), the sampled loop's poles at h, and the largest stable macro
step (:func:`rigs.verify.stability.largest_stable_step`'s scan and bisection, on this loop).
The robot's A, B come from :func:`fmu_src.model.dynamics.rhs` of its own parameters (mass and
inertia errors included); dry friction is left out of the linearisation (its regularised
slope at rest, tau_s / w_stick, is an artefact of the smoothing and only adds damping).

:func:`simulate_finish` runs the nonlinear sampled loop (the plant's own
:func:`fmu_src.model.integrate.lagged_rk4`) from a perturbed finish, to check the prediction.
The command, ``golfrig stability --controller tracking``, is in :mod:`rigs.cli.stability`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fmu_src.model.dynamics import accelerations
from fmu_src.model.integrate import lagged_rk4, rk4, substeps
from rigs.verify.linear import H_RANGE, central_jacobian, modal, spectral_radius, verdict, zoh


def holding_torque(q, pm) -> tuple[float, float]:
    """Torques [N.m] that hold posture ``q = (th1, th2)`` at rest (gravity and stops)."""
    from fmu_src.model.dynamics import bias
    from fmu_src.model.stops import stop_torque

    n1, n2 = bias(q[0], q[1], 0.0, 0.0, pm)
    return n1, n2 - stop_torque(q[1], 0.0, pm)


def linearise(q, pm):
    """``(A, B)`` of the plant at rest at ``q`` with its holding torque (central FD)."""
    u0 = holding_torque(q, pm)
    z0 = np.array([q[0], q[1], 0.0, 0.0, u0[0], u0[1]])

    def f(z):
        dd = accelerations(z[0], z[1], z[2], z[3], z[4], z[5], pm)
        return np.array([z[2], z[3], dd[0], dd[1]])

    J = central_jacobian(f, z0, 1e-6 * np.maximum(1.0, np.abs(z0)))
    return J[:, :4], J[:, 4:]


def gain_matrix(tp) -> np.ndarray:
    """K (2 x 4) of the PD law on e = x - x_ref."""
    return np.array([[tp.Kp1, 0.0, tp.Kd1, 0.0], [0.0, tp.Kp2, 0.0, tp.Kd2]])


def augmented(A, B, T: float):
    """Continuous plant with the motor lag: state (e, tau_a), input tau_cmd. T = 0: none."""
    if T <= 0.0:
        return A, B
    Aa = np.block([[A, B], [np.zeros((2, 4)), -np.eye(2) / T]])
    Ba = np.vstack([np.zeros((4, 2)), np.eye(2) / T])
    return Aa, Ba


def loop_matrix(A, B, K, T: float, h: float) -> np.ndarray:
    """Sampled closed loop z_(k+1) = M z_k at macro step ``h`` [s] (lag ``T`` [s])."""
    Aa, Ba = augmented(A, B, T)
    Ka = np.hstack([K, np.zeros((2, Aa.shape[0] - 4))])
    Phi, Gam = zoh(Aa, Ba, h)
    return Phi - Gam @ Ka


def largest_step(A, B, K, T: float, h_range=H_RANGE, n_scan: int = 80, rtol: float = 1e-4):
    """Largest h [s] with a stable sampled loop on all of [h_min, h] (None: unstable at
    h_min); a log scan, then geometric bisection to relative width ``rtol``."""
    hs = np.geomspace(h_range[0], h_range[1], n_scan)
    ok = [spectral_radius(loop_matrix(A, B, K, T, h)) < 1.0 for h in hs]
    if not ok[0]:
        return None
    if all(ok):
        return float(hs[-1])
    i = ok.index(False)
    lo, hi = float(hs[i - 1]), float(hs[i])
    while hi / lo - 1.0 > rtol:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if spectral_radius(loop_matrix(A, B, K, T, mid)) < 1.0 else (lo, mid)
    return lo


@dataclass
class TrackingStability:
    """The report of :func:`analyse` (units in the comments)."""

    q: tuple                 # finish posture (th1, th2) [rad]
    gains: object            # TrackingParams
    T: float                 # motor lag [s]
    h: float                 # macro step [s]
    poles_cont: np.ndarray   # continuous closed loop, lag included [1/s]
    poles_sampled: np.ndarray  # sampled loop at h [1]
    rho: float               # spectral radius at h [1]
    h_limit: float | None    # largest stable macro step [s]
    h_limit_no_lag: float | None  # the same without the lag [s]


def finish_posture(pc, pm):
    """The finish posture of the default plan's kind: pseudo link at theta_f with the
    wrist at theta2_post [rad] (the posture the planned finish steers to)."""
    from fmu_src.model.kinematics import alpha

    th2 = pc.theta2_post
    return (pc.theta_f - alpha(th2, pm), th2)


def analyse(tp, pm, q, T: float, h: float) -> TrackingStability:
    """Poles and step limits of the tracking loop with gains ``tp`` on plant ``pm`` at
    posture ``q`` with motor lag ``T`` [s] and macro step ``h`` [s]."""
    A, B = linearise(q, pm)
    K = gain_matrix(tp)
    Aa, Ba = augmented(A, B, T)
    Ka = np.hstack([K, np.zeros((2, Aa.shape[0] - 4))])
    cont = np.linalg.eigvals(Aa - Ba @ Ka)
    M = loop_matrix(A, B, K, T, h)
    zs = np.linalg.eigvals(M)
    return TrackingStability(q, tp, T, h, cont, zs, float(np.max(np.abs(zs))),
                             largest_step(A, B, K, T), largest_step(A, B, K, 0.0))


def simulate_finish(tp, pm, q, T: float, h: float, n_steps: int, de=(1e-3, -1e-3, 0, 0)):
    """Nonlinear sampled loop from the finish posture perturbed by ``de``: PD about q with
    the holding torque as feedforward, the plant's lag and RK4. Returns the errors
    e_k (n+1, 4) and the linear prediction M^k e_0 (n+1, 4)."""
    tau0 = holding_torque(q, pm)
    x = (q[0] + de[0], q[1] + de[1], float(de[2]), float(de[3]))
    lag = tau0
    n = substeps(h, 1e-3)
    errs = []
    for _ in range(n_steps + 1):
        errs.append([x[0] - q[0], x[1] - q[1], x[2], x[3]])
        t1 = min(max(tau0[0] - tp.Kp1 * (x[0] - q[0]) - tp.Kd1 * x[2], -tp.tau1_max),
                 tp.tau1_max)
        t2 = min(max(tau0[1] - tp.Kp2 * (x[1] - q[1]) - tp.Kd2 * x[3], -tp.tau2_max),
                 tp.tau2_max)
        if T > 0.0:
            x, lag, _ = lagged_rk4(x, lag, t1, t2, pm._replace(motor_lag=T), h, n)
        else:
            x = rk4(x, t1, t2, pm, h, n)
    A, B = linearise(q, pm)
    M = loop_matrix(A, B, gain_matrix(tp), T, h)
    z = np.concatenate([np.array(errs[0]), np.zeros(M.shape[0] - 4)])
    lin = []
    for _ in range(n_steps + 1):
        lin.append(z[:4].copy())
        z = M @ z
    return np.array(errs), np.array(lin)


def format_report(r: TrackingStability, title: str) -> str:
    lines = [f"{title}: finish posture theta1 = {r.q[0]:.4f} rad, theta2 = {r.q[1]:.4f} rad; "
             f"motor lag {r.T * 1e3:g} ms, macro step {r.h * 1e3:g} ms"]
    lines.append(f"  continuous closed loop: {verdict(float(np.max(r.poles_cont.real)))}")
    for m in modal(r.poles_cont):
        s = m["s"]
        lines.append(f"    pole {s.real:+10.3f} {s.imag:+10.3f}j 1/s  (wn {m['wn']:8.3f} rad/s, "
                     f"zeta {m['zeta']:.3f})")
    lines.append(f"  sampled loop at h: spectral radius {r.rho:.6f} "
                 f"({'stable' if r.rho < 1 else 'UNSTABLE'})")
    for z in sorted(r.poles_sampled, key=lambda z: -abs(z)):
        lines.append(f"    z = {z.real:+.6f} {z.imag:+.6f}j  |z| = {abs(z):.6f}")
    lim = "none (unstable at the smallest step)" if r.h_limit is None else \
        f"{r.h_limit * 1e3:.3f} ms"
    lim0 = "none" if r.h_limit_no_lag is None else f"{r.h_limit_no_lag * 1e3:.3f} ms"
    lines.append(f"  largest stable macro step: {lim} (without the lag: {lim0})")
    return "\n".join(lines)
