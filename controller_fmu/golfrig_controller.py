"""Controller FMU of golfrig: the target-dynamics + PCH energy controller (paper III-IV).

Direct feedthrough: the outputs are :func:`fmu_src.model.control.control_law` of the *current*
inputs (the measured joint state), evaluated lazily when an output is read after an input
or parameter changed. A Gauss-Seidel master therefore reads the plant's y_k, sets them
here, reads u_k and sets it on the plant before stepping both. The controller's copy of the
plant model is the ``model.<name>`` parameter set (docs/model.md R12); the energy polynomial
:func:`fmu_src.model.control.polynomial` is computed once per parameter change. ``do_step`` only
checks that the law can be evaluated for the current inputs and commits the torques it
commanded: planned mode bounds the next command's change by the model's slew limits
(``model.tau1_rate_max``, ``model.tau2_rate_max``; fix 5), so the previous command and the
step since then are controller state (``STATE_ATTRS``, saved by get/setFMUstate). Before
the first step there is no previous command (magnitude limits only). Outputs read after a
step without new inputs (or parameters) are the committed command of that step, not the
law applied again with it as the previous command. Built by ``build_fmus.py``.

The law and the polynomial run compiled when the FMU ships the compiled core and it loads
(issue 13: :mod:`fmu_src.runtime.ccore`, C generated from the same functions; one per instance,
chosen at instantiate, logged at exitInitializationMode); else, or with
``GOLFRIG_CCORE=off``, the Python functions: the flat law :mod:`fmu_src.runtime.pyfast` generates
from ``control_law`` for the law's parameter sets and polynomial (at the first evaluation
after a change; ``control_law`` itself if that fails, logged as a warning). All give the
same outputs bit for bit.
With the shim's I/O block (``SHARED_IO``) and the compiled core, the controller hands the
shim the core's law and its packed arguments (parameter sets, polynomial, previous
command; :meth:`GolfrigController._bind_io_law`): a read of the outputs after inputs the
shim stored is then computed by the shim with that C function, without a call into
Python; a refusal or a non-finite output sends the read here, as before. The step after
such a read commits the command straight from the block
(:meth:`GolfrigController._step_direct`: the inputs, the outputs the shim computed, the new
previous command handed back), without the glue's general path. On the Python maths with
the block the read after new inputs is a direct read
(:meth:`GolfrigController._read_direct_py`: the generated law on the block's inputs, the
outputs cached, published and returned in one go) and the step after it commits them
(:meth:`GolfrigController._step_direct_py`); both decline to the general path, which
computes, logs and reports as always, in every other case.
"""

import ctypes
import math
import struct

from fmu_src.model.control import ControlOutput, control_law, polynomial
from fmu_src.model.params import CONTROLLER_TABLE, PLANT_TABLE, ControllerParams, PlantParams
from fmu_src.model.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, MODEL_PREFIX
from fmu_src.runtime import fmi_glue

_INPUTS = tuple(s.name for s in CONTROLLER_INPUTS)
_GEOMETRY = (MODEL_PREFIX + "l1", MODEL_PREFIX + "l2")
_NAMES = tuple(s.name for s in CONTROLLER_OUTPUTS)
_I_TAU1, _I_TAU2 = _NAMES.index("tau1"), _NAMES.index("tau2")
_N_OUT = len(_NAMES)
_PREV = struct.Struct("3d")  # the previous command (tau1, tau2, dt) handed to the shim
_DIRTY, _COMPUTED, _VALID = fmi_glue.IO_DIRTY, fmi_glue.IO_COMPUTED, fmi_glue.IO_VALID
#: the direct step stores the block's inputs by name: they are these four Reals, in order
_DIRECT = (_INPUTS == ("theta1", "theta2", "dtheta1", "dtheta2")
           and all(s.type == "Real" for s in CONTROLLER_INPUTS))
#: control_law's result starts with the outputs in CONTROLLER_OUTPUTS order, so its first
#: fields are the output tuple as they are (no mapping built per step)
if ControlOutput._fields[:_N_OUT] != _NAMES:
    raise ImportError(f"ControlOutput {ControlOutput._fields} does not start with the "
                      f"CONTROLLER_OUTPUTS order {_NAMES} GolfrigController returns")


class GolfrigController(fmi_glue.GlueSlave):
    """Energy controller of eqs. (15), (20), (22) with its own plant model."""

    OUTPUTS_DEPEND_ON_INPUTS = True
    INITIAL_DEPENDENCIES = {
        s.name: _INPUTS + (_GEOMETRY if s.name in ("theta", "dtheta", "phase") else ("*",))
        for s in CONTROLLER_OUTPUTS
    }

    STATE_ATTRS = ("_prev", "_last", "_fresh")
    USES_CCORE = True
    SHARED_IO = True  # the shim serves the per-step reads and writes (fmi_glue.shim_io)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "golfrig controller: target dynamics + PCH energy control"
        self.register_parameters(CONTROLLER_TABLE)
        self.register_parameters(PLANT_TABLE, prefix=MODEL_PREFIX)
        self.register_inputs(CONTROLLER_INPUTS)
        self.register_outputs(CONTROLLER_OUTPUTS)
        self._prev = None  # (tau1, tau2, dt) commanded at the last step, or None
        self._last = None  # the outputs (CONTROLLER_OUTPUTS order) committed at the last step

    def _use_core(self, core):
        # this instance's law and polynomial: the compiled core's (the law as a plain tuple
        # in ControlOutput order), or the Python; a cached polynomial was made by the other
        self._law = core.control_values if core is not None else control_law
        self._polynomial = core.polynomial if core is not None else polynomial
        if core is None:  # the flat law fmu_src.runtime.pyfast generates from control_law for the
            # law's parameter sets and polynomial (bound to _law once made; control_law
            # itself if that fails, logged)
            self._use_generated({"control_values": "_law"}, "control_law")
        self._cache.pop("law", None)
        self._cache.pop("polynomial", None)
        # with the shim's I/O block the shim may evaluate the core's law itself, on the
        # block's inputs, with the arguments bound here (fmi_glue.shim_io, _bind_io_law)
        self._law_fn = None
        self._io_law = None
        if self._io is not None:
            self._io[5][fmi_glue.IO_LAW] = None
            fn = core.function("golfrig_ccore_control_law") if core is not None else None
            if fn is not None and _INPUTS == ("theta1", "theta2", "dtheta1", "dtheta2"):
                self._law_fn = ctypes.cast(fn, ctypes.c_void_p).value
                self._io_law = self._bind_io_law
                self._io_flags[fmi_glue.IO_LAW_N] = _N_OUT
        self._bound_law = self._bound_prev = self._bound_packed = None
        self._prev_arr = (ctypes.c_double * 3)()
        self._direct_step = self._step_direct if self._io_law is not None and _DIRECT else None
        # the Python maths on the block: the read after new inputs and the step that
        # commits it without the glue's general path (_read_direct_py, _step_direct_py)
        self._direct_read = None
        if core is None and self._io is not None and _DIRECT and _N_OUT == 9:  # (stores)
            self._direct_read = self._read_direct_py
            self._direct_step = self._step_direct_py
            self._io_views()

    def _law_args(self):
        """``(gains, model, polynomial)`` of the law until a parameter is set."""
        law = self._cache.get("law")
        if law is None:
            pc = self.params(ControllerParams)
            pm = self.params(PlantParams, MODEL_PREFIX)
            law = self._cache["law"] = (pc, pm, self.memo("polynomial", self._polynomial, pc,
                                                          pm))
        return law

    def _bind_io_law(self):
        """Hand the compiled law and its current arguments (parameter sets and polynomial
        packed once per parameter change, the previous command) to the shim's I/O block;
        none if they cannot be made (the outputs are then computed, and the reason
        reported, here)."""
        ptr = self._io[5]
        if not self._initialized:  # the shim serves nothing before: bind at the end of init
            ptr[fmi_glue.IO_LAW] = None
            self._bound_law = None
            return
        try:
            law = self._law_args()
        except Exception:  # noqa: BLE001 - reported where the outputs are computed
            ptr[fmi_glue.IO_LAW] = None
            self._bound_law = None
            return
        if law is not self._bound_law:
            packed = tuple((ctypes.c_double * len(t))(*t) for t in law)
            ptr[fmi_glue.IO_PC], ptr[fmi_glue.IO_PM], ptr[fmi_glue.IO_POLY] = (
                ctypes.addressof(a) for a in packed)
            self._bound_law, self._bound_packed = law, packed
        prev = self._prev
        if prev is not self._bound_prev:
            if prev is None:
                ptr[fmi_glue.IO_PREV] = None
            else:
                a = self._prev_arr
                a[0], a[1], a[2] = prev
                ptr[fmi_glue.IO_PREV] = ctypes.addressof(a)
            self._bound_prev = prev
        ptr[fmi_glue.IO_LAW] = self._law_fn

    def _step_direct(self, current_time, step_size):
        """The step when the shim computed the outputs from the inputs it stored (with the
        law and the arguments bound here): take both from the I/O block and commit the
        command, as :meth:`_step` after :meth:`~fmu_src.runtime.fmi_glue.GlueSlave._io_sync`
        would, without going through the glue's general path. False, nothing changed,
        in every other case (no such outputs, parameters changed since the law was bound)."""
        flags = self._io_flags
        law = self._bound_law
        if not (flags[_DIRTY] and flags[_COMPUTED]) or law is None \
                or self._cache.get("law") is not law:
            return False
        flags[_DIRTY] = flags[_COMPUTED] = 0
        io = self._io
        v = self._values  # the block's inputs are _INPUTS in order (all Real: _DIRECT)
        v["theta1"], v["theta2"], v["dtheta1"], v["dtheta2"] = self._io_unpack_in(io[3])
        self._commit(self._io_unpack_out(io[4]), step_size)  # the law's outputs, as floats
        prev = self._prev
        self._n_steps += 1
        self._time = current_time + step_size
        self._out = self._out_error = None
        flags[_VALID] = 0
        # the shim's next law evaluation takes this command as the previous one
        _PREV.pack_into(self._prev_arr, 0, *prev)
        if self._bound_prev is None:
            io[5][fmi_glue.IO_PREV] = ctypes.addressof(self._prev_arr)
        self._bound_prev = prev
        return True

    def _read_direct_py(self, vrs):
        """The Python maths' read of the Real outputs after inputs the shim stored (issue
        13): the law (:mod:`fmu_src.runtime.pyfast`'s, bound as ``_law``) evaluated on the block's
        inputs with the current parameters and previous command, the inputs taken and
        the outputs cached and published to the block, the values of ``vrs`` returned,
        as :meth:`~fmu_src.runtime.fmi_glue.GlueSlave.get_real` after
        :meth:`~fmu_src.runtime.fmi_glue.GlueSlave._io_sync` would, without its general path.
        None, nothing changed, in every other case (another list of references than the
        last read's, parameters changed since the last evaluation, the law raised, an
        output not finite): the general read then computes, logs and reports."""
        last = self._last_get[fmi_glue.Real]
        law = self._cache.get("law")
        if vrs != last[0] or law is None or not self._initialized or self._rejected:
            return None
        i = self._io_in
        th1, th2, dth1, dth2 = i[0], i[1], i[2], i[3]
        try:
            out = self._law(th1, th2, dth1, dth2, law[0], law[1], law[2], self._prev)[:_N_OUT]
        except Exception:  # noqa: BLE001 - the general read raises it again and reports
            return None
        # the Integer and Boolean outputs are finite: the sum is finite iff the Reals are
        # (a finite sum that overflows only sends the read the general way)
        if len(out) != _N_OUT or not math.isfinite(sum(out)):
            return None
        flags = self._io_flags
        flags[_DIRTY] = 0
        v = self._values  # the block's inputs are _INPUTS in order (all Real: _DIRECT)
        v["theta1"], v["theta2"], v["dtheta1"], v["dtheta2"] = th1, th2, dth1, dth2
        self._fresh = True
        self._out, self._out_error = out, None
        o = self._io_out
        o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8] = out
        flags[_VALID] = 1
        return list(last[1](out))

    def _step_direct_py(self, current_time, step_size):
        """The Python maths' step when the outputs are current (the read before it):
        commit the command as :meth:`_step` does, without the glue's general path. False,
        nothing changed, when they are not (the general step computes them or fails)."""
        out = self._out
        flags = self._io_flags
        if out is None or self._out_error is not None or flags[_DIRTY]:
            return False
        # exactly the outputs it returned, as floats: the block holds them as doubles
        # while it is valid (every computation of current outputs publishes them there)
        self._commit(self._io_unpack_out(self._io[4]) if flags[_VALID]
                     else tuple(map(float, out)), step_size)
        self._n_steps += 1
        self._time = current_time + step_size
        self._out = None
        flags[_VALID] = 0
        return True

    def _initialize(self):
        self._prev = self._last = None

    def _compute_outputs(self):
        if not self._fresh and self._last is not None:
            # no input or parameter set since the last step: the command stays the one
            # committed (a master that reads the outputs right after doStep, e.g. libcosim,
            # sees the command of the step, not the law applied a second time); a repeated
            # measurement that is set again is a new sample and gets the law (fix 5's ramp)
            return self._last
        return self._law(*self.inputs(), *self._law_args(), self._prev)[:_N_OUT]

    def _step(self, current_time, step_size):
        out = self.require_outputs()  # a law that fails for the current inputs fails the step
        self._commit(tuple(map(float, out)), step_size)  # exactly the outputs it returned

    def _commit(self, last, step_size):
        """Commit the outputs ``last`` (floats, CONTROLLER_OUTPUTS order) as the step's
        command: the previous command of the next law evaluation (fix 5's slew box) and
        the outputs a read without new inputs returns."""
        self._prev = (last[_I_TAU1], last[_I_TAU2], float(step_size))
        self._last = last
        self._fresh = False

    def _check_state_attrs(self, attrs):
        prev, last, fresh = attrs["_prev"], attrs["_last"], attrs["_fresh"]
        if prev is not None and not (
                isinstance(prev, tuple) and len(prev) == 3
                and all(isinstance(v, float) and math.isfinite(v) for v in prev)
                and prev[2] > 0.0):
            return (f"_prev = {prev!r} is not None or (tau1 [N.m], tau2 [N.m], dt [s] > 0) "
                    f"as finite floats")
        if last is not None and not (
                isinstance(last, tuple) and len(last) == len(_NAMES)
                and all(isinstance(v, float) and math.isfinite(v) for v in last)):
            return (f"_last = {last!r} is not None or {len(_NAMES)} finite floats (the "
                    f"committed outputs {_NAMES})")
        if not isinstance(fresh, bool):
            return f"_fresh = {fresh!r} is not a bool"
        return None
