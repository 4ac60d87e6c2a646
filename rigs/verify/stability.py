"""Linearised stability of the finish: the closed loop and the sampled loop as co-simulated.

The stability analysis answers two questions about the finish of the swing
(docs/stability.md has the numbers), one module per part:

1. the post-impact target dynamics (18): :mod:`rigs.verify.target_dynamics`;
2. the closed loop, its sampled form and the largest stable macro step: this module, with
   :func:`post_impact_verdict`, the one line of both for the swing report.

The other parts: :mod:`rigs.verify.stability_map` (a margin over two parameters, and its
plot), :mod:`rigs.verify.stability_checks` (the nonlinear simulations that cross-check the
linear predictions), :mod:`rigs.verify.stability_report` (the ``golfrig stability``
report's text), :mod:`rigs.verify.linear` (the shared numerical tools). The command is
:mod:`rigs.cli.stability`.

**Closed loop** of the plant (:func:`fmu_src.model.dynamics.rhs`, friction included) and the
controller (:func:`fmu_src.model.control.control_law`, limits applied) about a rest
equilibrium ``x* = (th1*, th2*, 0, 0)``: continuous poles of ``A + B K`` and the
*sampled* loop as co-simulated (torques evaluated on ``x_k`` and held over the macro
step ``h``)::

    Gauss-Seidel (no delay):  x_{k+1} = (Phi(h) + Gamma(h) K) x_k
    Jacobi (one step delay):  [x_{k+1}; u_{k+1}] = [[Phi, Gamma], [K, 0]] [x_k; u_k]

with ``Phi = exp(A h)``, ``Gamma = int_0^h exp(A s) ds B`` (ZOH, from
``control.sample_system``) and ``K = d tau / d x`` by central differences of the law.

The plant's right-hand side is written once as a python-control ``(t, x, u, params)``
function that calls ``fmu_src``; ``params`` is a dict with ``"pm"`` (PlantParams).
Everything here is analysis code (numpy allowed); the per-step simulation loops call the
``math``-based hot path of ``fmu_src`` unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.optimize import brentq, fsolve

from fmu_src.model.control import control_law, polynomial
from fmu_src.model.dynamics import accelerations, rhs, saturate
from fmu_src.model.kinematics import alpha
from fmu_src.model.params import ParameterError
from fmu_src.model.stops import stop_energy, stop_torque_elastic
from rigs.verify.linear import (
    H_RANGE,
    central_jacobian,
    modal,
    pole_text,
    spectral_radius,
    verdict,
    zoh,
)
from rigs.verify.target_dynamics import analyse_target, target_equilibrium

# ---------------------------------------------------------------------------------------
# Closed loop: plant (1)/(4) + post-impact law (20)/(22)
# ---------------------------------------------------------------------------------------

def plant_rhs(t, x, u, params):
    """Plant state derivative, python-control signature: :func:`fmu_src.model.dynamics.rhs`.

    x : array (4,) ``(th1, th2 [rad], dth1, dth2 [rad/s])``; u : array (2,) applied motor
    torques ``(tau1, tau2)`` [N.m]; ``params["pm"]`` the plant.
    """
    return np.array(rhs(tuple(float(v) for v in x), float(u[0]), float(u[1]), params["pm"]))


def plant_system(pm) -> control.NonlinearIOSystem:
    """:func:`plant_rhs` as a python-control ``nlsys``."""
    names = ["theta1", "theta2", "dtheta1", "dtheta2"]
    return control.nlsys(plant_rhs, None, inputs=["tau1", "tau2"], outputs=names,
                         states=names, name="plant", params={"pm": pm})


def controller_torques(x, pc, pm, poly=None):
    """Applied torques ``(tau1, tau2)`` [N.m] for state ``x``: the law, then the plant's
    limits (as in the co-simulation); also returns the :class:`ControlOutput`."""
    out = control_law(float(x[0]), float(x[1]), float(x[2]), float(x[3]), pc, pm, poly)
    t1, t2, _ = saturate(out.tau1, out.tau2, pm)
    return t1, t2, out


#: A wrist angle within this of a stop's start angle [rad] is reported as on its edge.
EDGE_TOL = 1e-9


def wrist_region(th2: float, pm) -> str:
    """``"free"``, ``"cw stop"``, ``"ccw stop"``, or ``"cw edge"``/``"ccw edge"`` when the
    wrist angle [rad] is within :data:`EDGE_TOL` of a stop's start angle (where the stop
    law (2) has a kink: zero torque outside, slope ``b0 b1 / sigma`` inside)."""
    if abs(th2 - pm.cw_theta_lim) <= EDGE_TOL:
        return "cw edge"
    if abs(th2 - pm.ccw_theta_lim) <= EDGE_TOL:
        return "ccw edge"
    if th2 < pm.cw_theta_lim:
        return "cw stop"
    if th2 > pm.ccw_theta_lim:
        return "ccw stop"
    return "free"


_REGION_ORDER = {"free": 0, "ccw edge": 1, "cw edge": 1, "cw stop": 2, "ccw stop": 2}


def stop_slope_jump(edge: str, pm) -> float:
    """Slope of the elastic stop torque just inside a stop [N.m/rad] (zero outside):
    the kink the linearisation straddles at an edge equilibrium (one-sided FD)."""
    lim = pm.cw_theta_lim if edge.startswith("cw") else pm.ccw_theta_lim
    d = -1e-7 if edge.startswith("cw") else 1e-7
    return (stop_torque_elastic(lim + d, pm) - stop_torque_elastic(lim, pm)) / d


@dataclass
class Equilibrium:
    """A rest equilibrium of the closed loop."""

    x: np.ndarray          # (th1, th2, 0, 0) [rad, rad, rad/s, rad/s]
    u: np.ndarray          # applied torques (tau1, tau2) [N.m]
    theta: float           # pseudo-link angle [rad]
    region: str            # wrist: free / cw stop / ccw stop
    comp_active: bool      # torque compensation (22) moving torque to the shoulder
    tau1_clipped: bool     # shoulder command beyond its limit
    tau2_limited: bool     # wrist torque at its limit
    residual: float        # max |x'| at x [rad/s2]
    E_st: float = 0.0      # stop energy in the pseudo energy (14) [rad2/s2]

    @property
    def limits_inactive(self) -> bool:
        return not (self.comp_active or self.tau1_clipped or self.tau2_limited)


def _equilibrium_at(th1, th2, pc, pm, poly) -> Equilibrium:
    x = np.array([th1, th2, 0.0, 0.0])
    t1, t2, out = controller_torques(x, pc, pm, poly)
    dd = accelerations(th1, th2, 0.0, 0.0, t1, t2, pm)
    return Equilibrium(x=x, u=np.array([t1, t2]), theta=out.theta,
                       region=wrist_region(th2, pm), comp_active=out.comp_active > 0.5,
                       tau1_clipped=abs(out.tau1_unlimited) > pm.tau1_max,
                       tau2_limited=abs(t2) >= pm.tau2_max,
                       residual=float(max(abs(dd[0]), abs(dd[1]))),
                       E_st=stop_energy(th2, pm))


def closed_loop_equilibria(pc, pm, n_scan: int = 721, tol: float = 1e-8) -> list[Equilibrium]:
    """All rest equilibria of the closed loop with theta = theta_eq, wrist in [-pi, pi].

    While the shoulder clip is inactive the law makes ddtheta equal the target dynamics,
    so a rest point has theta = theta_eq; on that curve (th1 = theta_eq - alpha(th2)) the
    wrist acceleration is scanned for sign changes over ``n_scan`` angles, each root is
    bracketed with ``brentq`` and polished with ``fsolve`` on both accelerations. Roots
    whose residual exceeds ``tol`` [rad/s2] (sign changes across a pole, a2 = 0) are
    dropped. Sorted: free wrist range first.
    """
    th_eq = target_equilibrium(pc)
    poly = polynomial(pc, pm)

    def dd2(th2):
        th1 = th_eq - alpha(th2, pm)
        t1, t2, _ = controller_torques((th1, th2, 0.0, 0.0), pc, pm, poly)
        return accelerations(th1, th2, 0.0, 0.0, t1, t2, pm)[1]

    def both(q):
        t1, t2, _ = controller_torques((q[0], q[1], 0.0, 0.0), pc, pm, poly)
        return accelerations(q[0], q[1], 0.0, 0.0, t1, t2, pm)

    grid = np.linspace(-math.pi, math.pi, n_scan)
    vals = [dd2(g) for g in grid]
    found = []
    for g0, g1, v0, v1 in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if not (math.isfinite(v0) and math.isfinite(v1)) or v0 * v1 > 0:
            continue
        th2 = g0 if v0 == 0 else (g1 if v1 == 0 else brentq(dd2, g0, g1, xtol=1e-14))
        q = fsolve(both, [th_eq - alpha(th2, pm), th2], xtol=1e-14)
        eq = _equilibrium_at(q[0], q[1], pc, pm, poly)
        if eq.residual <= tol and not any(np.allclose(eq.x, e.x, atol=1e-9) for e in found):
            found.append(eq)
    return sorted(found, key=lambda e: (_REGION_ORDER[e.region], e.x[1]))


@dataclass
class ClosedLoopReport:
    """Continuous linearisation of the closed loop at one equilibrium."""

    eq: Equilibrium
    A: np.ndarray              # d f / d x of the plant (central FD) [1/s, 1/s2]
    B: np.ndarray              # d f / d tau [1/(kg.m2)]
    K: np.ndarray              # d tau / d x of the law [N.m/rad, N.m.s/rad]
    A_nlsys: np.ndarray        # control.linearize of the plant (forward FD), cross-check
    B_nlsys: np.ndarray
    poles: np.ndarray          # eig(A + B K) [1/s]
    modes: list = field(default_factory=list)

    @property
    def A_cl(self) -> np.ndarray:
        return self.A + self.B @ self.K

    @property
    def max_real(self) -> float:
        return float(np.max(self.poles.real))

    @property
    def verdict(self) -> str:
        return verdict(self.max_real)


def _fd_steps(x):
    return 1e-6 * np.maximum(1.0, np.abs(np.asarray(x, dtype=float)))


def feedback_gain(eq: Equilibrium, pc, pm) -> np.ndarray:
    """K = d tau / d x (2 x 4) of :func:`controller_torques` at ``eq`` (central FD).

    The step (1e-6) is far below the kink distance theta_f - theta_eq (1.4e-4 rad for the
    paper's gains), so both sides of the difference use the same branch of E_f*.
    """
    poly = polynomial(pc, pm)
    return central_jacobian(lambda x: np.array(controller_torques(x, pc, pm, poly)[:2]),
                            eq.x, _fd_steps(eq.x))


def analyse_closed_loop(pc, pm, eq: Equilibrium | None = None) -> ClosedLoopReport:
    """Linearise plant and law at ``eq`` (default: the preferred equilibrium of
    :func:`preferred_equilibrium`) and return the continuous closed-loop poles."""
    if eq is None:
        eq = preferred_equilibrium(pc, pm)
    params = {"pm": pm}
    xu = np.concatenate([eq.x, eq.u])

    def f(z):
        return plant_rhs(0.0, z[:4], z[4:], params)

    J = central_jacobian(f, xu, _fd_steps(xu))
    lin = control.linearize(plant_system(pm), eq.x, eq.u, eps=1e-7)
    K = feedback_gain(eq, pc, pm)
    A, B = J[:, :4], J[:, 4:]
    poles = np.linalg.eigvals(A + B @ K)
    return ClosedLoopReport(eq=eq, A=A, B=B, K=K, A_nlsys=np.asarray(lin.A),
                            B_nlsys=np.asarray(lin.B), poles=poles, modes=modal(poles))


def preferred_equilibrium(pc, pm) -> Equilibrium:
    """The equilibrium to analyse: the first one with the wrist in the free range, else
    the first one in a stop. Raises ``ValueError`` if the closed loop has none."""
    eqs = closed_loop_equilibria(pc, pm)
    if not eqs:
        raise ValueError("the closed loop has no rest equilibrium at theta = theta_eq "
                         "(shoulder saturated along the whole finish curve)")
    return eqs[0]


# ---------------------------------------------------------------------------------------
# Sampled loop (ZOH over the macro step h)
# ---------------------------------------------------------------------------------------

COUPLINGS = ("gauss-seidel", "jacobi")


def sampled_matrix(A, B, K, h: float, coupling: str = "gauss-seidel") -> np.ndarray:
    """Transition matrix of the sampled loop for macro step ``h`` [s].

    Gauss-Seidel: ``Phi + Gamma K`` (4 x 4). Jacobi: state ``(x_k, u_k)`` with
    ``u_{k+1} = K x_k`` (6 x 6).
    """
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling = {coupling!r} is not one of {COUPLINGS}")
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"h = {h!r} s must be a finite positive macro step")
    Phi, Gam = zoh(A, B, h)
    if coupling == "gauss-seidel":
        return Phi + Gam @ K
    m = K.shape[0]
    return np.block([[Phi, Gam], [K, np.zeros((m, m))]])


@dataclass
class StepLimit:
    """Where the sampled loop is stable over a macro-step range."""

    coupling: str
    h_limit: float | None      # largest h [s] with rho < 1 on all of [h_min, h_limit]
    stable_at_min: bool        # rho(h_min) < 1
    beyond_range: bool         # still stable at h_max of the search
    windows: list              # stable intervals [(h_a, h_b)] of the scan [s]
    hs: np.ndarray             # scan [s]
    rho: np.ndarray            # spectral radius on the scan [1]


def largest_stable_step(A, B, K, coupling: str = "gauss-seidel", h_range=H_RANGE,
                        n_scan: int = 80, rtol: float = 1e-4) -> StepLimit:
    """Largest macro step with spectral radius < 1, by a log scan then bisection.

    The scan over ``h_range`` [s] finds the first stable -> unstable change; a geometric
    bisection narrows it to relative width ``rtol``. Stable windows further up the scan
    (rare) are listed but do not extend ``h_limit``.
    """
    hs = np.geomspace(h_range[0], h_range[1], n_scan)
    rho = np.array([spectral_radius(sampled_matrix(A, B, K, h, coupling)) for h in hs])
    stable = rho < 1.0
    windows, start = [], None
    for i, s in enumerate(stable):
        if s and start is None:
            start = hs[i]
        if not s and start is not None:
            windows.append((start, hs[i - 1]))
            start = None
    if start is not None:
        windows.append((start, hs[-1]))
    if not stable[0]:
        return StepLimit(coupling, None, False, False, windows, hs, rho)
    bad = np.nonzero(~stable)[0]
    if bad.size == 0:
        return StepLimit(coupling, float(hs[-1]), True, True, windows, hs, rho)
    lo, hi = float(hs[bad[0] - 1]), float(hs[bad[0]])
    for _ in range(100):
        if hi / lo - 1.0 < rtol:
            break
        mid = math.sqrt(lo * hi)
        if spectral_radius(sampled_matrix(A, B, K, mid, coupling)) < 1.0:
            lo = mid
        else:
            hi = mid
    return StepLimit(coupling, lo, True, False, windows, hs, rho)


# ---------------------------------------------------------------------------------------
# The swing report's line
# ---------------------------------------------------------------------------------------

def post_impact_verdict(pc, pm, h: float | None = None) -> str:
    """One line for the swing report: the linearised finish and the sampled-loop limit.

    Never raises: a failed analysis is reported in the line.
    """
    try:
        rep = analyse_target(pc, pm)
        dom = max(rep.eigenvalues, key=lambda s: (s.real, s.imag))
        line = (f"post-impact target dynamics: eigenvalues {pole_text(dom, '.3f')} 1/s at "
                f"theta_eq = {rep.theta_eq:.5f} rad, {rep.verdict} "
                f"(valid for |theta - theta_eq| < {rep.kink_distance:.1e} rad)")
    except (ParameterError, ValueError, ArithmeticError) as exc:
        return f"post-impact target dynamics: analysis failed: {exc}"
    try:
        cl = analyse_closed_loop(pc, pm)
        lim = largest_stable_step(cl.A, cl.B, cl.K, "gauss-seidel")
        deg = 180.0 / math.pi
        where = (f" (wrist at {cl.eq.x[1] * deg:.1f} deg, "
                 + ("free range)" if cl.eq.region == "free" else
                    f"{cl.eq.region.replace('edge', 'stop edge')})"))
        if lim.h_limit is None:
            s = f"unstable at every macro step >= {H_RANGE[0] * 1e3:g} ms"
        elif lim.beyond_range:
            s = f"stable up to at least h = {lim.h_limit * 1e3:g} ms"
        else:
            s = f"stable up to h = {lim.h_limit * 1e3:.3g} ms"
        line += (f"; closed loop{where}: continuous {cl.verdict} "
                 f"(max Re {cl.max_real:+.3f} 1/s), sampled loop {s}")
        if h is not None:
            rho = spectral_radius(sampled_matrix(cl.A, cl.B, cl.K, h))
            line += f", spectral radius {rho:.6f} at h = {h * 1e3:g} ms"
    except (ParameterError, ValueError, ArithmeticError) as exc:
        line += f"; closed loop: {exc}"
    return line
