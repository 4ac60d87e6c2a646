"""Verdicts that know the limit (issue 22 item 3): is a failed swing impossible, or short?

When a planned swing fails a requirement, the oracle (:mod:`rigs.limits.problem`) answers
the question the planner cannot: :func:`oracle_verdict` solves for the robot's v_max under
the same requirements the swing was judged by (:mod:`rigs.verify.requirements`: the
shoulder range, the torque and slew limits, the stop limit ``SwingSpec.stop_limit``, the
finish settled by ``settle_by - settle_margin``) and says

* ``infeasible: v_max = 24.1 m/s within the shoulder range`` -- a converged optimum below
  the request (within the speed requirement's 0.5 %): no swing of this robot does it;
* ``feasible up to 29.3 m/s: planner shortfall`` -- the robot can, the planner did not;
* ``not decided: IPOPT did not converge (...)`` -- ``feasible`` is None.

What the oracle does not impose is named in the answer: the planner's ``tau1_smoothness``
(docs/limits.md): a swing that failed only that is "feasible" for the oracle, and the text
says the verdict does not cover it. The optimum does not depend on the requested v_x, so
:class:`OracleCache` solves each (robot, theta_f) once and answers every request of it (a
campaign's cases); the cache lives in the caller's object, not in this module.
"""

from __future__ import annotations

import math

from rigs.verify.requirements import DEFAULT_SPEC

#: the requirement (words of the verdict text) each binding constraint belongs to
WORDS = {"theta1_min": "shoulder range", "theta1_max": "shoulder range",
         "tau1_max": "torque limits", "tau2_max": "torque limits",
         "tau1_rate": "slew limits", "tau2_rate": "slew limits",
         "stop_peak": "stop limit", "settle_by": "finish deadline",
         "t_impact_max": "latest impact time of the grid"}
#: requirements of rigs.verify.requirements the oracle does not impose
UNENFORCED = ("tau1_smoothness",)


def _grid(grid):
    from rigs.limits.problem import Grid

    return grid if grid is not None else Grid()


def solve_summary(pm, *, theta_f: float, spec=DEFAULT_SPEC, grid=None) -> dict:
    """The oracle's optimum for robot ``pm`` finishing at ``theta_f`` [rad], as plain data
    (:func:`summarize`); ``{"error": ...}`` without CasADi."""
    return solve_optimum(pm, theta_f=theta_f, spec=spec, grid=grid)[0]


def solve_optimum(pm, *, theta_f: float, spec=DEFAULT_SPEC, grid=None) -> tuple:
    """``(summary, optimum)``: :func:`summarize` and the
    :class:`rigs.limits.problem.Optimum` itself (None without CasADi)."""
    try:
        import casadi  # noqa: F401  (the `limits` extra)
    except ImportError:
        return {"v_max": None, "converged": False, "status": "casadi not installed",
                "error": "needs CasADi: pip install 'golfrig[limits]'"}, None
    from rigs.limits.problem import SwingProblem, two_link

    g = _grid(grid)
    problem = SwingProblem(two_link(pm, spec), theta_f=theta_f, grid=g, spec=spec)
    opt = problem.solve()
    return summarize(opt, pm, spec, g), opt


def summarize(opt, pm, spec, grid) -> dict:
    """``opt`` as plain data: ``v_max`` (m/s, None unless converged), ``converged``,
    ``status``, ``iterations``, ``seconds``, ``binding`` (names), ``t_impact``,
    ``t_settled``, ``smoothness_passed`` (the unenforced tau1 smoothness of the optimum)
    and ``grid``."""
    from rigs.limits.report import smoothness

    g = grid
    ok = opt.converged and math.isfinite(opt.v_max)
    return {"v_max": float(opt.v_max) if ok else None, "converged": bool(opt.converged),
            "status": opt.status, "iterations": opt.iterations,
            "seconds": round(opt.seconds, 3), "binding": list(opt.binding),
            "t_impact": float(opt.t_impact),
            "t_settled": None if opt.t_settled is None else float(opt.t_settled),
            "smoothness_passed": smoothness(opt, pm, spec)["passed"] if ok else None,
            "grid": {"n_pre": g.n_pre, "n_post": g.n_post, "substeps": g.substeps}}


def _within(binding) -> str:
    words = []
    for name in binding:
        w = WORDS.get(name, name)
        if w not in words:
            words.append(w)
    return ", ".join(words) or "the robot's limits"


def judge(summary: dict, v_x: float, failed=(), spec=DEFAULT_SPEC) -> dict:
    """The verdict object (metrics.json's ``oracle``) of a swing asked for ``v_x`` [m/s]
    that failed the requirements ``failed``, from :func:`solve_summary`'s ``summary``:
    ``feasible`` (True/False/None), ``v_max``, ``v_requested``, ``binding``, ``text``, the
    solver's ``status``/``iterations``/``seconds`` and ``unenforced`` (the failed
    requirements the oracle does not impose)."""
    v = summary.get("v_max")
    if summary.get("error"):
        feasible, text = None, f"not computed: {summary['error']}"
    elif not summary.get("converged") or v is None:
        feasible = None
        text = f"not decided: IPOPT did not converge ({summary.get('status')})"
    elif v >= v_x * (1.0 - spec.speed_rel):
        feasible, text = True, f"feasible up to {v:.1f} m/s: planner shortfall"
    else:
        feasible = False
        text = f"infeasible: v_max = {v:.1f} m/s within the {_within(summary['binding'])}"
    unenforced = [n for n in failed if n in UNENFORCED]
    if feasible and unenforced:
        text += (f" (the oracle does not impose {', '.join(unenforced)}: not covered by "
                 f"this verdict)")
    return {"feasible": feasible, "v_max": v, "v_requested": float(v_x),
            "binding": list(summary.get("binding", [])), "text": text,
            "status": summary.get("status"), "iterations": summary.get("iterations"),
            "seconds": summary.get("seconds"), "failed": list(failed),
            "unenforced": unenforced, "grid": summary.get("grid")}


class OracleCache:
    """Oracle answers per (robot, theta_f): each solved once (v_max does not depend on the
    requested speed), then judged per request. One per campaign run or command."""

    def __init__(self, spec=DEFAULT_SPEC, grid=None):
        self.spec, self.grid, self.solved = spec, grid, {}

    def solve(self, pm, theta_f: float, spec=None) -> tuple:
        """``(summary, optimum)`` of :func:`solve_optimum`, solved on the first request of
        ``pm``, ``theta_f`` and ``spec`` (default the cache's)."""
        spec = self.spec if spec is None else spec
        key = (tuple(float(v) for v in pm), float(theta_f), repr(spec))
        if key not in self.solved:
            self.solved[key] = solve_optimum(pm, theta_f=theta_f, spec=spec, grid=self.grid)
        return self.solved[key]

    def verdict(self, pm, v_x: float, theta_f: float, failed=(), spec=None) -> dict:
        """:func:`judge` of ``pm``'s optimum (:meth:`solve`) for the request ``v_x``."""
        spec = self.spec if spec is None else spec
        return judge(self.solve(pm, theta_f, spec)[0], v_x, failed, spec)


def oracle_verdict(pm, *, v_x: float, theta_f: float, failed=(), spec=DEFAULT_SPEC,
                   grid=None) -> dict:
    """:func:`judge` of a fresh :func:`solve_summary`: the verdict of one swing."""
    return judge(solve_summary(pm, theta_f=theta_f, spec=spec, grid=grid), v_x, failed, spec)
