"""Corner robots of the drive (issue 21 item 1): the motor lag and the command delay.

The uncertainty set names two things the sampled reference
(:func:`rigs.plan.reference.simulate_sampled`) does not model: it steps ideal motors, and a
command acts over its own step (or the plan's declared :mod:`rigs.plan.timing`). A robot
whose torque loop lags (``motor_lag`` T, ``T dtau/dt = tau_cmd - tau``) or whose fieldbus
hands the command over one cycle late (``command_delay``) is what a real drive is, and the
issue's default set holds both: T x0.5 .. x2 (0 .. 4 ms on a model without lag) and one
macro step of command delay. :func:`drive_corners` makes their corners, each at one end of
its range with everything else at the model's values (one at a time), and
:func:`run_drive_corner` swings a plan on one:

* the **motor lag** on the batch core (:func:`rigs.cosim.batch.run_batch`), whose semantics
  are the FMU path's (the lag as the plant FMU integrates it: exactly per substep, the
  joints under its mean torque) and which equals the sampled reference bit for bit where
  the two coincide (no lag: docs/throughput.md);
* the **command delay** in whole macro steps (its seconds rounded up: at least one step),
  on top of the periods the plan was made for (``setup.delay`` of a
  :class:`rigs.plan.timing.TimedSetup`, else 0): one period in all on the batch core's
  Jacobi loop (the master's Jacobi coupling is exactly a one-period command delay,
  :mod:`rigs.plan.timing`), more on :func:`rigs.plan.timing.simulate_delayed`. A lag
  corner under a plan timed for two or more periods runs there too, whose motors are
  ideal: that corner is then judged on its delay alone (the docstring of
  :func:`run_drive_corner` says so; no default plan is timed so).

Measured on the default plans before these corners existed (``golfrig swing --param
motor_lag=0.004 --model-param motor_lag=0``; the batch core with the Jacobi loop): the
light club's 27 m/s plan gives +0.66 % at a 4 ms lag and +0.15 % one step late; the heavy
club's -1.55 % and -0.20 %, and leaves the shoulder range by 6.9 deg and 0.5 deg.
"""

from __future__ import annotations

import math

import numpy as np

from rigs.cosim.results import DTYPE

#: The uncertain parameters whose corners this module makes (the others: the sampled
#: reference's, :func:`rigs.plan.robust.corner_robots`).
DRIVE = ("motor_lag", "command_delay")


def periods_of(delay: float, h: float) -> int:
    """A command delay [s] in whole macro steps of ``h`` [s], rounded up (0 for none)."""
    return 0 if delay <= 0.0 else max(1, math.ceil(delay / h - 1e-9))


def drive_corners(model, uncertainty) -> list[tuple[str, object, float]]:
    """``[(name, robot, command delay [s])]``: the drive corners of ``uncertainty`` around
    the model ``model`` (PlantParams), each end of a range that differs from the model's
    value, in the set's order (module docstring)."""
    from rigs.robots.uncertainty import robot_at

    out = []
    for u in uncertainty:
        if u.name not in DRIVE:
            continue
        for v in u.bounds(model):
            p = getattr(model, u.name)
            if v == p:
                continue
            if u.name == "motor_lag":
                name = (f"motor_lag {1e3 * v:g} ms" if p == 0.0
                        else f"motor_lag x{v / p:.3g}")
                out.append((name, robot_at(model, {"motor_lag": v}), 0.0))
            elif v > p:  # the model's own delay the plan already has (its timing)
                out.append((f"command delay +{1e3 * (v - p):g} ms", model, v - p))
    return out


def run_drive_corner(pc, model, setup, robot, delay: float, h: float, t_end: float, *,
                     to_impact: bool = False):
    """The rows of the controller ``pc`` with model ``model`` on the drive corner ``robot``
    with ``delay`` [s] of command delay on top of the plan's timing (module docstring), to
    ``t_end`` (``to_impact``: only up to the row where theta crosses 0 upward, as
    :func:`rigs.plan.reference.impact_speed`'s run); a run that fails or diverges gives
    the rows it ran (a search judges what ran). A lag corner under a plan timed for two
    or more periods in all runs with ideal motors (:func:`rigs.plan.timing.simulate_delayed`
    has no lag): judged on its delay."""
    from rigs.cosim.batch import BatchSwing, run_batch
    from rigs.plan.reference import CrossingStop, SimulationError
    from rigs.plan.timing import simulate_delayed

    n = int(getattr(setup, "delay", 0)) + periods_of(delay, h)
    if n <= 1:
        r = run_batch([BatchSwing(robot, pc, model, setup, t_end, h)],
                      coupling="jacobi" if n else "gauss-seidel", stop_at_impact=to_impact)[0]
        return r.data if r.data is not None else np.zeros(0, dtype=DTYPE)
    try:
        return simulate_delayed(pc, model, setup, n, h=h, t_end=t_end, plant=robot,
                                stop=CrossingStop("theta", 0.0, 0.0) if to_impact else None)
    except SimulationError as e:
        return e.partial


def drive_impact_vx(pc, model, setup, robot, delay: float, h: float, t_end: float) -> float:
    """Horizontal head speed at impact [m/s] of :func:`run_drive_corner`'s run (nan: no
    impact), for the speed sensitivities (:mod:`rigs.plan.sensitivity`)."""
    from rigs.verify.metrics import impact_vx

    return impact_vx(run_drive_corner(pc, model, setup, robot, delay, h, t_end,
                                      to_impact=True))
