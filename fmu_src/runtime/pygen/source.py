"""The source :mod:`fmu_src.runtime.pyfast` generates from: the fmu_src.model modules whose
functions are inlined, read and parsed once at import (:data:`SOURCES`, :data:`PARSED`,
read-only), the facts about a function the generator needs (its body, the names it binds,
its returns), and :class:`GenError`, raised for anything outside the generated subset."""

from __future__ import annotations

import ast
import types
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


class GenError(Exception):
    """A construct outside what the generator handles; the message names file:line."""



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
