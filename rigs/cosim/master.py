"""The co-simulation master: a plant FMU and a controller FMU on fmpy's low-level API.

Coupling, for k = 0, 1, ..., N with t_k = t0 + k*h (``coupling="gauss-seidel"``, default):

1. read the plant's outputs y_k (joint state at t_k; the plant's outputs depend on its
   state only, so no algebraic loop),
2. set them as the controller's inputs and read its commands u_k (direct feedthrough: the
   law of the sampled state),
3. set u_k as the plant's inputs, then ``doStep(t_k, h)`` on the plant and the controller,
   so u_k is held over [t_k, t_k + h) (zero-order hold; no extra delay).

``coupling="jacobi"`` is the scheme of masters that step all FMUs side by side and then
exchange outputs (libcosim's fixed-step algorithm, SSP runners): the plant applies
u_{k-1} over step k (u_0 over steps 0 and 1), one step of input delay. The result's
``tau1_cmd``/``tau2_cmd`` are then the commands the plant received in each step.

Row k of the result has y_k, u_k and the torques the plant applied over the step
(:mod:`rigs.cosim.results`). Connections are made by variable name (value references are looked
up in each model description); a vendor plant's names, units, signs and offsets go through
a ``mapping`` (:mod:`rigs.plants.mapping`; ``None`` = golfrig's own names).

A plant that cannot handle variable step sizes and declares a DefaultExperiment step is
stepped at that step, several times per macro step; the macro step must be a multiple.

Hardware in the loop: a plant with a ``link_ok`` output is a link to hardware (the HIL
stub, ``plant_fmu/golfrig_hil_stub.py``). The master then refuses a macro step other than
the plant's own period (no step-size change) and, as always, never rolls back (it uses no
FMU state). The hardware is the loop's clock: each plant ``doStep`` returns at the robot's
tick, so in real-time mode the pacer does not wait: it is anchored at the first step's
return and records, for each later step, how late its command left against the tick grid
(``Pacer.mark``). The stub's health outputs are
recorded in ``CosimResult.plant_extra``.

On an FMU error (fmpy raises for fmi2Discard/fmi2Error/fmi2Fatal) the master stops calling
that FMU at once (after a fatal status a further call may crash the process), terminates
and frees the other one, keeps every row computed so far, writes them to the CSV and
reports the FMU's own log message in ``CosimResult.error``. A ``should_stop`` hook (e.g. a
flag set by a SIGINT/SIGTERM handler) is asked before each step; when it says stop, the
run ends the same way, with ``CosimResult.interrupted`` set and no FMU blamed.

Speed: for golfrig's own FMUs (no mapping, FMI 2.0, either coupling, no HIL, no real-time
pacing) the loop is a lean one (:class:`_FastTables`): 8 raw FMI calls per step through
the libraries' own symbols (no ctypes argument conversion), each output read straight
into row k of a raw table allocated once (the plant's joint state goes to the
controller, and the controller's torques to the plant, straight from those rows), and the
result table computed from the raw tables after the loop, with the same values bit for
bit as the general loop. The cyclic garbage collector is paused during that loop.

The lean loop runs in C where it can (``loop="auto"``, the default): the compiled loop
``native/golfrig_master_loop.c``, built at first use with the shim's C compiler into a
cache folder and loaded by ctypes (:mod:`native.master_loop`), makes the same 8 calls in
the same order through the same function pointers into the same tables, so the table is
the same bit for bit; it does not know the model. Each ctypes call from Python costs
about a microsecond, most of a native FMU's step: through the compiled loop the native
pair steps in ~1-2 µs instead of ~10 µs (``benchmarks/native_bench.py``), the pythonfmu
pair gains those microseconds too. It returns to Python every 128 rows (so Ctrl-C is
handled within a chunk) and at the first status above fmi2Warning, non-finite plant
output, stop request or raising hook, with the row, the call and the counters where the
Python loop would have them: the error attribution, messages, partial table and CSV are
the Python loop's. ``should_stop`` and ``progress`` are called from C through ctypes
callbacks exactly where the Python loop calls them (once per step; ~1 µs each when
given). Without a C compiler (or where the library cannot be built or loaded) the lean
loop runs in Python; ``CosimResult.loop`` says which loop ran ("c", "python", "general")
and ``CosimResult.loop_note`` why "auto" did not run C. ``loop="python"`` or
``"general"`` forces a Python loop, ``loop="c"`` refuses (``MasterError``) to run
without the compiled loop. ``CosimResult.seconds`` has the wall times of setup, loop,
finish and CSV.

Memory: the result table (n_steps + 1 rows) is allocated once and filled in place, so a
long run's memory is the table's (160 B per row; the lean loop's raw tables add 136 B per
row until the run ends) and nothing per step; each FMU is unzipped
once per process (:mod:`rigs.cosim.fmu_cache`) and loaded from the same folder every run, so
thousands of runs in one process do not pile up copies of the FMU binaries.
"""

from __future__ import annotations

import ctypes
import functools
import gc
import math
import time
from collections import namedtuple
from collections.abc import Callable
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from fmu_src.model.params import PlantParams, make_params
from fmu_src.model.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, MODEL_PREFIX
from fmu_src.model.stops import stop_energy
from native import master_loop as _loop
from native.master_loop import LoopUnavailable
from rigs.cosim.fmu_cache import FmuCache, default_cache
from rigs.cosim.results import DTYPE, step_count, write_csv

COUPLINGS = ("gauss-seidel", "jacobi")
#: ``cosimulate(loop=...)``: which stepping loop (see the module docstring, "Speed")
LOOPS = ("auto", "c", "python", "general")
#: rows per call of the compiled loop: between calls Python handles signals (Ctrl-C)
_C_CHUNK = 128
#: Health outputs of a hardware link (the HIL stub's), recorded when the plant has them.
HEALTH_NAMES = ("link_ok", "sample_age", "seq", "frames_lost", "deadline_overruns", "rtt",
                "frames_rejected", "safe_state", "latency", "latency_trips")
_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


class MasterError(RuntimeError):
    """A problem with the set-up of a co-simulation (before any step ran)."""


@dataclass
class CosimResult:
    """What :func:`cosimulate` returns."""

    data: np.ndarray                 # rigs.cosim.results structured array, time first
    error: str | None = None         # None, the failing FMU's own message, or "interrupted
                                     # at t = ... s" (``should_stop``)
    failed: str | None = None        # "plant", "controller" (or "master": should_stop
                                     # raised) on a failure; None when interrupted
    log: list = field(default_factory=list)   # FMU log lines "[plant] STATUS category: msg"
    meta: dict = field(default_factory=dict)
    csv: Path | None = None
    realtime: dict | None = None     # pacing statistics in real-time mode
    plant_extra: np.ndarray | None = None  # extra plant outputs (HIL health), time first
    interrupted: bool = False        # stopped early by ``should_stop``
    loop: str = "general"            # the loop that ran: "c", "python" (the lean loops) or
                                     # "general" (see ``cosimulate(loop=...)``)
    loop_note: str = ""              # why loop="auto" did not run the compiled loop, if so
    seconds: dict = field(default_factory=dict)  # wall time [s]: setup (load, instantiate,
                                     # parameters, initialization), loop (the steps), finish
                                     # (result table, terminate, free), csv (writing it)


_Identity = namedtuple("_Identity", "name scale offset")  # same fields as rigs.plants.mapping.Link


class _LogDispatch:
    """The one FMI 2.0 logger of the process, routing messages by instance name.

    fmpy formats the FMI logger's varargs in a native proxy (``fmpy.logging``) that keeps
    a single, process-global pointer to the Python logger of the last callbacks struct
    passed to ``addLoggerProxy``. A logger per co-simulation would leave that pointer
    dangling once the co-simulation is freed (any later fmpy FMU that logs would call
    freed memory) and would tag every FMU's messages with the last one's name. So the
    master registers one dispatcher, once, and keeps it for the life of the process:
    each :class:`Slave` gets a unique instance name and a sink; unknown names go to
    fmpy's own printer. This is the only module-level state of the rigs; it holds no
    simulation data (slaves are weakly referenced).
    """

    def __init__(self):
        import weakref

        from fmpy.fmi1 import calloc, free, printLogMessage
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        self.sinks = weakref.WeakValueDictionary()  # instance name -> Slave
        self.fallback = printLogMessage
        self.count = 0
        self.fn = fmi2CallbackLoggerTYPE(self._log)  # kept alive with the dispatcher
        cb = fmi2CallbackFunctions()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks = cb
        self.arm()

    def arm(self):
        """(Re-)point fmpy's process-global proxy at this dispatcher: other code (fmpy's
        ``simulate_fmu``, a test fixture) may have pointed it elsewhere since."""
        self.callbacks.logger = self.fn
        try:
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(byref(self.callbacks))
        except Exception:  # noqa: BLE001 - without the proxy messages are not formatted
            pass

    def _log(self, env, instance, status, category, message):
        name = instance.decode("utf-8", "replace") if isinstance(instance, bytes) else ""
        slave = self.sinks.get(name)
        if slave is None:
            self.fallback(env, instance, status, category, message)
        else:
            slave._record(status, category, message)

    def register(self, slave) -> str:
        self.arm()
        self.count += 1
        name = f"{slave.role}#{self.count}"
        self.sinks[name] = slave
        return name


_DISPATCH: list = []  # the process's one _LogDispatch, created on first use


def _log_dispatch() -> _LogDispatch:
    if not _DISPATCH:
        _DISPATCH.append(_LogDispatch())
    return _DISPATCH[0]


@functools.lru_cache(maxsize=1)
def _fmu2_slave_class():
    """fmpy's ``FMU2Slave`` that binds its fmi2* functions without ``inspect``.

    fmpy's ``_loadFunctions`` derives each function's ctypes ``argtypes`` and ``restype``
    from the signatures of its own Python methods with :mod:`inspect`, again for every
    instance: ~2.5 ms of a master run's setup per FMU (measured; the 6 s native swing's
    whole loop is ~10 ms). The signatures are the class's, the same for every FMU, so
    this subclass lets fmpy derive them once, keeps (name, argnames, argtypes, restype)
    and binds the next instances' functions from that list: the same function objects
    with the same attributes, in ``_functions`` as fmpy keeps them. The name starts with
    "FMU2" because fmpy picks the function prefix from it."""
    from fmpy.fmi2 import FMU2Slave

    class FMU2SlaveBound(FMU2Slave):
        _bindings: list = []  # [(name, argnames, argtypes, restype)], filled by the first

        def _loadFunctions(self) -> None:
            cls = type(self)
            if not cls._bindings:
                super()._loadFunctions()
                cls._bindings = [(n, f.argnames, f.argtypes, f.restype)
                                 for n, f in self._functions.items()]
                return
            dll, functions = self.dll, self._functions
            for name, argnames, argtypes, restype in cls._bindings:
                c_fun = getattr(dll, name)
                c_fun.argnames, c_fun.argtypes, c_fun.restype = argnames, argtypes, restype
                functions[name] = c_fun

    return FMU2SlaveBound


def _identity_link(name):
    return _Identity(name, 1.0, 0.0)


class Slave:
    """One FMU instance (FMI 2.0 or 3.0 co-simulation) with name-based access.

    The FMU is loaded from its folder in ``cache`` (a :class:`~rigs.cosim.fmu_cache.FmuCache`;
    default: the process's), so every instance of one FMU file shares one unzipped copy
    and one loaded binary; :meth:`close` frees the instance and leaves the folder.
    """

    def __init__(self, path, role: str, log: list, logging_on=True, cache=None):
        self.path = Path(path)
        self.role = role
        self.log = log
        self.alive = False
        self.terminate_ok = True  # False after fmi2Error: FMI 2.0 then allows only free/reset
        # unzipped once per process (or per caller-owned cache): the same folder each run,
        # so the binary is loaded once and the shim can reuse its parked instances
        extracted = (cache if cache is not None else default_cache()).get(self.path)
        self.md = extracted.md
        self.dir = extracted.dir
        if self.md.coSimulation is None:
            raise MasterError(f"{role} FMU {self.path.name} has no co-simulation interface")
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.vars = {v.name: v for v in self.md.modelVariables}
        cs = self.md.coSimulation
        kw = dict(guid=self.md.guid, unzipDirectory=self.dir,
                  modelIdentifier=cs.modelIdentifier, instanceName=role)
        if self.fmi3:
            from fmpy.fmi3 import FMU3Slave
            self.fmu = FMU3Slave(**kw)
            instantiate = dict(loggingOn=logging_on, logMessage=self._log3)
        else:
            dispatch = _log_dispatch()
            kw["instanceName"] = dispatch.register(self)
            self.fmu = _fmu2_slave_class()(**kw)
            instantiate = dict(callbacks=dispatch.callbacks, loggingOn=logging_on)
        try:
            self.fmu.instantiate(**instantiate)
        except Exception:
            try:
                self.fmu.freeLibrary()  # nothing left loaded twice on failure
            except Exception:  # noqa: BLE001 - the instantiate error is the one to report
                pass
            raise
        self.alive = True
        variable = getattr(cs, "canHandleVariableCommunicationStepSize", True)
        de = self.md.defaultExperiment
        # a plant that cannot vary its step: FMI 3.0 states it as fixedInternalStepSize,
        # FMI 2.0 only through the DefaultExperiment's stepSize
        step = getattr(cs, "fixedInternalStepSize", None) if self.fmi3 else None
        if step is None and de is not None:
            step = de.stepSize
        self.fixed_step = float(step) if (not variable and step) else None

    def _record(self, status, category, message):
        msg = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        cat = category.decode() if isinstance(category, bytes) else str(category)
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        self.log.append(f"[{self.role}] {label} {cat}: {msg}")

    def _log3(self, env, status, category, message):
        self._record(status, category, message)

    def has(self, name) -> bool:
        return name in self.vars

    def vr(self, name) -> int:
        try:
            return self.vars[name].valueReference
        except KeyError:
            raise MasterError(f"{self.role} FMU {self.path.name} has no variable '{name}'; "
                              f"it has: {sorted(self.vars)[:40]}") from None

    def set(self, name, value):
        v = self.vars.get(name)
        if v is None:
            raise MasterError(f"{self.role} FMU has no variable '{name}'")
        t = v.type
        if t in ("Real", "Float64", "Float32"):
            (self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal)([v.valueReference],
                                                                   [float(value)])
        elif t in ("Integer", "Int32", "Int64", "Enumeration"):
            (self.fmu.setInt32 if self.fmi3 else self.fmu.setInteger)([v.valueReference],
                                                                     [int(value)])
        elif t == "Boolean":
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        elif t == "String":
            self.fmu.setString([v.valueReference], [str(value)])
        else:
            raise MasterError(f"cannot set {self.role}.{name} of type {t}")

    def set_all(self, values) -> None:
        """:meth:`set` of every ``name: value`` of ``values``: on FMI 2.0 the Real ones
        first, in one setReal call in their order (a parameter set of ~50 values: one call
        instead of ~50, ~0.8 ms of a swing's setup), then the others one by one. The FMU
        checks and reports each value as it would one by one (a rejected value names its
        variable; golfrig's shim checks the whole call before it stores any value, so then
        none of the Reals is set, where one-by-one calls would have set those before it:
        the run fails either way); an unknown name fails before anything is set."""
        values = dict(values)
        for name in values:
            if name not in self.vars:
                raise MasterError(f"{self.role} FMU has no variable '{name}'")
        reals = {n: v for n, v in values.items() if self.vars[n].type == "Real"}
        if self.fmi3 or len(reals) < 2:
            reals = {}
        if reals:
            self.fmu.setReal([self.vars[n].valueReference for n in reals],
                             [float(v) for v in reals.values()])
        for name, value in values.items():
            if name not in reals:
                self.set(name, value)

    def getter(self, names):
        """A fast reader of ``names``: returns a callable giving a list of floats."""
        reals, ints, bools = [], [], []
        order = []
        for n in names:
            v = self.vars[n]
            if v.type in ("Real", "Float64", "Float32"):
                order.append((0, len(reals)))
                reals.append(v.valueReference)
            elif v.type in ("Integer", "Int32", "Int64", "Enumeration"):
                order.append((1, len(ints)))
                ints.append(v.valueReference)
            elif v.type == "Boolean":
                order.append((2, len(bools)))
                bools.append(v.valueReference)
            else:
                raise MasterError(f"{self.role}.{n} has unsupported type {v.type}")
        f = self.fmu
        if self.fmi3:
            gr, gi, gb = f.getFloat64, f.getInt32, f.getBoolean
        else:
            gr, gi, gb = (self._raw_get("Real", reals), self._raw_get("Integer", ints),
                          self._raw_get("Boolean", bools))

        if not ints and not bools:  # Reals only (the plant's outputs): floats as read
            return lambda: gr(reals)

        def get():
            vals = (gr(reals) if reals else [], gi(ints) if ints else [],
                    gb(bools) if bools else [])
            return [float(vals[kind][i]) for kind, i in order]
        return get

    # FMI 2.0 fast path: fmpy's getReal/setReal/doStep build new ctypes arrays and go
    # through a Python status wrapper on every call (measured: ~40 % of a co-simulation
    # step). These call the same ctypes functions fmpy bound from the FMU's library, with
    # arrays allocated once, and raise fmpy's own FMICallException on a status above
    # fmi2Warning, exactly as fmpy does.
    def _raw(self, fname):
        fn = getattr(self.fmu, "_functions", {}).get(fname)
        if fn is None or getattr(self.fmu, "fmiCallLogger", None) is not None:
            return None  # no bound function or an FMI call logger wants every call
        return fn

    def _raw_get(self, kind, vrs):
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference

        public = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                  "Boolean": self.fmu.getBoolean}[kind]
        fn = self._raw(f"fmi2Get{kind}")
        if fn is None or not vrs:
            return public
        ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}[kind]
        n = len(vrs)
        vr_arr, val = (fmi2ValueReference * n)(*vrs), (ctype * n)()
        comp, name = self.fmu.component, f"fmi2Get{kind}"

        def get(_vrs):
            status = fn(comp, vr_arr, n, val)
            if status > 1:
                raise FMICallException(function=name, status=status)
            return val[:]
        return get

    def setter(self, names):
        """A fast writer of Real ``names``: returns a callable taking a list of floats."""
        vrs = []
        for n in names:
            v = self.vars.get(n)
            if v is None:
                raise MasterError(f"{self.role} FMU has no variable '{n}'")
            if v.type not in ("Real", "Float64", "Float32"):
                raise MasterError(f"{self.role}.{n} must be Real, is {v.type}")
            vrs.append(v.valueReference)
        s = self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal
        fn = None if self.fmi3 else self._raw("fmi2SetReal")
        if fn is None or not vrs:
            return lambda values: s(vrs, values)
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        n = len(vrs)
        vr_arr, val, comp = (fmi2ValueReference * n)(*vrs), (fmi2Real * n)(), self.fmu.component

        def set_(values):
            val[:] = values
            status = fn(comp, vr_arr, n, val)
            if status > 1:
                raise FMICallException(function="fmi2SetReal", status=status)
        return set_

    def initialize(self, t0, t_end):
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=t0, stopTime=t_end)
            self.fmu.exitInitializationMode()
        else:
            self.fmu.setupExperiment(startTime=t0, stopTime=t_end)
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()

    def do_step(self, t, h):
        if self.fixed_step is None:
            self._step(t, h)
            return
        n = int(round(h / self.fixed_step))
        for j in range(n):
            self._step(t + j * self.fixed_step, self.fixed_step)

    def _step(self, t, h):
        fn = None if self.fmi3 else self._raw("fmi2DoStep")
        if fn is None:
            self.fmu.doStep(t, h)
            return
        status = fn(self.fmu.component, t, h, 1)
        if status > 1:
            raise FMICallException(function="fmi2DoStep", status=status)

    def failed(self, exc) -> None:
        """Record a failed call: after fmi2Fatal (or a non-FMI failure of the call) the
        instance is never called again; after fmi2Error it may only be freed; after
        fmi2Discard it may be terminated and freed (FMI 2.0 state machine). Freeing matters:
        a HIL stub disarms the robot and releases its UDP port when freed."""
        status = getattr(exc, "status", None)
        if status == 3:
            self.terminate_ok = False
        elif status == 4 or (status is None and not isinstance(exc, FloatingPointError)):
            self.alive = False  # fatal, or an unknown failure inside the call

    def close(self, terminate=True):
        """Terminate (when allowed) and free the instance, then unload the binary. Its
        unzipped files belong to the :class:`~rigs.cosim.fmu_cache.FmuCache` and stay for the
        next instance."""
        try:
            if self.alive and terminate and self.terminate_ok:
                self.fmu.terminate()
            if self.alive and self.fmi3:
                self.fmu.freeInstance()
            elif self.alive:
                self.fmu.fmi2FreeInstance(self.fmu.component)
                self._release_pythonfmu_state()
                self.fmu.freeLibrary()
            elif not self.fmi3:  # never called again (fatal): the binary stays loaded
                self._release_pythonfmu_state()
        except Exception:  # noqa: BLE001 - a failing FMU must not hide the first error
            pass
        finally:
            self.alive = False

    def _release_pythonfmu_state(self):
        """Work around a double release in a plain pythonfmu 0.7.0 binary.

        Its global ``std::shared_ptr<PyState>`` is freed by a C++ exit handler when the
        library is unloaded (dlclose, or process exit) and then released again by the
        library's destructor function ``finalizePythonInterpreter``, which writes into the
        freed block: intermittent heap corruption, seen as glibc's "corrupted double-linked
        list" abort (valgrind: "Invalid read ... inside a block of size 128 free'd" in
        ``_dl_fini``). Calling ``finalizePythonInterpreter`` once before the unload
        releases the state (its idle worker thread stops; in a Python host it owns no
        interpreter) and clears the pointer, so both later releases find nothing; a next
        instance simply makes a new one. A shimmed binary does this itself and does not
        export the symbol, so nothing happens for it here."""
        fin = getattr(getattr(self.fmu, "dll", None), "finalizePythonInterpreter", None)
        if fin is not None:
            fin.restype, fin.argtypes = None, []
            fin()

class _FastTables:
    """What the lean loop of :func:`cosimulate` needs, made before its first step: the
    fmi2* functions of the FMUs' libraries, value-reference arrays and raw tables (one row
    per macro step) allocated once; :meth:`fill` turns the raw tables into the result
    table after the loop.

    Used for golfrig's own interface (no mapping), FMI 2.0, either coupling, no HIL, no
    real-time pacing, a plant with every optional output (golfrig's): per step 8 FMI calls
    and nothing else, from Python or from the compiled loop (:meth:`compiled`). Jacobi:
    the plant's setReal reads row k-1 of ``U`` (row 0 at k = 0), and :meth:`fill` takes
    the commands the plant received from there. Each reading call writes straight into
    row k of its raw table (the plant's getReal of 9 into ``Y``, the controller's getReal
    of 7 into ``U``, getInteger into ``PH``, getBoolean into ``CA``); the controller's
    setReal of 4 reads the plant's joint state from row k of ``Y``, the plant's setReal of
    2 the commands from row k of ``U``: no copy, no conversion, no Python float per value.

    Why the functions are the library's own, not fmpy's bound ones: fmpy declares
    ``argtypes`` on every fmi2* function, and ctypes then converts each argument through
    ``from_param`` on every call, ~0.5 µs of a 1.5 µs call (measured). These are the same
    symbols of the same loaded library, looked up without ``argtypes``; every argument is
    a ctypes object of the exact C type (the instance pointer, ``c_size_t`` counts,
    ``c_double`` times, arrays and ``byref`` pointers into them) or a small Python int
    for an ``int``, which ctypes passes as is.
    """

    OPTIONAL = ("tau_st", "v_head", "v_head_x", "tau1_applied", "tau2_applied")

    @staticmethod
    def _symbol(slave, name):
        """``fmi2<name>`` of ``slave``'s loaded library without argtypes (restype int: the
        fmi2Status), or None (no library, or an FMI call logger wants every call)."""
        if slave._raw(f"fmi2{name}") is None:
            return None
        dll = getattr(slave.fmu, "dll", None)
        try:
            fn = dll[f"fmi2{name}"]  # a new function object: fmpy's keeps its argtypes
        except (AttributeError, KeyError, TypeError):
            return None
        fn.restype = ctypes.c_int
        return fn

    @classmethod
    def make(cls, P, C, n_steps, out_names, optional, opt_names, jacobi=False):
        """The tables, or None when the lean loop does not apply to these FMUs."""
        if P.fmi3 or C.fmi3 or P.fixed_step is not None or C.fixed_step is not None:
            return None
        if any(n not in opt_names for n in cls.OPTIONAL):
            return None
        reals = [s.name for s in CONTROLLER_OUTPUTS if s.type == "Real"]
        ints = [s.name for s in CONTROLLER_OUTPUTS if s.type == "Integer"]
        bools = [s.name for s in CONTROLLER_OUTPUTS if s.type == "Boolean"]
        if reals[:2] != ["tau1", "tau2"] or ints != ["phase"] or bools != ["comp_active"]:
            return None
        kinds = {"Real": ("Real", "Float64"), "Integer": ("Integer",), "Boolean": ("Boolean",)}
        for names, kind in ((reals, "Real"), (ints, "Integer"), (bools, "Boolean")):
            if any(C.vars[n].type not in kinds[kind] for n in names):
                return None
        fns = {}
        for role, slave, names in (("p", P, ("GetReal", "SetReal", "DoStep")),
                                   ("c", C, ("GetReal", "SetReal", "DoStep", "GetInteger",
                                             "GetBoolean"))):
            for name in names:
                fn = cls._symbol(slave, name)
                if fn is None:
                    return None
                fns[role + name] = fn
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference

        def vrs(slave, names):
            return (fmi2ValueReference * len(names))(*(slave.vr(n) for n in names))

        t = cls()
        y_names = list(out_names) + [optional[n].name for n in cls.OPTIONAL]
        t.ny, t.nu = len(y_names), len(reals)
        t.y_vr, t.pu_vr = vrs(P, y_names), vrs(P, ["tau1", "tau2"])
        t.cx_vr = vrs(C, [s.name for s in CONTROLLER_INPUTS])
        t.cu_vr, t.ci_vr, t.cb_vr = vrs(C, reals), vrs(C, ints), vrs(C, bools)
        t.n = {k: ctypes.c_size_t(v) for k, v in (("y", t.ny), ("u", t.nu), ("x", 4),
                                                   ("p", 2), ("1", 1))}
        rows = n_steps + 1
        # the raw tables, written in place by the FMUs (ctypes zero-fills them once)
        t.Yc, t.Uc = (fmi2Real * (rows * t.ny))(), (fmi2Real * (rows * t.nu))()
        t.PHc, t.CAc = (fmi2Integer * rows)(), (fmi2Boolean * rows)()
        t.Y = np.frombuffer(t.Yc, dtype=np.float64).reshape(rows, t.ny)
        t.U = np.frombuffer(t.Uc, dtype=np.float64).reshape(rows, t.nu)
        t.PH = np.frombuffer(t.PHc, dtype=np.dtype(fmi2Integer))
        t.CA = np.frombuffer(t.CAc, dtype=np.dtype(fmi2Boolean))
        t.sizes = (ctypes.sizeof(fmi2Real) * t.ny, ctypes.sizeof(fmi2Real) * t.nu,
                   ctypes.sizeof(fmi2Integer), ctypes.sizeof(fmi2Boolean))
        t.u_pos = {n: i for i, n in enumerate(reals)}
        t.n_y = 0  # rows of Y read (and checked finite)
        t.jacobi = bool(jacobi)
        t.n_steps = n_steps
        t.pc, t.cc = ctypes.c_void_p(P.fmu.component), ctypes.c_void_p(C.fmu.component)
        t.pget, t.pset, t.pstep = fns["pGetReal"], fns["pSetReal"], fns["pDoStep"]
        t.cget, t.cset, t.cstep = fns["cGetReal"], fns["cSetReal"], fns["cDoStep"]
        t.cgeti, t.cgetb = fns["cGetInteger"], fns["cGetBoolean"]
        return t

    def compiled(self, t0, h, should_stop, progress):
        """The compiled loop over these tables: ``(run, ctx, address, raised)`` for the
        loop of :func:`cosimulate`, or :class:`~native.master_loop.LoopUnavailable`.

        ``ctx`` is the C loop's context (the same function symbols, value-reference arrays
        and raw tables as the Python lean loop); the hooks wrap ``should_stop`` and
        ``progress`` (each called exactly where the Python loop calls it) and put what
        they raise into ``raised``, for the master to raise again with its role."""
        lib = _loop.load()
        ctx = _loop.LoopContext()

        def address(obj):
            return ctypes.cast(obj, ctypes.c_void_p).value

        ctx.pc, ctx.cc = self.pc, self.cc
        for field_, fn in (("p_get", self.pget), ("p_set", self.pset), ("p_step", self.pstep),
                           ("c_set", self.cset), ("c_get", self.cget),
                           ("c_geti", self.cgeti), ("c_getb", self.cgetb),
                           ("c_step", self.cstep)):
            setattr(ctx, field_, address(fn))
        for field_, arr in (("y_vr", self.y_vr), ("pu_vr", self.pu_vr), ("cx_vr", self.cx_vr),
                            ("cu_vr", self.cu_vr), ("ci_vr", self.ci_vr),
                            ("cb_vr", self.cb_vr), ("Y", self.Yc), ("U", self.Uc),
                            ("PH", self.PHc), ("CA", self.CAc)):
            setattr(ctx, field_, ctypes.addressof(arr))
        ctx.ny, ctx.nu = self.ny, self.nu
        ctx.t0, ctx.h, ctx.n_steps, ctx.jacobi = t0, h, self.n_steps, int(self.jacobi)
        raised: list = []
        n_steps = self.n_steps
        if should_stop is not None:
            def stop_hook(k):
                try:
                    return 1 if should_stop() else 0
                except BaseException as exc:  # noqa: BLE001 - raised again by the master
                    raised.append(exc)
                    return -1
            ctx.stop = _loop.HOOK(stop_hook)
        if progress is not None:
            def progress_hook(k):
                try:
                    progress(k, n_steps)
                    return 0
                except BaseException as exc:  # noqa: BLE001 - raised again by the master
                    raised.append(exc)
                    return -1
            ctx.progress = _loop.HOOK(progress_hook)
        self.hooks = (ctx.stop, ctx.progress)  # alive until the run ends, whatever ctypes does
        return lib.golfrig_loop_run, ctx, ctypes.addressof(ctx), raised

    def fill(self, data, written, t0, h, pm) -> None:
        """Rows ``[0, written)`` of the result table from the raw tables: the same values,
        bit for bit, as the per-row formulas of the general loop."""
        if written <= 0:
            return
        w, Y, U, up = written, self.Y, self.U, self.u_pos
        k = np.arange(w, dtype=np.float64)
        data["time"][:w] = t0 + k * h
        for j, name in enumerate(("theta1", "theta2", "dtheta1", "dtheta2", "tau_st",
                                  "v_head", "v_head_x")):
            data[name][:w] = Y[:w, j]
        # the commands the plant received: u_k (Gauss-Seidel); u_{k-1}, u_0 twice (Jacobi)
        rx = np.concatenate(([0], np.arange(w - 1))) if self.jacobi else slice(0, w)
        data["tau1_cmd"][:w] = U[rx, up["tau1"]]
        data["tau2_cmd"][:w] = U[rx, up["tau2"]]
        for name in ("theta", "dtheta", "E", "E_star", "tau2_over"):
            data[name][:w] = U[:w, up[name]]
        data["phase"][:w] = self.PH[:w]
        data["comp_active"][:w] = self.CA[:w] != 0
        # applied torques: the plant's own, read with y_{k+1}; the clip of the command for
        # the rows after the last y read
        for col, cmd, lim, j in (("tau1", "tau1", pm.tau1_max, 7),
                                 ("tau2", "tau2", pm.tau2_max, 8)):
            a = np.minimum(np.maximum(U[rx, up[cmd]], -lim), lim)
            m = min(self.n_y - 1, w)
            if m > 0:
                a[:m] = Y[1:m + 1, j]
            data[col][:w] = a
        data["E_st"][:w] = _stop_energies(Y[:w, 1], pm)


def _stop_energies(th2, pm) -> np.ndarray:
    """:func:`fmu_src.model.stops.stop_energy` of every angle of ``th2``: in one call of the
    compiled core (:func:`rigs.cosim.core.compiled_core`: the same C as the FMUs' and the
    planner's; 6001 rows 0.1 against ~2 ms of Python calls), else, with
    ``GOLFRIG_CCORE=off`` or no core, the Python function (the same values bit for bit)."""
    from rigs.cosim.core import compiled_core

    core, _ = compiled_core()
    if core is not None:
        th2 = np.ascontiguousarray(th2, dtype=np.float64)
        out = np.empty_like(th2)
        try:
            core.stop_energies(th2, pm, out)
            return out
        except Exception:  # noqa: BLE001 - the Python function raises or reports it
            pass
    return np.array([stop_energy(v, pm) for v in th2.tolist()], dtype=np.float64)


def _last_error(log, role, exc) -> str:
    mine = [ln for ln in log if ln.startswith(f"[{role}]")
            and (" ERROR " in ln or " FATAL " in ln or " DISCARD " in ln)]
    if not mine:
        return f"[{role}] {exc}"
    # the first message is the FMU's own reason; later ones are follow-ups (e.g. the shim)
    return mine[0] + (f" | then: {mine[-1]}" if len(mine) > 1 else "") + f" ({exc})"


def cosimulate(plant, controller, *, t_end=6.0, h=1e-3, t0=0.0, plant_params=None,
               controller_params=None, mapping=None, realtime=False, out_csv=None,
               progress=None, logging_on=True, coupling="gauss-seidel",
               should_stop: Callable[[], bool] | None = None,
               fmu_cache: FmuCache | None = None, loop: str = "auto") -> CosimResult:
    """Co-simulate ``plant`` and ``controller`` FMUs (paths) and return the result.

    Parameters
    ----------
    plant, controller : path-like      FMUs (FMI 2.0 or 3.0 co-simulation)
    t_end, t0, h : float [s]           stop time, start time, macro step
    plant_params : dict, optional      plant variable name -> value (golfrig names; a
                                       vendor's are set through ``mapping.parameters``)
    controller_params : dict, optional controller variable name -> value (e.g. ``v_x``,
                                       ``model.l1``)
    mapping : rigs.plants.mapping.Mapping, optional   vendor plant mapping
    realtime : bool                    pace macro steps against the wall clock
    out_csv : path-like, optional      CSV written at the end, also after a failure
    progress : callable(k, n), optional
    coupling : "gauss-seidel" (default: no delay) or "jacobi" (one step of input delay)
    should_stop : callable() -> bool, optional
                                       asked once per macro step, before the step (e.g. a
                                       flag a SIGINT/SIGTERM handler sets); True stops the
                                       run cleanly: no further FMU call but terminate and
                                       free, the rows so far kept (and written to
                                       ``out_csv``), ``interrupted = True``, ``error =
                                       "interrupted at t = ... s"``, ``failed = None``
    fmu_cache : rigs.cosim.fmu_cache.FmuCache, optional
                                       where the FMUs are unzipped (once each); default:
                                       the process's :func:`rigs.cosim.fmu_cache.default_cache`
    loop : "auto" (default), "c", "python" or "general"
                                       the stepping loop (module docstring, "Speed"):
                                       "auto" the compiled lean loop where it applies and
                                       builds, else the Python lean loop, else the general
                                       one; "c" the compiled loop or ``MasterError``;
                                       "python" the lean loop in Python; "general" the
                                       general loop. Every choice gives the same table bit
                                       for bit; ``CosimResult.loop`` is the one that ran
    """
    if coupling not in COUPLINGS:
        raise MasterError(f"coupling = {coupling!r}; choose one of {COUPLINGS}")
    if loop not in LOOPS:
        raise MasterError(f"loop = {loop!r}; choose one of {LOOPS}")
    jacobi = coupling == "jacobi"
    if not (math.isfinite(h) and h > 0.0):
        raise MasterError(f"h = {h!r} s: the macro step must be finite and > 0")
    if not (math.isfinite(t_end) and t_end > t0):
        raise MasterError(f"t_end = {t_end!r} s must be finite and > t0 = {t0!r} s")
    n_steps = step_count(t0, t_end, h)
    w_start = time.perf_counter()
    w_loop = w_end = None
    fast = None  # the lean loop's raw tables, when it runs (see _FastTables)
    ran, loop_note = "general", ""
    log: list = []
    slaves = {}
    # the result table, allocated once (pages are touched only as rows are written) and
    # written row by row through a 2-D float view: no per-step lists kept
    data = np.zeros(n_steps + 1, dtype=DTYPE)
    buf = data.view(np.float64).reshape(n_steps + 1, len(DTYPE.names))
    written = 0  # rows of ``data`` filled
    error = failed = None
    interrupted = False
    pacer = None
    role = "plant"
    health: list = []
    extra = hbuf = None
    gc_was_enabled = False
    done = 0  # completed macro steps (both FMUs stepped)
    try:
        slaves["plant"] = P = Slave(plant, "plant", log, logging_on, fmu_cache)
        role = "controller"
        slaves["controller"] = C = Slave(controller, "controller", log, logging_on, fmu_cache)
        role = "plant"
        if P.fixed_step is not None:
            ratio = h / P.fixed_step
            if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
                raise MasterError(
                    f"h = {h} s: the plant only steps at multiples of its fixed step "
                    f"{P.fixed_step} s (canHandleVariableCommunicationStepSize=false); "
                    f"choose h = n * {P.fixed_step}")
        hil = P.has("link_ok")
        if hil and (P.fixed_step is None or abs(h - P.fixed_step) > 1e-12):
            raise MasterError(f"h = {h} s: a hardware link steps only at its own period "
                              f"({P.fixed_step} s); the master does not change it")
        health = [n for n in HEALTH_NAMES if P.has(n)] if hil else []
        get_health = P.getter(health) if health else None
        if health:
            extra = np.zeros(n_steps + 1, dtype=[("time", "f8")] + [(n, "f8") for n in health])
            hbuf = extra.view(np.float64).reshape(n_steps + 1, 1 + len(health))
        # parameters (role: who is blamed, and stopped, if a call fails)
        role = "controller"
        C.set_all(controller_params or {})
        role = "plant"
        P.set_all(plant_params or {})
        if mapping is not None:
            for name, value in mapping.parameters.items():
                P.set(name, value)
        def link(side, name):  # the vendor's variable for a contract signal, or our own
            found = getattr(mapping, side).get(name) if mapping is not None else None
            return found or _identity_link(name)

        ins = {name: link("inputs", name) for name in ("tau1", "tau2")}
        outs = {s.name: link("outputs", s.name) for s in CONTROLLER_INPUTS}
        optional = {name: link("outputs", name)
                    for name in ("tau_st", "v_head", "v_head_x", "tau1_applied", "tau2_applied")
                    if P.has(link("outputs", name).name)}
        for lk in list(outs.values()) + list(ins.values()):
            P.vr(lk.name)  # fail early, with the FMU's variable list, on a bad name

        # the controller's model of the plant (R12), for derived diagnostics
        model = {}
        for name in PlantParams._fields:
            v = C.vars.get(MODEL_PREFIX + name)
            if v is not None and v.start is not None:
                model[name] = float(v.start)
        model.update({k[len(MODEL_PREFIX):]: v for k, v in (controller_params or {}).items()
                      if k.startswith(MODEL_PREFIX)})
        pm = make_params(PlantParams, **model)

        P.initialize(t0, t_end)
        role = "controller"
        C.initialize(t0, t_end)
        role = "plant"

        out_names = [outs[s.name].name for s in CONTROLLER_INPUTS]
        out_lin = [(outs[s.name].scale, outs[s.name].offset) for s in CONTROLLER_INPUTS]
        opt_names = list(optional)
        get_y = P.getter(out_names + [optional[n].name for n in opt_names])
        opt_lin = [(optional[n].scale, optional[n].offset) for n in opt_names]
        set_c = C.setter([s.name for s in CONTROLLER_INPUTS])
        ctrl_out = [s.name for s in CONTROLLER_OUTPUTS]
        get_u = C.getter(ctrl_out)
        in_lin = [ins["tau1"], ins["tau2"]]
        set_p = P.setter([lk.name for lk in in_lin])
        i_tau1, i_tau2 = ctrl_out.index("tau1"), ctrl_out.index("tau2")
        i_th, i_dth = ctrl_out.index("theta"), ctrl_out.index("dtheta")
        i_E, i_Es = ctrl_out.index("E"), ctrl_out.index("E_star")
        i_ph, i_comp = ctrl_out.index("phase"), ctrl_out.index("comp_active")
        i_over = ctrl_out.index("tau2_over")
        has_applied = "tau1_applied" in opt_names and "tau2_applied" in opt_names

        if realtime:
            from rigs.cosim.realtime import Pacer
            pacer = Pacer(h)
            # a full garbage collection can stall the loop for tens of ms (a hardware
            # watchdog trips at 50 ms): collect now, none during the real-time loop
            gc.collect()
            gc_was_enabled = gc.isenabled()
            gc.disable()

        from fmu_src.model.kinematics import club_head
        from fmu_src.model.stops import stop_torque

        # the plant's optional outputs, by position in raw[4:] (None: not provided)
        def opt(name):
            return opt_names.index(name) if name in opt_names else None

        j_st, j_vh, j_vhx = opt("tau_st"), opt("v_head"), opt("v_head_x")
        j_a1, j_a2 = opt("tau1_applied"), opt("tau2_applied")
        head_from_plant = j_vh is not None and j_vhx is not None
        identity_y = all(lin == (1.0, 0.0) for lin in out_lin + opt_lin)
        in_s1, in_o1 = in_lin[0].scale, in_lin[0].offset
        in_s2, in_o2 = in_lin[1].scale, in_lin[1].offset
        stop = should_stop
        isfinite = math.isfinite
        fast = _FastTables.make(P, C, n_steps, out_names, optional, opt_names, jacobi) \
            if (loop != "general" and not hil and pacer is None and mapping is None) else None
        if loop == "c" and fast is None:
            raise MasterError("loop = 'c': the compiled loop runs golfrig's own interface "
                              "only (FMI 2.0 plant and controller with golfrig's variables, "
                              "no mapping, no HIL link, no real-time pacing)")
        c_run = None  # the compiled loop (native/golfrig_master_loop.c), when it runs
        if fast is not None and loop in ("auto", "c"):
            try:
                c_run = fast.compiled(t0, h, stop, progress)
            except LoopUnavailable as exc:
                if loop == "c":
                    raise MasterError(f"loop = 'c': the compiled loop is unavailable: "
                                      f"{exc}") from None
                loop_note = f"compiled loop unavailable: {exc}"
        ran = "general" if fast is None else ("python" if c_run is None else "c")
        w_loop = time.perf_counter()
        if fast is not None:
            # the lean loops allocate no container per step that outlives the step, so the
            # cyclic collector would only scan the FMUs' short-lived tuples (~1 % of a loop)
            if not gc_was_enabled and gc.isenabled():
                gc_was_enabled = True
                gc.disable()

        if c_run is not None:  # the compiled loop, chunk by chunk (signals between chunks)
            run, ctx, addr, raised = c_run
            end = n_steps + 1
            while True:
                rc = run(addr, min(ctx.k + _C_CHUNK, end))
                written, done, fast.n_y = ctx.written, ctx.done, ctx.n_y
                if rc == _loop.CHUNK:
                    if ctx.k >= end:
                        break
                    continue
                k = ctx.k
                t = t0 + k * h
                if rc == _loop.STATUS:
                    role, function = _loop.CALLS[ctx.call]
                    raise FMICallException(function=function, status=ctx.status)
                if rc == _loop.NOT_FINITE:
                    role = "plant"
                    j = k * fast.ny
                    raise FloatingPointError(f"plant output not finite at t = {t:.6g} s: "
                                             f"{fast.Yc[j:j + 4]}")
                if rc == _loop.STOP:
                    interrupted = True
                    error = f"interrupted at t = {t:.6g} s"
                    break
                # a hook raised: the Python loop's role at that point
                role = "master" if rc == _loop.STOP_RAISED else "controller"
                raise raised.pop()

        if fast is not None and c_run is None:  # the lean loop: 8 FMI calls, into row k
            Yc, Uc, PHc, CAc = fast.Yc, fast.Uc, fast.PHc, fast.CAc
            sy, su, sph, sca = fast.sizes
            pget, pset, pstep = fast.pget, fast.pset, fast.pstep
            cset, cget, cgeti, cgetb, cstep = fast.cset, fast.cget, fast.cgeti, fast.cgetb, \
                fast.cstep
            pc, cc = fast.pc, fast.cc
            y_vr, pu_vr, cx_vr = fast.y_vr, fast.pu_vr, fast.cx_vr
            cu_vr, ci_vr, cb_vr = fast.cu_vr, fast.ci_vr, fast.cb_vr
            ny = fast.ny
            c_double, c_h = ctypes.c_double, ctypes.c_double(h)
            c_y, c_u, c_x, c_p, c_1 = (fast.n[k] for k in ("y", "u", "x", "p", "1"))
            for k in range(n_steps + 1):
                t = t0 + k * h
                role = "plant"
                yk = byref(Yc, k * sy)  # row k of Y: y_k and the torques of the last step
                st = pget(pc, y_vr, c_y, yk)
                if st > 1:
                    raise FMICallException(function="fmi2GetReal", status=st)
                j = k * ny
                if not isfinite(Yc[j] + Yc[j + 1] + Yc[j + 2] + Yc[j + 3]) \
                        and not all(map(isfinite, Yc[j:j + 4])):
                    raise FloatingPointError(f"plant output not finite at t = {t:.6g} s: "
                                             f"{Yc[j:j + 4]}")
                fast.n_y = k + 1
                role = "controller"
                st = cset(cc, cx_vr, c_x, yk)  # the joint state: the first 4 plant outputs
                if st > 1:
                    raise FMICallException(function="fmi2SetReal", status=st)
                uk = byref(Uc, k * su)
                st = cget(cc, cu_vr, c_u, uk)
                if st > 1:
                    raise FMICallException(function="fmi2GetReal", status=st)
                st = cgeti(cc, ci_vr, c_1, byref(PHc, k * sph))
                if st > 1:
                    raise FMICallException(function="fmi2GetInteger", status=st)
                st = cgetb(cc, cb_vr, c_1, byref(CAc, k * sca))
                if st > 1:
                    raise FMICallException(function="fmi2GetBoolean", status=st)
                written = k + 1
                if k < n_steps:
                    role = "master"
                    if stop is not None and stop():
                        interrupted = True
                        error = f"interrupted at t = {t:.6g} s"
                        break
                    role = "plant"
                    # u_k (Jacobi: u_{k-1}, u_0 twice): tau1, tau2 are the first 2 commands
                    st = pset(pc, pu_vr, c_p, byref(Uc, (k - 1) * su) if jacobi and k else uk)
                    if st > 1:
                        raise FMICallException(function="fmi2SetReal", status=st)
                    tk = c_double(t)
                    st = pstep(pc, tk, c_h, 1)
                    if st > 1:
                        raise FMICallException(function="fmi2DoStep", status=st)
                    role = "controller"
                    st = cstep(cc, tk, c_h, 1)
                    if st > 1:
                        raise FMICallException(function="fmi2DoStep", status=st)
                    done += 1
                if progress is not None:
                    progress(k, n_steps)

        for k in range(n_steps + 1) if fast is None else ():
            t = t0 + k * h
            if pacer is not None and not hil:
                pacer.wait_until(k)
            role = "plant"
            raw = get_y()  # y_k, and the torques the plant applied over the last step
            if identity_y:  # golfrig's own plant: no unit or sign conversion
                y, ex = raw[:4], raw[4:]
            else:
                y = [s * v + o for v, (s, o) in zip(raw[:4], out_lin)]
                ex = [s * v + o for v, (s, o) in zip(raw[4:], opt_lin)]
            th1, th2, w1, w2 = y
            if not (isfinite(th1) and isfinite(th2) and isfinite(w1) and isfinite(w2)):
                raise FloatingPointError(f"plant output not finite at t = {t:.6g} s: {y}")
            if has_applied and k:  # row k-1's applied torques arrive with y_k
                buf[k - 1, 7] = ex[j_a1]
                buf[k - 1, 8] = ex[j_a2]
            role = "controller"
            set_c(y)
            u = get_u()
            tau1c, tau2c = u[i_tau1], u[i_tau2]
            if jacobi:  # the plant gets the command computed one step earlier
                if k == 0:
                    held = (tau1c, tau2c)
                (tau1c, tau2c), held = held, (tau1c, tau2c)
            # applied torques: the plant's own outputs, read with y_{k+1}; until then (and
            # for a plant without them, and at the last row) the clip of the command
            tau1a = min(max(tau1c, -pm.tau1_max), pm.tau1_max)
            tau2a = min(max(tau2c, -pm.tau2_max), pm.tau2_max)
            if head_from_plant:
                vh, vhx = ex[j_vh], ex[j_vhx]
            else:  # derived from the controller's model
                _, _, vx, vy = club_head(th1, th2, w1, w2, pm)
                vh, vhx = math.hypot(vx, vy), vx
            tst = ex[j_st] if j_st is not None else stop_torque(th2, w2, pm)
            buf[k] = (t, th1, th2, w1, w2, tau1c, tau2c, tau1a, tau2a, tst,
                      u[i_th], u[i_dth], u[i_E], u[i_Es], stop_energy(th2, pm),
                      u[i_ph], u[i_comp], u[i_over], vh, vhx)
            if get_health is not None:
                hbuf[k, 0] = t
                hbuf[k, 1:] = get_health()
            written = k + 1
            if k < n_steps:
                role = "master"
                if stop is not None and stop():
                    interrupted = True
                    error = f"interrupted at t = {t:.6g} s"
                    break
                role = "plant"
                set_p([in_s1 * tau1c + in_o1, in_s2 * tau2c + in_o2])
                if pacer is not None and hil and k >= 1:
                    pacer.mark(k)  # command k against the robot tick it is meant for
                P.do_step(t, h)
                if pacer is not None and hil and k == 0:
                    pacer.start()  # the robot's first tick is the time origin
                role = "controller"
                C.do_step(t, h)
                done += 1
            if progress is not None:
                progress(k, n_steps)
    except MasterError:
        for s in slaves.values():
            s.close()
        raise
    except Exception as exc:  # noqa: BLE001 - an FMU failure: keep the results
        failed = role
        error = _last_error(log, role, exc)
        if role in slaves:
            slaves[role].failed(exc)
    finally:
        w_end = time.perf_counter()
        if gc_was_enabled:
            gc.enable()
        for s in slaves.values():
            s.close()
    if fast is not None:
        fast.fill(data, written, t0, h, pm)
    # the rows done, without keeping the unused part of the preallocated table alive
    data = data if written == len(data) else data[:written].copy()
    meta = dict(plant=str(plant), controller=str(controller), h=h, t0=t0, t_end=t_end,
                steps_done=done, error=error or "")
    res = CosimResult(data=data, error=error, failed=failed, log=log, meta=meta,
                      interrupted=interrupted, loop=ran, loop_note=loop_note)
    if pacer is not None:
        res.realtime = pacer.stats()
    if health:
        res.plant_extra = extra if written == len(extra) else extra[:written].copy()
    w_fin = time.perf_counter()
    if out_csv is not None:
        res.csv = write_csv(out_csv, data, meta)
    w_csv = time.perf_counter()
    w_loop = w_loop if w_loop is not None else w_end
    res.seconds = dict(setup=w_loop - w_start, loop=w_end - w_loop, finish=w_fin - w_end,
                       csv=w_csv - w_fin)
    return res
