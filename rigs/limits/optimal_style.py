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

The oracle does not impose the requirement tau1_smoothness; when the tightened robot's
fastest swing is rougher than its headroom allows (the heavy club's: 1446 N.m of
variation from the top of the backswing to the finish, against 1200), it is solved again
with the shoulder command's total variation bounded from the top on.

A solve that does not converge is reported as such (:attr:`OptimalPlan.converged`);
there is no fallback to another planner. Costs two or three oracle solves (default grid:
1-2.5 min each on this machine, more under load; docs/limits.md).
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
                 grid: Grid | None = None, spec=DEFAULT_SPEC, h: float = 1e-3) -> OptimalPlan:
    """The optimal plan of robot ``p`` (the controller's model) for the request ``v_x``
    [m/s] finishing at ``theta_f`` [rad], at the macro step ``h`` [s]. The solves: the
    tightened robot's fastest swing from the oracle's first guess; if it is rougher than
    the smoothness headroom (:func:`_smooth_enough`), again with the total variation of
    tau1 bounded from :data:`TOP_MARGIN` nodes before its top, warm-started; then, when
    that is faster than the request, the swing capped at it warm-started from the fastest
    (from the first guess the capped problem ended "Infeasible_Problem_Detected" on the
    light club at 56 m/s; warm-started it converged, docs/limits.md), and if that does not
    converge (a request far below the reach), capped from the first guess."""
    grid = grid or Grid()
    if grid.n_post == 0:
        raise ValueError("the optimal plan needs the finish (n_post > 0)")
    model, spec_t = tightened(p, headroom, spec)
    problem = SwingProblem(model, theta_f=theta_f, grid=grid, spec=spec_t)
    fastest = opt = problem.solve()
    tried, tv1 = [], None
    if fastest.converged and not _smooth_enough(fastest, p, spec, headroom):
        tried.append(fastest)  # too rough from the top on: bound its total variation
        tv1 = (max(top_node(fastest, p) - TOP_MARGIN, 0),
               (1.0 - headroom.smooth) * spec.smooth_tv_max)
        fastest = opt = problem.solve(fastest.as_guess(), tv1=tv1)
    if fastest.converged and fastest.v_max > v_x:
        opt = problem.solve(fastest.as_guess(), v_cap=v_x, smooth=SMOOTH_WEIGHT, tv1=tv1)
        if not opt.converged:  # far below the reach the warm start can fail: the first guess
            tried.append(opt)
            opt = problem.solve(v_cap=v_x, smooth=SMOOTH_WEIGHT, tv1=tv1)
    plan = optimum_plan(opt, p, h=h, restart=True) if opt.converged else None
    return OptimalPlan(fastest, opt, plan, float(v_x), headroom, grid, tried, tv1)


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
