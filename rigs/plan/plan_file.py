"""Plans as files: make a plan from a scenario, write it, read and check it back.

A plan is the planned swing run on the *controller's model* (the energy controller on
``Scenario.model``, through :func:`rigs.plan.reference.simulate_sampled`, which equals the
co-simulation to round-off): per macro step the time, the torques the model's plant applied
(tau1, tau2 after saturation), and the joint angles and speeds. The text format (a CSV with
a header block: magic, format version, generator, units, the scenario's parameters) is
specified and parsed once, in :mod:`fmu_src.model.tracking` (the tracking FMU reads it with the
same code); this module writes it and reads files with clear errors.

Header keys written: ``format_version``, ``generator``, ``scenario.mode``, ``scenario.h``,
``scenario.t_end``, ``planner.E_margin``, ``planner.vx_planned``, ``controller.<name>``
(the energy controller's gains and targets) and ``model.<name>`` (the model planned on),
each with its unit.
"""

from __future__ import annotations

from pathlib import Path

from fmu_src import __version__
from fmu_src.model.params import CONTROLLER_TABLE, PLANT_TABLE
from fmu_src.model.tracking import PLAN_FORMAT_VERSION, Plan, PlanError, format_plan, parse_plan
from rigs.outputs.atomic import atomic_write_text

__all__ = ["Plan", "PlanError", "make_plan", "plan_from_result", "read_plan", "write_plan",
           "plan_header", "header_value"]


def plan_header(sc) -> tuple:
    """The header block ``(key, value, unit)`` of scenario ``sc`` (after planning)."""
    units = {r.name: r.unit for r in CONTROLLER_TABLE}
    head = [("format_version", str(PLAN_FORMAT_VERSION), ""),
            ("generator", f"golfrig {__version__} (rigs.plan.plan_file.make_plan)", ""),
            ("scenario.mode", sc.mode, ""), ("scenario.h", repr(sc.h), "s"),
            ("scenario.t_end", repr(sc.t_end), "s")]
    for key in ("E_margin", "vx_planned"):
        if key in sc.plan:
            head.append((f"planner.{key}", repr(float(sc.plan[key])),
                         "m/s" if key == "vx_planned" else "1"))
    head += [(f"controller.{k}", repr(float(v)), units[k]) for k, v in sc.pc._asdict().items()]
    punits = {r.name: r.unit for r in PLANT_TABLE}
    head += [(f"model.{k}", repr(float(v)), punits[k]) for k, v in sc.model._asdict().items()]
    return tuple(head)


def plan_from_result(data, header=()) -> Plan:
    """A :class:`Plan` from a :mod:`rigs.cosim.results` array (applied torques, joint state)."""
    cols = ("time", "tau1", "tau2", "theta1", "theta2", "dtheta1", "dtheta2")
    return Plan(*(tuple(float(v) for v in data[c]) for c in cols), tuple(header))


def make_plan(sc, log=print):
    """Plan scenario ``sc`` on its model and return ``(Plan, result array)``.

    Planned mode first finds the energy margin (:func:`rigs.plan.scenarios.plan`); the swing is
    then run on the model by :func:`rigs.plan.reference.simulate_sampled` with the scenario's
    macro step and length. Raises :class:`rigs.plan.reference.SimulationError` if it diverges.
    """
    from rigs.plan.reference import simulate_sampled
    from rigs.plan.scenarios import plan

    plan(sc, log)
    data = simulate_sampled(sc.pc, sc.model, sc.setup, h=sc.h, t_end=sc.t_end)
    return plan_from_result(data, plan_header(sc)), data


def write_plan(path, plan: Plan) -> Path:
    """Write ``plan`` to ``path`` atomically (floats as repr: exact round trip)."""
    path = Path(path)
    atomic_write_text(path, format_plan(plan))
    return path


def read_plan(path) -> Plan:
    """Read and check a plan file; :class:`PlanError` names the file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(str(path), 0, f"cannot be read: {exc}") from None
    return parse_plan(text, str(path))


def header_value(plan: Plan, key: str, default=None):
    """A header value as float (or string if not a number); ``default`` if absent."""
    for k, v, _ in plan.header:
        if k == key:
            try:
                return float(v)
            except ValueError:
                return v
    return default
