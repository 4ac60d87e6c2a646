"""What the controller's model may get wrong: an uncertainty set over plant parameters
(issue 21 items 1 and 5).

An :class:`Uncertain` names one plant parameter (a row of
:data:`fmu_src.model.params.PLANT_TABLE`) and the range the real robot's value may take
relative to the model's: a factor range ``lo .. hi`` on the model's value, or, for a
parameter whose model value is 0 (the motor lag of the default model), an absolute range in
the parameter's unit. :data:`DEFAULT_UNCERTAINTY` is issue 21's default set:

=================  ============  ====================================================
parameter          range         why
=================  ============  ====================================================
``m2``             x0.8 .. x1.2  club + gripper mass: what a scale or CAD gets wrong
``lc2``            x0.8 .. x1.2  its centre of mass
``I2``             x0.8 .. x1.2  its inertia (a pendulum test's typical error)
``d1``, ``d2``     x0.5 .. x2    viscous friction: temperature and wear move it by 2x
``motor_lag``      x0.5 .. x2    the torque loop's lag; 0 .. 4 ms when the model has none
``command_delay``  0 .. 1 ms     one macro step (at the default h) of command delay: the
                                fieldbus hands the command over a cycle late
=================  ============  ====================================================

:func:`parse_uncertainty` reads ``NAME=LO:HI`` (factors) or ``NAME=LO:HI:abs`` (absolute,
in the parameter's unit), the form the command line and campaign files use, each checked
against the parameter's own range. :func:`robot_at` gives the plant parameters of one
point of the set. Nothing here simulates: the planner (:mod:`rigs.plan`) and the
sensitivities (:mod:`rigs.plan.sensitivity`) run the robots it describes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fmu_src.model.params import PLANT_TABLE

_ROWS = {r.name: r for r in PLANT_TABLE}


@dataclass(frozen=True)
class Uncertain:
    """One uncertain plant parameter: the robot's value lies in ``lo .. hi`` times the
    model's (``absolute=False``) or in ``lo .. hi`` in the parameter's unit
    (``absolute=True``, used where the model's value is 0)."""

    name: str
    lo: float
    hi: float
    absolute: bool = False

    def __post_init__(self):
        if self.name not in _ROWS:
            raise ValueError(f"uncertain parameter {self.name!r} is not a plant parameter; "
                             f"known: {sorted(_ROWS)}")
        for k in ("lo", "hi"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"uncertainty {self.name}: {k} = {v!r} is not a finite "
                                 f"number")
        if not self.lo <= self.hi:
            raise ValueError(f"uncertainty {self.name}: lo = {self.lo!r} > hi = {self.hi!r}")
        if not self.absolute and self.lo <= 0.0:
            raise ValueError(f"uncertainty {self.name}: factor lo = {self.lo!r} must be > 0 "
                             f"(give an absolute range NAME=LO:HI:abs instead)")

    @property
    def unit(self) -> str:
        """The parameter's unit (of :attr:`lo`/:attr:`hi` when absolute)."""
        return _ROWS[self.name].unit

    def bounds(self, model) -> tuple[float, float]:
        """``(low, high)`` robot values for the model ``model`` (a PlantParams), each
        checked against the parameter's own range (ParameterError names it)."""
        if self.absolute or getattr(model, self.name) == 0.0:
            lo, hi = (self.lo, self.hi) if self.absolute else (0.0, _ZERO_NOMINAL[self.name])
        else:
            v = getattr(model, self.name)
            lo, hi = sorted((v * self.lo, v * self.hi))
        row = _ROWS[self.name]
        return row.check(lo), row.check(hi)

    def text(self) -> str:
        return (f"{self.name} {self.lo:g} .. {self.hi:g} {self.unit}" if self.absolute
                else f"{self.name} x{self.lo:g} .. x{self.hi:g}")


#: Absolute upper bound [unit of the parameter] for a factor range on a model value of 0.
_ZERO_NOMINAL = {"motor_lag": 4e-3, "d1": 0.128, "d2": 0.164, "tau_s1": 1.0, "tau_s2": 0.1,
                 "tau_c1": 1.0, "tau_c2": 0.1}

#: Issue 21's default uncertainty set (module docstring).
DEFAULT_UNCERTAINTY = (
    Uncertain("m2", 0.8, 1.2), Uncertain("lc2", 0.8, 1.2), Uncertain("I2", 0.8, 1.2),
    Uncertain("d1", 0.5, 2.0), Uncertain("d2", 0.5, 2.0), Uncertain("motor_lag", 0.5, 2.0),
    Uncertain("command_delay", 0.0, 1e-3, absolute=True),
)


def parse_uncertainty(items) -> tuple:
    """``("m2=0.7:1.3", "motor_lag=0:0.004:abs", ...)`` -> a tuple of :class:`Uncertain`;
    a ValueError names the item, what is wrong and the form expected."""
    out = {}
    for item in items:
        name, sep, rng = str(item).partition("=")
        parts = rng.split(":")
        absolute = len(parts) == 3 and parts[2].strip().lower() == "abs"
        if not sep or len(parts) not in (2, 3) or (len(parts) == 3 and not absolute):
            raise ValueError(f"uncertainty {item!r}: expected NAME=LO:HI (factors on the "
                             f"model's value) or NAME=LO:HI:abs (in the parameter's unit)")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(f"uncertainty {item!r}: LO and HI must be numbers") from None
        out[name.strip()] = Uncertain(name.strip(), lo, hi, absolute)
    return tuple(out.values())


def uncertainty_set(items, model) -> tuple:
    """The uncertainty set of ``NAME=LO:HI[:abs]`` items (``golfrig swing --uncertainty``,
    a campaign's ``[base] uncertainty``): :data:`DEFAULT_UNCERTAINTY` with each item
    replacing the default's range of that parameter (or adding one); ``none`` empties the
    set first (``["none"]``: the plan is made on the model alone; ``["none",
    "m2=0.7:1.3"]``: m2 alone). Each bound is checked against the parameter's range for
    the model ``model`` (ValueError/ParameterError name it)."""
    out = {u.name: u for u in DEFAULT_UNCERTAINTY}
    for item in items:
        if str(item).strip().lower() == "none":
            out.clear()
            continue
        for u in parse_uncertainty([item]):
            u.bounds(model)
            out[u.name] = u
    return tuple(out.values())


def robot_at(model, values: dict):
    """The model ``model`` (PlantParams) with ``values`` (name -> robot value) on top,
    checked (:class:`fmu_src.model.params.ParameterError` names a value outside its
    parameter's range)."""
    bad = sorted(set(values) - set(_ROWS))
    if bad:
        raise TypeError(f"unknown plant parameter(s) {bad}; known: {sorted(_ROWS)}")
    return model._replace(**{n: _ROWS[n].check(v) for n, v in values.items()})
