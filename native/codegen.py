"""Generate C99 from golfrig's one copy of the equations in ``fmu_src/``.

The maths of the plant and the controller lives once, in Python (``fmu_src/``: floats,
``math``, namedtuple parameter sets). This module translates the functions the FMUs call,
read from their ``ast``, into C: the native source-code FMUs (``build_fmus.py --native``)
and the compiled core of the pythonfmu FMUs (:mod:`fmu_src.runtime.ccore`) are both built from its
output, so there is no second, hand-written copy of an equation.

The translator accepts a small subset of Python and fails loudly (:class:`CodegenError`,
naming file, line and construct) on anything else:

* values: floats (Python ints are C doubles: exact below 2**53), booleans, fixed-length
  tuples (C structs, by value, nested allowed), the parameter namedtuples of
  :mod:`fmu_src.model.params` (const struct pointers, fields from the tables), ``None`` and
  "T or None" (a struct with a ``some`` flag), string constants and f-strings (messages);
* statements: assignment (also tuple unpacking, multiple targets, augmented ``+= -= *= /=``),
  ``if``/``elif``/``else``, ``return``, ``raise Exc(message)``, ``for _ in range(n)``
  (a C loop), ``for ... in <tuple>`` / ``zip(<tuples>)`` (unrolled at generation time),
  ``list.append`` on a list built in such an unrolled loop, docstrings, local imports;
* expressions: ``+ - * / **`` (``**`` is ``pow``), comparisons (chains too), ``and or not``,
  conditional expressions, ``is None``/``is not None`` (folded when the type decides it),
  constant-index subscripts and slices of tuples, ``len`` of a tuple, ``abs min max round``,
  ``math.*`` functions (libm; constants inlined), module-level numeric constants (inlined as
  exact literals), calls between translated functions, namedtuple constructors.

Semantics are Python's where they differ from C's: ``min``/``max`` keep the first argument
on ties and NaN as Python does; ``round`` is round-half-even (``rint``); ``/`` by zero raises
``ZeroDivisionError("float division by zero")``; ``math`` functions raise ``ValueError("math
domain error")`` / ``OverflowError("math range error")`` where CPython's do; ``raise`` sets
an error record (exception class name and message) that every caller checks and passes up.
Operations keep Python's order (every subexpression parenthesised), and the C must be
compiled without contraction (``-ffp-contract=off``, no ``-ffast-math``): then C and Python
agree bit for bit on the same libm (measured: tests/native/test_codegen.py,
tests/native/test_native_fmu.py).

Functions are translated on demand from a list of roots with argument types (:data:`ROOTS`)
and specialised on their argument types (a function called with two type signatures would
be emitted twice, with a suffix). Roots are exported as ``golfrig_<name>``; everything else
is ``static``.

Command line: ``python -m native.codegen OUT_DIR`` writes ``golfrig_gen.h`` and
``golfrig_gen.c``.

The translator's parts: this module is the driver (the roots, the :class:`Generator` that
instantiates functions on demand and writes the header and the source, the command line);
:mod:`native.c_types` holds the types and values of the translation and the exact C
spelling of constants; :mod:`native.c_expressions` translates expressions (their types and
C code); :mod:`native.c_statements` translates a function's statements and wraps them into
a C function; :mod:`native.c_runtime` is the C runtime written at the top of the source.

The pure-Python path (no compiled core) is generated from the same functions too, by
:mod:`fmu_src.runtime.pyfast`: flat Python per parameter set, made inside the FMUs at run time
(``native/`` is not bundled into them), Python semantics by construction.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from native.c_runtime import RUNTIME  # noqa: E402
from native.c_statements import FuncTranslator  # noqa: E402
from native.c_types import (  # noqa: E402
    STR,
    CodegenError,
    F,
    Func,
    Inst,
    T,
    ctype,
    mangle,
    opt,
    param,
    tup,
)

#: fmu_src modules whose functions may be translated (names are resolved across them).
MODULES = ("params", "stops", "kinematics", "dynamics", "integrate", "control")
#: Parameter namedtuples -> their tables (C struct fields, in table order).
PARAM_STRUCTS = ("PlantParams", "PlantSetup", "ControllerParams")
#: Namedtuple result types translated as C structs (module, name).
RESULT_STRUCTS = (("control", "ControlOutput"),)

#: Entry points: (module, function, argument types, exported C name suffix).
ROOTS = (
    ("integrate", "substeps", (F, F)),
    ("integrate", "plant_step", (tup(F, F, F, F), tup(F, F), F, F, param("PlantParams"), F, F)),
    ("integrate", "plant_outputs", (tup(F, F, F, F), param("PlantParams"))),
    ("dynamics", "physical_bound_violation", (tup(F, F, F, F), F)),
    ("stops", "stop_torque", (F, F, param("PlantParams"))),
    ("kinematics", "pseudo_length_sq", (F, param("PlantParams"))),
    ("control", "polynomial", (param("ControllerParams"), param("PlantParams"))),
    ("control", "control_law", (F, F, F, F, param("ControllerParams"), param("PlantParams"),
                                tup(F, F, F, F, F, F, F), opt(tup(F, F, F)))),
    # the rest of a row of the sampled reference (native/golfrig_ccore.c's sampled run)
    ("dynamics", "saturate", (F, F, param("PlantParams"))),
    ("kinematics", "club_head", (F, F, F, F, param("PlantParams"))),
    ("stops", "stop_energy", (F, param("PlantParams"))),
)


class Generator:
    def __init__(self):
        self.mods = {m: importlib.import_module(f"fmu_src.model.{m}") for m in MODULES}
        self.funcs: dict[str, Func] = {}
        for m, mod in self.mods.items():
            path = inspect.getsourcefile(mod)
            tree = ast.parse(Path(path).read_text(encoding="utf-8"), path)
            for node in tree.body:
                if isinstance(node, ast.FunctionDef):
                    self.funcs.setdefault(node.name, Func(m, node.name, node, path))
        from fmu_src.model import params
        self.tables = {n: [r.name for r in params.TABLES[getattr(params, n)]]
                       for n in PARAM_STRUCTS}
        self.results = {}
        for m, n in RESULT_STRUCTS:
            self.results[n] = list(getattr(self.mods[m], n)._fields)
        self.insts: dict[tuple, Inst] = {}
        self.order: list[Inst] = []
        self.types: dict[str, T] = {}  # mangled -> tuple/opt type needing a typedef
        self.tmp = 0

    # -------------------------------------------------------------- errors
    def fail(self, func: Func, node, what: str):
        line = getattr(node, "lineno", func.node.lineno)
        raise CodegenError(f"{func.path}:{line}: {func.name}: {what} is outside the "
                           f"translatable subset (native/codegen.py)")

    def need(self, t: T) -> None:
        if t.kind == "opt" and t.items[0] == STR:
            return
        if t.kind in ("tuple", "opt"):
            for i in t.items:
                self.need(i)
            self.types.setdefault(mangle(t), t)

    # -------------------------------------------------------------- instances
    def instance(self, name: str, argtypes: tuple, exported=False, at=None) -> Inst:
        key = (name, argtypes)
        if key in self.insts:
            return self.insts[key]
        func = self.funcs[name]
        n_same = sum(1 for k in self.insts if k[0] == name)
        cname = (f"golfrig_{name}" if exported else f"gr_{name}") + (f"_{n_same}" if n_same
                                                                     else "")
        inst = Inst(func, cname, argtypes, exported=exported)
        self.insts[key] = inst
        FuncTranslator(self, inst).run()
        self.order.append(inst)
        return inst

    def generate(self, roots=ROOTS) -> tuple[str, str]:
        for module, name, argtypes in roots:
            if self.funcs.get(name) is None or self.funcs[name].module != module:
                raise CodegenError(f"root {module}.{name} is not a function of "
                                   f"fmu_src.model.{module}")
            inst = self.instance(name, tuple(argtypes), exported=True)
            if not inst.exported:
                inst.alias = f"golfrig_{name}"
        return self.header(), self.source()

    def signature(self, inst: Inst, alias: bool = False) -> str:
        args = [a.arg for a in inst.func.node.args.args]
        parts = [f"{ctype(t)} {a}" if t.kind != "param" else f"{ctype(t)}{a}"
                 for a, t in zip(args, inst.argtypes)]
        ret = inst.ret
        if ret.kind in ("str",) or (ret.kind == "opt" and ret.items[0] == STR):
            parts.append("golfrig_str *ret")
            rt = "int"
        elif ret.kind == "none":
            rt = "void"
        else:
            rt = ctype(ret)
        parts.append("golfrig_err *gr_e")
        if alias:
            return f"{rt} {inst.alias}({', '.join(parts)})"
        static = "" if inst.exported else "static "
        return f"{static}{rt} {inst.cname}({', '.join(parts)})"

    def wrapper(self, inst: Inst) -> str:
        """An exported function calling the static ``inst`` (a root used internally too)."""
        args = [a.arg for a in inst.func.node.args.args]
        ret = inst.ret
        if ret.kind == "str" or (ret.kind == "opt" and ret.items[0] == STR):
            args.append("ret")
        call = f"{inst.cname}({', '.join(args + ['gr_e'])})"
        body = f"    {call};" if ret.kind == "none" else f"    return {call};"
        return self.signature(inst, alias=True) + " {\n" + body + "\n}\n"

    def header(self) -> str:
        out = [
            "/* golfrig_gen.h -- GENERATED by native/codegen.py from fmu_src/: do not edit.",
            " * The types and entry points of golfrig's equations in C (see native/README.md).",
            " */",
            "#ifndef GOLFRIG_GEN_H", "#define GOLFRIG_GEN_H", "",
            "#include <stddef.h>", "",
            "#define GOLFRIG_MSG 2048",
            "/* A message under construction (f-strings; '...' past GOLFRIG_MSG - 1 bytes). */",
            "typedef struct { char s[GOLFRIG_MSG]; size_t n; } golfrig_str;",
            "/* A raised Python exception: its class name and message. */",
            "typedef struct { int raised; const char *type; golfrig_str msg; } golfrig_err;",
            "/* Append text / Python's repr(x) of a float to a message. */",
            "void golfrig_str_cat(golfrig_str *s, const char *t);",
            "void golfrig_str_repr(golfrig_str *s, double x);",
            "",
        ]
        for n, fields in self.tables.items():
            out.append(f"/* fmu_src.model.params.{n}, fields in table order */")
            out.append("typedef struct {")
            out += [f"    double {f};" for f in fields]
            out.append(f"}} golfrig_{n};")
            out.append(f"#define GOLFRIG_{n.upper()}_N {len(fields)}")
            out.append("")
        for n, fields in self.results.items():
            out.append(f"/* namedtuple {n} */")
            out.append("typedef struct {")
            out += [f"    double {f};" for f in fields]
            out.append(f"}} golfrig_{n};")
            out.append("")
        for m, t in self.types.items():
            if t.kind == "tuple":
                fs = " ".join(f"{ctype(i)} f{k};" for k, i in enumerate(t.items))
                out.append(f"typedef struct {{ {fs} }} golfrig_{m}; /* {t} */")
            else:
                out.append(f"typedef struct {{ int some; {ctype(t.items[0])} v; }} "
                           f"golfrig_{m}; /* {t} */")
        out.append("")
        for inst in self.order:
            if inst.exported or inst.alias:
                doc = ast.get_docstring(inst.func.node) or ""
                first = doc.split("\n\n")[0].replace("\n", " ").replace("*/", "* /")
                out.append(f"/* fmu_src.model.{inst.func.module}.{inst.func.name}: "
                           f"{textwrap.shorten(first, 200)} */")
                out.append(self.signature(inst, alias=bool(inst.alias)) + ";")
        out += ["", "#endif /* GOLFRIG_GEN_H */", ""]
        return "\n".join(out)

    def source(self) -> str:
        out = [
            "/* golfrig_gen.c -- GENERATED by native/codegen.py from fmu_src/: do not edit.",
            " * Compile with -ffp-contract=off and without -ffast-math: the operations are in",
            " * Python's order, and then the results are Python's bit for bit. */",
            "/* No fused multiply-add: a*b+c rounds twice in Python, so it must here too",
            "   (also where a build's flags would allow contraction, e.g. -march with FMA).",
            "   With GCC also -O3 and no errno from libm (the code checks results, never",
            "   errno): neither changes a value without -ffast-math, and the sampled",
            "   reference's C loop runs 14 % faster (0.71 -> 0.61 us per step). */",
            "#if defined(__clang__)",
            "#pragma STDC FP_CONTRACT OFF",
            "#elif defined(__GNUC__)",
            '#pragma GCC optimize("fp-contract=off", "no-math-errno", "O3")',
            "#else",
            "#pragma STDC FP_CONTRACT OFF",
            "#endif",
            "#include <math.h>", "#include <stdio.h>", "#include <stdlib.h>", "#include <string.h>",
            '#include "golfrig_gen.h"', "",
            RUNTIME, "",
        ]
        for inst in self.order:
            if not inst.exported:
                out.append(self.signature(inst) + ";")
        out.append("")
        for inst in self.order:
            out.append(f"/* fmu_src/model/{inst.func.module}.py: {inst.func.name} */")
            out.append(inst.code)
            if inst.alias:
                out.append(self.wrapper(inst))
        return "\n".join(out)


def generate(roots=ROOTS) -> tuple[str, str]:
    """``(golfrig_gen.h, golfrig_gen.c)`` text for ``roots``."""
    return Generator().generate(roots)


def write(out_dir: Path) -> tuple[Path, Path]:
    """Write ``golfrig_gen.h`` and ``golfrig_gen.c`` into ``out_dir``."""
    h, c = generate()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "golfrig_gen.h").write_text(h, encoding="utf-8")
    (out_dir / "golfrig_gen.c").write_text(c, encoding="utf-8")
    return out_dir / "golfrig_gen.h", out_dir / "golfrig_gen.c"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m native.codegen", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path, help="directory for golfrig_gen.h and golfrig_gen.c")
    args = ap.parse_args(argv)
    try:
        for p in write(args.out):
            print(p)
    except CodegenError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
