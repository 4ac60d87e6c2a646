"""The plant and controller interface contract: what an FMU must provide to be swapped in.

This module is the one place the contract lives, as data. ``docs/plant-contract.md``
carries a generated copy of its tables (``python -m rigs.plants.contract --write
docs/plant-contract.md`` refreshes it; a test fails when the two drift apart).

Names, types, units and descriptions come from :mod:`fmu_src.model.signals` (never retyped
here). What this module adds:

* which signals are **required** (exactly the ones the master connects,
  :data:`fmu_src.model.signals.CONNECTIONS`) and which are **optional** diagnostics;
* the **sign convention and zero position** of each signal (docs/model.md "Conventions");
* the **capability flags** the master relies on, with the severity of a violation;
* the SI definitions of the contract's units, so a mapping or a checker can convert a
  vendor's units (``deg``, ``kN.m``, ...) to the contract's.

Conventions (docs/model.md): angles from the downward vertical, counter-clockwise
positive; theta1 is the shoulder (arm) angle, theta2 the wrist angle *relative to the
arm*; theta1 = theta2 = 0 is the address posture (arm and club hanging straight down).
Torques are counter-clockwise positive on the joint they drive.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import namedtuple
from pathlib import Path
from types import MappingProxyType

from fmu_src.model import signals
from fmu_src.model.params import BY_NAME as _PARAMS

ContractSignal = namedtuple(
    "ContractSignal", "name causality type unit variability required description convention")
ContractSignal.__doc__ = """One signal of the contract.

name : str          golfrig's name (fmu_src.model.signals)
causality : str     "input" or "output" (as seen from the FMU)
type : str          "Real", "Integer" or "Boolean"
unit : str          golfrig's unit string ("" for Boolean/Integer)
variability : str   "continuous" for Real signals, "discrete" otherwise
required : bool     the master cannot run without it
description : str   from fmu_src.model.signals
convention : str    sign convention and zero position
"""

Capability = namedtuple("Capability", "name fmi2 fmi3 severity meaning")
Capability.__doc__ = """A capability flag of the model description the master relies on.

name : str       short name used in findings
fmi2, fmi3 : str attribute of the CoSimulation element (or "" if not an attribute)
severity : str   "error" (the master cannot use the FMU), "warning" or "info"
meaning : str    what the master does with it
"""

#: Sign convention and zero position of each signal, keyed by golfrig's name.
#: Keys are checked against fmu_src.model.signals at import (a typo raises at once).
_CONVENTIONS = MappingProxyType({
    "tau1": "counter-clockwise positive on the arm; 0 = no command",
    "tau2": "counter-clockwise positive on the club, relative to the arm; 0 = no command",
    "theta1": "from the downward vertical, counter-clockwise positive; "
              "0 = arm hanging straight down (address posture)",
    "theta2": "club relative to the arm, counter-clockwise positive; "
              "0 = club in line with the arm (address posture)",
    "dtheta1": "d theta1/dt, counter-clockwise positive",
    "dtheta2": "d theta2/dt (relative rate), counter-clockwise positive",
    "tau_st": "counter-clockwise positive on the club; 0 inside the free range +-120 deg",
    "v_head": "magnitude, >= 0",
    "v_head_x": "horizontal, positive in the downswing direction at impact",
    "tau1_applied": "as tau1, after the actuator limit",
    "tau2_applied": "as tau2, after the actuator limit",
    "saturated": "true when an actuator clipped its command in the last step",
    "theta": "pseudo-link angle (eq. 5) from the downward vertical, counter-clockwise "
             "positive; impact when it crosses 0 upward",
    "dtheta": "d theta/dt",
    "E": "pseudo energy (eq. 14), >= 0",
    "E_star": "target pseudo energy (eq. 10 / 17)",
    "phase": "0 before impact, 1 after",
    "comp_active": "true while the compensation (22) moves wrist torque to the shoulder",
    "tau2_over": "wrist torque moved to the shoulder (22), counter-clockwise positive",
})
_ALL_SIGNALS = {s.name for s in signals.PLANT_INPUTS + signals.PLANT_OUTPUTS
                + signals.CONTROLLER_OUTPUTS}
if set(_CONVENTIONS) != _ALL_SIGNALS:  # pragma: no cover - guards edits of fmu_src.model.signals
    raise ImportError(f"rigs.plants.contract conventions out of step with fmu_src.model.signals: "
                      f"{sorted(set(_CONVENTIONS) ^ _ALL_SIGNALS)}")


def _connected(role: str) -> frozenset:
    """Signal names of ``role`` that appear in fmu_src.model.signals.CONNECTIONS."""
    return frozenset(name for end in signals.CONNECTIONS for fmu, name in end if fmu == role)


def _make(sig, causality: str, required: frozenset) -> ContractSignal:
    return ContractSignal(sig.name, causality, sig.type, sig.unit,
                          "continuous" if sig.type == "Real" else "discrete",
                          sig.name in required, sig.description, _CONVENTIONS[sig.name])


def _role(inputs, outputs, role: str) -> tuple:
    req = _connected(role)
    return (tuple(_make(s, "input", req) for s in inputs)
            + tuple(_make(s, "output", req) for s in outputs))


#: The plant contract: inputs tau1, tau2; required outputs theta1..dtheta2; optional rest.
PLANT = _role(signals.PLANT_INPUTS, signals.PLANT_OUTPUTS, "plant")
#: The controller contract: inputs theta1..dtheta2; required outputs tau1, tau2.
CONTROLLER = _role(signals.CONTROLLER_INPUTS, signals.CONTROLLER_OUTPUTS, "controller")
ROLES = MappingProxyType({"plant": PLANT, "controller": CONTROLLER})


def contract(role: str = "plant") -> tuple:
    """The contract signals of ``role`` ("plant" or "controller")."""
    try:
        return ROLES[role]
    except KeyError:
        raise ValueError(f"role = {role!r}; allowed: {sorted(ROLES)}") from None


def signal(name: str, role: str = "plant") -> ContractSignal:
    """The contract signal ``name`` of ``role``; ``KeyError`` naming the known ones."""
    for s in contract(role):
        if s.name == name:
            return s
    raise KeyError(f"{name!r} is not a {role} contract signal; known: "
                   f"{', '.join(s.name for s in contract(role))}")


def required(role: str = "plant", causality: str | None = None) -> tuple:
    """The required signals of ``role``, optionally only ``causality`` ones."""
    return tuple(s for s in contract(role) if s.required
                 and (causality is None or s.causality == causality))


#: Where the plant starts (the address posture and the push of model R8), from
#: golfrig's plant-setup table. A swapped plant must start in the same state; its mapping
#: binds the vendor's initial-state parameters accordingly.
START_STATE = MappingProxyType(
    {n: _PARAMS[n + "_0"].default for n in ("theta1", "theta2", "dtheta1", "dtheta2")})

#: Capability flags the master relies on.
CAPABILITIES = (
    Capability("co-simulation", "", "", "error",
               "the model description has a CoSimulation element: the master steps "
               "co-simulation FMUs only (FMI 2.0 or 3.0)"),
    Capability("binary", "", "", "error",
               "a binary for this platform (binaries/linux64 for FMI 2.0, "
               "binaries/x86_64-linux for FMI 3.0)"),
    Capability("variable step", "canHandleVariableCommunicationStepSize",
               "canHandleVariableCommunicationStepSize", "info",
               "if false the master steps at one constant h that is a whole multiple of "
               "DefaultExperiment stepSize (FMI 3.0: fixedInternalStepSize); a master step "
               "h that is not such a multiple is an error"),
    Capability("execution tool", "needsExecutionTool", "needsExecutionTool", "info",
               "true for pythonfmu FMUs (they need a Python with their imports): the master "
               "runs them in-process; it cannot start any other external tool"),
    Capability("one instance", "canBeInstantiatedOnlyOncePerProcess",
               "canBeInstantiatedOnlyOncePerProcess", "info",
               "if true, runs in one process must not overlap (the master instantiates the "
               "plant once per run)"),
    Capability("FMU state", "canGetAndSetFMUstate", "canGetAndSetFMUState", "info",
               "not needed: the master never rolls back; reported for information"),
    Capability("event mode", "", "hasEventMode", "info",
               "FMI 3.0: the master instantiates with eventModeUsed = false"),
)

# ----------------------------------------------------------------------------- units

BaseUnit = namedtuple("BaseUnit", "kg m s A K mol cd rad factor offset",
                      defaults=(0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0.0))
BaseUnit.__doc__ = """SI exponents and ``value_SI = factor * value + offset`` (FMI/SSP BaseUnit)."""

_DEG = math.pi / 180.0

#: SI definitions of the contract's units and of common vendor spellings. Used when neither
#: the model description nor the mapping defines a unit.
KNOWN_UNITS = MappingProxyType({
    "": BaseUnit(), "1": BaseUnit(),
    "rad": BaseUnit(rad=1), "deg": BaseUnit(rad=1, factor=_DEG),
    "mrad": BaseUnit(rad=1, factor=1e-3), "rev": BaseUnit(rad=1, factor=2 * math.pi),
    "rad/s": BaseUnit(rad=1, s=-1), "deg/s": BaseUnit(rad=1, s=-1, factor=_DEG),
    "rpm": BaseUnit(rad=1, s=-1, factor=2 * math.pi / 60.0),
    "N.m": BaseUnit(kg=1, m=2, s=-2), "Nm": BaseUnit(kg=1, m=2, s=-2),
    "N*m": BaseUnit(kg=1, m=2, s=-2), "kN.m": BaseUnit(kg=1, m=2, s=-2, factor=1e3),
    "mN.m": BaseUnit(kg=1, m=2, s=-2, factor=1e-3),
    "m/s": BaseUnit(m=1, s=-1), "km/h": BaseUnit(m=1, s=-1, factor=1 / 3.6),
    "m": BaseUnit(m=1), "s": BaseUnit(s=1),
})


class UnitError(ValueError):
    """Two units of different dimension, or a unit golfrig does not know."""


def dimension(u: BaseUnit) -> tuple:
    """The SI exponents of ``u`` (kg, m, s, A, K, mol, cd, rad)."""
    return tuple(u[:8])


def conversion(src: BaseUnit, dst: BaseUnit) -> tuple[float, float]:
    """``(a, b)`` with ``value_dst = a * value_src + b``; ``UnitError`` if the dimensions differ.

    Angles count as a dimension (``rad`` exponent) as in FMI and SSP, so ``deg`` converts to
    ``rad`` but ``rad/s`` does not convert to ``rad``.
    """
    if dimension(src) != dimension(dst):
        raise UnitError(f"dimensions differ: {dimension(src)} vs {dimension(dst)} "
                        f"(kg, m, s, A, K, mol, cd, rad)")
    a = src.factor / dst.factor
    return a, (src.offset - dst.offset) / dst.factor


# ----------------------------------------------------------------------------- docs

BEGIN = ("<!-- BEGIN GENERATED by `python -m rigs.plants.contract --write docs/plant-contract.md`"
         " -->")
END = "<!-- END GENERATED -->"


def _table(rows) -> list[str]:
    out = ["| signal | causality | type | unit | required | convention |",
           "|---|---|---|---|---|---|"]
    for s in rows:
        out.append(f"| `{s.name}` | {s.causality} | {s.type} | {s.unit or '-'} | "
                   f"{'yes' if s.required else 'optional'} | {s.convention} |")
    return out


def render_markdown() -> str:
    """The generated part of docs/plant-contract.md (tables of this module's data)."""
    lines = [BEGIN, "", "### Plant signals", ""] + _table(PLANT)
    lines += ["", "### Controller signals", ""] + _table(CONTROLLER)
    lines += ["", "### Start state of the plant", "",
              "| signal | value | unit |", "|---|---|---|"]
    for name, value in START_STATE.items():
        lines.append(f"| `{name}` | {value:g} | {signal(name).unit} |")
    lines += ["", "### Capability flags", "", "| capability | FMI 2.0 | FMI 3.0 | severity | "
              "what the master does |", "|---|---|---|---|---|"]
    for c in CAPABILITIES:
        lines.append(f"| {c.name} | {c.fmi2 or '-'} | {c.fmi3 or '-'} | {c.severity} | "
                     f"{c.meaning} |")
    return "\n".join(lines + ["", END])


def write_markdown(path) -> None:
    """Replace the generated block of ``path`` (BEGIN ... END) by :func:`render_markdown`."""
    path = Path(path)
    text = path.read_text()
    i, j = text.find(BEGIN), text.find(END)
    if i < 0 or j < i:
        raise ValueError(f"{path}: no generated block ({BEGIN!r} ... {END!r})")
    path.write_text(text[:i] + render_markdown() + text[j + len(END):])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rigs.plants.contract",
                                 description="print (or write) the contract tables")
    ap.add_argument("--write", metavar="MD", help="refresh the generated block of this file")
    args = ap.parse_args(argv)
    if args.write:
        write_markdown(args.write)
    else:
        print(render_markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
