"""``golfrig check-plant``: can this FMU replace golfrig's plant, and if not, what to change.

:func:`check_plant` reads the FMU's model description (fmpy, FMI 2.0 and 3.0) and checks
it against the plant contract (:mod:`rigs.plants.contract`) through an optional mapping
(:mod:`rigs.plants.mapping`): every required signal present with the right causality, type,
variability and unit (the mapping's factor must match the unit conversion), optional
signals, vendor inputs nobody drives, bound parameters, and the capability flags the
master relies on. Each finding has a severity and a suggested fix.

With ``probe=True`` it also runs the FMU open loop (through :class:`rigs.cosim.master.Slave`,
the master's own FMU wrapper) and compares it with golfrig's plant dynamics
(:func:`fmu_src.model.integrate.rk4` with :func:`fmu_src.model.params.plant_params` defaults,
started from the state the FMU reports):

* the start posture against golfrig's address posture (zero-position mismatch),
* the response to torque pulses, +2 N.m for 50 ms on the shoulder, then on the wrist,
  each run 100 ms, minus the zero-torque run. For each pulse j and output i the ratio
  ``r_ji`` = (vendor response, least squares) / (golfrig response) should be 1. The
  ratios are explained as one factor per input and one per output (``r_ji = s_j c_i``,
  the explanation with the fewest factors away from 1); a factor of -1 is a sign flip,
  57.3 or 1000 a unit error, each with the corrected mapping factor.

Tolerances: a ratio within 5 % of 1 agrees (the same model with the same RK4 agrees to
~1e-9; 5 % leaves room for a vendor's slightly different, identified parameters); a
positive factor within [0.5, 2] is reported as "parameters differ" (warning); anything
else is an error. The start posture must match to 1e-3 rad.

Exit status of the command: 0 no errors (warnings allowed unless ``--strict``), 1 errors
found, 2 usage or file errors (unreadable FMU or mapping).
"""

from __future__ import annotations

import math
import re
import zipfile
from collections import namedtuple
from dataclasses import dataclass, field
from pathlib import Path

from rigs.plants import contract as C
from rigs.plants.mapping import Link, Mapping, MappingError, load_mapping

Finding = namedtuple("Finding", "severity signal message fix")
Finding.__doc__ = """One result of the check.

severity : str  "error" (the master cannot use it as is), "warning" or "info"
signal : str    the contract signal, capability or variable concerned ("" if general)
message : str   what was found
fix : str       the suggested change ("" if none)
"""

SEVERITIES = ("error", "warning", "info")

#: Probe set-up: pulse torque [N.m], pulse length [s], run length [s].
PULSE_TORQUE, PULSE_TIME, PROBE_TIME = 2.0, 0.05, 0.1
#: Agreement of a response ratio with 1, and the "parameters differ" band.
RATIO_TOL, PARAM_BAND = 0.05, (0.5, 2.0)
#: Start posture tolerance [rad] and start rate tolerance [rad/s].
POSTURE_TOL, RATE_TOL = 1e-3, 1e-4


class PlantFileError(RuntimeError):
    """The FMU cannot be read at all (exit status 2)."""


@dataclass
class Report:
    """Findings of :func:`check_plant` and, with the probe, the measured ratios."""

    fmu: str
    mapping: str | None = None
    fmi_version: str = ""
    findings: list = field(default_factory=list)
    probe: dict | None = None   # ratios {(pulse, output): r}, factors, start state

    def add(self, severity, signal, message, fix=""):
        self.findings.append(Finding(severity, signal, message, fix))

    def of(self, severity) -> list:
        return [f for f in self.findings if f.severity == severity]

    @property
    def ok(self) -> bool:
        """No errors."""
        return not self.of("error")

    def exit_status(self, strict: bool = False) -> int:
        """0 clean, 1 errors (or warnings with ``strict``)."""
        return 1 if (self.of("error") or (strict and self.of("warning"))) else 0

    def format(self, show_info: bool = True) -> str:
        head = f"golfrig check-plant {self.fmu}"
        head += f" (FMI {self.fmi_version})" if self.fmi_version else ""
        head += f" with mapping {self.mapping}" if self.mapping else " (no mapping: golfrig names)"
        lines = [head]
        order = {s: i for i, s in enumerate(SEVERITIES)}
        for f in sorted(self.findings, key=lambda f: order[f.severity]):
            if f.severity == "info" and not show_info:
                continue
            tag = f"{f.signal}: " if f.signal else ""
            lines.append(f"{f.severity.upper():8s}{tag}{f.message}")
            if f.fix:
                lines.append(f"{'':8s}fix: {f.fix}")
        n = {s: len(self.of(s)) for s in SEVERITIES}
        lines.append(f"{n['error']} error(s), {n['warning']} warning(s), {n['info']} info")
        return "\n".join(lines)


# ----------------------------------------------------------------------------- helpers

def _kind(fmi_type: str) -> str:
    if fmi_type in ("Real", "Float64", "Float32"):
        return "Real"
    if fmi_type in ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                    "UInt64", "Enumeration"):
        return "Integer"
    return fmi_type


def _unit_of(v) -> str | None:
    if v.unit:
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) if dt is not None else None


def _unit_defs(md) -> dict:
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


def _conv(src, dst, defs):
    """(a, b) converting ``src`` to ``dst`` or None if unknown; UnitError if incompatible."""
    a, b = _define(src, defs), _define(dst, defs)
    if a is None or b is None:
        return None
    return C.conversion(a, b)


_JOINT_WORDS = {"1": ("shoulder", "arm", "joint1", "q1", "j1", "upper", "link1"),
                "2": ("wrist", "club", "hand", "joint2", "q2", "j2", "lower", "link2")}


def _joint(name: str) -> str | None:
    m = re.search(r"([12])$", name)
    return m.group(1) if m else None


def _score(contract_name: str, var_name: str) -> int:
    j = _joint(contract_name)
    low = var_name.lower()
    score = 0
    if j is not None:
        if any(w in low for w in _JOINT_WORDS[j]) or low.endswith(j):
            score += 2
        other = "2" if j == "1" else "1"
        if any(w in low for w in _JOINT_WORDS[other]):
            score -= 2
    return score


def _fmt_factor(x: float) -> str:
    return f"{x:.6g}"


# ----------------------------------------------------------------------------- static

def _severity(capability: str) -> str:
    """Severity of a capability finding, from the contract's table."""
    return next(c.severity for c in C.CAPABILITIES if c.name == capability)


def _capabilities(rep: Report, md, zf_names, h: float):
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
        if v.causality != s.causality or _kind(v.type) != s.type or v.name in used:
            continue
        conv = None
        if s.type == "Real":
            try:
                conv = (_conv(_unit_of(v), s.unit, defs) if s.causality == "output"
                        else _conv(s.unit, _unit_of(v), defs))
            except C.UnitError:
                continue  # another dimension
        out.append((_score(s.name, v.name) + (1 if conv is not None else 0), v, conv))
    if not out:
        return []
    best = max(o[0] for o in out)
    return [o for o in out if o[0] == best]


def _signals(rep: Report, md, m: Mapping | None):
    defs = _unit_defs(md)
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
                unit = _unit_of(cv) or "no unit"
                factor = (f" with factor {_fmt_factor(conv[0])}" if conv and conv[0] != 1.0
                          else "")
                arrow = "<-" if s.causality == "output" else "->"
                fix = (f"found '{cv.name}' [{unit}]? map it{factor}: {s.name} {arrow} "
                       f"'{cv.name}'; then check its sign and zero with --probe")
            elif cands:
                fix = ("candidates: " + ", ".join(f"'{c[1].name}' [{_unit_of(c[1]) or '-'}]"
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
        kind = _kind(v.type)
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
    vu = _unit_of(v)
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
                f"{_fmt_factor(link.scale)} cannot be checked statically",
                "declare units in the model description, and run --probe")
        return
    try:
        conv = (_conv(vu, s.unit, defs) if s.causality == "output" else _conv(s.unit, vu, defs))
    except C.UnitError as e:
        rep.add("error", s.name, f"'{v.name}' is in [{vu}], which cannot carry {s.name} "
                f"[{s.unit}] ({e})", f"map {s.name} to a variable in a unit of {s.unit}")
        return
    if conv is None:
        rep.add("warning", s.name, f"unit '{vu}' of '{v.name}' is not defined: the factor "
                f"{_fmt_factor(link.scale)} cannot be checked statically",
                "add it to UnitDefinitions, and run --probe")
        return
    a = conv[0]
    if abs(abs(link.scale) - a) > 1e-4 * a:
        sign = -1.0 if link.scale < 0 else 1.0
        rep.add("error", s.name, f"'{v.name}' is in [{vu}] and the link scales by "
                f"{_fmt_factor(link.scale)}; {vu} -> {s.unit} needs a factor of "
                f"{_fmt_factor(a)}{where}",
                f"map it with factor {_fmt_factor(sign * a)} (sign kept; check it with --probe)")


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
        kind = _kind(v.type)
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
        pu, vu = m.parameter_units.get(name), _unit_of(v)
        if pu is not None and vu is not None and pu != vu:
            rep.add("warning", name, f"bound in [{pu}] but the FMU variable is in [{vu}]: "
                    "golfrig does not convert parameter values",
                    f"give the value in {vu}")


# ----------------------------------------------------------------------------- probe

def _vendor_runs(fmu_path, m, resolved, h, log):
    """Three open-loop runs of the FMU through the mapping: base, shoulder, wrist pulse."""
    from rigs.cosim.slave import Slave

    n_total = round(PROBE_TIME / h)
    n_pulse = round(PULSE_TIME / h)
    outs = [s.name for s in C.required("plant", "output")]
    outs += [n for n in ("tau1_applied", "tau2_applied") if n in resolved]
    runs = {}
    for case, tau in (("base", (0.0, 0.0)), ("tau1", (PULSE_TORQUE, 0.0)),
                      ("tau2", (0.0, PULSE_TORQUE))):
        slave = None
        try:
            slave = Slave(fmu_path, "plant", log, logging_on=True)
            for name, value in (m.parameters.items() if m is not None else ()):
                slave.set(name, value)
            get = slave.getter([resolved[n][0].name for n in outs])
            lin = [resolved[n][1] for n in outs]
            ins = [resolved["tau1"][1], resolved["tau2"][1]]
            put = slave.setter([ln.name for ln in ins])
            slave.initialize(0.0, PROBE_TIME)
            rows = []
            for k in range(n_total + 1):
                raw = get()
                rows.append(tuple(ln.scale * x + ln.offset for ln, x in zip(lin, raw)))
                if k == n_total:
                    break
                t1, t2 = tau if k < n_pulse else (0.0, 0.0)
                put([ins[0].scale * t1 + ins[0].offset, ins[1].scale * t2 + ins[1].offset])
                slave.do_step(k * h, h)
            runs[case] = rows
        except Exception as exc:  # noqa: BLE001 - an FMU failure is a finding
            if slave is not None:
                slave.failed(exc)  # freed unless fatal (FMI 2.0), never stepped again
            msg = [ln for ln in log if " ERROR " in ln or " FATAL " in ln or " DISCARD " in ln]
            raise RuntimeError(f"{case} run: {msg[-1] if msg else exc}") from exc
        finally:
            if slave is not None:
                slave.close()
    return runs


def _golfrig_runs(x0, h, p=None):
    """golfrig's plant (``fmu_src``, parameters ``p``, default light club) from ``x0``."""
    from fmu_src.model.dynamics import saturate
    from fmu_src.model.integrate import rk4, substeps
    from fmu_src.model.params import plant_params, plant_setup

    p = plant_params() if p is None else p
    nsub = substeps(h, plant_setup().h_int_max)
    n_total = round(PROBE_TIME / h)
    n_pulse = round(PULSE_TIME / h)
    runs = {}
    for case, tau in (("base", (0.0, 0.0)), ("tau1", (PULSE_TORQUE, 0.0)),
                      ("tau2", (0.0, PULSE_TORQUE))):
        x = tuple(x0)
        rows = [x]
        for k in range(n_total):
            t1, t2 = tau if k < n_pulse else (0.0, 0.0)
            t1, t2, _ = saturate(t1, t2, p)
            x = rk4(x, t1, t2, p, h, nsub)
            rows.append(x)
        runs[case] = rows
    return runs


def response_ratios(vendor, golfrig) -> dict:
    """``{(pulse, output): (r, residual)}``: least-squares ratio of the vendor's pulse response
    to golfrig's (both minus their zero-torque run) and the relative misfit of ``r``."""
    outs = [s.name for s in C.required("plant", "output")]
    out = {}
    for case in ("tau1", "tau2"):
        for i, name in enumerate(outs):
            dv = [a[i] - b[i] for a, b in zip(vendor[case], vendor["base"])]
            dg = [a[i] - b[i] for a, b in zip(golfrig[case], golfrig["base"])]
            gg = sum(g * g for g in dg)
            if gg < 1e-18:
                continue  # golfrig's plant does not respond: nothing to compare
            r = sum(v * g for v, g in zip(dv, dg)) / gg
            vv = sum(v * v for v in dv)
            res = math.sqrt(sum((v - r * g) ** 2 for v, g in zip(dv, dg)) / vv) if vv else 0.0
            out[(case, name)] = (r, res)
    return out


def explain(ratios: dict) -> tuple[dict, float]:
    """One factor per input pulse and per output with ``r_ji ~ s_j c_i``.

    Tries each factor as the anchor (= 1), solves the others by medians, snaps factors
    within :data:`RATIO_TOL` of 1 to 1 and keeps the solution with the fewest factors
    away from 1. Returns ``(factors, misfit)``, misfit = max relative error of the fit.
    """
    pulses = sorted({k[0] for k in ratios})
    outs = sorted({k[1] for k in ratios})
    r = {k: v[0] for k, v in ratios.items()}

    def median(xs):
        xs = sorted(xs)
        return xs[len(xs) // 2] if len(xs) % 2 else 0.5 * (xs[len(xs) // 2 - 1] + xs[len(xs) // 2])

    best = None
    for anchor in pulses + outs:
        f = {anchor: 1.0}
        if anchor in pulses:
            for o in outs:
                f[o] = r.get((anchor, o), 1.0)
            for p in pulses:
                if p != anchor:
                    f[p] = median([r[(p, o)] / f[o] for o in outs if (p, o) in r and f[o]])
        else:
            for p in pulses:
                f[p] = r.get((p, anchor), 1.0)
            for o in outs:
                if o != anchor:
                    f[o] = median([r[(p, o)] / f[p] for p in pulses if (p, o) in r and f[p]])
        f = {k: (1.0 if abs(v - 1.0) <= RATIO_TOL else v) for k, v in f.items()}
        misfit = max((abs(r[(p, o)] - f[p] * f[o]) / max(abs(r[(p, o)]), 1e-12)
                      for (p, o) in r), default=0.0)
        faults = sum(1 for v in f.values() if v != 1.0)
        key = (misfit > 0.1, faults, misfit)
        if best is None or key < best[0]:
            best = (key, f, misfit)
    return best[1], best[2]


_NAMED = ((180.0 / math.pi, "rad read as deg"), (math.pi / 180.0, "deg read as rad"),
          (1e3, "a factor 1000 (k prefix)"), (1e-3, "a factor 1/1000 (k prefix)"),
          (60.0 / (2 * math.pi), "rad/s read as rpm"), (2 * math.pi / 60.0, "rpm read as rad/s"))


def _describe_factor(f: float) -> str:
    mag = abs(f)
    for ref, text in _NAMED:
        if abs(mag / ref - 1.0) < 0.02:
            return text
    return ""


def _assess(vendor, x0, h, p) -> tuple:
    """(ratios, factors, misfit, key) of the vendor's runs against golfrig's plant ``p``;
    ``key`` orders explanations: fits at all, parameter-like factors, other factors."""
    ratios = response_ratios(vendor, _golfrig_runs(x0, h, p))
    if not ratios:
        return ratios, {}, 0.0, (True, 0, 0)
    if max(abs(v[0] - 1.0) for v in ratios.values()) <= RATIO_TOL:
        return ratios, {}, 0.0, (False, 0, 0)
    factors, misfit = explain(ratios)
    bad = [f for f in factors.values() if f != 1.0]
    param_like = sum(1 for f in bad if PARAM_BAND[0] <= f <= PARAM_BAND[1])
    return ratios, factors, misfit, (misfit > 0.1, param_like, len(bad))


#: Parameters the probe can estimate one at a time (the pulse responses depend on them).
ESTIMATED = ("l1", "l2", "m1", "lc1", "I1", "m2", "lc2", "I2", "d1", "d2")


def _worst(vendor, xg, h, p) -> float:
    """Largest |ratio - 1| of the vendor's pulse responses against golfrig's plant ``p``."""
    ratios = response_ratios(vendor, _golfrig_runs(xg, h, p))
    return max((abs(v[0] - 1.0) for v in ratios.values()), default=math.inf)


def estimate_parameters(vendor, xg, h, ref, names=ESTIMATED) -> list:
    """Single golfrig parameters that, changed alone, make the probe agree with the vendor:
    ``[(name, value, worst ratio error)]``, best first. A golden-section search per
    parameter over [ref/4, 4 ref] (log scale, 24 evaluations, ~0.1 s each parameter)."""
    found = []
    g = (math.sqrt(5.0) - 1.0) / 2.0
    for name in names:
        v0 = getattr(ref, name)
        if not v0 > 0:
            continue

        def f(u, name=name, v0=v0):
            try:
                return _worst(vendor, xg, h, ref._replace(**{name: v0 * math.exp(u)}))
            except (ArithmeticError, ValueError):
                return math.inf

        a, b = -math.log(4.0), math.log(4.0)
        c, d = b - g * (b - a), a + g * (b - a)
        fc, fd = f(c), f(d)
        for _ in range(24):
            if fc < fd:
                b, d, fd = d, c, fc
                c = b - g * (b - a)
                fc = f(c)
            else:
                a, c, fc = c, d, fd
                d = a + g * (b - a)
                fd = f(d)
        u, w = (c, fc) if fc < fd else (d, fd)
        if w <= RATIO_TOL:
            found.append((name, v0 * math.exp(u), w))
    return sorted(found, key=lambda t: t[2])


def _param_diff(a, b) -> list:
    """Names of the plant parameters where ``a`` and ``b`` differ (relative 1e-9)."""
    return [k for k, v in a._asdict().items()
            if abs(getattr(b, k) - v) > 1e-9 * max(abs(v), 1e-300)]


def _fmt_params(p, names) -> str:
    return ", ".join(f"{n} = {getattr(p, n):.6g}" for n in names)


def _start_candidate(by_name, joint: str, link, want: float):
    """A vendor parameter that looks like the initial rate of ``joint`` ("1"/"2"), and the
    vendor value giving golfrig's start rate ``want`` through ``link``."""
    best = None
    for v in by_name.values():
        if v.causality != "parameter" or _kind(v.type) != "Real":
            continue
        low = v.name.lower()
        if not any(w in low for w in ("init", "start", "_0", "initial")):
            continue
        if not any(w in low for w in ("rate", "speed", "vel", "omega", "dtheta", "dq")):
            continue
        score = _score("x" + joint, v.name)
        if score > 0 and (best is None or score > best[0]):
            best = (score, v)
    if best is None:
        return None
    return best[1].name, (want - link.offset) / link.scale


def _applied(rep: Report, m, resolved, vendor, n_state, factors):
    """tau*_applied, if mapped: during a pulse it must read the pulse torque times the
    input's own factor (an input error is reported on the input; after row 0, an applied
    torque arrives with the next output). Factors go to ``rep.probe["applied"]``."""
    j = n_state
    rep.probe["applied"] = {}
    for name, case in (("tau1_applied", "tau1"), ("tau2_applied", "tau2")):
        if name not in resolved:
            continue
        got = vendor[case][1][j] / factors.get(case, 1.0)
        j += 1
        f = got / PULSE_TORQUE
        rep.probe["applied"][name] = f
        if abs(f - 1.0) <= RATIO_TOL:
            continue
        link = resolved[name][1]
        line = f" (mapping line {m.lines[name]})" if m is not None and name in m.lines else ""
        if abs(f) < 1e-12:
            rep.add("error", name, f"reads {got:g} N.m while the plant applies a "
                    f"{PULSE_TORQUE:g} N.m {case} pulse", f"map {name} to the torque the "
                    "plant applied, or leave it out (the master then reports the command)")
        elif f < 0 and abs(abs(f) - 1.0) <= RATIO_TOL:
            rep.add("error", name, f"sign flip: reads {got:.6g} N.m during a +{PULSE_TORQUE:g}"
                    f" N.m {case} pulse", f"negate the factor of the {name} connection{line}: "
                    f"{_fmt_factor(-link.scale)}")
        else:
            rep.add("error", name, f"reads {got:.6g} N.m during a {PULSE_TORQUE:g} N.m {case} "
                    f"pulse ({f:.4g} x)", f"set the factor of the {name} connection{line} to "
                    f"{_fmt_factor(link.scale / f)}")


def _probe(rep: Report, fmu_path, m, resolved, h, reference=None, ref_text="",
           by_name=None):
    from fmu_src.model.params import plant_params

    log: list = []
    try:
        vendor = _vendor_runs(fmu_path, m, resolved, h, log)
    except Exception as exc:  # noqa: BLE001
        rep.add("error", "probe", f"the FMU failed during the open-loop probe: {exc}",
                "run it alone with logging on (fmpy simulate) to see why")
        return
    if not all(math.isfinite(x) for rows in vendor.values() for row in rows for x in row):
        rep.add("error", "probe", "the FMU's mapped outputs are not finite during the probe")
        return
    outs = [s.name for s in C.required("plant", "output")]
    full = vendor
    vendor = {k: [row[:len(outs)] for row in rows] for k, rows in vendor.items()}
    x0 = vendor["base"][0]
    rep.probe = {}
    rep.probe.update({"start": dict(zip(outs, x0)), "h": h})
    given = reference is not None
    ref = reference if given else plant_params()
    ref_text = ref_text or ("the parameters given" if given else
                            "golfrig's light club (no reference given: --variant, --param "
                            "or the mapping's golfrig parameters)")
    rep.probe["reference"] = ref._asdict()
    # golfrig starts from the address posture when the vendor's angle reading is off (a
    # mapping error does not move the arm), else from what the vendor reports
    xg = tuple(C.START_STATE[n] if n.startswith("theta") and abs(x - C.START_STATE[n]) >
               POSTURE_TOL else x for n, x in zip(outs, x0))
    ratios, factors, misfit, key = _assess(vendor, xg, h, ref)
    if not ratios:
        rep.add("error", "probe", "golfrig's plant shows no response to the pulses (internal)")
        return
    if key[0] or key[1]:  # not explained by signs and units: other parameters?
        from fmu_src.model.params import plant_params as pp
        best = None
        for variant in ("light", "heavy"):
            alt = pp(variant=variant)
            if not _param_diff(alt, ref):
                continue
            got = _assess(vendor, xg, h, alt)
            if got[3] < key and (best is None or got[3] < best[1][3]):
                best = (variant, got, alt)
        if best is not None:
            variant, (ratios, factors, misfit, key), alt = best
            diff = _param_diff(alt, ref)
            verb = "come closest to" if key[0] or key[1] else "match"
            rep.add("error" if given else "warning", "parameters",
                    f"the pulse responses do not match {ref_text} but {verb} golfrig's "
                    f"{variant} club, which differs in {_fmt_params(alt, diff)}",
                    f"compare with --variant {variant} (golfrig swing --variant {variant}), "
                    f"or bind these as golfrig parameters in the mapping "
                    f"(docs/plant-contract.md)")
            ref, ref_text = alt, f"golfrig's {variant} club"
            rep.probe["reference"] = ref._asdict()
            rep.probe["estimated_variant"] = variant
    if key[0] or key[1]:  # still not explained: which single parameter would explain it?
        est = estimate_parameters(vendor, xg, h, ref)
        rep.probe["estimated"] = {n: v for n, v, _ in est}
        if est:
            rep.add("error" if given else "warning", "parameters",
                    f"the pulse responses do not match {ref_text}; they match golfrig's "
                    "plant with one parameter changed: " + " or ".join(
                        f"{n} = {v:.4g} (not {getattr(ref, n):.4g})" for n, v, _ in est[:3]),
                    "check that parameter of the FMU and give check-plant the vendor's value "
                    "(--param NAME=VALUE, or bind it as a golfrig parameter in the mapping)")
            return
    rep.probe["ratios"] = {f"{k[0]}->{k[1]}": v[0] for k, v in ratios.items()}
    rep.probe["factors"], rep.probe["misfit"] = dict(factors), misfit
    if not factors:
        worst = max(abs(v[0] - 1.0) for v in ratios.values())
        rep.add("info", "probe", f"pulse responses agree with golfrig's plant ("
                f"{'the reference' if given else 'light club'}"
                f"{', estimated' if 'estimated_variant' in rep.probe else ''}): ratios within "
                f"{100 * worst:.2g} % of 1 (tolerance {100 * RATIO_TOL:g} %)")
    table = ", ".join(f"{k[0]}->{k[1]} {v[0]:.3g}" for k, v in ratios.items())
    if factors and misfit > 0.1:
        rep.add("error", "probe", f"the pulse responses differ from golfrig's plant with "
                f"{ref_text} in a way that is not a sign or unit error per signal (ratios "
                f"{table})", "compare the FMU's equations and parameters with docs/model.md; "
                "give check-plant the vendor's parameters (--variant, --param, or golfrig "
                "parameters bound in the mapping)")
        factors = {}
    for name, f in factors.items():
        if f == 1.0:
            continue
        link = resolved[name][1]
        role = "input" if name in ("tau1", "tau2") else "output"
        what = (f"the response to a {name} pulse" if role == "input"
                else f"{name}'s response to both pulses")
        newf = _fmt_factor(link.scale / f)
        line = (f" (mapping line {m.lines[name]})" if m is not None and name in m.lines else "")
        if f < 0 and abs(abs(f) - 1.0) <= RATIO_TOL:
            rep.add("error", name, f"sign flip: {what} is reversed (ratio {f:.3f})",
                    f"negate the factor of the {name} connection{line}: "
                    f"{_fmt_factor(-link.scale)}")
        elif 0 < f and PARAM_BAND[0] <= f <= PARAM_BAND[1]:
            rep.add("error" if given else "warning", name,
                    f"{what} is {f:.3f} x golfrig's with {ref_text}: the FMU's parameters "
                    "probably differ", "give check-plant the vendor's parameters (--variant, "
                    "--param, or golfrig parameters bound in the mapping)")
        else:
            named = _describe_factor(f)
            if named:  # snap to the named conversion (the probe measures it to ~1e-4)
                ref_f = next(r for r, t in _NAMED if t == named)
                newf = _fmt_factor(link.scale / math.copysign(ref_f, f))
            rep.add("error", name, f"{what} is {f:.4g} x golfrig's"
                    + (f" ({named})" if named else "") + (" and reversed" if f < 0 else ""),
                    f"set the factor of the {name} connection{line} to {newf}")
    _applied(rep, m, resolved, full, len(outs), factors)
    # the start state, read through the corrected factors
    corrected = {}
    for i, name in enumerate(outs):
        link = resolved[name][1]
        f = factors.get(name, 1.0)
        f = f if (f < 0 and abs(abs(f) - 1.0) <= RATIO_TOL) or not (
            PARAM_BAND[0] <= f <= PARAM_BAND[1]) else 1.0
        scale = link.scale / f
        raw = (x0[i] - link.offset) / link.scale
        corrected[name] = (scale, raw)
        want = C.START_STATE[name]
        diff = x0[i] - want
        unit = C.signal(name).unit
        if name.startswith("theta") and abs(diff) > POSTURE_TOL:
            fixed = scale * raw + link.offset
            if abs(fixed - want) <= POSTURE_TOL:
                rep.add("info", name, f"reads {x0[i]:.6g} {unit} at t = 0; with the factor "
                        f"fixed above it reads {fixed:.6g} {unit} (address posture)")
                continue
            new_offset = want - scale * raw
            hint = ""
            if name == "theta1" and abs(abs(new_offset - link.offset) - math.pi) < 0.05:
                hint = " (the vendor's angle is probably measured from the upward vertical)"
            elif name == "theta1" and abs(abs(new_offset - link.offset) - math.pi / 2) < 0.05:
                hint = " (the vendor's angle is probably measured from the horizontal)"
            rep.add("error", name, f"zero-position mismatch: reads {x0[i]:.6g} {unit} at t = 0 "
                    f"where golfrig's plant starts at {want:g} {unit} (address posture, "
                    f"hanging down){hint}",
                    f"if the FMU starts in the address posture, set the offset of the {name} "
                    f"connection to {_fmt_factor(new_offset)} (now "
                    f"{_fmt_factor(link.offset)}); otherwise bind its initial-angle parameter")
        elif name.startswith("dtheta") and abs(scale * raw + link.offset - want) > RATE_TOL:
            cand = _start_candidate(by_name or {}, name[-1], Link(link.name, scale,
                                                                   link.offset), want)
            fix = (f"bind the FMU's parameter '{cand[0]}' = {cand[1]:.16g} in the mapping's "
                   "ParameterBindings" if cand else
                   "bind the FMU's initial-rate parameter in the mapping's ParameterBindings "
                   f"so that {name} starts at {want:g} {unit}")
            rep.add("error", name, f"missing start push: starts at {x0[i]:.6g} {unit}, "
                    f"golfrig's plant at {want:g} {unit} (the start push of model R8; "
                    "without it the arm stays at rest and the controller has nothing to "
                    "pump)", fix)
    rep.probe["corrected"] = corrected


# ----------------------------------------------------------------------------- entry

def check_plant(fmu_path, mapping=None, probe: bool = False, h: float = 1e-3,
                reference=None, reference_text: str = "") -> Report:
    """Check an FMU against golfrig's plant contract.

    Parameters
    ----------
    fmu_path : path-like             the candidate plant FMU (FMI 2.0/3.0)
    mapping : Mapping or path, optional   an .ssd mapping (``None``: golfrig's names)
    probe : bool                     also run the open-loop pulse probe
    h : float [s]                    the master's macro step the FMU will be stepped at
    reference : PlantParams, optional  the robot the probe compares with (default: the
                                     golfrig parameters the mapping binds, else golfrig's
                                     light club, and then the checker estimates the variant)
    reference_text : str             how the messages name ``reference``

    Raises
    ------
    PlantFileError  the FMU cannot be read; MappingError  the mapping file is unusable.
    """
    from fmpy import read_model_description

    fmu_path = Path(fmu_path)
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"h = {h!r} s must be finite and > 0")
    if mapping is not None and not isinstance(mapping, Mapping):
        mapping = load_mapping(mapping)
    try:
        with zipfile.ZipFile(fmu_path) as zf:
            names = set(zf.namelist())
        md = read_model_description(str(fmu_path), validate=False)
    except FileNotFoundError:
        raise PlantFileError(f"{fmu_path}: no such file") from None
    except (zipfile.BadZipFile, OSError) as e:
        raise PlantFileError(f"{fmu_path}: not an FMU (zip) file: {e}") from None
    except Exception as e:  # noqa: BLE001 - fmpy raises plain Exceptions for bad XML
        raise PlantFileError(f"{fmu_path}: cannot read modelDescription.xml: {e}") from None
    rep = Report(str(fmu_path), mapping.path if mapping is not None else None, md.fmiVersion)
    if mapping is not None and mapping.role != "plant":
        raise MappingError(f"mapping role is {mapping.role!r}; check-plant needs a plant "
                           "mapping", mapping.path)
    if mapping is not None and mapping.source and Path(mapping.source).name != fmu_path.name:
        rep.add("info", "", f"the mapping's component source is '{mapping.source}', the "
                f"checked FMU is '{fmu_path.name}'")
    try:
        from fmpy.validation import validate_fmu
        problems = validate_fmu(str(fmu_path))
    except Exception as e:  # noqa: BLE001 - validation is advisory
        problems = [f"fmpy could not validate it: {e}"]
    for p in problems[:10]:
        rep.add("warning", "model description", str(p).strip(),
                "fix the model description (fmpy validate lists the problems)")
    _capabilities(rep, md, names, h)
    resolved = _signals(rep, md, mapping)
    if probe:
        required = [s.name for s in C.PLANT if s.required]
        if md.coSimulation is None or not all(n in resolved for n in required) or \
                any(f.signal in ("binary", "variable step") and f.severity == "error"
                    for f in rep.findings):
            rep.add("info", "probe", "not run: fix the errors above first (every required "
                    "signal must resolve and the FMU must be steppable)")
        else:
            ref_text = ""
            if reference is None and mapping is not None and mapping.model:
                from fmu_src.model.params import plant_params
                reference = plant_params(**mapping.model)
                ref_text = ("the mapping's golfrig parameters ("
                            + ", ".join(f"{k} = {v:.6g}" for k, v in mapping.model.items())
                            + ")")
            elif reference is not None:
                ref_text = reference_text or "the parameters given"
            _probe(rep, fmu_path, mapping, resolved, h, reference, ref_text,
                   {v.name: v for v in md.modelVariables})
    return rep


def cmd_check_plant(args) -> int:
    """``golfrig check-plant`` (returns the exit status)."""
    import sys

    from fmu_src.model.params import ParameterError

    try:
        reference, text = reference_from_args(args.variant, args.param)
        mapping = args.mapping
        if args.write_mapping:
            from rigs.outputs.atomic import writable_file
            writable_file(args.write_mapping, "--write-mapping")  # before any work
            from rigs.plants.mapping import write_mapping
            draft, notes = draft_mapping(args.fmu, mapping=args.mapping, h=args.step,
                                         reference=reference)
            write_mapping(draft, args.write_mapping, source=Path(args.fmu).name,
                          name="golfrig-draft-mapping")
            mapping = args.write_mapping
        rep = check_plant(args.fmu, mapping=mapping, probe=args.probe or bool(
            args.write_mapping), h=args.step, reference=reference, reference_text=text)
    except (PlantFileError, MappingError, ValueError, ParameterError) as e:
        print(f"golfrig check-plant: {e}", file=sys.stderr)
        return 2
    if args.write_mapping:
        print(f"draft mapping written: {args.write_mapping} (review it; the check below is "
              "of the draft)")
        for n in notes:
            print(f"  {n}")
    print(rep.format(show_info=not args.quiet))
    return rep.exit_status(strict=args.strict)


def reference_from_args(variant=None, params=None):
    """``(PlantParams or None, text)``: the robot given by ``--variant``/``--param``."""
    from fmu_src.model.params import plant_params

    params = dict(params or [])
    if variant is None and not params:
        return None, ""
    p = plant_params(variant=variant or "light", **params)
    text = " ".join([f"--variant {variant or 'light'}"]
                    + [f"--param {k}={v:g}" for k, v in params.items()])
    return p, text


def _plant_param_arg(text: str):
    """``NAME=VALUE`` of a golfrig plant parameter (argparse type of --param)."""
    import argparse

    from fmu_src.model.params import PLANT_TABLE, ParameterError

    names = {p.name: p for p in PLANT_TABLE}
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--param expects NAME=VALUE, got {text!r}")
    if name not in names:
        raise argparse.ArgumentTypeError(f"{name!r} is not a plant parameter; known: "
                                         f"{sorted(names)}")
    try:
        return name, names[name].check(value)
    except ParameterError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def register_cli(subparsers) -> None:
    """Add the ``check-plant`` subcommand to golfrig's argparse ``subparsers``."""
    p = subparsers.add_parser(
        "check-plant", help="check a (vendor) plant FMU against golfrig's plant contract",
        description=__doc__.split("\n\n")[0] + " Exit status: 0 no errors, 1 errors found, "
        "2 usage or file errors. The contract: docs/plant-contract.md.")
    p.add_argument("fmu", help="the plant FMU (FMI 2.0 or 3.0 co-simulation)")
    p.add_argument("--mapping", metavar="SSD", help="SSP 1.0 .ssd file mapping the FMU's "
                   "variables onto the contract (default: golfrig's own names)")
    p.add_argument("--probe", action="store_true", help="also run open-loop torque pulses "
                   "and compare posture, signs and magnitudes with golfrig's plant")
    p.add_argument("--step", type=float, default=1e-3, metavar="H",
                   help="the master's macro step [s] (default 0.001)")
    p.add_argument("--variant", choices=("light", "heavy"), default=None,
                   help="the golfrig robot the probe compares with (default: the golfrig "
                   "parameters the mapping binds, else light, and the probe estimates it)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   type=_plant_param_arg, help="a golfrig plant parameter of the reference "
                   "robot (repeatable, on top of --variant)")
    p.add_argument("--write-mapping", metavar="SSD", help="write the best mapping the "
                   "checker can infer (names, units, signs and offsets from the probe, start "
                   "push, optional outputs) to this .ssd file; exit 0 if it passes the check")
    p.add_argument("--strict", action="store_true", help="exit 1 on warnings too")
    p.add_argument("--quiet", action="store_true", help="hide info findings")
    p.set_defaults(func=cmd_check_plant)


# ----------------------------------------------------------------------------- draft mapping

#: Words that name a contract signal's quantity in a vendor's variable names, and words that
#: rule it out (the joint words of :data:`_JOINT_WORDS` are scored by :func:`_score`).
_SIGNAL_WORDS = {
    "tau1": (("torque", "tau", "moment", "cmd", "drive"), ("applied", "actual", "stop", "limit")),
    "tau2": (("torque", "tau", "moment", "cmd", "drive"), ("applied", "actual", "stop", "limit")),
    "theta1": (("angle", "pos", "theta", "q"), ("rate", "vel", "speed", "init", "start")),
    "theta2": (("angle", "pos", "theta", "q"), ("rate", "vel", "speed", "init", "start")),
    "dtheta1": (("rate", "vel", "speed", "omega", "dtheta", "dq"), ("init", "start", "head")),
    "dtheta2": (("rate", "vel", "speed", "omega", "dtheta", "dq"), ("init", "start", "head")),
    "tau_st": (("stop", "limit_torque", "endstop", "hardstop"), ("applied", "cmd")),
    "v_head": (("head", "tcp", "tip"), ("_x", ".x", "horiz")),
    "v_head_x": (("head_x", "head.x", "tcp_x", "vx", "horiz"), ()),
    "tau1_applied": (("applied", "actual", "measured"), ("stop", "limit")),
    "tau2_applied": (("applied", "actual", "measured"), ("stop", "limit")),
    "saturated": (("sat", "limited", "clip", "limit"), ()),
}

#: golfrig plant parameter -> (joint "1"/"2"/"", words naming it in a vendor's parameters)
_PARAM_WORDS = {
    "l1": ("1", ("length",)), "l2": ("2", ("length",)), "m1": ("1", ("mass",)),
    "m2": ("2", ("mass",)), "lc1": ("1", ("com", "cog", "centre", "center")),
    "lc2": ("2", ("com", "cog", "centre", "center")), "I1": ("1", ("inertia",)),
    "I2": ("2", ("inertia",)), "d1": ("1", ("damping", "friction")),
    "d2": ("2", ("damping", "friction")), "g": ("", ("gravity",)), "sigma": ("", ("sigma",)),
}


def _draft_score(sig, v) -> int:
    low = v.name.lower()
    want, avoid = _SIGNAL_WORDS.get(sig.name, ((), ()))
    score = _score(sig.name, v.name)
    score += 3 * sum(1 for w in want if w in low)
    score -= 4 * sum(1 for w in avoid if w in low)
    return score


def _draft_pick(sig, variables, defs, used):
    """(variable, (a, b) unit conversion or None) for contract signal ``sig``, or None."""
    best = None
    for v in variables:
        if v.causality != sig.causality or v.name in used:
            continue
        kind = _kind(v.type)
        if sig.type == "Boolean" and kind not in ("Boolean", "Integer"):
            continue
        if sig.type != "Boolean" and kind != sig.type:
            continue
        conv = None
        if sig.type == "Real":
            try:
                conv = (_conv(_unit_of(v), sig.unit, defs) if sig.causality == "output"
                        else _conv(sig.unit, _unit_of(v), defs))
            except C.UnitError:
                continue
        score = _draft_score(sig, v) + (1 if conv is not None else 0)
        if sig.name.startswith("tau") and "applied" not in sig.name and "tau_st" != sig.name:
            pass
        if best is None or score > best[0]:
            best = (score, v, conv)
    if best is None or (not C.signal(sig.name).required and best[0] < 3):
        return None  # an optional output only when its name says so
    return best[1], best[2]


def _draft_params(names, variables, defs):
    """Links golfrig plant parameter -> vendor parameter for ``names``, by name and unit."""
    from fmu_src.model.params import BY_NAME

    out, missing = {}, []
    params = [v for v in variables if v.causality == "parameter" and _kind(v.type) == "Real"]
    for n in names:
        joint, words = _PARAM_WORDS.get(n, (None, ()))
        best = None
        for v in params:
            low = v.name.lower()
            if not any(w in low for w in words) or any(w in low for w in ("init", "start")):
                continue
            score = _score("x" + joint, v.name) if joint else 0
            if joint and score <= 0:
                continue
            try:
                conv = _conv(BY_NAME[n].unit, _unit_of(v), defs)
            except C.UnitError:
                continue
            if best is None or score > best[0]:
                best = (score, v, conv or (1.0, 0.0))
        if best is None:
            missing.append(n)
        else:
            out[n] = Link(best[1].name, best[2][0], best[2][1])
    return out, missing


def draft_mapping(fmu_path, mapping=None, h: float = 1e-3, reference=None,
                  iterations: int = 3):
    """The best :class:`Mapping` the checker can infer for ``fmu_path``, and notes.

    Names and units from the model description (contract words and joint words in the
    variable names, unit dimensions), then signs, offsets, the start push and (when the
    probe matches a golfrig variant other than ``reference``) golfrig parameters bound to
    the vendor's parameters, from the probe; repeated until the probe finds nothing to fix
    (at most ``iterations`` probes). Starts from ``mapping`` if given.
    """
    import dataclasses

    from fmpy import read_model_description

    md = read_model_description(str(fmu_path), validate=False)
    defs = _unit_defs(md)
    variables = list(md.modelVariables)
    notes = []
    if mapping is not None and not isinstance(mapping, Mapping):
        mapping = load_mapping(mapping)
    if mapping is None:
        inputs, outputs, used = {}, {}, set()
        for s in C.PLANT:
            pick = _draft_pick(s, variables, defs, used)
            if pick is None:
                if s.required:
                    notes.append(f"{s.name}: no {s.type} {s.causality} found; map it by hand")
                continue
            v, conv = pick
            used.add(v.name)
            a, b = conv if conv is not None else (1.0, 0.0)
            if conv is None and s.type == "Real":
                notes.append(f"{s.name} <- '{v.name}': unit unknown, factor 1 assumed")
            (inputs if s.causality == "input" else outputs)[s.name] = Link(v.name, a, b)
        mapping = Mapping(inputs=inputs, outputs=outputs, source=Path(fmu_path).name)
        if not all(s.name in inputs or s.name in outputs for s in C.PLANT if s.required):
            return mapping, notes
    for _ in range(iterations):
        rep = check_plant(fmu_path, mapping, probe=True, h=h, reference=reference)
        if rep.probe is None:
            notes.append("the probe did not run: " + "; ".join(
                f.message for f in rep.of("error")))
            break
        changed = False
        factors = rep.probe.get("factors", {})
        corrected = rep.probe.get("corrected", {})
        inputs, outputs = dict(mapping.inputs), dict(mapping.outputs)
        for name, f in factors.items():
            if f == 1.0 or (f > 0 and PARAM_BAND[0] <= f <= PARAM_BAND[1]):
                continue
            named = _describe_factor(f)
            g = (math.copysign(next(r for r, t in _NAMED if t == named), f) if named else
                 (-1.0 if abs(abs(f) - 1.0) <= RATIO_TOL else f))
            side = inputs if name in inputs else outputs
            lk = side[name]
            side[name] = Link(lk.name, lk.scale / g, lk.offset / g if name in inputs
                              else lk.offset)
            changed = True
            # a sign flip of a joint's angle or rate is a sign flip of the joint's convention:
            # apply it to the joint's other outputs only when the probe says so (it does)
        for name, f in rep.probe.get("applied", {}).items():
            if abs(f - 1.0) > RATIO_TOL and abs(f) > 1e-12:
                lk = outputs[name]
                g = -1.0 if abs(abs(f) - 1.0) <= RATIO_TOL else f
                outputs[name] = Link(lk.name, lk.scale / g, lk.offset / g)
                changed = True
        if "tau_st" in outputs and "theta2" in factors and factors["theta2"] < 0:
            lk = outputs["tau_st"]  # the stop torque acts on the club: the wrist's convention
            outputs["tau_st"] = Link(lk.name, -lk.scale, -lk.offset)
            notes.append("tau_st: negated with the wrist angle's sign (not probed: the probe "
                         "stays inside the free range)")
        params = dict(mapping.parameters)
        model, model_links = dict(mapping.model), dict(mapping.model_links)
        for name, (scale, raw) in corrected.items():
            want = C.START_STATE[name]
            lk = outputs[name]
            if name.startswith("theta") and abs(scale * raw + lk.offset - want) > POSTURE_TOL:
                outputs[name] = Link(lk.name, lk.scale, want - lk.scale * raw)
                notes.append(f"{name}: offset {want - lk.scale * raw:.6g} so that the start "
                             "reads the address posture (check the FMU starts there)")
                changed = True
            elif name.startswith("dtheta") and abs(scale * raw + lk.offset - want) > RATE_TOL:
                cand = _start_candidate({v.name: v for v in variables}, name[-1], lk, want)
                if cand and cand[0] not in params:
                    params[cand[0]] = cand[1]
                    notes.append(f"{name}: start push bound as '{cand[0]}' = {cand[1]:.6g}")
                    changed = True
                elif not cand:
                    notes.append(f"{name}: starts at {scale * raw + lk.offset:.6g}, golfrig at "
                                 f"{want:g}: no initial-rate parameter found; bind it by hand")
        variant = rep.probe.get("estimated_variant")
        if variant is not None and not model:
            from fmu_src.model.params import plant_params
            ref = reference if reference is not None else plant_params()
            alt = plant_params(variant=variant)
            names = _param_diff(alt, ref)
            links, missing = _draft_params(names, variables, defs)
            if missing:
                notes.append(f"the probe matches golfrig's {variant} club, but no vendor "
                             f"parameter was found for {', '.join(missing)}: run with "
                             f"--variant {variant}")
            else:
                for n in names:
                    model[n] = getattr(alt, n)
                    model_links[n] = links[n]
                    params[links[n].name] = links[n].scale * model[n] + links[n].offset
                notes.append(f"the probe matches golfrig's {variant} club: bound "
                             + ", ".join(f"{n} -> '{links[n].name}'" for n in names))
                changed = True
        mapping = dataclasses.replace(mapping, inputs=inputs, outputs=outputs,
                                      parameters=params, model=model, model_links=model_links,
                                      lines={})
        if not changed:
            break
    return mapping, notes



# ----------------------------------------------------------------------------- golfrig swing

def vendor_scenario(sc, args, mapping):
    """``(scenario, note)``: ``sc`` with the golfrig parameters the mapping binds as both
    golfrig's idea of the plant and (under ``--model-param``) the controller's model;
    ``note`` names every model parameter that changed ("" if none)."""
    from rigs.plan.scenarios import paper_scenario

    if mapping is None or not mapping.model:
        return sc, ""
    model_param = dict(getattr(args, "model_param", None) or [])
    new = paper_scenario(args.mode, v_x=args.v_x, theta_f=args.theta_f,
                         gains=dict(args.gain or []), variant=args.variant, h=args.h,
                         t_end=args.t_end, plant=dict(mapping.model), model=model_param)
    changed = _param_diff(new.model, sc.model)
    note = ("the controller's model takes the golfrig parameters of the mapping: "
            + ", ".join(f"{n} = {getattr(new.model, n):.6g} (--variant {args.variant}: "
                        f"{getattr(sc.model, n):.6g})" for n in changed)) if changed else ""
    return new, note


def describe_links(mapping) -> dict:
    """The resolved links of a plant mapping, for ``--show-mapping`` and metrics.json."""
    if mapping is None:
        return {"mapping": None, "links": "golfrig's own names, unscaled"}
    links = {}
    for name, lk in list(mapping.inputs.items()) + list(mapping.outputs.items()):
        rule = ("vendor = {s} * contract + {o}" if name in mapping.inputs
                else "contract = {s} * vendor + {o}")
        links[name] = dict(vendor=lk.name, scale=lk.scale, offset=lk.offset,
                           rule=rule.format(s=_fmt_factor(lk.scale), o=_fmt_factor(lk.offset)))
    return {"mapping": mapping.path, "links": links,
            "vendor_parameters": dict(mapping.parameters),
            "golfrig_parameters": dict(mapping.model)}


def format_links(info: dict) -> str:
    if info["mapping"] is None:
        return "plant links: " + info["links"]
    lines = [f"plant links ({info['mapping']}):"]
    for name, d in info["links"].items():
        arrow = "->" if name in ("tau1", "tau2") else "<-"
        lines.append(f"  {name:13s}{arrow} {d['vendor']:28s} {d['rule']}")
    for k, v in info["vendor_parameters"].items():
        lines.append(f"  parameter    {k} = {v!r}")
    return "\n".join(lines)


def swing_precheck(plant, mapping, sc, reference_text: str) -> Report:
    """The static check and the probe of ``golfrig swing --plant FMU``, compared with the
    scenario's plant parameters ``sc.pm`` at the run's step ``sc.h``."""
    return check_plant(plant, mapping, probe=True, h=sc.h, reference=sc.pm,
                       reference_text=reference_text)


def torque_row(table: str, mapping) -> str:
    """The swing ``table`` of a vendor plant with its torque row saying what it measures.

    The master's ``tau1``/``tau2`` columns are the plant's own ``tau*_applied`` outputs
    when the mapping provides them, else the command clipped at golfrig's limits (what a
    plant with golfrig's limits and a correct mapping would apply)."""
    provided = (mapping is not None and "tau1_applied" in mapping.outputs
                and "tau2_applied" in mapping.outputs)
    old = "peak |tau1|, |tau2|"
    new = ("peak |tau1|,|tau2| applied by the plant" if provided else
           "peak |tau1|,|tau2| commanded (clipped)")
    out = []
    for line in table.split("\n"):
        if line.startswith(old):
            rest = line[len(old):]
            pad = len(new) - len(old)
            line = new + (rest[pad:] if rest[:pad].strip() == "" else "  " + rest.lstrip())
        out.append(line)
    return "\n".join(out)
