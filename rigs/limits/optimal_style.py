"""The plan style ``optimal`` (issue 22): the oracle's swing with headroom, as a plan.

Not the paper's energy law: direct optimal control. :func:`optimal_plan` solves the
oracle's problem (:class:`rigs.limits.problem.SwingProblem`) on the controller's model
with every limit tightened by a documented :class:`Headroom` -- the share of each motor's
torque and slew, of the stop limit, a margin inside each end of the shoulder range and
before the finish's deadline, that the plan leaves to the PD feedback of the tracking
law (:func:`fmu_src.model.tracking.tracking_law`) and to what happens between the
transcription's substeps -- and with the impact speed capped at the requested v_x: the
fastest swing of the tightened robot if that is below the request, else one that hits at
exactly the request (the cap binds; a small penalty on the command's steps picks the
smoothest of those swings). The optimum is then written as a plan file
(:func:`rigs.limits.plan_out.optimum_plan`: its command profile as the feedforward, the
optimum's own swing as the reference, the model's run of the commands restarted from
every node: open loop the finish held near upright drifts), which the tracking FMU swings by
feedforward + PD (``golfrig swing --plan-style optimal``, :mod:`rigs.cli.optimal_style`).

Robust (issue 21, the heavy club): a plan for a robot the model gets wrong. With
``others`` (:func:`robust_robots`: each end of the uncertainty set's mass, geometry and
friction ranges) the trajectory must stay feasible for each of those robots too: at every
node the torques each needs for the model's accelerations keep the tightened limits. A
stiff PD (:data:`BANDWIDTH`) then makes the real robot run the model's kinematics, and the
impact speed is kinematics. The energy law cannot do this on the heavy club: even planned
on the true robot its frontier there is below 27 m/s (docs/model.md).

The oracle does not impose the requirement tau1_smoothness; when the tightened robot's
fastest swing is rougher than its headroom allows (the heavy club's: 1446 N.m of
variation from the top of the backswing to the finish, against 1200), it is solved again
with the shoulder command's total variation bounded from the top on.

A solve that does not converge is reported as such (:attr:`OptimalPlan.converged`);
there is no fallback to another planner. Costs one to ten oracle solves (the fastest, up
to :data:`ROBUST_ROUNDS` re-solves for the robust set, the smoothness bound, the cap and
its retry; default grid: 1-2.5 min each on this machine, more under load and with the
robust set; 2-20 min in all, docs/limits.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from fmu_src.model.kinematics import pseudo_link
from rigs.limits.plan_out import optimum_plan
from rigs.limits.plant import TwoLink
from rigs.limits.problem import Grid, SwingProblem, start_set
from rigs.limits.report import smoothness
from rigs.robots.uncertainty import robot_at
from rigs.verify.requirements import DEFAULT_SPEC

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Headroom:
    """What the optimal plan leaves free of each limit (defaults: docs/limits.md).

    ``torque``, ``slew``, ``stop``: shares [1] of the torque limits, the slew limits and the
    stop limit ``SwingSpec.stop_limit``; ``shoulder`` [rad]: margin inside each end of the
    shoulder range; ``settle`` [s]: the plan settles this long before the finish deadline;
    ``smooth``: share of the shoulder torque's total variation allowed from the top of the
    backswing (``SwingSpec.smooth_tv_max``), imposed when the fastest swing exceeds the rest.
    """

    torque: float = 0.02
    slew: float = 0.10
    stop: float = 0.10
    shoulder: float = 1.0 * DEG
    settle: float = 0.1
    smooth: float = 0.10

    def __post_init__(self):
        for name in ("torque", "slew", "stop", "smooth"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"headroom {name} = {v!r}: a share in [0, 1)")
        if not 0.0 <= self.shoulder < 0.5 or not 0.0 <= self.settle < 1.0:
            raise ValueError(f"headroom shoulder = {self.shoulder!r} rad, settle = "
                             f"{self.settle!r} s: in [0, 0.5) rad and [0, 1) s")

    def as_dict(self) -> dict:
        return {"torque": self.torque, "slew": self.slew, "stop": self.stop,
                "shoulder_deg": self.shoulder / DEG, "settle_s": self.settle,
                "smooth": self.smooth}


#: no headroom: the oracle's own limits (the optimum rides them)
NO_HEADROOM = Headroom(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def tightened(p, headroom: Headroom, spec=DEFAULT_SPEC) -> tuple:
    """``(model, spec)``: the :class:`rigs.limits.plant.TwoLink` of robot ``p`` with its
    limits tightened by ``headroom``, and ``spec`` with the finish deadline moved earlier
    by ``headroom.settle`` (the dynamics are ``p``'s own)."""
    r = headroom
    pt = p._replace(tau1_max=p.tau1_max * (1 - r.torque), tau2_max=p.tau2_max * (1 - r.torque),
                    tau1_rate_max=p.tau1_rate_max * (1 - r.slew),
                    tau2_rate_max=p.tau2_rate_max * (1 - r.slew),
                    theta1_min=p.theta1_min + r.shoulder, theta1_max=p.theta1_max - r.shoulder)
    model = TwoLink(pt, stop_peak_max=spec.stop_limit(p) * (1 - r.stop), start=start_set())
    return model, replace(spec, settle_margin=spec.settle_margin + r.settle)


@dataclass
class OptimalPlan:
    """The answer of :func:`optimal_plan`: ``fastest`` the tightened robot's fastest swing
    (an :class:`rigs.limits.problem.Optimum`: its ``v_max`` is the style's reach),
    ``optimum`` the swing planned (``fastest`` itself when the request is at or above the
    reach, else the capped solve), ``plan`` its :class:`fmu_src.model.tracking.Plan` (None
    unless converged); ``v_plan`` [m/s] the plan's impact speed."""

    fastest: object
    optimum: object
    plan: object
    v_requested: float
    headroom: Headroom
    grid: Grid
    failed: list = field(default_factory=list)  # solves before ``fastest``/``optimum``
    tv1: tuple | None = None  # (first node, N.m): the total-variation bound, if imposed
    robust: tuple = ()   # labels of the robots the trajectory is kept feasible for
    dropped: tuple = ()  # labels dropped: their torques bound a swing below the request

    @property
    def converged(self) -> bool:
        return bool(self.optimum.converged)

    @property
    def v_plan(self) -> float:
        return float(self.optimum.v_max)

    @property
    def v_reach(self) -> float:
        """[m/s] the tightened robot's fastest swing (NaN unless that solve converged)."""
        return float(self.fastest.v_max)

    def summary(self) -> dict:
        """Plain data for metrics.json and the benchmarks."""
        o, f = self.optimum, self.fastest
        solves = [*self.failed, f] + ([] if o is f else [o])

        def num(v):
            return float(v) if v is not None and math.isfinite(v) else None

        return {"style": "optimal (direct optimal control, not the paper's energy law)",
                "converged": self.converged, "status": o.status,
                "iterations": sum(s.iterations for s in solves),
                "seconds": round(sum(s.seconds for s in solves), 3),
                "solves": [{"objective": "capped" if s.details.get("capped") else
                            "fastest", "status": s.status, "v_x": num(s.v_max),
                            "iterations": s.iterations, "seconds": round(s.seconds, 3)}
                           for s in solves],
                "tv_bound": None if self.tv1 is None else {"from_node": self.tv1[0],
                                                           "N.m": self.tv1[1]},
                "robust_against": list(self.robust), "not_robust_against": list(self.dropped),
                "v_requested": self.v_requested, "v_reach": num(f.v_max),
                "v_plan": num(o.v_max) if self.converged else None,
                "t_impact": float(o.t_impact),
                "t_settled": None if o.t_settled is None else float(o.t_settled),
                "binding": list(o.binding), "headroom": self.headroom.as_dict(),
                "grid": {"n_pre": self.grid.n_pre, "n_post": self.grid.n_post,
                         "substeps": self.grid.substeps}}


#: weight of the command-step penalty of the capped solve (per scaled step squared)
SMOOTH_WEIGHT = 1e-3


def optimal_plan(p, *, v_x: float, theta_f: float, headroom: Headroom = Headroom(),
                 grid: Grid | None = None, spec=DEFAULT_SPEC, h: float = 1e-3,
                 others=(), log=None) -> OptimalPlan:
    """The optimal plan of robot ``p`` (the controller's model) for the request ``v_x``
    [m/s] finishing at ``theta_f`` [rad], at the macro step ``h`` [s]; ``others``:
    ``(label, PlantParams)`` of the robots the real one may be (:func:`robust_robots`),
    for which the model's trajectory must stay feasible: at every node the torques each
    needs for the model's accelerations keep the tightened torque and slew limits
    (:class:`rigs.limits.problem.SwingProblem`'s ``others``). Followed by a stiff PD
    (:data:`BANDWIDTH`), the real robot then runs the model's kinematics, and the head
    speed is kinematics.

    The solves: the tightened robot's fastest swing from the oracle's first guess; if
    that is below the request with ``others``, the costliest of the robots whose torques
    bind it (:func:`binding_robots`, :func:`costliest`: by their constraints'
    multipliers) are moved halfway to the model (:func:`_shrunk`) if they were not
    already, else (all of them moved already) dropped, and it is solved again,
    warm-started, for at most :data:`ROBUST_ROUNDS` re-solves, until the
    reach meets the request or no robot binds (``OptimalPlan.robust`` names the robots
    kept, with their values, ``OptimalPlan.dropped`` those dropped: the plan is not
    robust against them);
    if it is rougher than the smoothness headroom (:func:`_smooth_enough`), again with the
    total variation of tau1 bounded from :data:`TOP_MARGIN` nodes before its top,
    warm-started; then, when that is faster than the request, the swing capped at it
    warm-started from the fastest (from the first guess the capped problem ended
    "Infeasible_Problem_Detected" on the light club at 56 m/s; warm-started it converged,
    docs/limits.md), and if that does not converge (a request far below the reach),
    capped from the first guess.

    ``log``: called with one line after each solve (what it reached, in how long, and what
    the next round does with which robots), the progress of a run that can take 20 min."""
    grid = grid or Grid()
    say = log or (lambda _msg: None)
    if grid.n_post == 0:
        raise ValueError("the optimal plan needs the finish (n_post > 0)")
    model, spec_t = tightened(p, headroom, spec)
    kept, dropped, tried = list(others), [], []
    halved = set()  # labels of the robots moved halfway to the model already

    def problem_of(robots):
        return SwingProblem(model, theta_f=theta_f, grid=grid, spec=spec_t,
                            others=[r for _, r in robots])

    problem = problem_of(kept)
    fastest = opt = problem.solve()
    say(f"optimal plan: fastest swing {_reached(fastest)}"
        + (f" with {len(kept)} robots of the uncertainty set" if kept else ""))
    for rnd in range(ROBUST_ROUNDS):
        if not kept or not fastest.converged or fastest.v_max >= v_x:
            break
        act = costliest(binding_robots(problem, fastest, kept), kept, fastest)
        if not act:
            break
        tried.append(fastest)
        halve = act - halved  # halve what was not halved; drop only when all of it was
        if not halve:
            dropped += sorted(act)
        say(f"optimal plan: below {v_x:g} m/s; round {rnd + 1} of at most {ROBUST_ROUNDS}: "
            f"{'halving' if halve else 'dropping'} {', '.join(sorted(halve or act))} "
            f"(the costliest by their multipliers)")
        shrunk = {label: _shrunk(p, robot) for label, robot in kept if label in halve}
        halved |= {label for label, _ in shrunk.values()}
        kept = [shrunk.get(r[0], r) for r in kept if halve or r[0] not in act]
        problem = problem_of(kept)
        fastest = opt = problem.solve(fastest.as_guess())
        say(f"optimal plan: fastest swing {_reached(fastest)} with {len(kept)} robots")
    tv1 = None
    if fastest.converged and not _smooth_enough(fastest, p, spec, headroom):
        tried.append(fastest)  # too rough from the top on: bound its total variation
        tv1 = (max(top_node(fastest, p) - TOP_MARGIN, 0),
               (1.0 - headroom.smooth) * spec.smooth_tv_max)
        fastest = opt = problem.solve(fastest.as_guess(), tv1=tv1)
        say(f"optimal plan: smoothness bounded from the top: {_reached(fastest)}")
    if fastest.converged and fastest.v_max > v_x:
        say(f"optimal plan: capping at {v_x:g} m/s (the smoothest swing that reaches it)")
        opt = problem.solve(fastest.as_guess(), v_cap=v_x, smooth=SMOOTH_WEIGHT, tv1=tv1)
        if not opt.converged:  # far below the reach the warm start can fail: the first guess
            tried.append(opt)
            opt = problem.solve(v_cap=v_x, smooth=SMOOTH_WEIGHT, tv1=tv1)
    plan = optimum_plan(opt, p, h=h, restart=True) if opt.converged else None
    return OptimalPlan(fastest, opt, plan, float(v_x), headroom, grid, tried, tv1,
                       tuple(label for label, _ in kept), tuple(dropped))


def _reached(opt) -> str:
    """A solve in words: its v_x and time, or IPOPT's status."""
    what = f"{opt.v_max:.3f} m/s" if opt.converged else f"not converged ({opt.status})"
    return f"{what} ({opt.seconds:.0f} s)"


#: at most this many re-solves for the robust set: each halves the deviation (from the
#: model's value) of those of the costliest binding robots (:func:`costliest`) not halved
#: yet or, when all of them were, drops them; the rounds stop when the reach meets the
#: request, when no robot costs it (:data:`PRICE_FLOOR`) or after this many, the request
#: then unmet with the robots kept (family robot 1, docs/limits.md)
ROBUST_ROUNDS = 6
#: a binding robot is acted on in a round when its constraints' price is at least this
#: share of the costliest one's (``Optimum.details["robust_price"]``)
PRICE_SHARE = 0.25
#: [m/s] a robot whose price is below this costs the reach nothing that the solve can
#: tell from IPOPT's tolerance (robots that do not bind measured <= 2e-4, binding ones
#: 0.45-12.5, docs/limits.md): when even the costliest is below it, the model's own limits
#: bind the swing and no shrinking helps
PRICE_FLOOR = 1e-2
#: share of a torque limit at which a robot's needed torque counts as binding
BIND_SHARE = 1.0 - 1e-3
#: the style's PD bandwidth [rad/s] (critically damped, :func:`fmu_src.model.tracking.pd_gains`
#: on the model): tight enough that a robot of the robust set runs the model's kinematics
#: (docs/limits.md: heavy club at 27 m/s, m2 x1.3 -0.95 % at 60 rad/s, +0.24 % at 150); the
#: sampled loop at the finish stays stable with 1 ms steps and a 4 ms motor lag (spectral
#: radius 0.946 on the heavy club, 0.944 on the light, rigs.verify.tracking_stability)
BANDWIDTH = 150.0
#: plant parameters the robust set takes from an uncertainty set: the robot's inertia,
#: geometry and friction. The motor lag and the command delay are the drive's: a trajectory
#: needs no other torques for them, the PD's bandwidth margin takes them
ROBUST_PARAMS = frozenset(("m1", "lc1", "I1", "m2", "lc2", "I2", "d1", "d2", "tau_c1",
                           "tau_c2", "tau_s1", "tau_s2"))


def robust_robots(model, uncertainty) -> tuple:
    """``(label, PlantParams)`` of each end of each :data:`ROBUST_PARAMS` range of the
    uncertainty set (a tuple of :class:`rigs.robots.uncertainty.Uncertain`), the others at
    the model's values: the axis corners (the joint corners, e.g. the heavy club's
    all-high club, are beyond reach: docs/limits.md). Ends equal to the model's are left
    out."""
    return tuple(_robot(model, u.name, end) for u in uncertainty if u.name in ROBUST_PARAMS
                 for end in u.bounds(model) if end != getattr(model, u.name))


def _robot(model, name: str, value: float) -> tuple:
    """``(label, PlantParams)``: ``model`` with ``name`` at ``value``."""
    return f"{name}={value:.6g}", robot_at(model, {name: value})


def _shrunk(model, robot) -> tuple:
    """``(label, PlantParams)``: ``robot`` (one parameter off ``model``'s) with that
    deviation halved."""
    name = next(k for k in model._fields if getattr(robot, k) != getattr(model, k))
    p = getattr(model, name)
    return _robot(model, name, p + 0.5 * (getattr(robot, name) - p))


def binding_robots(problem, opt, robots) -> list:
    """Labels of ``robots`` whose needed torque reaches :data:`BIND_SHARE` of a limit at
    some node of ``opt`` (a solve of ``problem`` with those robots as ``others``)."""
    need = np.asarray(problem.required().map(len(opt.time))(opt.x.T, opt.u.T))
    umax = np.asarray(problem.model.u_max, float)
    out = []
    for j, (label, _) in enumerate(robots):
        share = np.abs(need[2 * j:2 * j + 2, :]) / umax[:, None]
        if share.max() >= BIND_SHARE:
            out.append(label)
    return out


def costliest(bind, robots, opt) -> set:
    """The labels of ``bind`` (binding robots of ``robots``, :func:`binding_robots`) whose
    constraints cost the reach of ``opt`` at least :data:`PRICE_SHARE` of what the
    costliest one's do and at least :data:`PRICE_FLOOR` (none: the model's own limits bind
    it); the price is the multipliers', :meth:`SwingProblem._robust_prices`. Only robots
    whose needed torque touches a limit are candidates; one that costs the reach through
    its slew rows alone is not acted on (not seen in the measured robots).
    Acting on every binding robot at once gave up more than needed: in a bang-bang
    optimum most robots' needed torques touch a limit somewhere (family robot 5, heavy
    base: 10 of 10 bound and all were dropped at 27 m/s, docs/limits.md), while a few carry
    the price."""
    if not bind:
        return set()
    price = dict(zip((label for label, _ in robots), opt.details["robust_price"]))
    least = max(PRICE_SHARE * max(price[b] for b in bind), PRICE_FLOOR)
    return {b for b in bind if price[b] >= least}


#: nodes before the fastest swing's top from which its total variation is bounded (the
#: top may move a little in the re-solve)
TOP_MARGIN = 3


def top_node(opt, p) -> int:
    """The node of the top of the backswing (the lowest pseudo-link angle before the
    impact), as the requirement tau1_smoothness finds it."""
    th = [pseudo_link(*x[:4], p)[0] for x in opt.x[:opt.k_impact + 1]]
    return int(np.argmin(th))


def _smooth_enough(opt, p, spec, headroom) -> bool:
    """Whether ``opt``'s shoulder command keeps the headroom of tau1_smoothness
    (:func:`rigs.limits.report.smoothness`: from the top to the settled finish)."""
    s = smoothness(opt, p, spec)
    return (s["full_reversals"] <= spec.smooth_full_max
            and s["total_variation"] <= (1.0 - headroom.smooth) * spec.smooth_tv_max)
