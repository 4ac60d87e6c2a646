"""One function of ``fmu_src`` to C: its statements and the function around them
(:mod:`native.codegen`).

:class:`FuncTranslator` translates one specialisation (an :class:`native.c_types.Inst`):
the C locals, assignments (tuple unpacking too), ``if``, ``return`` joined into one
return type, ``raise`` as an error record every caller checks, ``for`` loops (C loops
over ``range``, unrolled over tuples) and message f-strings; the expressions inside
are :class:`native.c_expressions.ExprTranslator`'s.
"""

from __future__ import annotations

import ast
import re

from native.c_expressions import ExprTranslator
from native.c_types import C_KEYWORDS, NONE, STR, B, F, V, cstr, ctype, tup, wrap, zero


class FuncTranslator(ExprTranslator):
    """The C code of one function specialisation (``inst.code``, ``inst.ret``)."""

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

