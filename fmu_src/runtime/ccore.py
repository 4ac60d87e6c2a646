"""The compiled core: the plant step and the control law as C, loaded with ctypes.

The C is generated from this package by ``native/codegen.py`` (the one copy of the
equations stays the Python here) and built by ``build_fmus.py`` into each pythonfmu FMU's
``resources/golfrig_ccore/<platform>/`` (``native/golfrig_ccore.c`` is its flat C API).
:func:`load` returns a :class:`CCore` or ``None`` when no library fits (other platform,
not built, an ABI or table mismatch): callers then keep the pure-Python path, which is
also the oracle of the tests (``tests/native/test_codegen.py``: agreement to 1e-12, bit for bit in
practice). :func:`open_core` also says what it chose and why (the FMUs log it).

``$GOLFRIG_CCORE``: unset, the library of the FMU instance (``resources/golfrig_ccore/``);
``off``, no compiled core (the Python maths: the oracle, e.g. ``GOLFRIG_CCORE=off golfrig
swing``); any other value, the path of a library to load instead. Users: the plant and
controller FMUs (:mod:`fmu_src.runtime.fmi_glue`, ``USES_CCORE``) and the sampled reference
(:func:`rigs.plan.reference.simulate_sampled`).

Every method returns what the Python function returns, with the same types, and raises
what it raises (the same exception class and message: ``SingularPostureError``,
``ModelError``, ``ZeroDivisionError``, ...), except ``plant_outputs``, whose ``v_head``
may differ by an ulp (C's ``hypot``; the plant FMU takes the norm with Python's). A
:class:`CCore` holds its own buffers and
a one-entry memo of the last parameter tuples packed (namedtuples are immutable, so
identity is enough): make one per FMU instance; nothing here is shared between instances.

Standard library only (``ctypes``): the FMUs bundle this module.
"""

from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path

from fmu_src.model.control import ControlOutput, ModelError
from fmu_src.model.kinematics import SingularPostureError
from fmu_src.model.params import CONTROLLER_TABLE, PLANT_SETUP_TABLE, PLANT_TABLE

#: ABI version of native/golfrig_ccore.c this loader speaks.
ABI = 3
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


#: Environment variable: unset, the library of the FMU (or of this ``fmu_src``); ``off``,
#: the pure-Python maths (the oracle of the tests); anything else, a library file path.
ENV = "GOLFRIG_CCORE"
OFF = "off"


def forced_off(environ=None) -> bool:
    """Whether ``$GOLFRIG_CCORE`` asks for the pure-Python maths (``off``, any case)."""
    return (os.environ if environ is None else environ).get(ENV, "").strip().lower() == OFF


def _resources_dir(resources) -> Path | None:
    """An FMU instance's resources folder as pythonfmu passes it (a path or a file URI)."""
    if not resources:
        return None
    res = os.fspath(resources)
    if res.startswith("file://"):
        res = res[len("file://"):]
    return Path(res)


def default_path(resources=None) -> Path | None:
    """Where the library is: ``$GOLFRIG_CCORE`` if set to a path (None if ``off``), else
    ``resources/golfrig_ccore/<platform>/`` of the FMU instance's ``resources`` folder,
    else beside the bundled ``resources/fmu_src`` this module was imported from. (Every
    FMU in one interpreter imports one ``fmu_src``, from whichever FMU came first, whose
    folder an importer may already have deleted: an instance looks in its own
    resources.)"""
    env = os.environ.get(ENV, "").strip()
    if env.lower() == OFF:
        return None
    if env:
        return Path(env)
    plat = platform_dir()
    if plat is None:
        return None
    res = _resources_dir(resources)
    base = res if res is not None else Path(__file__).resolve().parents[2]
    return base / "golfrig_ccore" / plat / library_name()


def load(path=None) -> CCore | None:
    """A :class:`CCore` on the library at ``path`` (default :func:`default_path`), or
    ``None`` if there is none that fits this process and this ``fmu_src``."""
    return open_core(path)[0]


def open_core(path=None, resources=None) -> tuple[CCore | None, str]:
    """``(CCore or None, what was chosen and why)``: the library at ``path`` (default
    :func:`default_path` of ``resources``); ``None`` when ``$GOLFRIG_CCORE`` is ``off``
    (only for the default path) or no library fits. Never raises."""
    if path is None:
        if forced_off():
            return None, f"the Python maths ({ENV}={OFF})"
        path = default_path(resources)
        if path is None:
            return None, f"the Python maths (no compiled core for platform {sys.platform})"
    path = Path(path)
    try:
        if not path.is_file():
            return None, f"the Python maths (no compiled core at {path})"
        return CCore(ctypes.CDLL(str(path))), f"the compiled core {path}"
    except Exception as exc:  # noqa: BLE001 - an FMU must not fail for a core it can skip
        return None, (f"the Python maths (the compiled core {path} does not load: "
                      f"{type(exc).__name__}: {exc})")


_D = ctypes.c_double


class PlantDirect(ctypes.Structure):
    """The argument of ``golfrig_ccore_plant_step_direct`` (``gc_plant_direct`` in
    ``native/golfrig_ccore.c``): the plant FMU's step, its outputs and its physical-bound
    check in one C call on the shim's I/O block (``plant_fmu/golfrig_plant.py``).
    ``s[cur]``: the committed state (x[4], lag[2], applied tau1, tau2, saturated 0/1); the
    call writes the new state to ``s[1 - cur]`` and the outputs to ``out`` (``out[5]``: the
    head's v_y, the caller takes Python's hypot) and the caller commits by flipping ``cur``.
    ``tau``, ``p``, ``out``: addresses of the inputs, the packed PlantParams, the outputs."""

    _fields_ = [("s", (_D * 9) * 2), ("cur", ctypes.c_int32), ("reserved", ctypes.c_int32),
                ("tau", ctypes.c_void_p), ("p", ctypes.c_void_p), ("h", _D), ("n", _D),
                ("out", ctypes.c_void_p)]


class CCore:
    """The compiled functions of one loaded library (see the module docstring).

    The C functions are called without ctypes ``argtypes``: every argument is a ctypes
    object of this instance (arrays, ``c_double`` scalars whose ``value`` is set per call,
    the message buffers and their size), which ctypes passes as it is; with ``argtypes``
    each call converted its eleven arguments again and cost twice as much.
    """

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
        self._pylib = None  # the same handle as a PyDLL (function): made at first use
        self._substeps = lib.golfrig_ccore_substeps
        self._step = lib.golfrig_ccore_plant_step
        self._outputs = lib.golfrig_ccore_plant_outputs
        self._poly = lib.golfrig_ccore_polynomial
        self._law = lib.golfrig_ccore_control_law
        for f in (self._substeps, self._step, self._outputs, self._poly, self._law):
            f.restype = ctypes.c_int
        self._sampled = lib.golfrig_ccore_sampled
        self._sampled.restype = ctypes.c_int
        P = ctypes.POINTER(_D)
        self._sampled.argtypes = (P, P, P, P, P, _D, _D, _D, ctypes.c_long, ctypes.c_long,
                                  ctypes.c_long, P, P, P, P, ctypes.POINTER(ctypes.c_long),
                                  ctypes.POINTER(ctypes.c_char), ctypes.POINTER(ctypes.c_char),
                                  ctypes.c_size_t)
        self._n_rows = ctypes.c_long()
        self._type = ctypes.create_string_buffer(_MSG)
        self._msg = ctypes.create_string_buffer(_MSG)
        self._cap = ctypes.c_size_t(_MSG)
        self._x, self._lag, self._th = (_D * 4)(), (_D * 2)(), (_D * 4)()
        self._prev = (_D * 3)()
        self._out = (_D * 16)()
        self._a, self._b, self._h, self._nd = _D(), _D(), _D(), _D()
        self._n = _D()
        self._packed = {}  # slot -> (the last tuple packed, its array)

    # ------------------------------------------------------------------ helpers

    def function(self, name: str):
        """The library's C function ``name`` (``restype`` int, no ``argtypes``), or
        ``None`` if this library has none: for callers that call the core on buffers of
        their own (the FMUs' direct plant step, the controller's law handed to the shim).

        Called with the GIL held (the library's handle as a :class:`ctypes.PyDLL`): these
        functions only compute, for a microsecond at most, and a :class:`ctypes.CDLL`
        function releases and takes the GIL around every call (~70 ns of the plant's
        ~400 ns direct-step call, measured; issue 26 item 3)."""
        if self._pylib is None:
            self._pylib = ctypes.PyDLL(self._lib._name, handle=self._lib._handle)
        fn = getattr(self._pylib, name, None)
        if fn is not None:
            fn.restype = ctypes.c_int
        return fn

    def _pack(self, params, slot):
        """``params`` (a namedtuple, or the polynomial's tuple) as a C array; the last one
        of each slot is kept (tuples are immutable, so identity is enough)."""
        last = self._packed.get(slot)
        if last is not None and last[0] is params:
            return last[1]
        arr = (_D * len(params))(*params)
        self._packed[slot] = (params, arr)
        return arr

    def _exception(self) -> Exception:
        name = self._type.value.decode("utf-8", "replace")
        msg = self._msg.value.decode("utf-8", "replace")
        return _EXC.get(name, RuntimeError)(msg if name in _EXC else f"{name}: {msg}")

    def _raise(self):
        raise self._exception()

    # ------------------------------------------------------------------ the functions
    def substeps(self, h: float, h_int_max: float) -> int:
        """:func:`fmu_src.model.integrate.substeps`."""
        self._a.value, self._b.value = h, h_int_max
        if self._substeps(self._a, self._b, ctypes.byref(self._n), self._type, self._msg,
                          self._cap):
            self._raise()
        return int(self._n.value)

    def plant_step(self, x, lag, tau1_cmd, tau2_cmd, p, h, n):
        """:func:`fmu_src.model.integrate.plant_step`: ``(x, lag, (tau1, tau2, saturated))``."""
        xa, la = self._x, self._lag
        xa[0], xa[1], xa[2], xa[3] = x
        la[0], la[1] = lag
        self._a.value, self._b.value = tau1_cmd, tau2_cmd
        self._h.value, self._nd.value = h, n
        if self._step(xa, la, self._a, self._b, self._pack(p, "plant"), self._h, self._nd,
                      self._out, self._type, self._msg, self._cap):
            self._raise()
        o = self._out[:9]
        return (o[0], o[1], o[2], o[3]), (o[4], o[5]), (o[6], o[7], o[8] != 0.0)

    def plant_outputs(self, x, p):
        """:func:`fmu_src.model.integrate.plant_outputs` (``v_head`` to an ulp: C's hypot)."""
        xa = self._x
        xa[0], xa[1], xa[2], xa[3] = x
        if self._outputs(xa, self._pack(p, "plant"), self._out, self._type, self._msg,
                         self._cap):
            self._raise()
        return tuple(self._out[:7])

    def stop_energies(self, th2, p, out) -> None:
        """:func:`fmu_src.model.stops.stop_energy` of every value of ``th2`` into ``out`` (both
        C-contiguous float64 buffers of one length, e.g. numpy arrays), in one call."""
        n = len(th2)
        if len(out) != n:
            raise ValueError(f"{len(out)} outputs for {n} angles")
        fn = self._lib.golfrig_ccore_stop_energy_n
        fn.restype = ctypes.c_int
        if fn((_D * n).from_buffer(th2), ctypes.c_long(n), self._pack(p, "plant"),
              (_D * n).from_buffer(out), self._type, self._msg, self._cap):
            self._raise()

    def polynomial(self, pc, pm):
        """:func:`fmu_src.model.control.polynomial`."""
        if self._poly(self._pack(pc, "ctrl"), self._pack(pm, "model"), self._out, self._type,
                      self._msg, self._cap):
            self._raise()
        return tuple(self._out[:7])

    def control_values(self, th1, th2, dth1, dth2, pc, pm, poly, prev=None) -> tuple:
        """:meth:`control_law` as a plain tuple (the same values in
        :class:`~fmu_src.model.control.ControlOutput` order, ``phase`` an int), without building
        the namedtuple: for the hot paths that unpack it by position."""
        th = self._th
        th[0], th[1], th[2], th[3] = th1, th2, dth1, dth2
        if prev is None:
            pv = None
        else:
            pv = self._prev
            pv[0], pv[1], pv[2] = prev
        if self._law(th, self._pack(pc, "ctrl"), self._pack(pm, "model"),
                     self._pack(poly, "poly"), pv, self._out, self._type, self._msg,
                     self._cap):
            self._raise()
        v = self._out[:11]
        v[6] = int(v[6])
        return tuple(v)

    def control_law(self, th1, th2, dth1, dth2, pc, pm, poly, prev=None) -> ControlOutput:
        """:func:`fmu_src.model.control.control_law` (``poly`` as from :meth:`polynomial`)."""
        return ControlOutput._make(
            self.control_values(th1, th2, dth1, dth2, pc, pm, poly, prev))

    # ------------------------------------------------------------------ the sampled run
    #: the columns of a row of :meth:`sampled`, in native/golfrig_ccore.c's order (the
    #: sampled reference checks them against ``rigs.cosim.results.NAMES``), and the one that
    #: holds the head's v_y instead of |v| (the caller takes the norm with math.hypot)
    ROW_NAMES = ("time", "theta1", "theta2", "dtheta1", "dtheta2", "tau1_cmd", "tau2_cmd",
                 "tau1", "tau2", "tau_st", "theta", "dtheta", "E", "E_star", "E_st", "phase",
                 "comp_active", "tau2_over", "v_head", "v_head_x")
    ROW = len(ROW_NAMES)
    VY_COLUMN = ROW_NAMES.index("v_head")

    def sampled(self, pc, pm, pp, p_step, poly, t0, h, nsub, k0, k1, n_steps, state, rows):
        """Rows ``k0 .. k1 - 1`` of the sampled reference in one C call (the loop of
        :func:`rigs.plan.reference.simulate_sampled`, sequencing the generated law, saturation,
        head kinematics, stop torque and energy, and plant step; see
        ``native/golfrig_ccore.c``). ``pp`` is the true plant of the rows, ``p_step`` the
        plant the state is stepped on, ``poly`` as from :meth:`polynomial`.

        ``state``: three ctypes arrays, the state ``x``, the previous command ``(has one,
        tau1, tau2, dt)`` and the stop test ``(column or -1, level, after, asked before,
        last value)`` (see :meth:`sampled_state`), updated in place;
        ``rows``: a writable buffer (e.g. a float64 numpy array) of at least
        ``(k1 - k0) * ROW`` doubles, filled row after row in ``rigs.cosim.results.NAMES`` order,
        except that column :data:`VY_COLUMN` holds v_y.

        Returns ``(status, rows written, exception or None)``: status 0 done (to ``k1`` or
        the row ``n_steps``), 1 the law (or the row) of the next row raised, 2 the plant
        step after the last row raised, 3 the state after it is not finite (in ``state``),
        4 the last row met the stop test (column crossing level upward since the previous
        row asked, at a time > after; asked of every row but row ``n_steps``).
        Nothing is raised here: the caller decides (a stop hook may end the run first)."""
        buf = (_D * ((k1 - k0) * self.ROW)).from_buffer(rows)
        status = self._sampled(self._pack(pc, "ctrl"), self._pack(pm, "model"),
                               self._pack(pp, "plant"), self._pack(p_step, "step"),
                               self._pack(poly, "poly"), t0, h, nsub, k0, k1, n_steps, state[0],
                               state[1], state[2], buf,
                               ctypes.byref(self._n_rows), self._type, self._msg, _MSG)
        return status, self._n_rows.value, (self._exception() if status in (1, 2) else None)

    def sampled_state(self, x, stop_column=None, level=0.0, after=0.0, last=None):
        """The ``state`` of :meth:`sampled` for start state ``x``, no previous command, and
        the stop test on column ``stop_column`` (an index of :data:`ROW_NAMES`, not
        ``v_head``; None: no test) with ``last`` the value of the row asked before (None:
        none)."""
        if stop_column is not None and not 0 <= stop_column < self.ROW \
                or stop_column == self.VY_COLUMN:
            raise ValueError(f"stop column {stop_column}: 0 .. {self.ROW - 1} but "
                             f"{self.VY_COLUMN} (v_head)")
        col = -1.0 if stop_column is None else float(stop_column)
        return ((_D * 4)(x[0], x[1], x[2], x[3]), (_D * 4)(0.0, 0.0, 0.0, 0.0),
                (_D * 5)(col, level, after, float(last is not None),
                         0.0 if last is None else last))
