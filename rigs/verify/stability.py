"""Linearised stability of the post-impact target dynamics and of the sampled closed loop.

Two questions, both answered about the finish (docs/stability.md has the numbers):

1. **Target dynamics (18)**, the 1-DOF system the post-impact law imposes on the pseudo
   link (theta >= 0), with state ``x = (theta [rad], dtheta [rad/s])``::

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

2. **Closed loop** of the plant (:func:`fmu_src.model.dynamics.rhs`, friction included) and the
   controller (:func:`fmu_src.model.control.control_law`, limits applied) about a rest
   equilibrium ``x* = (th1*, th2*, 0, 0)``: continuous poles of ``A + B K`` and the
   *sampled* loop as co-simulated (torques evaluated on ``x_k`` and held over the macro
   step ``h``)::

       Gauss-Seidel (no delay):  x_{k+1} = (Phi(h) + Gamma(h) K) x_k
       Jacobi (one step delay):  [x_{k+1}; u_{k+1}] = [[Phi, Gamma], [K, 0]] [x_k; u_k]

   with ``Phi = exp(A h)``, ``Gamma = int_0^h exp(A s) ds B`` (ZOH, from
   ``control.sample_system``) and ``K = d tau / d x`` by central differences of the law.

The right-hand sides are written once as python-control ``(t, x, u, params)`` functions
that call ``fmu_src``; ``params`` is a dict with ``"pc"`` (ControllerParams), ``"pm"``
(PlantParams) and, for the target dynamics, ``"theta2"`` [rad] (the wrist angle that sets
E_st, default 0). Everything here is analysis code (numpy allowed); the per-step
simulation loops call the ``math``-based hot path of ``fmu_src`` unchanged.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, fsolve

from fmu_src.model.control import (
    control_law,
    polynomial,
    pseudo_energy,
    target_acceleration,
    target_energy_post,
)
from fmu_src.model.dynamics import accelerations, rhs, saturate
from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.kinematics import alpha, pseudo_link
from fmu_src.model.params import (
    BY_NAME,
    ControllerParams,
    Param,
    ParameterError,
    PlantParams,
    controller_params,
    plant_params,
    plant_setup,
)
from fmu_src.model.stops import stop_energy, stop_torque_elastic
from rigs.outputs.atomic import atomic_path, writable_dir

#: Real parts within this band [1/s] are reported as "marginal" (round-off of the FD).
MARGIN_TOL = 1e-9

#: Range of macro steps [s] searched for the sampled-loop limit (brief: 0.1 ms .. 500 ms).
H_RANGE = (1e-4, 0.5)


# ---------------------------------------------------------------------------------------
# 1. Target dynamics (18)
# ---------------------------------------------------------------------------------------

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


def central_jacobian(fun, x, eps) -> np.ndarray:
    """Central-difference Jacobian of ``fun(x) -> array`` at ``x`` with steps ``eps``."""
    x = np.asarray(x, dtype=float)
    eps = np.broadcast_to(np.asarray(eps, dtype=float), x.shape)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps[i]
        cols.append((np.asarray(fun(x + d)) - np.asarray(fun(x - d))) / (2.0 * eps[i]))
    return np.column_stack(cols)


def modal(eigs, h: float | None = None) -> list[dict]:
    """Per pole: natural frequency [rad/s], damping ratio [1], decay rate [1/s].

    Continuous poles ``s`` if ``h`` is None, else discrete poles ``z`` mapped by
    ``s = ln(z)/h`` (principal branch).
    """
    rows = []
    for lam in np.atleast_1d(eigs):
        if h is None:
            s = complex(lam)
        elif abs(lam) == 0.0:  # a pure delay state: infinitely fast decay
            s = complex(-math.inf, 0.0)
        else:
            s = complex(np.log(complex(lam))) / h
        wn = abs(s)
        zeta = (-s.real / wn) if 0 < wn < math.inf else float("nan")
        rows.append({"pole": complex(lam), "s": s, "wn": wn, "rate": s.real,
                     "freq": abs(s.imag), "zeta": zeta,
                     "mag": abs(complex(lam))})
    return rows


def verdict(max_real: float, tol: float = MARGIN_TOL) -> str:
    """Stability words for the largest real part [1/s] of a continuous spectrum."""
    if max_real < -tol:
        return "asymptotically stable"
    if max_real > tol:
        return "unstable"
    return "marginal (linearisation inconclusive)"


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


def simulate_target(pc, pm, x0, t_end: float, *, n_out: int = 20001, rtol=1e-12,
                    atol=1e-13):
    """Nonlinear run of (18) with ``solve_ivp`` (DOP853) from ``x0`` [rad, rad/s].

    Stops early (terminal event) if theta falls back below 0, where the real controller
    would switch to the pre-impact law (15). Returns ``(t [s], x (n, 2), fell_back)``.
    """
    params = {"pc": pc, "pm": pm, "theta2": 0.0}

    def f(t, x):
        return target_rhs(t, x, None, params)

    def back(t, x):
        return x[0]

    back.terminal, back.direction = True, -1.0
    t_eval = np.linspace(0.0, t_end, n_out)
    sol = solve_ivp(f, (0.0, t_end), list(x0), method="DOP853", rtol=rtol, atol=atol,
                    t_eval=t_eval, events=back, max_step=0.05)
    return sol.t, sol.y.T, bool(sol.t_events[0].size)


def fit_damped_oscillation(t, y, floor: float = 0.0):
    """Decay rate [1/s] and angular frequency [rad/s] of an oscillation ``y(t)`` about 0.

    Method (independent of any prediction): the zero crossings of ``y`` (linear
    interpolation) are spaced by half a damped period, so the frequency is ``pi`` over the
    least-squares slope of crossing time against crossing index; between two crossings
    the largest ``|y|`` (refined with a parabola through three samples) is one point of
    the envelope, and the rate is the least-squares slope of ``ln(envelope)`` against
    time. One extremum per half period makes the fit immune to small fast ripple. Half
    periods whose extremum is below ``floor`` are ignored (noise).
    Returns ``(rate, freq, n_half_periods)``.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    sgn = np.signbit(y)
    idx = np.nonzero(sgn[1:] != sgn[:-1])[0]
    tz = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    te, ye, tzk = [], [], []
    for k in range(idx.size - 1):
        i0, i1 = idx[k] + 1, idx[k + 1] + 1
        seg = np.abs(y[i0:i1])
        if seg.size == 0 or seg.max() <= floor:
            continue
        j = i0 + int(np.argmax(seg))
        peak, tp = abs(y[j]), t[j]
        if i0 < j < i1 - 1:
            y0, y1, y2 = abs(y[j - 1]), abs(y[j]), abs(y[j + 1])
            den = y0 - 2.0 * y1 + y2
            if den != 0.0:
                d = 0.5 * (y0 - y2) / den
                peak, tp = y1 - 0.25 * (y0 - y2) * d, t[j] + d * (t[j + 1] - t[j])
        te.append(tp)
        ye.append(peak)
        tzk.append((k, tz[k]))
    if len(te) < 3:
        raise ValueError(f"fit_damped_oscillation: only {len(te)} half periods above "
                         f"{floor}; need >= 3 (longer run or larger perturbation)")
    rate = float(np.polyfit(te, np.log(ye), 1)[0])
    ks, ts = zip(*tzk)
    half = float(np.polyfit(ks, ts, 1)[0])
    return rate, math.pi / half, len(te)


# ---------------------------------------------------------------------------------------
# 2. Closed loop: plant (1)/(4) + post-impact law (20)/(22)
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
# 2b. Sampled loop (ZOH over the macro step h)
# ---------------------------------------------------------------------------------------

COUPLINGS = ("gauss-seidel", "jacobi")


def zoh(A, B, h: float):
    """``(Phi, Gamma)`` of the plant held over ``h`` [s] (``control.sample_system``)."""
    n, m = B.shape
    sysd = control.sample_system(control.ss(A, B, np.eye(n), np.zeros((n, m))), h,
                                 method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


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


def spectral_radius(M) -> float:
    """max |eig(M)| [1]."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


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


def simulate_loop(pc, pm, x0, h: float, n_steps: int, *, coupling: str = "gauss-seidel",
                  h_int_max: float | None = None, stop_dev: float | None = None,
                  x_ref=None):
    """Nonlinear sampled closed loop, the co-simulation's timing, with a fixed step count.

    At t_k = k h the law is evaluated on x_k (Gauss-Seidel) or on x_{k-1} (Jacobi; at k = 0
    on x_0), the limited torques are held and :func:`fmu_src.model.integrate.rk4` advances the
    plant with ``substeps(h, h_int_max)`` substeps. Stops early when the state is not
    finite or, if ``stop_dev`` is given, when ``max|x_k - x_ref|`` exceeds it.
    Returns ``(t [s], x (n+1, 4))`` (truncated on an early stop).
    """
    if h_int_max is None:
        h_int_max = plant_setup().h_int_max
    nsub = substeps(h, h_int_max)
    poly = polynomial(pc, pm)
    x = tuple(float(v) for v in x0)
    u = controller_torques(x, pc, pm, poly)[:2]
    xs = [x]
    for _ in range(n_steps):
        if coupling == "gauss-seidel":
            u = controller_torques(x, pc, pm, poly)[:2]
        x_new = rk4(x, u[0], u[1], pm, h, nsub)
        if coupling == "jacobi":
            u = controller_torques(x, pc, pm, poly)[:2]  # seen by the plant next step
        x = x_new
        if not all(math.isfinite(v) for v in x):
            break
        xs.append(x)
        if stop_dev is not None and max(abs(a - b) for a, b in zip(x, x_ref)) > stop_dev:
            break
    xs = np.array(xs)
    return h * np.arange(xs.shape[0]), xs


def growth_rate(t, dev) -> float:
    """Least-squares slope [1/s] of ln(running peak of |dev|) over the second half of the
    record: > 0 grows, < 0 decays."""
    a = np.abs(np.asarray(dev, dtype=float))
    n = a.size
    w = max(n // 20, 2)
    tt, mm = [], []
    for i in range(n // 2, n - w + 1, w):
        seg = a[i:i + w]
        if seg.max() > 0:
            tt.append(t[i + int(np.argmax(seg))])
            mm.append(math.log(seg.max()))
    if len(tt) < 2:
        return float("nan")
    return float(np.polyfit(tt, mm, 1)[0])


# ---------------------------------------------------------------------------------------
# 3. Stability map
# ---------------------------------------------------------------------------------------

@dataclass
class StabilityMap:
    """A margin over a grid of two parameters (controller or plant names)."""

    x_name: str
    y_name: str
    xs: np.ndarray
    ys: np.ndarray
    margin: np.ndarray         # (len(ys), len(xs))
    metric: str                # "target" [1/s] or "sampled" [1]
    point: tuple               # the base parameters' (x, y)
    h: float | None = None

    @property
    def boundary(self) -> float:
        """Margin value on the stability boundary (0 for real parts, 1 for radii)."""
        return 0.0 if self.metric == "target" else 1.0


def with_values(pc, pm, **values):
    """Validated copies of ``pc``/``pm`` with ``values`` set (names from either table)."""
    c_over = {k: v for k, v in values.items() if k in ControllerParams._fields}
    p_over = {k: v for k, v in values.items() if k in PlantParams._fields}
    unknown = set(values) - set(c_over) - set(p_over)
    if unknown:
        raise ValueError(f"unknown parameter name(s) {sorted(unknown)}: use names of the "
                         "controller or plant parameter table")
    pc2 = controller_params(**{**pc._asdict(), **c_over}) if c_over else pc
    pm2 = plant_params(**{**pm._asdict(), **p_over}) if p_over else pm
    return pc2, pm2


def stability_map(pc, pm, x_name="K_ef", x_range=(0.0, 2.0, 41), y_name="q",
                  y_range=(0.5, 5.0, 41), metric="target", h=1e-3,
                  coupling="gauss-seidel") -> StabilityMap:
    """Margin over a ``x_name`` x ``y_name`` grid.

    metric ``"target"``: largest real part [1/s] of the linearised (18) (< 0 stable);
    ``"sampled"``: spectral radius [1] of the sampled loop at ``h`` [s] about the
    preferred equilibrium (< 1 stable; NaN where there is none). Ranges are
    ``(lo, hi, n)``; values outside a parameter's allowed range give NaN.
    """
    if metric not in ("target", "sampled"):
        raise ValueError(f"metric = {metric!r} is not 'target' or 'sampled'")
    xs = np.linspace(float(x_range[0]), float(x_range[1]), int(x_range[2]))
    ys = np.linspace(float(y_range[0]), float(y_range[1]), int(y_range[2]))
    margin = np.full((ys.size, xs.size), np.nan)
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            try:
                pc2, pm2 = with_values(pc, pm, **{x_name: xv, y_name: yv})
                if metric == "target":
                    margin[j, i] = target_margin(pc2, pm2)
                else:
                    cl = analyse_closed_loop(pc2, pm2)
                    margin[j, i] = spectral_radius(sampled_matrix(cl.A, cl.B, cl.K, h,
                                                                  coupling))
            except (ParameterError, ValueError, ArithmeticError):
                continue
    base = {**pc._asdict(), **pm._asdict()}
    return StabilityMap(x_name, y_name, xs, ys, margin, metric,
                        (base[x_name], base[y_name]), h if metric == "sampled" else None)


def _label(name: str) -> str:
    p = BY_NAME.get(name)
    return f"{name} [{p.unit}]" if p is not None else name


def plot_stability_map(m: StabilityMap, path) -> Path:
    """Write a PNG of the map: colour = margin minus its boundary value on a symmetric-log
    scale (red unstable, blue stable), black contour = boundary, star = base point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import SymLogNorm

    path = Path(path)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    try:
        b = m.boundary
        rel = m.margin - b
        finite = rel[np.isfinite(rel)]
        span = float(np.max(np.abs(finite))) if finite.size else 1.0
        span = span if span > 0 else 1.0
        norm = SymLogNorm(linthresh=max(span * 1e-3, 1e-12), vmin=-span, vmax=span)
        mesh = ax.pcolormesh(m.xs, m.ys, rel, shading="auto", cmap="RdBu_r", norm=norm)
        if m.metric == "target":
            what = "largest real part of linearised (18) [1/s]"
        else:
            what = f"spectral radius - 1 of the sampled loop, h = {m.h * 1e3:g} ms [1]"
        fig.colorbar(mesh, ax=ax, label=what)
        if finite.size and finite.min() < 0.0 < finite.max():
            ax.contour(m.xs, m.ys, rel, levels=[0.0], colors="k", linewidths=1.2)
        names = (m.x_name, m.y_name)
        is_default = all(n in BY_NAME and abs(v - BY_NAME[n].default) < 1e-12
                         for n, v in zip(names, m.point))
        from_paper = all(n in BY_NAME and BY_NAME[n].source.startswith("paper") for n in names)
        label = (("paper's gains" if from_paper else "table defaults") if is_default
                 else "chosen gains")
        ax.plot(*m.point, marker="*", color="gold", markeredgecolor="k", markersize=14,
                linestyle="none", label=label)
        ax.set_xlabel(_label(m.x_name))
        ax.set_ylabel(_label(m.y_name))
        ax.set_title("post-impact stability map (black: boundary, grey: no equilibrium)")
        ax.set_facecolor("0.8")
        ax.legend(loc="best")
        fig.tight_layout()
        with atomic_path(path) as tmp:  # a reader never sees half a PNG
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------
# 5. Cross-checks against simulation
# ---------------------------------------------------------------------------------------

def crosscheck_target(pc, pm, perturbation: float | None = None, t_end: float = 30.0):
    """Simulated vs predicted decay rate [1/s] and frequency [rad/s] of (18).

    Starts at rest, ``perturbation`` [rad] above theta_eq (default: a tenth of the kink
    distance, so the run stays on one branch of E_f*). Returns a dict.
    """
    rep = analyse_target(pc, pm)
    d = perturbation if perturbation is not None else 0.1 * rep.kink_distance
    t, x, fell = simulate_target(pc, pm, (rep.theta_eq + d, 0.0), t_end)
    rate, freq, n = fit_damped_oscillation(t, x[:, 0] - rep.theta_eq, floor=1e-6 * d)
    dom = max(rep.eigenvalues, key=lambda s: s.real)
    return {"perturbation": d, "rate_sim": rate, "freq_sim": freq, "n_peaks": n,
            "rate_lin": float(dom.real), "freq_lin": float(abs(dom.imag)),
            "max_dev": float(np.max(np.abs(x[:, 0] - rep.theta_eq))), "fell_back": fell}


def crosscheck_sampled(pc, pm, cl: ClosedLoopReport, h: float = 1e-3, t_end: float = 5.0,
                       perturbation: float = 1e-6, coupling: str = "gauss-seidel"):
    """Nonlinear sampled loop vs its linear prediction at macro step ``h`` [s].

    The run starts on the target mode: the state is displaced along the real part of the
    eigenvector of the sampled matrix whose pole ``ln(z)/h`` is nearest the target
    eigenvalue (E_st of the equilibrium included), scaled so the largest angle deviation
    is ``perturbation`` [rad]. The fitted decay rate and frequency of theta - theta_eq are
    compared with that pole, and the whole state deviation with the linear recursion
    ``x_{k+1} = M x_k``. Returns a dict.
    """
    M = sampled_matrix(cl.A, cl.B, cl.K, h, coupling)
    zs, vs = np.linalg.eig(M)
    target = max(analyse_target(pc, pm, theta2=cl.eq.x[1]).eigenvalues, key=lambda s: s.imag)
    with np.errstate(divide="ignore"):
        s_all = np.log(zs.astype(complex)) / h
    i = int(np.argmin(np.abs(s_all - target)))
    v = np.real(vs[:4, i])
    dx0 = perturbation * v / np.max(np.abs(v[:2]))
    x0 = cl.eq.x + dx0
    n = int(round(t_end / h))
    t, xs = simulate_loop(pc, pm, x0, h, n, coupling=coupling,
                          stop_dev=1e3 * perturbation, x_ref=cl.eq.x)
    th = np.array([pseudo_link(*row, pm)[0] for row in xs]) - cl.eq.theta
    z0 = dx0 if coupling == "gauss-seidel" else np.concatenate([dx0, cl.K @ dx0])
    lin = [z0]
    for _ in range(xs.shape[0] - 1):
        lin.append(M @ lin[-1])
    lin = np.array(lin)[:, :4]
    dev = xs - cl.eq.x
    scale = np.max(np.abs(lin), axis=0)
    lin_err = float(np.max(np.abs(dev - lin) / np.where(scale > 0, scale, 1.0)))
    s_t = complex(s_all[i])
    out = {"h": h, "steps": xs.shape[0] - 1, "lin_rel_err": lin_err,
           "rate_lin": s_t.real, "freq_lin": abs(s_t.imag), "z": complex(zs[i]),
           "growth_sim": growth_rate(t, np.linalg.norm(dev, axis=1)),
           "growth_lin": math.log(spectral_radius(M)) / h}
    try:
        rate, freq, npk = fit_damped_oscillation(t, th, floor=1e-6 * perturbation)
        out.update(rate_sim=rate, freq_sim=freq, n_peaks=npk)
    except ValueError:
        out.update(rate_sim=float("nan"), freq_sim=float("nan"), n_peaks=0)
    return out


def step_limit_demo(pc, pm, cl: ClosedLoopReport, limit: StepLimit, factor: float = 1.25,
                    perturbation: float = 1e-7, n_steps: int | None = None):
    """Simulate the nonlinear sampled loop at ``h_limit/factor`` and ``h_limit*factor``.

    Returns a list of dicts (h [s], predicted rho, measured growth [1/s], predicted
    growth ln(rho)/h [1/s]). Empty if there is no finite limit in the searched range.
    """
    if limit.h_limit is None or limit.beyond_range:
        return []
    rows = []
    for h in (limit.h_limit / factor, limit.h_limit * factor):
        M = sampled_matrix(cl.A, cl.B, cl.K, h, limit.coupling)
        rho = spectral_radius(M)
        g_pred = math.log(rho) / h
        # about 6 e-folds: long enough to see the trend, short of the round-off floor
        steps = n_steps or int(min(4000, max(20, math.ceil(6.0 / abs(math.log(rho))))))
        x0 = cl.eq.x + np.array([perturbation, perturbation, 0.0, 0.0])
        t, xs = simulate_loop(pc, pm, x0, h, steps, coupling=limit.coupling,
                              stop_dev=1e4 * perturbation, x_ref=cl.eq.x)
        g = growth_rate(t, np.linalg.norm(xs - cl.eq.x, axis=1))
        rows.append({"h": h, "rho": rho, "growth_pred": g_pred, "growth_sim": g,
                     "steps": xs.shape[0] - 1})
    return rows


# ---------------------------------------------------------------------------------------
# 4. Reports and CLI
# ---------------------------------------------------------------------------------------

def _c(z: complex, fmt: str = ".4f") -> str:
    z = complex(z)
    if abs(z.imag) < 1e-12:
        return f"{z.real:+{fmt}}"
    return f"{z.real:+{fmt}}±{abs(z.imag):{fmt}}j"


def post_impact_verdict(pc, pm, h: float | None = None) -> str:
    """One line for the swing report: the linearised finish and the sampled-loop limit.

    Never raises: a failed analysis is reported in the line.
    """
    try:
        rep = analyse_target(pc, pm)
        dom = max(rep.eigenvalues, key=lambda s: (s.real, s.imag))
        line = (f"post-impact target dynamics: eigenvalues {_c(dom, '.3f')} 1/s at "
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


def _matrix_text(M, fmt="{:+.6g}") -> str:
    return "\n".join("    [" + ", ".join(fmt.format(v) for v in row) + "]" for row in M)


def format_target(rep: TargetReport) -> str:
    """The target-dynamics part of the CLI report."""
    err_nl = float(np.max(np.abs(rep.A - rep.A_analytic)))
    err_fd = float(np.max(np.abs(rep.A_fd - rep.A_analytic)))
    lines = [
        "Target dynamics (18), linearised at the finish",
        f"  theta_f                      {rep.theta_f:.10f} rad",
        f"  theta_eq                     {rep.theta_eq:.10f} rad",
        f"  theta_f - theta_eq           {rep.kink_distance:.4e} rad (kink of E_f*: "
        "linearisation valid inside this)",
        f"  E(theta_eq)                  {rep.E_eq:.6f} rad2/s2",
        f"  E_f*(theta_eq)               {rep.E_star_eq:.6f} rad2/s2",
        f"  E - E_f*                     {rep.energy_error:+.6f} rad2/s2",
        f"  dE_f*/dtheta                 {rep.dE_star_eq:+.6f} rad/s2",
        "  A (analytic) [[-, 1], [1/s2, 1/s]]:",
        _matrix_text(rep.A_analytic),
        f"  |A_nlsys - A_analytic|max    {err_nl:.2e}   |A_fd - A_analytic|max {err_fd:.2e}",
        f"  omega_eff                    {rep.omega_eff:.6f} rad/s",
        f"  damping term -K_ef(E-E_f*)   {rep.A_analytic[1, 1]:+.6f} 1/s",
        "  pole                 wn [rad/s]   zeta [1]     rate [1/s]",
    ]
    for m in rep.modes:
        if m["pole"].imag >= 0:
            lines.append(f"  {_c(m['pole'], '.5f'):<20} {m['wn']:<12.6f} {m['zeta']:<12.6f} "
                         f"{m['rate']:+.6f}")
    lines.append(f"  verdict: {rep.verdict}")
    return "\n".join(lines)


def format_closed_loop(cl: ClosedLoopReport, eqs, target: TargetReport, pm) -> str:
    """The closed-loop part of the CLI report."""
    deg = 180.0 / math.pi
    lines = ["Closed-loop rest equilibria at theta = theta_eq",
             "  th1 [deg]    th2 [deg]    wrist      tau1 [N.m]  tau2 [N.m]  limits"]
    for e in eqs:
        lim = "inactive" if e.limits_inactive else ", ".join(
            w for w, f in (("compensation", e.comp_active), ("tau1 clip", e.tau1_clipped),
                           ("tau2 limit", e.tau2_limited)) if f)
        lines.append(f"  {e.x[0] * deg:<12.4f} {e.x[1] * deg:<12.4f} {e.region:<10} "
                     f"{e.u[0]:<11.5f} {e.u[1]:<11.5f} {lim}")
    e = cl.eq
    if e.region.endswith("edge"):
        lines.append(f"  NOTE: the wrist rests on the {e.region} of its stop: the stop torque is "
                     "zero there and its slope jumps to "
                     f"{stop_slope_jump(e.region, pm):+.4g} N.m/rad inside; the central "
                     "differences below average the two sides")
    elif e.region != "free":
        lines.append("  NOTE: no equilibrium with the wrist in the free range; analysing the "
                     f"one in the {e.region}")
    lines += [
        f"Closed loop linearised at th1 = {e.x[0] * deg:.4f} deg, th2 = {e.x[1] * deg:.4f} deg",
        "  A (plant) [1/s, 1/s2]:", _matrix_text(cl.A),
        "  B (plant) [1/(kg.m2)]:", _matrix_text(cl.B),
        "  K = dtau/dx [N.m/rad, N.m.s/rad]:", _matrix_text(cl.K),
        f"  |A_nlsys - A|max = {np.max(np.abs(cl.A_nlsys - cl.A)):.2e}, "
        f"|B_nlsys - B|max = {np.max(np.abs(cl.B_nlsys - cl.B)):.2e}",
        "  pole                  wn [rad/s]   zeta [1]     rate [1/s]",
    ]
    for m in cl.modes:
        if m["pole"].imag >= -1e-12:
            lines.append(f"  {_c(m['pole'], '.5f'):<21} {m['wn']:<12.6f} {m['zeta']:<12.6f} "
                         f"{m['rate']:+.6f}")
    dist = max(min(abs(p - s) for p in cl.poles) for s in target.eigenvalues)
    lines.append(f"  target dynamics (18) with E_st(th2*) = {e.E_st:.4f} "
                 f"included: {_c(target.eigenvalues[0])} 1/s, among the closed-loop poles "
                 f"to {dist:.1e} 1/s")
    lines.append(f"  verdict (continuous): {cl.verdict}")
    return "\n".join(lines)


def format_sampled(cl: ClosedLoopReport, h: float, limits) -> str:
    """The sampled-loop part of the CLI report."""
    lines = [f"Sampled loop (ZOH), macro step h = {h * 1e3:g} ms"]
    for coupling in COUPLINGS:
        M = sampled_matrix(cl.A, cl.B, cl.K, h, coupling)
        zs = np.linalg.eigvals(M)
        lines.append(f"  {coupling}: spectral radius {spectral_radius(M):.9f}")
        lines.append("    z                          |z|           ln(z)/h [1/s]")
        for m in modal(zs, h):
            if m["pole"].imag >= -1e-12:
                lines.append(f"    {_c(m['pole'], '.8f'):<26} {m['mag']:<13.9f} "
                             f"{_c(m['s'], '.4f')}")
    lines.append(f"Largest stable macro step (search {H_RANGE[0] * 1e3:g} ms .. "
                 f"{H_RANGE[1] * 1e3:g} ms)")
    for lim in limits:
        if lim.h_limit is None:
            txt = "unstable at every step of the search"
        elif lim.beyond_range:
            txt = f">= {lim.h_limit * 1e3:g} ms (stable over the whole search)"
        else:
            txt = f"{lim.h_limit * 1e3:.4g} ms"
        win = ", ".join(f"{a * 1e3:.3g}-{b * 1e3:.3g} ms" for a, b in lim.windows) or "none"
        lines.append(f"  {lim.coupling:<13} h_max = {txt}; stable windows of the scan: {win}")
    return "\n".join(lines)


def _parse_gains(items):
    out = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"--gains item {it!r} is not NAME=VALUE")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise ValueError(f"--gains {k}: value {v!r} is not a number") from None
    return out


def _grid_arg(vals, flag):
    name, lo, hi, n = vals
    try:
        lo, hi, n = float(lo), float(hi), int(n)
    except ValueError:
        raise ValueError(f"{flag} expects NAME LO HI N, got {vals}") from None
    if not 2 <= n <= 400:
        raise ValueError(f"{flag} N = {n} is outside the allowed range [2, 400]")
    if name not in ControllerParams._fields and name not in PlantParams._fields:
        raise ValueError(f"{flag} NAME = {name!r} is not a controller or plant parameter")
    for what, v in (("LO", lo), ("HI", hi)):
        if not math.isfinite(v):
            raise ValueError(f"{flag} {name} {what} = {v!r} must be a finite number")
    if not lo < hi:
        raise ValueError(f"{flag} {name}: LO = {lo!r} must be below HI = {hi!r}")
    return name, (lo, hi, n)


#: The macro step of ``golfrig stability --h``: from the rig's smallest step to the top of
#: the step-limit search (above it the zero-order hold's matrix exponential overflows).
STEP = Param("h", "s", 1e-3, 1e-5, H_RANGE[1], "macro step of the sampled-loop analysis",
             "golfrig")


def _oscillates(rep: TargetReport) -> bool:
    """Whether the linearised (18) has an oscillating mode (what the cross-check fits)."""
    return bool(np.any(np.abs(rep.eigenvalues.imag) > 0.0))


def run_cli(args) -> int:
    """``golfrig stability``: print the report, write the map. Returns the exit status."""
    if args.controller == "tracking":  # the feedforward + PD loop (rigs.verify.tracking_stability)
        from rigs.verify.tracking_stability import run_cli as run_tracking
        return run_tracking(args)
    try:
        gains = _parse_gains(args.gains)
        pc0 = controller_params(mode=0.0 if args.mode == "literal" else 1.0)
        pc, pm = with_values(pc0, plant_params(), **gains)
        gx, rx = _grid_arg(args.grid_x, "--grid-x")
        gy, ry = _grid_arg(args.grid_y, "--grid-y")
        try:
            STEP.check(args.h)
        except ParameterError as e:
            raise ValueError(f"--h: {e}") from None
        if not args.no_plot:  # before any work, not when the map is done
            writable_dir(args.out, "--out")
    except (ValueError, ParameterError, TypeError) as exc:
        print(f"golfrig stability: {exc}", file=sys.stderr)
        return 2
    given = ", ".join(f"{k}={v:g}" for k, v in gains.items())
    try:
        rep = analyse_target(pc, pm)
    except (ParameterError, ValueError) as exc:  # gains outside the analysable range
        print(f"golfrig stability: target dynamics: {exc}", file=sys.stderr)
        return 2
    if not args.no_check and not _oscillates(rep):
        poles = ", ".join(f"{z.real:.4g}" for z in rep.eigenvalues)
        print(f"golfrig stability: --gains {given or '(defaults)'}: the linearised target "
              f"dynamics (18) do not oscillate (real poles {poles} 1/s), so the simulation "
              "cross-check has no oscillation to fit; the cross-check needs complex poles. "
              "Rerun with --no-check for the analysis alone", file=sys.stderr)
        return 2
    print(f"golfrig stability: mode {args.mode}, "
          + (f"gains {given}" if gains else "table defaults"))
    print(format_target(rep))
    if not args.no_check:
        ck = crosscheck_target(pc, pm)
        print(f"  simulation (solve_ivp, start {ck['perturbation']:.2e} rad above theta_eq):"
              f" rate {ck['rate_sim']:+.6f} 1/s (linear {ck['rate_lin']:+.6f}), "
              f"frequency {ck['freq_sim']:.6f} rad/s (linear {ck['freq_lin']:.6f})")
        E_i = polynomial(pc, pm)[0]
        t, x, fell = simulate_target(pc, pm, (0.0, math.sqrt(2.0 * E_i)), 20.0, n_out=2001)
        print("  from the impact state (theta = 0, dtheta = sqrt(2 E_i*)): "
              + (f"falls back below theta = 0 at t = {t[-1]:.3f} s" if fell else
                 f"|theta - theta_eq| = {abs(x[-1, 0] - rep.theta_eq):.2e} rad at "
                 f"t = {t[-1]:g} s"))
    status = 0
    try:
        eqs = closed_loop_equilibria(pc, pm)
        if not eqs:
            raise ValueError("no closed-loop rest equilibrium at theta = theta_eq")
        cl = analyse_closed_loop(pc, pm, eqs[0])
        print()
        print(format_closed_loop(cl, eqs, analyse_target(pc, pm, theta2=cl.eq.x[1]), pm))
        limits = [largest_stable_step(cl.A, cl.B, cl.K, c) for c in COUPLINGS]
        print()
        print(format_sampled(cl, args.h, limits))
        if not args.no_check:
            ck = crosscheck_sampled(pc, pm, cl, h=args.h)
            print(f"  simulation at h = {args.h * 1e3:g} ms (RK4 substeps): theta mode rate "
                  f"{ck['rate_sim']:+.5f} 1/s (linear {ck['rate_lin']:+.5f}), frequency "
                  f"{ck['freq_sim']:.5f} rad/s (linear {ck['freq_lin']:.5f}); "
                  f"max deviation from the linear recursion {ck['lin_rel_err']:.1e} "
                  "(relative)")
            for lim in limits:
                for r in step_limit_demo(pc, pm, cl, lim):
                    print(f"  {lim.coupling} at h = {r['h'] * 1e3:.4g} ms: rho "
                          f"{r['rho']:.6f}, growth simulated {r['growth_sim']:+.4f} 1/s, "
                          f"predicted {r['growth_pred']:+.4f} 1/s "
                          f"({'decays' if r['growth_sim'] < 0 else 'grows'})")
    except (ParameterError, ValueError, ArithmeticError) as exc:
        print(f"closed loop: {exc}")
        status = 1
    print()
    print(post_impact_verdict(pc, pm, args.h))
    if not args.no_plot:
        m = stability_map(pc, pm, gx, rx, gy, ry, metric=args.metric, h=args.h)
        path = plot_stability_map(m, Path(args.out) / f"stability_{gx}_{gy}_{args.metric}.png")
        print(f"stability map written to {path}")
    return status


def register_cli(subparsers) -> argparse.ArgumentParser:
    """Add the ``stability`` subcommand to a ``golfrig`` argparse ``subparsers``."""
    p = subparsers.add_parser(
        "stability", help="linearised stability of the finish and of the sampled loop",
        description="Linearise the post-impact target dynamics (18) and the closed loop "
                    "about the finish, report poles, the largest stable macro step "
                    "(Gauss-Seidel and Jacobi) and plot a stability map.")
    p.add_argument("--controller", choices=("energy", "tracking"), default="energy",
                   help="energy (default): the energy controller; tracking: the feedforward "
                   "+ PD loop at the finish (its --gains are Kp1, Kd1, Kp2, Kd2; "
                   "--motor-lag; no map)")
    p.add_argument("--motor-lag", type=float, default=2e-3, metavar="S",
                   help="with --controller tracking: motor lag [s] (default 0.002)")
    p.add_argument("--mode", choices=("literal", "planned"), default="planned",
                   help="controller mode (default planned)")
    p.add_argument("--gains", "--gain", nargs="*", action="extend", default=[],
                   metavar="NAME=VALUE",
                   help="override controller or plant parameters, e.g. --gains K_ef=0.5 q=3 "
                   "or, as in 'golfrig swing', --gain K_ef=0.5 --gain q=3")
    p.add_argument("--grid-x", nargs=4, default=["K_ef", "0", "2", "41"],
                   metavar=("NAME", "LO", "HI", "N"), help="map x axis (default K_ef 0 2 41)")
    p.add_argument("--grid-y", nargs=4, default=["q", "0.5", "5", "41"],
                   metavar=("NAME", "LO", "HI", "N"), help="map y axis (default q 0.5 5 41)")
    p.add_argument("--metric", choices=("target", "sampled"), default="target",
                   help="map margin: max real part of (18) or spectral radius at --h")
    p.add_argument("--h", type=float, default=1e-3,
                   help=f"macro step [s] (default 1e-3, allowed [{STEP.min:g}, {STEP.max:g}])")
    p.add_argument("--out", default="build/stability",
                   help="output directory for the PNG (checked writable first; the PNG is "
                   "written atomically)")
    p.add_argument("--no-plot", action="store_true", help="skip the map")
    p.add_argument("--no-check", action="store_true", help="skip the simulation cross-checks")
    p.set_defaults(func=run_cli)
    return p


def main(argv=None) -> int:
    """Stand-alone entry: ``python -m rigs.verify.stability [options]``."""
    parser = argparse.ArgumentParser(prog="golfrig")
    sub = parser.add_subparsers(dest="command", required=True)
    register_cli(sub)
    args = parser.parse_args(["stability", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
