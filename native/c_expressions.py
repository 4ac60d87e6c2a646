"""Python expressions of ``fmu_src`` to C, with their types (:mod:`native.codegen`).

:class:`ExprTranslator` is the half of a function's translation that works on
expressions: the type of each (inferred from the argument types of the specialisation,
the parameter tables and the values known at generation time), its C code, and the
conversions between types (tuples, "T or None", returns). :class:`native.c_statements.
FuncTranslator` adds the statements and the function around them.
"""

from __future__ import annotations

import ast

from native.c_types import (
    MATH,
    MATH_CONST,
    NONE,
    STR,
    B,
    CodegenError,
    F,
    Inst,
    Scope,
    T,
    V,
    cstr,
    ctype,
    lit,
    opt,
    tup,
    zero,
)


class ExprTranslator:
    """Expressions of one function specialisation ``inst`` in C, for generator ``gen``
    (a :class:`native.codegen.Generator`: the functions, types and instances)."""

    def __init__(self, gen, inst: Inst):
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

    # ---------------------------------------------------------- expressions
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
            vals.append(ExprTranslator(self.g, self.inst).expr(d))  # constant defaults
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

