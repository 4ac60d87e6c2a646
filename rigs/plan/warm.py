"""Warm-started planning (issue 26 item 1): a robot's plan from a nearby robot's solved one.

:func:`warm_plan` takes the solved :class:`rigs.plan.plan.Plan` of another robot (an
*anchor*: same speed, style, coupling, uncertainty set and given knobs; chosen by the
caller, e.g. :mod:`rigs.campaign.warm`), keeps its structure and knobs and re-solves only
``E_margin`` for this scenario's speed on its model (:func:`solve_margin`: a secant from the
anchor's margin, each run on the batch core to impact, :func:`rigs.cosim.batch.run_batch`
with ``stop_at_impact``). Then ONE check with every requirement the full planner
(:func:`rigs.plan.scenarios.plan`) holds its plan to: the swing on the model to the
planner's ``t_end`` judged by :func:`rigs.plan.planner.judge` under the run's timing
(:func:`rigs.plan.timing.timed`), and, when the scenario has an uncertainty set, every
corner robot of it (:func:`rigs.plan.robust.corner_robots`, the oracle's proofs left out
as :func:`rigs.plan.robust.judge_corners` leaves them) in the same batch call, their
margins :func:`rigs.plan.robust.corner_margins`: the warm plan's robustness is judged as
completely as a full plan's.

The warm plan is kept only when it is as good as a plan can be: every requirement on the
model met and, with an uncertainty set, robust on every corner. Otherwise
:class:`WarmOutcome` says why (``plan`` None) and the caller plans in full: a warm start
never gives a worse verdict silently. Scenarios it does not cover (:func:`not_warmable`:
the stop style, a loop delayed two periods or more, a plant sensing the batch core does
not run) are planned in full too.

The batch core's runs are the FMU path's semantics; where the sampled reference the full
planner searches on models the same robot (no motor lag, no encoder counts: the family's
robots), the two agree to round-off (docs/throughput.md), so a warm plan's check and a
full plan's check judge the same swing.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from fmu_src.model.params import BY_NAME
from rigs.cosim.batch import BatchSwing, run_batch
from rigs.plan.drive_corners import periods_of, run_drive_corner
from rigs.plan.plan import Plan
from rigs.plan.planner import judge
from rigs.plan.robust import (
    Robustness,
    corner_margins,
    feasible_corners,
    robustness_of,
    search_corners,
)
from rigs.plan.scenarios import apply_plan, plan, swing_spec
from rigs.plan.timing import timed
from rigs.verify.metrics import energy_tracking, impact_vx
from rigs.verify.requirements import failures

#: |v_x at impact / v_x - 1| the E_margin solve stops at: the full planner's
#: (:func:`rigs.plan.planner.plan_energy_margin`'s ``rel_tol``).
REL_TOL = 2e-3

#: Impact runs the E_margin solve may use before the warm start gives up.
MAX_SOLVE = 8

#: The first secant step of E_margin [1] from the anchor's (signed toward the speed).
FIRST_STEP = 0.05


@dataclass(frozen=True)
class WarmOutcome:
    """A warm start's result: ``plan`` (None: not kept, ``why`` says why) and ``runs``
    (batch-core swings: the solve's impact runs and the check's)."""

    plan: Plan | None
    why: str
    runs: int = 0


def not_warmable(sc) -> str | None:
    """Why scenario ``sc`` cannot be warm-started (None: it can): planned mode, the free
    style, a loop delayed at most one period, a plant sensing the batch core runs."""
    if sc.mode != "planned" or sc.plan is not None:
        return "not planned by the planner (literal mode, or E_margin given)"
    if sc.style != "free":
        return f"plan style {sc.style!r}"
    if getattr(sc.timing, "periods", 0) > 1:
        return "a loop delayed two periods or more"
    p = sc.model
    if p.command_delay > 0.0 or p.sensor_delay > 0.0 or p.velocity_estimate >= 0.5:
        return "the model's sensing (command_delay, sensor_delay, velocity_estimate)"
    return None


def _coupling(periods: int) -> str:
    return "jacobi" if periods == 1 else "gauss-seidel"


def _impact_speed(c, model, setup, h, t_end, coupling) -> float:
    """v_x at impact [m/s] of ``c`` on ``model`` (one batch-core run, to the impact)."""
    return run_batch([BatchSwing(model, c, model, setup, t_end, h)], coupling=coupling,
                     stop_at_impact=True, keep_tables=False,
                     summarise=lambda d, s: impact_vx(d))[0].summary


def solve_margin(c, model, setup, *, h, t_end, coupling, rel_tol=REL_TOL,
                 max_runs=MAX_SOLVE) -> tuple[float, float, int, bool]:
    """``(E_margin, v_x at impact, runs, solved)``: ``c``'s ``E_margin`` moved so the
    impact speed on ``model`` is ``c.v_x`` within ``rel_tol``, by secant steps from
    ``c.E_margin`` (the anchor's), within the parameter's bounds, at most ``max_runs``
    impact runs on the batch core (``coupling``: the run's)."""
    bounds = BY_NAME["E_margin"]
    target = c.v_x
    hist = []

    def f(m):
        v = _impact_speed(c._replace(E_margin=m), model, setup, h, t_end, coupling)
        hist.append((m, v))
        return v

    m0 = c.E_margin
    v0 = f(m0)
    m1 = None
    if math.isfinite(v0):
        m1 = m0 + (FIRST_STEP if v0 < target else -FIRST_STEP)
    while m1 is not None and len(hist) < max_runs and math.isfinite(v0) \
            and abs(v0 / target - 1.0) >= rel_tol:
        m1 = min(max(m1, bounds.min), bounds.max)
        v1 = f(m1)
        if not math.isfinite(v1) or v1 == v0:
            break
        m0, v0, m1 = m1, v1, m1 + (target - v1) * (m1 - m0) / (v1 - v0)
    finite = [(m, v) for m, v in hist if math.isfinite(v)]
    if not finite:
        return c.E_margin, math.nan, len(hist), False
    m, v = min(finite, key=lambda mv: abs(mv[1] - target))
    return m, v, len(hist), abs(v / target - 1.0) < rel_tol


def warm_knobs(anchor: Plan, pc, given=()):
    """``pc`` with the anchor's planned knobs (those the user did not give), planned mode."""
    over = {k: v for k, v in anchor.overrides().items() if k not in set(given)}
    return pc._replace(mode=1.0, **over), tuple(k for k in anchor.planned if k not in given)


def _corners(sc, spec):
    """The scenario's corner robots as the robust planner judges them
    (:func:`rigs.plan.robust.search_corners`), the proven-infeasible ones apart."""
    corners, proven = search_corners(sc.model, sc.uncertainty, sc.pc.theta_f, spec,
                                     sc.proven)
    return feasible_corners(corners, proven, sc.pc.v_x)


def _model_run(c, sc, setup, spec, t_end, periods):
    """The check's first part: the swing on the model (batch core) and its verdicts."""
    data = run_batch([BatchSwing(sc.model, c, sc.model, setup, t_end, sc.h)],
                     coupling=_coupling(periods))[0].data
    return judge(data, c, sc.model, spec), data


def _robustness(c, sc, setup, spec, t_end, periods) -> Robustness:
    """The check's second part: every corner robot of the set (the proven ones aside),
    each coupling's corners in one batch call (one delayed two periods or more on
    :func:`rigs.plan.drive_corners.run_drive_corner`), judged completely: no early stop."""
    corners, skipped = _corners(sc, spec)
    groups = {}  # coupling -> [(corner index, BatchSwing)]
    rows = {}
    for i, k in enumerate(corners):
        n = periods + periods_of(k.delay, sc.h)
        if n <= 1:
            groups.setdefault(_coupling(n), []).append(
                (i, BatchSwing(k.robot, c, sc.model, setup, t_end, sc.h)))
        else:
            d = run_drive_corner(c, sc.model, setup, k.robot, k.delay, sc.h, t_end)
            rows[i] = corner_margins(d, c, k.robot, spec)
    for coupling, items in groups.items():
        res = run_batch([s for _, s in items], coupling=coupling, keep_tables=False,
                        summarise=lambda d, s: corner_margins(d, c, s.plant, spec))
        rows.update({i: r.summary for (i, _), r in zip(items, res)})
    margins = {k.name: rows[i][0] for i, k in enumerate(corners)}
    vx = {k.name: rows[i][1] for i, k in enumerate(corners)}
    return robustness_of(margins, vx, len(margins), infeasible=skipped)


def warm_plan(sc, anchor: Plan) -> WarmOutcome:
    """The warm start of scenario ``sc`` (unplanned) from ``anchor`` (module docstring);
    ``sc`` is not changed (:func:`rigs.plan.scenarios.apply_plan` bakes a kept plan in)."""
    t0 = time.perf_counter()
    why = not_warmable(sc)
    if why:
        return WarmOutcome(None, why)
    setup, spec = timed(sc.setup, swing_spec(sc), sc.timing, sc.model)
    periods = int(getattr(setup, "delay", 0))
    t_end = spec.settle_by + 0.5  # the full planner's run length
    c, planned = warm_knobs(anchor, sc.pc, sc.given)
    m, vx, runs, ok = solve_margin(c, sc.model, setup, h=sc.h, t_end=t_end,
                                   coupling=_coupling(periods))
    if not ok:
        return WarmOutcome(None, f"E_margin not solved in {runs} runs (v_x at impact "
                           f"{vx:.4g} m/s)", runs)
    c = c._replace(E_margin=m)
    verdicts, data = _model_run(c, sc, setup, spec, t_end, periods)
    runs += 1
    bad = failures(verdicts)
    rob = None
    if not bad and sc.uncertainty:  # a plan failing on the model is not kept: no corners
        rob = _robustness(c, sc, setup, spec, t_end, periods)
        runs += rob.runs
    why = (f"fails {', '.join(bad)} on the model" if bad else
           f"not robust ({len(rob.failures)} corner margin(s) below 0, worst "
           f"{rob.worst_at})" if rob is not None and not rob.robust else "")
    if why:
        return WarmOutcome(None, why, runs)
    keys = tuple(dict.fromkeys((*planned, "E_margin")))
    robust = {} if rob is None else dict(robust=rob.robust, corner_failures=rob.failures,
                                         robust_margin=rob.worst)
    p = Plan.of(c, planned=keys, vx_planned=vx, runs=runs, converged=True, failed=(),
                fig10=energy_tracking(data), seconds=time.perf_counter() - t0, **robust)
    return WarmOutcome(p, "", runs)


def plan_warm(sc, anchors, log=None) -> tuple[str, int]:
    """Plan ``sc`` from the solved ``anchors`` (Plans, nearest first): the first warm start
    kept (:func:`warm_plan`) is baked in, else the full planner
    (:func:`rigs.plan.scenarios.plan`) plans it. Returns ``("warm" | "full", runs)``: how
    it was planned and the swings that cost (the warm starts tried included)."""
    runs = 0
    for a in anchors:
        w = warm_plan(sc, a)
        runs += w.runs
        if w.plan is not None:
            apply_plan(sc, w.plan)
            return "warm", runs
        if log is not None:
            log(f"warm start not kept: {w.why}")
    plan(sc, log=log or (lambda *_a, **_k: None))
    return "full", runs + (sc.plan.runs if sc.plan is not None else 0)
