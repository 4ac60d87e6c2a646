"""Build golfrig's native pieces: the FMU loader shim and the plain-C test host.

A pythonfmu FMU cannot be loaded by a host that is not a Python process (its binary leaves
libpython's symbols undefined; see ``native/README.md``). :func:`install_shim` fixes a built
FMU in place:

1. ``binaries/linux64/<id>.so`` (pythonfmu's library) is kept as
   ``binaries/linux64/<id>_pythonfmu.so``;
2. a validation table is generated from the FMU's ``modelDescription.xml`` (value
   reference, type, causality, variability, initial, min, max, unit, name of every variable)
   and compiled, with ``native/golfrig_shim.c``, into the new ``binaries/linux64/<id>.so``;
3. ``resources/golfrig_python.txt`` records the Python the FMU was built with (interpreter,
   shared libpython, standard library, site directories), which the shim uses when the host
   has no Python of its own.

Only a C compiler is needed (``$CC``, ``cc``, ``gcc`` or ``clang``): no Python or FMI headers.
Run it last, after every other edit of ``modelDescription.xml``: the table is a snapshot.
Running it again on a shimmed FMU rebuilds the shim and keeps the original pythonfmu library.

Command line::

    python -m native.build_native install build/fmus/*.fmu
    python -m native.build_native host /tmp/c_host
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

NATIVE_DIR = Path(__file__).resolve().parent
SHIM_SOURCE = NATIVE_DIR / "golfrig_shim.c"
HOST_SOURCE = NATIVE_DIR / "c_host.c"
PLATFORM_DIR = "binaries/linux64"
CONFIG_ENTRY = "resources/golfrig_python.txt"

#: Flags for the shim: position independent, only the fmi2* functions exported, and the
#: link fails if anything is left undefined (Python is reached through dlsym only).
SHIM_FLAGS = ("-O2", "-fPIC", "-shared", "-std=gnu11", "-fvisibility=hidden", "-Wall",
              "-Wextra", "-Wl,-z,defs")
SHIM_LIBS = ("-ldl", "-lpthread", "-lm")
HOST_FLAGS = ("-O2", "-std=gnu11", "-Wall", "-Wextra")


class NativeBuildError(RuntimeError):
    """The native build failed: no compiler, a compiler error, or an FMU it cannot shim."""


@dataclass(frozen=True)
class Variable:
    """One ``ScalarVariable`` of ``modelDescription.xml``, as the shim's table needs it."""

    name: str
    vr: int
    type: str  # "Real", "Integer", "Boolean" or "String" (Enumeration -> Integer)
    causality: str
    variability: str
    initial: str  # "exact", "approx", "calculated" or "" (none)
    min: str  # as written in the XML, "" if absent
    max: str
    unit: str


_CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local", "independent")
_VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
_TYPES = ("Real", "Integer", "Boolean", "String")


def find_compiler() -> str:
    """Return the C compiler to use: ``$CC``, else the first of cc, gcc, clang on PATH.

    Raises
    ------
    NativeBuildError
        If none is found, with the command that installs one.
    """
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    raise NativeBuildError(
        f"no C compiler found (tried {', '.join(candidates)} on PATH): the FMU's loader shim "
        "must be compiled; install one (Debian/Ubuntu: apt-get install gcc) or set CC"
    )


def _run_compiler(args: list[str]) -> None:
    proc = subprocess.run(args, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise NativeBuildError(
            f"C compiler failed (exit {proc.returncode}): {' '.join(args)}\n{proc.stderr}"
        )


def _default_initial(causality: str, variability: str) -> str:
    """FMI 2.0 default of ``initial`` (spec section 2.2.7, table of combinations)."""
    if variability == "constant" or causality == "parameter":
        return "exact"
    if causality in ("calculatedParameter", "output", "local"):
        return "calculated"
    return ""


def parse_model_description(xml_text: bytes | str) -> tuple[str, str, list[Variable]]:
    """Read the model identifier (Co-Simulation), GUID and variables of a model description.

    Raises
    ------
    NativeBuildError
        If the description has no ``CoSimulation`` element.
    """
    root = ET.fromstring(xml_text)
    cs = root.find("CoSimulation")
    if cs is None:
        raise NativeBuildError("modelDescription.xml has no <CoSimulation>: not a CS FMU")
    typedefs = {}
    for st in root.findall("TypeDefinitions/SimpleType"):
        for child in st:
            typedefs[st.get("name")] = child.attrib
    variables = []
    for sv in root.findall("ModelVariables/ScalarVariable"):
        elem = next(iter(sv))
        tag = "Integer" if elem.tag == "Enumeration" else elem.tag
        attrs = dict(typedefs.get(elem.get("declaredType"), {}))
        attrs.update(elem.attrib)
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "discrete" if tag != "Real" else "continuous")
        variables.append(Variable(
            name=sv.get("name"), vr=int(sv.get("valueReference")), type=tag,
            causality=causality, variability=variability,
            initial=sv.get("initial", _default_initial(causality, variability)),
            min=attrs.get("min", "") if tag in ("Real", "Integer") else "",
            max=attrs.get("max", "") if tag in ("Real", "Integer") else "",
            unit=attrs.get("unit", "") if tag == "Real" else "",
        ))
    return cs.get("modelIdentifier"), root.get("guid"), variables


def _c_string(s: str) -> str:
    """A C string literal for ``s`` (UTF-8, non-printable bytes as octal escapes)."""
    out = []
    for b in s.encode("utf-8"):
        c = chr(b)
        if c in '"\\':
            out.append("\\" + c)
        elif 32 <= b < 127 and c != "?":  # '?' escaped: no trigraphs
            out.append(c)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _c_bound(text: str, typ: str, upper: bool) -> tuple[str, str]:
    """(C expression of the bound, text for messages) of a min/max attribute."""
    if typ == "Integer":
        if text == "":
            return ("(double)INT_MAX" if upper else "(double)INT_MIN"), \
                ("2147483647" if upper else "-2147483648")
        return repr(float(int(text))), text
    if text == "":
        return ("INFINITY" if upper else "-INFINITY"), ("inf" if upper else "-inf")
    x = float(text)
    if math.isinf(x):
        return ("INFINITY" if x > 0 else "-INFINITY"), text
    return repr(x), text


def generate_model_header(model_identifier: str, guid: str, variables: list[Variable]) -> str:
    """C source of ``golfrig_model.h``: the shim's validation table for one FMU."""
    lines = [
        "/* Generated by native/build_native.py from modelDescription.xml: do not edit. */",
        f"#define GR_MODEL_IDENTIFIER {_c_string(model_identifier)}",
        f"#define GR_GUID {_c_string(guid)}",
        f"#define GR_NVARS {len(variables)}",
        "static const gr_var GR_VARS[GR_NVARS + 1] = {",
    ]
    for v in variables:
        lo, lo_s = _c_bound(v.min, v.type, upper=False)
        hi, hi_s = _c_bound(v.max, v.type, upper=True)
        initial = {"": "GR_INITIAL_NONE", "exact": "GR_EXACT", "approx": "GR_APPROX",
                   "calculated": "GR_CALCULATED"}[v.initial]
        lines.append(
            f"    {{{v.vr}u, {_TYPES.index(v.type)}, {_CAUSALITIES.index(v.causality)}, "
            f"{_VARIABILITIES.index(v.variability)}, {initial}, {lo}, {hi}, "
            f"{_c_string(lo_s)}, {_c_string(hi_s)}, {_c_string(v.unit)}, {_c_string(v.name)}}},"
        )
    sentinel = '{0u, 0, 0, 0, 0, 0.0, 0.0, "", "", "", ""}'  # keeps the array non-empty
    lines += [f"    {sentinel}", "};", ""]
    return "\n".join(lines)


def compile_shim(model_description: bytes | str, out_path: Path) -> Path:
    """Compile the shim for one model description into ``out_path`` (a ``.so``)."""
    model_identifier, guid, variables = parse_model_description(model_description)
    for v in variables:
        if v.type not in _TYPES:
            raise NativeBuildError(f"variable {v.name}: type {v.type} is not supported")
    cc = find_compiler()
    with tempfile.TemporaryDirectory(prefix="golfrig_shim_") as tmp:
        (Path(tmp) / "golfrig_model.h").write_text(
            generate_model_header(model_identifier, guid, variables), encoding="utf-8")
        _run_compiler([cc, *SHIM_FLAGS, f"-I{NATIVE_DIR}", f"-I{tmp}", str(SHIM_SOURCE),
                       "-o", str(out_path), *SHIM_LIBS])
    return Path(out_path)


def python_config_text() -> str:
    """``resources/golfrig_python.txt``: the Python this build runs on, for the shim.

    Keys: ``executable`` (program name given to the embedded interpreter: a venv's
    ``pyvenv.cfg`` is found from it), ``libpython`` (full path) and ``soname`` (for the
    loader's search path), ``stdlib`` (checked before initialising: a missing standard
    library would abort the host), ``path`` (site directories appended to ``sys.path``).
    """
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    names = [sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")]
    libpython, soname = "", ""
    for name in names:
        if name and (name.endswith(".so") or ".so." in name):
            cand = Path(libdir, name)
            if cand.is_file():
                libpython, soname = str(cand.resolve()), name
                break
    lines = [
        "# golfrig: the Python this FMU was built with (written by native/build_native.py).",
        "# The FMU's binary reads it when the host process has no Python of its own.",
        "# Used after GOLFRIG_PYTHON (an interpreter) and a matching python on PATH.",
        f"version={sys.version_info.major}.{sys.version_info.minor}",
        f"executable={sys.executable}",
        f"libpython={libpython}",
        f"soname={soname}",
        f"stdlib={sysconfig.get_path('stdlib')}",
    ]
    for p in site.getsitepackages():
        if Path(p).is_dir():
            lines.append(f"path={p}")
    return "\n".join(lines) + "\n"


def install_shim(fmu_path: Path) -> None:
    """Make the FMU at ``fmu_path`` loadable by any FMI host on Linux (rewrites the zip).

    Raises
    ------
    NativeBuildError
        If the FMU has no ``binaries/linux64/<modelIdentifier>.so``, no compiler is found or
        the compilation fails; the FMU is then left unchanged.
    """
    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as zin:
        names = zin.namelist()
        md = zin.read("modelDescription.xml")
        model_identifier, _, _ = parse_model_description(md)
        lib = f"{PLATFORM_DIR}/{model_identifier}.so"
        inner = f"{PLATFORM_DIR}/{model_identifier}_pythonfmu.so"
        if inner not in names and lib not in names:
            raise NativeBuildError(f"{fmu_path}: no {lib} to wrap (not a Linux pythonfmu FMU)")
        original = zin.read(inner if inner in names else lib)  # a rebuild keeps the original
        with tempfile.TemporaryDirectory(prefix="golfrig_install_") as tmp:
            shim = compile_shim(md, Path(tmp) / f"{model_identifier}.so").read_bytes()
            out = Path(tmp) / fmu_path.name
            with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
                for info in zin.infolist():
                    if info.filename not in (lib, inner, CONFIG_ENTRY):
                        zout.writestr(info, zin.read(info.filename))
                zout.writestr(_exec_info(lib), shim)
                zout.writestr(_exec_info(inner), original)
                zout.writestr(CONFIG_ENTRY, python_config_text())
            shutil.move(str(out), str(fmu_path))


def _exec_info(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o755 << 16  # rwxr-xr-x, as a shared library is unpacked
    return info


def compile_c_host(out_path: Path) -> Path:
    """Compile ``native/c_host.c`` (the plain-C FMI 2.0 CS test host) into ``out_path``."""
    cc = find_compiler()
    _run_compiler([cc, *HOST_FLAGS, f"-I{NATIVE_DIR}", str(HOST_SOURCE), "-o", str(out_path),
                   "-ldl"])
    return Path(out_path)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``install FMU...`` or ``host OUT``."""
    ap = argparse.ArgumentParser(prog="python -m native.build_native", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p_inst = sub.add_parser("install", help="install the loader shim into FMUs (in place)")
    p_inst.add_argument("fmus", nargs="+", type=Path)
    p_host = sub.add_parser("host", help="compile the plain-C test host")
    p_host.add_argument("out", type=Path)
    args = ap.parse_args(argv)
    try:
        if args.cmd == "install":
            for fmu in args.fmus:
                install_shim(fmu)
                print(f"shim installed: {fmu}")
        else:
            print(compile_c_host(args.out))
    except NativeBuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
