"""Build golfrig's native source-code FMUs: the plant and the controller with no Python.

:func:`build_native` turns the built pythonfmu FMUs (``build_fmus.py``) into
``GolfrigPlantNative.fmu`` and ``GolfrigControllerNative.fmu``:

* ``modelDescription.xml``: the pythonfmu FMU's (same variables, value references, units,
  bounds, start values, model structure), with its own ``modelIdentifier``, ``modelName``
  and GUID, ``needsExecutionTool="false"`` and ``<SourceFiles>``;
* ``sources/``: ``golfrig_gen.c``/``.h`` generated from ``fmu_src`` by
  :mod:`native.codegen` (the equations), ``golfrig_native.c`` (the FMI layer),
  ``golfrig_vars.h``/``golfrig_checks.h``/``golfrig_fmi_common.h`` (checks and FMI functions
  shared with the shim), ``golfrig_fmi2.h`` and ``golfrig_model.h`` (this FMU's variable
  table and bindings, generated here);
* ``binaries/linux64/<id>.so`` compiled here (``-std=c99 -O2 -ffp-contract=off -Wall
  -Wextra -Werror``), and ``binaries/win64/<id>.dll`` if a mingw-w64 cross compiler
  (``x86_64-w64-mingw32-gcc``) is installed.

Command line: ``python -m native.native_fmu OUT_DIR PLANT.fmu CONTROLLER.fmu``
(``build_fmus.py --native`` calls :func:`build_native`).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from native import c_types, codegen  # noqa: E402
from native.build_native import (  # noqa: E402
    NativeBuildError,
    _c_string,
    _exec_info,
    find_compiler,
    generate_model_header,
    parse_model_description,
)

NATIVE_DIR = Path(__file__).resolve().parent
#: Hand-written sources copied into every native FMU's sources/.
STATIC_SOURCES = ("golfrig_native.c", "golfrig_vars.h", "golfrig_checks.h",
                  "golfrig_fmi_common.h", "golfrig_fmi2.h")
#: The compiled translation units, in <SourceFiles> order.
C_FILES = ("golfrig_native.c", "golfrig_gen.c")
#: Flags of every compile: ISO C99, no contraction (C and Python agree bit for bit), all
#: warnings as errors.
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror")
LINUX_FLAGS = ("-fPIC", "-shared", "-fvisibility=hidden", "-Wl,-z,defs")
WIN64_CC = "x86_64-w64-mingw32-gcc"
WIN64_FLAGS = ("-shared", "-static-libgcc", "-s")

#: kind -> (the FMU's name in build_fmus, model identifier, is plant)
NATIVE = {"plant": ("GolfrigPlantNative", True), "controller": ("GolfrigControllerNative", False)}


def _plant_constants() -> dict[str, float]:
    """Limits of the plant step that the glue applies (one source: :mod:`fmu_src.model`)."""
    from fmu_src.model import dynamics, integrate, kinematics

    return {"GR_MAX_SUBSTEPS": float(integrate.MAX_SUBSTEPS),
            "GR_L_START_MIN": float(kinematics.L_START_MIN),
            "GR_DTHETA_MAX": float(dynamics.DTHETA_MAX),
            "GR_TAU_ST_MAX": float(dynamics.TAU_ST_MAX)}


def model_header(xml: bytes, model_identifier: str, guid: str, plant: bool) -> str:
    """``golfrig_model.h`` of one native FMU: the shim's variable table plus how each
    variable binds to the generated structs (parameters), the inputs and the outputs."""
    from fmu_src.model.control import ControlOutput
    from fmu_src.model.params import CONTROLLER_TABLE, PLANT_SETUP_TABLE, PLANT_TABLE
    from fmu_src.model.signals import (
        CONTROLLER_INPUTS,
        CONTROLLER_OUTPUTS,
        MODEL_PREFIX,
        PLANT_INPUTS,
        PLANT_OUTPUTS,
    )

    _, _, variables = parse_model_description(xml)
    root = ET.fromstring(xml)
    starts = {}
    for sv in root.findall("ModelVariables/ScalarVariable"):
        elem = next(iter(sv))
        starts[sv.get("name")] = elem.get("start")
    if plant:
        tables = {"": [("GR_B_PLANT", "golfrig_PlantParams", PLANT_TABLE),
                       ("GR_B_SETUP", "golfrig_PlantSetup", PLANT_SETUP_TABLE)]}
        inputs, outputs = PLANT_INPUTS, PLANT_OUTPUTS
    else:
        tables = {"": [("GR_B_CTRL", "golfrig_ControllerParams", CONTROLLER_TABLE)],
                  MODEL_PREFIX: [("GR_B_PLANT", "golfrig_PlantParams", PLANT_TABLE)]}
        inputs, outputs = CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
    params = {}
    for prefix, entries in tables.items():
        for kind, struct, table in entries:
            for row in table:
                params[prefix + row.name] = (kind, f"offsetof({struct}, {row.name})")
    in_names = [s.name for s in inputs]
    out_names = [s.name for s in outputs]
    binds, in_var, out_var = [], [0] * len(in_names), [0] * len(out_names)
    for k, v in enumerate(variables):
        start = starts.get(v.name)
        start_c = c_types.lit(float(start)) if start not in (None, "") else "0.0"
        if v.causality == "parameter":
            if v.name not in params:
                raise NativeBuildError(f"parameter {v.name} is in no parameter table")
            kind, off = params[v.name]
            binds.append(f"    {{{kind}, {off}, 0, {start_c}}}, /* {v.name} */")
        elif v.causality == "input":
            i = in_names.index(v.name)
            in_var[i] = k
            binds.append(f"    {{GR_B_INPUT, 0, {i}, {start_c}}}, /* {v.name} */")
        elif v.causality == "output":
            i = out_names.index(v.name)
            out_var[i] = k
            binds.append(f"    {{GR_B_OUTPUT, 0, {i}, 0.0}}, /* {v.name} */")
        else:
            raise NativeBuildError(f"variable {v.name}: causality {v.causality} not supported")
    types = ("Real", "Integer", "Boolean", "String")
    vr_max = max(v.vr for v in variables)
    index = [[-1] * (vr_max + 1) for _ in types]
    for k, v in enumerate(variables):
        index[types.index(v.type)][v.vr] = k
    rows = ",\n".join("    {" + ", ".join(map(str, r)) + "}" for r in index)
    lines = [generate_model_header(model_identifier, guid, variables).rstrip(), "",
             f"#define GR_VR_MAX {vr_max}u",
             "/* (type, value reference) -> index into GR_VARS, -1: none */",
             f"static const short GR_VR_INDEX[4][GR_VR_MAX + 1] = {{\n{rows}\n}};",
             "/* ---- native FMU: bindings (generated by native/native_fmu.py) ---- */",
             f"#define GR_IS_PLANT {1 if plant else 0}",
             f"#define GR_NIN {len(in_names)}",
             f"#define GR_NOUT {len(out_names)}",
             "enum { GR_B_PLANT, GR_B_SETUP, GR_B_CTRL, GR_B_INPUT, GR_B_OUTPUT };",
             "typedef struct { int kind; size_t off; int index; double start; } gr_bind;",
             "static const gr_bind GR_BIND[GR_NVARS + 1] = {", *binds,
             "    {GR_B_OUTPUT, 0, 0, 0.0}", "};",
             f"static const int GR_IN_VAR[GR_NIN] = {{{', '.join(map(str, in_var))}}};",
             f"static const int GR_OUT_VAR[GR_NOUT] = {{{', '.join(map(str, out_var))}}};"]
    if plant:
        for name, value in _plant_constants().items():
            lines.append(f"#define {name} {c_types.lit(value)}")
    else:
        fields = ControlOutput._fields
        offs = [f"offsetof(golfrig_ControlOutput, {fields[fields.index(n)]})"
                for n in out_names]
        lines.append(f"static const size_t GR_OUT_OFF[GR_NOUT] = {{{', '.join(offs)}}};")
        lines.append(f"#define GR_OUT_TAU1 {out_names.index('tau1')}")
        lines.append(f"#define GR_OUT_TAU2 {out_names.index('tau2')}")
    lines.append(f"/* {_c_string(model_identifier)} */")
    return "\n".join(lines) + "\n"


def model_description(xml: bytes, model_identifier: str, guid: str) -> bytes:
    """The native FMU's modelDescription.xml from the pythonfmu FMU's."""
    root = ET.fromstring(xml)
    root.set("modelName", model_identifier)
    root.set("guid", guid)
    root.set("generationTool", "golfrig native/native_fmu.py (C generated from fmu_src by "
                               "native/codegen.py)")
    root.set("description", root.get("description", "") + "; native source-code FMU, no "
             "Python at run time")
    cs = root.find("CoSimulation")
    cs.set("modelIdentifier", model_identifier)
    cs.set("needsExecutionTool", "false")
    for old in cs.findall("SourceFiles"):
        cs.remove(old)
    files = ET.SubElement(cs, "SourceFiles")
    for name in C_FILES:
        ET.SubElement(files, "File", name=name)
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def write_sources(dest: Path, xml: bytes, model_identifier: str, guid: str, plant: bool):
    """Write the FMU's ``sources/`` folder into ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    h, c = codegen.generate()
    (dest / "golfrig_gen.h").write_text(h, encoding="utf-8")
    (dest / "golfrig_gen.c").write_text(c, encoding="utf-8")
    for name in STATIC_SOURCES:
        shutil.copyfile(NATIVE_DIR / name, dest / name)
    (dest / "golfrig_model.h").write_text(model_header(xml, model_identifier, guid, plant),
                                          encoding="utf-8")


def _run(args) -> None:
    proc = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        raise NativeBuildError(f"C compiler failed (exit {proc.returncode}): "
                               f"{' '.join(map(str, args))}\n{proc.stderr}")


def compile_sources(sources: Path, out: Path, cc: str | None = None, win64: bool = False):
    """Compile a native FMU's ``sources/`` into the shared library ``out``."""
    if win64:
        args = [cc or WIN64_CC, *CFLAGS, *WIN64_FLAGS]
    else:
        args = [cc or find_compiler(), *CFLAGS, *LINUX_FLAGS]
    _run([*args, f"-I{sources}", *(sources / f for f in C_FILES), "-o", out, "-lm"])
    return out


def build_ccore(out: Path, cc: str | None = None) -> Path:
    """Compile the compiled core of the pythonfmu FMUs (``fmu_src/runtime/ccore.py`` loads it):
    ``golfrig_gen.c`` generated from ``fmu_src`` and ``native/golfrig_ccore.c``, as the
    shared library ``out``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="golfrig_ccore_") as tmp:
        src = Path(tmp)
        h, c = codegen.generate()
        (src / "golfrig_gen.h").write_text(h, encoding="utf-8")
        (src / "golfrig_gen.c").write_text(c, encoding="utf-8")
        _run([cc or find_compiler(), *CFLAGS, *LINUX_FLAGS, f"-I{src}", src / "golfrig_gen.c",
              NATIVE_DIR / "golfrig_ccore.c", "-o", out, "-lm"])
    return out


def content_uuid(model_identifier: str, py_xml: bytes, src: Path) -> str:
    """A UUID that changes with the variables (the pythonfmu ``py_xml``) and the generated
    code (every file in ``src`` but ``golfrig_model.h``, which carries the UUID)."""
    digest = "".join((src / f).read_text() for f in sorted(
        p.name for p in src.iterdir() if p.name != "golfrig_model.h"))
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"golfrig:{model_identifier}:"
                          + py_xml.decode("utf-8") + digest))


def zip_fmu(out_dir: Path, model_identifier: str, xml: str | bytes, src: Path,
            binaries: dict[str, Path]) -> Path:
    """Write ``out_dir/<model_identifier>.fmu``: ``xml`` as ``modelDescription.xml``,
    ``src``'s files under ``sources/`` and ``binaries`` (archive name: built file, made
    executable), through a ``.part`` file renamed into place; returns the FMU's path."""
    fmu = out_dir / f"{model_identifier}.fmu"
    part = out_dir / f".{model_identifier}.fmu.part"
    with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        for f in sorted(src.iterdir()):
            z.write(f, f"sources/{f.name}")
        for name, built in binaries.items():
            z.writestr(_exec_info(name), built.read_bytes())
    part.replace(fmu)
    return fmu


def build_native(out_dir: Path, python_fmus: dict[str, Path], *, win64: bool | None = None,
                 ) -> dict[str, Path]:
    """Build the native FMUs into ``out_dir`` from the pythonfmu FMUs ``{"plant": Path,
    "controller": Path}``; returns ``{"plant": Path, "controller": Path}``.

    ``win64``: also cross-compile ``binaries/win64`` (None: if mingw-w64 is installed).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if win64 is None:
        win64 = shutil.which(WIN64_CC) is not None
    built = {}
    for kind, (model_identifier, plant) in NATIVE.items():
        with zipfile.ZipFile(python_fmus[kind]) as z:
            py_xml = z.read("modelDescription.xml")
        # a GUID that changes with the variables and the generated code
        with tempfile.TemporaryDirectory(prefix="golfrig_native_") as tmp:
            tmp = Path(tmp)
            src = tmp / "sources"
            write_sources(src, py_xml, model_identifier, "{pending}", plant)
            guid = content_uuid(model_identifier, py_xml, src)
            xml = model_description(py_xml, model_identifier, guid)
            (src / "golfrig_model.h").write_text(model_header(xml, model_identifier, guid,
                                                              plant), encoding="utf-8")
            lib = compile_sources(src, tmp / f"{model_identifier}.so")
            dll = None
            if win64:
                dll = compile_sources(src, tmp / f"{model_identifier}.dll", win64=True)
            binaries = {f"binaries/linux64/{model_identifier}.so": lib}
            if dll is not None:
                binaries[f"binaries/win64/{model_identifier}.dll"] = dll
            built[kind] = zip_fmu(out_dir, model_identifier, xml, src, binaries)
    return built


def fmu_main(prog: str, doc: str, build, argv=None) -> int:
    """The command line ``prog OUT PLANT.fmu CONTROLLER.fmu`` of the FMU builders:
    ``build(out, {"plant": Path, "controller": Path})``, printing each FMU built."""
    ap = argparse.ArgumentParser(prog=prog, description=doc,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path)
    ap.add_argument("plant", type=Path, help="the built pythonfmu GolfrigPlant.fmu")
    ap.add_argument("controller", type=Path, help="the built pythonfmu GolfrigController.fmu")
    args = ap.parse_args(argv)
    try:
        for p in build(args.out, {"plant": args.plant, "controller": args.controller}).values():
            print(p)
    except (NativeBuildError, codegen.CodegenError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    return fmu_main("python -m native.native_fmu", __doc__, build_native, argv)


if __name__ == "__main__":
    sys.exit(main())
