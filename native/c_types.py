"""Types and values of the Python-to-C translation (:mod:`native.codegen`).

:class:`T` is a translated type (double, bool, None, string, parameter struct, tuple,
"T or None", namedtuple result), :class:`V` a translated expression (C code, its type, a
value known at generation time); :class:`Func`, :class:`Inst` and :class:`Scope` are a
function read from ``fmu_src``, one specialisation of it and its C locals. Also here:
the C spelling of types (:func:`ctype`, :func:`mangle`, :func:`zero`) and of constants
(:func:`lit`, exact; :func:`cstr`), the ``math`` functions and constants translated, and
:class:`CodegenError`, raised for anything outside the translatable subset.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, field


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

