"""Expressions of fmu_src.model functions evaluated by :mod:`fmu_src.runtime.pyfast`'s
generator: an operation whose operands are all known is done at generation time with the
same Python operation, the others become Python code (:class:`Expressions`); calls of
fmu_src functions are made (known arguments) or inlined (:meth:`Expressions.inline`, the
statements' side), ``min``/``max`` become Python's own rule as conditional expressions."""

from __future__ import annotations

import ast
import builtins
import math
import operator
import types

from fmu_src.runtime.pygen.emitter import Emitter
from fmu_src.runtime.pygen.source import _TUPLE_MODULES, _is_fmu_function
from fmu_src.runtime.pygen.values import (
    _NO_VALUE,
    D,
    Lst,
    S,
    Tp,
    _same_value,
    _static,
    _truth,
)

_BINOPS = {ast.Add: ("+", operator.add), ast.Sub: ("-", operator.sub),
           ast.Mult: ("*", operator.mul), ast.Div: ("/", operator.truediv),
           ast.FloorDiv: ("//", operator.floordiv), ast.Mod: ("%", operator.mod),
           ast.Pow: ("**", operator.pow)}
_CMPOPS = {ast.Lt: ("<", operator.lt), ast.LtE: ("<=", operator.le),
           ast.Gt: (">", operator.gt), ast.GtE: (">=", operator.ge),
           ast.Eq: ("==", operator.eq), ast.NotEq: ("!=", operator.ne),
           ast.Is: ("is", operator.is_), ast.IsNot: ("is not", operator.is_not)}
#: builtins called as they are (pure); min and max are rewritten, see Expressions.call
_PURE = frozenset({abs, round, float, int, len, bool, repr, str, format, ascii})
_CONV = {ord("r"): repr, ord("s"): str, ord("a"): ascii}


def _is_math(obj) -> bool:
    return getattr(obj, "__module__", None) == "math" or (
        isinstance(obj, types.BuiltinFunctionType) and getattr(math, obj.__name__, None)
        is obj)



class Expressions(Emitter):
    """The expression half of :class:`fmu_src.runtime.pygen.statements.Build`."""

    def inline(self, func, args, caller, node, ret=None):
        """``func(*args)`` inlined: the statements' side (``Build.inline``)."""
        raise NotImplementedError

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



#: ast expression class -> the Expressions method that evaluates it
_EV = {getattr(ast, name[3:]): f for name, f in vars(Expressions).items()
       if name.startswith("ev_")}
