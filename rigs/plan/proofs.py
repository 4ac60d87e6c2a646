"""The oracle's proofs the robust planner knows (issue 21): corner robots no plan can take
to the asked speed, solved once by the optimal-control oracle and written down here.

An oracle solve (:mod:`rigs.limits`, ``golfrig limits``) takes 50-100 s, so the planner
(~2 s) cannot ask it about its 20 corner robots; yet a corner that no swing can hold is
no failure of a plan, and counting it lets it decide the search alone (the heavy robot's
all-high club corner: no swing exceeds 24.55 m/s and the law's plans fall 28-30 % short,
so the shortfall sum trades every other corner's margin for a few tenths of a m/s
there). :data:`PROOFS` lists converged
oracle optima; :func:`proven_for` returns, for the corners of a search, the v_max of each
that matches a proof exactly (every plant parameter, the finish angle and the two
requirements the optimum depends on: the stop limit and the finish deadline), and
:func:`rigs.plan.robust.judge_corners` leaves out those below the asked speed
(:func:`rigs.plan.robust.infeasible_corners`). v_max does not depend on the asked speed.

Reproduce a row: ``golfrig limits --variant <variant> --param NAME=VALUE ... --json``
(``v_max``; exit 3 at ``--v-x`` above it); ``benchmarks/robustness_table.py --oracle`` asks
the oracle about the table's rows. A row is added only from a converged solve
(``Solve_Succeeded``); a corner without a proof is judged like any other.
"""

from __future__ import annotations

import math

from fmu_src.model.params import plant_params

#: Converged oracle optima: ``(variant, {parameter: value}, theta_f [rad], stop limit
#: [N.m], finish deadline [s], v_max [m/s], binding constraints)`` on the default
#: requirements (rigs.verify.requirements.DEFAULT_SPEC), measured with ``golfrig limits``
#: (80 + 60 intervals, 12 substeps).
PROOFS = (
    # the heavy robot's all-high club corner of the default set (m2, lc2, I2 x1.2):
    # 83 s, impact at 2.10 s, replayed on fmu_src's plant at 24.54 m/s
    ("heavy", {"m2": 1.026, "lc2": 0.5364, "I2": 0.03324}, 4.1061, 50.0, 3.5, 24.551,
     ("tau1_max", "tau2_max", "theta1_min", "stop_peak")),
)


def _same(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def proven_for(corners, theta_f: float, spec) -> dict:
    """``{corner name: v_max [m/s]}`` for each :class:`rigs.plan.robust.Corner` of
    ``corners`` that a row of :data:`PROOFS` matches (every plant parameter, ``theta_f``,
    ``spec``'s stop limit on that robot and its finish deadline ``settle_by -
    settle_margin``)."""
    out = {}
    for variant, params, th_f, stop, deadline, v_max, _ in PROOFS:
        robot = plant_params(variant=variant, **params)
        for c in corners:
            if (_same(th_f, theta_f) and _same(stop, spec.stop_limit(c.robot))
                    and _same(deadline, spec.settle_by - spec.settle_margin)
                    and all(_same(x, y) for x, y in zip(c.robot, robot))):
                out[c.name] = v_max
    return out
