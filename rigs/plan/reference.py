"""Monolithic references: the same ``fmu_src`` functions without FMI.

Two references (docs/style.md practice 8):

* :func:`simulate_sampled` has the co-simulation's exact timing — at t_k = t0 + k*h the
  controller evaluates the law on the plant state x_k, the plant saturates the command and
  holds it over [t_k, t_k + h) while its RK4 substeps advance the state. The master must
  agree with it to round-off: any gap is a wiring bug.
* :func:`simulate_continuous` evaluates the law continuously inside ``solve_ivp``
  (DOP853, tight tolerances) and restarts the integration at every switch of the law
  (theta crossing 0): the gap to it is the coupling error of the macro step.

Both return a :mod:`rigs.cosim.results` structured array.

:func:`simulate_sampled` runs the whole loop on the compiled core (:mod:`fmu_src.runtime.ccore`,
one C call sequencing the C generated from the same functions) when one is available
(:func:`compiled_core`), else on the Python functions; the rows are the same bit for bit
(``tests/runtime/test_ccore_swing.py``). ``GOLFRIG_CCORE=off`` forces the Python functions.
"""

from __future__ import annotations

import math
import operator
from itertools import islice

import numpy as np

from fmu_src.model.control import ControlOutput, control_law, polynomial
from fmu_src.model.dynamics import rhs, saturate
from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.kinematics import club_head
from fmu_src.model.stops import stop_energy, stop_torque
from fmu_src.runtime import ccore as _ccore
from rigs.cosim.core import compiled_core
from rigs.cosim.results import DTYPE, NAMES, step_count, to_array
from rigs.verify.metrics import impact_vx

#: the fields of control_law's result simulate_sampled unpacks by position, in its order
_LAW_FIELDS = ("tau1", "tau2", "theta", "dtheta", "E", "E_star", "phase", "comp_active",
               "tau2_over")
if ControlOutput._fields[:len(_LAW_FIELDS)] != _LAW_FIELDS:
    raise ImportError(f"ControlOutput {ControlOutput._fields} does not start with "
                      f"{_LAW_FIELDS}, the order rigs.plan.reference.simulate_sampled unpacks")


if _ccore.CCore.ROW_NAMES != NAMES:
    raise ImportError(f"the compiled core's rows {_ccore.CCore.ROW_NAMES} are not the "
                      f"table's columns {NAMES} (native/golfrig_ccore.c)")


class SimulationError(RuntimeError):
    """A reference run stopped early; ``partial`` holds the rows computed so far."""

    def __init__(self, msg, partial):
        super().__init__(msg)
        self.partial = partial


def record(t, x, out, t1, t2, pp) -> tuple:
    """One result row (see :data:`rigs.cosim.results.COLUMNS`) from state ``x``, controller
    output ``out`` and applied torques ``t1, t2`` on the true plant ``pp``."""
    th1, th2, dth1, dth2 = x
    _, _, vx, vy = club_head(th1, th2, dth1, dth2, pp)
    return (t, th1, th2, dth1, dth2, out.tau1, out.tau2, t1, t2,
            stop_torque(th2, dth2, pp), out.theta, out.dtheta, out.E, out.E_star,
            stop_energy(th2, pp), out.phase, out.comp_active, out.tau2_over,
            math.hypot(vx, vy), vx)


class CrossingStop:
    """A ``stop`` hook for :func:`simulate_sampled` that the compiled run tests inside its C
    loop (no row goes to Python until the run ends): True on the first row where column
    ``name`` reaches ``level`` from below since the previous row asked (previous < level
    <= this row's), at a time > ``after`` [s]. The planner's impact is
    ``CrossingStop("theta")``: theta crossing 0 upward after the start. Called row by row
    by the Python loop (the oracle) with the same answers; after a compiled run ``last``
    is what calling it on every row asked would have left (the value of the last row
    asked). One per run (it keeps the last value)."""

    def __init__(self, name: str = "theta", level: float = 0.0, after: float = 0.0):
        if name not in NAMES:
            raise ValueError(f"CrossingStop column {name!r}: one of {', '.join(NAMES)}")
        self.name, self.level, self.after = name, float(level), float(after)
        self._i, self._t = NAMES.index(name), NAMES.index("time")
        self.last = None  # the value of the last row asked

    def __call__(self, row) -> bool:
        prev, self.last = self.last, row[self._i]
        return (prev is not None and prev < self.level <= self.last
                and row[self._t] > self.after)


def impact_speed(pc, pm, setup, h, t_end=2.5, plant=None) -> float:
    """Horizontal club-head speed at impact [m/s] of the sampled reference (nan: none): the
    controller ``pc`` with model ``pm`` on the robot ``plant`` (default: ``pm`` itself),
    the run stopped on the row where theta crosses 0 upward (:class:`CrossingStop`: the rows
    kept are the full run's, so the speed is the same bit for bit)."""
    try:
        d = simulate_sampled(pc, pm, setup, h=h, t_end=t_end, plant=plant,
                             stop=CrossingStop("theta", 0.0, 0.0))
    except SimulationError as e:
        d = e.partial
    return impact_vx(d)


def start_state(setup):
    """Initial state (theta1, theta2, dtheta1, dtheta2) of a :class:`PlantSetup`."""
    return (setup.theta1_0, setup.theta2_0, setup.dtheta1_0, setup.dtheta2_0)


def simulate_sampled(pc, pm, setup, *, h=1e-3, t_end=6.0, t0=0.0, x0=None, plant=None,
                     progress=None, stop=None, core="auto") -> np.ndarray:
    """Sampled monolithic reference with the co-simulation's timing.

    Parameters
    ----------
    pc : ControllerParams          controller gains and targets
    pm : PlantParams               the controller's model of the plant
    setup : PlantSetup             start state and integrator substep
    h : float [s]                  communication (macro) step
    t_end : float [s]              stop time
    x0 : tuple, optional           start state; default from ``setup``
    plant : PlantParams, optional  the true plant (default: ``pm``, a perfect model)
    progress : callable(k, n), optional
    stop : callable(row) -> bool, optional
                                   asked after each row (a tuple in
                                   :data:`rigs.cosim.results.NAMES` order); True ends the run
                                   there, with that row the last (e.g. the planner, once
                                   the impact it looks for is in the table). The rows are
                                   those of the full run, bit for bit.
    core : "auto", None, CCore or pyfast.Maths
                                   the law and the plant step on the compiled core:
                                   ``"auto"`` (default) :func:`compiled_core` if it loads,
                                   else the flat Python :mod:`fmu_src.runtime.pyfast` generates
                                   (a new :class:`fmu_src.runtime.pyfast.Maths`; pass one to keep
                                   its functions across runs); None the readable Python
                                   functions (the oracle); a :class:`fmu_src.runtime.ccore.CCore`
                                   (used by one run at a time): the whole loop in C. The
                                   same rows bit for bit either way.

    Raises
    ------
    SimulationError
        when the state stops being finite; ``.partial`` has the rows up to then.

    Speed (the planner runs this dozens of times per plan): on the compiled core the whole
    loop is one C call (:meth:`fmu_src.runtime.ccore.CCore.sampled`: the generated law with its
    hold, the row, the saturated RK4 step with the true plant's motor lag off -- the
    reference steps the ideal motors, as in Python -- and the finiteness check), in chunks
    of :data:`CHUNK` rows when ``stop`` or ``progress`` is given (each asked row by row
    after the chunk, in the order the Python loop asks them; the C steps past a stop are
    thrown away); only ``v_head`` is taken with Python's ``math.hypot`` (C's differs by an
    ulp at times). The rows a ``stop`` hook sees are then tuples of floats (``phase`` and
    the flags as 2.0, 1.0). A :class:`CrossingStop` (without ``progress``) is tested inside
    the C loop instead: one call, no row through Python (measured on the planner's
    impact runs: a plan 25-30 % faster than with the same test as a Python closure).
    The Python loop binds every function it calls once, unpacks the law's result instead
    of reading its fields by name, checks finiteness with one sum, and builds the table
    with one float conversion of all rows; each row is the same tuple :func:`record`
    makes; on a :class:`fmu_src.runtime.pyfast.Maths` it calls the law and the RK4 step generated
    flat for this run's parameters. Either way the table is the same bit for bit.

    A ``setup`` with a ``delay`` (:class:`rigs.plan.timing.TimedSetup`: a Jacobi master, a
    HIL link) runs its own loop with each command that many periods late.
    """
    if getattr(setup, "delay", 0):  # rigs.plan.timing.TimedSetup (issue 21 item 4)
        return setup.simulate(pc, pm, h=h, t_end=t_end, t0=t0, x0=x0, plant=plant,
                              progress=progress, stop=stop, core=core)
    if isinstance(core, str):
        if core != "auto":
            raise ValueError(f"core = {core!r}: 'auto', None, a CCore or a pyfast.Maths")
        core = compiled_core()[0]
        if core is None:  # imported here: its import parses fmu_src (~30 ms)
            from fmu_src.runtime.pyfast import Maths
            core = Maths()
    pp = pm if plant is None else plant
    n_steps = step_count(t0, t_end, h)
    nsub = substeps(h, setup.h_int_max)
    poly = polynomial(pc, pm)
    x = start_state(setup) if x0 is None else tuple(x0)
    if isinstance(core, _ccore.CCore):
        return _sampled_compiled(core, pc, pm, pp, poly, x, t0, h, n_steps, nsub, progress,
                                 stop)
    rows = []
    append = rows.append
    law, sat, step, head, st_torque, st_energy = (control_law, saturate, rk4, club_head,
                                                  stop_torque, stop_energy)
    if core is not None:  # a pyfast.Maths: the flat law and RK4 for these parameters
        law = core.function("control_values", pc=pc, pm=pm, poly=poly)
        step = core.function("rk4", p=pp, h=h, n=nsub)
    hypot, isfinite = math.hypot, math.isfinite
    prev = None  # the controller's state: its last command and the step since (fix 5)
    for k in range(n_steps + 1):
        t = t0 + k * h
        th1, th2, dth1, dth2 = x
        tau1, tau2, theta, dtheta, E, E_star, phase, comp, over = law(
            th1, th2, dth1, dth2, pc, pm, poly, prev)[:9]
        prev = (tau1, tau2, h)
        t1, t2, _ = sat(tau1, tau2, pp)
        _, _, vx, vy = head(th1, th2, dth1, dth2, pp)  # the row of record(), inline
        row = (t, th1, th2, dth1, dth2, tau1, tau2, t1, t2, st_torque(th2, dth2, pp),
               theta, dtheta, E, E_star, st_energy(th2, pp), phase, comp, over,
               hypot(vx, vy), vx)
        append(row)
        if k == n_steps or (stop is not None and stop(row)):
            break
        try:
            x = step(x, t1, t2, pp, h, nsub)
        except (ValueError, OverflowError) as exc:  # an RK4 stage left the finite floats
            raise SimulationError(_diverged(t, exc), to_array(rows)) from exc
        if not isfinite(x[0] + x[1] + x[2] + x[3]) and not all(map(isfinite, x)):
            raise SimulationError(_not_finite(t + h, x), to_array(rows))
        if progress is not None:
            progress(k + 1, n_steps)
    return to_array(rows)


#: rows per C call of the compiled sampled run when a ``stop`` hook or ``progress`` asks
#: row by row (the steps past a stop are wasted: a few hundred at ~1 us each)
CHUNK = 256


def _diverged(t, exc) -> str:
    return f"state diverged in the step from t = {t:.6g} s: {exc}"


def _not_finite(t, x) -> str:
    return f"state not finite at t = {t:.6g} s: {x}"


def _sampled_compiled(core, pc, pm, pp, poly, x, t0, h, n_steps, nsub, progress, stop):
    """:func:`simulate_sampled` on ``core``: the loop in C (:meth:`CCore.sampled`), the
    hooks asked row by row after each chunk, the same table and errors as the Python
    loop."""
    p_step = pp if pp.motor_lag == 0.0 else pp._replace(motor_lag=0.0)
    width, vy_col, vx_col = core.ROW, core.VY_COLUMN, NAMES.index("v_head_x")
    buf = np.empty((n_steps + 1, width), dtype=np.float64)
    in_c = (type(stop) is CrossingStop and progress is None and stop._i != vy_col)
    if in_c:  # the hook's test in the C loop, one call; Python sees the rows at the end
        state = core.sampled_state(x, stop._i, stop.level, stop.after, stop.last)
        crossing, stop = stop, None
    else:
        state = core.sampled_state(x)
    chunk = n_steps + 1 if stop is None and progress is None else CHUNK
    hypot = math.hypot
    k = 0
    while True:
        k1 = min(k + chunk, n_steps + 1)
        status, n, exc = core.sampled(pc, pm, pp, p_step, poly, t0, h, float(nsub), k, k1,
                                      n_steps, state, buf[k:k1])
        if in_c:  # the hook as if it had been asked every row the C asked
            crossing.last = state[2][4] if state[2][3] else None
        new = buf[k:k + n]
        # |v| with Python's hypot, from v_x and v_y (the C wrote v_y in its column)
        if stop is None and progress is None:
            new[:, vy_col] = list(map(hypot, new[:, vx_col].tolist(), new[:, vy_col].tolist()))
            cols = None
        else:
            cols = new.T.tolist()  # the chunk's columns as floats (rows: zip(*cols), lazily)
            cols[vy_col] = list(map(hypot, cols[vx_col], cols[vy_col]))
            new[:, vy_col] = cols[vy_col]
        # the rows to ask about: all but the run's last (the Python loop ends there unasked)
        asked = None if cols is None else (islice(zip(*cols), n - 1) if k + n > n_steps
                                           else zip(*cols))
        if stop is not None and progress is None:  # the first row it stops at (C-level scan)
            try:
                j = operator.indexOf(map(bool, map(stop, asked)), True)
            except ValueError:
                pass
            else:
                return _table_of(buf, k + j + 1)
        elif progress is not None:
            # the last row whose step went through (then progress is told of it)
            last_stepped = (k + n - 1 if status == 1 or (status == 0 and k + n - 1 < n_steps)
                            else k + n - 2)
            for j, row in enumerate(asked):
                if stop is not None and stop(row):
                    return _table_of(buf, k + j + 1)
                if k + j <= last_stepped:
                    progress(k + j + 1, n_steps)
        k += n
        if status == 0:
            if k > n_steps:
                return _table_of(buf, k)
            continue
        if status == 4:  # the C's stop test met on the last row written
            return _table_of(buf, k)
        if status == 1:  # the law of row k raised (as the Python loop's would)
            raise exc
        t = t0 + (k - 1) * h  # the row before the failed step
        if status == 2:
            if isinstance(exc, (ValueError, OverflowError)):
                raise SimulationError(_diverged(t, exc), _table_of(buf, k)) from exc
            raise exc
        raise SimulationError(_not_finite(t + h, tuple(state[0])), _table_of(buf, k))


def _table_of(buf, n) -> np.ndarray:
    """The first ``n`` rows of the float array ``buf`` as the structured table (a copy, so
    a short run does not keep the whole run's buffer)."""
    part = buf[:n]
    if n < len(buf):
        part = part.copy()
    return part.view(DTYPE).reshape(n)


def simulate_continuous(pc, pm, setup, *, t_end=6.0, rtol=1e-10, atol=1e-10, x0=None,
                        plant=None, max_step=1e-3, dt_out=1e-3) -> np.ndarray:
    """Continuous reference: the law evaluated inside ``solve_ivp`` (DOP853).

    The slew limits of planned mode (fix 5) bound the change between two communication
    points, a sampled notion: the continuous law has no previous command and uses the
    magnitude limits only.

    The law switches when theta crosses 0 (R7); integration restarts at each crossing so
    the integrator never steps over the switch. Output is sampled every ``dt_out`` [s].
    ``max_step`` [s] keeps the integrator from stepping over a stop contact.
    """
    from scipy.integrate import solve_ivp  # here: 0.35 s of import a planner never needs

    pp = pm if plant is None else plant
    poly = polynomial(pc, pm)

    def f(_t, y):
        out = control_law(y[0], y[1], y[2], y[3], pc, pm, poly)
        t1, t2, _ = saturate(out.tau1, out.tau2, pp)
        return rhs(y, t1, t2, pp)

    def crossing(_t, y):
        return control_law(y[0], y[1], y[2], y[3], pc, pm, poly).theta

    crossing.terminal = True
    n_out = step_count(0.0, t_end, dt_out)
    t_eval = [k * dt_out for k in range(n_out + 1)]
    y = list(start_state(setup) if x0 is None else x0)
    t, ts, ys = 0.0, [0.0], [list(y)]
    while t < t_end - 1e-12:
        sol = solve_ivp(f, (t, t_end), y, method="DOP853", rtol=rtol, atol=atol,
                        max_step=max_step, events=crossing, dense_output=True)
        if sol.status < 0:
            raise SimulationError(sol.message, None)
        t_new = float(sol.t[-1])
        for te in t_eval:
            if (t <= te < t_new) or (te == t_end and t_new >= t_end):
                if not ts or te > ts[-1]:
                    ts.append(te)
                    ys.append(sol.sol(te))
        y = list(sol.y[:, -1])
        # step a hair past the switch so the event does not fire again at once
        if sol.status == 1 and t_new < t_end:
            eps = 1e-9
            y = [yi + eps * fi for yi, fi in zip(y, f(t_new, y))]
            t_new += eps
        if t_new <= t:
            raise SimulationError(f"no progress at t = {t}", None)
        t = t_new
    rows = []
    for te, yv in zip(ts, ys):
        x = tuple(float(v) for v in yv)
        out = control_law(*x, pc, pm, poly)
        t1, t2, _ = saturate(out.tau1, out.tau2, pp)
        rows.append(record(te, x, out, t1, t2, pp))
    return to_array(rows)
