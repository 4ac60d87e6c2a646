"""The robust optimal plan (issue 21, heavy club): one trajectory feasible for a set of robots.

``rigs.limits.plant.required_torques`` must be the exact inverse of ``accelerations`` (else
the robust constraint bounds the wrong torques); the robots come from the uncertainty set's
inertia, geometry and friction ranges only; and the robust constraint must do what it says
on a real solve: a coarse pre-impact problem (heavy club, 30 intervals x 2 substeps, a few
seconds) solved with and without a 30 % heavier club in the set. The full grid's numbers
through the FMUs (the issue's table at 27 m/s) are docs/limits.md's, from
``benchmarks/robustness_table.py --plan-style optimal``.
"""

from __future__ import annotations

import numpy as np
import pytest

ca = pytest.importorskip("casadi")  # the `limits` extra (pyproject.toml)

from fmu_src.model import dynamics, stops  # noqa: E402
from fmu_src.model.params import plant_params  # noqa: E402
from rigs.limits import plant as cp  # noqa: E402
from rigs.limits.optimal_style import (  # noqa: E402
    Headroom,
    binding_robots,
    costliest,
    robust_robots,
    tightened,
)
from rigs.limits.problem import Grid, SwingProblem  # noqa: E402
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY, uncertainty_set  # noqa: E402

HEAVY = plant_params(variant="heavy")
PRE = Grid(n_pre=30, n_post=0, substeps=2)


def test_required_torques_invert_the_accelerations():
    # tau -> ddq (accelerations) -> tau (required_torques) must give tau back to round-off,
    # on a plant with every optional term (dry friction, the stop's absorber) and inside
    # both stops
    p = plant_params(variant="heavy", tau_c1=0.8, tau_c2=0.3, tau_s1=1.5, tau_s2=0.2,
                     c_stop=0.4)
    s = ca.SX.sym("s", 6)
    dd = cp.accelerations(s[0], s[1], s[2], s[3], s[4], s[5], p)
    back = ca.Function("b", [s], [ca.vertcat(*cp.required_torques(s[0], s[1], s[2], s[3],
                                                                  dd[0], dd[1], p))])
    rng = np.random.default_rng(3)
    for row in np.column_stack([rng.uniform(-4, 4, 60), rng.uniform(-2.4, 2.4, 60),
                                rng.uniform(-40, 40, 60), rng.uniform(-60, 60, 60),
                                rng.uniform(-100, 100, 60), rng.uniform(-10, 10, 60)]):
        tau = np.asarray(back(row)).ravel()
        assert np.allclose(tau, row[4:], rtol=0, atol=1e-9 * (1 + np.abs(row[4:]))), row


def test_robots_are_the_axis_ends_of_the_physical_ranges():
    robots = robust_robots(HEAVY, DEFAULT_UNCERTAINTY)
    labels = [label for label, _ in robots]
    # m2, lc2, I2, d1, d2 at both ends; the motor lag and the command delay are the drive's
    # (no torque of the trajectory changes with them): not in the set
    assert sorted({lab.split("=")[0] for lab in labels}) == ["I2", "d1", "d2", "lc2", "m2"]
    assert len(robots) == 10
    for label, robot in robots:
        name, value = label.split("=")
        changed = [k for k in HEAVY._fields if getattr(robot, k) != getattr(HEAVY, k)]
        assert changed == [name] and getattr(robot, name) == pytest.approx(float(value))
    assert robust_robots(HEAVY, uncertainty_set(["none"], HEAVY)) == ()


@pytest.fixture(scope="module")
def solves():
    model, spec = tightened(HEAVY, Headroom())
    heavier = robust_robots(HEAVY, uncertainty_set(["none", "m2=1:1.3"], HEAVY))
    nominal = SwingProblem(model, theta_f=0.0, grid=PRE, spec=spec).solve()
    robust_problem = SwingProblem(model, theta_f=0.0, grid=PRE, spec=spec,
                                  others=[r for _, r in heavier])
    robust = robust_problem.solve(nominal.as_guess())
    return model, heavier, nominal, robust_problem, robust


def _need_share(model, robot, opt) -> float:
    """Largest |torque the robot needs| / limit at the nodes, from fmu_src's floats."""
    worst = 0.0
    for x, u in zip(opt.x, opt.u):
        dd = dynamics.accelerations(*x[:4], u[0], u[1], model.p)
        n1, n2 = dynamics.bias(*x[:4], robot)
        if dynamics.has_dry_friction(robot):
            f1, f2 = dynamics.dry_friction(x[2], x[3], robot)
            n1, n2 = n1 + f1, n2 + f2
        m11, m12, m22 = dynamics.mass_matrix(x[1], robot)
        st = stops.stop_torque(x[1], x[3], robot)
        need = (m11 * dd[0] + m12 * dd[1] + n1, m12 * dd[0] + m22 * dd[1] + n2 - st)
        worst = max(worst, *(abs(t) / lim for t, lim in zip(need, model.u_max)))
    return worst


def test_robust_swing_is_feasible_for_the_heavier_club(solves):
    model, heavier, nominal, problem, robust = solves
    assert nominal.converged and robust.converged, (nominal.status, robust.status)
    (label, robot), = heavier
    # the model's fastest swing asks more than the motors give of a 30 % heavier club (so
    # the constraint has work to do) ...
    assert _need_share(model, robot, nominal) > 1.02
    # ... the robust swing keeps that club's torques within the limits at every node, and
    # it is slower: the same problem with one more constraint set
    assert _need_share(model, robot, robust) <= 1.0 + 1e-6
    assert robust.v_max < nominal.v_max
    # the heavier club's torques are what bind it (what optimal_plan drops when the
    # robust reach is below the request)
    assert binding_robots(problem, robust, heavier) == [label]


def test_prices_name_the_robot_that_costs_the_reach():
    # two robots in the set: a 30 % heavier club (its needed torques exceed the limits on the
    # model's fastest swing: it binds) and a shoulder with half the friction (it needs less
    # torque than the model everywhere the model is at a limit). The multipliers' price must
    # put the reach's cost on the club, and costliest() must act on the club alone
    model, spec = tightened(HEAVY, Headroom())
    robots = robust_robots(HEAVY, uncertainty_set(["none", "m2=1:1.3", "d1=0.5:1"], HEAVY))
    labels = [label for label, _ in robots]
    assert [lab.split("=")[0] for lab in labels] == ["m2", "d1"]
    problem = SwingProblem(model, theta_f=0.0, grid=PRE, spec=spec,
                           others=[r for _, r in robots])
    nominal = SwingProblem(model, theta_f=0.0, grid=PRE, spec=spec).solve()
    robust = problem.solve(nominal.as_guess())
    assert robust.converged, robust.status
    club, friction = robust.details["robust_price"]
    # relaxing the club's limits by one unit gives reach to first order; the lighter-friction
    # robot's constraints cost a small share of that (measured 12.5 and 0.45 m/s: the
    # friction robot's rows touch a limit only where the model's do; 10 % leaves room for IPOPT's
    # complementarity tolerance)
    assert club > 0.1, club
    assert friction <= 0.1 * club, (club, friction)
    # both robots' needed torques touch a limit somewhere (what binding_robots sees, and why
    # acting on every binding robot gave up too much); only the club is acted on
    bind = binding_robots(problem, robust, robots)
    assert sorted(bind) == sorted(labels), bind
    assert costliest(bind, robots, robust) == {labels[0]}


def test_no_robot_is_acted_on_when_none_costs_the_reach():
    # prices at IPOPT's noise (<= 2e-4 m/s measured on robots that do not bind): the
    # model's own limits bind the swing, and shrinking the set would give up robustness
    # for nothing, so costliest() acts on no robot; above the floor, the share rule
    from types import SimpleNamespace

    robots = [("a", None), ("b", None), ("c", None)]
    noise = SimpleNamespace(details={"robust_price": [2e-4, 1e-4, 5e-5]})
    assert costliest(["a", "b", "c"], robots, noise) == set()
    priced = SimpleNamespace(details={"robust_price": [8.0, 1.9, 1e-4]})
    assert costliest(["a", "b", "c"], robots, priced) == {"a"}
    assert costliest(["b", "c"], robots, priced) == {"b"}
