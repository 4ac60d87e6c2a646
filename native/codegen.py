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
agree bit for bit on the same libm (measured: tests/test_codegen.py, tests/test_native_fmu.py).

Functions are translated on demand from a list of roots with argument types (:data:`ROOTS`)
and specialised on their argument types (a function called with two type signatures would
be emitted twice, with a suffix). Roots are exported as ``golfrig_<name>``; everything else
is ``static``.

Command line: ``python -m native.codegen OUT_DIR`` writes ``golfrig_gen.h`` and
``golfrig_gen.c``.

The pure-Python path (no compiled core) is generated from the same functions too, by
:mod:`fmu_src.runtime.pyfast`: flat Python per parameter set, made inside the FMUs at run time
(``native/`` is not bundled into them), Python semantics by construction.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import math
import re
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: fmu_src modules whose functions may be translated (names are resolved across them).
MODULES = ("params", "stops", "kinematics", "dynamics", "integrate", "control")
#: Parameter namedtuples -> their tables (C struct fields, in table order).
PARAM_STRUCTS = ("PlantParams", "PlantSetup", "ControllerParams")
#: Namedtuple result types translated as C structs (module, name).
RESULT_STRUCTS = (("control", "ControlOutput"),)


class CodegenError(Exception):
    """A construct outside the translatable subset; the message names file:line."""


# ---------------------------------------------------------------------------- types
@dataclass(frozen=True)
class T:
    """A translated type: kind 'f' (double), 'b' (bool), 'none', 'str', 'param' (name),
    'tuple' (items), 'opt' (items[0] or None), 'struct' (namedtuple result, name)."""

    kind: str
    name: str = ""
    items: tuple = ()

    def __str__(self):
        if self.kind == "tuple":
            return "(" + ", ".join(map(str, self.items)) + ")"
        if self.kind == "opt":
            return f"{self.items[0]}|None"
        return self.name or self.kind


F, B, NONE, STR = T("f"), T("b"), T("none"), T("str")


def tup(*items) -> T:
    return T("tuple", items=tuple(items))


def opt(t: T) -> T:
    return T("opt", items=(t,))


def param(name: str) -> T:
    return T("param", name=name)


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


def ctype(t: T) -> str:
    if t.kind == "f":
        return "double"
    if t.kind == "b":
        return "int"
    if t.kind == "param":
        return f"const golfrig_{t.name} *"
    if t.kind == "struct":
        return f"golfrig_{t.name}"
    if t.kind in ("tuple", "opt"):
        return "golfrig_" + mangle(t)
    raise AssertionError(t)


def mangle(t: T) -> str:
    if t.kind == "f":
        return "d"
    if t.kind == "b":
        return "b"
    if t.kind == "tuple":
        return "T" + "".join(mangle(i) for i in t.items) + "_"
    if t.kind == "opt":
        return "O" + mangle(t.items[0])
    if t.kind == "struct":
        return "S" + t.name
    raise AssertionError(t)


def zero(t: T) -> str:
    if t.kind in ("f",):
        return "0.0"
    if t.kind in ("b", "str", "optstr"):
        return "0"
    return f"({ctype(t)}){{0}}"


# ---------------------------------------------------------------------------- values
@dataclass
class V:
    """A translated expression: C code, its type, and a generation-time value if static
    (a Python constant, a tuple of V for a static tuple/slice, a list for a static list)."""

    code: str
    t: T
    static: object = None
    raises: bool = False  # evaluating it may raise (a check must follow the statement)
    elems: tuple | None = None  # element values of a tuple known element by element


MISSING = object()


@dataclass
class Func:
    module: str
    name: str
    node: ast.FunctionDef
    path: str


@dataclass
class Inst:
    """One specialisation of a function: its C name, argument and return types, code."""

    func: Func
    cname: str
    argtypes: tuple
    ret: T | None = None
    code: str = ""
    exported: bool = False
    alias: str = ""  # exported name of a root first instantiated as a static function


@dataclass
class Scope:
    vars: dict = field(default_factory=dict)     # name -> T (C locals)
    bound: dict = field(default_factory=dict)    # name -> V (static bindings)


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


RUNTIME = r"""
#define gr_str_cat golfrig_str_cat
#define gr_str_repr golfrig_str_repr
/* ---- runtime of the generated code (Python semantics on doubles) ---- */
void golfrig_str_cat(golfrig_str *s, const char *t) {
    size_t k = strlen(t);
    if (s->n + k >= GOLFRIG_MSG) k = GOLFRIG_MSG - 1 - s->n;
    memcpy(s->s + s->n, t, k);
    s->n += k;
    s->s[s->n] = '\0';
}
/* repr(float) of Python: the shortest digits that read back, with '.0', 'e+NN', 'nan', 'inf' */
void golfrig_str_repr(golfrig_str *s, double x) {
    char buf[64], mant[40];
    if (isnan(x)) { gr_str_cat(s, "nan"); return; }
    if (isinf(x)) { gr_str_cat(s, x > 0 ? "inf" : "-inf"); return; }
    int prec;
    for (prec = 1; prec <= 17; prec++) {
        snprintf(buf, sizeof buf, "%.*e", prec - 1, x);
        if (strtod(buf, NULL) == x) break;
    }
    /* buf = [-]d.ddde[+-]XX: digits and decimal exponent */
    const char *p = buf;
    int neg = 0, nd = 0, e10;
    if (*p == '-') { neg = 1; p++; }
    for (; *p && *p != 'e'; p++) if (*p != '.') mant[nd++] = *p;
    mant[nd] = '\0';
    e10 = (int)strtol(p + 1, NULL, 10);
    char out[64];
    size_t n = 0;
    if (neg) out[n++] = '-';
    if (e10 >= -5 && e10 < 16) {
        if (e10 < 0) {
            out[n++] = '0'; out[n++] = '.';
            for (int i = 0; i < -e10 - 1; i++) out[n++] = '0';
            for (int i = 0; i < nd; i++) out[n++] = mant[i];
        } else {
            for (int i = 0; i <= e10; i++) out[n++] = i < nd ? mant[i] : '0';
            out[n++] = '.';
            if (nd > e10 + 1) for (int i = e10 + 1; i < nd; i++) out[n++] = mant[i];
            else out[n++] = '0';
        }
        out[n] = '\0';
    } else {
        out[n++] = mant[0];
        if (nd > 1) { out[n++] = '.'; for (int i = 1; i < nd; i++) out[n++] = mant[i]; }
        out[n] = '\0';
        snprintf(out + n, sizeof out - n, "e%c%02d", e10 < 0 ? '-' : '+', e10 < 0 ? -e10 : e10);
    }
    gr_str_cat(s, out);
}
static void gr_raise(golfrig_err *e, const char *type) {
    e->raised = 1;
    e->type = type;
    e->msg.n = 0;
    e->msg.s[0] = '\0';
}
static double gr_div(double a, double b, golfrig_err *e) {
    if (b == 0.0 && !e->raised) {
        gr_raise(e, "ZeroDivisionError");
        gr_str_cat(&e->msg, "float division by zero");
    }
    return a / b;
}
/* CPython's math module: a NaN from a non-NaN argument is "math domain error", an infinite
   result from a finite argument "math range error" (math_1 with can_overflow). */
static double gr_m1(double r, double x, int can_overflow, golfrig_err *e) {
    if (!e->raised) {
        if (isnan(r) && !isnan(x)) {
            gr_raise(e, "ValueError");
            gr_str_cat(&e->msg, "math domain error");
        } else if (isinf(r) && isfinite(x)) {
            gr_raise(e, can_overflow ? "OverflowError" : "ValueError");
            gr_str_cat(&e->msg, can_overflow ? "math range error" : "math domain error");
        }
    }
    return r;
}
static double gr_pow(double a, double b, golfrig_err *e) {
    double r = pow(a, b);
    if (!e->raised && isfinite(a) && isfinite(b)) {
        if (a == 0.0 && b < 0.0) {
            gr_raise(e, "ZeroDivisionError");
            gr_str_cat(&e->msg, "0.0 cannot be raised to a negative power");
        } else if (isinf(r)) {
            gr_raise(e, "OverflowError");
            gr_str_cat(&e->msg, "(34, 'Numerical result out of range')");
        } else if (isnan(r)) {
            gr_raise(e, "ValueError");
            gr_str_cat(&e->msg, "math domain error");
        }
    }
    return r;
}
/* int(x) of Python (math.ceil, math.floor return ints): NaN and infinities raise */
static double gr_to_int(double x, golfrig_err *e) {
    if (!e->raised && !isfinite(x)) {
        gr_raise(e, isnan(x) ? "ValueError" : "OverflowError");
        gr_str_cat(&e->msg, isnan(x) ? "cannot convert float NaN to integer"
                                     : "cannot convert float infinity to integer");
    }
    return x;
}
/* Python's min/max of two: the first argument unless the second compares smaller/larger */
static double gr_min(double a, double b) { return b < a ? b : a; }
static double gr_max(double a, double b) { return b > a ? b : a; }
""".strip()

#: math.<name> -> (C function, number of arguments, can_overflow or None = no error check)
MATH = {
    "sin": ("sin", 1, False), "cos": ("cos", 1, False), "tan": ("tan", 1, False),
    "asin": ("asin", 1, False), "acos": ("acos", 1, False), "atan": ("atan", 1, False),
    "exp": ("exp", 1, True), "expm1": ("expm1", 1, True), "log": ("log", 1, False),
    "sqrt": ("sqrt", 1, False), "tanh": ("tanh", 1, False), "sinh": ("sinh", 1, True),
    "cosh": ("cosh", 1, True), "atan2": ("atan2", 2, None), "hypot": ("hypot", 2, None),
    "copysign": ("copysign", 2, None), "fabs": ("fabs", 1, None),
}
C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary NAN HUGE_VAL "
    "INFINITY errno".split())
MATH_CONST = {"pi": math.pi, "e": math.e, "inf": math.inf, "tau": math.tau}


def lit(x: float) -> str:
    """An exact C literal of float ``x`` (repr reads back exactly)."""
    x = float(x)
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    if math.isnan(x):
        return "NAN"
    r = repr(x)
    return f"({r})" if r.startswith("-") else r


class Return(Exception):
    pass


class FuncTranslator:
    def __init__(self, gen: Generator, inst: Inst):
        self.g, self.inst, self.f = gen, inst, inst.func
        self.scope = Scope()
        self.lines: list[str] = []
        self.rets: list[tuple[int, V]] = []
        self.ind = 1

    # ---------------------------------------------------------- helpers
    def fail(self, node, what):
        self.g.fail(self.f, node, what)

    def emit(self, s: str):
        self.lines.append("    " * self.ind + s)

    def tmp(self, t: T, code: str) -> str:
        self.g.tmp += 1
        name = f"_t{self.g.tmp}"
        self.g.need(t)
        self.emit(f"{ctype(t)} {name} = {code};")
        return name

    def check(self, v: V):
        if v.raises:
            self.emit("if (gr_e->raised) @@FAIL@@;")

    # ---------------------------------------------------------- driver
    def run(self):
        node = self.f.node
        a = node.args
        if a.vararg or a.kwarg or a.kwonlyargs or a.posonlyargs:
            self.fail(node, "*args/**kwargs/keyword-only arguments")
        args = [x.arg for x in a.args]
        if len(args) != len(self.inst.argtypes):
            self.fail(node, f"a call with {len(self.inst.argtypes)} arguments")
        for n in [m for st in node.body for m in ast.walk(st)] + list(a.args):
            if isinstance(n, (ast.Name, ast.arg)):
                ident = n.id if isinstance(n, ast.Name) else n.arg
                if ident in C_KEYWORDS or re.match(r"^(_[tim]\d+|gr_.*|golfrig_.*)$", ident):
                    self.fail(n, f"the name {ident!r} (reserved in the generated C)")
        for name, t in zip(args, self.inst.argtypes):
            self.scope.vars[name] = t
            self.g.need(t)
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            body = body[1:]
        terminated = self.block(body)
        # the return type: the union of every return statement's
        kinds = [v.t for _, v in self.rets]
        if not terminated:
            kinds.append(NONE)
        ret = self.union(kinds, node)
        self.inst.ret = ret
        self.g.need(ret)
        # patch the returns
        params = set(args)
        local = [(n, t) for n, t in self.scope.vars.items() if n not in params]
        decls = [f"    {ctype(t)} {n} = {zero(t)};" for n, t in local]
        decls += ["    (void)gr_e;"] + [f"    (void){n};" for n, _ in local]
        fail_code = ("return 0" if ret.kind in ("str",) or (ret.kind == "opt" and
                                                             ret.items[0] == STR)
                     else "return" if ret.kind == "none" else f"return {zero(ret)}")
        out = []
        for ln in self.lines:
            if "@@RET" in ln:
                i = int(ln.split("@@RET")[1].split("@@")[0])
                out.append(ln.split("@@RET")[0] + self.ret_code(self.rets[i][1], ret))
            else:
                out.append(ln.replace("@@FAIL@@", fail_code))
        if not terminated and ret.kind != "none":
            out.append("    " + self.ret_code(V("", NONE, None), ret))
        self.inst.code = (self.g.signature(self.inst) + " {\n" + "\n".join(decls + out)
                          + "\n}\n")

    def union(self, kinds, node) -> T:
        uniq = []
        for k in kinds:
            if k not in uniq:
                uniq.append(k)
        if len(uniq) == 1:
            return uniq[0]
        non = [k for k in uniq if k != NONE]
        if len(non) == 1 and NONE in uniq:
            return opt(non[0])
        self.fail(node, f"returns of different types {', '.join(map(str, uniq))}")

    def ret_code(self, v: V, ret: T) -> str:
        if ret.kind == "none":
            return "return;"
        if ret.kind == "str":
            return "return 1;"
        if ret.kind == "opt":
            if ret.items[0] == STR:
                return "return 0;" if v.t == NONE else "return 1;"
            if v.t == NONE:
                return f"return ({ctype(ret)}){{0, {zero(ret.items[0])}}};"
            return f"return ({ctype(ret)}){{1, {v.code}}};"
        return f"return {self.convert(v, ret)};"

    def convert(self, v: V, t: T) -> str:
        """Code of ``v`` as a value of type ``t`` (bool -> double allowed)."""
        if v.t == t:
            return v.code
        if t == F and v.t == B:
            return f"((double)({v.code}))"
        if t.kind == "tuple" and v.t.kind == "tuple" and len(t.items) == len(v.t.items) \
                and v.elems is not None:
            return self.tuple_code(t, [self.convert(e, it) for e, it in zip(v.elems, t.items)])
        if v.t.kind == "opt" and v.t.items[0] == t:
            return f"({v.code}).v"
        raise CodegenError(f"{self.f.path}: {self.f.name}: a {v.t} where a {t} is needed")

    def tuple_code(self, t: T, codes) -> str:
        self.g.need(t)
        return f"(({ctype(t)}){{{', '.join(codes)}}})"

    # ---------------------------------------------------------- statements
    def block(self, stmts) -> bool:
        """Translate statements; True if the block always returns or raises."""
        for s in stmts:
            if self.stmt(s):
                return True
        return False

    def stmt(self, s) -> bool:
        if isinstance(s, ast.Expr):
            if isinstance(s.value, ast.Constant) and isinstance(s.value.value, str):
                return False  # a docstring or comment string
            if isinstance(s.value, ast.Call) and isinstance(s.value.func, ast.Attribute) \
                    and s.value.func.attr == "append":
                return self.append(s.value)
            v = self.expr(s.value)
            self.emit(f"(void)({v.code});")
            self.check(v)
            return False
        if isinstance(s, (ast.Import, ast.ImportFrom)):
            return False  # names are resolved across fmu_src at generation time
        if isinstance(s, ast.Pass):
            return False
        if isinstance(s, ast.Assign):
            v = self.expr(s.value)
            if len(s.targets) > 1 or self.refers(s.targets, s.value):
                if v.static is None:
                    v = V(self.tmp(v.t, v.code), v.t, None, v.raises, None)
                    self.check(v)
                    v.raises = False
            for tgt in s.targets:
                self.assign(tgt, v, s)
            self.check(v)
            return False
        if isinstance(s, ast.AugAssign):
            if not isinstance(s.target, ast.Name):
                self.fail(s, "augmented assignment to a non-name")
            cur = self.name(s.target, s.target.id)
            v = self.binop(s, cur, s.op, self.expr(s.value))
            self.assign(s.target, v, s)
            self.check(v)
            return False
        if isinstance(s, ast.Return):
            if isinstance(s.value, ast.JoinedStr):
                v = V("", STR)
            else:
                v = self.expr(s.value) if s.value is not None else V("", NONE, None)
            if v.raises:
                if v.t.kind not in ("str", "none"):
                    v = V(self.tmp(v.t, v.code), v.t, None, True, None)
                self.check(v)
            self.rets.append((len(self.rets), v))
            if v.t == STR:
                self.string_into("ret", s.value)
            self.emit(f"@@RET{len(self.rets) - 1}@@")
            return True
        if isinstance(s, ast.If):
            c = self.test(s.test)
            if c.static is not None:
                return self.block(s.body if c.static else s.orelse)
            if c.raises:
                c = V(self.tmp(B, c.code), B, None, True)
                self.check(c)
            self.emit(f"if {wrap(c.code)} {{")
            self.ind += 1
            t1 = self.block(s.body)
            self.ind -= 1
            t2 = False
            if s.orelse:
                self.emit("} else {")
                self.ind += 1
                t2 = self.block(s.orelse)
                self.ind -= 1
            self.emit("}")
            return t1 and t2
        if isinstance(s, ast.Raise):
            return self.raise_(s)
        if isinstance(s, ast.For):
            return self.for_(s)
        self.fail(s, f"statement {type(s).__name__}")

    def refers(self, targets, value) -> bool:
        names = {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
        return any(isinstance(n, ast.Name) and n.id in names for n in ast.walk(value))

    def assign(self, tgt, v: V, node):
        if isinstance(tgt, ast.Name):
            name = tgt.id
            if name == "_":
                return
            if v.t == STR or isinstance(v.static, list) or (v.elems is not None
                                                             and v.code == ""):
                self.scope.bound[name] = v  # a static tuple, list or string
                return
            if v.t == NONE:
                self.fail(node, "assigning None to a variable")
            old = self.scope.vars.get(name)
            if old is not None and old != v.t:
                if old == F and v.t == B:
                    v = V(self.convert(v, F), F)
                else:
                    self.fail(node, f"variable {name!r} of type {old} assigned a {v.t}")
            self.scope.bound.pop(name, None)
            self.scope.vars[name] = old or v.t
            self.g.need(v.t)
            self.emit(f"{name} = {v.code};")
            return
        if isinstance(tgt, (ast.Tuple, ast.List)):
            n = len(tgt.elts)
            items = self.items(v, n, node)
            for e, it in zip(tgt.elts, items):
                self.assign(e, it, node)
            return
        self.fail(node, f"assignment target {type(tgt).__name__}")

    def items(self, v: V, n: int, node) -> list[V]:
        """The n elements of tuple value v (unpacking)."""
        if v.elems is not None:
            if len(v.elems) != n:
                self.fail(node, f"unpacking {len(v.elems)} values into {n}")
            return list(v.elems)
        t = v.t
        if t.kind == "opt":
            t, code = t.items[0], f"({v.code}).v"
        else:
            code = v.code
        if t.kind != "tuple" or len(t.items) != n:
            self.fail(node, f"unpacking a {v.t} into {n} names")
        if not code.isidentifier():
            code = self.tmp(t, code)
        return [V(f"{code}.f{k}", it) for k, it in enumerate(t.items)]

    def append(self, call) -> bool:
        lst = call.func.value
        if not (isinstance(lst, ast.Name) and lst.id in self.scope.bound
                and isinstance(self.scope.bound[lst.id].static, list)):
            self.fail(call, "append to something that is not a list built in an unrolled loop")
        v = self.expr(call.args[0])
        name = self.tmp(v.t, v.code)
        self.check(v)
        self.scope.bound[lst.id].static.append(V(name, v.t))
        return False

    def for_(self, s) -> bool:
        if s.orelse:
            self.fail(s, "for ... else")
        it = s.iter
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range":
            if len(it.args) != 1 or not isinstance(s.target, ast.Name):
                self.fail(s, "range() with more than one argument or a tuple target")
            n = self.expr(it.args[0])
            if n.t != F or n.raises:
                self.fail(s, "range() of a non-number")
            self.g.tmp += 1
            i = f"_i{self.g.tmp}"
            self.emit(f"for (double {i} = 0.0; {i} < {n.code}; {i} += 1.0) {{")
            self.ind += 1
            if s.target.id != "_":
                self.scope.bound[s.target.id] = V(i, F)
            if self.block(s.body):
                self.fail(s, "return or raise inside a runtime loop")
            self.ind -= 1
            self.emit("}")
            return False
        # unrolled: over a static sequence of element values
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "zip":
            seqs = [self.seq(a) for a in it.args]
            rows = [V("", tup(*(x.t for x in row)), None, elems=tuple(row))
                    for row in zip(*seqs)]
        else:
            rows = self.seq(it)
        for row in rows:
            self.bind(s.target, row, s)
            if self.block(s.body):
                return True
        return False

    def seq(self, node) -> list[V]:
        v = self.expr(node)
        if v.elems is not None:
            return list(v.elems)
        if v.t.kind == "tuple":
            return self.items(v, len(v.t.items), node)
        self.fail(node, f"iteration over a {v.t} (only tuples are unrolled)")

    def bind(self, tgt, v: V, node):
        if isinstance(tgt, ast.Name):
            self.scope.bound[tgt.id] = v
            self.scope.vars.pop(tgt.id, None) if tgt.id not in self.scope.vars else None
            return
        if isinstance(tgt, ast.Tuple):
            for e, it in zip(tgt.elts, self.items(v, len(tgt.elts), node)):
                self.bind(e, it, node)
            return
        self.fail(node, "loop target")

    def raise_(self, s) -> bool:
        e = s.exc
        if not (isinstance(e, ast.Call) and isinstance(e.func, ast.Name) and len(e.args) == 1
                and not e.keywords):
            self.fail(s, "raise of anything but ExceptionClass(message)")
        # the message first (its own evaluation may raise instead, as in Python)
        self.g.tmp += 1
        m = f"_m{self.g.tmp}"
        self.emit(f"golfrig_str {m};")
        self.emit(f"{m}.n = 0;")
        self.emit(f"{m}.s[0] = '\\0';")
        self.string_into(f"&{m}", e.args[0])
        self.emit(f'gr_raise(gr_e, "{e.func.id}");')
        self.emit(f"gr_e->msg = {m};")
        self.emit("@@FAIL@@;")
        return True

    def string_into(self, dst: str, node):
        """Emit code writing the message expression ``node`` into golfrig_str ``dst``."""
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            self.emit(f"gr_str_cat({dst}, {cstr(node.value)});")
            return
        if isinstance(node, ast.JoinedStr):
            for part in node.values:
                if isinstance(part, ast.Constant):
                    self.emit(f"gr_str_cat({dst}, {cstr(part.value)});")
                    continue
                if part.format_spec is not None:
                    self.fail(part, "an f-string format spec")
                v = self.expr(part.value)
                if v.t == STR:
                    if v.static is not None:
                        self.emit(f"gr_str_cat({dst}, {cstr(v.static)});")
                    else:
                        self.fail(part, "a runtime string in an f-string")
                elif v.t == F and part.conversion in (-1, ord("r"), ord("s")):
                    if part.conversion == -1 and v.static is not None and \
                            isinstance(v.static, int) and not isinstance(v.static, bool):
                        self.emit(f"gr_str_cat({dst}, {cstr(str(v.static))});")
                    elif part.conversion == -1 and v.static is None and self.intlike(part.value):
                        self.fail(part, "an int in an f-string (it would print as a float)")
                    else:
                        self.emit(f"gr_str_repr({dst}, {v.code});")
                    self.check(v)
                else:
                    self.fail(part, f"formatting a {v.t} in an f-string")
            return
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            inst, args = self.call_args(node)
            if inst.ret != STR:
                self.fail(node, "a message from a function that does not return a string")
            self.emit(f"(void){inst.cname}({', '.join(args + [dst, 'gr_e'])});")
            self.emit("if (gr_e->raised) @@FAIL@@;")
            return
        self.fail(node, f"message expression {type(node).__name__}")

    def intlike(self, node) -> bool:
        return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
            node.func.id in ("len", "round")

    # ---------------------------------------------------------- expressions
    def test(self, node) -> V:
        v = self.expr(node)
        if v.static is not None and isinstance(v.static, bool):
            return v
        if v.t != B:
            self.fail(node, f"a condition of type {v.t} (only comparisons and booleans)")
        return v

    def expr(self, node) -> V:
        m = getattr(self, "e_" + type(node).__name__, None)
        if m is None:
            self.fail(node, f"expression {type(node).__name__}")
        return m(node)

    def e_Constant(self, node) -> V:
        x = node.value
        if isinstance(x, bool):
            return V("1" if x else "0", B, x)
        if isinstance(x, (int, float)):
            return V(lit(x), F, x)
        if x is None:
            return V("", NONE, None)
        if isinstance(x, str):
            return V(cstr(x), STR, x)
        self.fail(node, f"constant {x!r}")

    def e_Name(self, node) -> V:
        return self.name(node, node.id)

    def name(self, node, name) -> V:
        if name in self.scope.bound:
            return self.scope.bound[name]
        if name in self.scope.vars:
            return V(name, self.scope.vars[name])
        # a module-level constant of the function's module
        mod = self.g.mods[self.f.module]
        if hasattr(mod, name):
            x = getattr(mod, name)
            if isinstance(x, bool):
                return V("1" if x else "0", B, x)
            if isinstance(x, (int, float)):
                return V(lit(x), F, x)
            if isinstance(x, str):
                return V(cstr(x), STR, x)
            if isinstance(x, tuple) and all(isinstance(i, str) for i in x):
                return V("", tup(*(STR for _ in x)), None,
                         elems=tuple(V(cstr(i), STR, i) for i in x))
        self.fail(node, f"name {name!r} (not an argument, local or numeric module constant)")

    def e_Tuple(self, node) -> V:
        elems = tuple(self.expr(e) for e in node.elts)
        t = tup(*(e.t for e in elems))
        raises = any(e.raises for e in elems)
        if any(e.t in (STR, NONE) or e.t.kind == "tuple" and e.elems is not None
               and any(x.t == STR for x in e.elems) for e in elems):
            return V("", t, None, raises, elems)  # static only (strings)
        self.g.need(t)
        return V(self.tuple_code(t, [e.code for e in elems]), t, None, raises, elems)

    def e_List(self, node) -> V:
        if node.elts:
            self.fail(node, "a non-empty list literal")
        return V("", T("list"), [])

    def e_Attribute(self, node) -> V:
        if isinstance(node.value, ast.Name) and node.value.id == "math":
            if node.attr in MATH_CONST:
                return V(lit(MATH_CONST[node.attr]), F, MATH_CONST[node.attr])
            self.fail(node, f"math.{node.attr} as a value")
        base = self.expr(node.value)
        if base.t.kind == "param":
            fields = self.g.tables[base.t.name]
            if node.attr not in fields:
                self.fail(node, f"{base.t.name} has no field {node.attr!r}")
            return V(f"{base.code}->{node.attr}", F)
        self.fail(node, f"attribute .{node.attr} of a {base.t}")

    def e_Subscript(self, node) -> V:
        base = self.expr(node.value)
        sl = node.slice
        if isinstance(base.static, list):  # a list built in an unrolled loop
            k = self.const_int(sl)
            return base.static[k]
        t = base.t.items[0] if base.t.kind == "opt" else base.t
        code = f"({base.code}).v" if base.t.kind == "opt" else base.code
        if t.kind != "tuple":
            self.fail(node, f"subscript of a {base.t}")
        elems = base.elems if base.elems is not None else None
        if elems is None:
            if not code.isidentifier() and not code.replace(".", "").replace("_", "").isalnum():
                code = f"({code})"
            elems = tuple(V(f"{code}.f{k}", it) for k, it in enumerate(t.items))
        if isinstance(sl, ast.Slice):
            if sl.step is not None:
                self.fail(node, "a slice step")
            lo = self.const_int(sl.lower) if sl.lower is not None else None
            hi = self.const_int(sl.upper) if sl.upper is not None else None
            part = elems[lo:hi]
            return V("", tup(*(e.t for e in part)), None, base.raises, tuple(part))
        k = self.const_int(sl)
        if not -len(elems) <= k < len(elems):
            self.fail(node, f"index {k} of a {len(elems)}-tuple")
        return elems[k]

    def const_int(self, node) -> int:
        v = self.expr(node)
        if not isinstance(v.static, int) or isinstance(v.static, bool):
            if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
                return -self.const_int(node.operand)
            self.fail(node, "a subscript that is not an integer constant")
        return v.static

    def e_UnaryOp(self, node) -> V:
        v = self.expr(node.operand)
        if isinstance(node.op, ast.Not):
            if v.static is not None and isinstance(v.static, bool):
                return V("0" if v.static else "1", B, not v.static)
            if v.t != B:
                self.fail(node, f"not of a {v.t}")
            return V(f"(!{v.code})", B, None, v.raises)
        if isinstance(node.op, ast.USub):
            v = self.num(v, node)
            st = -v.static if isinstance(v.static, (int, float)) else None
            return V(f"(-{v.code})", F, st, v.raises)
        if isinstance(node.op, ast.UAdd):
            return self.num(v, node)
        self.fail(node, f"unary {type(node.op).__name__}")

    def num(self, v: V, node) -> V:
        if v.t == F:
            return v
        if v.t == B:
            return V(f"((double){v.code})", F, None, v.raises)
        if v.t.kind == "opt" and v.t.items[0] == F:  # narrowed by an `is not None` test
            return V(f"({v.code}).v", F, None, v.raises)
        self.fail(node, f"arithmetic on a {v.t}")

    def e_BinOp(self, node) -> V:
        return self.binop(node, self.expr(node.left), node.op, self.expr(node.right))

    def binop(self, node, a: V, op, b: V) -> V:
        a, b = self.num(a, node), self.num(b, node)
        r = a.raises or b.raises
        if isinstance(op, ast.Add):
            return V(f"({a.code} + {b.code})", F, None, r)
        if isinstance(op, ast.Sub):
            return V(f"({a.code} - {b.code})", F, None, r)
        if isinstance(op, ast.Mult):
            return V(f"({a.code} * {b.code})", F, None, r)
        if isinstance(op, ast.Div):
            if isinstance(b.static, (int, float)) and b.static != 0:
                return V(f"({a.code} / {b.code})", F, None, r)
            return V(f"gr_div({a.code}, {b.code}, gr_e)", F, None, True)
        if isinstance(op, ast.Pow):
            return V(f"gr_pow({a.code}, {b.code}, gr_e)", F, None, True)
        self.fail(node, f"operator {type(op).__name__}")

    def e_BoolOp(self, node) -> V:
        vals = [self.test(v) for v in node.values]
        is_and = isinstance(node.op, ast.And)
        live = []
        for v in vals:
            if v.static is not None:
                if v.static != is_and:  # False in `and` / True in `or` decides
                    if not live:
                        return V("1" if v.static else "0", B, v.static)
                    live.append(V("1" if v.static else "0", B))
                    break
                continue  # neutral
            live.append(v)
        if not live:
            return V("1" if is_and else "0", B, is_and)
        op = " && " if is_and else " || "
        return V("(" + op.join(v.code for v in live) + ")", B, None,
                 any(v.raises for v in live))

    def e_Compare(self, node) -> V:
        left = self.expr(node.left)
        parts, raises = [], left.raises
        for op, right_node in zip(node.ops, node.comparators):
            right = self.expr(right_node)
            raises = raises or right.raises
            if isinstance(op, (ast.Is, ast.IsNot)):
                if right.t != NONE:
                    self.fail(node, "`is` with anything but None")
                neg = isinstance(op, ast.IsNot)
                if left.t.kind == "opt":
                    parts.append(f"({left.code}).some" if neg else f"(!({left.code}).some)")
                else:  # the type decides
                    st = (left.t != NONE) == neg
                    if len(node.ops) == 1:
                        return V("1" if st else "0", B, st)
                    parts.append("1" if st else "0")
                left = right
                continue
            if left.t.kind == "param" or right.t.kind == "param":
                self.fail(node, "comparing parameter sets")
            sym = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==",
                   ast.NotEq: "!="}.get(type(op))
            if sym is None:
                self.fail(node, f"comparison {type(op).__name__}")
            if isinstance(left.static, (int, float)) and isinstance(right.static, (int, float)) \
                    and len(node.ops) == 1 and not isinstance(left.static, bool):
                st = eval(f"{left.static!r} {sym} {right.static!r}")  # noqa: S307 - numbers
                return V("1" if st else "0", B, st)
            a, b = self.num(left, node), self.num(right, node)
            parts.append(f"({a.code} {sym} {b.code})")
            left = right
        if len(parts) == 1:
            return V(parts[0], B, None, raises)
        return V("(" + " && ".join(parts) + ")", B, None, raises)

    def e_IfExp(self, node) -> V:
        c = self.test(node.test)
        if c.static is not None:
            return self.expr(node.body if c.static else node.orelse)
        a, b = self.expr(node.body), self.expr(node.orelse)
        t = a.t
        if a.t != b.t:
            if {a.t, b.t} <= {F, B}:
                t = F
            else:
                self.fail(node, f"a conditional expression of types {a.t} and {b.t}")
        return V(f"({c.code} ? {self.convert(a, t)} : {self.convert(b, t)})", t, None,
                 c.raises or a.raises or b.raises)

    def e_Call(self, node) -> V:
        fn = node.func
        if node.keywords:
            self.fail(node, "keyword arguments")
        if isinstance(fn, ast.Attribute) and isinstance(fn.value, ast.Name) \
                and fn.value.id == "math":
            return self.math_call(node, fn.attr)
        if not isinstance(fn, ast.Name):
            self.fail(node, "a call of anything but a name or math.<function>")
        name = fn.id
        if name in ("min", "max"):
            args = [self.num(self.expr(a), node) for a in node.args]
            if len(args) < 2:
                self.fail(node, f"{name}() of fewer than 2 arguments")
            code = args[0].code
            for a in args[1:]:
                code = f"gr_{name}({code}, {a.code})"
            return V(code, F, None, any(a.raises for a in args))
        if name == "abs":
            a = self.num(self.expr(node.args[0]), node)
            return V(f"fabs({a.code})", F, None, a.raises)
        if name == "round":
            if len(node.args) != 1:
                self.fail(node, "round() with ndigits")
            a = self.num(self.expr(node.args[0]), node)
            return V(f"rint({a.code})", F, None, a.raises)
        if name == "float":
            return self.num(self.expr(node.args[0]), node)
        if name == "len":
            v = self.expr(node.args[0])
            t = v.t.items[0] if v.t.kind == "opt" else v.t
            n = len(v.elems) if v.elems is not None else len(t.items) if t.kind == "tuple" \
                else None
            if n is None:
                self.fail(node, f"len() of a {v.t}")
            return V(lit(n), F, n)
        if name in self.g.results:
            fields = self.g.results[name]
            if len(node.args) != len(fields):
                self.fail(node, f"{name}() with {len(node.args)} of {len(fields)} fields")
            args = [self.expr(a) for a in node.args]
            codes = [self.convert(self.num(a, node), F) for a in args]
            return V(f"((golfrig_{name}){{{', '.join(codes)}}})", T("struct", name=name), None,
                     any(a.raises for a in args))
        if name in self.g.funcs:
            inst, args = self.call_args(node)
            if inst.ret == STR or (inst.ret.kind == "opt" and inst.ret.items[0] == STR):
                self.fail(node, "a call of a message function outside raise/return")
            if inst.ret.kind == "none":
                self.fail(node, "a call of a function without a value")
            return V(f"{inst.cname}({', '.join(args + ['gr_e'])})", inst.ret, None, True)
        self.fail(node, f"a call of {name}()")

    def call_args(self, node):
        name = node.func.id
        func = self.g.funcs[name]
        params = func.node.args.args
        defaults = func.node.args.defaults
        vals = [self.expr(a) for a in node.args]
        n_missing = len(params) - len(vals)
        if n_missing < 0 or n_missing > len(defaults):
            self.fail(node, f"a call of {name}() with {len(vals)} arguments")
        for d in defaults[len(defaults) - n_missing:]:
            vals.append(FuncTranslator(self.g, self.inst).expr(d))  # constant defaults
        types = []
        for v in vals:
            if v.t == STR or v.t.kind == "list":
                self.fail(node, f"passing a {v.t} to {name}()")
            types.append(v.t)
        inst = self.g.instance(name, tuple(types))
        codes = []
        for v in vals:
            if v.t == NONE:
                self.fail(node, f"passing None to {name}() (declare it optional in a root)")
            codes.append(v.code)
        return inst, codes

    def math_call(self, node, attr) -> V:
        if attr == "isfinite":
            a = self.num(self.expr(node.args[0]), node)
            return V(f"(isfinite({a.code}) != 0)", B, None, a.raises)
        if attr in ("ceil", "floor"):
            a = self.num(self.expr(node.args[0]), node)
            return V(f"gr_to_int({attr}({a.code}), gr_e)", F, None, True)
        if attr not in MATH:
            self.fail(node, f"math.{attr}")
        cfun, nargs, can_overflow = MATH[attr]
        args = [self.num(self.expr(a), node) for a in node.args]
        if len(args) != nargs:
            self.fail(node, f"math.{attr} with {len(args)} arguments")
        code = f"{cfun}({', '.join(a.code for a in args)})"
        raises = any(a.raises for a in args)
        if can_overflow is None:
            return V(code, F, None, raises)
        x = args[0].code
        if not x.isidentifier():
            x = self.tmp(F, x)
            if raises:
                self.check(V(x, F, None, True))
        return V(f"gr_m1({cfun}({x}), {x}, {int(can_overflow)}, gr_e)", F, None, True)


def wrap(code: str) -> str:
    """``code`` in exactly one pair of parentheses (clang warns on ``if ((a == b))``)."""
    depth = 0
    if code.startswith("(") and code.endswith(")"):
        for k, ch in enumerate(code):
            depth += ch == "("
            depth -= ch == ")"
            if depth == 0 and k < len(code) - 1:
                break
        else:
            return code
    return f"({code})"


def cstr(s: str) -> str:
    out = []
    for b in s.encode("utf-8"):
        c = chr(b)
        if c in '"\\':
            out.append("\\" + c)
        elif 32 <= b < 127 and c != "?":
            out.append(c)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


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
