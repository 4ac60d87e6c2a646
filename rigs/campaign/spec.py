"""A campaign file (issue 14): its schema, its parsing and its validation into cases.

A campaign file (TOML, ``format_version = 1``; ``docs/campaign.md``) names the FMUs (the
golfrig plant, a vendor plant FMU with its SSP mapping, or a HIL robot emulator on
loopback; the energy or the tracking controller), a base scenario, the axes to vary (grid
lists and ranges, seeded random draws, the planner's family of robots, the macro step, the
master's coupling, plant/model/gain/mismatch/HIL-fault settings) and
the requirements (:class:`rigs.verify.requirements.SwingSpec` thresholds and tolerance tubes,
:class:`rigs.verify.requirements.Funnel`). :func:`load_campaign` checks the whole file, every
case's scenario and every FMU (and mapping) it names before any case runs, and returns the
:class:`Campaign` with its :class:`Case` list; a bad file raises :class:`CampaignError`
naming the key and its line. Running the cases: :mod:`rigs.campaign.runner`.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import random
import re
from pathlib import Path

from rigs.campaign.report import fmt_value

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

FORMAT_VERSION = 1
#: The swing requirements, in the order of :func:`rigs.verify.requirements.evaluate` (funnels and,
#: on a HIL plant, ``hil_link`` follow).
REQUIREMENTS = ("speed", "finish", "torque_limits", "slew", "tau1_smoothness",
                "shoulder_range", "stop_peak")

_BASE_KEYS = {"mode", "v_x", "theta_f", "variant", "h", "t_end", "controller", "coupling",
              "gains", "plant", "model", "mismatch", "hil", "uncertainty"}
_SCALAR_AXES = {"mode", "v_x", "theta_f", "variant", "h", "t_end", "controller",
                "coupling"}
_GROUPS = ("gains", "plant", "model", "mismatch", "hil")
_TOP_KEYS = {"format_version", "name", "fmus", "base", "axes", "draws", "family",
             "requirements", "funnel", "planning"}
_FMU_KEYS = {"plant", "controller", "plant_fmu", "controller_fmu", "tracking_fmu",
             "hil_stub_fmu", "vendor_fmu", "mapping", "isolate", "native"}
#: ``[planning]`` (issue 26, :mod:`rigs.campaign.warm`): its keys and their defaults
PLANNING = {"warm": False, "anchors": 8, "tries": 3}
#: the (controller, plant) kinds whose plant FMU ``isolate = true`` runs in a child process
ISOLATABLE = (("energy", "golfrig"), ("energy", "vendor"))
CONTROLLERS = ("energy", "tracking")
PLANTS = ("golfrig", "hil", "vendor")
#: HIL settings (group ``hil``): fault proxy rates and times, its seed, the link limits.
_HIL_KEYS = ("loss", "delay", "jitter", "corrupt", "duplicate", "reorder", "seed",
             "max_rtt", "max_late_steps")
_FUNNEL_KEYS = {"name", "signal", "reference", "column", "atol_t", "atol", "rtol",
                "t_start", "t_stop"}


class CampaignError(ValueError):
    """A bad campaign file: the message names the file, the key and (when found) its line."""


@dataclasses.dataclass
class Case:
    key: str          # canonical "name=value;..." of the axis values: the resume key
    values: dict      # axis name -> value
    scenario: object  # rigs.plan.scenarios.Scenario (unplanned)
    spec: object      # rigs.verify.requirements.SwingSpec
    index: int = 0    # position in the campaign (figure folder caseNNNN)
    run: dict = dataclasses.field(default_factory=dict)  # plant, controller, mismatch, hil


@dataclasses.dataclass
class Campaign:
    path: Path
    name: str
    axes: tuple       # axis names, in column order
    cases: list       # Case
    requirements: tuple = REQUIREMENTS  # verdict names, in column order
    fmus: dict = dataclasses.field(default_factory=dict)  # name -> path given by the file
    needs: tuple = ("plant", "controller")  # the FMUs the cases run
    mapping: object = None  # plant = "vendor": its rigs.plants.mapping.Mapping (None: ours)
    plant: str = "golfrig"  # [fmus] plant
    isolate: bool = False  # [fmus] isolate: each case's plant FMU in a child process
    native: bool = False  # [fmus] native: the native FMUs judge (GolfrigPlantNative.fmu, ...)
    planning: dict | None = None  # [planning] with warm = true (rigs.campaign.warm); None: off


def isolation_problem(camp: Campaign) -> str | None:
    """Why the cases of ``camp`` cannot run their plant FMU in a child process (None:
    they can): only the energy controller's golfrig and vendor plant cases do."""
    bad = sorted({(c.run["controller"], c.run["plant"]) for c in camp.cases} -
                 set(ISOLATABLE))
    if bad:
        return (f"controller {bad[0][0]!r} on plant {bad[0][1]!r}: isolation runs the "
                f"plant FMU of the energy controller's golfrig or vendor plant cases only")
    return None


def isolate(camp: Campaign) -> Campaign:
    """``camp`` with every case's plant FMU in a child process (``golfrig campaign
    --isolate``, ``[fmus] isolate = true``); :class:`CampaignError` when a case cannot
    (:func:`isolation_problem`). Isolation changes no result: it is not in the case keys."""
    msg = isolation_problem(camp)
    if msg:
        raise CampaignError(f"{camp.path}: isolate: {msg}")
    for c in camp.cases:
        c.run["isolate"] = True
    camp.isolate = True
    return camp


def _line_of(text: str, table: str | None, key: str) -> int | None:
    """The 1-based line of ``key =`` inside ``[table]`` (or the top level), else None."""
    lines = text.splitlines()
    start = 0
    if table:
        hdr = re.compile(r"^\s*\[\[?\s*" + re.escape(table) + r"\s*\]")
        start = next((i + 1 for i, s in enumerate(lines) if hdr.match(s)), None)
        if start is None:
            return None
    pat = re.compile(r'^\s*(?:"' + re.escape(key) + r'"|' + re.escape(key) + r")\s*=")
    for i in range(start, len(lines)):
        if table and re.match(r"^\s*\[", lines[i]):
            break
        if pat.match(lines[i]):
            return i + 1
    return start if table else None


def _err(path, text, table, key, msg) -> CampaignError:
    line = _line_of(text, table, key.split(".")[-1] if table not in ("axes", "draws")
                    else key)
    where = f"{path}:{line}" if line else str(path)
    name = f"{table}.{key}" if table else key
    return CampaignError(f"{where}: {name}: {msg}")


def _known_params():
    from fmu_src.model.params import CONTROLLER_TABLE, PLANT_TABLE
    from rigs.robots.mismatch import MISMATCH

    gains = {p.name for p in CONTROLLER_TABLE} - {"mode", "v_x", "theta_f"}
    plant = {p.name for p in PLANT_TABLE}
    return {"gains": gains, "plant": plant, "model": plant,
            "mismatch": set(MISMATCH) | {"tau_c1", "tau_c2"}, "hil": set(_HIL_KEYS)}


def _check_axis_name(name, known):
    if name in _SCALAR_AXES:
        return None
    group, _, p = name.partition(".")
    if group in _GROUPS and p:
        if p not in known[group]:
            return f"unknown {group} parameter {p!r}; known: {sorted(known[group])}"
        return None
    return (f"unknown parameter {name!r}; allowed: {sorted(_SCALAR_AXES)} or "
            + ", ".join(f"{g}.NAME" for g in _GROUPS))


def _number(v, what):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{what} = {v!r} is not a finite number")
    return float(v)


def _axis_values(spec) -> list:
    """The values of one grid axis: a non-empty list, or {start, stop, step} (stop included
    within 1e-9 of a step)."""
    if isinstance(spec, list):
        if not spec:
            raise ValueError("an empty list: give at least one value")
        return list(spec)
    if isinstance(spec, dict):
        extra = set(spec) - {"start", "stop", "step"}
        if extra or len(spec) != 3:
            raise ValueError(f"a range is {{start, stop, step}}; got keys {sorted(spec)}")
        a, b, s = (_number(spec[k], k) for k in ("start", "stop", "step"))
        if s <= 0:
            raise ValueError(f"step = {s!r}: allowed step > 0")
        if b < a:
            raise ValueError(f"impossible range: stop = {b!r} < start = {a!r}")
        n = int(math.floor((b - a) / s + 1e-9)) + 1
        if n > 100000:
            raise ValueError(f"{n} values: at most 100000 per axis")
        return [round(a + k * s, 12) for k in range(n)]
    raise ValueError(f"{spec!r}: an axis is a list of values or a table {{start, stop, step}}")


def _draws(d: dict) -> list:
    """``[draws]``: ``n``, ``seed`` and per parameter ``{dist = "uniform", low, high}`` or
    ``{dist = "normal", mean, sd}``: n cases of independent draws (zipped, not crossed)."""
    n, seed = d.get("n"), d.get("seed")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise CampaignError(("n", f"n = {n!r}: allowed an integer >= 1"))
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise CampaignError(("seed", f"seed = {seed!r}: an integer seed is required"))
    rng = random.Random(seed)
    cols = {}
    for name in (k for k in d if k not in ("n", "seed")):
        s = d[name]
        if not isinstance(s, dict) or "dist" not in s:
            raise CampaignError((name, "a draw is {dist = \"uniform\", low, high} or "
                                       "{dist = \"normal\", mean, sd}"))
        try:
            if s["dist"] == "uniform" and set(s) == {"dist", "low", "high"}:
                lo, hi = _number(s["low"], "low"), _number(s["high"], "high")
                if hi < lo:
                    raise ValueError(f"impossible range: high = {hi!r} < low = {lo!r}")
                cols[name] = ("uniform", lo, hi)
            elif s["dist"] == "normal" and set(s) == {"dist", "mean", "sd"}:
                mu, sd = _number(s["mean"], "mean"), _number(s["sd"], "sd")
                if sd < 0:
                    raise ValueError(f"sd = {sd!r}: allowed sd >= 0")
                cols[name] = ("normal", mu, sd)
            else:
                raise ValueError(f"dist = {s['dist']!r} with keys {sorted(s)}: allowed "
                                 "uniform {low, high} or normal {mean, sd}")
        except ValueError as e:
            raise CampaignError((name, str(e))) from None
    # one draw per parameter per case, in file order: reproducible
    return [{k: (rng.uniform(a, b) if dist == "uniform" else rng.gauss(a, b))
             for k, (dist, a, b) in cols.items()} for _ in range(n)]


def _family(d: dict) -> list:
    """``[family]``: ``members`` robots of :func:`rigs.robots.family.draw_family` (``seed``,
    default 2026), as an axis ``member`` (its index) whose value sets the plant."""
    from rigs.robots.family import draw_family

    n, seed = d.get("members"), d.get("seed", 2026)
    extra = set(d) - {"members", "seed"}
    if extra:
        raise CampaignError((sorted(extra)[0], "unknown key; allowed: members, seed"))
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 100000:
        raise CampaignError(("members", f"members = {n!r}: allowed an integer in [1, 100000]"))
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise CampaignError(("seed", f"seed = {seed!r}: an integer seed is required"))
    return draw_family(n, seed)


def _read_reference(path: Path, column: str):
    """(times, values) of ``column`` in a golfrig results CSV (``swing.csv``) or any CSV
    with a ``time`` column and that column (headers may carry `` [unit]``)."""
    with path.open(newline="", encoding="utf-8") as f:
        rows = [r for r in csv.reader(ln for ln in f if not ln.startswith("#")) if r]
    if len(rows) < 3:
        raise ValueError(f"{path}: fewer than two data rows")
    names = [h.split(" [")[0].strip() for h in rows[0]]
    for need in ("time", column):
        if need not in names:
            raise ValueError(f"{path}: no column {need!r}; columns: {names}")
    i, j = names.index("time"), names.index(column)
    try:
        t = tuple(float(r[i]) for r in rows[1:])
        v = tuple(float(r[j]) for r in rows[1:])
    except (ValueError, IndexError) as e:
        raise ValueError(f"{path}: not a number table: {e}") from None
    return t, v


def _funnels(path, text, doc) -> tuple:
    """``[[funnel]]`` tables: tolerance tubes (:class:`rigs.verify.requirements.Funnel`)."""
    from rigs.verify.requirements import Funnel

    items = doc.get("funnel", [])
    if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
        raise _err(path, text, None, "funnel", "a tube is a [[funnel]] table")
    out, names = [], set(REQUIREMENTS) | {"hil_link"}
    for f in items:
        bad = set(f) - _FUNNEL_KEYS
        if bad:
            raise _err(path, text, "funnel", sorted(bad)[0],
                       f"unknown key; allowed: {sorted(_FUNNEL_KEYS)}")
        for k in ("name", "signal", "reference"):
            if not isinstance(f.get(k), str) or not f.get(k):
                raise _err(path, text, "funnel", k, f"{k} is required (a string)")
        name = f["name"]
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) or name in names:
            raise _err(path, text, "funnel", "name", f"{name!r}: a new identifier, not "
                       f"one of {sorted(names)}")
        names.add(name)
        ref = (path.parent / f["reference"]).resolve()
        try:
            t, v = _read_reference(ref, f.get("column", f["signal"]))
        except (OSError, UnicodeDecodeError, ValueError) as e:
            raise _err(path, text, "funnel", "reference", f"cannot read the reference: "
                       f"{e}") from None
        from rigs.cosim.results import UNITS
        try:
            kw = {k: _number(f[k], k) for k in ("atol_t", "atol", "rtol", "t_start", "t_stop")
                  if k in f}
            out.append(Funnel(name, f["signal"], t, v, unit=UNITS.get(f["signal"], ""), **kw))
        except ValueError as e:
            key = next((k for k in ("signal", "atol_t", "atol", "rtol", "t_stop")
                        if k in str(e)), "name")
            raise _err(path, text, "funnel", key, str(e)) from None
    return tuple(out)


def _fmus(path, text, doc) -> tuple[str, str, dict, object]:
    """``[fmus]``: the plant (golfrig | hil | vendor), the controller (energy | tracking),
    optional FMU files (relative to the campaign file; default: the built ones) and, for
    a vendor plant, its FMU (``vendor_fmu``, required) and SSP mapping (``mapping``, read
    by :func:`rigs.plants.mapping.load_mapping`; without one the plant must use golfrig's
    names, as ``golfrig swing --plant FILE`` without ``--mapping``)."""
    f = doc.get("fmus", {})
    if not isinstance(f, dict):
        raise _err(path, text, None, "fmus", "must be a table")
    for k in f:
        if k not in _FMU_KEYS:
            raise _err(path, text, "fmus", k, f"unknown key; allowed: {sorted(_FMU_KEYS)}")
    plant, ctrl = f.get("plant", "golfrig"), f.get("controller", "energy")
    if plant not in PLANTS:
        raise _err(path, text, "fmus", "plant", f"{plant!r}: allowed {list(PLANTS)} (a "
                   f"vendor plant: plant = \"vendor\" with vendor_fmu and mapping)")
    if ctrl not in CONTROLLERS:
        raise _err(path, text, "fmus", "controller", f"{ctrl!r}: allowed {list(CONTROLLERS)}")
    if plant == "vendor":
        if "vendor_fmu" not in f:
            raise _err(path, text, "fmus", "plant", 'plant = "vendor" needs vendor_fmu = '
                       '"FILE.fmu" (and its SSP mapping = "FILE.ssd")')
        if "plant_fmu" in f:
            raise _err(path, text, "fmus", "plant_fmu", "plant_fmu is golfrig's own plant; "
                       "a vendor plant is vendor_fmu")
        if ctrl != "energy":
            raise _err(path, text, "fmus", "controller", f"{ctrl!r}: a vendor plant runs "
                       "the energy controller in a campaign (golfrig swing's run)")
    else:
        for k in ("vendor_fmu", "mapping"):
            if k in f:
                raise _err(path, text, "fmus", k, f"{k} is for a vendor plant (plant = "
                           f"\"vendor\"), not for plant = {plant!r}")
    files = {}
    for k in ("plant_fmu", "controller_fmu", "tracking_fmu", "hil_stub_fmu", "vendor_fmu"):
        if k in f:
            p = (path.parent / str(f[k])).resolve()
            msg = fmu_problem(p)
            if msg:
                raise _err(path, text, "fmus", k, msg)
            files[k[:-4]] = p
    mapping = None
    if "mapping" in f:
        from rigs.plants.mapping import load_mapping

        try:  # the mapping's own message names its file, line and element
            mapping = load_mapping((path.parent / str(f["mapping"])).resolve())
        except (OSError, ValueError) as e:
            raise _err(path, text, "fmus", "mapping", f"cannot use the mapping: {e}") from None
    return plant, ctrl, files, mapping


def fmu_problem(p) -> str | None:
    """Why the FMU file ``p`` cannot be used (None if fmpy reads its model description)."""
    from fmpy import read_model_description

    p = Path(p)
    if not p.is_file():
        return f"{p}: no such FMU file"
    try:
        md = read_model_description(str(p))
    except Exception as e:  # noqa: BLE001 - fmpy raises several kinds for a bad archive
        return f"{p}: unreadable FMU ({type(e).__name__}: {e})"
    if md.coSimulation is None:
        return f"{p}: not a co-simulation FMU"
    return None


def _groups_of(base: dict, values: dict) -> tuple[dict, dict]:
    kw = {k: v for k, v in base.items() if k not in _GROUPS}
    groups = {g: dict(base.get(g, {})) for g in _GROUPS}
    for name, v in values.items():
        if name in _SCALAR_AXES:
            kw[name] = v
        else:
            g, _, p = name.partition(".")
            groups[g][p] = v
    return kw, groups


def _scenario(base: dict, values: dict, member: dict | None, plant_kind: str,
              mapping=None):
    """The case's Scenario and its run settings (plant, controller, coupling, mismatch,
    hil, variant)."""
    from fmu_src.model.params import plant_params
    from rigs.cosim.master import COUPLINGS
    from rigs.hil.link import DEFAULT_MAX_LATE_STEPS, DEFAULT_MAX_RTT, LinkConfig
    from rigs.plan.scenarios import paper_scenario
    from rigs.plan.timing import run_timing
    from rigs.robots.mismatch import NO_MISMATCH, mismatch, robot_overrides

    kw, groups = _groups_of(base, values)
    uncertain = kw.pop("uncertainty", None)
    controller = kw.pop("controller")
    if controller not in CONTROLLERS:
        raise ValueError(f"controller = {controller!r}; allowed {list(CONTROLLERS)}")
    coupling = kw.pop("coupling", "gauss-seidel")
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling = {coupling!r}: allowed {list(COUPLINGS)}")
    if coupling != "gauss-seidel" and (controller == "tracking" or plant_kind == "hil"):
        raise ValueError(f"coupling = {coupling!r}: " + (
            "a hardware link steps at the robot's tick with the command of the state it "
            "returned (gauss-seidel)" if plant_kind == "hil" else "the tracking "
            "controller's experiment runs gauss-seidel only; use controller = \"energy\""))
    if plant_kind == "vendor":
        if groups["plant"] or member is not None:  # as golfrig swing --plant FILE --param
            raise ValueError("plant.* (or a family member) sets golfrig's own plant "
                             "parameters; a vendor plant takes its parameters from its "
                             "mapping; set the controller's model with model.NAME")
        if groups["mismatch"] or controller == "tracking":
            raise ValueError("a vendor plant runs the energy controller (controller = "
                             "\"energy\"), without mismatch.*: the vendor's robot is its own")
    plant = dict(groups["plant"])
    if member is not None:
        m = dict(member)
        kw["variant"] = m.pop("variant")
        plant = {**m, **plant}
    mode = kw.pop("mode", "planned")
    sc = paper_scenario(mode, gains=groups["gains"], plant=plant, model=groups["model"], **kw)
    mm = None
    if groups["mismatch"] or controller == "tracking":
        mm = mismatch(**{**NO_MISMATCH, **groups["mismatch"]})
        robot = robot_overrides(sc.model, mm)  # the robot: the model with the mismatch
        sc.pm = plant_params(variant=kw.get("variant", "light"),
                             **{**sc.model._asdict(), **robot})
    hil = None
    if plant_kind == "hil":
        from rigs.hil.faults import FaultConfig

        hil = {"max_rtt": DEFAULT_MAX_RTT, "max_late_steps": DEFAULT_MAX_LATE_STEPS,
               "seed": 1, **groups["hil"]}
        for k in ("max_late_steps", "seed"):
            if float(hil[k]) != int(hil[k]):
                raise ValueError(f"hil.{k} = {hil[k]!r}: allowed an integer")
            hil[k] = int(hil[k])
        LinkConfig(max_rtt=float(hil["max_rtt"]), max_late_steps=hil["max_late_steps"])
        FaultConfig(**{k: v for k, v in hil.items() if k not in ("max_rtt", "max_late_steps")})
        if controller != "energy":
            raise ValueError("the tracking controller is not run on a HIL plant in a "
                             "campaign; use controller = \"energy\"")
        if mm is not None:
            raise ValueError("mismatch.* on a HIL plant: the emulated robot takes plant.* "
                             "parameters")
        for k in ("motor_lag", "encoder_counts"):  # as golfrig swing --plant hil refuses
            if getattr(sc.pm, k) != 0.0:
                raise ValueError(f"plant.{k} = {getattr(sc.pm, k)!r}: the robot emulator "
                                 f"does not model it (its loop is plain RK4)")
    elif groups["hil"]:
        raise ValueError(f"hil.{sorted(groups['hil'])[0]} needs [fmus] plant = \"hil\"")
    if plant_kind == "vendor":  # golfrig swing's own rule for the mapping's parameters
        from types import SimpleNamespace

        from rigs.plants.check_plant import vendor_scenario

        args = SimpleNamespace(mode=mode, v_x=kw.get("v_x"), theta_f=kw.get("theta_f"),
                               gain=list(groups["gains"].items()),
                               variant=kw.get("variant", "light"), h=kw.get("h", 1e-3),
                               t_end=kw.get("t_end", 6.0),
                               model_param=list(groups["model"].items()))
        sc, _ = vendor_scenario(sc, args, mapping)
    sc.timing = run_timing(coupling, hil=plant_kind == "hil")  # planned as golfrig swing
    if uncertain is not None:  # [base] uncertainty: the set the plans are robust against
        from rigs.robots.uncertainty import uncertainty_set

        sc.uncertainty = uncertainty_set(uncertain, sc.model)
    return sc, dict(plant=plant_kind, controller=controller, coupling=coupling,
                    mismatch=mm, hil=hil, variant=kw.get("variant", "light"))


def load_campaign(path) -> Campaign:
    """Read and check a campaign file and build every case (none runs). Raises
    :class:`CampaignError` naming the file, the key and its line."""
    path = Path(path)
    text, doc = _read_file(path)
    plant_kind, controller, files, mapping = _fmus(path, text, doc)
    known = _known_params()
    base = _base(path, text, doc, known, controller)
    grid = _grid(path, text, doc, known)
    members, grid = _family_axis(path, text, doc, plant_kind, grid)
    draw_rows = _draw_rows(path, text, doc, known, grid)
    if plant_kind == "vendor":  # as golfrig swing --plant FILE refuses --param
        _refuse_vendor_groups(path, text, doc, base, grid)
    req = _requirements(path, text, doc)
    funnels = _funnels(path, text, doc)
    names = list(grid) + list(draw_rows[0])
    cases = _cases(path, text, names, base, grid, draw_rows, members, plant_kind, mapping,
                   req, funnels)
    reqs = REQUIREMENTS + (("hil_link",) if plant_kind == "hil" else ()) + tuple(
        f.name for f in funnels)
    needs = {("energy", "golfrig"): ("plant", "controller"),
             ("tracking", "golfrig"): ("plant", "tracking"),
             ("energy", "hil"): ("hil_stub", "controller"),
             ("energy", "vendor"): ("vendor", "controller")}
    kinds = {(c.run["controller"], c.run["plant"]) for c in cases}
    need = tuple(sorted({n for k in kinds for n in needs[k]}))
    camp = Campaign(path, str(doc.get("name", path.stem)), tuple(names), cases, reqs, files,
                    need, mapping, plant_kind)
    camp.native = _native(path, text, doc, plant_kind, controller, files)
    camp.planning = _planning(path, text, doc)
    iso = doc.get("fmus", {}).get("isolate", False)
    if not isinstance(iso, bool):
        raise _err(path, text, "fmus", "isolate", f"{iso!r}: allowed true or false")
    if iso and isolation_problem(camp):
        raise _err(path, text, "fmus", "isolate", isolation_problem(camp))
    return isolate(camp) if iso else camp


def _native(path, text, doc, plant_kind, controller, files) -> bool:
    """``[fmus] native``: the cases judged through the native FMUs (``build_fmus.py
    --native``'s GolfrigPlantNative.fmu and GolfrigControllerNative.fmu, the same
    ``fmu_src`` maths generated to C) in place of the pythonfmu ones: golfrig's plant and
    the energy controller only, not with plant_fmu / controller_fmu given."""
    native = doc.get("fmus", {}).get("native", False)
    if not isinstance(native, bool):
        raise _err(path, text, "fmus", "native", f"{native!r}: allowed true or false")
    if native and (plant_kind, controller) != ("golfrig", "energy"):
        raise _err(path, text, "fmus", "native", "the native FMUs are golfrig's plant and "
                   "the energy controller: plant = \"golfrig\", controller = \"energy\"")
    given = sorted(k for k in ("plant", "controller") if k in files)
    if native and given:
        raise _err(path, text, "fmus", "native", f"native = true uses golfrig's native FMUs; "
                   f"{given[0]}_fmu gives another file")
    return native


def _planning(path, text, doc) -> dict | None:
    """``[planning]``: ``warm`` (true: anchors planned in full, every other case
    warm-started from its nearest, :mod:`rigs.campaign.warm`), ``anchors`` (per group of
    cases sharing speed, style, coupling, uncertainty set and given knobs) and ``tries``
    (the nearest anchors a case is warm-started from before its full plan). None: off."""
    d = doc.get("planning", {})
    if not isinstance(d, dict):
        raise _err(path, text, None, "planning", "must be a table")
    for k, v in d.items():
        if k not in PLANNING:
            raise _err(path, text, "planning", k, f"unknown key; allowed: {sorted(PLANNING)}")
        if k == "warm" and not isinstance(v, bool):
            raise _err(path, text, "planning", k, f"{v!r}: allowed true or false")
        if k != "warm" and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise _err(path, text, "planning", k, f"{v!r}: allowed an integer >= 1")
    out = {**PLANNING, **d}
    return out if out["warm"] else None


def _read_file(path: Path) -> tuple[str, dict]:
    """The file's text and its TOML document: only known top-level keys, the format this
    golfrig reads."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise CampaignError(f"{path}: cannot read the campaign file: {e}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CampaignError(f"{path}: not valid TOML: {e}") from None  # names line, column
    for k in doc:
        if k not in _TOP_KEYS:
            raise _err(path, text, None, k, f"unknown key; allowed: {sorted(_TOP_KEYS)}")
    if doc.get("format_version") != FORMAT_VERSION:
        raise _err(path, text, None, "format_version",
                   f"{doc.get('format_version')!r}: this golfrig reads format_version = "
                   f"{FORMAT_VERSION}")
    return text, doc


def _base(path, text, doc, known, controller) -> dict:
    """``[base]``: the scenario every case starts from (known keys and parameters only);
    its controller defaults to ``[fmus]``'s."""
    from rigs.cosim.master import COUPLINGS

    base = dict(doc.get("base", {}))
    for k, v in base.items():
        if k not in _BASE_KEYS:
            raise _err(path, text, "base", k, f"unknown key; allowed: {sorted(_BASE_KEYS)}")
        if k in _GROUPS:
            if not isinstance(v, dict):
                raise _err(path, text, "base", k, "must be a table of NAME = VALUE")
            for p in v:
                if p not in known[k]:
                    raise _err(path, text, f"base.{k}", p, f"unknown {k} parameter; known: "
                               f"{sorted(known[k])}")
    base.setdefault("controller", controller)
    u = base.get("uncertainty", [])
    if not (isinstance(u, list) and all(isinstance(x, str) for x in u)):
        raise _err(path, text, "base", "uncertainty", f"{u!r}: allowed a list of "
                   f"\"NAME=LO:HI\" or \"NAME=LO:HI:abs\" strings or \"none\" (as golfrig "
                   f"swing --uncertainty)")
    if base.get("coupling", COUPLINGS[0]) not in COUPLINGS:
        raise _err(path, text, "base", "coupling", f"{base['coupling']!r}: allowed "
                   f"{list(COUPLINGS)}")
    return base


def _grid(path, text, doc, known) -> dict:
    """``[axes]``: axis name -> its values (the grid is their cross product)."""
    from rigs.cosim.master import COUPLINGS

    axes = doc.get("axes", {})
    grid = {}
    for name, s in axes.items():
        msg = _check_axis_name(name, known)
        if msg:
            raise _err(path, text, "axes", name, msg)
        try:
            grid[name] = _axis_values(s)
        except ValueError as e:
            raise _err(path, text, "axes", name, str(e)) from None
        bad = [v for v in grid[name] if name == "coupling" and v not in COUPLINGS]
        if bad:
            raise _err(path, text, "axes", name, f"{bad[0]!r}: allowed {list(COUPLINGS)}")
    return grid


def _family_axis(path, text, doc, plant_kind, grid) -> tuple[list | None, dict]:
    """``[family]``: its robots (None without one) and the grid with the ``member`` axis
    first."""
    if "family" in doc and plant_kind == "vendor":
        raise _err(path, text, "family", "members", "a family member sets golfrig's own "
                   "plant parameters; a vendor plant takes its parameters from its mapping")
    if "family" not in doc:
        return None, grid
    if "variant" in grid or "variant" in doc.get("draws", {}):
        raise _err(path, text, "family", "members", "a family member sets the variant: "
                   "do not also vary variant")
    try:
        members = _family(doc["family"])
    except CampaignError as e:
        key, msg = e.args[0]
        raise _err(path, text, "family", key, msg) from None
    return members, {"member": list(range(len(members))), **grid}


def _draw_rows(path, text, doc, known, grid) -> list:
    """``[draws]``: one dict of drawn values per draw (``[{}]`` without draws)."""
    if "draws" not in doc:
        return [{}]
    d = doc["draws"]
    for name in d:
        if name in ("n", "seed"):
            continue
        msg = _check_axis_name(name, known)
        if msg or name in grid:
            raise _err(path, text, "draws", name, msg or "also a grid axis in [axes]")
    try:
        return _draws(d)
    except CampaignError as e:
        key, msg = e.args[0]
        raise _err(path, text, "draws", key, msg) from None


def _refuse_vendor_groups(path, text, doc, base, grid) -> None:
    """A vendor plant's campaign sets neither golfrig's plant parameters nor a mismatch
    (in ``[base]``, ``[axes]`` or ``[draws]``)."""
    why = {"plant": "sets golfrig's own plant parameters; a vendor plant takes its "
                    "parameters from its mapping (vary the controller's model with "
                    "model.NAME)",
           "mismatch": "builds a robot from golfrig's plant; the vendor's robot is its "
                       "own"}
    for g, msg in why.items():
        if base.get(g):
            raise _err(path, text, f"base.{g}", sorted(base[g])[0], f"{g}.* {msg}")
        for table, names_ in (("axes", grid), ("draws", doc.get("draws", {}))):
            bad = next((n for n in names_ if n.startswith(g + ".")), None)
            if bad:
                raise _err(path, text, table, bad, f"{g}.* {msg}")


def _requirements(path, text, doc) -> dict:
    """``[requirements]``: :class:`rigs.verify.requirements.SwingSpec` settings by name."""
    from rigs.verify.requirements import SwingSpec

    fields = {f.name for f in dataclasses.fields(SwingSpec)} - {"funnels"}
    req = doc.get("requirements", {})
    for k, v in req.items():
        if k not in fields:
            raise _err(path, text, "requirements", k,
                       f"unknown requirement setting; allowed: {sorted(fields)}")
        ok = isinstance(v, bool) if k in ("check_slew", "smooth_follow") else (
            not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
            and v >= 0)
        if not ok:
            raise _err(path, text, "requirements", k, f"{v!r}: allowed "
                       + ("true or false" if k in ("check_slew", "smooth_follow")
                          else "a number >= 0"))
    return req


def _cases(path, text, names, base, grid, draw_rows, members, plant_kind, mapping, req,
           funnels) -> list:
    """Every case: the grid's cross product, each with every draw, once per distinct axis
    values (its key), its scenario and its requirements."""
    from fmu_src.model.params import ParameterError
    from rigs.plan.scenarios import swing_spec

    cases, seen = [], set()
    for combo in itertools.product(*grid.values()):
        for drawn in draw_rows:
            values = dict(zip(grid, combo), **drawn)
            key = ";".join(f"{k}={fmt_value(values[k])}" for k in names)
            if key in seen:
                continue
            seen.add(key)
            axis_values = {k: v for k, v in values.items() if k != "member"}
            member = members[values["member"]] if members is not None else None
            try:
                sc, run = _scenario(base, axis_values, member, plant_kind, mapping)
            except (ParameterError, ValueError, TypeError) as e:
                bad = next((k for k in names if k.split(".")[-1] in str(e)), None)
                table = ("axes" if bad in grid else "draws") if bad else None
                raise _err(path, text, table, bad or "base",
                           f"case {key or '(base)'}: {e}") from None
            spec = dataclasses.replace(swing_spec(sc), **req, funnels=funnels)
            cases.append(Case(key, values, sc, spec, len(cases), run))
    return cases
