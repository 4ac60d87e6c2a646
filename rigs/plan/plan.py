"""The plan: one typed object from the planner to the controller FMU, plan files and
metrics.json (issue 25 item 4).

A :class:`Plan` holds every knob of the energy controller (its base :class:`Knobs`: a field
per row of :data:`fmu_src.model.params.CONTROLLER_TABLE`, the row giving its unit, default
and bounds: there is no second copy of them here) and the outcome of the planning that
chose them: which knobs the planner set, which the user gave, the simulated hitting speed,
the runs, whether it converged, the failed requirements, the Fig. 10 tracking, the wall
time and whether it is robust: ``robust``, ``corner_failures`` (each corner robot and
margin that fails, :mod:`rigs.plan.robust`) and ``robust_margin`` (the worst normalised
corner margin). It is frozen and validated on construction
(:class:`fmu_src.model.params.ParameterError` names the field, the value and its range).

Who makes and reads it: :func:`rigs.plan.planner.plan_swing` returns one (in its
:class:`rigs.plan.planner.SwingPlan`, next to the verdicts it was judged by);
:func:`rigs.plan.scenarios.plan` keeps it as ``Scenario.plan`` and bakes
:meth:`Plan.overrides` into ``Scenario.pc`` (what the controller FMU receives); the plan file
(:mod:`rigs.plan.plan_file`) writes its fields in the header and gives it back;
metrics.json, experiment.json and the campaign rows record :meth:`Plan.to_json`, which
:meth:`Plan.from_dict` reads back.

The paper's gains and golfrig's additions: :attr:`Plan.PAPER` and :attr:`Plan.GOLFRIG`, from
the table's ``source`` column (a row whose source starts with "paper" is the paper's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, make_dataclass
from types import MappingProxyType
from typing import ClassVar

from fmu_src.model.params import CONTROLLER_TABLE, ControllerParams

_ROWS = MappingProxyType({r.name: r for r in CONTROLLER_TABLE})  # read-only


def _knob(name: str):
    """A knob field: default from its table row, the row kept as the field's metadata."""
    return field(default=_ROWS[name].default, metadata={"row": _ROWS[name]})


def _names(seq) -> tuple:
    """``seq`` as a tuple of str (a JSON list or a tuple); a lone string is one name."""
    return (seq,) if isinstance(seq, str) else tuple(str(s) for s in seq)


def _check_knobs(self) -> None:
    """Validate every knob against its table row (ParameterError: field, value and range)."""
    for f in fields(Knobs):
        object.__setattr__(self, f.name, f.metadata["row"].check(getattr(self, f.name)))


#: The energy controller's knobs: a frozen dataclass with one float field per row of
#: :data:`fmu_src.model.params.CONTROLLER_TABLE`, in table order, made from the table (so a
#: new row is a new knob, with no second list to keep in step); each field's default is
#: its row's and its ``metadata["row"]`` is the row (unit, bounds, description, source).
#: The fields of :class:`Plan` before its outcome.
Knobs = make_dataclass(
    "Knobs", [(r.name, float, _knob(r.name)) for r in CONTROLLER_TABLE], frozen=True,
    namespace={"__post_init__": _check_knobs, "__module__": __name__,
               "__doc__": "The energy controller's knobs, one per CONTROLLER_TABLE row."})


def _of_origin(paper: bool) -> tuple:
    """The :class:`Knobs` of the paper (``paper``) or of golfrig (not ``paper``), by the
    ``source`` column of their rows."""
    return tuple(f.name for f in fields(Knobs)
                 if f.metadata["row"].source.startswith("paper") == paper)


@dataclass(frozen=True)
class Plan(Knobs):
    """The energy controller's knobs as planned (:class:`Knobs`), and how the planning
    went. ``searched`` is False for a plan the planner did not search because the user
    gave ``E_margin`` (metrics.json then records ``given: true``)."""

    planned: tuple = ()       # knob names the planner set, in the order it reports them
    given: tuple = ()         # knob names the user gave (the planner keeps them)
    searched: bool = True     # False: E_margin given, no search (the knobs are the user's)
    vx_planned: float = math.nan  # m/s, simulated horizontal head speed at impact
    runs: int = 0             # sampled-reference runs the planner used
    converged: bool = False   # the speed requirement met (True when E_margin is given)
    failed: tuple = ()        # requirements the planned swing fails
    fig10: float = math.nan   # 1, Fig. 10 tracking (rigs.verify.metrics.energy_tracking)
    seconds: float = field(default=math.nan, compare=False)  # s, planning wall time
    # issue 21 item 1 (rigs.plan.robust): the plan on the corner robots of the uncertainty
    # set. Recorded in metrics.json, not in the plan file (like ``seconds``: the tracking
    # FMU's plan file keeps its header keys), so not compared.
    robust: bool | None = field(default=None, compare=False)  # None: not judged
    corner_failures: tuple = field(default=(), compare=False)  # "corner: margin" below 0
    robust_margin: float = field(default=math.nan, compare=False)  # 1, the worst (>= 0: robust)

    #: Every knob, in table order (the controller FMU's parameter order).
    KNOBS: ClassVar[tuple] = tuple(f.name for f in fields(Knobs))
    #: The paper's gains and targets: knobs whose row's ``source`` starts with "paper".
    PAPER: ClassVar[tuple] = _of_origin(paper=True)
    #: golfrig's additions: every other knob (the mode switch, golfrig's fixes).
    GOLFRIG: ClassVar[tuple] = _of_origin(paper=False)

    def __post_init__(self):
        super().__post_init__()
        for name in ("planned", "given", "failed", "corner_failures"):
            object.__setattr__(self, name, _names(getattr(self, name)))
        unknown = sorted(set(self.planned + self.given) - set(self.KNOBS))
        if unknown:
            raise TypeError(f"Plan: unknown controller parameter(s) {unknown} in planned/"
                            f"given; known: {sorted(self.KNOBS)}")
        if not isinstance(self.runs, int) or isinstance(self.runs, bool) or self.runs < 0:
            raise ValueError(f"Plan: runs = {self.runs!r} is not a count (an int >= 0)")
        for name in ("searched", "converged"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"Plan: {name} = {getattr(self, name)!r} is not a bool")
        if self.robust is not None and not isinstance(self.robust, bool):
            raise ValueError(f"Plan: robust = {self.robust!r} is not a bool or None")
        for name in ("vx_planned", "fig10", "seconds", "robust_margin"):
            object.__setattr__(self, name, float(getattr(self, name)))

    # -- construction ------------------------------------------------------------------
    @classmethod
    def of(cls, pc: ControllerParams, **outcome) -> Plan:
        """The plan with the knobs of ``pc`` (a :class:`ControllerParams`) and ``outcome``."""
        return cls(**{n: getattr(pc, n) for n in cls.KNOBS if hasattr(pc, n)}, **outcome)

    @classmethod
    def kept(cls, pc: ControllerParams, given=()) -> Plan:
        """The plan of a scenario whose ``E_margin`` the user gave: no search."""
        return cls.of(pc, given=tuple(given), searched=False, converged=True)

    # -- what the controller receives --------------------------------------------------
    def knobs(self) -> dict:
        """Every knob by name, in table order."""
        return {n: getattr(self, n) for n in self.KNOBS}

    def overrides(self) -> dict:
        """The knobs the planner set, by name (``{}`` for a plan it did not search): what
        planning changes in the controller FMU's parameters."""
        return {n: getattr(self, n) for n in self.planned}

    def apply(self, pc: ControllerParams) -> ControllerParams:
        """``pc`` with :meth:`overrides` on top (``Scenario.pc`` after planning)."""
        return pc._replace(**self.overrides())

    @property
    def passed(self) -> bool:
        """No requirement of the planned swing failed."""
        return not self.failed

    # -- JSON (metrics.json, experiment.json, campaign rows) ---------------------------
    def to_json(self) -> dict:
        """A JSON-ready dict. The keys of before issue 25 first, unchanged: the planned
        knobs and ``vx_planned``, ``iterations`` (= runs), ``converged``,
        ``planned_failures``, ``seconds`` (or, with E_margin given, ``E_margin``,
        ``given: true``, ``converged``); then ``fig10``, ``robust``, ``corner_failures``
        and ``robust_margin`` (searched plans), ``given_fields`` and every knob split by
        origin, ``paper`` and ``golfrig``."""
        if self.searched:
            out = dict(self.overrides(), vx_planned=self.vx_planned, iterations=self.runs,
                       converged=self.converged, planned_failures=list(self.failed),
                       seconds=self.seconds, fig10=self.fig10, robust=self.robust,
                       corner_failures=list(self.corner_failures),
                       robust_margin=self.robust_margin)
        else:
            out = dict(E_margin=self.E_margin, given=True, converged=self.converged)
        out["given_fields"] = list(self.given)
        out["paper"] = {n: getattr(self, n) for n in self.PAPER}
        out["golfrig"] = {n: getattr(self, n) for n in self.GOLFRIG}
        return out

    @classmethod
    def from_dict(cls, d: dict) -> Plan:
        """The plan of a :meth:`to_json` dict (also one written before issue 25, without
        the ``paper``/``golfrig`` blocks: the knobs it lacks take their table defaults)."""
        searched = d.get("given") is not True
        blocks = {**d.get("paper", {}), **d.get("golfrig", {})}
        knobs = {n: d.get(n, blocks.get(n)) for n in cls.KNOBS if n in d or n in blocks}
        outcome = dict(given=_names(d.get("given_fields", ())), searched=searched,
                       converged=bool(d.get("converged", not searched)))
        if searched:
            outcome.update(
                planned=tuple(n for n in d if n in cls.KNOBS), runs=int(d.get("iterations", 0)),
                vx_planned=_num(d.get("vx_planned")), failed=_names(d.get("planned_failures", ())),
                fig10=_num(d.get("fig10")), seconds=_num(d.get("seconds")),
                robust=d.get("robust"), corner_failures=_names(d.get("corner_failures", ())),
                robust_margin=_num(d.get("robust_margin")))
        return cls(**knobs, **outcome)


def plan_json(plan: Plan | None) -> dict:
    """``plan.to_json()``, or ``{}`` for no plan (a literal-mode swing, a failed planner):
    what metrics.json, experiment.json and the campaign rows record as ``plan``."""
    return {} if plan is None else plan.to_json()


def _num(v) -> float:
    """A JSON number as float; None and NaN are the field default ``math.nan`` itself (so a
    round trip compares equal)."""
    return math.nan if v is None or v != v else float(v)
