"""The tree's architecture (issue 25, docs/architecture.md): no import cycles and every
import pointing down the layers, function-level imports included (an import inside a
function hides a cycle from the import system; it does not remove it).

The layers, bottom to top; a module may import its own room and any lower layer, never a
room of its own layer or above::

    0  fmu_src.model                         the maths
    1  fmu_src.runtime, rigs.outputs         FMU runtime; output files and figures
    2  native                                C generation and builds
    3  rigs.cosim, rigs.robots               the master; which robots
    4  rigs.verify                           verdicts
    5  rigs.plan, rigs.limits                planning; the optimal-control oracle
    6  rigs.plants, rigs.hil                 other plants; hardware in the loop
    7  build_fmus, plant_fmu, controller_fmu packaging; the FMU entry scripts
    8  rigs.experiment                       the IV-B experiment
    9  rigs.campaign                         campaigns
    10 rigs.cli, rigs.api                    the command line; the Python API
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fmu_src", "rigs", "native", "plant_fmu", "controller_fmu")

#: room (a package prefix or a top-level module) -> layer
LAYERS = {
    "fmu_src.model": 0,
    "fmu_src.runtime": 1, "rigs.outputs": 1,
    "native": 2,
    "rigs.cosim": 3, "rigs.robots": 3,
    "rigs.verify": 4,
    "rigs.plan": 5, "rigs.limits": 5,
    "rigs.plants": 6, "rigs.hil": 6,
    "build_fmus": 7, "plant_fmu": 7, "controller_fmu": 7,
    "rigs.experiment": 8,
    "rigs.campaign": 9,
    "rigs.cli": 10, "rigs.api": 10,
}
#: package ``__init__`` modules that hold only a docstring (importing one is no dependency)
SHELLS = ("fmu_src", "rigs")


def _modules() -> dict[str, Path]:
    mods = {"build_fmus": ROOT / "build_fmus.py"}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            rel = f.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            mods[".".join(parts)] = f
    return mods


def _imports(name: str, path: Path, mods) -> set[str]:
    """The project's modules ``name`` imports anywhere in its file (module, class or
    function level), resolved to the longest module name that exists."""
    out = set()
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([mod] if mod else []))
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in mods:
                t = t.rpartition(".")[0]
            if t and t != name and not name.startswith(t + "."):
                out.add(t)
    return out


def _graph():
    mods = _modules()
    return {n: _imports(n, p, mods) for n, p in mods.items()}


def _room(name: str) -> str:
    return max((r for r in LAYERS if name == r or name.startswith(r + ".")), key=len,
               default="")


def test_every_module_has_a_room():
    # a new package or top-level module must be placed in a layer before it is used
    homeless = [n for n in _graph() if n not in SHELLS and not _room(n)]
    assert not homeless, f"modules in no layer of tests/test_architecture.py: {homeless}"


def test_no_import_cycles():
    # Tarjan's strongly connected components over every import, function-level ones too
    graph = _graph()
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_imports_point_down_the_layers():
    # each import goes to the module's own room or to a lower layer (module docstring)
    up = []
    for name, deps in _graph().items():
        room = _room(name)
        if not room:
            continue
        for d in deps:
            other = _room(d)
            if d in SHELLS or other == room:
                continue
            if LAYERS[other] >= LAYERS[room]:
                up.append(f"{name} -> {d} ({room} {LAYERS[room]} -> {other} {LAYERS[other]})")
    assert not up, "imports that do not point down:\n" + "\n".join(sorted(up))
