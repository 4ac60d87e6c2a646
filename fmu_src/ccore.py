"""The compiled core: the plant step and the control law as C, loaded with ctypes.

The C is generated from this package by ``native/codegen.py`` (the one copy of the
equations stays the Python here) and built by ``build_fmus.py`` into each pythonfmu FMU's
``resources/golfrig_ccore/<platform>/`` (``native/golfrig_ccore.c`` is its flat C API).
:func:`load` returns a :class:`CCore` or ``None`` when no library fits (other platform,
not built, an ABI or table mismatch): callers then keep the pure-Python path, which is
also the oracle of the tests (``tests/test_codegen.py``: agreement to 1e-12, bit for bit in
practice).

Every method returns what the Python function returns, with the same types, and raises
what it raises (the same exception class and message: ``SingularPostureError``,
``ModelError``, ``ZeroDivisionError``, ...). A :class:`CCore` holds its own buffers and
a one-entry memo of the last parameter tuples packed (namedtuples are immutable, so
identity is enough): make one per FMU instance; nothing here is shared between instances.

Standard library only (``ctypes``): the FMUs bundle this module.
"""

from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path

from .control import ControlOutput, ModelError
from .kinematics import SingularPostureError
from .params import CONTROLLER_TABLE, PLANT_SETUP_TABLE, PLANT_TABLE

#: ABI version of native/golfrig_ccore.c this loader speaks.
ABI = 1
_MSG = 2048
_EXC = {"SingularPostureError": SingularPostureError, "ModelError": ModelError,
        "ZeroDivisionError": ZeroDivisionError, "ValueError": ValueError,
        "OverflowError": OverflowError}


def platform_dir() -> str | None:
    """The FMI 2.0 platform folder name of this process (linux64, win64, darwin64)."""
    if sys.maxsize <= 2 ** 32:
        return None
    if sys.platform.startswith("linux"):
        return "linux64"
    if sys.platform == "win32":
        return "win64"
    if sys.platform == "darwin":
        return "darwin64"
    return None


def library_name() -> str:
    return {"win32": "golfrig_ccore.dll", "darwin": "golfrig_ccore.dylib"}.get(
        sys.platform, "golfrig_ccore.so")


def default_path() -> Path | None:
    """Where a built FMU keeps the library: ``resources/golfrig_ccore/<platform>/`` beside
    the bundled ``resources/fmu_src``; ``$GOLFRIG_CCORE`` overrides (a file path)."""
    env = os.environ.get("GOLFRIG_CCORE")
    if env:
        return Path(env)
    plat = platform_dir()
    if plat is None:
        return None
    return Path(__file__).resolve().parent.parent / "golfrig_ccore" / plat / library_name()


def load(path=None) -> CCore | None:
    """A :class:`CCore` on the library at ``path`` (default :func:`default_path`), or
    ``None`` if there is none that fits this process and this ``fmu_src``."""
    path = Path(path) if path is not None else default_path()
    if path is None or not path.is_file():
        return None
    try:
        return CCore(ctypes.CDLL(str(path)))
    except (OSError, AttributeError, ValueError):
        return None


_D = ctypes.c_double
_P = ctypes.POINTER(ctypes.c_double)


class CCore:
    """The compiled functions of one loaded library (see the module docstring)."""

    def __init__(self, lib: ctypes.CDLL):
        n = [ctypes.c_int() for _ in range(4)]
        lib.golfrig_ccore_abi.restype = ctypes.c_int
        abi = lib.golfrig_ccore_abi(*(ctypes.byref(i) for i in n))
        want = (len(PLANT_TABLE), len(PLANT_SETUP_TABLE), len(CONTROLLER_TABLE),
                len(ControlOutput._fields))
        if abi != ABI or tuple(i.value for i in n) != want:
            raise ValueError(f"golfrig_ccore ABI {abi} with tables {[i.value for i in n]}; "
                             f"this fmu_src needs ABI {ABI} with {list(want)}")
        self._lib = lib
        s = ctypes.c_char_p
        tail = [s, s, ctypes.c_size_t]
        self._substeps = lib.golfrig_ccore_substeps
        self._substeps.argtypes = [_D, _D, _P, *tail]
        self._step = lib.golfrig_ccore_plant_step
        self._step.argtypes = [_P, _P, _D, _D, _P, _D, _D, _P, *tail]
        self._outputs = lib.golfrig_ccore_plant_outputs
        self._outputs.argtypes = [_P, _P, _P, *tail]
        self._poly = lib.golfrig_ccore_polynomial
        self._poly.argtypes = [_P, _P, _P, *tail]
        self._law = lib.golfrig_ccore_control_law
        self._law.argtypes = [_P, _P, _P, _P, _P, _P, *tail]
        for f in (self._substeps, self._step, self._outputs, self._poly, self._law):
            f.restype = ctypes.c_int
        self._type = ctypes.create_string_buffer(_MSG)
        self._msg = ctypes.create_string_buffer(_MSG)
        self._x, self._lag, self._th = (_D * 4)(), (_D * 2)(), (_D * 4)()
        self._prev, self._poly_in = (_D * 3)(), (_D * 7)()
        self._out = (_D * 16)()
        self._n = _D()
        self._packed = {}  # table length -> (the last tuple packed, its array)

    # ------------------------------------------------------------------ helpers
    def _pack(self, params, slot):
        last = self._packed.get(slot)
        if last is not None and last[0] is params:
            return last[1]
        arr = (_D * len(params))(*params)
        self._packed[slot] = (params, arr)
        return arr

    def _raise(self):
        name = self._type.value.decode("utf-8", "replace")
        msg = self._msg.value.decode("utf-8", "replace")
        raise _EXC.get(name, RuntimeError)(msg if name in _EXC else f"{name}: {msg}")

    # ------------------------------------------------------------------ the functions
    def substeps(self, h: float, h_int_max: float) -> int:
        """:func:`fmu_src.integrate.substeps`."""
        if self._substeps(h, h_int_max, ctypes.byref(self._n), self._type, self._msg, _MSG):
            self._raise()
        return int(self._n.value)

    def plant_step(self, x, lag, tau1_cmd, tau2_cmd, p, h, n):
        """:func:`fmu_src.integrate.plant_step`: ``(x, lag, (tau1, tau2, saturated))``."""
        self._x[:] = x
        self._lag[:] = lag
        o = self._out
        if self._step(self._x, self._lag, tau1_cmd, tau2_cmd, self._pack(p, "plant"), h,
                      float(n), o, self._type, self._msg, _MSG):
            self._raise()
        return (o[0], o[1], o[2], o[3]), (o[4], o[5]), (o[6], o[7], o[8] != 0.0)

    def plant_outputs(self, x, p):
        """:func:`fmu_src.integrate.plant_outputs`."""
        self._x[:] = x
        o = self._out
        if self._outputs(self._x, self._pack(p, "plant"), o, self._type, self._msg, _MSG):
            self._raise()
        return tuple(o[:7])

    def polynomial(self, pc, pm):
        """:func:`fmu_src.control.polynomial`."""
        o = self._out
        if self._poly(self._pack(pc, "ctrl"), self._pack(pm, "model"), o, self._type,
                      self._msg, _MSG):
            self._raise()
        return tuple(o[:7])

    def control_law(self, th1, th2, dth1, dth2, pc, pm, poly, prev=None) -> ControlOutput:
        """:func:`fmu_src.control.control_law` (``poly`` as from :meth:`polynomial`)."""
        self._th[:] = (th1, th2, dth1, dth2)
        self._poly_in[:] = poly
        if prev is not None:
            self._prev[:] = prev
        o = self._out
        if self._law(self._th, self._pack(pc, "ctrl"), self._pack(pm, "model"),
                     self._poly_in, self._prev if prev is not None else None, o,
                     self._type, self._msg, _MSG):
            self._raise()
        v = o[:11]
        return ControlOutput(v[0], v[1], v[2], v[3], v[4], v[5], int(v[6]), v[7], v[8], v[9],
                             v[10])
