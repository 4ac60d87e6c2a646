"""What the plan searches share (:mod:`rigs.plan.planner`, :mod:`rigs.plan.stop_style`,
:mod:`rigs.plan.knob_search`): a candidate's sampled run, its run with ``E_margin`` solved
first, and the bounded Nelder-Mead polish from the best grid point."""

from __future__ import annotations

import numpy as np

from rigs.plan.reference import SimulationError, simulate_sampled


def sampled(pc, pm, setup, h, t_end):
    """The sampled reference of ``pc`` on ``pm`` (:func:`rigs.plan.reference.simulate_sampled`)
    or, where it diverges, its rows up to there: a search judges a diverged candidate on
    what it ran, it does not stop."""
    try:
        return simulate_sampled(pc, pm, setup, h=h, t_end=t_end)
    except SimulationError as e:
        return e.partial


def solved_run(c, pm, setup, solve_margin, h, t_end):
    """``(c, data, runs)``: the candidate ``c`` with its ``E_margin`` solved by
    ``solve_margin(c, pm, setup, h=h)`` (:func:`rigs.plan.planner.plan_energy_margin`), its
    :func:`sampled` run and the runs both cost (the solver's iterations plus this one)."""
    r = solve_margin(c, pm, setup, h=h)
    c = c._replace(E_margin=r.E_margin)
    return c, sampled(c, pm, setup, h, t_end), r.iterations + 1


def polish(cost, x0, lo, hi, steps, *, maxfev, tol):
    """scipy's bounded Nelder-Mead on ``cost`` from ``x0`` within ``[lo, hi]``, at most
    ``maxfev`` evaluations, ``xatol = fatol = tol``. The first simplex: ``x0`` and ``x0``
    moved by ``steps[i]`` along each knob ``i``, backwards where forwards leaves the
    bounds. The caller keeps its best in ``cost``; the optimizer's result is returned."""
    from scipy.optimize import minimize  # scipy's import is slow: only a search pays it

    simplex = [x0]
    for i, s in enumerate(steps):
        step = np.zeros(len(x0))
        step[i] = s if x0[i] + s <= hi[i] else -s
        simplex.append(x0 + step)
    return minimize(cost, x0, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                    options=dict(initial_simplex=np.array(simplex), maxfev=maxfev,
                                 xatol=tol, fatol=tol))
