"""FMI glue shared by golfrig's two FMU classes (bundled into both FMUs with ``fmu_src``).

The FMU classes (``plant_fmu/golfrig_plant.py``, ``controller_fmu/golfrig_controller.py``)
only declare their variables and delegate to :mod:`fmu_src`; everything FMI-specific that
both need lives here, in :class:`GlueSlave`:

* registration of parameters from a :mod:`fmu_src.model.params` table and of inputs/outputs from a
  :mod:`fmu_src.model.signals` list, with the unit in every description (``"arm length [m]"``);
* the immutable parameter namedtuples, rebuilt (and validated again) only after a parameter
  changed, plus a per-instance memo for values derived from the parameters;
* lazily computed outputs (recomputed when an output is read after an input, a parameter or
  the state changed);
* defensive checks, FMU-state save/restore, and the error policy below.

Every piece of state is an attribute of the instance: two FMUs (or two instances) in one
interpreter share nothing mutable.

Error policy, and what plain pythonfmu 0.7.0 makes of it
---------------------------------------------------------
pythonfmu's C wrapper (``PySlaveInstance``) turns *any* Python exception into ``fmi2Fatal``
and, while doing so, drops its references to the Python instance, its class and its log
queue (``cleanPyObject``) without forgetting the pointers: the instance lives on only through
its own reference cycles, and later calls touch memory Python may free. A queued log message
also makes the wrapper lose the exception text ("unknown error"). So nothing here lets an
exception escape to the wrapper. Instead:

================================  =============================================  ============
case                              what the Python side does                      status [1]
================================  =============================================  ============
parameter outside its table       value rejected, old value kept, Error message  setReal: OK
bounds (or fixed parameter set    naming variable, value and allowed range;      next doStep:
after initialization)             the next doStep is refused once (unless a      Discard
                                  valid value of that variable is set first)
NaN/inf input                     same as above (allowed range (-inf, inf))      same
write to an output, unknown or    same, with the valid references listed         same
mistyped value reference
step size h <= 0, NaN or inf      state unchanged, Error message                 doStep:
(or non-finite current time,                                                     Discard
doStep before initialization)
exception inside the model        caught, state unchanged, Error message with    doStep:
during doStep (also a non-finite  the exception type and text                    Discard
state after the step)
exception or non-finite value     outputs read as NaN, Error message; the next   getReal: OK,
while computing the outputs                                                      doStep:
(controller law, e.g. model R11)                                                       Discard
start state refused by            Error message, not initialized: every doStep   exitInit...:
``_initialize`` or initial        is refused until a new instance/reset          OK; doStep:
outputs not computable                                                           Discard
bytes that are not a serialized   deserialize returns an invalid-state marker    deSerialize:
state (header, length, CRC-32,    (nothing can be logged there); setFMUstate of  OK;
JSON, fields: see                 it logs the reason and keeps the instance      setFMUstate:
:func:`state_from_bytes`)         unchanged and usable                           OK
================================  =============================================  ============

[1] status through plain pythonfmu, measured with fmpy ``FMU2Slave`` and ``loggingOn=True``
(``tests/test_build.py``, ``tests/test_fmu_faults.py``). Plain pythonfmu has no way for the
Python side to return fmi2Error: only an exception does that, and it becomes fmi2Fatal with
the instance dropped. The shim (``native/``) turns every logged error into fmi2Error and
checks a serialized state's header, length and CRC-32 itself. Error messages are logged
with status ``fmi2Error`` and category ``logStatusError``; pythonfmu delivers them only when
logging is on. A ``False`` from ``do_step`` is ``fmi2Discard``; pythonfmu also latches
``fmi2Terminated = true`` and reports ``fmi2LastSuccessfulTime`` = the step's start. A later
valid ``doStep`` still works.

Contract for a C shim in front of this (``native/``): an ``fmi2Error`` message logged during
a call means the Python side refused that call and kept its state, so the shim may return
``fmi2Error`` for it. The checks here hold on their own without a shim.

Each check once, where it is cheapest (issue 13): at instantiate the instance asks
:func:`shim_in_front` whether the shim is its front end. If so, the per-step calls skip
what the shim has already checked: ``setReal`` of inputs stores the (finite, in-range)
values as they come, ``doStep`` does not look at the step size and communication point
again (its own refusals, not initialized or a pending rejection, stay). Everything else
(parameters, unknown references, outputs' finiteness, FMU state) is checked as before, and
without the shim (plain pythonfmu build) every check above runs: the same statuses and
messages either way. Reads and writes of a list of value references are planned once
(positions, names); a call with the same list as the last call of its kind (a master's
every step) then needs a list comparison, no tuple, hash or dict lookup.

The thinnest path (issue 13): a ``SHARED_IO`` class (the plant, the controller) behind
a shim that offers one claims the shim's I/O block at instantiate (:func:`shim_io`).
Once initialized, the shim serves a setReal of inputs (after its checks) and a read of
current outputs from that block without calling into Python; with the compiled core
the controller hands the shim its law (the core's C function and the packed arguments),
so a read after new inputs is computed there too. What reaches Python per step is then
the two doSteps (the compiled core) or the controller's read and the two doSteps (the
Python maths). Those doSteps are direct steps (a class's ``_direct_step``, tried
first by :meth:`GlueSlave.do_step`): on the compiled core the plant's is one C call on
the block and the controller's commits what the shim computed; on the Python maths the
plant's runs the generated step and outputs on the block and the controller's commits
the read before it, and that read is a direct read (``_direct_read``, tried first by
:meth:`GlueSlave.get_real` when the block holds new inputs: the law on the block's
inputs, the outputs published and returned in one go); each declines, changing
nothing, whenever the general path is needed. Every other call that reaches Python first
takes the inputs the shim stored
(:meth:`GlueSlave._io_sync`, with the outputs the shim computed from them) and leaves
the block current (:meth:`GlueSlave._io_after`: outputs valid only while the cached ones
are, the shim allowed only while initialized with no pending rejection). Anything else
(parameters, unknown references, errors, FMU state, stale outputs the shim cannot
compute) goes to Python as before, with the same statuses and messages; plain
pythonfmu builds have no block and run every call here.

Messages are FMI logger *format* strings, so a literal ``%`` is written as ``%%``.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import struct
import sys
import zlib
from abc import abstractmethod
from functools import partial
from importlib import import_module
from operator import itemgetter

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from fmu_src.model.params import TABLES, ParameterError, make_params
from fmu_src.runtime import ccore

#: Every FMU in one interpreter shares one ``fmu_src`` package object, imported from the
#: resources of whichever golfrig FMU was loaded first, and an importer may delete that
#: FMU's files before the next FMU imports (fmpy's simulate_fmu does): the second FMU then
#: failed with "No module named 'fmu_src.model.control'". Every golfrig FMU script imports this
#: module first (``from fmu_src import fmi_glue`` sorts first), so it loads every fmu_src
#: module any golfrig FMU imports at its top. tests/test_build.py checks this list against
#: the scripts. :mod:`fmu_src.runtime.pyfast` (the Python path's generated maths) is imported only
#: where it is used (:meth:`GlueSlave._use_generated`), with the readable maths as the
#: fallback if it cannot be.
FMU_MODULES = ("fmu_src.runtime.ccore", "fmu_src.model.control", "fmu_src.model.dynamics",
               "fmu_src.model.integrate", "fmu_src.model.kinematics", "fmu_src.model.params",
               "fmu_src.model.signals", "fmu_src.model.stops", "fmu_src.model.tracking")
for _name in FMU_MODULES:
    import_module(_name)
del _name

_MSG_MAX = 2000  # characters of one logged message
_KIND = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_NULL = {Real: math.nan, Integer: 0, Boolean: False, String: ""}
_CONVERT = {Real: float, Integer: int, Boolean: bool, String: str}


def describe(text: str, unit: str) -> str:
    """Description with its unit appended: ``"arm mass [kg]"`` (no bracket without a unit)."""
    return f"{text} [{unit}]" if unit else text


def _freeze(value):
    """Lists (from a JSON round trip of an FMU state) back to tuples, recursively."""
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    return value


# ---------------------------------------------------------------- serialized FMU state
#: Serialized FMU state: a 20-byte header, then the state as UTF-8 JSON (floats as repr:
#: the round trip is bit-identical). Header (little endian): magic b"GRFU", format version
#: (uint16), reserved 0 (uint16), payload length [bytes] (uint64), CRC-32 (zlib) of the
#: payload (uint32). The CRC detects truncation and corruption, not forgery: a payload is
#: also checked field by field before it is restored (:meth:`GlueSlave._set_fmu_state`).
STATE_MAGIC = b"GRFU"
STATE_VERSION = 1
STATE_HEADER = struct.Struct("<4sHHQI")
STATE_MAX_BYTES = 1 << 20  # a golfrig state is < 2 kB; more is not a state of ours


class InvalidState(dict):
    """What :meth:`GlueSlave._fmu_state_from_bytes` returns for bytes that are not a valid
    serialized state: ``{"invalid": reason}``. pythonfmu hands it back to ``_set_fmu_state``,
    which refuses it with that reason (nothing may raise on the way: see the module)."""


def state_to_bytes(state) -> bytes:
    """Header + JSON payload of ``state`` (a dict of JSON-able values); never raises (an
    unserializable state gives a header-only blob that deserializes as invalid)."""
    try:
        payload = json.dumps(state, separators=(",", ":")).encode("utf-8")
    except Exception:  # never let an exception reach pythonfmu's wrapper
        payload = b""
    return STATE_HEADER.pack(STATE_MAGIC, STATE_VERSION, 0, len(payload),
                             zlib.crc32(payload)) + payload


def state_from_bytes(data):
    """The state dict of a blob made by :func:`state_to_bytes`, or an :class:`InvalidState`
    saying what is wrong with it; never raises."""
    try:
        data = bytes(data)
        n = len(data)
        h = STATE_HEADER.size
        if n < h:
            return InvalidState(invalid=f"{n} bytes is shorter than the {h}-byte header of "
                                        f"a golfrig FMU state")
        magic, version, _, length, crc = STATE_HEADER.unpack_from(data)
        if magic != STATE_MAGIC:
            return InvalidState(invalid=f"magic {magic!r} is not {STATE_MAGIC!r}: not a "
                                        f"golfrig FMU state")
        if version != STATE_VERSION:
            return InvalidState(invalid=f"format version {version} is not the supported "
                                        f"{STATE_VERSION}")
        if length != n - h or length > STATE_MAX_BYTES:
            return InvalidState(invalid=f"payload length {length} bytes in the header, "
                                        f"{n - h} bytes present (allowed: equal, at most "
                                        f"{STATE_MAX_BYTES}): truncated or padded")
        payload = data[h:]
        if zlib.crc32(payload) != crc:
            return InvalidState(invalid=f"CRC-32 of the payload is {zlib.crc32(payload):#010x},"
                                        f" the header says {crc:#010x}: corrupted")
        state = json.loads(payload.decode("utf-8"))
        if not isinstance(state, dict) or isinstance(state.get("invalid"), str):
            return InvalidState(invalid=f"the payload is a JSON {type(state).__name__}, "
                                        f"not a golfrig state object")
        return state
    except Exception as exc:  # RecursionError, UnicodeDecodeError, JSONDecodeError, ...
        return InvalidState(invalid=f"the payload does not decode: {type(exc).__name__}")


def _shim_library(resources, model_identifier: str):
    """The loaded shim library in front of an instance of ``model_identifier`` whose
    resources folder is ``resources`` (see :func:`shim_in_front`), or None. Never raises."""
    if not resources or not sys.platform.startswith("linux") or not model_identifier:
        return None
    try:
        res = os.fspath(resources)
        if res.startswith("file://"):
            res = res[len("file://"):]
        res = os.path.normpath(res)
        lib_dir = os.path.join(os.path.dirname(res), "binaries", "linux64")
        shim = os.path.join(lib_dir, f"{model_identifier}.so")
        if not os.path.isfile(os.path.join(lib_dir, f"{model_identifier}_pythonfmu.so")):
            return None
        with open(os.path.join(res, "golfrig_build.txt"), encoding="utf-8") as f:
            if "shim = true" not in f.read():
                return None
        lib = ctypes.CDLL(shim, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)  # OSError: not loaded
        if hasattr(lib, "fmi2DoStep") and not hasattr(lib, "finalizePythonInterpreter"):
            return lib
        return None
    except Exception:  # noqa: BLE001 - never let an exception reach pythonfmu's wrapper
        return None


#: The shim's I/O block (``gr_io`` in ``native/golfrig_shim.c``): eight int32 (size,
#: enabled, feedthrough, outputs_valid, inputs_dirty, computed, law_n_out, reserved), five
#: pointers (the core's output function and its packed arguments pc, pm, poly, prev), the
#: input and output positions of value references 0 .. IO_NVR - 1 (int16, 1 + index, 0:
#: not mapped), then IO_N doubles of inputs and IO_N of outputs.
IO_NVR, IO_N = 512, 32
IO_ENABLED, IO_FEEDTHROUGH, IO_VALID, IO_DIRTY, IO_COMPUTED, IO_LAW_N = 1, 2, 3, 4, 5, 6
IO_LAW, IO_PC, IO_PM, IO_POLY, IO_PREV = range(5)
_IO_HEADER = 8 * 4 + 5 * 8
_IO_IN = _IO_HEADER + 2 * IO_NVR * 2
_IO_SIZE = _IO_IN + 2 * IO_N * 8


def shim_io(lib):
    """``(flags, in_pos, out_pos, inputs, outputs, law)``: ctypes views of the I/O block the
    shim ``lib`` hands to the instance it is making (``golfrig_shim_io``), or None (no
    such shim, not called while an instance is made, a block of another size). Only from
    a slave's ``__init__``. Never raises."""
    try:
        fn = getattr(lib, "golfrig_shim_io", None)
        if fn is None:
            return None
        fn.restype = ctypes.c_void_p
        fn.argtypes = []
        addr = fn()
        if not addr:
            return None
        flags = (ctypes.c_int32 * 8).from_address(addr)
        if flags[0] != _IO_SIZE:
            return None
        return (flags, (ctypes.c_int16 * IO_NVR).from_address(addr + _IO_HEADER),
                (ctypes.c_int16 * IO_NVR).from_address(addr + _IO_HEADER + 2 * IO_NVR),
                (ctypes.c_double * IO_N).from_address(addr + _IO_IN),
                (ctypes.c_double * IO_N).from_address(addr + _IO_IN + 8 * IO_N),
                (ctypes.c_void_p * 5).from_address(addr + 8 * 4))
    except Exception:  # noqa: BLE001 - never let an exception reach pythonfmu's wrapper
        return None


def shim_in_front(resources, model_identifier: str) -> bool:
    """Whether golfrig's C shim (``native/``) is the FMI front end of an instance of
    ``model_identifier`` whose resources folder is ``resources``: the FMU's build record
    says it was shimmed, pythonfmu's own library lies beside the shim as
    ``<id>_pythonfmu.so``, and the shim, ``binaries/linux64/<id>.so`` of the same folder,
    is loaded in this process (``dlopen`` with ``RTLD_NOLOAD``: nothing is loaded here) and
    is not pythonfmu's library (it does not export ``finalizePythonInterpreter``). Then
    every call reaching the Python side went through the shim's checks of value
    references, types, finiteness, ranges and the FMI state. Never raises; False when in
    doubt (the Python side then keeps every check)."""
    return _shim_library(resources, model_identifier) is not None


class GlueSlave(Fmi2Slave):
    """Base class of golfrig's FMU classes: variables, checks, lazy outputs, FMU state.

    A subclass registers its variables in ``__init__`` and implements
    :meth:`_compute_outputs` (outputs from the current state, inputs and parameters),
    :meth:`_step` (advance one communication step; raise to refuse it) and, optionally,
    :meth:`_initialize` (called at ``exitInitializationMode``).

    Class attributes read by the runtime *and* by ``build_fmus.py``:

    OUTPUTS_DEPEND_ON_INPUTS : bool
        Direct feedthrough. If true, setting an input invalidates the outputs and the
        modelDescription lists the inputs as each output's dependencies; if false the
        outputs depend on the state only (``dependencies=""``).
    INITIAL_DEPENDENCIES : dict[str, tuple[str, ...]]
        For each output, the parameters (and inputs) its initial value depends on, for
        ``<InitialUnknowns>``; ``"*"`` stands for every parameter.
    STATE_ATTRS : tuple[str, ...]
        Names of the extra instance attributes (beyond parameters, inputs, time and step
        count) that make up the FMU state.
    SHARED_IO : bool
        Use the shim's I/O block (:func:`shim_io`; the class sets ``self._out = None``
        only through the glue, which keeps the block's ``outputs_valid`` in step): with
        the shim in front, once initialized, a setReal of inputs and a getReal/Integer/
        Boolean of current outputs are served by the shim without a call into Python;
        inputs set there are read here (:meth:`_io_sync`) at the next call that reaches
        Python, and outputs computed here are published to the block (:meth:`outputs`).
    PUBLISH_AFTER_STEP : bool
        Compute and publish the outputs at the end of a successful ``doStep`` (quietly:
        if that fails they stay stale and the next read computes, logs and reports as
        always), so the master's read after the step is served by the shim. For models
        whose outputs do not depend on the inputs (the plant).
    USES_CCORE : bool
        The FMU ships the compiled core (``build_fmus.CCORE_FMUS``): each instance loads
        its own :class:`fmu_src.runtime.ccore.CCore` (``self._core``, None: the Python maths;
        :meth:`_choose_core`, then :meth:`_use_core`) and logs which maths it runs at
        exitInitializationMode.
    """

    OUTPUTS_DEPEND_ON_INPUTS: bool = True
    INITIAL_DEPENDENCIES: dict[str, tuple[str, ...]] = {}
    STATE_ATTRS: tuple[str, ...] = ()
    USES_CCORE: bool = False
    SHARED_IO: bool = False
    PUBLISH_AFTER_STEP: bool = False
    #: a subclass's direct step ``(current_time, step_size) -> bool`` on the shim's I/O
    #: block, or None: tried first by :meth:`do_step` while initialized with no pending
    #: rejection; True: the step is done and committed, False: nothing was changed and the
    #: step goes the ordinary way (which raises or reports whatever made it decline). A
    #: direct step may leave the block's outputs valid (written there by the core) with the
    #: cached ones stale: a read here computes the same values again
    _direct_step = None
    #: a subclass's direct read ``(value references) -> list | None`` of the Real outputs
    #: after inputs the shim stored (a direct feedthrough model's law evaluated on the
    #: block's inputs, the outputs published and returned in one go), or None: tried first
    #: by :meth:`get_real` while the block holds new inputs; None from it: nothing was
    #: changed and the read goes the ordinary way (which computes, logs and reports)
    _direct_read = None

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author = "golfrig"
        self.license = "MIT"
        self._values: dict[str, object] = {}   # every parameter and input, by FMI name
        self._rows = {}                         # parameter name -> (Param row, fixed)
        self._units: dict[str, str] = {}        # every variable's unit, by FMI name
        self._input_names: tuple[str, ...] = ()
        self._output_names: tuple[str, ...] = ()
        self._output_kinds: tuple[type, ...] = ()
        self._out_pos: dict = {}        # kind -> {value reference: output position}
        self._real_input_vr: dict = {}  # value reference -> Real input name
        self._real_outputs: tuple[int, ...] = ()  # indices of the Real outputs
        self._pick_reals = lambda out: ()
        self._rejected: dict[str, str] = {}     # variable -> message of a pending rejection
        self._cache: dict = {}                  # parameter-derived values (see memo)
        self._out = None                        # cached output tuple, None = stale
        self._fresh = True                      # an input or parameter set since the last step
        self._out_error = None                  # message if computing the outputs failed
        self._initialized = False
        self._time = 0.0                        # end of the last successful step [s]
        self._n_steps = 0                       # successful doStep calls
        self._pick_inputs = lambda values: ()
        self._pick_outputs = lambda res: ()
        self._get_plans: dict = {}  # (kind, value references) -> (picker, conversion)
        self._set_plans: dict = {}  # Real value references -> input names
        # (value references, picker/names) of the last planned call of each kind
        self._last_get = {Real: (None, None), Integer: (None, None), Boolean: (None, None)}
        self._last_set_real = (None, None)
        # the C shim checks every call before the Python side sees it (see shim_in_front):
        # then the hot path (input setters, doStep) does not check again
        lib = _shim_library(self.resources, type(self).__name__)
        self._shim = lib is not None
        # the shim's I/O block (SHARED_IO classes with a shim that offers one): ctypes views
        # (flags, in_pos, out_pos, inputs, outputs), else None and every call comes here
        self._io = shim_io(lib) if self._shim and self.SHARED_IO else None
        self._io_flags = self._io[0] if self._io is not None else None
        self._io_names = ()  # the input names in the block's order (set at _io_enable)
        self._io_law = None  # subclass: binds the compiled output function to the block
        # the compiled core of this instance (own buffers; None: the Python maths)
        self._core = self._core_note = self._core_key = None
        if self.USES_CCORE:
            self._choose_core()

    # ----------------------------------------------------------------- registration
    def register_parameters(self, table, prefix: str = "", fixed=()) -> None:
        """Register every row of ``table`` as a parameter ``prefix + row.name``.

        Rows named in ``fixed`` get variability ``fixed`` (settable only before
        ``exitInitializationMode``), the others ``tunable``. Start values are the defaults.
        """
        for row in table:
            name = prefix + row.name
            is_fixed = row.name in fixed
            self._values[name] = row.default
            self._rows[name] = (row, is_fixed)
            self._units[name] = row.unit
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed if is_fixed else Fmi2Variability.tunable,
                description=describe(row.description, row.unit),
                getter=partial(self._values.__getitem__, name),
                setter=partial(self._set_parameter, name)), nested=False)

    def register_inputs(self, signals) -> None:
        """Register real inputs (start value 0) from a :mod:`fmu_src.model.signals` list."""
        for s in signals:
            self._values[s.name] = 0.0
            self._units[s.name] = s.unit
            self.register_variable(_KIND[s.type](
                s.name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=describe(s.description, s.unit),
                getter=partial(self._values.__getitem__, s.name),
                setter=partial(self._set_input, s.name)), nested=False)
            if _KIND[s.type] is Real:
                self._real_input_vr[len(self.vars) - 1] = s.name
        self._input_names += tuple(s.name for s in signals)
        # the shim block's inputs (the Real ones, in registration order) as one tuple
        self._io_unpack_in = struct.Struct(f"{len(self._real_input_vr)}d").unpack_from
        names = self._input_names
        self._pick_inputs = (itemgetter(*names) if len(names) > 1
                             else lambda values: tuple(values[n] for n in names))

    def register_outputs(self, signals) -> None:
        """Register outputs (initial = calculated); reads go through :meth:`outputs`."""
        start = len(self._output_names)
        for i, s in enumerate(signals, start):
            kind = _KIND[s.type]
            self._units[s.name] = s.unit
            self.register_variable(kind(
                s.name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                variability=(Fmi2Variability.continuous if kind is Real
                             else Fmi2Variability.discrete),
                description=describe(s.description, s.unit),
                getter=partial(self._output, i),
                setter=partial(self._set_output, s.name)), nested=False)
            self._out_pos.setdefault(kind, {})[len(self.vars) - 1] = i
        self._output_names += tuple(s.name for s in signals)
        # the outputs into the shim block's doubles and back, in one call each
        block = struct.Struct(f"{len(self._output_names)}d")
        self._io_unpack_out, self._io_pack_out = block.unpack_from, block.pack_into
        self._output_kinds += tuple(_KIND[s.type] for s in signals)
        self._real_outputs = tuple(i for i, k in enumerate(self._output_kinds) if k is Real)
        reals = self._real_outputs
        self._pick_reals = (itemgetter(*reals) if len(reals) > 1
                            else lambda out: tuple(out[i] for i in reals))
        names = self._output_names
        self._pick_outputs = (itemgetter(*names) if len(names) > 1
                              else lambda res: tuple(res[n] for n in names))

    # ----------------------------------------------------------------- access
    def interface(self) -> dict[str, dict]:
        """Per registered variable: ``unit`` and, for parameters, ``min``, ``max``, ``start``.

        ``build_fmus.py`` writes these into ``modelDescription.xml``.
        """
        info = {}
        for var in self.vars.values():
            d = {"unit": self._units[var.name]}
            if var.name in self._rows:
                row = self._rows[var.name][0]
                d.update(min=row.min, max=row.max, start=row.default)
            info[var.name] = d
        return info

    def params(self, cls, prefix: str = ""):
        """The validated parameter namedtuple ``cls`` from the ``prefix``-ed parameters."""
        key = (cls, prefix)
        p = self._cache.get(key)
        if p is None:
            p = self._cache[key] = make_params(
                cls, **{r.name: self._values[prefix + r.name] for r in TABLES[cls]})
        return p

    def memo(self, key, fn, *args):
        """``fn(*args)``, computed once until a parameter changes (e.g. the polynomial)."""
        try:
            return self._cache[key]
        except KeyError:
            value = self._cache[key] = fn(*args)
            return value

    def value(self, name: str):
        """Current value of a parameter or input."""
        return self._values[name]

    def inputs(self) -> tuple:
        """Current input values in registration order."""
        return self._pick_inputs(self._values)

    def outputs(self) -> tuple:
        """Output values in registration order, recomputed if stale.

        A failure (exception, non-finite Real) is logged once per recomputation; the
        outputs then read NaN and the next ``doStep`` is refused.
        """
        if self._out is None:
            err = None
            try:
                res = self._compute_outputs()
                out = res if type(res) is tuple else self._pick_outputs(res)
                if len(out) != len(self._output_names):
                    raise ValueError(f"{len(out)} outputs computed, "
                                     f"{len(self._output_names)} registered")
                # the sum of finite numbers is finite unless it overflows: check one by one
                # only then (or when one is not finite)
                if not math.isfinite(sum(self._pick_reals(out))) \
                        and not all(map(math.isfinite, self._pick_reals(out))):
                    i = next(i for i in self._real_outputs if not math.isfinite(out[i]))
                    name = self._output_names[i]
                    err = (f"output {name} = {out[i]!r} {self._units[name]} is not finite "
                           f"(allowed range (-inf, inf)) for inputs "
                           f"{dict(zip(self._input_names, self.inputs()))}")
            except Exception as exc:  # never let an exception reach pythonfmu's wrapper
                out = tuple(_NULL[k] for k in self._output_kinds)
                err = f"computing the outputs failed: {type(exc).__name__}: {exc}"
            if err:
                self._error(err)
            self._out, self._out_error = out, err
            if err is None and self._io_flags is not None:
                self._io_pack_out(self._io[4], 0, *out)
                self._io_flags[IO_VALID] = 1
        return self._out

    def _publish_quiet(self) -> None:
        """:meth:`outputs` computed now and published to the shim's I/O block if that
        succeeds; on any failure nothing happens (no message: the outputs stay stale and
        the read that needs them computes them, logs and reports as :meth:`outputs`)."""
        flags = self._io_flags
        flags[IO_VALID] = 0
        try:
            out = self._compute_outputs()
            if type(out) is not tuple or len(out) != len(self._output_names) \
                    or not math.isfinite(sum(self._pick_reals(out))):
                return
        except Exception:  # noqa: BLE001 - reported where the outputs are read
            return
        self._out, self._out_error = out, None
        self._io_pack_out(self._io[4], 0, *out)
        flags[IO_VALID] = 1

    def _io_enable(self) -> None:
        """Map the inputs and outputs into the shim's I/O block (once) and let the shim
        serve them while this instance is initialized with no pending rejection."""
        flags = self._io_flags
        if flags is None:
            return
        if not self._io_names:
            _, in_pos, out_pos = self._io[:3]
            names = tuple(self._real_input_vr.values())
            if len(names) > IO_N or len(self._output_names) > IO_N:
                self._io = self._io_flags = None  # too big for the block: no shared I/O
                self._direct_step = self._direct_read = None  # (they work on the block)
                return
            for vr, name in self._real_input_vr.items():
                if 0 <= vr < IO_NVR:
                    in_pos[vr] = names.index(name) + 1
            for pos_of in self._out_pos.values():
                for vr, i in pos_of.items():
                    if 0 <= vr < IO_NVR:
                        out_pos[vr] = i + 1
            flags[IO_FEEDTHROUGH] = int(self.OUTPUTS_DEPEND_ON_INPUTS)
            self._io_names = names
        self._io_after(inputs=True)

    def _io_after(self, inputs: bool = False) -> None:
        """At the end of every call here that can change the outputs or the refusals:
        the block's outputs are valid iff the cached ones are (every computation of them
        publishes them: :meth:`outputs`), and the shim may serve calls iff this instance
        is initialized with no pending rejection. ``inputs``: the call may have set inputs
        here; the block's inputs are made the current ones again (they always are: a
        compiled core may read them there)."""
        flags = self._io_flags
        if flags is not None:
            flags[IO_COMPUTED] = 0  # taken by _io_sync, or not from the current inputs
            if self._io_law is not None:
                self._io_law()
            if inputs and self._io_names:
                values = self._values
                self._io[3][:len(self._io_names)] = [values[k] for k in self._io_names]
            flags[IO_VALID] = int(self._out is not None and self._out_error is None)
            flags[IO_ENABLED] = int(self._initialized and not self._rejected)

    def _io_sync(self) -> None:
        """Take the inputs the shim stored in its I/O block since the last call here."""
        flags = self._io_flags
        if flags is not None and flags[IO_DIRTY]:
            flags[IO_DIRTY] = 0
            # any(map(setitem)): a third of dict.update(zip(...))'s time for a few items
            any(map(self._values.__setitem__, self._io_names, self._io_unpack_in(self._io[3])))
            self._fresh = True
            if self.OUTPUTS_DEPEND_ON_INPUTS:
                if flags[IO_COMPUTED]:  # the shim computed them from these inputs
                    flags[IO_COMPUTED] = 0
                    self._out = self._io_unpack_out(self._io[4])
                    self._out_error = None
                else:
                    self._out = None
                    flags[IO_VALID] = 0

    def require_outputs(self) -> tuple:
        """:meth:`outputs`, raising ``RuntimeError`` if they could not be computed."""
        out = self.outputs()
        if self._out_error:
            raise RuntimeError(self._out_error)
        return out

    @staticmethod
    def check_finite(names, values, units) -> None:
        """Raise ``ValueError`` naming the first non-finite value of ``values``."""
        for name, v, unit in zip(names, values, units):
            if not math.isfinite(v):
                raise ValueError(f"{name} = {v!r} {unit} is not finite "
                                 f"(allowed range (-inf, inf)); the step was not committed")

    # ----------------------------------------------------------------- subclass hooks
    @abstractmethod
    def _compute_outputs(self):
        """Mapping output name -> value for the current state, inputs and parameters, or
        a plain tuple of the values in registration order (no mapping to build)."""

    @abstractmethod
    def _step(self, current_time: float, step_size: float) -> None:
        """Advance one step; raise to refuse it (the state must then be unchanged)."""

    def _initialize(self) -> None:
        """Set up the state at ``exitInitializationMode`` (default: nothing)."""

    def _pull_state(self) -> None:
        """Subclass hook: bring ``STATE_ATTRS`` up to date where a direct step
        (``_direct_step``) left the committed state elsewhere (default: nothing)."""

    def _state_restored(self) -> None:
        """Subclass hook: ``STATE_ATTRS`` were just set from a saved state (default:
        nothing)."""

    # ----------------------------------------------------------------- logging, setters
    def _error(self, msg: str) -> None:
        if len(msg) > _MSG_MAX:  # a crafted state or input must not flood the host's log
            msg = msg[:_MSG_MAX] + " [...]"
        self.log(msg.replace("%", "%%"), Fmi2Status.error)

    def _reject(self, name: str, msg: str) -> None:
        self._rejected[name] = msg
        self._error(msg)

    def _accept(self, name: str, value) -> None:
        self._rejected.pop(name, None)
        self._values[name] = value

    def _set_parameter(self, name: str, value) -> None:
        row, fixed = self._rows[name]
        unit = f" {row.unit}" if row.unit != "1" else ""
        old = self._values[name]
        if fixed and self._initialized:
            self._reject(name, f"{name} is a fixed parameter: it can be set only before "
                               f"exitInitializationMode; {value!r}{unit} rejected, value kept "
                               f"at {old!r}{unit}")
            return
        try:
            v = row.check(value)  # the table's bounds (NaN is outside them)
        except ParameterError as exc:
            self._reject(name, f"{exc}; value kept at {old!r}{unit}")
            return
        self._accept(name, v)
        self._cache.clear()
        self._out = None
        self._fresh = True

    def _set_input(self, name: str, value) -> None:
        unit = self._units[name]
        try:
            v = float(value)
            ok = math.isfinite(v)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            self._reject(name, f"input {name} = {value!r} {unit} is not finite: allowed range "
                               f"(-inf, inf) {unit}; value kept at {self._values[name]!r} {unit}")
            return
        self._accept(name, v)
        self._fresh = True
        if self.OUTPUTS_DEPEND_ON_INPUTS:
            self._out = None

    def _set_output(self, name: str, value) -> None:
        self._reject(name, f"{name} is an output of {self.modelName}: it cannot be set "
                           f"({value!r} rejected; allowed: parameters and inputs)")

    def _output(self, i: int):
        return self.outputs()[i]

    # ----------------------------------------------------------------- FMI calls
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        if isinstance(start_time, (int, float)) and math.isfinite(start_time):
            self._time = float(start_time)
        else:
            self._error(f"setupExperiment: start time = {start_time!r} s is not finite "
                        f"(allowed range (-inf, inf) s); kept {self._time!r} s")

    def _choose_core(self) -> None:
        """Load this instance's compiled core (:func:`fmu_src.runtime.ccore.open_core`): the library
        in this FMU's resources, unless ``$GOLFRIG_CCORE`` is ``off`` (the Python maths,
        the tests' oracle) or names another library; None (the Python maths) when none
        loads. Asked at instantiate and again at every exitInitializationMode, where a run
        starts: the C shim parks a freed instance reset (a new Python object, made at the
        *previous* run's free) and hands it to the next instantiate, so the environment
        is read where a run starts. The same choice as before keeps the loaded core."""
        key = (ccore.forced_off(), ccore.default_path(self.resources))
        if key != self._core_key:
            self._core, self._core_note = ccore.open_core(resources=self.resources)
            self._core_key = key
            self._use_core(self._core)

    def _use_core(self, core) -> None:
        """Subclass hook: bind the maths to ``core`` (a :class:`fmu_src.runtime.ccore.CCore`) or,
        for None, to the Python functions."""

    def _io_views(self) -> None:
        """``_io_in``, ``_io_out``: the shim's I/O block's input and output arrays as
        memoryviews of doubles, for a subclass's direct step or read (item stores and
        loads without ctypes' per-item conversion)."""
        self._io_in = memoryview(self._io[3]).cast("B").cast("d")
        self._io_out = memoryview(self._io[4]).cast("B").cast("d")

    def _use_generated(self, roots: dict, readable: str) -> None:
        """The Python path's maths: the flat functions :mod:`fmu_src.runtime.pyfast` generates
        from ``roots`` (root name -> the attribute of this instance each is bound to once
        made; until then, and wherever generation fails, the readable function there
        stays, logged as a warning). pyfast is imported here, not with
        :data:`FMU_MODULES` (35 ms of parsing that the compiled core does not need): an
        FMU that cannot import it logs why and keeps ``readable``."""
        def warn(msg):
            self.log(msg.replace("%", "%%"), Fmi2Status.warning)

        try:
            from fmu_src.runtime.pyfast import Maths
        except ImportError as exc:
            warn(f"fmu_src.runtime.pyfast: {exc}; the readable {readable} runs")
            return
        Maths(self, roots, warn)

    def exit_initialization_mode(self):
        if self.USES_CCORE:
            self._choose_core()
        try:
            self._initialize()
        except Exception as exc:
            self._error(f"exitInitializationMode failed: {type(exc).__name__}: {exc}")
            return
        self._out = None
        self.outputs()  # the initial outputs must be computable (finite) too
        if self._out_error:
            self._error(f"exitInitializationMode failed: the initial outputs cannot be "
                        f"computed: {self._out_error}")
            return
        self._initialized = True
        self._io_enable()
        if self._core_note:  # which maths this instance runs (status OK: logging on only)
            self.log(f"maths: {self._core_note}".replace("%", "%%"), Fmi2Status.ok, "logAll")
        if self.SHARED_IO:  # and whether the shim serves the per-step reads and writes
            self.log("I/O: " + ("the shim's shared block" if self._io_flags is not None
                                else "every call through pythonfmu"), Fmi2Status.ok, "logAll")

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step; ``False`` (fmi2Discard) with a logged reason on refusal.

        With the C shim in front (:func:`shim_in_front`) the step size and communication
        point were checked there (finite, h > 0, t = the end of the last step), so only
        this side's own refusals (not initialized, a pending rejection) are looked at.
        With the shim's I/O block, the inputs it stored are taken first and the block is
        brought up to date at the end (:meth:`_io_after`; ``PUBLISH_AFTER_STEP``: with the
        new outputs).
        """
        direct = self._direct_step
        if direct is not None and self._initialized and not self._rejected \
                and direct(current_time, step_size):
            return True
        flags = self._io_flags
        if flags is None:
            return self._do_step(current_time, step_size)
        if flags[IO_DIRTY]:
            self._io_sync()
        if self._initialized and not self._rejected:  # the per-step path, inlined
            try:
                self._step(current_time, step_size)
            except Exception as exc:  # never let an exception reach pythonfmu's wrapper
                self._step_failed(current_time, step_size, exc)
                self._io_after()
                return False
            self._n_steps += 1
            self._time = current_time + step_size
            self._out = None
            flags[IO_VALID] = 0
            if self.PUBLISH_AFTER_STEP:
                self._publish_quiet()
            elif self._io_law is not None:
                self._io_law()
            return True
        ok = self._do_step(current_time, step_size)
        self._io_after()
        return ok

    def _step_failed(self, current_time, step_size, exc) -> None:
        self._error(f"doStep(t = {current_time!r} s, h = {step_size!r} s) failed, "
                    f"state unchanged: {type(exc).__name__}: {exc}")

    def _do_step(self, current_time: float, step_size: float) -> bool:
        if self._shim and self._initialized and not self._rejected:
            try:
                self._step(current_time, step_size)
            except Exception as exc:  # never let an exception reach pythonfmu's wrapper
                self._step_failed(current_time, step_size, exc)
                return False
            self._n_steps += 1
            self._time = current_time + step_size
            self._out = None
            return True
        problem = None
        if not self._initialized:
            problem = "doStep called before a successful exitInitializationMode"
        elif self._rejected:
            problem = ("doStep refused once for the value(s) rejected since the last step "
                       "(the old values are kept): " + " | ".join(self._rejected.values()))
            self._rejected.clear()
        elif not (isinstance(step_size, (int, float)) and math.isfinite(step_size)
                  and step_size > 0.0):
            problem = (f"step size h = {step_size!r} s is outside the allowed range (0, inf) s;"
                       f" state unchanged at t = {current_time!r} s")
        elif not (isinstance(current_time, (int, float)) and math.isfinite(current_time)):
            problem = (f"current time t = {current_time!r} s is not finite (allowed range "
                       f"(-inf, inf) s); state unchanged")
        if problem is None:
            try:
                self._step(current_time, step_size)
            except Exception as exc:  # never let an exception reach pythonfmu's wrapper
                problem = (f"doStep(t = {current_time!r} s, h = {step_size!r} s) failed, state "
                           f"unchanged: {type(exc).__name__}: {exc}")
        if problem is not None:
            self._error(problem)
            return False
        self._n_steps += 1
        self._time = current_time + step_size  # the master's grid point t_k + h
        self._out = None
        return True

    # value access: never raise (an exception would be fmi2Fatal, see module docstring)
    def _get_plan(self, vrs, kind):
        """``(picker, conversion)`` for reading the outputs ``vrs`` of ``kind`` from the
        output tuple, or None if one of them is not such an output (made once per list of
        references; the master reads the same lists every step)."""
        pos_of = self._out_pos.get(kind)
        if pos_of is None:
            return None
        try:
            pos = [pos_of[vr] for vr in vrs]
        except (KeyError, TypeError):
            return None
        if not pos:
            return None
        if len(pos) == 1:
            i = pos[0]

            def pick(out):
                return (out[i],)
        else:
            pick = itemgetter(*pos)
        # Real outputs are finite numbers (checked in outputs()); pythonfmu converts them
        return pick, (None if kind is Real else _CONVERT[kind])

    def _get(self, vrs, kind):
        key = (kind, tuple(vrs))
        plan = self._get_plans.get(key)
        if plan is None:
            plan = self._get_plan(vrs, kind)
            if plan is not None:
                self._get_plans[key] = plan
        if plan is not None:  # fast path of the per-step calls: outputs only
            out = self._out if self._out is not None else self.outputs()
            pick, conv = plan
            return list(pick(out)) if conv is None else list(map(conv, pick(out)))
        conv, out = _CONVERT[kind], []
        for vr in vrs:
            var = self.vars.get(vr)
            if isinstance(var, kind):
                out.append(conv(var.getter()))
            else:
                self._error(self._bad_reference("get", vr, kind))
                out.append(_NULL[kind])
        return out

    def _set_plan(self, vrs):
        """Input names of the Real value references ``vrs``, or None if one is not a Real
        input (made once per list of references)."""
        try:
            names = tuple(self._real_input_vr[vr] for vr in vrs)
        except (KeyError, TypeError):
            return None
        return names or None

    def _set(self, vrs, values, kind):
        if kind is Real:  # fast path of the per-step calls: floats to Real inputs
            key = tuple(vrs)
            names = self._set_plans.get(key)
            if names is None:
                names = self._set_plan(key)
                if names is not None:
                    self._set_plans[key] = names
            if names is not None and len(names) == len(values):
                vals = self._values
                if self._shim:  # the shim let only finite Reals through
                    for name, v in zip(names, values):
                        vals[name] = v
                    done = True
                else:
                    try:
                        batch = [float(v) for v in values]
                    except (TypeError, ValueError):
                        batch = None
                    done = batch is not None and all(map(math.isfinite, batch))
                    if done:
                        for name, v in zip(names, batch):
                            vals[name] = v
                if done:
                    rejected = self._rejected
                    if rejected:  # a valid value of a rejected input clears its rejection
                        for name in names:
                            rejected.pop(name, None)
                    self._fresh = True
                    if self.OUTPUTS_DEPEND_ON_INPUTS:
                        self._out = None
                    return
        for vr, value in zip(vrs, values):
            var = self.vars.get(vr)
            if isinstance(var, kind):
                var.setter(value)
            else:
                self._reject(f"valueReference {vr}", self._bad_reference("set", vr, kind, value))

    def _bad_reference(self, op, vr, kind, value=None) -> str:
        valid = [r for r, v in self.vars.items() if isinstance(v, kind)]
        what = f" = {value!r}" if op == "set" else ""
        return (f"{op}{kind.__name__}: valueReference {vr!r}{what} is not a {kind.__name__} "
                f"variable of {self.modelName}; allowed references: {valid}")

    # the per-step calls: a plan made once per list of references, then no further lookups;
    # the list a call gave last is compared first (a master reads and writes the same lists
    # every step), which needs neither a tuple nor a hash of it
    def _get_kind(self, vrs, kind, cast):
        flags = self._io_flags
        if flags is not None and flags[IO_DIRTY]:  # inputs the shim stored: take them
            self._io_sync()
        last = self._last_get[kind]
        if vrs == last[0]:
            pick = last[1]
        else:
            plan = self._get_plans.get((kind, tuple(vrs)))
            if plan is None:
                return self._get(vrs, kind)
            pick = plan[0]
            self._last_get[kind] = (list(vrs), pick)
        out = self._out
        values = pick(out if out is not None else self.outputs())
        return list(values) if cast is None else list(map(cast, values))

    def get_real(self, vrs):
        read = self._direct_read
        if read is not None and self._io_flags[IO_DIRTY]:
            out = read(vrs)
            if out is not None:
                return out
        return self._get_kind(vrs, Real, None)

    def get_integer(self, vrs):
        return self._get_kind(vrs, Integer, int)

    def get_boolean(self, vrs):
        return self._get_kind(vrs, Boolean, bool)

    def get_string(self, vrs):
        if self._io_flags is not None:
            self._io_sync()
        return self._get(vrs, String)

    def set_real(self, vrs, values):
        if self._io_flags is not None:  # after the inputs the shim stored, before the block
            self._io_sync()
            self._set_real(vrs, values)
            self._io_after(inputs=True)
        else:
            self._set_real(vrs, values)

    def _set_real(self, vrs, values):
        if self._shim and not self._rejected:  # shim-checked finite Reals: just store them
            last = self._last_set_real
            if vrs == last[0]:
                names = last[1]
            else:
                names = self._set_plans.get(tuple(vrs))
                if names is not None:
                    self._last_set_real = (list(vrs), names)
            if names is not None and len(names) == len(values):
                any(map(self._values.__setitem__, names, values))  # see _io_sync
                self._fresh = True
                if self.OUTPUTS_DEPEND_ON_INPUTS:
                    self._out = None
                return
        self._set(vrs, values, Real)

    def set_integer(self, vrs, values):
        self._set_io(vrs, values, Integer)

    def set_boolean(self, vrs, values):
        self._set_io(vrs, values, Boolean)

    def set_string(self, vrs, values):
        self._set_io(vrs, values, String)

    def _set_io(self, vrs, values, kind):
        if self._io_flags is not None:
            self._io_sync()
            self._set(vrs, values, kind)
            self._io_after(inputs=True)
        else:
            self._set(vrs, values, kind)

    # ----------------------------------------------------------------- FMU state
    def _get_fmu_state(self):
        """Everything that defines the instance's future: parameters, inputs, pending
        rejections, time, step count, initialization flag and ``STATE_ATTRS``.

        Caches (parameter tuples, memo, outputs) are not saved: they are pure functions of
        the saved values and are recomputed, bit-identically, after a restore. Inputs the
        shim stored in its I/O block are taken first: they are part of the state.
        """
        if self._io_flags is not None:
            self._io_sync()
        self._pull_state()
        return {"model": self.modelName, "values": dict(self._values),
                "rejected": dict(self._rejected), "initialized": self._initialized,
                "time": self._time, "n_steps": self._n_steps,
                "attrs": {a: getattr(self, a) for a in self.STATE_ATTRS}}

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        """fmi2SerializeFMUstate (pythonfmu calls it on the class): see :func:`state_to_bytes`."""
        return state_to_bytes(state)

    @staticmethod
    def _fmu_state_from_bytes(data):
        """fmi2DeSerializeFMUstate (on the class, so nothing can be logged here): a state
        dict, or an :class:`InvalidState` that :meth:`_set_fmu_state` refuses with its
        reason. Never raises: pythonfmu would report fmi2Fatal, drop the instance and pass
        the exception's text (with the bytes in it) to the host's logger as a printf format."""
        return state_from_bytes(data)

    def _check_state(self, state):
        """``(values, attrs, flags)`` of a saved state, each field checked; raises
        ``ValueError``/``KeyError``/``TypeError`` naming the bad field."""
        if isinstance(state, InvalidState):
            raise ValueError(f"the serialized state was rejected: {state['invalid']}")
        if not isinstance(state, dict):
            raise TypeError(f"the state is a {type(state).__name__}, not a dict")
        if state["model"] != self.modelName:
            raise ValueError(f"the state belongs to {state['model']!r}")
        values = {}
        for k in self._values:
            v = state["values"][k]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise TypeError(f"values[{k!r}] = {v!r} is not a number")
            if k in self._rows:
                v = self._rows[k][0].check(v)  # the table's bounds
            elif not math.isfinite(v):
                raise ValueError(f"input {k} = {v!r} is not finite")
            values[k] = float(v)
        rejected = state["rejected"]
        if not (isinstance(rejected, dict)
                and all(isinstance(m, str) for m in rejected.values())):
            raise TypeError("rejected is not a mapping of variable names to messages")
        time, n_steps = state["time"], state["n_steps"]
        if isinstance(time, bool) or not isinstance(time, (int, float)) \
                or not math.isfinite(time):
            raise ValueError(f"time = {time!r} s is not a finite number")
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 0:
            raise ValueError(f"n_steps = {n_steps!r} is not a count")
        if not isinstance(state["initialized"], bool):
            raise TypeError(f"initialized = {state['initialized']!r} is not a boolean")
        attrs = {a: _freeze(state["attrs"][a]) for a in self.STATE_ATTRS}
        problem = self._check_state_attrs(attrs)
        if problem:
            raise ValueError(problem)
        return values, attrs, (dict(rejected), state["initialized"], float(time), n_steps)

    def _check_state_attrs(self, attrs) -> str | None:
        """Subclass hook: why the restored ``STATE_ATTRS`` values are invalid, or None."""
        return None

    def _set_fmu_state(self, state):
        if self._io_flags is not None:  # inputs set before the restore are overwritten by it
            self._io_sync()
            self._restore_fmu_state(state)
            self._io_after(inputs=True)
        else:
            self._restore_fmu_state(state)

    def _restore_fmu_state(self, state):
        try:
            values, attrs, flags = self._check_state(state)
        except Exception as exc:  # never let an exception reach pythonfmu's wrapper
            self._error(f"setFMUstate: not a valid {self.modelName} state, instance left "
                        f"unchanged: {type(exc).__name__}: {exc}")
            return
        self._values.update(values)  # in place: the getters hold this dict
        self._rejected, self._initialized, self._time, self._n_steps = flags
        for a, v in attrs.items():
            setattr(self, a, v)
        self._state_restored()
        self._cache.clear()
        self._out = self._out_error = None
