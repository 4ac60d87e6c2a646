"""A draft SSP mapping for a vendor plant FMU, inferred by the plant checker
(``golfrig check-plant --write-mapping``).

:func:`draft_mapping` picks the vendor variable for each contract signal by name and unit
(contract words and joint words in the variable names, unit dimensions), then corrects
signs, offsets and the start push from the open-loop probe (:mod:`rigs.plants.probe`,
through :func:`rigs.plants.check_plant.check_plant`) and, when the probe matches a golfrig
variant other than the reference, binds golfrig parameters to the vendor's parameters.
:func:`rigs.plants.mapping.write_mapping` writes the result.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from rigs.plants import contract as C
from rigs.plants.check_plant import check_plant
from rigs.plants.fmu_variables import (
    fmi_kind,
    joint_score,
    unit_conversion,
    unit_defs,
    unit_of,
)
from rigs.plants.mapping import Link, Mapping, load_mapping
from rigs.plants.probe import (
    NAMED_FACTORS,
    PARAM_BAND,
    POSTURE_TOL,
    RATE_TOL,
    RATIO_TOL,
    describe_factor,
    param_diff,
    start_candidate,
)

#: Words that name a contract signal's quantity in a vendor's variable names, and words that
#: rule it out (the joint words of :data:`rigs.plants.fmu_variables.JOINT_WORDS` are scored
#: by :func:`rigs.plants.fmu_variables.joint_score`).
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
    score = joint_score(sig.name, v.name)
    score += 3 * sum(1 for w in want if w in low)
    score -= 4 * sum(1 for w in avoid if w in low)
    return score


def _draft_pick(sig, variables, defs, used):
    """(variable, (a, b) unit conversion or None) for contract signal ``sig``, or None."""
    best = None
    for v in variables:
        if v.causality != sig.causality or v.name in used:
            continue
        kind = fmi_kind(v.type)
        if sig.type == "Boolean" and kind not in ("Boolean", "Integer"):
            continue
        if sig.type != "Boolean" and kind != sig.type:
            continue
        conv = None
        if sig.type == "Real":
            try:
                conv = (unit_conversion(unit_of(v), sig.unit, defs) if sig.causality == "output"
                        else unit_conversion(sig.unit, unit_of(v), defs))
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
    params = [v for v in variables if v.causality == "parameter" and fmi_kind(v.type) == "Real"]
    for n in names:
        joint, words = _PARAM_WORDS.get(n, (None, ()))
        best = None
        for v in params:
            low = v.name.lower()
            if not any(w in low for w in words) or any(w in low for w in ("init", "start")):
                continue
            score = joint_score("x" + joint, v.name) if joint else 0
            if joint and score <= 0:
                continue
            try:
                conv = unit_conversion(BY_NAME[n].unit, unit_of(v), defs)
            except C.UnitError:
                continue
            if best is None or score > best[0]:
                best = (score, v, conv or (1.0, 0.0))
        if best is None:
            missing.append(n)
        else:
            out[n] = Link(best[1].name, best[2][0], best[2][1])
    return out, missing


def _draft_names(fmu_path, variables, defs, notes) -> Mapping:
    """The first draft from the model description: one vendor variable per contract
    signal, by name and unit (notes say what could not be found)."""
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
    return Mapping(inputs=inputs, outputs=outputs, source=Path(fmu_path).name)


def _fix_factors(probe, inputs, outputs, notes) -> bool:
    """Correct the links by the probe's sign and unit factors (parameter-like factors are
    left alone), the applied torques by theirs, and tau_st with the wrist's sign. True if
    a link changed."""
    changed = False
    factors = probe.get("factors", {})
    for name, f in factors.items():
        if f == 1.0 or (f > 0 and PARAM_BAND[0] <= f <= PARAM_BAND[1]):
            continue
        named = describe_factor(f)
        g = (math.copysign(next(r for r, t in NAMED_FACTORS if t == named), f) if named else
             (-1.0 if abs(abs(f) - 1.0) <= RATIO_TOL else f))
        side = inputs if name in inputs else outputs
        lk = side[name]
        side[name] = Link(lk.name, lk.scale / g, lk.offset / g if name in inputs
                          else lk.offset)
        changed = True
        # a sign flip of a joint's angle or rate is a sign flip of the joint's convention:
        # apply it to the joint's other outputs only when the probe says so (it does)
    for name, f in probe.get("applied", {}).items():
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
    return changed


def _fix_start(probe, variables, outputs, params, notes) -> bool:
    """Offsets so that the start reads the address posture, and the start push bound to
    the vendor's initial-rate parameter. True if the draft changed."""
    changed = False
    for name, (scale, raw) in probe.get("corrected", {}).items():
        want = C.START_STATE[name]
        lk = outputs[name]
        if name.startswith("theta") and abs(scale * raw + lk.offset - want) > POSTURE_TOL:
            outputs[name] = Link(lk.name, lk.scale, want - lk.scale * raw)
            notes.append(f"{name}: offset {want - lk.scale * raw:.6g} so that the start "
                         "reads the address posture (check the FMU starts there)")
            changed = True
        elif name.startswith("dtheta") and abs(scale * raw + lk.offset - want) > RATE_TOL:
            cand = start_candidate({v.name: v for v in variables}, name[-1], lk, want)
            if cand and cand[0] not in params:
                params[cand[0]] = cand[1]
                notes.append(f"{name}: start push bound as '{cand[0]}' = {cand[1]:.6g}")
                changed = True
            elif not cand:
                notes.append(f"{name}: starts at {scale * raw + lk.offset:.6g}, golfrig at "
                             f"{want:g}: no initial-rate parameter found; bind it by hand")
    return changed


def _bind_variant(variant, reference, variables, defs, params, model, model_links,
                  notes) -> bool:
    """The probe matches golfrig's ``variant`` club: bind the golfrig parameters where it
    differs from ``reference`` to the vendor's parameters. True if bound."""
    from fmu_src.model.params import plant_params

    ref = reference if reference is not None else plant_params()
    alt = plant_params(variant=variant)
    names = param_diff(alt, ref)
    links, missing = _draft_params(names, variables, defs)
    if missing:
        notes.append(f"the probe matches golfrig's {variant} club, but no vendor "
                     f"parameter was found for {', '.join(missing)}: run with "
                     f"--variant {variant}")
        return False
    for n in names:
        model[n] = getattr(alt, n)
        model_links[n] = links[n]
        params[links[n].name] = links[n].scale * model[n] + links[n].offset
    notes.append(f"the probe matches golfrig's {variant} club: bound "
                 + ", ".join(f"{n} -> '{links[n].name}'" for n in names))
    return True


def draft_mapping(fmu_path, mapping=None, h: float = 1e-3, reference=None,
                  iterations: int = 3):
    """The best :class:`Mapping` the checker can infer for ``fmu_path``, and notes.

    Names and units from the model description (contract words and joint words in the
    variable names, unit dimensions), then signs, offsets, the start push and (when the
    probe matches a golfrig variant other than ``reference``) golfrig parameters bound to
    the vendor's parameters, from the probe; repeated until the probe finds nothing to fix
    (at most ``iterations`` probes). Starts from ``mapping`` if given.
    """
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path), validate=False)
    defs = unit_defs(md)
    variables = list(md.modelVariables)
    notes = []
    if mapping is not None and not isinstance(mapping, Mapping):
        mapping = load_mapping(mapping)
    if mapping is None:
        mapping = _draft_names(fmu_path, variables, defs, notes)
        if not all(s.name in mapping.inputs or s.name in mapping.outputs
                   for s in C.PLANT if s.required):
            return mapping, notes
    for _ in range(iterations):
        rep = check_plant(fmu_path, mapping, probe=True, h=h, reference=reference)
        if rep.probe is None:
            notes.append("the probe did not run: " + "; ".join(
                f.message for f in rep.of("error")))
            break
        inputs, outputs = dict(mapping.inputs), dict(mapping.outputs)
        changed = _fix_factors(rep.probe, inputs, outputs, notes)
        params = dict(mapping.parameters)
        model, model_links = dict(mapping.model), dict(mapping.model_links)
        changed = _fix_start(rep.probe, variables, outputs, params, notes) or changed
        variant = rep.probe.get("estimated_variant")
        if variant is not None and not model:
            changed = _bind_variant(variant, reference, variables, defs, params, model,
                                    model_links, notes) or changed
        mapping = dataclasses.replace(mapping, inputs=inputs, outputs=outputs,
                                      parameters=params, model=model, model_links=model_links,
                                      lines={})
        if not changed:
            break
    return mapping, notes
