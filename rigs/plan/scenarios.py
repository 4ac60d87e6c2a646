"""Scenarios: the paper's swing in its two modes, and the function that runs one.

``literal``: the paper's law, gains and readings exactly (model R1–R12), ``mode=0``.
``planned`` (default): ``mode=1`` with golfrig's fixes — the wrist posture terms and the
finish damping (parameter defaults in :mod:`fmu_src.model.params`), the torque allocation within
the slew limits, and the plan found offline by :func:`rigs.plan.planner.plan_swing` for the
requested v_x and the model, robust against an uncertainty set
(:func:`rigs.plan.knob_search.plan_robust`; the ladders of
:func:`rigs.plan.planner.plan_swing` with ``--uncertainty none``). Every run is
judged by the requirements of :mod:`rigs.verify.requirements` (``SwingReport.verdicts``).

Two plant parameter sets: ``Scenario.pm`` is the plant FMU's (the robot), ``Scenario.model``
the controller's copy (its ``model.<name>`` parameters, docs/model.md R12). They are equal
unless a deliberate mismatch is asked for (``paper_scenario(model=...)``, ``golfrig swing
--model-param``); the planner plans on the model, as a real controller could only do.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from fmu_src.model.params import Param, controller_params, plant_params, plant_setup
from fmu_src.model.signals import MODEL_PREFIX
from rigs.cosim.master import cosimulate
from rigs.plan.knob_search import plan_robust
from rigs.plan.plan import Plan
from rigs.plan.planner import (
    BACKSWING_LADDER,
    FINISH_LADDER,
    FOLLOW_LADDER,
    KEF_LADDER,
    OMEGA_LADDER,
    ROBUST_KNOBS,
    plan_swing,
)
from rigs.plan.robust import format_robustness
from rigs.plan.timing import plan_for_timing, robust_for_timing
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY
from rigs.verify.metrics import format_table, swing_metrics

MODES = ("literal", "planned")

#: The run's own settings, checked like every parameter (name, value and range on error).
RUN_TABLE = (
    Param("h", "s", 1e-3, 1e-5, 0.1, "macro (communication) step", "golfrig"),
    Param("t_end", "s", 6.0, 1e-3, 600.0, "stop time", "golfrig"),
)


@dataclass
class Scenario:
    """Everything a swing needs: validated parameter sets and the run length."""

    mode: str
    pc: object            # ControllerParams
    pm: object            # PlantParams of the plant FMU (the robot)
    setup: object         # PlantSetup
    t_end: float = 6.0    # s
    h: float = 1e-3       # s, macro step
    plan: Plan | None = None  # rigs.plan.plan.Plan once planned (or E_margin given)
    model: object = None  # PlantParams of the controller's model (R12); None: equal to pm
    given: tuple = ()     # controller parameters the user set: the planner keeps them
    uncertainty: tuple = DEFAULT_UNCERTAINTY  # rigs.robots.uncertainty.Uncertain: the set
    #                     the plan is made robust against (() : judged on the model only)
    style: str = "free"   # the plan style: "free" (no stop contact) or "stops" (issue 21
    #                     item 8, rigs.plan.stop_style: the paper's swing through the stops)
    timing: object = None  # rigs.plan.timing.Timing the plan runs under (None: Gauss-Seidel)
    proven: dict = field(default_factory=dict)  # {corner name: v_max [m/s]} the oracle
    #                     proved (rigs.limits.verdict.solve_summary): a corner below the
    #                     asked speed is an "infeasible corner", not a failure of the plan

    def __post_init__(self):
        if self.model is None:
            self.model = self.pm


def paper_scenario(mode="planned", *, v_x=None, theta_f=None, gains=None, variant="light",
                   h=1e-3, t_end=6.0, plant=None, model=None) -> Scenario:
    """The paper's 27 m/s swing (section IV) with optional overrides.

    ``gains``: controller parameter overrides by name (e.g. ``{"K_ef": 0.7}``); ``plant``:
    plant parameter overrides (names of :data:`fmu_src.model.params.PLANT_TABLE`) for the plant
    FMU *and* the controller's model; ``model``: overrides for the controller's model only,
    on top of ``plant`` (a deliberate plant/model mismatch). Raises ``ParameterError``
    naming a bad value and its range, ``TypeError`` for an unknown name, ``ValueError`` for
    a run shorter than one macro step.
    """
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}; choose one of {MODES}")
    h, t_end = (row.check(v) for row, v in zip(RUN_TABLE, (h, t_end)))
    if t_end < h:
        raise ValueError(f"t_end = {t_end!r} s is shorter than one macro step h = {h!r} s: "
                         f"the allowed range is [h, {RUN_TABLE[1].max}] s")
    over = dict(gains or {})
    if "mode" in over and float(over["mode"]) != (1.0 if mode == "planned" else 0.0):
        raise ValueError(f"gain mode = {over['mode']!r} contradicts mode = {mode!r}: set the "
                         f"mode with mode='literal'/'planned' (--mode)")
    if v_x is not None:
        over["v_x"] = v_x
    if theta_f is not None:
        over["theta_f"] = theta_f
    over["mode"] = 1.0 if mode == "planned" else 0.0
    pc = controller_params(**over)
    pm = plant_params(variant=variant, **(plant or {}))
    pmodel = plant_params(variant=variant, **{**(plant or {}), **(model or {})})
    sc = Scenario(mode, pc, pm, plant_setup(), t_end=t_end, h=h, model=pmodel,
                  given=tuple(sorted(over)))
    if "E_margin" in over:  # given by the user: the planner keeps it
        sc.plan = Plan.kept(pc, sc.given)
    return sc


#: What the planner's log adds to a free plan that is not robust (issue 21): where the
#: energy law saturates (the heavy-base robots of rigs.robots.family), the robust optimal
#: plan keeps the corners' kinematics (docs/limits.md, "The robust optimal plan")
NOT_ROBUST_HINT = ("the energy law's plan may miss on a robot that differs from the model; "
                   "--plan-style optimal plans a trajectory every corner robot can run "
                   "(CasADi, 2-20 min; docs/limits.md)")


def apply_plan(sc: Scenario, plan):
    """Bake ``plan`` (a :class:`rigs.plan.plan.Plan`) into ``sc``: ``sc.plan`` with the
    user's given names, ``sc.pc`` with its overrides (what :func:`plan` does with the
    planner's, and :mod:`rigs.plan.warm` and :mod:`rigs.plan.plan_cache` with theirs);
    returns ``sc``."""
    sc.plan = replace(plan, given=sc.given)
    sc.pc = sc.plan.apply(sc.pc)
    return sc


def swing_spec(sc: Scenario):
    """The requirements a swing of ``sc`` is judged by (:class:`rigs.verify.requirements.SwingSpec`
    defaults; the slew limits only in planned mode: the paper's law has none)."""
    from rigs.verify.requirements import SwingSpec

    return SwingSpec(check_slew=sc.mode == "planned")


def plan(sc: Scenario, log=print) -> Scenario:
    """Planned mode's offline step on the controller's model ``sc.model`` (what the
    controller knows of the robot), at the rig's macro step.

    With an uncertainty set (``sc.uncertainty``, the default): the robust planner
    :func:`rigs.plan.knob_search.plan_robust` chooses the structure (the backswing free
    or controlled, the release) and the continuous knobs (``omega``, ``K_v``, the
    backswing's top ``theta_top`` or ``theta_back``, ``K_ef`` with ``dE_finish``
    matched; ``E_margin`` solved for the speed) that maximise the worst-case margin over
    the set's corner robots, subject to every requirement of the run
    (:func:`swing_spec`) on the model; a knob the user gave is kept, and a corner
    ``sc.proven`` proves infeasible (the oracle's v_max below the asked speed) is
    reported as an infeasible corner, not counted. A second log line
    says whether the plan is robust and names each failing corner. With none
    (``--uncertainty none``): :func:`rigs.plan.planner.plan_swing`, the ladders on the
    model alone, as before issue 21 (``E_margin``, the finish, ``omega``, the
    controlled backswing and follow-through, each unless given, and the Fig. 10
    preference :func:`rigs.plan.planner.prefer_fig10`). The plan style ``"stops"``
    (``sc.style``, :mod:`rigs.plan.stop_style`) is built on the ladders' free plan and
    judged on the corners of ``sc.uncertainty`` (``plan_swing(style="stops")``).

    Sets ``sc.plan``, the planner's :class:`rigs.plan.plan.Plan` (with the names the user
    gave), and bakes its overrides into ``sc.pc`` (:meth:`rigs.plan.plan.Plan.apply`): what
    :func:`fmu_parameters` hands the controller FMU. A scenario with a plan already (e.g.
    ``E_margin`` given) is returned as it is."""
    if sc.mode != "planned" or sc.plan is not None:
        return sc
    given = set(sc.given)
    ladder = (sc.pc.dE_finish,) if "dE_finish" in given else FINISH_LADDER
    omegas = () if "omega" in given else OMEGA_LADDER
    kefs = () if "K_ef" in given else KEF_LADDER
    backswings = () if given & {"theta_back", "pre_posture_first"} else BACKSWING_LADDER
    follows = (() if given & {"theta_back", "pre_posture_first", "post_posture_first",
                              "K_rel", "D_rel"} else FOLLOW_LADDER)
    if sc.uncertainty and sc.style == "free":  # the robust search over the plan's knobs
        r = robust_for_timing(plan_robust, sc.pc, sc.model, sc.setup, sc.uncertainty,
                              h=sc.h, spec=swing_spec(sc), given=given, timing=sc.timing,
                              proven=sc.proven or None)
    else:  # the model alone (--uncertainty none), or the stop style built on the ladders'
        #    free plan (rigs.plan.stop_style), judged on the corners of sc.uncertainty
        r = plan_for_timing(plan_swing, sc.pc, sc.model, sc.setup, h=sc.h,  # issue 21 item 4
                            spec=swing_spec(sc),
                            ladder=ladder, omegas=omegas, kefs=kefs, backswings=backswings,
                            follows=follows, pump="K_e" not in given,
                            fit_polynomial=not (given & {"a", "b", "c", "abc_given"}),
                            uncertainty=sc.uncertainty if sc.style == "stops" else (),
                            search=tuple(k for k in ROBUST_KNOBS if k not in given),
                            style=sc.style, timing=sc.timing)
    p = apply_plan(sc, r.plan).plan
    back = (f", controlled backswing to theta_back = {sc.pc.theta_back:g} rad"
            if sc.pc.pre_posture_first >= 0.5 else "")
    back += ", controlled release" if sc.pc.K_rel or sc.pc.D_rel else ""
    back += ", controlled follow-through" if sc.pc.post_posture_first >= 0.5 else ""
    back += ", plan style 'stops'" if sc.style == "stops" else ""
    if "K_v" in p.planned:
        back += f", head-speed loop gain K_v = {sc.pc.K_v:.4g} s/rad2"
    if "theta_top" in p.planned:
        back += f", backswing top theta_top = {sc.pc.theta_top:.4g} rad"
    if "a" in p.planned or "c" in p.planned:
        back += f", finish polynomial fitted: a = {sc.pc.a:.4g}, c = {sc.pc.c:.4g}"
    log(f"planner: E_margin = {sc.pc.E_margin:.5f}, dE_finish = {sc.pc.dE_finish:g} rad2/s2, "
        f"K_ef = {sc.pc.K_ef:g} s/rad2, omega = {sc.pc.omega:g} rad/s, K_e = {sc.pc.K_e:.4g} "
        f"s/rad2{back} "
        f"(simulated v_x at impact {p.vx_planned:.3f} m/s, Fig. 10 {100 * p.fig10:.1f} %, "
        f"{p.runs} runs; planned swing "
        + ("meets every requirement)" if p.passed else f"fails: {', '.join(p.failed)})"))
    if r.robustness is not None:
        log(f"planner: {format_robustness(r.robustness)}")
        if not r.robustness.robust and sc.style == "free":
            log(f"planner: {NOT_ROBUST_HINT}")
    if r.note:
        log(f"planner: {r.note}")
    return sc


def fmu_parameters(sc: Scenario) -> tuple[dict, dict]:
    """``(plant_params, controller_params)`` dicts by FMU variable name: the plant set
    ``sc.pm`` for the plant FMU, the controller's gains ``sc.pc`` (the plan's knobs once
    :func:`plan` ran) plus its model ``sc.model`` as ``model.<name>``."""
    plant = dict(sc.pm._asdict())
    ctrl = dict(sc.pc._asdict())
    ctrl.update({MODEL_PREFIX + k: v for k, v in sc.model._asdict().items()})
    return plant, ctrl


@dataclass
class SwingReport:
    scenario: Scenario
    result: object        # rigs.cosim.master.CosimResult
    metrics: object       # rigs.verify.metrics.SwingMetrics, None when fewer than 2 rows ran
    table: str
    figures: list
    wall: float           # s, co-simulation wall time (cosimulate without writing the CSV)
    io: float = 0.0       # s, writing the CSV (inside cosimulate, timed apart)
    verdicts: list = field(default_factory=list)  # rigs.verify.requirements.Verdict, one each


def run_swing(sc: Scenario, plant_fmu, controller_fmu, out_dir=None, *, plots=True,
              mapping=None, plant_params_override=None, realtime=False, progress=None,
              log=print, should_stop=None, coupling="gauss-seidel",
              plant_slave=None) -> SwingReport:
    """Plan (planned mode), co-simulate, measure, write CSV and figures.

    ``plant_slave``: :func:`rigs.cosim.master.cosimulate`'s (e.g. the plant in a child
    process, :class:`rigs.plants.isolate.IsolatedSlave`).

    ``coupling``: the master's coupling order (:data:`rigs.cosim.master.COUPLINGS`; "jacobi" is
    what SSP tools and libcosim run: one step of input delay).

    ``should_stop``: callable ``() -> bool`` passed to :func:`rigs.cosim.master.cosimulate`; when
    it turns true the co-simulation stops at its next step (rows so far kept and written)
    and no metrics or figures are made. If it has a ``deferred()`` context manager
    (:class:`rigs.cosim.interrupts.StopRequest`), the co-simulation runs inside it, so a signal
    during the co-simulation only sets the flag.
    """
    plan(sc, log)
    pp, cp = fmu_parameters(sc)
    if mapping is not None or plant_params_override is not None:
        pp = dict(plant_params_override or {})
    out = Path(out_dir) if out_dir is not None else None
    deferred = getattr(should_stop, "deferred", contextlib.nullcontext)
    t0 = time.perf_counter()
    with deferred():
        res = cosimulate(plant_fmu, controller_fmu, t_end=sc.t_end, h=sc.h, plant_params=pp,
                         controller_params=cp, mapping=mapping, realtime=realtime,
                         out_csv=(out / "swing.csv") if out else None, progress=progress,
                         should_stop=should_stop, coupling=coupling, plant_slave=plant_slave)
    wall = time.perf_counter() - t0
    io = getattr(res, "seconds", {}).get("csv", 0.0)
    wall -= io  # the co-simulation's own time; the CSV write is reported as I/O
    if getattr(res, "interrupted", False) or (should_stop is not None and should_stop()):
        return SwingReport(sc, res, None, f"no swing table: {res.error or 'interrupted'}",
                           [], wall, io)
    if len(res.data) < 2:  # the run failed before its first step: nothing to measure
        return SwingReport(sc, res, None, "no swing: the co-simulation stopped before its "
                           "first step", [], wall, io)
    m = swing_metrics(res.data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max)
    table = format_table(m, sc.pc.theta_f, sc.pc.v_x, (sc.pm.theta1_min, sc.pm.theta1_max))
    figs = []
    if plots and out is not None:
        from rigs.outputs.plots import swing_figures
        figs = swing_figures(res.data, out, theta_f=sc.pc.theta_f, tau1_max=sc.pm.tau1_max,
                             tau2_max=sc.pm.tau2_max, theta1_min=sc.pm.theta1_min,
                             theta1_max=sc.pm.theta1_max, t_impact=m.t_impact,
                             title=f"golfrig swing, {sc.mode} mode, v_x = {sc.pc.v_x} m/s")
    from rigs.verify.requirements import evaluate

    return SwingReport(sc, res, m, table, figs, wall, io,
                       evaluate(res.data, sc.pc, sc.pm, swing_spec(sc), ticks=robot_ticks(res)))


def robot_ticks(res):
    """The robot step of each row's sample on a HIL link (the stub's state sequence
    numbers, ``CosimResult.plant_extra["seq"]``), for the slew verdict; None elsewhere."""
    extra = getattr(res, "plant_extra", None)
    if extra is None or "seq" not in (extra.dtype.names or ()) or len(extra) != len(res.data):
        return None
    return extra["seq"]
