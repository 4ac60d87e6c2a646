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

:class:`GlueSlave` is put together from parts that each have a module:
:mod:`fmu_src.runtime.variables` (registration, parameters, setters, the planned reads
and writes of value references: ``Variables``), :mod:`fmu_src.runtime.shim` (whether the C
shim is in front, its I/O block: ``shim_in_front``, ``shim_io``, ``IO_*``, ``SharedIO``)
and :mod:`fmu_src.runtime.fmu_state` (the saved state and its serialized form:
``state_to_bytes``, ``state_from_bytes``, ``SavedState``). This module holds the class
itself: the lazy outputs, the FMI calls (initialization, doStep and its direct path) and
the subclass hooks; it is also the FMU classes' one import (:data:`__all__`).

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
(``tests/packaging/test_build.py``, ``tests/runtime/test_fmu_faults.py``). Plain pythonfmu
has no way for the Python side to return fmi2Error: only an exception does that, and it
becomes fmi2Fatal with the instance dropped. The shim (``native/``) turns every logged error
into fmi2Error and checks a serialized state's header, length and CRC-32 itself. Error
messages are logged with status ``fmi2Error`` and category ``logStatusError``; pythonfmu
delivers them only when logging is on. A ``False`` from ``do_step`` is ``fmi2Discard``;
pythonfmu also latches ``fmi2Terminated = true`` and reports ``fmi2LastSuccessfulTime`` =
the step's start. A later valid ``doStep`` still works.

Contract for a C shim in front of this (``native/``): an ``fmi2Error`` message logged during
a call means the Python side refused that call and kept its state, so the shim may return
``fmi2Error`` for it. The checks here hold on their own without a shim.

Each check once, where it is cheapest (issue 13): at instantiate the instance asks
``shim_in_front`` whether the shim is its front end. If so, the per-step calls skip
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

import math
import sys
from abc import abstractmethod
from importlib import import_module
from itertools import repeat

from pythonfmu import Boolean, Fmi2Slave, Integer, Real
from pythonfmu.enums import Fmi2Status

from fmu_src.runtime import ccore
from fmu_src.runtime.fmu_state import SavedState
from fmu_src.runtime.shim import (
    IO_COMPUTED,
    IO_DIRTY,
    IO_LAW,
    IO_LAW_N,
    IO_PC,
    IO_PM,
    IO_POLY,
    IO_PREV,
    IO_VALID,
    SharedIO,
    _shim_library,
    shim_io,
)
from fmu_src.runtime.variables import _NULL, Variables, describe

#: what the FMU classes (plant_fmu/, controller_fmu/) use of the runtime, all through this
#: module: the base class, the description helper, the shim's I/O block and its layout
__all__ = ("FMU_MODULES", "GlueSlave", "IO_COMPUTED", "IO_DIRTY", "IO_LAW", "IO_LAW_N",
           "IO_PC", "IO_PM", "IO_POLY", "IO_PREV", "IO_VALID", "Real", "describe", "shim_io")

#: Every FMU in one interpreter shares one ``fmu_src`` package object, imported from the
#: resources of whichever golfrig FMU was loaded first, and an importer may delete that
#: FMU's files before the next FMU imports (fmpy's simulate_fmu does): the second FMU then
#: failed with "No module named 'fmu_src.model.control'". Every golfrig FMU script imports
#: this module at its top, so the first FMU loaded loads every fmu_src module any golfrig
#: FMU imports at its top (and the runtime modules this one is made of).
#: tests/packaging/test_build.py checks this list against the scripts.
#: :mod:`fmu_src.runtime.pyfast` (the Python path's generated maths, with
#: :mod:`fmu_src.runtime.pygen`) is imported only where it is used
#: (:meth:`GlueSlave._use_generated`), with the readable maths as the fallback if it
#: cannot be.
FMU_MODULES = ("fmu_src.runtime.ccore", "fmu_src.runtime.fmu_state", "fmu_src.runtime.shim",
               "fmu_src.runtime.variables", "fmu_src.model.control", "fmu_src.model.dynamics",
               "fmu_src.model.integrate", "fmu_src.model.kinematics", "fmu_src.model.params",
               "fmu_src.model.signals", "fmu_src.model.stops", "fmu_src.model.tracking")
for _name in FMU_MODULES:
    import_module(_name)
del _name


class GlueSlave(Variables, SharedIO, SavedState, Fmi2Slave):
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
        # pythonfmu's C++ side asks for the log queue after every call it forwards (2 per
        # step): the same list each time (it empties it in place), returned without a
        # Python frame (issue 26 item 3)
        self._get_log_queue = repeat(self.log_queue).__next__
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

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category=None, debug=None):
        """pythonfmu's :meth:`log` with the message interned: pythonfmu's C++ side keeps a
        reference to every message string it forwards to the host's logger (measured: each
        instance's two OK messages at initialisation left ~520 B per swing of RSS that a
        soak never got back, 12 B without them), so a message logged again is the same
        object and costs nothing more; the few that differ (refusals) stay small."""
        super().log(sys.intern(msg), status, category)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step; ``False`` (fmi2Discard) with a logged reason on refusal.

        With the C shim in front (``shim_in_front``) the step size and communication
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

