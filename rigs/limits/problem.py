"""The swing as a trajectory optimisation: multiple shooting with CasADi and IPOPT.

Decision variables (docs/limits.md has the reasoning):

* the state at every node of two phases, before impact (``n_pre`` intervals sharing
  ``T1``) and the finish (``n_post`` intervals sharing ``T2``), the intervals before impact
  graded geometrically to be shortest at the impact, the finish's uniform
  (:meth:`Grid.shares`);
* the motor commands ``u = (tau1, tau2)`` at every node, linear between nodes (first-order
  hold): the slew limit is then ``|u_k+1 - u_k| <= rate_max * dt``, and the profile resampled
  at the 1 ms macro step meets the requirement's per-step slew check exactly;
* the impact time ``T1`` and the finish's duration ``T2``;
* the start's shoulder speed inside the start set (below).

Start set: the address posture of :func:`fmu_src.model.params.plant_setup` (theta1_0,
theta2_0; 0 and 0) at rest, except that the shoulder may already move back at up to the
push of model R8 (|dtheta1_0| <= 0.01 rad/s, towards the backswing).

Constraints: every interval's end equals the start of the next (RK4 with ``substeps`` per
interval on :mod:`rigs.limits.plant`); |tau_i| <= tau_i_max; the slew limits;
theta1_min <= theta1 <= theta1_max and |tau_st| <= ``stop_peak_max`` at every RK4 substep
of both phases; theta <= 0 before the impact node, theta = 0 and dtheta >= 0 at it (the
first upward crossing, eq. 5's pseudo link with the club's geometry); with the finish:
at the last node theta = theta_f, the robot at rest and held there by its last command
(zero speeds and zero accelerations: it stays settled), by the finish requirement's deadline
``settle_by - settle_margin`` (3.5 s) after the start (:func:`deadline`).

Objective: the largest horizontal club-head speed v_x at the impact node.

Without the finish (``n_post = 0``) the answer is "pre-impact only": an upper bound on what a
swing that also has to stop can do.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from fmu_src.model.params import plant_setup
from rigs.limits.binding import binding_constraints
from rigs.limits.guess import rollout
from rigs.limits.plant import TwoLink, accelerations, motor_lag, required_torques
from rigs.verify.requirements import DEFAULT_SPEC

#: R8's push: the start's shoulder speed may be anywhere in [-PUSH, 0] rad/s.
PUSH = 0.01
#: smoothing of |du| in the total-variation constraint (units of tau1_max)
TV_EPS = 1e-2


@dataclass(frozen=True)
class Grid:
    """Transcription settings: intervals per phase, RK4 substeps per interval, time bounds."""

    n_pre: int = 80             # intervals from the start to the impact
    n_post: int = 60            # intervals of the finish (0: pre-impact only)
    substeps: int = 12          # RK4 substeps per interval
    t_impact_min: float = 0.1   # s
    t_impact_max: float = 2.5   # s
    t_post_min: float = 0.1     # s, shortest finish
    max_iter: int = 1500        # IPOPT iterations
    tol: float = 1e-7           # IPOPT's tolerance
    grade_pre: float = 3.0      # first / last interval length before impact (finer at impact)
    grade_post: float = 1.0     # last / first interval length of the finish (uniform: the
                                # wrist may meet its stop late in the braking, docs/limits.md)

    def shares(self) -> tuple[np.ndarray, np.ndarray]:
        """Each interval's share of its phase's duration, ``(before impact, finish)``:
        geometric (``grade_pre``, ``grade_post``), so the intervals before impact are
        shortest at the impact, where the swing is fastest."""
        return (_geometric(self.n_pre, self.grade_pre)[::-1],
                _geometric(self.n_post, self.grade_post))

    def node_times(self, t1: float, t2: float) -> np.ndarray:
        """Node times [s] for the phase durations ``t1``, ``t2``."""
        a, b = self.shares()
        return np.concatenate([[0.0], t1 * np.cumsum(a), t1 + t2 * np.cumsum(b)])


def _geometric(n: int, ratio: float) -> np.ndarray:
    """``n`` shares summing to 1, growing geometrically from the first to the last by
    ``ratio``."""
    if n == 0:
        return np.zeros(0)
    q = ratio ** (1.0 / max(n - 1, 1))
    w = q ** np.arange(n)
    return w / w.sum()


@dataclass
class Optimum:
    """The oracle's answer: ``v_max`` [m/s], the v_x at the impact node (the optimum's;
    for a witness solve, the target), NaN unless ``converged``."""

    v_max: float
    converged: bool
    status: str
    iterations: int
    seconds: float
    t_impact: float
    t_settled: float | None
    finish: bool
    binding: list
    time: np.ndarray = field(repr=False)      # node times [s]
    x: np.ndarray = field(repr=False)         # (n, nx) states at the nodes
    u: np.ndarray = field(repr=False)         # (n, 2) commands at the nodes [N.m]
    k_impact: int = 0
    details: dict = field(default_factory=dict)

    def as_guess(self):
        """``(X, U, T1, T2)``: this solution as the first guess of another solve."""
        return self.x, self.u, self.t_impact, (self.t_settled or self.t_impact) - self.t_impact


def deadline(spec) -> float:
    """The finish's deadline [s] the swings are judged by (``finish`` of
    :mod:`rigs.verify.requirements`): settled ``settle_margin`` before ``settle_by``."""
    return spec.settle_by - spec.settle_margin


def _rk4(model, x, tau_a, tau_m, tau_b, h):
    k1 = model.rhs(x, tau_a)
    k2 = model.rhs(x + 0.5 * h * k1, tau_m)
    k3 = model.rhs(x + 0.5 * h * k2, tau_m)
    k4 = model.rhs(x + h * k3, tau_b)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _interval(model, nsub: int):
    """``F(x, u0, u1, dt) -> (x_end, path)``: RK4 over one interval with the command linear
    from ``u0`` to ``u1``; ``path`` holds the model's path signals after every substep.
    With the motor lag, each substep advances the lag exactly under the substep's mid
    command and the joints under the lag's mean torque, as the plant does
    (:func:`fmu_src.model.integrate.lagged_rk4`)."""
    x = ca.SX.sym("x", model.nx)
    u0, u1 = ca.SX.sym("u0", model.nu), ca.SX.sym("u1", model.nu)
    dt = ca.SX.sym("dt")
    h = dt / nsub
    path = []
    xj, lag = (x[:4], x[4:]) if model.lag else (x, None)
    for j in range(nsub):
        ua, um, ub = (u0 + (u1 - u0) * (j + s) / nsub for s in (0.0, 0.5, 1.0))
        if model.lag:
            pairs = [motor_lag(lag[i], um[i], h, model.p.motor_lag) for i in range(2)]
            lag = ca.vertcat(pairs[0][0], pairs[1][0])
            mean = ca.vertcat(pairs[0][1], pairs[1][1])
            xj = _rk4(model, xj, mean, mean, mean, h)
        else:
            xj = _rk4(model, xj, ua, um, ub, h)
        path.append(model.path(xj))
    x_end = ca.vertcat(xj, lag) if model.lag else xj
    return ca.Function("F", [x, u0, u1, dt], [x_end, ca.horzcat(*path)])


def _resample(t, v, tq):
    return np.stack([np.interp(tq, t, v[:, i]) for i in range(v.shape[1])], axis=1)


def initial_guess(model, grid: Grid):
    """Node states, commands and phase durations ``(X, U, T1, T2)``: for the robot, the
    rollout of :func:`rigs.limits.guess.rollout` from the start set's upper end resampled
    onto the grid; for another model, rest and zero torque over half the impact-time range."""
    n_nodes = grid.n_pre + grid.n_post + 1
    if not isinstance(model, TwoLink):
        t1 = 0.5 * (grid.t_impact_min + grid.t_impact_max)
        return np.zeros((n_nodes, model.nx)), np.zeros((n_nodes, model.nu)), t1, 1.0
    t, xs, us, k_hit = rollout(model.p, model.start[1][:4])
    t1 = t[k_hit] if k_hit is not None else 0.6 * grid.t_impact_max
    t1 = min(max(t1, grid.t_impact_min), grid.t_impact_max)
    t2 = max(min(1.5, deadline(DEFAULT_SPEC) - t1 - 0.1), grid.t_post_min)
    tq = grid.node_times(t1, t2)
    X, U = _resample(t, xs, tq), _resample(t, us, tq)
    if model.lag:
        X = np.hstack([X, U])
    return X, U, t1, t2


def start_set(setup=None):
    """The start set of the module docstring as bounds ``(lo, hi)`` on
    ``(theta1, theta2, dtheta1, dtheta2)`` [rad, rad/s] (``setup``: a
    :class:`fmu_src.model.params.PlantSetup`, default :func:`plant_setup`)."""
    s = setup if setup is not None else plant_setup()
    return ([s.theta1_0, s.theta2_0, -PUSH, 0.0], [s.theta1_0, s.theta2_0, 0.0, 0.0])


def two_link(p, spec=DEFAULT_SPEC) -> TwoLink:
    """The robot ``p`` with the stop-peak limit of ``spec`` and :func:`start_set`."""
    return TwoLink(p, stop_peak_max=spec.stop_limit(p), start=start_set())


class SwingProblem:
    """The NLP of the module docstring for ``model`` (:class:`rigs.limits.plant.TwoLink`,
    e.g. from :func:`two_link`, or :class:`rigs.limits.plant.SingleLink`), solved by
    :meth:`solve`.

    ``theta_f`` [rad]: the finish angle (with ``grid.n_post > 0``); ``spec``: a
    :class:`rigs.verify.requirements.SwingSpec` for the finish deadline (:func:`deadline`).
    """

    def __init__(self, model, *, theta_f: float, grid: Grid = Grid(), spec=DEFAULT_SPEC,
                 others=()):
        self.model, self.grid, self.spec, self.theta_f = model, grid, spec, theta_f
        self.finish = grid.n_post > 0
        #: robots (PlantParams) the trajectory must stay feasible for: at every node the
        #: torques each needs for the model's accelerations (:func:`required_torques`) keep
        #: the model's torque limits, and their steps its slew limits (``robust_torque``,
        #: ``robust_slew``; the robust optimal plan, :mod:`rigs.limits.optimal_style`)
        self.others = tuple(others)

    # -- the transcription --------------------------------------------------------------

    def interval(self):
        """The interval function ``F(x, u0, u1, dt) -> (x_end, path)`` (:func:`_interval`)."""
        return _interval(self.model, self.grid.substeps)

    def required(self):
        """``R(x, u) -> need`` (2 per robot of :attr:`others`, stacked) [N.m]: the torques
        each of those robots needs at the node state ``x`` for the accelerations the
        model has there under its applied torques (the command ``u``; with the lag, the
        lag states)."""
        m = self.model
        x, u = ca.SX.sym("x", m.nx), ca.SX.sym("u", m.nu)
        tau = x[4:6] if m.lag else u
        dd = accelerations(x[0], x[1], x[2], x[3], tau[0], tau[1], m.p)
        need = [t for p in self.others
                for t in required_torques(x[0], x[1], x[2], x[3], dd[0], dd[1], p)]
        return ca.Function("R", [x, u], [ca.vertcat(*need)])

    def durations(self, t1: float, t2: float) -> np.ndarray:
        """Length [s] of every interval for the phase durations ``t1``, ``t2``."""
        a, b = self.grid.shares()
        return np.concatenate([t1 * a, t2 * b])

    def _variables(self):
        m, g = self.model, self.grid
        n = g.n_pre + g.n_post
        X = ca.MX.sym("X", m.nx, n + 1)
        S = ca.MX.sym("S", m.nu, n + 1)           # commands scaled by their limits
        T = ca.MX.sym("T", 2)                     # (T1, T2)
        return X, S, T, n

    def _bounds(self, n):
        """Bounds of X, S, T (as (lo, hi) arrays in the NLP's order)."""
        m, g = self.model, self.grid
        xlo = np.full((m.nx, n + 1), -np.inf)
        xhi = np.full((m.nx, n + 1), np.inf)
        xlo[:, 0], xhi[:, 0] = m.start
        slo, shi = -np.ones((m.nu, n + 1)), np.ones((m.nu, n + 1))
        tlo = [g.t_impact_min, g.t_post_min if self.finish else 0.0]
        thi = [g.t_impact_max, deadline(self.spec) if self.finish else 0.0]
        lo = np.concatenate([xlo.ravel(order="F"), slo.ravel(order="F"), tlo])
        hi = np.concatenate([xhi.ravel(order="F"), shi.ravel(order="F"), thi])
        return lo, hi

    def _constraints(self, X, S, T, n):
        m, g = self.model, self.grid
        umax = ca.DM(m.u_max)
        U = ca.diag(umax) @ S
        a, b = g.shares()
        dts = ca.horzcat(T[0] * ca.DM(a).T, T[1] * ca.DM(b).T)
        F = self.interval().map(n)
        x_end, path = F(X[:, :-1], U[:, :-1], U[:, 1:], dts)
        cons = []  # (name, expression, lo, hi)
        cons.append(("dynamics", ca.vec(x_end - X[:, 1:]), 0.0, 0.0))
        pth = ca.reshape(path, len(m.path_limits), -1)
        for i, (lo_name, hi_name, lo, hi) in enumerate(m.path_limits):
            cons.append((f"{lo_name}/{hi_name}", ca.vec(pth[i, :]), lo, hi))
        rmax = ca.DM(m.rate_max)
        du = U[:, 1:] - U[:, :-1]
        lim = rmax @ dts
        cons.append(("slew", ca.vec(ca.vertcat(du - lim, -du - lim)), -np.inf, 0.0))
        if self.others:
            scale = ca.diag(ca.repmat(1.0 / umax, len(self.others), 1))
            need = scale @ self.required().map(n + 1)(X, U)  # in units of each limit
            cons.append(("robust_torque", ca.vec(need), -1.0, 1.0))
            dn = need[:, 1:] - need[:, :-1]
            lim_n = ca.repmat(ca.diag(1.0 / umax) @ rmax, len(self.others), 1) @ dts
            cons.append(("robust_slew", ca.vec(ca.vertcat(dn - lim_n, -dn - lim_n)),
                         -np.inf, 0.0))
        theta = ca.horzcat(*[m.theta(X[:, k]) for k in range(1, g.n_pre)])
        cons.append(("before_impact", ca.vec(theta), -np.inf, 0.0))
        xi = X[:, g.n_pre]
        cons.append(("impact", m.theta(xi), 0.0, 0.0))
        cons.append(("impact_upward", m.dtheta(xi), 0.0, np.inf))
        if self.finish:
            xf = X[:, -1]
            cons.append(("finish_theta", m.theta(xf) - self.theta_f, 0.0, 0.0))
            cons.append(("finish_rest", m.rest(xf, U[:, -1]), 0.0, 0.0))
            cons.append(("settle_by", T[0] + T[1], -np.inf, deadline(self.spec)))
        return cons, m.v_x(xi)

    # -- solving ------------------------------------------------------------------------

    def solve(self, guess=None, *, v_target: float | None = None, v_cap: float | None = None,
              smooth: float = 0.0, tv1: tuple | None = None) -> Optimum:
        """Solve the NLP (IPOPT); ``guess``: ``(X, U, T1, T2)`` as :func:`initial_guess`
        returns (default: that guess; :meth:`Optimum.as_guess` for a warm start).

        ``v_target`` [m/s]: instead of the fastest swing, find one that hits at exactly
        this v_x (a witness that the speed is reachable) with commands as close as can be
        to the guess's (least mean squared difference, in units of each limit). From the
        default guess this converges (light club, default grid, 27 m/s: 615 iterations);
        warm-started from a 58 m/s optimum it did not within 1500.

        ``v_cap`` [m/s]: the fastest swing with v_x at most this (the plan style
        ``optimal``, :mod:`rigs.limits.optimal_style`); ``smooth``: the weight of a penalty
        on the commands' steps between nodes (mean square, in units of each limit), which
        picks the smoothest swing once the cap binds; ``tv1 = (k, bound)``: the shoulder
        command's total variation from node ``k`` to the end at most ``bound`` [N.m]
        (smoothed, sqrt(du^2 + eps^2) per interval with eps = 1e-2 tau1_max: a little
        stricter than the bound; the requirement tau1_smoothness from the top)."""
        m, g = self.model, self.grid
        X, S, T, n = self._variables()
        cons, vx = self._constraints(X, S, T, n)
        w = ca.vertcat(ca.vec(X), ca.vec(S), T)
        gexpr = ca.vertcat(*[c[1] for c in cons])
        glo = np.concatenate([np.full(c[1].numel(), c[2]) for c in cons])
        ghi = np.concatenate([np.full(c[1].numel(), c[3]) for c in cons])
        lo, hi = self._bounds(n)
        Xg, Ug, t1, t2 = guess if guess is not None else initial_guess(m, g)
        if not self.finish:
            Xg, Ug, t2 = Xg[:g.n_pre + 1], Ug[:g.n_pre + 1], 0.0
        Sg = Ug / np.asarray(m.u_max)
        Sg0 = ca.DM(np.clip(Sg.T, -1, 1))  # the guess's commands: a witness stays near them
        w0 = np.concatenate([Xg.T.ravel(order="F"), np.clip(Sg.T, -1, 1).ravel(order="F"),
                             [t1, t2]])
        w0 = np.clip(w0, lo, hi)
        if v_target is None:
            f = -vx / 30.0
            if v_cap is not None:
                gexpr = ca.vertcat(gexpr, vx)
                glo, ghi = np.append(glo, -np.inf), np.append(ghi, v_cap)
            if smooth:
                f = f + smooth * ca.sumsqr(S[:, 1:] - S[:, :-1]) / S.numel()
        else:
            gexpr = ca.vertcat(gexpr, vx - v_target)
            glo, ghi = np.append(glo, 0.0), np.append(ghi, 0.0)
            f = ca.sumsqr(S - Sg0) / S.numel()
        if tv1 is not None:
            k0, nn = int(tv1[0]), S.shape[1]
            d1 = S[0, k0 + 1:nn] - S[0, k0:nn - 1]
            gexpr = ca.vertcat(gexpr, ca.sum2(ca.sqrt(d1 ** 2 + TV_EPS ** 2)))
            glo, ghi = np.append(glo, -np.inf), np.append(ghi, tv1[1] / m.u_max[0])
        nlp = {"x": w, "f": f, "g": gexpr}
        opts = {"ipopt.max_iter": g.max_iter, "ipopt.tol": g.tol, "ipopt.print_level": 0,
                "ipopt.sb": "yes", "print_time": False,
                "ipopt.acceptable_tol": 1e-5, "ipopt.acceptable_iter": 15,
                "show_eval_warnings": False}  # a trial step deep into a stop: IPOPT backs off
        solver = ca.nlpsol("swing", "ipopt", nlp, opts)
        t0 = time.perf_counter()
        sol = solver(x0=w0, lbx=lo, ubx=hi, lbg=glo, ubg=ghi)
        seconds = time.perf_counter() - t0
        st = solver.stats()
        opt = self._optimum(sol, st, seconds, n)
        opt.details["capped"] = v_cap is not None
        if self.others:
            opt.details["robust_price"] = self._robust_prices(cons, sol, n)
        return opt

    def _robust_prices(self, cons, sol, n) -> list:
        """Per robot of :attr:`others`: what its constraints cost the objective, the sum of
        the magnitudes of the multipliers of its ``robust_torque`` and ``robust_slew`` rows
        times 30 (the objective is -v_x/30): the reach [m/s] one unit of relaxation of all
        of them (torque rows in units of each torque limit, slew rows in those units per
        interval) would give to first order. Which robot of a set
        binds the swing most (:func:`rigs.limits.optimal_style.optimal_plan` shrinks those
        first); a robot whose torques only touch a limit where the model's do too costs
        nothing."""
        lam = np.abs(np.asarray(sol["lam_g"]).ravel())
        k, no = 0, len(self.others)
        price = np.zeros(no)
        for name, expr, _, _ in cons:
            size = expr.numel()
            if name == "robust_torque":    # vec of (2 no, n + 1): robot j rows 2j, 2j + 1
                rows = lam[k:k + size].reshape((2 * no, n + 1), order="F")
                price += rows.reshape(no, -1).sum(axis=1)
            elif name == "robust_slew":    # vec of (4 no, n): (dn - lim) over (-dn - lim)
                rows = lam[k:k + size].reshape((4 * no, n), order="F")
                price += rows.reshape(2, no, -1).sum(axis=(0, 2))
            k += size
        return [30.0 * float(v) for v in price]

    def _optimum(self, sol, st, seconds, n) -> Optimum:
        m, g = self.model, self.grid
        wv = np.asarray(sol["x"]).ravel()
        nxs = m.nx * (n + 1)
        Xv = wv[:nxs].reshape((n + 1, m.nx))
        Uv = wv[nxs:nxs + m.nu * (n + 1)].reshape((n + 1, m.nu)) * np.asarray(m.u_max)
        t1, t2 = float(wv[-2]), float(wv[-1])
        tn = g.node_times(t1, t2)
        status = st.get("return_status", "unknown")
        converged = bool(st.get("success", False)) or status == "Solved_To_Acceptable_Level"
        xi = Xv[g.n_pre]
        vx = float(ca.evalf(m.v_x(ca.DM(xi))))
        opt = Optimum(v_max=vx if converged else math.nan, converged=converged,
                      status=status, iterations=int(st.get("iter_count", -1)),
                      seconds=seconds, t_impact=t1,
                      t_settled=t1 + t2 if self.finish else None, finish=self.finish,
                      binding=[], time=tn, x=Xv, u=Uv, k_impact=g.n_pre)
        opt.binding, opt.details["binding_where"] = binding_constraints(self, opt)
        return opt


def solve_limits(p, *, theta_f: float, grid: Grid = Grid(), spec=DEFAULT_SPEC) -> Optimum:
    """The oracle for plant ``p``: :class:`SwingProblem` of :func:`two_link` solved."""
    return SwingProblem(two_link(p, spec), theta_f=theta_f, grid=grid, spec=spec).solve()
