"""``golfrig check-plant``: can this FMU replace golfrig's plant, and if not, what to change.

:func:`check_plant` reads the FMU's model description (fmpy, FMI 2.0 and 3.0) and checks
it against the plant contract (:mod:`rigs.contract`) through an optional mapping
(:mod:`rigs.mapping`): every required signal present with the right causality, type,
variability and unit (the mapping's factor must match the unit conversion), optional
signals, vendor inputs nobody drives, bound parameters, and the capability flags the
master relies on. Each finding has a severity and a suggested fix.

With ``probe=True`` it also runs the FMU open loop (through :class:`rigs.master.Slave`,
the master's own FMU wrapper) and compares it with golfrig's plant dynamics
(:func:`fmu_src.integrate.rk4` with :func:`fmu_src.params.plant_params` defaults, started
from the state the FMU reports):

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

from . import contract as C
from .mapping import Link, Mapping, MappingError, load_mapping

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
    from .master import Slave

    n_total = round(PROBE_TIME / h)
    n_pulse = round(PULSE_TIME / h)
    outs = [s.name for s in C.required("plant", "output")]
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
                slave.alive = False  # never call a failed instance again
            msg = [ln for ln in log if " ERROR " in ln or " FATAL " in ln or " DISCARD " in ln]
            raise RuntimeError(f"{case} run: {msg[-1] if msg else exc}") from exc
        finally:
            if slave is not None:
                slave.close()
    return runs


def _golfrig_runs(x0, h):
    from fmu_src.dynamics import saturate
    from fmu_src.integrate import rk4, substeps
    from fmu_src.params import plant_params, plant_setup

    p = plant_params()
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


def _probe(rep: Report, fmu_path, m, resolved, h):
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
    x0 = vendor["base"][0]
    rep.probe = {"start": dict(zip(outs, x0)), "h": h}
    for i, name in enumerate(outs):
        want = C.START_STATE[name]
        diff = x0[i] - want
        unit = C.signal(name).unit
        if name.startswith("theta") and abs(diff) > POSTURE_TOL:
            hint = (" (the vendor's angle is probably measured from the upward vertical)"
                    if abs(abs(diff) - math.pi) < 0.05 and name == "theta1" else "")
            link = resolved[name][1]
            rep.add("error", name, f"zero-position mismatch: reads {x0[i]:.6g} {unit} at t = 0 "
                    f"where golfrig's plant starts at {want:g} {unit} (address posture, "
                    f"hanging down){hint}",
                    f"if the FMU starts in the address posture, set the offset of the {name} "
                    f"connection to {_fmt_factor(link.offset - diff)} (now "
                    f"{_fmt_factor(link.offset)}); otherwise bind its initial-angle parameter")
        elif name.startswith("dtheta") and abs(diff) > RATE_TOL:
            rep.add("warning", name, f"starts at {x0[i]:.6g} {unit}, golfrig's plant at "
                    f"{want:g} {unit} (the start push of model R8)",
                    "bind the FMU's initial-rate parameter in the mapping's ParameterBindings")
    golf = _golfrig_runs(x0, h)
    ratios = response_ratios(vendor, golf)
    rep.probe["ratios"] = {f"{k[0]}->{k[1]}": v[0] for k, v in ratios.items()}
    if not ratios:
        rep.add("error", "probe", "golfrig's plant shows no response to the pulses (internal)")
        return
    worst = max(abs(v[0] - 1.0) for v in ratios.values())
    if worst <= RATIO_TOL:
        rep.add("info", "probe", f"pulse responses agree with golfrig's plant: ratios within "
                f"{100 * worst:.2g} % of 1 (tolerance {100 * RATIO_TOL:g} %)")
        rep.probe["factors"] = {}
        return
    factors, misfit = explain(ratios)
    rep.probe["factors"], rep.probe["misfit"] = dict(factors), misfit
    table = ", ".join(f"{k[0]}->{k[1]} {v[0]:.3g}" for k, v in ratios.items())
    if misfit > 0.1:
        rep.add("error", "probe", f"the pulse responses differ from golfrig's plant in a way "
                f"that is not a sign or unit error per signal (ratios {table})",
                "compare the FMU's equations and parameters with docs/model.md")
        return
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
            rep.add("warning", name, f"{what} is {f:.3f} x golfrig's: the FMU's parameters "
                    "probably differ from golfrig's defaults",
                    "compare its parameters with fmu_src.params (or bind them in the mapping)")
        else:
            named = _describe_factor(f)
            rep.add("error", name, f"{what} is {f:.4g} x golfrig's"
                    + (f" ({named})" if named else "") + (" and reversed" if f < 0 else ""),
                    f"set the factor of the {name} connection{line} to {newf}")


# ----------------------------------------------------------------------------- entry

def check_plant(fmu_path, mapping=None, probe: bool = False, h: float = 1e-3) -> Report:
    """Check an FMU against golfrig's plant contract.

    Parameters
    ----------
    fmu_path : path-like             the candidate plant FMU (FMI 2.0/3.0)
    mapping : Mapping or path, optional   an .ssd mapping (``None``: golfrig's names)
    probe : bool                     also run the open-loop pulse probe
    h : float [s]                    the master's macro step the FMU will be stepped at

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
            _probe(rep, fmu_path, mapping, resolved, h)
    return rep


def cmd_check_plant(args) -> int:
    """``golfrig check-plant`` (returns the exit status)."""
    import sys

    try:
        rep = check_plant(args.fmu, mapping=args.mapping, probe=args.probe, h=args.step)
    except (PlantFileError, MappingError, ValueError) as e:
        print(f"golfrig check-plant: {e}", file=sys.stderr)
        return 2
    print(rep.format(show_info=not args.quiet))
    return rep.exit_status(strict=args.strict)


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
    p.add_argument("--strict", action="store_true", help="exit 1 on warnings too")
    p.add_argument("--quiet", action="store_true", help="hide info findings")
    p.set_defaults(func=cmd_check_plant)
