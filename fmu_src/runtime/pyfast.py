"""Flat Python generated from golfrig's one copy of the equations, specialised per
parameter set (issue 13: the pure-Python maths path).

When no compiled core runs (none shipped, or ``GOLFRIG_CCORE=off``) the FMUs run the
readable functions of ``fmu_src`` -- named pieces calling each other, tuples built and
unpacked, every parameter an attribute of a namedtuple. This module turns a root
function (:data:`ROOTS`) into ONE flat Python function for one parameter set, generated
from the same source (read from this package's files at import) and run with ``exec``
(no files, no compiler). The readable functions stay the oracle (``tests/test_pyfast.py``
compares whole swings bit for bit) and the fallback.

What the generator does (a partial evaluator on the functions' ``ast``):

* every call of an fmu_src function is inlined; tuples become locals; a function with
  several returns is joined into locals, or, when the caller's remaining statements are
  few and end in a return, those statements are generated after each return (so
  ``stop_torque`` knows which stop it is in);
* arguments that are parameter sets, ``h``, ``n`` or the polynomial are known: their
  fields become float literals (``repr``, exact), and every operation whose operands are
  all known is done at generation time with the same Python operation on the same
  values, so ``((m2 * l1) * lc2) * s`` becomes ``K * s`` but ``m2 * (l1 * (lc2 * s))``
  keeps its three products; a call of an fmu_src function with known arguments is made at
  generation time (``has_dry_friction(p)``, ``polynomial(pc, pm)``); branches on known
  values are folded (dry friction, motor lag, encoder, mode, posture terms ...);
* a pure expression (same operation on the same locals) is computed once per path:
  ``cos(theta2)``, ``inverse_mass_matrix`` and the pseudo-link length in ``control_law``;
  a test repeated on the same locals is known inside its branches (the singular-posture
  check runs once);
* ``min``/``max`` of two become Python's own rule as a conditional expression (the second
  argument if it compares smaller/larger, else the first); ``for`` over a tuple, and
  ``range(n)`` for n <= :data:`UNROLL`, are unrolled; longer ``range`` loops stay loops.

Semantics are Python's because the output is Python: the same exceptions with the same
messages (``SingularPostureError``, ``ModelError``, division by zero, math domain
errors), raised at the same point of the computation, and the same result types. An
argument the function is specialised on is checked on every call (identity for a
parameter set, ``==`` for ``h`` and ``n``); another value regenerates (a per-instance
cache keyed by the values). Constructs outside the subset raise :class:`GenError`
naming file, line and construct: the FMUs then log it and run the readable functions.

Nothing here is shared between FMU instances: each owns a :class:`Maths` (its generated
functions and their cache); the module holds only the source read and parsed at import
(:data:`SOURCES`, :data:`PARSED`, read-only). Generation costs ~5-8 ms per function plus
~2-3 ms to compile it (measured: plant_step 163 lines, control_law 216), paid once per
parameter set and instance.
"""

from __future__ import annotations

import ast
import builtins
import importlib
import math
import operator
import time
import types
import weakref
from collections import OrderedDict, deque
from pathlib import Path

from fmu_src.model import control, dynamics, integrate, kinematics, params, stops

#: modules whose functions are inlined; their source is read and parsed once, at import
_MODULES = (stops, kinematics, dynamics, integrate, control)
#: modules whose namedtuple classes generated code may build
_TUPLE_MODULES = frozenset(m.__name__ for m in (params,) + _MODULES)


def _read_sources():
    out = []
    for mod in _MODULES:
        try:
            out.append((mod.__name__, mod.__file__, Path(mod.__file__).read_text("utf-8")))
        except (OSError, TypeError):  # no file (e.g. an importer deleted it): no source
            pass
    return tuple(out)


#: ``(module name, path, source text)`` of :data:`_MODULES` as they were at import (an FMU
#: importer may delete the files later, fmi_glue.FMU_MODULES)
SOURCES = _read_sources()

#: ``range`` loops of at most this many iterations with a known count are unrolled
UNROLL = 4
#: a caller's remaining statements are generated after each return of a callee with
#: several returns (instead of a join) when they are at most this many simple ones
DUP_STMTS = 8
#: deepest inlining
MAX_DEPTH = 40
#: a root generated this many times within this many seconds is given up for the
#: readable function (a master changing the step size or the parameters every few
#: steps would otherwise generate, ~10 ms, instead of stepping)
THRASH = (8, 1.0)


class GenError(Exception):
    """A construct outside what the generator handles; the message names file:line."""


# ----------------------------------------------------------------------------- values
class S:
    """A value known at generation time."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value


class D:
    """A value known at run time only: Python code of an expression. ``atomic``: a name
    or literal (cheap to repeat); ``raises``: evaluating it may raise; ``pure``: no side
    effect, so the same code on the same path is the same value; ``truth``: its truth
    value if known (``x and False``)."""

    __slots__ = ("code", "atomic", "raises", "pure", "truth")

    def __init__(self, code, atomic=False, raises=False, pure=True, truth=None):
        self.code, self.atomic, self.raises, self.pure, self.truth = (
            code, atomic, raises, pure, truth)


class Tp:
    """A tuple of known length whose elements are values."""

    __slots__ = ("elems",)

    def __init__(self, elems):
        self.elems = tuple(elems)


class Lst:
    """A list built at generation time (``out = []; out.append(v)``)."""

    __slots__ = ("elems",)

    def __init__(self, elems):
        self.elems = list(elems)


class _Hole:
    """The lines a ``return`` of an inlined function becomes, known once all its returns
    are (a join assigns the result locals there)."""

    __slots__ = ("lines",)

    def __init__(self):
        self.lines = []


class _Bind:
    """A loop target bound to one item (statement of an unrolled loop)."""

    __slots__ = ("target", "value", "lineno")
    _fields = ()  # no child nodes for ast.walk

    def __init__(self, target, value, lineno):
        self.target, self.value, self.lineno = target, value, lineno


_NO_VALUE = object()


def _static(v):
    """The Python value of ``v`` if fully known, else ``_NO_VALUE``."""
    if isinstance(v, S):
        return v.value
    if isinstance(v, Tp):
        items = tuple(_static(e) for e in v.elems)
        return _NO_VALUE if any(i is _NO_VALUE for i in items) else items
    return _NO_VALUE


def _truth(v):
    """The truth value of ``v`` if known (True/False), else None."""
    if isinstance(v, S):
        try:
            return bool(v.value)
        except Exception:  # noqa: BLE001 - decided at run time then
            return None
    if isinstance(v, (Tp, Lst)):
        return len(v.elems) > 0
    if v.pure and not v.raises:
        return v.truth
    return None


def _same(a, b) -> bool:
    """Whether two known values are the same value (bits of floats included)."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return repr(a) == repr(b)
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if a is None or isinstance(a, (int, str)):
        return a == b
    return False


def _same_value(a, b) -> bool:
    if isinstance(a, S) and isinstance(b, S):
        return _same(a.value, b.value)
    if isinstance(a, D) and isinstance(b, D):
        return a.atomic and a.code == b.code
    return a is b


def _literal(x):
    """Exact Python source of a constant, or None (then it is bound by name)."""
    t = type(x)
    if t is float:
        if not math.isfinite(x):
            return None
        r = repr(x)
        return f"({r})" if r.startswith("-") else r
    if t is int:
        return f"({x!r})" if x < 0 else repr(x)
    if t is bool or x is None or t is str:
        return repr(x)
    if t is tuple:
        parts = [_literal(i) for i in x]
        if any(p is None for p in parts):
            return None
        return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"
    return None


_BINOPS = {ast.Add: ("+", operator.add), ast.Sub: ("-", operator.sub),
           ast.Mult: ("*", operator.mul), ast.Div: ("/", operator.truediv),
           ast.FloorDiv: ("//", operator.floordiv), ast.Mod: ("%", operator.mod),
           ast.Pow: ("**", operator.pow)}
_CMPOPS = {ast.Lt: ("<", operator.lt), ast.LtE: ("<=", operator.le),
           ast.Gt: (">", operator.gt), ast.GtE: (">=", operator.ge),
           ast.Eq: ("==", operator.eq), ast.NotEq: ("!=", operator.ne),
           ast.Is: ("is", operator.is_), ast.IsNot: ("is not", operator.is_not)}
#: builtins called as they are (pure); min and max are rewritten, see Build.call
_PURE = frozenset({abs, round, float, int, len, bool, repr, str, format, ascii})
_CONV = {ord("r"): repr, ord("s"): str, ord("a"): ascii}
_FMU_PACKAGE = __package__


def _is_math(obj) -> bool:
    return getattr(obj, "__module__", None) == "math" or (
        isinstance(obj, types.BuiltinFunctionType) and getattr(math, obj.__name__, None)
        is obj)


def _is_fmu_function(obj) -> bool:
    return isinstance(obj, types.FunctionType) and obj.__module__ in _TUPLE_MODULES


def _body(fnode):
    body = list(fnode.body)
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        body = body[1:]
    if not body or not isinstance(body[-1], (ast.Return, ast.Raise)):
        end = ast.Return(value=None)
        ast.copy_location(end, body[-1] if body else fnode)
        body.append(end)  # the implicit return None, where every other path ends
    return body


def _locals(fnode) -> frozenset:
    """The names a function binds (arguments, assignment, loop and import targets)."""
    names = {a.arg for a in fnode.args.args}
    for s in _stmts(fnode.body):
        targets = (s.targets if isinstance(s, ast.Assign) else
                   [s.target] if isinstance(s, (ast.AugAssign, ast.AnnAssign, ast.For)) else [])
        for t in targets:
            names.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
        if isinstance(s, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in s.names)
    return frozenset(names)


class _Fn:
    """The function being generated (inlined or the root) and what its return does."""

    __slots__ = ("func", "node", "path", "locals", "ret", "loops")

    def __init__(self, func, node, path, ret, names):
        self.func, self.node, self.path, self.ret = func, node, path, ret
        self.locals = names
        self.loops = 0


def _stmts(stmts):
    """Every statement in ``stmts``, nested ones included (no expression is visited)."""
    for s in stmts:
        yield s
        for name in ("body", "orelse", "finalbody", "handlers"):
            sub = getattr(s, name, None)
            if isinstance(sub, list):
                yield from _stmts(sub)


def _returns(node) -> bool:
    """Whether the statement ``node`` holds a return."""
    return any(isinstance(s, ast.Return) for s in _stmts([node]))


def _small(stmts) -> bool:
    """Few simple statements (an if of such counts as its branches): what is generated
    after each return of a callee instead of joining its results."""
    count = 0
    for s in _stmts(stmts):
        count += 1
        if count > DUP_STMTS or not isinstance(s, (ast.Assign, ast.AugAssign, ast.Return,
                                                   ast.Raise, ast.If, ast.Pass, _Bind)):
            return False
    return True


def _parse(sources):
    """module name -> (path, function name -> (FunctionDef, local names, number of
    returns)), read-only."""
    functions = {}
    for mod, path, text in sources:
        table = {}
        for node in ast.parse(text, path).body:
            if isinstance(node, ast.FunctionDef):
                n_ret = sum(isinstance(s, ast.Return) for s in _stmts(node.body))
                table[node.name] = (node, _locals(node), n_ret)
        functions[mod] = (path, types.MappingProxyType(table))
    return types.MappingProxyType(functions)


class Sources:
    """The parsed functions of a set of sources (:data:`SOURCES`, parsed once, at import:
    read-only from then on)."""

    def __init__(self, sources=None):
        self._functions = PARSED if sources is None else _parse(sources)

    def info(self, func):
        """``(FunctionDef, path, local names, number of returns)`` of the fmu_src
        function ``func``."""
        mod = func.__module__
        if mod not in self._functions:
            raise GenError(f"{mod}.{func.__name__}: no source (not a module this generator "
                           f"inlines, or its file was not readable at import)")
        path, table = self._functions[mod]
        f = table.get(func.__name__)
        if f is None or f[0].lineno != func.__code__.co_firstlineno:
            raise GenError(f"{path}: {func.__name__}: the source read at import is not the "
                           f"code running (file changed since)")
        return f[0], path, f[1], f[2]


#: :data:`SOURCES` parsed (see :func:`_parse`), read-only
PARSED = _parse(SOURCES)


# ----------------------------------------------------------------------------- generator
class Build:
    """One generated function: the lines, the names, what is known on the current path."""

    def __init__(self, sources: Sources, plain=()):
        self.src = sources
        self.plain = tuple(plain)  # namedtuple classes built as plain tuples
        self.buf = []        # (indent, str or _Hole)
        self.ind = 1
        self.memo = {}       # pure expression code -> the local holding it (this path)
        self.facts = {}      # condition code -> its truth value on this path
        self.ns = {}         # name -> object the code refers to
        self._ns_ids = {}
        self.reserved = set()
        self.n = 0
        self.depth = 0

    # ------------------------------------------------------------------ helpers
    def fail(self, fn, node, what):
        line = getattr(node, "lineno", fn.node.lineno)
        raise GenError(f"{fn.path}:{line}: {fn.func.__name__}: {what} is outside what "
                       f"fmu_src.runtime.pyfast generates")

    def emit(self, text):
        self.buf.append((self.ind, text))

    def fresh(self, base):
        base = "".join(c if c.isalnum() or c == "_" else "_" for c in base) or "t"
        while True:
            self.n += 1
            name = f"{base}_{self.n}"
            if name not in self.reserved:
                return name

    def obj(self, x) -> str:
        """Name of the object ``x`` in the generated code's namespace."""
        key = id(x)
        name = self._ns_ids.get(key)
        if name is None:
            hint = getattr(x, "__name__", None) or type(x).__name__
            name = "_" + "".join(c if c.isalnum() else "_" for c in str(hint))
            while name in self.ns:
                name += "_"
            self.ns[name] = x
            self._ns_ids[key] = name
        return name

    def code(self, v) -> str:
        if isinstance(v, D):
            return v.code
        if isinstance(v, S):
            lit = _literal(v.value)
            return lit if lit is not None else self.obj(v.value)
        if isinstance(v, Tp):
            parts = [self.code(e) for e in v.elems]
            return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"
        return "[" + ", ".join(self.code(e) for e in v.elems) + "]"

    def local(self, v, base):
        """``v`` with every non-atomic part evaluated into a local (once per path)."""
        if isinstance(v, D):
            if v.atomic:
                return v
            if v.pure:
                name = self.memo.get(v.code)
                if name is not None:
                    return D(name, True, truth=v.truth)
            name = self.fresh(base)
            self.emit(f"{name} = {v.code}")
            if v.pure:
                self.memo[v.code] = name
            return D(name, True, truth=v.truth)
        if isinstance(v, Tp):
            return Tp(self.local(e, f"{base}{k}") for k, e in enumerate(v.elems))
        return v

    def settle(self, v):
        """``v`` with the parts that may raise evaluated now (Python's order of errors)."""
        if isinstance(v, D):
            return self.local(v, "t") if v.raises and not v.atomic else v
        if isinstance(v, Tp):
            return Tp(self.settle(e) for e in v.elems)
        return v

    def exprs(self, nodes, env, fn):
        """Values of sibling expressions, in order: an earlier one that may raise is
        evaluated before the statements a later one needs (an inlined call)."""
        vals, marks = [], []
        buf = self.buf
        for nd in nodes:
            mark = len(buf)
            v = self.ev(nd, env, fn)
            if len(buf) > mark and vals:
                for j in reversed(range(len(vals))):
                    vals[j] = self.settle_at(vals[j], marks[j])
            vals.append(v)
            marks.append(len(buf))
        return vals

    def settle_at(self, v, pos):
        saved = self.buf
        self.buf = []
        try:
            v = self.settle(v)
            lines = self.buf
        finally:
            self.buf = saved
        self.buf[pos:pos] = lines
        return v

    # ------------------------------------------------------------------ joins
    def plan(self, values, base):
        """Where values reaching one point from several paths go: ('s', known value),
        ('t', [plans]) for tuples of one length, ('v', local)."""
        if all(isinstance(v, S) for v in values) and all(
                _same(values[0].value, v.value) for v in values[1:]):
            return ("s", values[0])
        if all(isinstance(v, D) for v in values) and all(
                _same_value(values[0], v) for v in values[1:]):
            return ("s", values[0])
        tups = [v.elems if isinstance(v, Tp) else v.value if isinstance(v, S) and
                type(v.value) is tuple else None for v in values]
        if all(t is not None for t in tups) and len({len(t) for t in tups}) == 1:
            cols = zip(*[[e if isinstance(e, (S, D, Tp, Lst)) else S(e) for e in t]
                         for t in tups])
            return ("t", [self.plan(list(c), f"{base}{k}") for k, c in enumerate(cols)])
        if any(isinstance(v, Lst) for v in values):
            raise GenError(f"{base}: a list reaching one point from several paths")
        truth = {_truth(v) for v in values}
        return ("v", self.fresh(base), truth.pop() if len(truth) == 1 else None)

    def plan_lines(self, plan, v):
        if plan[0] == "s":
            return []
        if plan[0] == "t":
            elems = v.elems if isinstance(v, Tp) else tuple(S(e) for e in v.value)
            return [ln for p, e in zip(plan[1], elems) for ln in self.plan_lines(p, e)]
        return [f"{plan[1]} = {self.code(v)}"]

    def plan_value(self, plan):
        if plan[0] == "s":
            return plan[1]
        if plan[0] == "t":
            return Tp(self.plan_value(p) for p in plan[1])
        return D(plan[1], True, truth=plan[2])

    # ------------------------------------------------------------------ statements
    def block(self, stmts, env, fn) -> bool:
        """Generate ``stmts``; True when every path through them returns or raises."""
        stmts = list(stmts)
        i = 0
        while i < len(stmts):
            s = stmts[i]
            rest = stmts[i + 1:]
            if isinstance(s, ast.If):
                c = self.cond(s.test, env, fn)
                if isinstance(c, S):
                    stmts, i = list(s.body if c.value else s.orelse) + rest, 0
                    continue
                if _returns(s):
                    # a return of an inlined function is not a Python return: whatever
                    # follows the if is generated inside each branch that reaches it
                    a = self.branch(list(s.body) + rest, env, fn, c.code, True)
                    b = self.branch(list(s.orelse) + rest, env, fn, c.code, False)
                    self.emit_if(c.code, a[0], b[0])
                    return a[2] and b[2]
                a = self.branch(s.body, env, fn, c.code, True)
                b = self.branch(s.orelse, env, fn, c.code, False)
                if a[2] and b[2]:
                    self.emit_if(c.code, a[0], b[0])
                    return True
                if a[2] or b[2]:  # one branch raises: the other one's path goes on
                    keep = b if a[2] else a
                    new_env = keep[1]
                    self.memo, self.facts = keep[3]
                else:
                    new_env = self.join(a, b, env)
                self.emit_if(c.code, a[0], b[0])
                env.clear()
                env.update(new_env)
                i += 1
                continue
            if isinstance(s, ast.For):
                unrolled = self.unroll(s, env, fn)
                if unrolled is not None:
                    stmts, i = unrolled + rest, 0
                    continue
                self.loop(s, env, fn)
                i += 1
                continue
            if isinstance(s, ast.Assign) and isinstance(s.value, ast.Call) and rest \
                    and isinstance(rest[-1], (ast.Return, ast.Raise)) \
                    and fn.loops == 0 and _small(rest):
                done = self.assign_call(s, rest, env, fn)
                if done is not None:
                    return done
            if self.stmt(s, env, fn):
                return True
            i += 1
        return False

    def branch(self, stmts, env, fn, code, truth):
        saved = (self.buf, self.memo, self.facts)
        self.buf, self.memo, self.facts = [], dict(self.memo), dict(self.facts)
        self.facts[code] = truth
        self.ind += 1
        env2 = dict(env)
        try:
            term = self.block(stmts, env2, fn)
            out = (self.buf, env2, term, (self.memo, self.facts))
        finally:
            self.buf, self.memo, self.facts = saved
            self.ind -= 1
        return out

    def emit_if(self, code, buf_a, buf_b):
        self.emit(f"if {code}:")
        if buf_a:
            self.buf.extend(buf_a)
        else:
            self.buf.append((self.ind + 1, "pass"))
        if buf_b:
            self.emit("else:")
            self.buf.extend(buf_b)

    def join(self, a, b, env):
        """The environment after an if both of whose branches go on: a name bound
        differently in the two is assigned a common local at the end of each."""
        env_a, env_b = a[1], b[1]
        out = {}
        for name in env_a:
            if name not in env_b:
                continue
            va, vb = env_a[name], env_b[name]
            if va is vb or _same_value(va, vb):
                out[name] = va
                continue
            plan = self.plan([va, vb], name)
            for buf, v in ((a[0], va), (b[0], vb)):
                buf.extend((self.ind + 1, ln) for ln in self.plan_lines(plan, v))
            out[name] = self.plan_value(plan)
        return out

    def unroll(self, s, env, fn):
        """The statements of loop ``s`` unrolled, or None (a loop at run time)."""
        if s.orelse or any(isinstance(x, (ast.Break, ast.Continue)) for x in _stmts(s.body)):
            self.fail(fn, s, "for ... else, break or continue")
        it = s.iter
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "zip" \
                and "zip" not in env:
            seqs = [self.items(self.ev(a, env, fn), fn, a) for a in it.args]
            if any(q is None for q in seqs):
                self.fail(fn, s, "zip() of a sequence of unknown length")
            items = [Tp(row) for row in zip(*seqs)]
        elif isinstance(it, ast.Call) and isinstance(it.func, ast.Name) \
                and it.func.id == "range" and "range" not in env:
            args = self.exprs(it.args, env, fn)
            vals = [_static(a) for a in args]
            if any(isinstance(v, bool) or not isinstance(v, int) for v in vals):
                return None  # a count known at run time only
            r = range(*vals)
            if len(r) > UNROLL:
                return None
            items = [S(k) for k in r]
        else:
            items = self.items(self.ev(it, env, fn), fn, it)
            if items is None:
                self.fail(fn, s, "iteration over a value of unknown length")
        out = []
        for item in items:
            out.append(_Bind(s.target, item, s.lineno))
            out.extend(s.body)
        return out

    def items(self, v, fn, node):
        if isinstance(v, (Tp, Lst)):
            return list(v.elems)
        x = _static(v)
        if isinstance(x, (tuple, list)):
            return [S(e) for e in x]
        return None

    def loop(self, s, env, fn):
        """``for target in range(n)`` as a loop: the names it assigns that exist before
        it are carried in locals assigned before the loop and at the end of its body."""
        it = s.iter
        if not (isinstance(it, ast.Call) and isinstance(it.func, ast.Name)
                and it.func.id == "range" and isinstance(s.target, ast.Name)):
            self.fail(fn, s, "a loop over anything but range(n) or a known tuple")
        if _returns(s):
            self.fail(fn, s, "return inside a loop that is not unrolled")
        args = [self.local(a, "n") for a in self.exprs(it.args, env, fn)]
        assigned = {n.id for st in s.body for n in ast.walk(st)
                    if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
        carried = sorted(n for n in assigned if n in env)
        plans = {}
        for name in carried:
            v = env[name]
            if isinstance(v, Lst):
                self.fail(fn, s, f"a list ({name!r}) changed inside a loop")
            plan = self.loop_plan(v, name)
            for ln in self.plan_lines(plan, v):
                self.emit(ln)
            plans[name] = plan
            env[name] = self.plan_value(plan)
        target = s.target.id
        var = self.fresh(target if target != "_" else "i")
        saved = (self.buf, self.memo, self.facts)
        self.buf, self.memo, self.facts = [], dict(self.memo), dict(self.facts)
        self.ind += 1
        fn.loops += 1
        body_env = dict(env)
        if target != "_":
            body_env[target] = D(var, True)
        try:
            if self.block(s.body, body_env, fn):
                self.fail(fn, s, "a loop body that always raises")
            lhs, rhs = [], []
            for name in carried:
                self.loop_assign(plans[name], body_env[name], lhs, rhs, fn, s)
            if lhs:
                self.emit(f"{', '.join(lhs)} = {', '.join(rhs)}")
            body = self.buf
        finally:
            self.buf, self.memo, self.facts = saved
            self.ind -= 1
            fn.loops -= 1
        self.emit(f"for {var} in {self.obj(range)}({', '.join(self.code(a) for a in args)}):")
        self.buf.extend(body if body else [(self.ind + 1, "pass")])
        for name in assigned:
            if name not in plans:
                env.pop(name, None)  # assigned in the loop only: not known after it

    def loop_plan(self, v, base):
        if isinstance(v, Tp):
            return ("t", [self.loop_plan(e, f"{base}{k}") for k, e in enumerate(v.elems)])
        return ("v", self.fresh(base), None)

    def loop_assign(self, plan, v, lhs, rhs, fn, node):
        if plan[0] == "t":
            if not isinstance(v, Tp) or len(v.elems) != len(plan[1]):
                self.fail(fn, node, "a loop that changes the shape of a tuple it carries")
            for p, e in zip(plan[1], v.elems):
                self.loop_assign(p, e, lhs, rhs, fn, node)
            return
        if not (isinstance(v, D) and v.code == plan[1]):
            lhs.append(plan[1])
            rhs.append(self.code(v))

    def assign_call(self, s, rest, env, fn):
        """``targets = f(...)`` with f of several returns and a short rest ending in a
        return: the rest generated after each of f's returns. None: not this case."""
        call = s.value
        if call.keywords or not isinstance(call.func, ast.Name):
            return None
        callee = self.name(call.func.id, env, fn, call.func)
        if not (isinstance(callee, S) and _is_fmu_function(callee.value)):
            return None
        if self.src.info(callee.value)[3] < 2:
            return None
        args = self.exprs(call.args, env, fn)
        statics = [_static(a) for a in args]
        if all(x is not _NO_VALUE for x in statics):
            try:
                v = S(callee.value(*statics))
            except Exception:  # noqa: BLE001 - then it raises at run time, inlined
                v = None
            if v is not None:
                for t in s.targets:
                    self.assign(t, v, env, fn)
                return self.block(rest, env, fn)

        def ret(value):
            env2 = dict(env)
            for t in s.targets:
                self.assign(t, value, env2, fn)
            if not self.block(rest, env2, fn):
                self.fail(fn, s, "a continuation that does not return")

        self.inline(callee.value, args, fn, call, ret)
        return True

    def stmt(self, s, env, fn) -> bool:
        if isinstance(s, _Bind):
            self.assign(s.target, s.value, env, fn)
            return False
        if isinstance(s, ast.Expr):
            if isinstance(s.value, ast.Constant):
                return False  # a docstring or a string as comment
            call = s.value
            if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute) \
                    and call.func.attr == "append" and not call.keywords:
                lst = self.ev(call.func.value, env, fn)
                if isinstance(lst, Lst) and len(call.args) == 1:
                    lst.elems.append(self.local(self.ev(call.args[0], env, fn), "e"))
                    return False
            self.fail(fn, s, "an expression statement")
        if isinstance(s, ast.Assign):
            v = self.ev(s.value, env, fn)
            if len(s.targets) > 1:
                v = self.local(v, "t")
            for t in s.targets:
                self.assign(t, v, env, fn)
            return False
        if isinstance(s, ast.AugAssign):
            if not isinstance(s.target, ast.Name):
                self.fail(fn, s, "augmented assignment to anything but a name")
            cur = self.name(s.target.id, env, fn, s.target)
            self.assign(s.target, self.binop(cur, s.op, self.ev(s.value, env, fn), fn, s),
                        env, fn)
            return False
        if isinstance(s, ast.Return):
            if fn.loops:
                self.fail(fn, s, "return inside a loop")
            fn.ret(self.ev(s.value, env, fn) if s.value is not None else S(None))
            return True
        if isinstance(s, ast.Raise):
            if s.exc is None or s.cause is not None:
                self.fail(fn, s, "a bare raise or raise ... from")
            self.emit(f"raise {self.code(self.ev(s.exc, env, fn))}")
            return True
        if isinstance(s, ast.ImportFrom):
            mod = importlib.import_module(("." * s.level) + (s.module or ""),
                                          fn.func.__module__.rpartition(".")[0])
            for a in s.names:
                env[a.asname or a.name] = S(getattr(mod, a.name))
            return False
        if isinstance(s, ast.Import):
            for a in s.names:
                if a.asname is None and "." in a.name:
                    self.fail(fn, s, "import of a dotted name")
                env[a.asname or a.name] = S(importlib.import_module(a.name))
            return False
        if isinstance(s, ast.Pass):
            return False
        self.fail(fn, s, f"the statement {type(s).__name__}")

    def assign(self, target, v, env, fn):
        if isinstance(target, ast.Name):
            if target.id == "_":
                self.settle(v)
                return
            env[target.id] = v if isinstance(v, (S, Lst)) else self.local(v, target.id)
            return
        if isinstance(target, (ast.Tuple, ast.List)):
            if any(isinstance(e, ast.Starred) for e in target.elts):
                self.fail(fn, target, "a starred assignment")
            n = len(target.elts)
            items = self.items(v, fn, target)
            if items is None:  # a tuple known at run time only: unpacked there
                if not all(isinstance(e, ast.Name) for e in target.elts):
                    self.fail(fn, target, "nested unpacking of a run-time value")
                names = [self.fresh(e.id) for e in target.elts]
                self.emit(f"{', '.join(names)} = {self.code(v)}")
                for e, nm in zip(target.elts, names):
                    if e.id != "_":
                        env[e.id] = D(nm, True)
                return
            if len(items) != n:
                self.fail(fn, target, f"unpacking {len(items)} values into {n} names")
            for e, item in zip(target.elts, items):
                self.assign(e, item, env, fn)
            return
        self.fail(fn, target, f"assignment to {type(target).__name__}")

    # ------------------------------------------------------------------ functions
    def inline(self, func, args, caller, node, ret=None):
        """The value of ``func(*args)`` with its body generated here; with ``ret``, each
        of its returns calls ``ret(value)`` instead (and nothing is returned)."""
        fnode, path, names_bound, _ = self.src.info(func)
        a = fnode.args
        if a.vararg or a.kwarg or a.kwonlyargs or a.posonlyargs:
            self.fail(caller, node, f"a call of {func.__name__} (*args, **kwargs or keyword-only)")
        names = [x.arg for x in a.args]
        defaults = func.__defaults__ or ()
        missing = len(names) - len(args)
        if missing < 0 or missing > len(defaults):
            self.fail(caller, node, f"a call of {func.__name__} with {len(args)} arguments")
        vals = list(args) + [S(d) for d in defaults[len(defaults) - missing:]]
        env = {n: self.local(v, n) for n, v in zip(names, vals)}
        rets = []
        fn = _Fn(func, fnode, path, ret or (lambda v: self.ret_join(v, rets)), names_bound)
        self.depth += 1
        if self.depth > MAX_DEPTH:
            self.fail(caller, node, "inlining deeper than MAX_DEPTH (recursion?)")
        try:
            self.block(_body(fnode), env, fn)
        finally:
            self.depth -= 1
        if ret is not None:
            return None
        if not rets:
            self.fail(caller, node, f"a call of {func.__name__}, which always raises")
        if len(rets) == 1:
            return rets[0][1]
        plan = self.plan([v for _, v in rets], func.__name__)
        for hole, v in rets:
            hole.lines = self.plan_lines(plan, v)
        return self.plan_value(plan)

    def ret_join(self, value, rets):
        v = self.settle(value)
        hole = _Hole()
        self.buf.append((self.ind, hole))
        rets.append((hole, v))

    # ------------------------------------------------------------------ expressions
    def cond(self, node, env, fn):
        v = self.ev(node, env, fn)
        t = _truth(v)
        if t is not None:
            return S(t)
        if isinstance(v, D) and v.pure and not v.raises and v.code in self.facts:
            return S(self.facts[v.code])
        return v

    def ev(self, node, env, fn):
        m = _EV.get(type(node))
        if m is None:
            self.fail(fn, node, f"the expression {type(node).__name__}")
        return m(self, node, env, fn)

    def ev_Constant(self, node, env, fn):
        return S(node.value)

    def ev_Name(self, node, env, fn):
        return self.name(node.id, env, fn, node)

    def name(self, ident, env, fn, node):
        if ident in env:
            return env[ident]
        if ident in fn.locals:
            self.fail(fn, node, f"the name {ident!r} where it may be unbound")
        g = fn.func.__globals__
        if ident in g:
            return S(g[ident])
        if hasattr(builtins, ident):
            return S(getattr(builtins, ident))
        self.fail(fn, node, f"the unknown name {ident!r}")

    def ev_Attribute(self, node, env, fn):
        base = self.ev(node.value, env, fn)
        if isinstance(base, S):
            try:
                return S(getattr(base.value, node.attr))
            except AttributeError:
                self.fail(fn, node, f"the attribute .{node.attr} of {type(base.value).__name__}")
        if isinstance(base, D):
            return D(f"{base.code}.{node.attr}", raises=True)
        self.fail(fn, node, f"the attribute .{node.attr} of a tuple or list")

    def ev_Subscript(self, node, env, fn):
        base = self.ev(node.value, env, fn)
        sl = node.slice
        if isinstance(sl, ast.Slice):
            parts = [self.ev(x, env, fn) if x is not None else S(None)
                     for x in (sl.lower, sl.upper, sl.step)]
            idx = [_static(p) for p in parts]
            if any(i is _NO_VALUE for i in idx):
                self.fail(fn, node, "a slice with bounds known at run time only")
            key = slice(*idx)
        else:
            iv = self.ev(sl, env, fn)
            key = _static(iv)
        if isinstance(base, (Tp, Lst)) and key is not _NO_VALUE:
            try:
                got = base.elems[key]
            except (IndexError, TypeError):
                self.fail(fn, node, f"the index {key!r} of a {len(base.elems)}-tuple")
            return Tp(got) if isinstance(key, slice) else got
        x = _static(base)
        if x is not _NO_VALUE and key is not _NO_VALUE:
            try:
                return S(x[key])
            except Exception:  # noqa: BLE001 - raised at run time, as in Python
                pass
        if isinstance(key, slice):
            bounds = ":".join("" if i is None else repr(i) for i in (key.start, key.stop,
                                                                     key.step))
            return D(f"{self.code(base)}[{bounds}]", raises=True)
        ic = self.code(iv)
        return D(f"{self.code(base)}[{ic}]", raises=True)

    def ev_Tuple(self, node, env, fn):
        if any(isinstance(e, ast.Starred) for e in node.elts):
            self.fail(fn, node, "a starred tuple item")
        return Tp(self.exprs(node.elts, env, fn))

    def ev_List(self, node, env, fn):
        if any(isinstance(e, ast.Starred) for e in node.elts):
            self.fail(fn, node, "a starred list item")
        return Lst([self.local(v, "e") for v in self.exprs(node.elts, env, fn)])

    def ev_BinOp(self, node, env, fn):
        a, b = self.exprs([node.left, node.right], env, fn)
        return self.binop(a, node.op, b, fn, node)

    def binop(self, a, op, b, fn, node):
        if type(op) not in _BINOPS:
            self.fail(fn, node, f"the operator {type(op).__name__}")
        sym, f = _BINOPS[type(op)]
        xa, xb = _static(a), _static(b)
        if xa is not _NO_VALUE and xb is not _NO_VALUE:
            try:
                return S(f(xa, xb))
            except Exception:  # noqa: BLE001 - raised at run time, as in Python
                pass
        if isinstance(a, Lst) or isinstance(b, Lst):
            self.fail(fn, node, "arithmetic on a list")
        if isinstance(a, Tp) or isinstance(b, Tp):
            self.fail(fn, node, "arithmetic on a tuple")
        raises = a.raises if isinstance(a, D) else False
        raises = raises or (b.raises if isinstance(b, D) else False)
        if sym in ("/", "//", "%"):
            raises = raises or not (isinstance(xb, (int, float)) and xb != 0)
        elif sym == "**":
            raises = True
        return D(f"({self.code(a)} {sym} {self.code(b)})", raises=raises)

    def ev_UnaryOp(self, node, env, fn):
        v = self.ev(node.operand, env, fn)
        op = node.op
        x = _static(v)
        if isinstance(op, ast.Not):
            t = _truth(v)
            if t is not None:
                return S(not t)
            return D(f"(not {v.code})", raises=v.raises)
        sym, f = {ast.USub: ("-", operator.neg), ast.UAdd: ("+", operator.pos),
                  ast.Invert: ("~", operator.invert)}[type(op)]
        if x is not _NO_VALUE:
            try:
                return S(f(x))
            except Exception:  # noqa: BLE001 - raised at run time, as in Python
                pass
        if not isinstance(v, D):
            self.fail(fn, node, f"unary {sym} of a tuple or list")
        return D(f"({sym}{v.code})", raises=v.raises)

    def ev_BoolOp(self, node, env, fn):
        is_and = isinstance(node.op, ast.And)
        out = []
        truth = None
        for k, nd in enumerate(node.values):
            mark = len(self.buf)
            v = self.ev(nd, env, fn)
            if out and len(self.buf) > mark:
                self.fail(fn, nd, "an and/or operand that needs statements (an inlined "
                                  "call) after an operand known at run time only")
            last = k == len(node.values) - 1
            t = _truth(v)
            if t is None:
                out.append(v)
                continue
            if t != is_and:  # this operand decides the value: it is the result
                truth = t
                if not out:
                    return v
                out.append(v)
                break
            if last:  # neutral, but the value of the whole when reached
                if not out:
                    return v
                out.append(v)
        if len(out) == 1 and truth is None:
            return out[0]
        word = " and " if is_and else " or "
        raises = any(isinstance(v, D) and v.raises for v in out)
        return D("(" + word.join(self.code(v) for v in out) + ")", raises=raises,
                 truth=truth)

    def ev_Compare(self, node, env, fn):
        vals = self.exprs([node.left] + list(node.comparators), env, fn)
        for op in node.ops:
            if type(op) not in _CMPOPS:
                self.fail(fn, node, f"the comparison {type(op).__name__}")
        xs = [_static(v) for v in vals]
        if all(x is not _NO_VALUE for x in xs):
            try:
                ok = True
                for op, x, y in zip(node.ops, xs, xs[1:]):
                    ok = _CMPOPS[type(op)][1](x, y)
                    if not ok:
                        break
                return S(ok)
            except Exception:  # noqa: BLE001 - raised at run time, as in Python
                pass
        if len(node.ops) == 1 and isinstance(node.ops[0], (ast.Is, ast.IsNot)) \
                and xs[1] is None and isinstance(vals[0], (Tp, Lst, S)):
            return S(isinstance(node.ops[0], ast.IsNot))  # a tuple or list is not None
        parts = [self.code(vals[0])]
        for op, v in zip(node.ops, vals[1:]):
            parts += [_CMPOPS[type(op)][0], self.code(v)]
        raises = any(isinstance(v, D) and v.raises for v in vals)
        return D("(" + " ".join(parts) + ")", raises=raises)

    def ev_IfExp(self, node, env, fn):
        c = self.cond(node.test, env, fn)
        if isinstance(c, S):
            return self.ev(node.body if c.value else node.orelse, env, fn)
        arms = []
        for sub, truth in ((node.body, True), (node.orelse, False)):
            saved = (self.buf, self.memo, self.facts)
            self.buf, self.memo, self.facts = [], dict(self.memo), dict(self.facts)
            self.facts[c.code] = truth
            self.ind += 1
            try:
                arms.append((self.ev(sub, env, fn), self.buf))
            finally:
                self.buf, self.memo, self.facts = saved
                self.ind -= 1
        (va, buf_a), (vb, buf_b) = arms
        if buf_a or buf_b or isinstance(va, Lst) or isinstance(vb, Lst):
            plan = self.plan([va, vb], "c")
            buf_a.extend((self.ind + 1, ln) for ln in self.plan_lines(plan, va))
            buf_b.extend((self.ind + 1, ln) for ln in self.plan_lines(plan, vb))
            self.emit_if(c.code, buf_a, buf_b)
            return self.plan_value(plan)
        if _same_value(va, vb):
            return va
        ia, ib = self.items(va, fn, node), self.items(vb, fn, node)
        if ia is not None and ib is not None and len(ia) == len(ib):
            cc = self.local(c, "c").code
            return Tp(D(f"({self.code(x)} if {cc} else {self.code(y)})",
                        raises=any(isinstance(z, D) and z.raises for z in (x, y)))
                      for x, y in zip(ia, ib))
        raises = c.raises or any(isinstance(z, D) and z.raises for z in (va, vb))
        return D(f"({self.code(va)} if {c.code} else {self.code(vb)})", raises=raises)

    def ev_JoinedStr(self, node, env, fn):
        fmt = [p for p in node.values if isinstance(p, ast.FormattedValue)]
        vals = iter(self.exprs([p.value for p in fmt], env, fn))
        parts = []
        for p in node.values:
            if isinstance(p, ast.Constant):
                parts.append(S(p.value))
                continue
            v = next(vals)
            spec = ""
            if p.format_spec is not None:
                sv = _static(self.ev(p.format_spec, env, fn))
                if not isinstance(sv, str):
                    self.fail(fn, p, "a format spec known at run time only")
                spec = sv
            conv = _CONV.get(p.conversion)
            x = _static(v)
            if x is not _NO_VALUE:
                parts.append(S(format(conv(x) if conv else x, spec)))
                continue
            c = self.code(v)
            if conv is not None:
                c = f"{self.obj(conv)}({c})"
            parts.append(D(f"{self.obj(format)}({c}, {spec!r})", raises=True))
        merged = []
        for v in parts:
            if merged and isinstance(v, S) and isinstance(merged[-1], S):
                merged[-1] = S(merged[-1].value + v.value)
            else:
                merged.append(v)
        if all(isinstance(v, S) for v in merged):
            return S("".join(v.value for v in merged))
        return D("(" + " + ".join(self.code(v) for v in merged) + ")", raises=True)

    def ev_Call(self, node, env, fn):
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            self.fail(fn, node, "a call with keyword or starred arguments")
        f = node.func
        callee = self.ev(f, env, fn)
        if not isinstance(callee, S):
            self.fail(fn, node, "a call of a value known at run time only")
        args = self.exprs(node.args, env, fn)
        return self.call(callee.value, args, fn, node)

    def call(self, obj, args, fn, node):
        statics = [_static(a) for a in args]
        known = all(x is not _NO_VALUE for x in statics)
        if _is_fmu_function(obj):
            if known:
                try:
                    return S(obj(*statics))
                except Exception:  # noqa: BLE001 - then it raises at run time, inlined
                    pass
            return self.inline(obj, args, fn, node)
        if obj is min or obj is max:
            if len(args) < 2:
                self.fail(fn, node, f"{obj.__name__}() of one iterable")
            if known:
                return S(obj(*statics))
            vals = [self.local(a, obj.__name__) for a in args]
            sym = "<" if obj is min else ">"
            cur = vals[0]
            for k, b in enumerate(vals[1:]):
                xc, xb = _static(cur), _static(b)
                if xc is not _NO_VALUE and xb is not _NO_VALUE:
                    cur = S(obj(xc, xb))
                    continue
                cb, cc = self.code(b), self.code(cur)
                cur = D(f"({cb} if {cb} {sym} {cc} else {cc})")
                if k < len(vals) - 2:
                    cur = self.local(cur, obj.__name__)
            return cur
        if obj in _PURE or _is_math(obj):
            if known:
                try:
                    return S(obj(*statics))
                except Exception:  # noqa: BLE001 - raised at run time, as in Python
                    pass
            if obj is len:
                items = self.items(args[0], fn, node) if len(args) == 1 else None
                if items is not None:
                    return S(len(items))
            code = f"{self.obj(obj)}({', '.join(self.code(a) for a in args)})"
            return self.local(D(code, raises=True), getattr(obj, "__name__", "f"))
        if isinstance(obj, type) and issubclass(obj, BaseException):
            return D(f"{self.obj(obj)}({', '.join(self.code(a) for a in args)})",
                     raises=True, pure=False)
        if isinstance(obj, type) and issubclass(obj, tuple) and hasattr(obj, "_fields") \
                and obj.__module__ in _TUPLE_MODULES:
            if len(args) != len(obj._fields):
                self.fail(fn, node, f"{obj.__name__}() with {len(args)} of "
                                    f"{len(obj._fields)} fields")
            if obj in self.plain:
                return Tp(args)
            return D(f"{self.obj(obj)}({', '.join(self.code(a) for a in args)})",
                     raises=True)
        self.fail(fn, node, f"a call of {getattr(obj, '__name__', obj)!r}")

    # ------------------------------------------------------------------ the root
    def root(self, func, static: dict, name: str):
        """Source of ``def name(...)``: ``func`` with the arguments in ``static`` known
        (checked on entry: another value calls ``_miss`` with every argument)."""
        fnode, path, names_bound, _ = self.src.info(func)
        a = fnode.args
        if a.vararg or a.kwarg or a.kwonlyargs or a.posonlyargs:
            raise GenError(f"{path}:{fnode.lineno}: {func.__name__}: *args, **kwargs or "
                           f"keyword-only arguments")
        names = [x.arg for x in a.args]
        self.reserved.update(names)
        self.reserved.update(("_miss", name))
        defaults = func.__defaults__ or ()
        env, guard = {}, []
        for n in names:
            if n in static:
                v = static[n]
                env[n] = S(v)
                key = f"_k_{n}"
                self.ns[key] = v
                if v is None:
                    guard.append(f"{n} is not None")
                elif type(v) in (int, float):
                    guard.append(f"{n} != {key}")
                    if type(v) is float and v == 0.0:
                        guard.append(f"{self.obj(math.copysign)}(1.0, {n}) != "
                                     f"{math.copysign(1.0, v)!r}")
                else:
                    guard.append(f"{n} is not {key}")
            else:
                env[n] = D(n, True)
        sig = []
        for k, n in enumerate(names):
            d = k - (len(names) - len(defaults))
            sig.append(n if d < 0 else f"{n}={self.code(S(defaults[d]))}")
        fn = _Fn(func, fnode, path, lambda v: self.emit(f"return {self.code(v)}"),
                 names_bound)
        if guard:
            self.emit(f"if {' or '.join(guard)}:")
            self.buf.append((self.ind + 1, f"return _miss({', '.join(names)})"))
        self.block(_body(fnode), env, fn)
        flat = []  # (indent, line); a return that became nothing is a "pass" for now
        for ind, item in self.buf:
            if isinstance(item, _Hole):
                flat += [(ind, ln) for ln in (item.lines or ["pass"])]
            else:
                flat.append((ind, item))
        lines = [f"def {name}({', '.join(sig)}):",
                 f"    # generated by fmu_src.runtime.pyfast from {path}:{fnode.lineno} "
                 f"({func.__module__}.{func.__name__}); do not edit"]
        for k, (ind, text) in enumerate(flat):
            if text == "pass" and not (lines[-1].endswith(":") and (
                    k + 1 == len(flat) or flat[k + 1][0] < ind)):
                continue  # a pass only where a block would be empty
            lines.append("    " * ind + text)
        return "\n".join(lines) + "\n"


#: ast expression class -> the Build method that evaluates it
_EV = {getattr(ast, name[3:]): f for name, f in vars(Build).items() if name.startswith("ev_")}


# ----------------------------------------------------------------------------- roots
class Root:
    """A generated entry point: the readable function, the arguments it is specialised
    on (name -> the types it is generated for; a call with another type goes to the
    readable function, which raises what Python raises), the namedtuple results it
    returns as plain tuples."""

    def __init__(self, func, static: dict, plain=()):
        self.func, self.types, self.plain = func, dict(static), tuple(plain)
        self.static = tuple(static)
        self.args = func.__code__.co_varnames[:func.__code__.co_argcount]
        self.index = tuple(self.args.index(n) for n in self.static)


#: name -> Root. ``control_values`` is ``control_law`` returning a plain tuple in
#: ControlOutput order (what the controller FMU reads; where generation fails, the
#: readable ``control_law`` and its ControlOutput). ``plant_outputs`` is the plant FMU's
#: outputs on the Python path; ``rk4`` is used by no FMU: it is there for the benchmark
#: and the tests.
_STEP = {"p": params.PlantParams, "h": (float, int), "n": int}
_LAW = {"pc": params.ControllerParams, "pm": params.PlantParams, "poly": (tuple, type(None))}
ROOTS = {
    "plant_step": Root(integrate.plant_step, _STEP),
    "plant_outputs": Root(integrate.plant_outputs, {"p": params.PlantParams}),
    "rk4": Root(integrate.rk4, _STEP),
    "control_law": Root(control.control_law, _LAW),
    "control_values": Root(control.control_law, _LAW, plain=(control.ControlOutput,)),
}


def generate(root: str, values: dict, sources: Sources | None = None):
    """``(source, namespace)`` of root ``root`` specialised on ``values`` (argument name
    -> value, the root's ``static`` arguments); raises :class:`GenError`."""
    r = ROOTS[root]
    if set(values) != set(r.static):
        raise GenError(f"{root}: specialised on {sorted(values)}, not {sorted(r.static)}")
    b = Build(sources or Sources(), r.plain)
    src = b.root(r.func, values, root)
    return src, b.ns


def _key(v):
    """Hashable key of a value a root is specialised on (GenError: not one)."""
    t = type(v)
    if t is float:
        if v != v:
            raise GenError("NaN")
        return (t, v, math.copysign(1.0, v))
    if v is None or t in (int, bool, str):
        return (t, v)
    if isinstance(v, tuple):
        return (t, tuple(_key(x) for x in v))
    raise GenError(f"a {t.__name__} is not a value to specialise on")


class Maths:
    """One FMU instance's generated functions (nothing shared between instances).

    ``maths.<root>`` (a name of :data:`ROOTS`) is a function with the readable one's
    signature: the function generated for the arguments of the last call (a call with
    other parameter values generates, or takes from a cache of ``cache_size`` entries,
    the function for those and rebinds it). ``bind`` maps root names to attribute names
    of ``owner`` that are kept bound to the current function as well (the FMU's
    ``_plant_step``, ``_law``: no call layer between the FMU and the generated code).
    When generation fails, or a root had to be generated :data:`THRASH` times too
    quickly, the readable function is bound instead, for good, and ``log(message)`` is
    told why. ``sources``: the :class:`Sources` to generate from
    (default: this package's, parsed at import).
    """

    def __init__(self, owner=None, bind=None, log=None, cache_size=8, sources=None):
        self._owner = weakref.ref(owner) if owner is not None else None
        self._bind = dict(bind or {})
        self._log = log
        self._size = cache_size
        self._cache = OrderedDict()  # key -> (code, namespace, defaults, source)
        self._sources = sources
        self.failures = {}  # root -> why its generation failed
        self.generated = 0  # functions generated (not taken from the cache)
        self._recent = {}   # root -> times of its last THRASH[0] generations
        self._misses = {}
        for name in ROOTS:
            self._misses[name] = self._make_miss(name)
            self._set(name, self._misses[name])

    def _make_miss(self, name):
        def miss(*args, **kwargs):
            return self._miss(name, args, kwargs)

        miss.__name__ = name
        return miss

    def _set(self, name, f):
        setattr(self, name, f)
        attr = self._bind.get(name)
        owner = self._owner() if self._owner is not None else None
        if attr is not None and owner is not None:
            setattr(owner, attr, f)

    def _miss(self, name, args, kwargs=None):
        r = ROOTS[name]
        if kwargs or len(args) < len(r.args):  # every argument by position, as Python binds
            d = r.func.__defaults__ or ()
            first = len(r.args) - len(d)
            rest = dict(kwargs or {})
            full = list(args)
            for k in range(len(args), len(r.args)):
                if r.args[k] in rest:
                    full.append(rest.pop(r.args[k]))
                elif k >= first:
                    full.append(d[k - first])
                else:
                    return r.func(*args, **kwargs)  # Python's TypeError
            if rest or len(full) > len(r.args):
                return r.func(*args, **kwargs)  # Python's TypeError
            args = tuple(full)
        if len(args) != len(r.args):
            return r.func(*args)  # Python's TypeError
        return self.function(name, **{n: args[i] for n, i in zip(r.static, r.index)})(*args)

    def function(self, name, **static):
        """The function of root ``name`` for the values it is specialised on (e.g.
        ``function("rk4", p=p, h=h, n=n)``), generated now if needed and bound as
        ``maths.<name>``; the readable function for values it is not generated for (a
        wrong type, a NaN) or when generation fails."""
        r = ROOTS[name]
        statics = static
        if name in self.failures or set(statics) != set(r.static) or not all(
                isinstance(v, r.types[n]) and not isinstance(v, bool)
                for n, v in statics.items()):
            return r.func  # not what it is generated for: Python decides
        try:
            key = (name,) + tuple(_key(statics[n]) for n in r.static)
        except GenError:
            return r.func  # e.g. a NaN parameter: the readable function decides
        entry = self._cache.get(key)
        if entry is None:
            try:
                if self._sources is None:
                    self._sources = Sources()
                src, ns = generate(name, statics, self._sources)
                code = compile(src, f"<fmu_src.runtime.pyfast {name}>", "exec")
                scope = dict(ns)
                exec(code, scope)  # noqa: S102 - source generated here from fmu_src
                f = scope[name]
                entry = (f.__code__, ns, f.__defaults__, src)
                self.generated += 1
            except Exception as exc:  # noqa: BLE001 - the readable functions run instead
                return self._give_up(name, f"generating {name} failed ({type(exc).__name__}: "
                                           f"{exc})")
            recent = self._recent.setdefault(name, deque(maxlen=THRASH[0]))
            recent.append(time.monotonic())
            if len(recent) == THRASH[0] and recent[-1] - recent[0] < THRASH[1]:
                return self._give_up(name, f"{name} generated for {THRASH[0]} parameter sets "
                                           f"(or step sizes) within {THRASH[1]} s")
            self._cache[key] = entry
            while len(self._cache) > self._size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        code, ns, defaults, _ = entry
        scope = dict(ns)
        scope.update((f"_k_{n}", v) for n, v in statics.items())
        scope["_miss"] = self._misses[name]
        f = types.FunctionType(code, scope, name, defaults)
        self._set(name, f)
        return f

    def _give_up(self, name, why):
        """Bind the readable function of ``name`` for good and log why."""
        self.failures[name] = why
        if self._log is not None:
            self._log(f"fmu_src.runtime.pyfast: {why}; the readable fmu_src function runs instead")
        self._set(name, ROOTS[name].func)
        return ROOTS[name].func

    def source(self, name) -> str | None:
        """The generated source of the current ``name`` function (None: not generated)."""
        f = getattr(self, name)
        for code, _, _, src in self._cache.values():
            if getattr(f, "__code__", None) is code:
                return src
        return None
