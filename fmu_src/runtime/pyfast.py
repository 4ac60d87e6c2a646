"""Flat Python generated from golfrig's one copy of the equations, specialised per
parameter set (issue 13: the pure-Python maths path).

When no compiled core runs (none shipped, or ``GOLFRIG_CCORE=off``) the FMUs run the
readable functions of ``fmu_src`` -- named pieces calling each other, tuples built and
unpacked, every parameter an attribute of a namedtuple. This module turns a root
function (:data:`ROOTS`) into ONE flat Python function for one parameter set, generated
from the same source (read from this package's files at import) and run with ``exec``
(no files, no compiler). The readable functions stay the oracle (``tests/runtime/test_pyfast.py``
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
  ``range(n)`` for n <= ``pygen.statements.UNROLL``, are unrolled; longer ``range``
  loops stay loops.

Semantics are Python's because the output is Python: the same exceptions with the same
messages (``SingularPostureError``, ``ModelError``, division by zero, math domain
errors), raised at the same point of the computation, and the same result types. An
argument the function is specialised on is checked on every call (identity for a
parameter set, ``==`` for ``h`` and ``n``); another value regenerates (a per-instance
cache keyed by the values). Constructs outside the subset raise :class:`GenError`
naming file, line and construct: the FMUs then log it and run the readable functions.

Nothing here is shared between FMU instances: each owns a :class:`Maths` (its generated
functions and their cache); the module holds only the source read and parsed at import
(``pygen.source.SOURCES``, ``PARSED``, read-only). Generation costs ~5-8 ms per function plus
~2-3 ms to compile it (measured: plant_step 163 lines, control_law 216), paid once per
parameter set and instance.

This module is the public side: the roots (:data:`ROOTS`), :func:`generate` and
:class:`Maths`. The generator itself is :mod:`fmu_src.runtime.pygen`: the source read and
parsed at import (``pygen.source``), the values (``pygen.values``), the lines being
generated and the joins (``pygen.emitter``), expressions (``pygen.expressions``) and
statements, inlining and the root function (``pygen.statements``, :class:`Build`).
"""

from __future__ import annotations

import math
import time
import types
import weakref
from collections import OrderedDict, deque

from fmu_src.model import control, integrate, params
from fmu_src.runtime.pygen.source import GenError, Sources
from fmu_src.runtime.pygen.statements import Build

#: a root generated this many times within this many seconds is given up for the
#: readable function (a master changing the step size or the parameters every few
#: steps would otherwise generate, ~10 ms, instead of stepping)
THRASH = (8, 1.0)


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
