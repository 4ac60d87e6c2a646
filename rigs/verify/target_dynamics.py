"""Linearised stability of the post-impact target dynamics (18), question 1 of the
stability analysis (:mod:`rigs.verify.stability` answers question 2, the closed loop;
docs/stability.md has the numbers).

The 1-DOF system the post-impact law imposes on the pseudo link (theta >= 0), with
state ``x = (theta [rad], dtheta [rad/s])``::

    ddtheta = -omega^2 (theta - theta_f (1 - exp(-q theta))) - K_ef (E - E_f*(theta)) dtheta
    E       = dtheta^2/2 + omega^2 theta^2/2 + E_st          (E_st = 0, wrist in free range)

``E_f*`` is :func:`fmu_src.model.control.target_energy_post` (polynomial (17), held at its end
value for theta >= theta_f). The equilibrium ``theta_eq`` solves
``theta = theta_f (1 - exp(-q theta))``: it lies a little *below* theta_f (1.4e-4 rad
for the paper's q = 2.5), i.e. on the polynomial side of the kink of E_f* at theta_f.
The Jacobian at (theta_eq, 0) is::

    A = [[0, 1],
         [-omega^2 (1 - theta_f q exp(-q theta_eq)),  -K_ef (E_eq - E_f*(theta_eq))]]

The energy-feedback term contributes only a *damping* entry: its derivative with
respect to theta is ``-K_ef (omega^2 theta - dE_f*/dtheta) dtheta``, which vanishes at
rest, and with respect to dtheta it is ``-K_ef (E - E_f*) - K_ef dtheta^2``, which at
rest is ``-K_ef (E_eq - E_f*_eq)``. So the sign of the energy error at the finish
decides stability: positive damps, negative pumps energy in.

``target_rhs`` has the python-control ``(t, x, u, params)`` signature and calls
``fmu_src``; ``params`` is a dict with ``"pc"`` (ControllerParams), ``"pm"``
(PlantParams) and ``"theta2"`` [rad] (the wrist angle that sets E_st, default 0). The
nonlinear run of (18) that checks the linearisation is
:func:`rigs.verify.stability_checks.simulate_target`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.optimize import brentq

from fmu_src.model.control import (
    polynomial,
    pseudo_energy,
    target_acceleration,
    target_energy_post,
)
from fmu_src.model.params import ParameterError
from rigs.verify.linear import central_jacobian, modal, verdict


def target_rhs(t, x, u, params):
    """Right-hand side of the post-impact target dynamics (18), python-control signature.

    Parameters
    ----------
    t : float [s]                 unused (autonomous)
    x : array (2,)                ``(theta [rad], dtheta [rad/s])``
    u : array (0,)                no inputs
    params : dict                 ``pc`` ControllerParams, ``pm`` PlantParams,
                                  optional ``theta2`` [rad] for E_st (default 0)

    Returns
    -------
    numpy.ndarray (2,) : ``(dtheta [rad/s], ddtheta [rad/s2])``
    """
    pc, pm = params["pc"], params["pm"]
    theta, dtheta = float(x[0]), float(x[1])
    poly = polynomial(pc, pm)
    E_star, _ = target_energy_post(theta, poly, pc.theta_f)
    E = pseudo_energy(theta, dtheta, params.get("theta2", 0.0), pc.omega, pm)
    return np.array([dtheta, target_acceleration(theta, dtheta, E, E_star, 1, pc)])  # (18)


def target_system(pc, pm, theta2: float = 0.0) -> control.NonlinearIOSystem:
    """:func:`target_rhs` wrapped as a python-control ``nlsys`` (states theta, dtheta)."""
    return control.nlsys(target_rhs, None, inputs=0, outputs=["theta", "dtheta"],
                         states=["theta", "dtheta"], name="target_dynamics_18",
                         params={"pc": pc, "pm": pm, "theta2": theta2})


def target_equilibrium(pc) -> float:
    """theta_eq [rad]: the non-zero root of ``theta = theta_f (1 - exp(-q theta))``.

    g(theta) = theta - theta_f (1 - exp(-q theta)) has g(0) = 0, a minimum at
    theta_m = ln(q theta_f)/q and g(theta_f) = theta_f exp(-q theta_f) > 0, so the root
    lies in (theta_m, theta_f) when q theta_f > 1; otherwise only theta = 0 is an
    equilibrium and a ``ParameterError`` names q.
    """
    qf = pc.q * pc.theta_f
    if not qf > 1.0:
        raise ParameterError("q", pc.q, 1.0 / pc.theta_f, math.inf, "1/rad")

    w2 = pc.omega * pc.omega

    def g(th):  # the spring of (18), at rest: theta - theta_f (1 - exp(-q theta))
        return -target_acceleration(th, 0.0, 0.0, 0.0, 1, pc) / w2

    lo = math.log(qf) / pc.q
    if g(pc.theta_f) <= 0.0:  # exp underflowed: the root is theta_f to round-off
        return pc.theta_f
    return brentq(g, lo, pc.theta_f, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


def target_jacobian(theta: float, dtheta: float, pc, pm, theta2: float = 0.0) -> np.ndarray:
    """Analytic Jacobian d f / d (theta, dtheta) of (18) [[0, 1], [1/s2, 1/s]].

    Uses dE/dtheta = omega^2 theta, dE/ddtheta = dtheta and dE_f*/dtheta from
    :func:`fmu_src.model.control.target_energy_post` (valid off the kink at theta_f); in
    planned mode the energy error below its floor ``err_floor_share * dE_finish`` is the
    floor (fix 6 of
    :func:`fmu_src.model.control.target_acceleration`).
    """
    poly = polynomial(pc, pm)
    E_star, dE_star = target_energy_post(theta, poly, pc.theta_f)
    E = pseudo_energy(theta, dtheta, theta2, pc.omega, pm)
    w2 = pc.omega * pc.omega
    stiff = -w2 * (1.0 - pc.theta_f * pc.q * math.exp(-pc.q * theta))
    floor = pc.err_floor_share * pc.dE_finish
    if pc.mode >= 0.5 and E - E_star < floor:  # planned fix 6: the error's floor
        return np.array([[0.0, 1.0], [stiff, -pc.K_ef * floor]])
    j10 = stiff - pc.K_ef * (w2 * theta - dE_star) * dtheta
    j11 = -pc.K_ef * (E - E_star) - pc.K_ef * dtheta * dtheta
    return np.array([[0.0, 1.0], [j10, j11]])


@dataclass
class TargetReport:
    """Linearisation of (18) at its finish equilibrium (units in the field comments)."""

    theta_f: float            # desired finish [rad]
    theta_eq: float           # equilibrium [rad]; theta_f - theta_eq is the kink distance
    E_eq: float               # pseudo energy at the equilibrium [rad2/s2]
    E_star_eq: float          # E_f*(theta_eq) [rad2/s2]
    dE_star_eq: float         # dE_f*/dtheta at theta_eq [rad/s2]
    A: np.ndarray             # Jacobian from control.linearize (forward FD of nlsys)
    A_analytic: np.ndarray    # analytic Jacobian
    A_fd: np.ndarray          # central finite difference
    eigenvalues: np.ndarray   # of A_analytic [1/s]
    omega_eff: float          # omega sqrt(1 - theta_f q exp(-q theta_eq)) [rad/s]
    modes: list = field(default_factory=list)

    @property
    def energy_error(self) -> float:
        """E_eq - E_f*(theta_eq) [rad2/s2]; its sign decides the linear verdict."""
        return self.E_eq - self.E_star_eq

    @property
    def kink_distance(self) -> float:
        """theta_f - theta_eq [rad]: the radius beyond which E_f* switches branch."""
        return self.theta_f - self.theta_eq

    @property
    def max_real(self) -> float:
        return float(np.max(self.eigenvalues.real))

    @property
    def verdict(self) -> str:
        return verdict(self.max_real)


def analyse_target(pc, pm, theta2: float = 0.0) -> TargetReport:
    """Equilibrium, linearisation (nlsys + analytic + central FD), eigenvalues of (18)."""
    th = target_equilibrium(pc)
    x_eq = np.array([th, 0.0])
    sys = target_system(pc, pm, theta2)
    A_lin = np.asarray(control.linearize(sys, x_eq, [], eps=1e-7).A)
    A_an = target_jacobian(th, 0.0, pc, pm, theta2)
    params = {"pc": pc, "pm": pm, "theta2": theta2}
    eps = min(1e-6, 0.25 * max(pc.theta_f - th, 1e-12))  # stay off the kink at theta_f
    A_fd = central_jacobian(lambda x: target_rhs(0.0, x, None, params), x_eq, [eps, 1e-6])
    poly = polynomial(pc, pm)
    E_star, dE_star = target_energy_post(th, poly, pc.theta_f)
    eigs = np.linalg.eigvals(A_an)
    w_eff_sq = -A_an[1][0]  # the stiffness of (18) at rest (its energy term is zero there)
    return TargetReport(theta_f=pc.theta_f, theta_eq=th,
                        E_eq=pseudo_energy(th, 0.0, theta2, pc.omega, pm), E_star_eq=E_star,
                        dE_star_eq=dE_star, A=A_lin, A_analytic=A_an, A_fd=A_fd,
                        eigenvalues=eigs, omega_eff=math.sqrt(max(w_eff_sq, 0.0)),
                        modes=modal(eigs))


def target_margin(pc, pm) -> float:
    """Largest real part [1/s] of the linearised (18); NaN if there is no finish
    equilibrium (q theta_f <= 1)."""
    try:
        th = target_equilibrium(pc)
    except ParameterError:
        return float("nan")
    return float(np.max(np.linalg.eigvals(target_jacobian(th, 0.0, pc, pm)).real))
