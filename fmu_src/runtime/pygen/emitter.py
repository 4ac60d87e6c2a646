"""The lines a generated function is made of (:mod:`fmu_src.runtime.pyfast`):
:class:`Emitter` holds them with what is known on the current path, names fresh locals
and the objects the code refers to, evaluates pure expressions once per path, keeps
Python's order of errors, and plans where values reaching one point from several paths
go (joins)."""

from __future__ import annotations

from fmu_src.runtime.pygen.source import GenError, Sources
from fmu_src.runtime.pygen.values import (
    D,
    Lst,
    S,
    Tp,
    _literal,
    _same,
    _same_value,
    _static,
    _truth,
)


class Emitter:
    """One generated function's lines, names and what is known on the current path."""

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


    def items(self, v, fn, node):
        if isinstance(v, (Tp, Lst)):
            return list(v.elems)
        x = _static(v)
        if isinstance(x, (tuple, list)):
            return [S(e) for e in x]
        return None
