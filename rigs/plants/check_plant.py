"""The plant checker: can this FMU replace golfrig's plant, and if not, what to change.

:func:`check_plant` reads the FMU's model description (fmpy, FMI 2.0 and 3.0) and checks
it against the plant contract (:mod:`rigs.plants.contract`) through an optional mapping
(:mod:`rigs.plants.mapping`): every required signal present with the right causality, type,
variability and unit (the mapping's factor must match the unit conversion), optional
signals, vendor inputs nobody drives, bound parameters, and the capability flags the
master relies on (:mod:`rigs.plants.static_check`). Each finding has a severity and a
suggested fix (:mod:`rigs.plants.check_report`).

With ``probe=True`` it also runs the FMU open loop and compares it with golfrig's plant
dynamics (:mod:`rigs.plants.probe`: start posture, torque-pulse responses explained as
sign, unit or parameter factors). :mod:`rigs.plants.mapping_draft` turns the findings
into a draft mapping; the command ``golfrig check-plant`` is :mod:`rigs.cli.check_plant`.

The helpers ``golfrig swing --plant FMU`` (and a campaign's vendor plant) use are here
too: :func:`usable_plant_fmu` (a file the master cannot load is refused in one line before
any work), :func:`swing_precheck`, :func:`vendor_scenario`, :func:`describe_links`,
:func:`format_links` and :func:`torque_row`.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from pathlib import Path

from rigs.plants import contract as C
from rigs.plants.check_report import PlantFileError, Report
from rigs.plants.fmu_variables import fmt_factor
from rigs.plants.mapping import Mapping, MappingError, load_mapping
from rigs.plants.probe import param_diff, run_probe
from rigs.plants.static_check import check_capabilities, check_signals

__all__ = ["PlantFileError", "Report", "check_plant", "describe_links", "format_links",
           "swing_precheck", "torque_row", "usable_plant_fmu", "vendor_scenario"]


def _read_fmu(fmu_path: Path):
    """``(names in the zip, fmpy model description)``; PlantFileError (one line naming the
    file and the problem) if it is not a readable, intact FMU archive."""
    from fmpy import read_model_description

    try:
        with zipfile.ZipFile(fmu_path) as zf:
            names = set(zf.namelist())
            damaged = zf.testzip()  # every member's CRC-32: a flipped or cut byte shows here
        if damaged is not None:
            raise PlantFileError(f"{fmu_path}: damaged FMU (zip) file: the member "
                                 f"{damaged!r} fails its CRC-32 check")
        if "modelDescription.xml" not in names:
            raise PlantFileError(f"{fmu_path}: not an FMU: the zip has no "
                                 "modelDescription.xml")
        md = read_model_description(str(fmu_path), validate=False)
    except PlantFileError:
        raise
    except FileNotFoundError:
        raise PlantFileError(f"{fmu_path}: no such file") from None
    except IsADirectoryError:
        raise PlantFileError(f"{fmu_path}: is a folder, not an FMU file") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError,
            NotImplementedError, zlib.error) as e:
        raise PlantFileError(f"{fmu_path}: not an FMU (zip) file: "
                             f"{_one_line(e)}") from None
    except Exception as e:  # noqa: BLE001 - fmpy raises plain Exceptions for bad XML
        raise PlantFileError(f"{fmu_path}: cannot read modelDescription.xml: "
                             f"{_version_hint(fmu_path) or _one_line(e)}") from None
    return names, md


def _version_hint(fmu_path) -> str:
    """Why fmpy may have failed on a model description: its fmiVersion ("" if it is 2.0/3.x
    or cannot be found). Read as bytes with a regex: nothing is parsed or evaluated."""
    import re

    try:
        with zipfile.ZipFile(fmu_path) as zf, zf.open("modelDescription.xml") as fh:
            head = fh.read(4096)
    except Exception:  # noqa: BLE001 - only a hint
        return ""
    m = re.search(rb'fmiVersion\s*=\s*["\']([^"\']{0,20})["\']', head)
    if m is None:
        return "no fmiVersion attribute (the master imports FMI 2.0 and 3.0 only)"
    v = m.group(1).decode("ascii", "replace")
    ok = v == "2.0" or v.startswith("3.")
    return "" if ok else f"fmiVersion = {v!r}: the master imports FMI 2.0 and 3.0 only"


def _one_line(exc: BaseException) -> str:
    """An exception as one line of text (its type when it has no message)."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def usable_plant_fmu(fmu_path) -> None:
    """Refuse, before any work, a file the master cannot even load as a co-simulation FMU:
    not a zip, a damaged or truncated one, no or an unreadable modelDescription.xml, no
    CoSimulation element, an FMI version other than 2.0/3.0, no binary for this platform.
    Raises :class:`PlantFileError` (one line naming the file and the problem); what the
    contract check reports (signals, units, capabilities) is :func:`check_plant`'s."""
    import fmpy

    fmu_path = Path(fmu_path)
    names, md = _read_fmu(fmu_path)
    version = str(md.fmiVersion or "")
    if version != "2.0" and not version.startswith("3.0"):
        raise PlantFileError(f"{fmu_path}: fmiVersion = {version!r}: the master imports FMI "
                             "2.0 and 3.0 only")
    cs = md.coSimulation
    if cs is None or not cs.modelIdentifier:
        raise PlantFileError(f"{fmu_path}: modelDescription.xml has no CoSimulation element "
                             "(with a modelIdentifier): not a co-simulation FMU")
    plat = fmpy.platform_tuple if version.startswith("3") else fmpy.platform
    lib = f"binaries/{plat}/{cs.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if lib not in names:
        raise PlantFileError(f"{fmu_path}: no {lib} in the FMU: no binary for this "
                             "platform")


def _probe_if_steppable(rep: Report, fmu_path, md, mapping, resolved, h, reference,
                        reference_text) -> None:
    """Run the probe when every required signal resolved and the FMU can be stepped, with
    the reference robot of :func:`check_plant` (else an info finding says why not)."""
    required = [s.name for s in C.PLANT if s.required]
    if md.coSimulation is None or not all(n in resolved for n in required) or \
            any(f.signal in ("binary", "variable step") and f.severity == "error"
                for f in rep.findings):
        rep.add("info", "probe", "not run: fix the errors above first (every required "
                "signal must resolve and the FMU must be steppable)")
        return
    ref_text = ""
    if reference is None and mapping is not None and mapping.model:
        from fmu_src.model.params import plant_params
        reference = plant_params(**mapping.model)
        ref_text = ("the mapping's golfrig parameters ("
                    + ", ".join(f"{k} = {v:.6g}" for k, v in mapping.model.items())
                    + ")")
    elif reference is not None:
        ref_text = reference_text or "the parameters given"
    run_probe(rep, fmu_path, mapping, resolved, h, reference, ref_text,
              {v.name: v for v in md.modelVariables})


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
    fmu_path = Path(fmu_path)
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"h = {h!r} s must be finite and > 0")
    if mapping is not None and not isinstance(mapping, Mapping):
        mapping = load_mapping(mapping)
    names, md = _read_fmu(fmu_path)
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
    check_capabilities(rep, md, names, h)
    resolved = check_signals(rep, md, mapping)
    if probe:
        _probe_if_steppable(rep, fmu_path, md, mapping, resolved, h, reference,
                            reference_text)
    return rep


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
    # what the options set beyond the parameters stays: the uncertainty set the plan is
    # made robust against (relative to the model, so it carries over), the plan style and
    # the timing
    new.uncertainty, new.style, new.timing = sc.uncertainty, sc.style, sc.timing
    changed = param_diff(new.model, sc.model)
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
                           rule=rule.format(s=fmt_factor(lk.scale), o=fmt_factor(lk.offset)))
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
