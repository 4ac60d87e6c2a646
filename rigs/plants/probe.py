"""The open-loop probe of the plant checker: does the FMU move like golfrig's plant?

It runs the FMU open loop (through :class:`rigs.cosim.master.Slave`, the master's own FMU
wrapper) and golfrig's plant dynamics (:func:`fmu_src.model.integrate.rk4` with
:func:`fmu_src.model.params.plant_params` defaults, started from the state the FMU reports)
and compares:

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

When the responses do not match the reference robot, the probe tries golfrig's other club
and then single parameters (:func:`estimate_parameters`). :func:`run_probe` adds the
findings to a :class:`rigs.plants.check_report.Report` and leaves the measured ratios,
factors and corrected start state in ``rep.probe`` (what :mod:`rigs.plants.mapping_draft`
reads).
"""

from __future__ import annotations

import math

from rigs.plants import contract as C
from rigs.plants.check_report import Report
from rigs.plants.fmu_variables import fmi_kind, fmt_factor, joint_score
from rigs.plants.mapping import Link

#: Probe set-up: pulse torque [N.m], pulse length [s], run length [s].
PULSE_TORQUE, PULSE_TIME, PROBE_TIME = 2.0, 0.05, 0.1
#: Agreement of a response ratio with 1, and the "parameters differ" band.
RATIO_TOL, PARAM_BAND = 0.05, (0.5, 2.0)
#: Start posture tolerance [rad] and start rate tolerance [rad/s].
POSTURE_TOL, RATE_TOL = 1e-3, 1e-4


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


NAMED_FACTORS = ((180.0 / math.pi, "rad read as deg"), (math.pi / 180.0, "deg read as rad"),
          (1e3, "a factor 1000 (k prefix)"), (1e-3, "a factor 1/1000 (k prefix)"),
          (60.0 / (2 * math.pi), "rad/s read as rpm"), (2 * math.pi / 60.0, "rpm read as rad/s"))


def describe_factor(f: float) -> str:
    mag = abs(f)
    for ref, text in NAMED_FACTORS:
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


def param_diff(a, b) -> list:
    """Names of the plant parameters where ``a`` and ``b`` differ (relative 1e-9)."""
    return [k for k, v in a._asdict().items()
            if abs(getattr(b, k) - v) > 1e-9 * max(abs(v), 1e-300)]


def _fmt_params(p, names) -> str:
    return ", ".join(f"{n} = {getattr(p, n):.6g}" for n in names)


def start_candidate(by_name, joint: str, link, want: float):
    """A vendor parameter that looks like the initial rate of ``joint`` ("1"/"2"), and the
    vendor value giving golfrig's start rate ``want`` through ``link``."""
    best = None
    for v in by_name.values():
        if v.causality != "parameter" or fmi_kind(v.type) != "Real":
            continue
        low = v.name.lower()
        if not any(w in low for w in ("init", "start", "_0", "initial")):
            continue
        if not any(w in low for w in ("rate", "speed", "vel", "omega", "dtheta", "dq")):
            continue
        score = joint_score("x" + joint, v.name)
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
                    f"{fmt_factor(-link.scale)}")
        else:
            rep.add("error", name, f"reads {got:.6g} N.m during a {PULSE_TORQUE:g} N.m {case} "
                    f"pulse ({f:.4g} x)", f"set the factor of the {name} connection{line} to "
                    f"{fmt_factor(link.scale / f)}")


def _vendor_probe(rep: Report, fmu_path, m, resolved, h):
    """The vendor's three runs (all mapped outputs), or None with the finding added."""
    log: list = []
    try:
        vendor = _vendor_runs(fmu_path, m, resolved, h, log)
    except Exception as exc:  # noqa: BLE001
        rep.add("error", "probe", f"the FMU failed during the open-loop probe: {exc}",
                "run it alone with logging on (fmpy simulate) to see why")
        return None
    if not all(math.isfinite(x) for rows in vendor.values() for row in rows for x in row):
        rep.add("error", "probe", "the FMU's mapped outputs are not finite during the probe")
        return None
    return vendor


def _other_variant(rep: Report, vendor, xg, h, ref, ref_text, given, assessed):
    """The responses are not explained by signs and units: does golfrig's other club
    explain them better? Returns ``(assessed, ref, ref_text)``, updated if so."""
    from fmu_src.model.params import plant_params as pp

    key = assessed[3]
    best = None
    for variant in ("light", "heavy"):
        alt = pp(variant=variant)
        if not param_diff(alt, ref):
            continue
        got = _assess(vendor, xg, h, alt)
        if got[3] < key and (best is None or got[3] < best[1][3]):
            best = (variant, got, alt)
    if best is None:
        return assessed, ref, ref_text
    variant, assessed, alt = best
    key = assessed[3]
    diff = param_diff(alt, ref)
    verb = "come closest to" if key[0] or key[1] else "match"
    rep.add("error" if given else "warning", "parameters",
            f"the pulse responses do not match {ref_text} but {verb} golfrig's "
            f"{variant} club, which differs in {_fmt_params(alt, diff)}",
            f"compare with --variant {variant} (golfrig swing --variant {variant}), "
            f"or bind these as golfrig parameters in the mapping "
            f"(docs/plant-contract.md)")
    rep.probe["reference"] = alt._asdict()
    rep.probe["estimated_variant"] = variant
    return assessed, alt, f"golfrig's {variant} club"


def _one_parameter(rep: Report, vendor, xg, h, ref, ref_text, given) -> bool:
    """Still not explained: which single parameter would explain it? True if one does
    (the finding added)."""
    est = estimate_parameters(vendor, xg, h, ref)
    rep.probe["estimated"] = {n: v for n, v, _ in est}
    if not est:
        return False
    rep.add("error" if given else "warning", "parameters",
            f"the pulse responses do not match {ref_text}; they match golfrig's "
            "plant with one parameter changed: " + " or ".join(
                f"{n} = {v:.4g} (not {getattr(ref, n):.4g})" for n, v, _ in est[:3]),
            "check that parameter of the FMU and give check-plant the vendor's value "
            "(--param NAME=VALUE, or bind it as a golfrig parameter in the mapping)")
    return True


def _factor_findings(rep: Report, m, resolved, ratios, factors, misfit, ref_text,
                     given) -> dict:
    """Findings for the explained ratios: agreement, or a factor per signal (sign flip,
    parameters differ, a unit error with the corrected factor). Returns the factors the
    start state is read through (none when the ratios are not explained at all)."""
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
        newf = fmt_factor(link.scale / f)
        line = (f" (mapping line {m.lines[name]})" if m is not None and name in m.lines else "")
        if f < 0 and abs(abs(f) - 1.0) <= RATIO_TOL:
            rep.add("error", name, f"sign flip: {what} is reversed (ratio {f:.3f})",
                    f"negate the factor of the {name} connection{line}: "
                    f"{fmt_factor(-link.scale)}")
        elif 0 < f and PARAM_BAND[0] <= f <= PARAM_BAND[1]:
            rep.add("error" if given else "warning", name,
                    f"{what} is {f:.3f} x golfrig's with {ref_text}: the FMU's parameters "
                    "probably differ", "give check-plant the vendor's parameters (--variant, "
                    "--param, or golfrig parameters bound in the mapping)")
        else:
            named = describe_factor(f)
            if named:  # snap to the named conversion (the probe measures it to ~1e-4)
                ref_f = next(r for r, t in NAMED_FACTORS if t == named)
                newf = fmt_factor(link.scale / math.copysign(ref_f, f))
            rep.add("error", name, f"{what} is {f:.4g} x golfrig's"
                    + (f" ({named})" if named else "") + (" and reversed" if f < 0 else ""),
                    f"set the factor of the {name} connection{line} to {newf}")
    return factors


def _posture_finding(rep: Report, name, x, want, unit, scale, raw, link) -> None:
    """A start angle off golfrig's address posture: fixed by the factor, or an offset."""
    fixed = scale * raw + link.offset
    if abs(fixed - want) <= POSTURE_TOL:
        rep.add("info", name, f"reads {x:.6g} {unit} at t = 0; with the factor "
                f"fixed above it reads {fixed:.6g} {unit} (address posture)")
        return
    new_offset = want - scale * raw
    hint = ""
    if name == "theta1" and abs(abs(new_offset - link.offset) - math.pi) < 0.05:
        hint = " (the vendor's angle is probably measured from the upward vertical)"
    elif name == "theta1" and abs(abs(new_offset - link.offset) - math.pi / 2) < 0.05:
        hint = " (the vendor's angle is probably measured from the horizontal)"
    rep.add("error", name, f"zero-position mismatch: reads {x:.6g} {unit} at t = 0 "
            f"where golfrig's plant starts at {want:g} {unit} (address posture, "
            f"hanging down){hint}",
            f"if the FMU starts in the address posture, set the offset of the {name} "
            f"connection to {fmt_factor(new_offset)} (now "
            f"{fmt_factor(link.offset)}); otherwise bind its initial-angle parameter")


def _start_findings(rep: Report, resolved, outs, x0, factors, by_name) -> None:
    """The start state, read through the corrected factors: posture and start push.
    Leaves ``{name: (corrected scale, raw vendor value)}`` in ``rep.probe["corrected"]``."""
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
            _posture_finding(rep, name, x0[i], want, unit, scale, raw, link)
        elif name.startswith("dtheta") and abs(scale * raw + link.offset - want) > RATE_TOL:
            cand = start_candidate(by_name or {}, name[-1], Link(link.name, scale,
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


def run_probe(rep: Report, fmu_path, m, resolved, h, reference=None, ref_text="",
              by_name=None) -> None:
    """The open-loop probe of ``fmu_path`` through mapping ``m`` (``resolved``: the
    contract signals -> (variable, link) of the static check) at macro step ``h`` [s],
    compared with ``reference`` (PlantParams; default golfrig's light club, named
    ``ref_text``). ``by_name``: the FMU's variables, for start-push candidates."""
    from fmu_src.model.params import plant_params

    full = _vendor_probe(rep, fmu_path, m, resolved, h)
    if full is None:
        return
    outs = [s.name for s in C.required("plant", "output")]
    vendor = {k: [row[:len(outs)] for row in rows] for k, rows in full.items()}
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
    assessed = _assess(vendor, xg, h, ref)
    if not assessed[0]:
        rep.add("error", "probe", "golfrig's plant shows no response to the pulses (internal)")
        return
    if assessed[3][0] or assessed[3][1]:  # not explained by signs and units
        assessed, ref, ref_text = _other_variant(rep, vendor, xg, h, ref, ref_text, given,
                                                 assessed)
    ratios, factors, misfit, key = assessed
    if (key[0] or key[1]) and _one_parameter(rep, vendor, xg, h, ref, ref_text, given):
        return
    rep.probe["ratios"] = {f"{k[0]}->{k[1]}": v[0] for k, v in ratios.items()}
    rep.probe["factors"], rep.probe["misfit"] = dict(factors), misfit
    factors = _factor_findings(rep, m, resolved, ratios, factors, misfit, ref_text, given)
    _applied(rep, m, resolved, full, len(outs), factors)
    _start_findings(rep, resolved, outs, x0, factors, by_name)
