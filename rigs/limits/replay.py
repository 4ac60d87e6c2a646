"""The oracle's optimum replayed on fmu_src's own plant step, as the rig would run it.

The optimum's command profile (linear between the grid's nodes) is sampled at the middle
of each of the rig's macro steps ``h`` (1 ms; the ramp's mean over the step: sampled at the
step's start, the held profile lags by h/2 and the heavy club's replay fell 1.7 % short),
held per step and fed to :func:`fmu_src.model.integrate.plant_step`
(saturation, motor lag and RK4 substeps exactly as the plant FMU runs them). The replay's
impact speed against the optimum's says whether the transcription's grid resolves the
swing: a gap of more than a few tenths of a per cent means the grid is too coarse (the stiff
joint stop first), and ``golfrig limits`` reports the replayed v_x beside v_max. An open-loop
replay also drifts where the swing is sensitive (the whip through the stop), so
:func:`defects` measures the transcription alone: each interval integrated from its node
with ``solve_ivp`` (tight tolerances) on :func:`fmu_src.model.dynamics.rhs` under the
interval's own command ramp, against the next node.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from fmu_src.model.dynamics import rhs
from fmu_src.model.integrate import plant_step, substeps
from fmu_src.model.kinematics import club_head, pseudo_link
from fmu_src.model.params import plant_setup
from fmu_src.model.stops import stop_torque

#: Columns of :func:`replay`'s table.
COLUMNS = ("time", "theta1", "theta2", "dtheta1", "dtheta2", "tau1", "tau2", "tau_st",
           "theta", "dtheta", "v_head_x")


def command_at(opt, t: float) -> tuple[float, float]:
    """The optimum's command ``(tau1, tau2)`` [N.m] at time ``t`` [s] (linear between nodes)."""
    return (float(np.interp(t, opt.time, opt.u[:, 0])),
            float(np.interp(t, opt.time, opt.u[:, 1])))


def replay(opt, p, *, h: float = 1e-3, t_end: float | None = None, restart: bool = False):
    """Replay ``opt`` on plant ``p`` from its start state: ``(table, v_x at impact)``;
    ``table`` is a float array with :data:`COLUMNS`, the impact speed linearly interpolated
    at the first upward crossing of theta = 0 (NaN when there is none).

    ``restart``: the optimum's own swing instead of the open-loop run: in a step that
    holds a node of the grid, the state (and the motor lag) is taken from that node and
    advanced by the rest of the step. Open loop, a swing that ends held near upright
    drifts off its finish (the heavy club's: 0.12 rad short and still moving at the
    plan's end); restarted, the table ends at the optimum's resting finish and departs
    from the nodes by the transcription's defect only (:func:`defects`)."""
    t_end = opt.time[-1] if t_end is None else t_end
    n_sub = substeps(h, plant_setup().h_int_max)
    x, lag = tuple(float(v) for v in opt.x[0, :4]), (0.0, 0.0)
    rows, vx_hit = [], math.nan
    for k in range(int(round(t_end / h)) + 1):
        t = k * h
        c1, c2 = command_at(opt, t + 0.5 * h)  # the held value: the ramp's mean over the step
        theta, dtheta = pseudo_link(*x, p)
        vx = club_head(*x, p)[2]
        rows.append((t, *x, c1, c2, stop_torque(x[1], x[3], p), theta, dtheta, vx))
        if math.isnan(vx_hit) and k > 0 and rows[-2][8] < 0.0 <= theta and dtheta > 0.0:
            prev = rows[-2]
            w = -prev[8] / (theta - prev[8])
            vx_hit = prev[10] + w * (vx - prev[10])
        j = _last_node(opt.time, t, t + h) if restart else None
        if j is None:
            x, lag, _ = plant_step(x, lag, c1, c2, p, h, n_sub)
            continue
        x = tuple(float(v) for v in opt.x[j, :4])
        lag = (float(opt.x[j, 4]), float(opt.x[j, 5])) if opt.x.shape[1] > 4 else (0.0, 0.0)
        rest = t + h - float(opt.time[j])
        if rest > 1e-12:
            x, lag, _ = plant_step(x, lag, c1, c2, p, rest, max(1, math.ceil(n_sub * rest / h)))
    return np.array(rows), vx_hit


def _last_node(times, t0: float, t1: float):
    """Index of the last node time in ``(t0, t1]``, or None (the start node excluded)."""
    j = int(np.searchsorted(times, t1, side="right")) - 1
    return j if j > 0 and times[j] > t0 else None


def defects(opt, problem) -> dict:
    """Largest node defect of ``opt`` (an :class:`rigs.limits.problem.Optimum` of
    ``problem``): ``{"angle": rad, "speed": rad/s}`` over the robot's intervals, each
    integrated by ``solve_ivp`` (DOP853, rtol 1e-9) from its node under its command ramp.
    Without the motor lag only (``{}`` otherwise: the lag states are not in fmu_src's rhs)."""
    p = problem.model.p
    if problem.model.lag:
        return {}
    dts = problem.durations(opt.t_impact, (opt.t_settled or opt.t_impact) - opt.t_impact)
    worst_a = worst_w = 0.0
    for k, dt in enumerate(dts):
        u0, u1 = opt.u[k], opt.u[k + 1]

        def f(s, y, u0=u0, u1=u1, dt=dt):
            w = s / dt
            return rhs(tuple(y), *(u0 + (u1 - u0) * w), p)

        sol = solve_ivp(f, (0.0, dt), opt.x[k, :4], method="DOP853", rtol=1e-9, atol=1e-9)
        err = np.abs(sol.y[:, -1] - opt.x[k + 1, :4])
        worst_a, worst_w = max(worst_a, float(err[:2].max())), max(worst_w, float(err[2:].max()))
    return {"angle": worst_a, "speed": worst_w}
