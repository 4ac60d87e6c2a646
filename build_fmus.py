"""Build golfrig's two FMI 2.0 co-simulation FMUs (pythonfmu 0.7.0) and post-process them.

Usage::

    python build_fmus.py                      # build into build/fmus/ if stale
    python build_fmus.py --force -o out/fmus  # rebuild into another folder
    python build_fmus.py --crosscheck tests/crosscheck   # (re)write the cross-check set

Output: ``<out>/GolfrigPlant.fmu``, ``<out>/GolfrigController.fmu``,
``<out>/GolfrigTracking.fmu`` and ``<out>/GolfrigHilStub.fmu`` (default ``build/fmus/``,
gitignored); with ``--native`` also ``GolfrigPlantNative.fmu`` and
``GolfrigControllerNative.fmu``, the plant and controller as native source-code FMUs
(``native/README.md``); with ``--fmi-version 3`` also ``GolfrigPlantNative3.fmu`` and
``GolfrigControllerNative3.fmu``, the same native C core as FMI 3.0 co-simulation FMUs
(``native/fmi3_fmu.py``), and where pythonfmu3 is installed ``GolfrigPlant3.fmu`` and
``GolfrigController3.fmu``, the pythonfmu classes as FMI 3.0 (``native/fmi3_pythonfmu3.py``).
The plant and controller FMUs also ship the compiled core
``resources/golfrig_ccore/linux64/golfrig_ccore.so`` (C generated from ``fmu_src``,
loaded by :mod:`fmu_src.runtime.ccore`; left out when no C compiler is found). The tracking
FMU carries the default plan (the planned 27 m/s swing on the default model,
:func:`rigs.plan.plan_file.make_plan`) as ``resources/golfrig_plan.csv``, generated at build
time. Each is written under a
temporary name and moved into place when finished; builders into one folder take turns
(a lock on ``<out>/.build.lock``), so two builds at once cannot corrupt an FMU.
Importable: :func:`build` returns ``{"plant": Path, "controller": Path, "tracking": Path,
"hil_stub": Path}``.

Each FMU bundles the ``fmu_src`` package. Its content hash (sha256 over the sorted relative
paths and contents of every bundled file) is written to ``resources/fmu_src.sha256``, to the
modelDescription's ``version`` (``<golfrig version>+fmu_src.<first 12 hex>``) and to its
``description``; :func:`build` fails loudly (:class:`HashMismatchError`) if the two FMUs
bundle different ``fmu_src``. An FMU is rebuilt when it is missing, any source is newer than
it, or its recorded hash differs from the current ``fmu_src`` (:func:`is_stale`).

Post-processing of ``modelDescription.xml`` (pythonfmu writes none of this):

* ``UnitDefinitions`` with SI ``BaseUnit`` exponents for every unit used, ``unit`` on every
  Real variable, ``min``/``max`` and exact (``repr``) start values from the parameter table;
* a ``DefaultExperiment`` (0 to 6 s, step 1 ms);
* ``ModelStructure``: each output's ``dependencies`` (plant: ``""``, the outputs depend on
  the state only; controller: its four inputs, direct feedthrough) and ``InitialUnknowns``
  for every output (initial = calculated) with the parameters/inputs its initial value
  depends on (declared by each class, ``INITIAL_DEPENDENCIES``);
* capability flags: ``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` true (the classes
  save their whole state, see :mod:`fmu_src.runtime.fmi_glue`), ``needsExecutionTool`` true (a
  Python interpreter is needed on the target; ``fmu_src`` itself imports only ``math``).

Each built FMU must pass ``fmpy validate`` with no message. If ``native/build_native.py``
exposes ``install_shim(fmu_path)``, it is applied to each FMU in one clearly marked place
of :func:`build_one`, after the last edit of ``modelDescription.xml`` and before
validation; ``--no-shim`` builds plain pythonfmu FMUs. ``resources/golfrig_build.txt``
records the hash and whether the shim was applied.
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import math
import re
import shutil
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

#: The build's messages: each FMU built (INFO) or up to date (DEBUG; INFO with ``verbose``);
#: ``golfrig`` configures its level (:mod:`rigs.cli.console`), :func:`main` prints them.
log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parent
FMU_SRC = ROOT / "fmu_src"
DEFAULT_OUT = ROOT / "build" / "fmus"
HASH_ENTRY = "resources/fmu_src.sha256"
BUILD_ENTRY = "resources/golfrig_build.txt"
#: Advisory lock file of a build folder (concurrent builders queue on it).
BUILD_LOCK = ".build.lock"
#: name -> (entry script, model class); the keys are the FMU names of fmu_src.model.signals.
FMUS = {
    "plant": (ROOT / "plant_fmu" / "golfrig_plant.py", "GolfrigPlant"),
    "controller": (ROOT / "controller_fmu" / "golfrig_controller.py", "GolfrigController"),
    "tracking": (ROOT / "controller_fmu" / "golfrig_tracking.py", "GolfrigTracking"),
    "hil_stub": (ROOT / "plant_fmu" / "golfrig_hil_stub.py", "GolfrigHilStub"),
}
DEFAULT_EXPERIMENT = {"startTime": "0.0", "stopTime": "6.0", "stepSize": "0.001"}
CAPABILITIES = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True,
                "canHandleVariableCommunicationStepSize": True, "needsExecutionTool": True}
#: Per-FMU departures from CAPABILITIES and extra bundled packages. The HIL stub talks to
#: hardware: no FMU state, no variable step size, one instance per process (its UDP port),
#: and it imports rigs.hil (the wire format and link) at run time.
CAPABILITY_OVERRIDES = {
    "hil_stub": {"canGetAndSetFMUstate": False, "canSerializeFMUstate": False,
                 "canHandleVariableCommunicationStepSize": False,
                 "canBeInstantiatedOnlyOncePerProcess": True},
}
EXTRA_PROJECT_FILES = {"hil_stub": (ROOT / "rigs",)}
#: Files generated into an FMU's resources at build time: name -> (file name, writer(path)).
#: A change of these sources makes the FMU stale too.
GENERATED_RESOURCES = {"tracking": ("golfrig_plan.csv", "_write_default_plan")}
#: FMUs that ship the compiled core (resources/golfrig_ccore/linux64/golfrig_ccore.so, from
#: native/native_fmu.build_ccore; loaded by fmu_src/runtime/ccore.py, which falls back to Python).
CCORE_FMUS = ("plant", "controller")
GENERATED_SOURCES = {"tracking": tuple(ROOT / "rigs" / f for f in (
    "plan/plan.py", "plan/plan_file.py", "plan/planner.py", "plan/reference.py",
    "plan/scenarios.py", "verify/metrics.py"))}


def _write_default_plan(path: Path) -> None:
    """The tracking FMU's default plan: the paper's planned swing on the default model."""
    from rigs.plan.plan_file import make_plan, write_plan
    from rigs.plan.scenarios import paper_scenario

    write_plan(path, make_plan(paper_scenario(), log=lambda *a: None)[0])


def capabilities(name: str) -> dict:
    """The capability flags FMU ``name`` is built with."""
    return {**CAPABILITIES, **CAPABILITY_OVERRIDES.get(name, {})}

#: SI decomposition (kg, m, s, rad) of the symbols the parameter table and signals use.
_SYMBOLS = {"kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "rad": {"rad": 1},
            "N": {"kg": 1, "m": 1, "s": -2}}


class BuildError(RuntimeError):
    """A build or post-processing step failed (e.g. ``fmpy validate`` found problems)."""


class HashMismatchError(BuildError):
    """The FMUs bundle different ``fmu_src`` packages (or one's recorded hash is wrong)."""


# ---------------------------------------------------------------------------- hashing
def _digest(files) -> str:
    """sha256 over ``(relative posix path, content)`` pairs, sorted by path (the one
    digest of source files, :func:`rigs.outputs.store.file_digest`)."""
    from rigs.outputs.store import file_digest

    return file_digest(files)


def source_hash(src: Path = FMU_SRC) -> str:
    """Hash of the ``fmu_src`` files pythonfmu bundles (everything outside ``__pycache__``)."""
    return _digest((f.relative_to(src.parent).as_posix(), f.read_bytes())
                   for f in src.rglob("*") if f.is_file() and "__pycache__" not in f.parts)


def bundled_hash(fmu: Path) -> str:
    """Hash of the ``fmu_src`` files inside ``fmu``, computed like :func:`source_hash`."""
    with zipfile.ZipFile(fmu) as z:
        return _digest((n[len("resources/"):], z.read(n)) for n in z.namelist()
                       if n.startswith("resources/fmu_src/") and not n.endswith("/"))


def recorded_hash(fmu: Path) -> str:
    """The hash written into ``fmu`` at build time (``resources/fmu_src.sha256``)."""
    with zipfile.ZipFile(fmu) as z:
        return z.read(HASH_ENTRY).decode().split()[0]


def check_hashes(fmus: dict[str, Path]) -> str:
    """Return the common ``fmu_src`` hash of ``fmus`` or raise :class:`HashMismatchError`."""
    found = {}
    for name, fmu in fmus.items():
        actual, recorded = bundled_hash(fmu), recorded_hash(fmu)
        if actual != recorded:
            raise HashMismatchError(f"{fmu}: bundled fmu_src hashes to {actual} but the FMU "
                                    f"records {recorded}; rebuild with --force")
        found[name] = actual
    if len(set(found.values())) > 1:
        raise HashMismatchError("the FMUs bundle different fmu_src packages: " + ", ".join(
            f"{n} ({fmus[n].name}) = {h}" for n, h in found.items())
            + "; rebuild both with `python build_fmus.py --force`")
    return next(iter(found.values()))


# ---------------------------------------------------------------------------- staleness
def sources(name: str) -> list[Path]:
    """Files whose change makes FMU ``name`` stale."""
    files = [FMUS[name][0], Path(__file__).resolve(), *GENERATED_SOURCES.get(name, ())]
    for tree in (FMU_SRC,) + EXTRA_PROJECT_FILES.get(name, ()):
        files += [f for f in tree.rglob("*.py") if "__pycache__" not in f.parts]
    native = ROOT / "native"
    if native.is_dir():
        files += [f for f in native.iterdir() if f.suffix in (".py", ".c", ".h")]
    return files


def is_stale(fmu: Path, source_files, src_hash: str, shimmed: bool | None = None) -> bool:
    """True if ``fmu`` is missing, older than any of ``source_files``, records another
    ``fmu_src`` hash or (if ``shimmed`` is given) was built with/without the shim otherwise."""
    fmu = Path(fmu)
    if not fmu.is_file():
        return True
    built = fmu.stat().st_mtime
    if any(Path(f).stat().st_mtime > built for f in source_files):
        return True
    try:
        return recorded_hash(fmu) != src_hash or (
            shimmed is not None and is_shimmed(fmu) != shimmed)
    except (KeyError, OSError, zipfile.BadZipFile):
        return True


# ---------------------------------------------------------------------------- units
def base_unit(unit: str) -> dict[str, int]:
    """SI exponents of a unit string like ``"N.m.s2/rad3"`` (``"1"``: dimensionless)."""
    exps: dict[str, int] = {}
    num, _, den = unit.partition("/")
    for sign, part in ((1, num), (-1, den)):
        for factor in filter(None, part.split(".")):
            if factor == "1":
                continue
            m = re.fullmatch(r"([A-Za-z]+)(-?\d*)", factor)
            if m is None or m.group(1) not in _SYMBOLS:
                raise BuildError(f"unit {unit!r}: cannot decompose {factor!r} into SI units")
            power = sign * int(m.group(2) or 1)
            for base, e in _SYMBOLS[m.group(1)].items():
                exps[base] = exps.get(base, 0) + e * power
    return {k: v for k, v in exps.items() if v}


# ---------------------------------------------------------------------------- post-processing
def _load_class(name: str):
    """The model class of FMU ``name``, imported under a private module name."""
    script, cls_name = FMUS[name]
    return getattr(_import_file(f"_golfrig_build_{script.stem}", script), cls_name)


def _import_file(module_name: str, path: Path):
    """Import ``path`` as module ``module_name`` (registered: dataclasses need that)."""
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(module_name, None)
        raise
    return module


def _fmt(x: float) -> str:
    return repr(float(x))


def postprocess(xml: bytes, cls, src_hash: str, caps: dict | None = None) -> bytes:
    """Return the completed ``modelDescription.xml`` for model class ``cls`` (capability
    flags ``caps``, default :data:`CAPABILITIES`)."""
    root = ET.fromstring(xml)
    iface = cls(instance_name="build").interface()
    from fmu_src import __version__

    root.set("version", f"{__version__}+fmu_src.{src_hash[:12]}")
    root.set("description", f"{root.get('description', cls.__name__)}; fmu_src sha256 "
                            f"{src_hash}")
    cs = root.find("CoSimulation")
    for key, value in (CAPABILITIES if caps is None else caps).items():
        cs.set(key, str(value).lower())

    for tag in ("UnitDefinitions", "DefaultExperiment"):
        for old in root.findall(tag):
            root.remove(old)
    units = sorted({d["unit"] for d in iface.values() if d["unit"]})
    defs = ET.Element("UnitDefinitions")
    for u in units:
        ET.SubElement(ET.SubElement(defs, "Unit", name=u), "BaseUnit",
                      {k: str(v) for k, v in base_unit(u).items()})
    root.insert(list(root).index(cs) + 1, defs)
    anchor = root.find("LogCategories")
    anchor = defs if anchor is None else anchor
    root.insert(list(root).index(anchor) + 1, ET.Element("DefaultExperiment", DEFAULT_EXPERIMENT))

    variables = root.find("ModelVariables").findall("ScalarVariable")
    index = {sv.get("name"): i for i, sv in enumerate(variables, 1)}
    by_causality: dict[str, list[str]] = {}
    for sv in variables:
        name, info = sv.get("name"), iface[sv.get("name")]
        by_causality.setdefault(sv.get("causality"), []).append(name)
        real = sv.find("Real")
        if real is None:
            continue
        real.set("unit", info["unit"])
        if "min" in info:
            for key in ("min", "max"):
                if math.isfinite(info[key]):
                    real.set(key, _fmt(info[key]))
            real.set("start", _fmt(info["start"]))
        if not sv.get("description", "").endswith(f"[{info['unit']}]"):
            raise BuildError(f"{cls.__name__}.{name}: description lacks its unit")

    inputs, params = by_causality.get("input", []), by_causality.get("parameter", [])

    def deps(names) -> str:
        expanded = set()
        for n in names:
            expanded.update(params if n == "*" else [n])
        return " ".join(str(i) for i in sorted(index[n] for n in expanded))

    structure = root.find("ModelStructure")
    structure.clear()
    out_el = ET.SubElement(structure, "Outputs")
    init_el = ET.SubElement(structure, "InitialUnknowns")
    for name in by_causality.get("output", []):
        ET.SubElement(out_el, "Unknown", index=str(index[name]),
                      dependencies=deps(inputs if cls.OUTPUTS_DEPEND_ON_INPUTS else ()))
        ET.SubElement(init_el, "Unknown", index=str(index[name]),
                      dependencies=deps(cls.INITIAL_DEPENDENCIES[name]))
    for el in root.iter():  # drop pythonfmu's indentation before pretty-printing again
        if el.text is not None and not el.text.strip():
            el.text = None
        el.tail = None
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(
        indent="  ", encoding="UTF-8")


def _rewrite(fmu: Path, xml: bytes, src_hash: str, shimmed: bool) -> None:
    """Replace ``modelDescription.xml``, add ``resources/fmu_src.sha256`` and the build
    record ``resources/golfrig_build.txt`` in ``fmu``."""
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if item.filename not in ("modelDescription.xml", HASH_ENTRY, BUILD_ENTRY):
                dst.writestr(item, src.read(item.filename))
        dst.writestr("modelDescription.xml", xml)
        dst.writestr(HASH_ENTRY, f"{src_hash}  fmu_src\n")
        dst.writestr(BUILD_ENTRY, f"fmu_src_sha256 = {src_hash}\nshim = {str(shimmed).lower()}\n")
    tmp.replace(fmu)


def _have_compiler() -> bool:
    """Whether a C compiler is there for the compiled core (without one the FMUs ship
    none and fmu_src.runtime.ccore.load() returns None: the Python maths, as before)."""
    from native.build_native import NativeBuildError, find_compiler

    try:
        find_compiler()
    except NativeBuildError:
        return False
    return True


def _shim_installer():
    """``install_shim`` of ``native/build_native.py`` (another helper's), or None."""
    script = ROOT / "native" / "build_native.py"
    if not script.is_file():
        return None
    return getattr(_import_file("_golfrig_build_native", script), "install_shim", None)


def is_shimmed(fmu: Path) -> bool:
    """Whether ``fmu`` was built with the native shim (from its build record)."""
    with zipfile.ZipFile(fmu) as z:
        return "shim = true" in z.read(BUILD_ENTRY).decode()


def validate(fmu: Path) -> list[str]:
    """``fmpy validate`` problems of ``fmu`` (empty list: valid)."""
    from fmpy.validation import validate_fmu

    return validate_fmu(str(fmu))


def build_one(name: str, out_dir: Path, src_hash: str, shim: bool = True) -> Path:
    """Build, post-process, (shim) and validate FMU ``name`` into ``out_dir``.

    Every step works on a temporary name in ``out_dir``; only the finished, validated FMU
    is moved onto ``<out_dir>/<Model>.fmu`` (``os.replace``): a reader (a running
    co-simulation) sees the old FMU or the new one, and a failed build leaves the old one.
    """
    from rigs.outputs.atomic import atomic_path

    script, cls_name = FMUS[name]
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / f"{cls_name}.fmu"
    with atomic_path(final) as fmu:
        _build_into(name, fmu, src_hash, shim)
    return final


def _build_into(name: str, fmu: Path, src_hash: str, shim: bool) -> None:
    """The steps of :func:`build_one`, on the (temporary) path ``fmu``."""
    from pythonfmu.builder import FmuBuilder

    script, cls_name = FMUS[name]
    saved_path = list(sys.path)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))  # the scripts import fmu_src
    try:
        with tempfile.TemporaryDirectory(prefix="golfrig_build_") as tmp:
            project = [FMU_SRC, *EXTRA_PROJECT_FILES.get(name, ())]
            if name in GENERATED_RESOURCES:  # e.g. the tracking FMU's default plan
                file_name, writer = GENERATED_RESOURCES[name]
                generated = Path(tmp) / "generated" / file_name
                generated.parent.mkdir()
                globals()[writer](generated)
                project.append(generated)
            if name in CCORE_FMUS and _have_compiler():  # the compiled core (optional:
                from native.native_fmu import build_ccore  # fmu_src.runtime.ccore falls back)

                lib = Path(tmp) / "golfrig_ccore"
                build_ccore(lib / "linux64" / "golfrig_ccore.so")
                project.append(lib)
            built = Path(FmuBuilder.build_FMU(script, dest=tmp, project_files=project,
                                              **capabilities(name)))
            shutil.copyfile(built, fmu)
    finally:
        # pythonfmu imports the script under its own name and prepends its folder; drop
        # both so that a later in-process load of the FMU runs the *bundled* script.
        sys.modules.pop(script.stem, None)
        sys.path[:] = saved_path
    with zipfile.ZipFile(fmu) as z:
        xml = z.read("modelDescription.xml")
    install = _shim_installer() if shim else None
    _rewrite(fmu, postprocess(xml, _load_class(name), src_hash, capabilities(name)), src_hash,
             install is not None)
    if bundled_hash(fmu) != src_hash:
        raise HashMismatchError(f"{fmu}: fmu_src changed during the build; rebuild")
    # ---- THE ONE PLACE where the native C shim is applied (native/build_native.py,
    # another helper's): it replaces the binary, so it runs after the last edit of
    # modelDescription.xml. Its errors propagate: a half-shimmed FMU is a failed build.
    if install is not None:
        install(fmu)
    problems = validate(fmu)
    if problems:
        raise BuildError(f"fmpy validate {fmu}:\n  " + "\n  ".join(problems))


def native_sources() -> list[Path]:
    """What a native FMU is made from: the generator, the C sources and ``fmu_src``."""
    native = ROOT / "native"
    return sorted([*native.glob("*.c"), *native.glob("*.h"), native / "codegen.py",
                   *native.glob("c_*.py"), native / "native_fmu.py", native / "build_native.py",
                   *FMU_SRC.rglob("*.py"), FMUS["plant"][0]])


def build_native_fmus(out_dir: Path, fmus: dict[str, Path], force: bool = False,
                      verbose: bool = False) -> dict[str, Path]:
    """The native source-code FMUs (``native/native_fmu.py``) from the built pythonfmu
    plant and controller: ``{"plant_native": Path, "controller_native": Path}``, rebuilt
    when missing, older than a source (or the pythonfmu FMUs) or ``force``, then
    validated (``fmpy validate``)."""
    from native.native_fmu import NATIVE, build_native

    paths = {f"{k}_native": out_dir / f"{mid}.fmu" for k, (mid, _) in NATIVE.items()}
    return _build_stale(out_dir, paths, fmus, force, verbose, build_native, "native",
                        native_sources())


def build_stub(dest, shim: bool = False) -> Path:
    """Build (post-processed, validated) ``GolfrigHilStub.fmu`` alone into ``dest``, for
    the tests and benchmarks that want only the stub. ``shim=False`` (default) keeps
    pythonfmu's own binary, so they see the Python layer's statuses and messages;
    :func:`build` ships the stub with the C shim. Its capabilities: :func:`capabilities`
    (no FMU state, no variable step size, one instance per process: its UDP port); it
    bundles ``rigs`` next to ``fmu_src`` (the stub imports :mod:`rigs.hil`)."""
    return build_one("hil_stub", Path(dest), source_hash(), shim=shim)


def build_fmi3_fmus(out_dir: Path, fmus: dict[str, Path], force: bool = False,
                    verbose: bool = False) -> dict[str, Path]:
    """The FMI 3.0 FMUs from the built pythonfmu plant and controller: the native C core
    (``native/fmi3_fmu.py``) as ``{"plant_fmi3": Path, "controller_fmi3": Path}`` and, when
    pythonfmu3 is installed, the pythonfmu classes behind pythonfmu3
    (``native/fmi3_pythonfmu3.py``) as ``"plant_pythonfmu3"``, ``"controller_pythonfmu3"``;
    each pair rebuilt when missing, older than a source (or the pythonfmu FMUs) or
    ``force``, then validated."""
    from native import fmi3_fmu, fmi3_pythonfmu3

    kinds = [("fmi3", fmi3_fmu.FMI3, fmi3_fmu.build_fmi3)]
    if fmi3_pythonfmu3.available():
        kinds.append(("pythonfmu3", fmi3_pythonfmu3.PYTHONFMU3, fmi3_pythonfmu3.build_pythonfmu3))
    else:
        log.log(logging.INFO if verbose else logging.DEBUG, "pythonfmu3 is not installed: "
                "only the native FMI 3.0 FMUs are built (pip install pythonfmu3 for the others)")
    paths = {}
    for suffix, table, builder in kinds:
        paths.update(_build_pair(out_dir, fmus, force, verbose, suffix, table, builder))
    return paths


def _build_pair(out_dir, fmus, force, verbose, suffix, table, builder) -> dict[str, Path]:
    paths = {f"{k}_{suffix}": out_dir / f"{row[0]}.fmu" for k, row in table.items()}
    return _build_stale(out_dir, paths, fmus, force, verbose, builder, "FMI 3.0",
                        [*native_sources(), *ROOT.glob("native/fmi3_*.py")])


def _build_stale(out_dir, paths, fmus, force, verbose, builder, kind, sources) -> dict[str, Path]:
    """The FMUs ``paths`` (in ``out_dir``) that ``builder`` makes from the built pythonfmu
    plant and controller of ``fmus``: rebuilt (all of them) when one is missing, older than
    one of ``sources`` or the pythonfmu FMUs, or ``force``; then validated. ``kind`` names
    them in the log and in a :class:`BuildError`."""
    from native.build_native import NativeBuildError
    from native.codegen import CodegenError

    newest = max(p.stat().st_mtime for p in [*sources, fmus["plant"], fmus["controller"]])
    if force or any(not p.exists() or p.stat().st_mtime < newest for p in paths.values()):
        t0 = time.perf_counter()
        try:
            built = builder(out_dir, {"plant": fmus["plant"], "controller": fmus["controller"]})
        except (NativeBuildError, CodegenError) as exc:
            raise BuildError(f"{kind} FMUs: {exc}") from exc
        for fmu in built.values():
            problems = validate(fmu)
            if problems:
                raise BuildError(f"fmpy validate {fmu}:\n  " + "\n  ".join(problems))
            log.info("built %s (%s) in %.2f s", fmu, kind, time.perf_counter() - t0)
    else:
        for p in paths.values():
            log.log(logging.INFO if verbose else logging.DEBUG, "up to date: %s", p)
    return paths


def build(out_dir: Path = DEFAULT_OUT, force: bool = False, *, shim: bool = True,
          native: bool = False, verbose: bool = False, fmi_version: int = 2
          ) -> dict[str, Path]:
    """Build the FMUs of :data:`FMUS` into ``out_dir`` (only the stale ones unless ``force``).

    Returns ``{"plant": Path, "controller": Path, "tracking": Path, "hil_stub": Path}``,
    with ``native`` also ``"plant_native"`` and ``"controller_native"``: the same plant and
    controller as native source-code FMUs (no Python at run time; :func:`build_native_fmus`),
    with ``fmi_version=3`` also ``"plant_fmi3"`` and ``"controller_fmi3"``: the native C
    core as FMI 3.0 co-simulation FMUs, and with pythonfmu3 installed
    ``"plant_pythonfmu3"``/``"controller_pythonfmu3"`` (:func:`build_fmi3_fmus`).
    Raises
    :class:`HashMismatchError` if the FMUs bundle different ``fmu_src``,
    :class:`BuildError` for invalid FMUs.

    Concurrent builders into one ``out_dir`` queue on an advisory lock
    (``fcntl.flock`` on ``<out_dir>/.build.lock``): the second waits for the first and then
    finds the FMUs up to date (staleness is decided under the lock). Each FMU is written
    to a temporary name and moved into place (:func:`build_one`).
    """
    from rigs.outputs.atomic import folder_lock

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    src_hash = source_hash()
    want_shim = shim and _shim_installer() is not None
    fmus = {}
    with folder_lock(out_dir, "--out", wait=True, name=BUILD_LOCK):
        for name, (_, cls_name) in FMUS.items():
            fmu = out_dir / f"{cls_name}.fmu"
            if force or is_stale(fmu, sources(name), src_hash, want_shim):
                t0 = time.perf_counter()
                build_one(name, out_dir, src_hash, shim=shim)
                log.info("built %s in %.2f s", fmu, time.perf_counter() - t0)
            else:
                log.log(logging.INFO if verbose else logging.DEBUG, "up to date: %s", fmu)
            fmus[name] = fmu
        check_hashes(fmus)
        if native:
            fmus.update(build_native_fmus(out_dir, fmus, force, verbose))
        if fmi_version == 3:
            fmus.update(build_fmi3_fmus(out_dir, fmus, force, verbose))
    return fmus


# ---------------------------------------------------------------------------- cross-check
#: Cross-check experiments (FMI cross-check layout, see tests/crosscheck/README.md).
CROSSCHECK = {"start": 0.0, "stop": 1.0, "step": 0.002}


def _grid():
    c = CROSSCHECK
    n = round((c["stop"] - c["start"]) / c["step"])
    return [c["start"] + k * c["step"] for k in range(n + 1)]  # t_k = t0 + k h


def plant_crosscheck_input(t: float) -> tuple[float, float]:
    """Fixed torque sequence [N.m]: both motors are driven past their limits (saturation)
    and the wrist into its stops."""
    return (105.0 * math.sin(2.0 * math.pi * t / 0.25),
            12.0 * math.sin(2.0 * math.pi * t / 0.5 + 0.3))


def controller_crosscheck_input(t: float) -> tuple[float, float, float, float]:
    """Fixed joint-state trajectory ``(theta1, theta2 [rad], dtheta1, dtheta2 [rad/s])``:
    the pseudo link sweeps through impact (both laws) and the wrist into both stops."""
    w = 3.0 * math.pi
    return (-2.5 + 5.5 * t, 2.3 * math.sin(w * t), 5.5, 2.3 * w * math.cos(w * t))


def crosscheck_reference(name: str):
    """``(input_names, inputs, output_names, outputs)`` rows on the cross-check grid.

    Computed from :mod:`fmu_src` directly, with the sampling of an FMI CS master such as
    ``fmpy.simulate_fmu``: inputs u_k set at t_k and held over [t_k, t_k+1], h_k = t_k+1 - t_k,
    the row at t_k+1 read after the step, the row at t_0 after initialization.
    """
    from fmu_src.model.control import control_law, polynomial
    from fmu_src.model.dynamics import saturate
    from fmu_src.model.integrate import rk4, substeps
    from fmu_src.model.kinematics import club_head, head_speed
    from fmu_src.model.params import controller_params, plant_params, plant_setup
    from fmu_src.model.signals import (
        CONTROLLER_INPUTS,
        CONTROLLER_OUTPUTS,
        PLANT_INPUTS,
        PLANT_OUTPUTS,
    )
    from fmu_src.model.stops import stop_torque

    grid = _grid()
    p = plant_params()
    if name == "plant":
        s = plant_setup()
        u = [plant_crosscheck_input(t) for t in grid]
        x, applied = (s.theta1_0, s.theta2_0, s.dtheta1_0, s.dtheta2_0), (0.0, 0.0, False)

        def row():
            th1, th2, w1, w2 = x
            return (*x, stop_torque(th2, w2, p), head_speed(*x, p), club_head(*x, p)[2],
                    applied[0], applied[1], float(applied[2]))

        rows = [row()]
        for k in range(len(grid) - 1):
            h = grid[k + 1] - grid[k]
            applied = saturate(*u[k], p)
            x = rk4(x, applied[0], applied[1], p, h, substeps(h, s.h_int_max))
            rows.append(row())
        return [i.name for i in PLANT_INPUTS], u, [o.name for o in PLANT_OUTPUTS], rows
    pc = controller_params()
    poly = polynomial(pc, p)
    u = [controller_crosscheck_input(t) for t in grid]
    # the controller's state: the command of the previous communication point bounds the
    # next one through the slew limits (planned mode, fix 5)
    laws, prev = [], None
    for k, uk in enumerate(u):
        law = control_law(*uk, pc, p, poly, prev)
        laws.append(law)
        if k + 1 < len(grid):
            prev = (law.tau1, law.tau2, grid[k + 1] - grid[k])
    names = [o.name for o in CONTROLLER_OUTPUTS]
    rows = [tuple(float(getattr(laws[max(k - 1, 0)], n)) for n in names)
            for k in range(len(grid))]
    return [i.name for i in CONTROLLER_INPUTS], u, names, rows


def _write_csv(path: Path, names, grid, rows) -> None:
    lines = [",".join(f'"{n}"' for n in ["time", *names])]
    lines += [",".join(repr(float(v)) for v in (t, *r)) for t, r in zip(grid, rows)]
    path.write_text("\n".join(lines) + "\n")


CROSSCHECK_FMUS = ("plant", "controller")


def write_crosscheck(out: Path) -> dict[str, Path]:
    """Write ``<Model>/<Model>_in.csv``, ``_ref.csv`` and ``_ref.opt`` for the plant and the
    controller (the HIL stub has no reference: its outputs come from hardware)."""
    out, grid, written = Path(out), _grid(), {}
    for name in CROSSCHECK_FMUS:
        model = FMUS[name][1]
        in_names, u, out_names, rows = crosscheck_reference(name)
        folder = out / model
        folder.mkdir(parents=True, exist_ok=True)
        _write_csv(folder / f"{model}_in.csv", in_names, grid, u)
        _write_csv(folder / f"{model}_ref.csv", out_names, grid, rows)
        c = CROSSCHECK
        (folder / f"{model}_ref.opt").write_text(
            f"StartTime, {c['start']!r}\nStopTime, {c['stop']!r}\nStepSize, {c['step']!r}\n"
            f"RelTol, 1e-06\n")
        written[name] = folder
    return written


# ---------------------------------------------------------------------------- CLI
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description="Build golfrig's plant, controller and tracking FMUs (FMI 2.0 CS, pythonfmu) "
                    "and post-process their modelDescription.xml.")
    parser.add_argument("-o", "--out", type=Path, default=DEFAULT_OUT,
                        help=f"output folder (default: {DEFAULT_OUT.relative_to(ROOT)})")
    parser.add_argument("-f", "--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--no-shim", action="store_true",
                        help="do not apply native/build_native.py's install_shim")
    parser.add_argument("--native", action="store_true",
                        help="also build GolfrigPlantNative.fmu and GolfrigControllerNative.fmu: "
                             "source-code FMUs with C generated from fmu_src (native/), no "
                             "Python at run time")
    parser.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                        help="3: also build GolfrigPlantNative3.fmu and "
                             "GolfrigControllerNative3.fmu, the native C core as FMI 3.0 "
                             "co-simulation FMUs (native/fmi3_fmu.py); default 2")
    parser.add_argument("--crosscheck", type=Path, metavar="DIR",
                        help="write the cross-check reference set into DIR and exit")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    if args.crosscheck is not None:
        for name, folder in write_crosscheck(args.crosscheck).items():
            print(f"{name}: wrote {folder}")
        return 0
    from rigs.outputs.atomic import OutputError, writable_dir
    try:
        writable_dir(args.out, "--out")
    except OutputError as exc:
        print(f"build_fmus: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        fmus = build(args.out, args.force, shim=not args.no_shim, native=args.native,
                     verbose=True, fmi_version=args.fmi_version)
    except BuildError as exc:
        print(f"build_fmus: FAILED: {exc}", file=sys.stderr)
        return 1
    print(f"fmu_src sha256 {recorded_hash(fmus['plant'])}; "
          f"{time.perf_counter() - t0:.2f} s in total")
    return 0


if __name__ == "__main__":
    sys.exit(main())
