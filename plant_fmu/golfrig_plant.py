"""Plant FMU of golfrig: the two-link golf robot with joint stops and saturating motors.

Inputs are the motor torque commands, held over each communication step (zero-order hold);
``do_step`` is :func:`fmu_src.model.integrate.plant_step`: it saturates them and advances the
state on ``substeps(h, h_int_max)`` RK4 substeps. The outputs depend on the state only (no
direct feedthrough): :func:`fmu_src.model.integrate.plant_outputs` (the joint state, the stop
torque of eq. (2), the club-head speed) and the torques actually applied in the last step.
Checks, logging and the FMU state are in :mod:`fmu_src.runtime.fmi_glue`. Built by
``build_fmus.py``.

The step runs compiled when the FMU ships the compiled core and it loads (issue 13:
:mod:`fmu_src.runtime.ccore`, C generated from the same functions; one per instance, chosen at
instantiate, logged at exitInitializationMode); else, or with ``GOLFRIG_CCORE=off``, the
Python functions: the flat step :mod:`fmu_src.runtime.pyfast` generates from ``plant_step`` for
the step's parameters, h and n (in the first step after a change; ``plant_step`` itself
if that fails, logged as a warning), and the outputs it generates from ``plant_outputs``
(the readable one beside the compiled core). All give the same state bit for bit. With
the shim's I/O block (``SHARED_IO``) and the compiled core a step is one C call
(:meth:`GolfrigPlant._step_direct`, ``golfrig_ccore_plant_step_direct``): the step, its
outputs and the physical-bound check, the commands read from the block and the outputs
written there (``v_head``'s norm is taken here with ``math.hypot``, as
:func:`~fmu_src.model.integrate.plant_outputs` does: C's hypot differs by an ulp at times), the
new state into the other half of a double buffer; the step is committed here by flipping
the buffer, and the state attributes are filled from it when something outside the
per-step path reads them (:meth:`GolfrigPlant._pull_state`: the FMU state, outputs computed
here, the general step). The general step (:meth:`GolfrigPlant._step`) takes the first step
(it arms the direct one), the first after a parameter, step-size or FMU-state change, and
every step the core declines (it raised, or the state left the physical bounds): it raises
or reports exactly as before. The general step (and every step without the block) calls
the core's C function on the instance's own buffer (no packing per step) and computes the
outputs in Python (1.2 µs, cheaper than a ctypes call into them); with the block they are
published there at the end of the step (``PUBLISH_AFTER_STEP``), so the master's read of
them does not reach Python. On the Python path with the block the step is the Python counterpart of
the direct one (:meth:`GolfrigPlant._step_direct_py`): the commands from the block, the
generated step and outputs, the bound check, the outputs written into the block and the
step committed in the state attributes (the Python side owns the state), declining to
the general step in the same cases.

A robot that is not the model (all off by default, and then this is the ideal plant
bit for bit): dry friction (``tau_c*``, ``tau_s*``, inside the right-hand side), a motor lag
``motor_lag`` (state ``_lag``, the lagged torques; the joints see each substep's mean torque,
:func:`fmu_src.model.integrate.lagged_rk4`) and encoder quantisation ``encoder_counts`` of the
``theta1``/``theta2`` outputs (:func:`fmu_src.model.dynamics.quantise`). ``tau*_applied`` are the
mean torques that acted over the last step. A torque-constant error per motor
(``motor_constant_error*``) scales the applied torque inside ``plant_step``.

Sensing (issue 23; :meth:`GolfrigPlant._sense`, on the general step only: the direct step
is not armed while it is on): a command delay (``command_delay``: the step applies the
command received ``n_c`` steps ago, zero before the first; state ``_cmd_q``), the speeds
estimated from the encoder angles (``velocity_estimate``,
:func:`fmu_src.model.integrate.estimate_velocity`; state ``_est``, started at the start
state's exact speeds) and a measurement delay (``sensor_delay``: the seven measured outputs
are those of ``n_s`` steps ago, the start's before that; state ``_meas_q``; ``tau*_applied``
and ``saturated`` stay the last step's). The delays are whole macro steps
(:func:`fmu_src.model.integrate.delay_steps`); all of it is FMU state (``STATE_ATTRS``).

Refused (the glue logs the message; doStep/exitInitializationMode fail): a start posture
whose stop torque is beyond :data:`fmu_src.model.dynamics.TAU_ST_MAX` or whose pseudo link is
shorter than ``L_START_MIN`` (l1 = l2, theta2_0 = ±pi: the head on the shoulder, where the
controller's law is singular); a step whose new state is beyond the physical bounds of
:func:`fmu_src.model.dynamics.physical_bound_violation` (state unchanged).
"""

import ctypes
import math

from fmu_src.model.dynamics import DTHETA_MAX, TAU_ST_MAX, physical_bound_violation
from fmu_src.model.integrate import (
    MAX_SUBSTEPS,
    delay_steps,
    estimate_velocity,
    plant_outputs,
    plant_step,
    substeps,
)
from fmu_src.model.kinematics import L_START_MIN, pseudo_length_sq
from fmu_src.model.params import PLANT_SETUP_TABLE, PLANT_TABLE, PlantParams, PlantSetup
from fmu_src.model.signals import PLANT_INPUTS, PLANT_OUTPUTS
from fmu_src.model.stops import stop_torque
from fmu_src.runtime import fmi_glue
from fmu_src.runtime.ccore import PlantDirect

_START = ("theta1_0", "theta2_0", "dtheta1_0", "dtheta2_0")
#: the order of the tuple _compute_outputs returns: plant_outputs's, then the applied
#: torques and the saturation flag (checked against PLANT_OUTPUTS below)
_OUTPUT_ORDER = ("theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head", "v_head_x",
                 "tau1_applied", "tau2_applied", "saturated")
if tuple(s.name for s in PLANT_OUTPUTS) != _OUTPUT_ORDER:
    raise ImportError(f"PLANT_OUTPUTS {[s.name for s in PLANT_OUTPUTS]} is not the order "
                      f"{list(_OUTPUT_ORDER)} GolfrigPlant._compute_outputs returns")
_STATE = ("theta1", "theta2", "dtheta1", "dtheta2")
_STATE_UNITS = ("rad", "rad", "rad/s", "rad/s")
_VALID, _DIRTY = fmi_glue.IO_VALID, fmi_glue.IO_DIRTY


class GolfrigPlant(fmi_glue.GlueSlave):
    """Two-link arm of eq. (1) with wrist stops (2); see docs/model.md."""

    OUTPUTS_DEPEND_ON_INPUTS = False
    _STOP = ("sigma", "cw_theta_lim", "cw_b0", "cw_b1", "ccw_theta_lim", "ccw_b0", "ccw_b1",
             "c_stop")
    INITIAL_DEPENDENCIES = {
        "theta1": ("theta1_0", "encoder_counts"), "theta2": ("theta2_0", "encoder_counts"),
        "dtheta1": ("dtheta1_0",), "dtheta2": ("dtheta2_0",),
        "tau_st": ("theta2_0", "dtheta2_0") + _STOP,
        "v_head": _START + ("l1", "l2"), "v_head_x": _START + ("l1", "l2"),
        "tau1_applied": (), "tau2_applied": (), "saturated": (),
    }
    STATE_ATTRS = ("_x", "_applied", "_lag", "_cmd_q", "_meas_q", "_est", "_pub")
    USES_CCORE = True
    SHARED_IO = True  # the shim serves the per-step reads and writes (fmi_glue.shim_io)
    PUBLISH_AFTER_STEP = True  # ... including the read of the new state after doStep

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "golfrig plant: two-link golf robot with joint stops (Sakai et al.)"
        self.register_parameters(PLANT_TABLE)
        self.register_parameters(PLANT_SETUP_TABLE, fixed=_START)
        self.register_inputs(PLANT_INPUTS)
        self.register_outputs(PLANT_OUTPUTS)
        self._x = None                    # (theta1, theta2, dtheta1, dtheta2) once initialized
        self._applied = (0.0, 0.0, False)  # torques applied in the last step, saturated flag
        self._lag = (0.0, 0.0)            # lagged motor torques [N.m] (motor_lag > 0)
        self._post = (None, None, None)    # (state, params, plant_outputs) of the last step
        self._sense_reset()

    def _sense_reset(self):
        self._cmd_q = ()    # sensing: the commands not applied yet, oldest first
        self._meas_q = ()   # sensing: the measurements not published yet, oldest first
        self._est = None    # sensing: the speed estimator's state (estimate_velocity)
        self._pub = None    # sensing: the published measurement (plant_outputs's 7)

    def _use_core(self, core):
        # the step function of this instance: the compiled core's, or the Python: the flat
        # step fmu_src.runtime.pyfast generates from plant_step for the step's parameters, h and n
        # (bound to _plant_step once made), plant_step itself if that fails (logged)
        self._plant_step = core.plant_step if core is not None else plant_step
        # the outputs of a new state: the readable plant_outputs beside the compiled core
        # (cheaper than a ctypes call), the generated one on the Python path
        self._plant_outputs = plant_outputs
        if core is None:
            self._use_generated({"plant_step": "_plant_step",
                                 "plant_outputs": "_plant_outputs"}, "plant_step")
        # the core's C function itself, called on this instance's buffer: the state of the
        # last step is read from where the step wrote it (no packing per step); the
        # CCore method above stays the path that raises the core's exceptions
        self._step_fn = (core.function("golfrig_ccore_plant_step") if core is not None
                         else None)
        self._buf = (ctypes.c_double * 9)()  # x[0:4], lag[4:6], applied[6:9]
        self._buf_x = self._buf_lag = None   # the committed x and lag the buffer holds
        self._tau = (ctypes.c_double(), ctypes.c_double())
        self._step_args = self._step_plan = None
        self._bind_direct(core)

    def _bind_direct(self, core):
        """The direct step on the shim's I/O block: with the compiled core
        :meth:`_step_direct` (the core's ``golfrig_ccore_plant_step_direct``), with the
        Python maths :meth:`_step_direct_py`; none without the block (every step through
        :meth:`_step`)."""
        if getattr(self, "_live", False):  # the committed state back from the old buffer
            self._pull_state()
        fn = (core.function("golfrig_ccore_plant_step_direct")
              if core is not None and self._io is not None else None)
        self._direct_fn = fn
        self._direct = PlantDirect()
        self._direct_ref = ctypes.byref(self._direct)
        self._direct_p = None   # the packed parameters the direct step reads
        self._direct_plan = None  # the step plan it was armed with (None: not armed)
        self._live = False  # True: the committed state is in _direct.s[cur], not _x...
        self._direct_step = self._step_direct if fn is not None else None
        if self._io is not None:
            self._io_views()
            if core is None:
                self._direct_step = self._step_direct_py
        if fn is not None:
            self._direct.tau = ctypes.addressof(self._io[3])
            self._direct.out = ctypes.addressof(self._io[4])

    def _arm_direct(self, plan):
        """After a step committed here: the direct step may take the next one (the same
        plan: step size and parameters), from the state just committed."""
        if self._io_names != ("tau1", "tau2"):
            return
        if self._direct_fn is None:  # the Python direct step: the state stays in _x ...
            self._direct_plan = plan
            return
        d = self._direct
        if self._direct_plan is not plan:
            _, p, n = plan
            self._direct_p = (ctypes.c_double * len(p))(*p)
            d.p = ctypes.addressof(self._direct_p)
            d.h, d.n = plan[0], n
        t1, t2, sat = self._applied
        d.s[d.cur][:] = (*self._x, *self._lag, t1, t2, 1.0 if sat else 0.0)
        self._direct_plan = plan

    def _step_direct(self, current_time, step_size):
        """One step in one C call (issue 13): the core's step, outputs and bound check,
        reading the commands from the shim's I/O block and writing the outputs there; the
        new state is committed here by flipping the buffer the core reads next. Only
        while armed (:meth:`_arm_direct`) with this step size's plan; False, nothing
        changed, when not armed or when the core declines the step (raised, beyond the
        physical bounds): the glue then takes :meth:`_step`, which raises or reports."""
        plan = self._cache.get("step")
        if plan is None or plan is not self._direct_plan or plan[0] != step_size \
                or self._direct_fn(self._direct_ref):
            return False
        o = self._io_out
        o[5] = math.hypot(o[6], o[5])  # Python's |v| from (vx, vy), as plant_outputs
        self._direct.cur ^= 1  # commit
        self._live = True
        self._n_steps += 1
        self._time = current_time + step_size
        self._out = self._out_error = None
        self._io_flags[_VALID] = 1
        return True

    def _step_direct_py(self, current_time, step_size):
        """The Python maths' step on the shim's I/O block (issue 13), the counterpart of
        :meth:`_step_direct`: the commands straight from the block, the generated step
        and outputs (:mod:`fmu_src.runtime.pyfast`), the physical-bound check, the outputs
        straight into the block and the step committed, without the glue's general
        path. Only while armed (:meth:`_arm_direct`) with this step size's plan; False,
        nothing changed, in every other case (not armed, the maths raised, a state
        beyond the bounds, an output not finite): the glue then takes :meth:`_step`,
        which computes the same step again and raises or reports as always."""
        plan = self._cache.get("step")
        if plan is None or plan is not self._direct_plan or plan[0] != step_size:
            return False
        flags = self._io_flags
        dirty = flags[_DIRTY]
        if dirty:  # the commands the shim stored (as _io_sync takes them)
            i = self._io_in
            tau1, tau2 = i[0], i[1]
        else:
            tau1, tau2 = self._values["tau1"], self._values["tau2"]
        _, p, n = plan
        try:
            x, lag, applied = self._plant_step(self._x, self._lag, tau1, tau2, p, step_size, n)
            out = self._plant_outputs(x, p)
        except Exception:  # noqa: BLE001 - the general step raises it again and reports
            return False
        t1, t2, sat = applied
        # the general step's bounds and its publication's finiteness in one test (false
        # for NaN too; a finite sum that overflows only sends the step the general way)
        if not (abs(x[2]) <= DTHETA_MAX and abs(x[3]) <= DTHETA_MAX
                and abs(out[4]) <= TAU_ST_MAX
                and math.isfinite(x[0] + x[1] + sum(out) + t1 + t2)):
            return False
        if dirty:
            flags[_DIRTY] = 0
            values = self._values
            values["tau1"], values["tau2"] = tau1, tau2
            self._fresh = True
        self._x, self._applied, self._lag = x, applied, lag
        self._post = (x, p, out)
        self._n_steps += 1
        self._time = current_time + step_size
        self._out = self._out_error = None  # a read here computes them again from _post
        o = self._io_out
        o[0], o[1], o[2], o[3], o[4], o[5], o[6] = out
        o[7], o[8], o[9] = t1, t2, 1.0 if sat else 0.0
        flags[_VALID] = 1
        return True

    def _pull_state(self):
        """``_x``, ``_lag``, ``_applied`` from the direct step's buffer, if it holds the
        committed state (they are read only outside the per-step path)."""
        if self._live:
            d = self._direct
            s = d.s[d.cur][:]
            self._x, self._lag = (s[0], s[1], s[2], s[3]), (s[4], s[5])
            self._applied = (s[6], s[7], s[8] != 0.0)
            self._live = False

    def _state_restored(self):
        # set from a saved state: the direct step is armed again by the next step here
        self._live = False
        self._direct_plan = None

    def _initialize(self):
        self._state_restored()
        p = self.params(PlantParams)
        x = tuple(getattr(self.params(PlantSetup), n) for n in _START)
        ell = math.sqrt(max(pseudo_length_sq(x[1], p), 0.0))
        if ell < L_START_MIN:
            raise ValueError(
                f"start posture: pseudo-link length l = {ell!r} m < {L_START_MIN!r} m with "
                f"l1 = {p.l1!r} m, l2 = {p.l2!r} m, theta2_0 = {x[1]!r} rad (l1 = l2 and "
                f"theta2_0 = ±pi put the club head on the shoulder, where the pseudo link has "
                f"no direction); change theta2_0 or make l1 != l2")
        problem = physical_bound_violation(x, stop_torque(x[1], x[3], p))
        if problem:
            raise ValueError(f"start posture theta2_0 = {x[1]!r} rad, dtheta2_0 = {x[3]!r} "
                             f"rad/s: {problem}; start closer to the free range "
                             f"[{p.cw_theta_lim!r}, {p.ccw_theta_lim!r}] rad")
        self._x = x
        self._applied = (0.0, 0.0, False)
        self._lag = (0.0, 0.0)
        self._sense_reset()

    def _step(self, current_time, step_size):
        # (h, parameters, substeps) of the last step: one lookup per step; the glue clears
        # its cache whenever a parameter (or the FMU state) is set
        plan = self._cache.get("step")
        if plan is None or plan[0] != step_size:
            p = self.params(PlantParams)
            n = substeps(step_size, self.params(PlantSetup).h_int_max)
            if n > MAX_SUBSTEPS:
                raise ValueError(f"step size h = {step_size!r} s needs {n} RK4 substeps of "
                                 f"h_int_max; the limit is {MAX_SUBSTEPS}")
            self._cache["sense"] = _sensing(p, step_size)  # (raises for a partial step)
            plan = self._cache["step"] = (step_size, p, n)
        if self._live:
            self._pull_state()
        _, p, n = plan
        values = self._values
        sense = self._cache.get("sense")
        tau1, tau2 = values["tau1"], values["tau2"]
        if sense is not None:
            if self._est is None:
                self._sense_start(p)
            cmd_q = _fit(self._cmd_q, sense[0], (0.0, 0.0))
            if cmd_q:  # the command of n_c steps ago; this one waits
                (tau1, tau2), cmd_q = cmd_q[0], cmd_q[1:] + ((tau1, tau2),)
        fn = self._step_fn
        if fn is not None:
            buf = self._buf
            if self._buf_x is not self._x or self._buf_lag is not self._lag:
                buf[0], buf[1], buf[2], buf[3] = self._x  # a restored or initial state
                buf[4], buf[5] = self._lag
            args = self._step_args
            if self._step_plan is not plan:  # x and lag are read before out is written
                # the exception text is not read here (a refusal is raised again by the
                # CCore method below), so small buffers: Python's own allocator, not the
                # C heap (plain pythonfmu corrupts it at exit: native/golfrig_shim.c, gr_at_exit)
                args = self._step_args = (
                    buf, ctypes.byref(buf, 32), *self._tau, (ctypes.c_double * len(p))(*p),
                    ctypes.c_double(step_size), ctypes.c_double(n), buf,
                    ctypes.create_string_buffer(128), ctypes.create_string_buffer(128),
                    ctypes.c_size_t(128))
                self._step_plan = plan
            self._tau[0].value, self._tau[1].value = tau1, tau2
            if fn(*args):  # refused (buffer untouched): raise the core's exception
                self._plant_step(self._x, self._lag, tau1, tau2, p, step_size, n)
                raise RuntimeError("the compiled plant step refused a step its Python "
                                   "wrapper accepts")
            o = buf[:9]
            self._buf_x = None  # the buffer holds this step now, committed or not
            x, lag, applied = (o[0], o[1], o[2], o[3]), (o[4], o[5]), (o[6], o[7],
                                                                        o[8] != 0.0)
        else:
            x, lag, applied = self._plant_step(self._x, self._lag, tau1, tau2, p, step_size,
                                               n)
        th1, th2, dth1, dth2 = x
        out = None  # the outputs of the new state, with its stop torque (checked here)
        ok = abs(dth1) <= DTHETA_MAX and abs(dth2) <= DTHETA_MAX and math.isfinite(th1 + th2)
        if ok:  # (false for NaN too)
            try:
                out = self._plant_outputs(x, p)
            except Exception:  # noqa: BLE001 - reported where the outputs are read
                pass
        tau_st = out[4] if out is not None else stop_torque(th2, dth2, p)
        if not (ok and abs(tau_st) <= TAU_ST_MAX):
            self.check_finite(_STATE, x, _STATE_UNITS)
            raise ValueError(f"the step from theta2 = {self._x[1]!r} rad, dtheta2 = "
                             f"{self._x[3]!r} rad/s left the physical bounds: "
                             f"{physical_bound_violation(x, tau_st)}; the step was not "
                             f"committed")
        self._x, self._applied, self._lag = x, applied, lag
        self._buf_x, self._buf_lag = x, lag  # what the buffer holds after a direct step
        self._post = (x, p, out)  # the outputs of this state with these parameters
        if sense is not None:
            self._cmd_q = cmd_q
            self._sense(out, p, step_size, sense)
        elif self._direct_step is not None:
            self._arm_direct(plan)

    def _sense_start(self, p):
        """The sensing's start: the estimator at the committed state's encoder angles and
        exact speeds, the published measurement that state's, no command waiting."""
        out = self._plant_outputs(self._x, p)
        self._est = (out[0], out[1], out[2], out[3])
        self._pub = out
        self._cmd_q = self._meas_q = ()

    def _sense(self, out, p, h, sense):
        """The measurement of the step just committed (``out``: its plant_outputs): the
        speeds estimated, then published ``n_s`` steps later."""
        _, n_s, estimate = sense
        if estimate:
            self._est = est = estimate_velocity(self._est, out[0], out[1], h, p)
            out = (out[0], out[1], est[2], est[3]) + out[4:]
        q = _fit(self._meas_q, n_s, self._pub)
        if q:
            out, q = q[0], q[1:] + (out,)
        self._meas_q, self._pub = q, out

    def _check_state_attrs(self, attrs):
        x, applied = attrs["_x"], attrs["_applied"]
        if x is not None and not (isinstance(x, tuple) and len(x) == 4 and all(
                isinstance(v, float) and math.isfinite(v) for v in x)):
            return f"_x = {x!r} is not None or 4 finite floats (theta1, theta2, dtheta1, dtheta2)"
        if not (isinstance(applied, tuple) and len(applied) == 3
                and all(isinstance(v, float) for v in applied[:2])
                and isinstance(applied[2], bool)):
            return f"_applied = {applied!r} is not (tau1 [N.m], tau2 [N.m], saturated)"
        lag = attrs["_lag"]
        if not (isinstance(lag, tuple) and len(lag) == 2 and all(
                isinstance(v, float) and math.isfinite(v) for v in lag)):
            return f"_lag = {lag!r} is not 2 finite floats (lagged tau1, tau2 [N.m])"
        for name, size in (("_cmd_q", 2), ("_meas_q", 7)):
            q = attrs[name]
            if not (isinstance(q, tuple) and all(
                    isinstance(e, tuple) and len(e) == size for e in q)):
                return f"{name} = {q!r} is not a tuple of {size}-tuples"
        for name, size in (("_est", 4), ("_pub", 7)):
            v = attrs[name]
            if v is not None and not (isinstance(v, tuple) and len(v) == size):
                return f"{name} = {v!r} is not None or a {size}-tuple"
        return None

    def _compute_outputs(self):
        if self._live:
            self._pull_state()
        plan = self._cache.get("step")  # its parameter set is params(PlantParams) until a
        p = plan[1] if plan is not None else self.params(PlantParams)  # parameter is set
        x = self._x if self._x is not None else tuple(
            getattr(self.params(PlantSetup), n) for n in _START)
        if self._pub is not None and _sensing(p, None) is not None:
            return self._pub + self._applied  # the sensing's published measurement
        state, sp, out = self._post
        if state is not x or sp is not p or out is None:  # a restored or initial state, or
            # a parameter set since the step (the glue rebuilds the parameter set then)
            out = self._plant_outputs(x, p)
        # a tuple in PLANT_OUTPUTS order (no mapping built per step)
        return out + self._applied


def _sensing(p, h):
    """``(n_c, n_s, estimate)``: the command and sensor delays in steps of ``h`` and whether
    the speeds are estimated; ``None`` when the plant senses ideally (``h`` None: only
    whether it does, the delays unresolved)."""
    if p.command_delay <= 0.0 and p.sensor_delay <= 0.0 and p.velocity_estimate < 0.5:
        return None
    if h is None:
        return (0, 0, p.velocity_estimate >= 0.5)
    return (delay_steps(p.command_delay, h, "command_delay"),
            delay_steps(p.sensor_delay, h, "sensor_delay"), p.velocity_estimate >= 0.5)


def _fit(q, n, fill):
    """The FIFO ``q`` at length ``n``: the oldest dropped, or ``fill`` prepended (the step
    size changed)."""
    if len(q) > n:
        return q[len(q) - n:]
    return (fill,) * (n - len(q)) + q
