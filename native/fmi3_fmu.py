"""Build golfrig's FMI 3.0 co-simulation FMUs from the native C core (issue 24 item 3).

:func:`build_fmi3` turns the built pythonfmu FMUs (``build_fmus.py``) into
``GolfrigPlantNative3.fmu`` and ``GolfrigControllerNative3.fmu``, the FMI 3.0 twins of the
native FMI 2.0 FMUs (:mod:`native.native_fmu`), made of the same code:

* ``modelDescription.xml`` in the FMI 3.0 schema, converted by :func:`fmi3_model_description`
  from the native FMI 2.0 one (so the same variables, value references, units, bounds,
  start values, log categories and default experiment): ``<Float64>``/``<Int32>``/
  ``<Boolean>`` variables, the independent variable ``time`` (FMI 3.0 requires one),
  ``instantiationToken``, ``<Output>``/``<InitialUnknown>`` with dependencies by value
  reference;
* ``sources/``: the native FMU's sources (the generated equations ``golfrig_gen.c``, the
  FMI 2.0 layer ``golfrig_native.c`` and its headers, ``golfrig_model.h``) plus
  ``fmi3_native.c`` (the FMI 3.0 API over the FMI 2.0 layer, one translation unit) and
  ``fmi3_types.h``, described by ``sources/buildDescription.xml``;
* ``binaries/x86_64-linux/<id>.so``, compiled here with the native FMUs' flags and a version
  script that exports only the ``fmi3*`` functions.

``native/fmi3_host.c`` (:func:`compile_fmi3_host`) is a plain-C FMI 3.0 host, the FMI 3.0
twin of ``native/c_host.c``: the tests run the FMI 3.0 plant in it with no Python.

Command line: ``python -m native.fmi3_fmu OUT_DIR PLANT.fmu CONTROLLER.fmu``
(``build_fmus.py --fmi-version 3`` calls :func:`build_fmi3`).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from native.build_native import (  # noqa: E402
    HOST_FLAGS,
    NativeBuildError,
    find_compiler,
)
from native.native_fmu import (  # noqa: E402
    CFLAGS,
    LINUX_FLAGS,
    _run,
    content_uuid,
    fmu_main,
    model_description,
    model_header,
    write_sources,
    zip_fmu,
)

NATIVE_DIR = Path(__file__).resolve().parent
#: The FMI 3.0 layer's own files, copied into sources/ next to the native FMU's.
FMI3_SOURCES = ("fmi3_native.c", "fmi3_types.h")
#: The compiled translation units (fmi3_native.c includes golfrig_native.c).
C_FILES = ("fmi3_native.c", "golfrig_gen.c")
PLATFORM = "x86_64-linux"
#: kind -> (model identifier, is plant)
FMI3 = {"plant": ("GolfrigPlantNative3", True),
        "controller": ("GolfrigControllerNative3", False)}
#: Only the FMI 3.0 functions leave the library (the FMI 2.0 layer stays internal).
VERSION_SCRIPT = "{\n  global: fmi3*;\n  local: *;\n};\n"

_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
#: FMI 2.0 CoSimulation attributes -> FMI 3.0 names (None: no FMI 3.0 counterpart)
_CS_ATTRS = {"modelIdentifier": "modelIdentifier", "needsExecutionTool": "needsExecutionTool",
             "canHandleVariableCommunicationStepSize": "canHandleVariableCommunicationStepSize",
             "canBeInstantiatedOnlyOncePerProcess": "canBeInstantiatedOnlyOncePerProcess",
             "canGetAndSetFMUstate": "canGetAndSetFMUState",
             "canSerializeFMUstate": "canSerializeFMUState",
             "providesDirectionalDerivative": "providesDirectionalDerivatives",
             "maxOutputDerivativeOrder": "maxOutputDerivativeOrder",
             "canInterpolateInputs": None, "canNotUseMemoryManagementFunctions": None,
             "canRunAsynchronuously": None}
_ROOT_ATTRS = ("modelName", "description", "author", "version", "copyright", "license",
               "generationTool", "generationDateAndTime", "variableNamingConvention")


def _variables(root2, md3, time_vr: int) -> list[int]:
    """Write ``<ModelVariables>`` of ``md3``; returns the value reference of each FMI 2.0
    variable by its 1-based index (index 0: unused)."""
    mv = ET.SubElement(md3, "ModelVariables")
    ET.SubElement(mv, "Float64", name="time", valueReference=str(time_vr),
                  description="simulation time (the independent variable)",
                  causality="independent", variability="continuous", unit="s")
    vr_of = [-1]
    for sv in root2.findall("ModelVariables/ScalarVariable"):
        elem = next(iter(sv))
        if elem.tag not in _TYPES:
            raise NativeBuildError(f"variable {sv.get('name')}: type {elem.tag} has no "
                                   "FMI 3.0 mapping here")
        attrs = {k: v for k, v in sv.attrib.items()}
        attrs.update(elem.attrib)
        var = ET.SubElement(mv, _TYPES[elem.tag], {k: attrs[k] for k in (
            "name", "valueReference", "description", "causality", "variability", "initial",
            "declaredType", "quantity", "unit", "displayUnit", "relativeQuantity", "min",
            "max", "nominal", "unbounded", "start") if k in attrs})
        if elem.tag == "Boolean" and "start" in attrs:
            var.set("start", "true" if attrs["start"] in ("true", "1") else "false")
        vr_of.append(int(sv.get("valueReference")))
    return vr_of


def _structure(root2, md3, vr_of: list[int]) -> None:
    ms = ET.SubElement(md3, "ModelStructure")
    for group, tag in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        for u in root2.findall(f"ModelStructure/{group}/Unknown"):
            attrs = {"valueReference": str(vr_of[int(u.get("index"))])}
            deps = u.get("dependencies")
            if deps is not None:
                attrs["dependencies"] = " ".join(str(vr_of[int(i)]) for i in deps.split())
            if u.get("dependenciesKind") is not None:
                attrs["dependenciesKind"] = u.get("dependenciesKind")
            ET.SubElement(ms, tag, attrs)
    if root2.find("ModelStructure/Derivatives") is not None:
        raise NativeBuildError("a co-simulation FMU with Derivatives: not converted")


def fmi3_model_description(xml2: bytes, model_identifier: str, token: str) -> bytes:
    """The FMI 3.0 ``modelDescription.xml`` of a native FMI 2.0 FMU's description ``xml2``.

    Raises
    ------
    NativeBuildError
        For what this conversion does not map (type definitions, other variable types,
        model exchange).
    """
    root2 = ET.fromstring(xml2)
    if root2.find("TypeDefinitions") is not None or root2.find("ModelExchange") is not None:
        raise NativeBuildError("TypeDefinitions/ModelExchange: not converted to FMI 3.0")
    md3 = ET.Element("fmiModelDescription", fmiVersion="3.0")
    for k in _ROOT_ATTRS:
        if root2.get(k) is not None:
            md3.set(k, root2.get(k))
    md3.set("modelName", model_identifier)
    md3.set("instantiationToken", token)
    md3.set("description", root2.get("description", "") + "; FMI 3.0 co-simulation")
    md3.set("generationTool", "golfrig native/fmi3_fmu.py (C generated from fmu_src by "
                              "native/codegen.py, FMI 3.0 layer native/fmi3_native.c)")
    cs = ET.SubElement(md3, "CoSimulation")
    for k, v in root2.find("CoSimulation").attrib.items():
        if k not in _CS_ATTRS:
            raise NativeBuildError(f"CoSimulation attribute {k}: no FMI 3.0 mapping here")
        if _CS_ATTRS[k] is not None:
            cs.set(_CS_ATTRS[k], v)
    cs.set("modelIdentifier", model_identifier)
    cs.set("hasEventMode", "false")
    cs.set("providesIntermediateUpdate", "false")
    cs.set("mightReturnEarlyFromDoStep", "false")
    units = root2.find("UnitDefinitions")
    units = ET.fromstring(ET.tostring(units)) if units is not None else ET.Element(
        "UnitDefinitions")
    if not any(u.get("name") == "s" for u in units.findall("Unit")):
        ET.SubElement(ET.SubElement(units, "Unit", name="s"), "BaseUnit", s="1")
    md3.append(units)
    cats = root2.find("LogCategories")
    if cats is not None:
        cats = ET.fromstring(ET.tostring(cats))
        for c in cats.findall("Category"):
            if c.get("description"):
                c.set("description", c.get("description").replace("fmi2", "fmi3"))
        md3.append(cats)
    de = root2.find("DefaultExperiment")
    if de is not None:
        ET.SubElement(md3, "DefaultExperiment", dict(de.attrib))
    vrs = [int(sv.get("valueReference")) for sv in root2.findall("ModelVariables/"
                                                                 "ScalarVariable")]
    if len(set(vrs)) != len(vrs):
        raise NativeBuildError("value references repeat across types: FMI 3.0 needs them "
                               "unique")
    vr_of = _variables(root2, md3, max(vrs) + 1)
    _structure(root2, md3, vr_of)
    ET.indent(md3, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(md3, encoding="utf-8")


def time_vr(xml3: bytes) -> int:
    """Value reference of the independent variable of an FMI 3.0 description."""
    for v in ET.fromstring(xml3).find("ModelVariables"):
        if v.get("causality") == "independent":
            return int(v.get("valueReference"))
    raise NativeBuildError("no independent variable")


def build_description(model_identifier: str) -> bytes:
    """``sources/buildDescription.xml`` (FMI 3.0 section 2.4.9)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    conf = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier)
    files = ET.SubElement(conf, "SourceFileSet", language="C99")
    for name in C_FILES:
        ET.SubElement(files, "SourceFile", name=name)
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _sources(src: Path, py_xml: bytes, model_identifier: str, token: str, plant: bool):
    """Write ``sources/`` into ``src``; returns the FMI 3.0 model description."""
    xml2 = model_description(py_xml, model_identifier, token)
    xml3 = fmi3_model_description(xml2, model_identifier, token)
    write_sources(src, xml2, model_identifier, token, plant)
    header = model_header(xml2, model_identifier, token, plant)
    (src / "golfrig_model.h").write_text(
        header + f"/* FMI 3.0: the independent variable */\n#define GR3_TIME_VR "
        f"{time_vr(xml3)}u\n", encoding="utf-8")
    for name in FMI3_SOURCES:
        shutil.copyfile(NATIVE_DIR / name, src / name)
    (src / "buildDescription.xml").write_bytes(build_description(model_identifier))
    return xml3


def compile_gen(sources: Path, out: Path, cc: str | None = None) -> Path:
    """Compile ``golfrig_gen.c`` (the same for the plant and the controller) to the object
    file ``out``, linked into both FMUs: one compile of the equations per build."""
    _run([cc or find_compiler(), *CFLAGS, "-fPIC", "-c", f"-I{sources}",
          sources / "golfrig_gen.c", "-o", out])
    return out


def compile_fmi3(sources: Path, out: Path, cc: str | None = None,
                 gen_object: Path | None = None) -> Path:
    """Compile an FMI 3.0 FMU's ``sources/`` into the shared library ``out`` (Linux);
    ``gen_object``: ``golfrig_gen.c`` already compiled by :func:`compile_gen`."""
    script = out.with_suffix(".map")
    script.write_text(VERSION_SCRIPT)
    units = [sources / f for f in C_FILES]
    if gen_object is not None:
        units[C_FILES.index("golfrig_gen.c")] = gen_object
    _run([cc or find_compiler(), *CFLAGS, *LINUX_FLAGS, f"-Wl,--version-script={script}",
          f"-I{sources}", *units, "-o", out, "-lm"])
    return out


def compile_fmi3_host(out: Path) -> Path:
    """Compile ``native/fmi3_host.c`` (the plain-C FMI 3.0 CS test host, no Python) into
    ``out``."""
    _run([find_compiler(), *HOST_FLAGS, f"-I{NATIVE_DIR}", NATIVE_DIR / "fmi3_host.c", "-o",
          out, "-ldl"])
    return Path(out)


def build_fmi3(out_dir: Path, python_fmus: dict[str, Path]) -> dict[str, Path]:
    """Build the FMI 3.0 FMUs into ``out_dir`` from the pythonfmu FMUs ``{"plant": Path,
    "controller": Path}``; returns ``{"plant": Path, "controller": Path}``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    built = {}
    with tempfile.TemporaryDirectory(prefix="golfrig_fmi3_") as top:
        gen_object = None
        for kind, (model_identifier, plant) in FMI3.items():
            with zipfile.ZipFile(python_fmus[kind]) as z:
                py_xml = z.read("modelDescription.xml")
            tmp = Path(top) / kind
            src = tmp / "sources"
            src.mkdir(parents=True)
            _sources(src, py_xml, model_identifier, "{pending}", plant)
            token = "{" + content_uuid(model_identifier, py_xml, src) + "}"
            xml3 = _sources(src, py_xml, model_identifier, token, plant)
            if gen_object is None:
                gen_object = compile_gen(src, Path(top) / "golfrig_gen.o")
            lib = compile_fmi3(src, tmp / f"{model_identifier}.so", gen_object=gen_object)
            built[kind] = zip_fmu(out_dir, model_identifier, xml3, src,
                                  {f"binaries/{PLATFORM}/{model_identifier}.so": lib})
    return built


def main(argv=None) -> int:
    return fmu_main("python -m native.fmi3_fmu", __doc__, build_fmi3, argv)


if __name__ == "__main__":
    sys.exit(main())
