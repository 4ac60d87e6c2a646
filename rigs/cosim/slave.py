"""One FMU instance as the master sees it: :class:`Slave`, and the process's FMI 2.0 logger.

:class:`Slave` loads an FMI 2.0 or 3.0 co-simulation FMU from its unzipped folder (one per
FMU file and process, :mod:`rigs.cosim.fmu_cache`), gives name-based access to its
variables (:meth:`Slave.set`, :meth:`Slave.set_all`, fast readers and writers made once by
:meth:`Slave.getter` and :meth:`Slave.setter`), initializes and steps it (several fixed
steps per macro step for a plant that cannot vary its step), records its log messages as
``"[role] STATUS category: msg"`` lines, remembers a failed call (FMI 2.0's state machine:
what may still be called) and frees it.

FMI 3.0 instances go through :mod:`rigs.cosim.slave3` (fmpy's ``FMU3Slave`` bound once,
raw calls for the stepping loop). FMI 2.0 log messages of every instance go through one
dispatcher (:class:`_LogDispatch`),
registered once per process, that routes them by instance name; fmpy's ``FMU2Slave`` is
subclassed once (:func:`_fmu2_slave_class`) so its fmi2* functions are bound without
``inspect`` for every instance after the first.
"""

from __future__ import annotations

import functools
from ctypes import byref
from pathlib import Path

from fmpy.fmi1 import FMICallException

from rigs.cosim.fmu_cache import default_cache
from rigs.cosim.slave3 import Fmi3Calls, bound_slave_class, fmu3_slave_class

_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


class MasterError(RuntimeError):
    """A problem with the set-up of a co-simulation (before any step ran)."""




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
    with the same attributes, in ``_functions`` as fmpy keeps them
    (:func:`rigs.cosim.slave3.bound_slave_class`)."""
    from fmpy.fmi2 import FMU2Slave

    return bound_slave_class(FMU2Slave)


class VariableLookup:
    """Look-up of an FMU's variables by name, for :class:`Slave` and the slaves that stand
    in for it (:class:`rigs.plants.isolate.IsolatedSlave`): needs ``vars`` (name ->
    model variable), ``role`` and ``path``."""

    def has(self, name) -> bool:
        return name in self.vars

    def vr(self, name) -> int:
        try:
            return self.vars[name].valueReference
        except KeyError:
            raise MasterError(f"{self.role} FMU {self.path.name} has no variable '{name}'; "
                              f"it has: {sorted(self.vars)[:40]}") from None


class Slave(VariableLookup):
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
            self.fmu = fmu3_slave_class()(**kw)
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
        self.calls3 = Fmi3Calls(self.fmu) if self.fmi3 else None
        self._step3 = self.calls3.stepper() if self.fmi3 else None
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
        if self.fmi3:
            gr, gi, gb = (self.calls3.getter("Float64", reals),
                          self.calls3.getter("Int32", ints),
                          self.calls3.getter("Boolean", bools))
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
        if self.fmi3:
            return self.calls3.setter(vrs)
        s = self.fmu.setReal
        fn = self._raw("fmi2SetReal")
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
        if self.fmi3:
            self._step3(t, h)
            return
        fn = self._raw("fmi2DoStep")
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
