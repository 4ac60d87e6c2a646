"""Plans as files: make a plan from a scenario, write it, read and check it back.

A plan file holds the planned swing run on the *controller's model* (the energy controller
on ``Scenario.model``, through :func:`rigs.plan.reference.simulate_sampled`, which equals
the co-simulation to round-off): per macro step the time, the torques the model's plant
applied (tau1, tau2 after saturation), and the joint angles and speeds; this trajectory is
:class:`fmu_src.model.tracking.Plan` (what the tracking FMU follows). The text format (a CSV
with a header block: magic, format version, generator, units, the scenario's parameters) is
specified and parsed once, in :mod:`fmu_src.model.tracking` (the tracking FMU reads it with
the same code); this module writes it and reads files with clear errors.

Header keys written: ``format_version``, ``generator``, ``scenario.mode``, ``scenario.h``,
``scenario.t_end``, the fields of the scenario's :class:`rigs.plan.plan.Plan` (the planner's
outcome as ``planner.<field>``: ``E_margin``, ``vx_planned``, then ``searched``, ``planned``,
``given``, ``runs``, ``converged``, ``failed``, ``fig10``; its knobs as ``controller.<name>``,
the energy controller's gains and targets) and ``model.<name>`` (the model planned on), each
with its unit. :func:`plan_of` reads the :class:`rigs.plan.plan.Plan` back from a header
(all but its wall time ``seconds``, which is not written: the tracking FMU's default plan
stays the same file build after build).

Torque reserve (issue 23): ``make_plan(sc, reserve=(r1, r2))`` keeps the share ``r_i`` of
each motor's torque for the PD (:data:`RESERVE_TABLE`): the swing is planned and run on the
model with its limits at ``(1 - r_i) tau_i_max``, so the feedforward never asks more than
that and the plan is still the model's own run (the references are what those torques
do). A plan with a reserve records it as ``plan.torque_reserve1``/``2`` and its model with
the reduced limits; without one (the default) the header is as before.
"""

from __future__ import annotations

import math
from pathlib import Path

from fmu_src import __version__
from fmu_src.model import tracking
from fmu_src.model.params import CONTROLLER_TABLE, PLANT_TABLE, Param
from fmu_src.model.tracking import PLAN_FORMAT_VERSION, PlanError, format_plan, parse_plan
from rigs.outputs.atomic import atomic_write_text
from rigs.plan.plan import Plan

__all__ = ["PlanError", "RESERVE_TABLE", "make_plan", "plan_from_result", "read_plan", "write_plan",
           "plan_header", "header_value", "plan_of"]

#: Header keys of the planner's outcome after ``planner.E_margin`` and ``planner.vx_planned``
#: (the keys of before issue 25), with their units.
_OUTCOME = (("searched", ""), ("planned", ""), ("given", ""), ("runs", ""),
            ("converged", ""), ("failed", ""), ("fig10", "1"))


#: The plan parameters of the torque reserve (a share of each motor's limit kept for the PD).
RESERVE_TABLE = (
    Param("torque_reserve1", "1", 0.0, 0.0, 0.9,
          "share of the shoulder motor's limit kept for the PD: the feedforward is at most "
          "(1 - share) tau1_max", "golfrig, issue 23"),
    Param("torque_reserve2", "1", 0.0, 0.0, 0.9,
          "share of the wrist motor's limit kept for the PD: the feedforward is at most "
          "(1 - share) tau2_max", "golfrig, issue 23"),
)


def plan_header(sc) -> tuple:
    """The header block ``(key, value, unit)`` of scenario ``sc`` (after planning): the
    scenario, its :class:`rigs.plan.plan.Plan` (``sc.plan``, if any) and its model."""
    units = {r.name: r.unit for r in CONTROLLER_TABLE}
    head = [("format_version", str(PLAN_FORMAT_VERSION), ""),
            ("generator", f"golfrig {__version__} (rigs.plan.plan_file.make_plan)", ""),
            ("scenario.mode", sc.mode, ""), ("scenario.h", repr(sc.h), "s"),
            ("scenario.t_end", repr(sc.t_end), "s")]
    p = sc.plan
    if p is not None:
        head.append(("planner.E_margin", repr(p.E_margin), "1"))
        if p.searched and math.isfinite(p.vx_planned):
            head.append(("planner.vx_planned", repr(p.vx_planned), "m/s"))
        for key, unit in _OUTCOME:
            v = getattr(p, key)
            if isinstance(v, float) and not math.isfinite(v):
                continue  # absent: read back as the field's default (nan)
            text = (("true" if v else "false") if isinstance(v, bool) else
                    ",".join(v) if isinstance(v, tuple) else repr(v))
            head.append((f"planner.{key}", text, unit))
    knobs = {**sc.pc._asdict(), **(p.knobs() if p is not None else {})}  # equal after plan()
    head += [(f"controller.{k}", repr(float(v)), units[k]) for k, v in knobs.items()]
    punits = {r.name: r.unit for r in PLANT_TABLE}
    head += [(f"model.{k}", repr(float(v)), punits[k]) for k, v in sc.model._asdict().items()]
    return tuple(head)


def plan_of(trajectory: tracking.Plan) -> Plan | None:
    """The :class:`rigs.plan.plan.Plan` a plan file's header records (None: the file has no
    ``planner.*`` keys, e.g. a literal-mode swing). Knobs the header lacks take their table
    defaults; ``seconds`` is nan (not written)."""
    head = {k: v for k, v, _ in trajectory.header}
    if not any(k.startswith("planner.") for k in head):
        return None
    knobs = {k[len("controller."):]: float(v) for k, v in head.items()
             if k.startswith("controller.") and k[len("controller."):] in Plan.KNOBS}
    if "planner.E_margin" in head:
        knobs.setdefault("E_margin", float(head["planner.E_margin"]))
    out = {}
    for key, _ in (("vx_planned", "m/s"), *_OUTCOME):
        if f"planner.{key}" not in head:
            continue
        v = head[f"planner.{key}"]
        if key in ("searched", "converged"):
            out[key] = v == "true"
        elif key in ("planned", "given", "failed"):
            out[key] = tuple(n for n in v.split(",") if n)
        else:
            out[key] = int(v) if key == "runs" else float(v)
    return Plan(**knobs, **out)


def plan_from_result(data, header=()) -> tracking.Plan:
    """A :class:`fmu_src.model.tracking.Plan` (the trajectory) from a
    :mod:`rigs.cosim.results` array (applied torques, joint state)."""
    cols = ("time", "tau1", "tau2", "theta1", "theta2", "dtheta1", "dtheta2")
    return tracking.Plan(*(tuple(float(v) for v in data[c]) for c in cols), tuple(header))


def make_plan(sc, log=print, reserve=(0.0, 0.0)):
    """Plan scenario ``sc`` on its model and return ``(trajectory, result array)`` (the
    trajectory a :class:`fmu_src.model.tracking.Plan` whose header records ``sc.plan``).

    Planned mode first finds the energy margin (:func:`rigs.plan.scenarios.plan`); the swing is
    then run on the model by :func:`rigs.plan.reference.simulate_sampled` with the scenario's
    macro step and length. ``reserve``: the torque reserve ``(r1, r2)`` of
    :data:`RESERVE_TABLE` (planned and run with the limits ``(1 - r_i) tau_i_max``; ``sc``
    keeps its model and gets the plan). Raises
    :class:`rigs.plan.reference.SimulationError` if it diverges.
    """
    import dataclasses

    from rigs.plan.reference import simulate_sampled
    from rigs.plan.scenarios import plan

    r1, r2 = (row.check(v) for row, v in zip(RESERVE_TABLE, reserve))
    planned = sc
    if r1 > 0.0 or r2 > 0.0:
        m = sc.model
        planned = dataclasses.replace(sc, model=m._replace(tau1_max=(1.0 - r1) * m.tau1_max,
                                                           tau2_max=(1.0 - r2) * m.tau2_max))
    plan(planned, log)
    sc.plan, sc.pc = planned.plan, planned.pc
    data = simulate_sampled(planned.pc, planned.model, planned.setup, h=sc.h, t_end=sc.t_end)
    head = plan_header(planned)
    if planned is not sc:
        head += (("plan.torque_reserve1", repr(r1), "1"), ("plan.torque_reserve2", repr(r2),
                                                           "1"))
    return plan_from_result(data, head), data


def write_plan(path, plan: tracking.Plan) -> Path:
    """Write ``plan`` to ``path`` atomically (floats as repr: exact round trip)."""
    path = Path(path)
    atomic_write_text(path, format_plan(plan))
    return path


def read_plan(path) -> tracking.Plan:
    """Read and check a plan file (its trajectory; :func:`plan_of` gives its
    :class:`rigs.plan.plan.Plan`); :class:`PlanError` names the file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(str(path), 0, f"cannot be read: {exc}") from None
    return parse_plan(text, str(path))


def header_value(plan: tracking.Plan, key: str, default=None):
    """A header value as float (or string if not a number); ``default`` if absent."""
    for k, v, _ in plan.header:
        if k == key:
            try:
                return float(v)
            except ValueError:
                return v
    return default
