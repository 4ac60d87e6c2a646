"""The static part of the plant check: the FMU's model description against the contract.

:func:`check_capabilities`: FMI version, co-simulation, a binary for this platform, fixed
steps, the capability flags the master relies on. :func:`check_signals`: every contract
signal present (through the mapping, if any) with the right causality, type, variability
and unit (the mapping's factor must match the unit conversion), candidates for a missing
one, vendor inputs nobody drives, and the parameters the mapping binds. Each adds
:class:`rigs.plants.check_report.Finding` s to a report.
"""

from __future__ import annotations

import math

from rigs.plants import contract as C
from rigs.plants.check_report import Report
from rigs.plants.fmu_variables import (
    fmi_kind,
    fmt_factor,
    joint_score,
    unit_conversion,
    unit_defs,
    unit_of,
)
from rigs.plants.mapping import Link, Mapping


def _severity(capability: str) -> str:
    """Severity of a capability finding, from the contract's table."""
    return next(c.severity for c in C.CAPABILITIES if c.name == capability)


def check_capabilities(rep: Report, md, zf_names, h: float):
    cs = md.coSimulation
    fmi3 = md.fmiVersion.startswith("3")
    if md.fmiVersion not in ("2.0", "3.0") and not md.fmiVersion.startswith("3.0"):
        rep.add("error", "co-simulation", f"FMI version {md.fmiVersion}: the master imports "
                "FMI 2.0 and 3.0 only", "export the plant as an FMI 2.0 or 3.0 FMU")
    if cs is None:
        rep.add("error", "co-simulation", "no CoSimulation element: this is a Model Exchange "
                "FMU, the master steps co-simulation FMUs only",
                "export a co-simulation FMU (with its own solver), or wrap this one")
        return None
    import fmpy

    plat = fmpy.platform_tuple if fmi3 else fmpy.platform
    lib = f"binaries/{plat}/{cs.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if lib not in zf_names:
        found = sorted({n.split("/")[1] for n in zf_names
                        if n.startswith("binaries/") and n.count("/") >= 2})
        has_src = any(n.startswith("sources/") for n in zf_names)
        rep.add("error", "binary", f"no {lib} in the FMU (binaries for: "
                f"{', '.join(found) or 'none'})",
                "ship a binary for this platform" + (" or compile the sources with "
                                                     "`fmpy compile`" if has_src else ""))
    variable = getattr(cs, "canHandleVariableCommunicationStepSize", True)
    de = md.defaultExperiment
    fixed = None
    if not variable:
        step = float(de.stepSize) if de is not None and de.stepSize else None
        internal = getattr(cs, "fixedInternalStepSize", None) if fmi3 else None
        fixed = step if step else (float(internal) if internal else None)
        if fixed is None:
            rep.add("warning", "variable step", "canHandleVariableCommunicationStepSize = "
                    "false but no DefaultExperiment stepSize: the master cannot know the "
                    f"step this FMU needs and will step it at h = {h:g} s",
                    "add <DefaultExperiment stepSize=...> to the model description")
        else:
            ratio = h / fixed
            n = round(ratio)
            if n < 1 or abs(ratio - n) > 1e-9:
                rep.add("error", "variable step", f"fixed-step FMU (stepSize = {fixed:g} s): "
                        f"the master step h = {h:g} s is not a whole multiple of it",
                        f"run with h = n * {fixed:g} s (golfrig swing --h, check-plant --step)")
            else:
                rep.add("info", "variable step", f"fixed-step FMU: stepSize = {fixed:g} s; "
                        f"the master calls doStep {n} time(s) per macro step h = {h:g} s")
    if getattr(cs, "needsExecutionTool", False):
        rep.add(_severity("execution tool"), "execution tool",
                "needsExecutionTool = true (e.g. a pythonfmu FMU needs a Python interpreter "
                "with its imports): golfrig's master runs it in-process; other importers "
                "may not")
    if getattr(cs, "canBeInstantiatedOnlyOncePerProcess", False):
        rep.add(_severity("one instance"), "one instance",
                "canBeInstantiatedOnlyOncePerProcess = true: runs in one process must not "
                "overlap")
    state = getattr(cs, "canGetAndSetFMUState" if fmi3 else "canGetAndSetFMUstate", False)
    rep.add(_severity("FMU state"), "FMU state",
            f"canGetAndSetFMUstate = {str(bool(state)).lower()} (not needed: the master "
            "never rolls back)")
    if fmi3 and getattr(cs, "hasEventMode", False):
        rep.add(_severity("event mode"), "event mode",
                "hasEventMode = true: the master instantiates with eventModeUsed = false")
    return fixed


def _candidates(s, variables, defs, used):
    out = []
    for v in variables:
        if v.causality != s.causality or fmi_kind(v.type) != s.type or v.name in used:
            continue
        conv = None
        if s.type == "Real":
            try:
                conv = (unit_conversion(unit_of(v), s.unit, defs) if s.causality == "output"
                        else unit_conversion(s.unit, unit_of(v), defs))
            except C.UnitError:
                continue  # another dimension
        out.append((joint_score(s.name, v.name) + (1 if conv is not None else 0), v, conv))
    if not out:
        return []
    best = max(o[0] for o in out)
    return [o for o in out if o[0] == best]


def check_signals(rep: Report, md, m: Mapping | None):
    defs = unit_defs(md)
    variables = [v for v in md.modelVariables]
    by_name = {v.name: v for v in variables}
    used = set()
    resolved = {}
    for s in C.PLANT:
        link = (m.link(s.name) if m is not None else None) or Link(s.name, 1.0, 0.0)
        v = by_name.get(link.name)
        where = (f" (mapping line {m.lines[s.name]})" if m is not None and s.name in m.lines
                 else "")
        if v is None:
            if not s.required:
                rep.add("info", s.name, f"optional {s.causality} not provided (no variable "
                        f"'{link.name}'): the master derives or omits it")
                continue
            cands = _candidates(s, variables, defs, used)
            text = (f"the mapping names '{link.name}'{where}, which the FMU does not have"
                    if m is not None and m.link(s.name) else f"no {s.causality} named "
                    f"'{s.name}'")
            if len(cands) == 1:
                _, cv, conv = cands[0]
                unit = unit_of(cv) or "no unit"
                factor = (f" with factor {fmt_factor(conv[0])}" if conv and conv[0] != 1.0
                          else "")
                arrow = "<-" if s.causality == "output" else "->"
                fix = (f"found '{cv.name}' [{unit}]? map it{factor}: {s.name} {arrow} "
                       f"'{cv.name}'; then check its sign and zero with --probe")
            elif cands:
                fix = ("candidates: " + ", ".join(f"'{c[1].name}' [{unit_of(c[1]) or '-'}]"
                                                 for c in cands[:6])
                       + f"; map one of them to {s.name} in an .ssd mapping")
            else:
                fix = (f"the FMU has no {s.type} {s.causality} of a compatible unit: "
                       f"it cannot provide {s.name} [{s.unit}]")
            rep.add("error", s.name, text, fix)
            continue
        used.add(v.name)
        sev = "error" if s.required else "warning"
        ok = True
        if v.causality != s.causality:
            rep.add(sev, s.name, f"'{v.name}' has causality {v.causality}; the contract needs "
                    f"an {s.causality}{where}", f"map {s.name} to an {s.causality} variable")
            ok = False
        kind = fmi_kind(v.type)
        if kind != s.type:
            if s.type == "Boolean" and kind == "Integer":
                rep.add("warning", s.name, f"'{v.name}' is {v.type}; the contract signal is "
                        "Boolean: the master reads it as 0/1")
            else:
                rep.add(sev, s.name, f"'{v.name}' is {v.type}; the contract signal is "
                        f"{s.type}{where}", f"map {s.name} to a {s.type} variable")
                ok = False
        if v.variability in ("constant", "fixed", "tunable"):
            rep.add(sev, s.name, f"'{v.name}' has variability {v.variability}; a signal must "
                    "change in time (continuous or discrete)", "map a time-varying variable")
            ok = False
        if ok and s.type == "Real":
            _unit_check(rep, s, v, link, m, defs, where)
        if ok:
            resolved[s.name] = (v, link)
    # vendor variables nobody uses
    extra_out = [v.name for v in variables if v.causality == "output" and v.name not in used]
    for v in variables:
        if v.causality == "input" and v.name not in used:
            rep.add("warning", v.name, f"input not driven by the master: it stays at its start "
                    f"value {v.start if v.start is not None else '(none)'}",
                    "connect it in the mapping, or confirm its start value is right")
    if extra_out:
        rep.add("info", "", f"outputs outside the contract (not read): {', '.join(extra_out)}")
    if m is not None:
        _parameters(rep, m, by_name)
    return resolved


def _unit_check(rep, s, v, link, m, defs, where):
    vu = unit_of(v)
    if m is not None and link.name in m.vendor_units and vu and m.vendor_units[link.name] != vu:
        rep.add("error", s.name, f"the mapping declares unit '{m.vendor_units[link.name]}' for "
                f"'{v.name}', the FMU says '{vu}'{where}",
                "declare the FMU's unit on the component connector")
    if m is not None and s.name in m.unit_unresolved and vu and vu != s.unit:
        rep.add("error", s.name, f"'{v.name}' is in [{vu}] but its connector declares no unit "
                f"and suppressUnitConversion is not set{where}: an SSP tool converts "
                f"{vu} -> {s.unit} by itself, golfrig applies only the LinearTransformation",
                "add suppressUnitConversion=\"true\" to the connection (golfrig's reading), or "
                "declare the unit on both connectors and drop the conversion from the factor")
    if vu is None:
        rep.add("warning", s.name, f"'{v.name}' declares no unit: the factor "
                f"{fmt_factor(link.scale)} cannot be checked statically",
                "declare units in the model description, and run --probe")
        return
    try:
        conv = (unit_conversion(vu, s.unit, defs) if s.causality == "output"
                else unit_conversion(s.unit, vu, defs))
    except C.UnitError as e:
        rep.add("error", s.name, f"'{v.name}' is in [{vu}], which cannot carry {s.name} "
                f"[{s.unit}] ({e})", f"map {s.name} to a variable in a unit of {s.unit}")
        return
    if conv is None:
        rep.add("warning", s.name, f"unit '{vu}' of '{v.name}' is not defined: the factor "
                f"{fmt_factor(link.scale)} cannot be checked statically",
                "add it to UnitDefinitions, and run --probe")
        return
    a = conv[0]
    if abs(abs(link.scale) - a) > 1e-4 * a:
        sign = -1.0 if link.scale < 0 else 1.0
        rep.add("error", s.name, f"'{v.name}' is in [{vu}] and the link scales by "
                f"{fmt_factor(link.scale)}; {vu} -> {s.unit} needs a factor of "
                f"{fmt_factor(a)}{where}",
                f"map it with factor {fmt_factor(sign * a)} (sign kept; check it with --probe)")


def _parameters(rep, m: Mapping, by_name):
    for name, value in m.parameters.items():
        v = by_name.get(name)
        if v is None:
            rep.add("error", name, "the mapping binds a parameter the FMU does not have",
                    "use a variable name from the FMU's model description")
            continue
        if v.causality not in ("parameter", "input"):
            rep.add("error", name, f"the mapping binds it but its causality is {v.causality}",
                    "bind parameters (or input start values) only")
            continue
        kind = fmi_kind(v.type)
        good = ((kind == "Real" and isinstance(value, (int, float))
                 and not isinstance(value, bool))
                or (kind == "Integer" and isinstance(value, int) and not isinstance(value, bool))
                or (kind == "Boolean" and isinstance(value, bool))
                or (kind == "String" and isinstance(value, str)))
        if not good:
            rep.add("error", name, f"bound to {value!r} ({type(value).__name__}) but it is "
                    f"{v.type}", f"bind an ssv:{kind} value")
            continue
        lo = float(v.min) if v.min is not None else -math.inf
        hi = float(v.max) if v.max is not None else math.inf
        if kind in ("Real", "Integer") and not (lo <= value <= hi):
            rep.add("error", name, f"bound to {value!r}, outside its range [{lo:g}, {hi:g}]",
                    "bind a value inside the declared min/max")
        pu, vu = m.parameter_units.get(name), unit_of(v)
        if pu is not None and vu is not None and pu != vu:
            rep.add("warning", name, f"bound in [{pu}] but the FMU variable is in [{vu}]: "
                    "golfrig does not convert parameter values",
                    f"give the value in {vu}")
