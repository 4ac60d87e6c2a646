"""Monolithic references: the same ``fmu_src`` functions without FMI.

Two references (docs/style.md practice 8):

* :func:`simulate_sampled` has the co-simulation's exact timing — at t_k = t0 + k*h the
  controller evaluates the law on the plant state x_k, the plant saturates the command and
  holds it over [t_k, t_k + h) while its RK4 substeps advance the state. The master must
  agree with it to round-off: any gap is a wiring bug.
* :func:`simulate_continuous` evaluates the law continuously inside ``solve_ivp``
  (DOP853, tight tolerances) and restarts the integration at every switch of the law
  (theta crossing 0): the gap to it is the coupling error of the macro step.

Both return a :mod:`rigs.results` structured array.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from fmu_src.control import ControlOutput, control_law, polynomial
from fmu_src.dynamics import rhs, saturate
from fmu_src.integrate import rk4, substeps
from fmu_src.kinematics import club_head
from fmu_src.stops import stop_energy, stop_torque

from .results import DTYPE, step_count, to_array

#: the fields of control_law's result simulate_sampled unpacks by position, in its order
_LAW_FIELDS = ("tau1", "tau2", "theta", "dtheta", "E", "E_star", "phase", "comp_active",
               "tau2_over")
if ControlOutput._fields[:len(_LAW_FIELDS)] != _LAW_FIELDS:
    raise ImportError(f"ControlOutput {ControlOutput._fields} does not start with "
                      f"{_LAW_FIELDS}, the order rigs.reference.simulate_sampled unpacks")


class SimulationError(RuntimeError):
    """A reference run stopped early; ``partial`` holds the rows computed so far."""

    def __init__(self, msg, partial):
        super().__init__(msg)
        self.partial = partial


def record(t, x, out, t1, t2, pp) -> tuple:
    """One result row (see :data:`rigs.results.COLUMNS`) from state ``x``, controller
    output ``out`` and applied torques ``t1, t2`` on the true plant ``pp``."""
    th1, th2, dth1, dth2 = x
    _, _, vx, vy = club_head(th1, th2, dth1, dth2, pp)
    return (t, th1, th2, dth1, dth2, out.tau1, out.tau2, t1, t2,
            stop_torque(th2, dth2, pp), out.theta, out.dtheta, out.E, out.E_star,
            stop_energy(th2, pp), out.phase, out.comp_active, out.tau2_over,
            math.hypot(vx, vy), vx)


def start_state(setup):
    """Initial state (theta1, theta2, dtheta1, dtheta2) of a :class:`PlantSetup`."""
    return (setup.theta1_0, setup.theta2_0, setup.dtheta1_0, setup.dtheta2_0)


def simulate_sampled(pc, pm, setup, *, h=1e-3, t_end=6.0, t0=0.0, x0=None, plant=None,
                     progress=None, stop=None) -> np.ndarray:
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
                                   :data:`rigs.results.NAMES` order); True ends the run
                                   there, with that row the last (e.g. the planner, once
                                   the impact it looks for is in the table). The rows are
                                   those of the full run, bit for bit.

    Raises
    ------
    SimulationError
        when the state stops being finite; ``.partial`` has the rows up to then.

    Speed (the planner runs this dozens of times per plan): the loop binds every function
    it calls once, unpacks the law's result instead of reading its fields by name, checks
    finiteness with one sum, and builds the table with one float conversion of all rows;
    each row is the same tuple :func:`record` makes, so the result is the same bit for bit.
    """
    pp = pm if plant is None else plant
    n_steps = step_count(t0, t_end, h)
    nsub = substeps(h, setup.h_int_max)
    poly = polynomial(pc, pm)
    x = start_state(setup) if x0 is None else tuple(x0)
    rows = []
    append = rows.append
    law, sat, step, head, st_torque, st_energy = (control_law, saturate, rk4, club_head,
                                                  stop_torque, stop_energy)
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
            raise SimulationError(f"state diverged in the step from t = {t:.6g} s: {exc}",
                                  to_array(rows)) from exc
        if not isfinite(x[0] + x[1] + x[2] + x[3]) and not all(map(isfinite, x)):
            raise SimulationError(f"state not finite at t = {t + h:.6g} s: {x}",
                                  to_array(rows))
        if progress is not None:
            progress(k + 1, n_steps)
    return _table(rows)


def _table(rows) -> np.ndarray:
    """:func:`rigs.results.to_array` of ``rows`` (tuples of floats and ints in
    :data:`rigs.results.NAMES` order, every column float64): one conversion of the whole
    list to a float array, viewed as the structured table; the same values bit for bit
    (a Python int or float becomes the same float64 either way)."""
    n = len(rows)
    if n == 0 or len(rows[0]) != len(DTYPE.names):
        return to_array(rows)
    return np.array(rows, dtype=np.float64).view(DTYPE).reshape(n)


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
