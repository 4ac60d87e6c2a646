"""Which constraints bind at the oracle's optimum, by the requirement names of the rig.

A constraint binds when the optimum sits on it, within a tolerance of a part in 10^4 of
the limit (or 1e-4 rad, 1 ms): the solution touches the torque limit, the shoulder's range
end, the stop-peak limit, the slew limit, the latest impact time or the finish deadline.
Each name comes with the phases where it binds ("before impact", "finish").

========================  ==============================================================
name                      the optimum touches
========================  ==============================================================
``tau1_max``/``tau2_max`` |tau_i| = tau_i_max (the requirement ``torque_limits``)
``tau1_rate``/``tau2_rate``  |dtau_i/dt| = tau_i_rate_max (``slew``)
``theta1_min``/``_max``   an end of the shoulder range (``shoulder_range``)
``stop_peak``             |tau_st| = stop_peak_max (``stop_peak``)
``t_impact_max``          the latest impact time of the grid (a bound of the transcription)
``settle_by``             the finish deadline settle_by - settle_margin (``finish``)
========================  ==============================================================
"""

from __future__ import annotations

import numpy as np

REL = 1e-4      # 1, share of a limit counted as touching it
ANGLE = 1e-4    # rad, distance to the shoulder's range end counted as touching it
TIME = 1e-3     # s, distance to a time bound counted as touching it


def _phases(mask_pre: bool, mask_post: bool) -> list:
    return [n for n, on in (("before impact", mask_pre), ("finish", mask_post)) if on]


def binding_constraints(problem, opt) -> tuple[list, dict]:
    """``(names, {name: phases})`` of the constraints that bind at ``opt`` (an
    :class:`rigs.limits.problem.Optimum` of ``problem``, a
    :class:`rigs.limits.problem.SwingProblem`)."""
    m, g, spec = problem.model, problem.grid, problem.spec
    n = len(opt.time) - 1
    dts = problem.durations(opt.t_impact, (opt.t_settled or opt.t_impact) - opt.t_impact)
    _, path = problem.interval().map(n)(opt.x[:-1].T, opt.u[:-1].T, opt.u[1:].T, dts)
    n_sig = len(m.path_limits)
    path = np.asarray(path).reshape((n_sig, g.substeps, n), order="F")  # signal, sub, iv
    pre_iv = np.arange(n) < g.n_pre
    pre_node = np.arange(n + 1) <= g.n_pre
    found = {}

    def mark(name, hit, pre):
        where = _phases(bool(np.any(hit & pre)), bool(np.any(hit & ~pre)))
        if where:
            found.setdefault(name, [])
            found[name] += [w for w in where if w not in found[name]]

    for i, name in enumerate(m.u_names):
        mark(f"{name}_max", np.abs(opt.u[:, i]) >= m.u_max[i] * (1.0 - REL), pre_node)
        rate = np.abs(np.diff(opt.u[:, i])) / np.maximum(dts, 1e-12)
        mark(f"{name}_rate", rate >= m.rate_max[i] * (1.0 - REL), pre_iv)
    for i, (lo_name, hi_name, lo, hi) in enumerate(m.path_limits):
        tol_lo = ANGLE if lo_name.startswith("th") else REL * abs(lo)
        tol_hi = ANGLE if hi_name.startswith("th") else REL * abs(hi)
        mark(lo_name, np.any(path[i] <= lo + tol_lo, axis=0), pre_iv)
        mark(hi_name, np.any(path[i] >= hi - tol_hi, axis=0), pre_iv)
    if opt.t_impact >= g.t_impact_max - TIME:
        found["t_impact_max"] = ["before impact"]
    if opt.finish and opt.t_settled >= spec.settle_by - spec.settle_margin - TIME:
        found["settle_by"] = ["finish"]
    return list(found), found
