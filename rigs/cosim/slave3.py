"""The FMI 3.0 adapter of :class:`rigs.cosim.slave.Slave`: fmpy's ``FMU3Slave`` bound once
per process, and raw calls for the stepping loop.

fmpy's public ``FMU3Slave`` methods build new ctypes arrays on every ``getFloat64``/
``setFloat64`` and four ctypes objects and a tuple on every ``doStep``, and its
``_loadFunctions`` derives the ctypes signatures of ~100 fmi3* functions with
:mod:`inspect` for every instance. The master's stepping loop needs only a few calls on
fixed value references, so :class:`Fmi3Calls` makes them through the same ctypes
functions fmpy bound from the FMU's library, with every array allocated once, and raises
fmpy's own ``FMICallException`` on a status above fmi3Warning, exactly as fmpy does.
:func:`fmu3_slave_class` keeps the bindings of the first instance for the next ones
(:func:`bound_slave_class`, which :mod:`rigs.cosim.slave` uses for ``FMU2Slave`` too).
"""

from __future__ import annotations

import functools
from ctypes import byref

from fmpy.fmi1 import FMICallException


def bound_slave_class(base):
    """A subclass of fmpy's ``base`` (``FMU2Slave`` or ``FMU3Slave``) that binds its fmi*
    functions without :mod:`inspect` for every instance after the first.

    fmpy's ``_loadFunctions`` derives each function's ctypes ``argtypes`` and ``restype``
    from the signatures of its own Python methods, again for every instance. The
    signatures are the class's, so the subclass lets fmpy derive them once, keeps
    (name, argnames, argtypes, restype) and binds the next instances' functions from that
    list: the same function objects with the same attributes, in ``_functions`` as fmpy
    keeps them. Its name is ``base``'s + "Bound": fmpy picks the function prefix from the
    class name's start ("FMU2", "FMU3"). Each call makes a new class with its own list."""

    class Bound(base):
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

    Bound.__name__ = Bound.__qualname__ = f"{base.__name__}Bound"
    return Bound


@functools.lru_cache(maxsize=1)
def fmu3_slave_class():
    """fmpy's ``FMU3Slave`` bound once per process (:func:`bound_slave_class`)."""
    from fmpy.fmi3 import FMU3Slave

    return bound_slave_class(FMU3Slave)


class Fmi3Calls:
    """Raw FMI 3.0 calls on one instance of fmpy's ``FMU3Slave`` (see the module
    docstring); every method falls back to fmpy's public one when fmpy has no bound
    function or an FMI call logger wants to see every call."""

    KINDS = ("Float64", "Int32", "Boolean")

    def __init__(self, fmu):
        self.fmu = fmu

    def _raw(self, fname):
        fn = getattr(self.fmu, "_functions", {}).get(fname)
        if fn is None or getattr(self.fmu, "fmiCallLogger", None) is not None:
            return None
        return fn

    def getter(self, kind: str, vrs: list[int]):
        """``get(_vrs) -> list`` of the values of ``vrs`` (type ``kind`` of :attr:`KINDS`)."""
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64, fmi3Int32, fmi3ValueReference

        public = getattr(self.fmu, f"get{kind}")
        name = f"fmi3Get{kind}"
        fn = self._raw(name)
        if fn is None or not vrs:
            return public
        ctype = {"Float64": fmi3Float64, "Int32": fmi3Int32, "Boolean": fmi3Boolean}[kind]
        n = len(vrs)
        vr_arr, val, inst = (fmi3ValueReference * n)(*vrs), (ctype * n)(), self.fmu.component

        def get(_vrs):
            status = fn(inst, vr_arr, n, val, n)
            if status > 1:
                raise FMICallException(function=name, status=status)
            return val[:]
        return get

    def setter(self, vrs: list[int]):
        """``set(values)`` of the Float64 variables ``vrs``."""
        from fmpy.fmi3 import fmi3Float64, fmi3ValueReference

        fn = self._raw("fmi3SetFloat64")
        if fn is None or not vrs:
            return lambda values: self.fmu.setFloat64(vrs, values)
        n = len(vrs)
        vr_arr, val, inst = (fmi3ValueReference * n)(*vrs), (fmi3Float64 * n)(), \
            self.fmu.component

        def set_(values):
            val[:] = values
            status = fn(inst, vr_arr, n, val, n)
            if status > 1:
                raise FMICallException(function="fmi3SetFloat64", status=status)
        return set_

    def stepper(self):
        """``step(t, h)``: ``fmi3DoStep`` with ``noSetFMUStatePriorToCurrentPoint`` true;
        an FMU that asks to terminate (``terminateSimulation``) or returns early raises
        ``FMICallException`` with status fmi3Discard: golfrig's master has no event mode and
        steps on fixed communication points."""
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64

        fn = self._raw("fmi3DoStep")
        flags = [fmi3Boolean(), fmi3Boolean(), fmi3Boolean()]
        last = fmi3Float64()
        refs = [byref(f) for f in flags] + [byref(last)]
        inst = self.fmu.component

        def step(t, h):
            if fn is None:
                _, terminate, early, _ = self.fmu.doStep(t, h)
            else:
                status = fn(inst, t, h, True, *refs)
                if status > 1:
                    raise FMICallException(function="fmi3DoStep", status=status)
                terminate, early = flags[1].value, flags[2].value
            if terminate or early:
                raise FMICallException(function="fmi3DoStep", status=2)
        return step
