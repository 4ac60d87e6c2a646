"""An FMU's variables as the plant checker reads them (fmpy's model description).

The FMI type family of a variable (:func:`fmi_kind`), its unit (:func:`unit_of`), the FMU's
unit definitions (:func:`unit_defs`) and the conversion between two units
(:func:`unit_conversion`, via :mod:`rigs.plants.contract`), and how well a variable's name
fits a joint of the contract (:func:`joint_score`, from :data:`JOINT_WORDS`).
"""

from __future__ import annotations

import re

from rigs.plants import contract as C


def fmi_kind(fmi_type: str) -> str:
    """The contract type family of an FMI 2.0/3.0 type name: Real, Integer or as is."""
    if fmi_type in ("Real", "Float64", "Float32"):
        return "Real"
    if fmi_type in ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                    "UInt64", "Enumeration"):
        return "Integer"
    return fmi_type


def unit_of(v) -> str | None:
    """A model variable's unit: its own, else its declared type's (None if neither)."""
    if v.unit:
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) if dt is not None else None


def unit_defs(md) -> dict:
    """The model description's UnitDefinitions as ``{name: contract.BaseUnit}``."""
    out = {}
    for u in md.unitDefinitions or ():
        b = u.baseUnit
        if b is None:
            out[u.name] = C.BaseUnit()
        else:
            out[u.name] = C.BaseUnit(b.kg, b.m, b.s, b.A, b.K, b.mol, b.cd, b.rad,
                                     float(b.factor), float(b.offset))
    return out


def _define(unit, defs):
    if unit is None:
        return None
    return defs.get(unit) or C.KNOWN_UNITS.get(unit)


def unit_conversion(src, dst, defs):
    """(a, b) converting ``src`` to ``dst`` or None if unknown; UnitError if incompatible."""
    a, b = _define(src, defs), _define(dst, defs)
    if a is None or b is None:
        return None
    return C.conversion(a, b)


JOINT_WORDS = {"1": ("shoulder", "arm", "joint1", "q1", "j1", "upper", "link1"),
                "2": ("wrist", "club", "hand", "joint2", "q2", "j2", "lower", "link2")}


def _joint(name: str) -> str | None:
    m = re.search(r"([12])$", name)
    return m.group(1) if m else None


def joint_score(contract_name: str, var_name: str) -> int:
    """How well ``var_name`` names the joint of ``contract_name`` (+2 its joint words or
    digit, -2 the other joint's words; 0 for a signal of no joint)."""
    j = _joint(contract_name)
    low = var_name.lower()
    score = 0
    if j is not None:
        if any(w in low for w in JOINT_WORDS[j]) or low.endswith(j):
            score += 2
        other = "2" if j == "1" else "1"
        if any(w in low for w in JOINT_WORDS[other]):
            score -= 2
    return score


def fmt_factor(x: float) -> str:
    """A mapping factor or offset as the checker prints it."""
    return f"{x:.6g}"
