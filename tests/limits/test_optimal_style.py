"""The plan style ``optimal`` (issue 22 done-when 1): the oracle with headroom as a plan.

One coarse solve (heavy club, 20 + 15 intervals x 4 substeps, ~10 s; on the light club
such grids do not converge) checks the plumbing and the direction of every headroom: the
capped plan hits the request, keeps the share of each limit it promises to the PD, and the
plan file is the one ``golfrig experiment --plan`` reads. The coarse heavy swing is rougher
than tau1_smoothness allows, and its re-solve under the total-variation bound does not
converge on that grid (600 iterations), so the fixture relaxes that requirement; the bound
itself is checked on the single link (a second of solving). The default grid's numbers (the
light club at 98 % of v_max through the FMUs) are in docs/limits.md.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import run_main

pytest.importorskip("casadi")  # the `limits` extra (pyproject.toml)

from fmu_src.model.params import BY_NAME, plant_params  # noqa: E402
from fmu_src.model.tracking import format_plan, parse_plan  # noqa: E402
from rigs.limits.optimal_style import Headroom, optimal_plan  # noqa: E402
from rigs.limits.plant import SingleLink  # noqa: E402
from rigs.limits.problem import Grid, SwingProblem  # noqa: E402
from rigs.verify.requirements import DEFAULT_SPEC  # noqa: E402

COARSE = Grid(n_pre=20, n_post=15, substeps=4, max_iter=600)
V_X = 20.0


@pytest.fixture(scope="module")
def heavy():
    p = plant_params(variant="heavy")
    spec = replace(DEFAULT_SPEC, smooth_tv_max=1e9)  # the docstring: not on this grid
    lines = []
    plan = optimal_plan(p, v_x=V_X, theta_f=BY_NAME["theta_f"].default, grid=COARSE,
                        spec=spec, log=lines.append)
    plan.lines = lines  # the progress it logged (test_progress_is_one_line_per_solve)
    return p, plan


def test_capped_plan_hits_the_request_inside_the_headroom(heavy):
    p, r = heavy
    hr = Headroom()
    assert r.converged, r.summary()["solves"]
    # the reach (the tightened robot's fastest swing) is above 20 m/s, so the cap binds
    assert r.v_reach > V_X and r.v_plan == pytest.approx(V_X, abs=1e-5)
    u, t = r.optimum.u, r.optimum.time
    # the commands leave the promised share of each motor and of its slew to the PD
    assert np.abs(u[:, 0]).max() <= p.tau1_max * (1 - hr.torque) * (1 + 1e-6)
    assert np.abs(u[:, 1]).max() <= p.tau2_max * (1 - hr.torque) * (1 + 1e-6)
    rate = np.abs(np.diff(u, axis=0)) / np.diff(t)[:, None]
    assert rate[:, 0].max() <= p.tau1_rate_max * (1 - hr.slew) * (1 + 1e-6)
    # the shoulder stays a margin inside its range at the nodes; settled before the
    # deadline by the settle headroom
    th1 = r.optimum.x[:, 0]
    assert p.theta1_min + hr.shoulder - 1e-6 <= th1.min() <= th1.max() \
        <= p.theta1_max - hr.shoulder + 1e-6
    deadline = DEFAULT_SPEC.settle_by - DEFAULT_SPEC.settle_margin - hr.settle
    assert r.optimum.t_settled <= deadline + 1e-6


def test_progress_is_one_line_per_solve(heavy):
    # a robust plan can take 20 min: the log says what each solve reached, then the cap
    _, r = heavy
    assert r.lines[0].startswith("optimal plan: fastest swing ") and " m/s (" in r.lines[0]
    assert r.lines[-1] == f"optimal plan: capping at {V_X:g} m/s (the smoothest swing that " \
                          f"reaches it)"


def test_plan_file_round_trips_with_the_robot_and_the_style(heavy):
    p, r = heavy
    plan = parse_plan(format_plan(r.plan))
    head = {k: v for k, v, _ in plan.header}
    assert head["scenario.mode"] == "oracle"
    # the model in the header is the robot's own limits, not the tightened ones
    assert float(head["model.tau1_max"]) == p.tau1_max
    assert float(head["oracle.v_max"]) == pytest.approx(V_X, abs=1e-5)
    # the feedforward is the capped optimum's command, within the tightened torque limit
    assert max(abs(v) for v in plan.tau1) <= p.tau1_max * (1 - Headroom().torque) + 1e-6


def test_reference_is_the_optimum_restarted_at_its_nodes(heavy):
    # open loop, a finish held near upright drifts off (the heavy club's default grid: 0.12
    # rad short, still moving at the plan's end); the style's reference ends at rest
    p, r = heavy
    plan, x_end = r.plan, r.optimum.x[-1]
    assert abs(plan.th1[-1] - x_end[0]) < 1e-3 and abs(plan.th2[-1] - x_end[1]) < 1e-3
    assert abs(plan.dth1[-1]) < 1e-2 and abs(plan.dth2[-1]) < 1e-2
    head = {k: v for k, v, _ in plan.header}
    assert head["oracle.reference"] == "restarted at the nodes"


def test_total_variation_bound_holds_and_costs_speed():
    # the single link's best swing ends at +tau_max from a backswing: at least tau_max of
    # variation; bounded below that, the forward push is weaker
    m = SingleLink(I=0.8, tau_max=12.0, th_min=-2.5, th_max=3.0, l=0.9)
    grid = Grid(n_pre=30, n_post=0, substeps=2, t_impact_max=4.0)
    free = SwingProblem(m, theta_f=0.0, grid=grid).solve()
    bound = 8.0
    tight = SwingProblem(m, theta_f=0.0, grid=grid).solve(tv1=(0, bound))
    assert free.converged and tight.converged, (free.status, tight.status)
    assert np.abs(np.diff(free.u[:, 0])).sum() > 12.0
    assert np.abs(np.diff(tight.u[:, 0])).sum() <= bound * (1 + 1e-6)
    assert tight.v_max < free.v_max  # a binding bound: less work, a slower impact


def test_headroom_is_checked():
    with pytest.raises(ValueError, match="headroom torque"):
        Headroom(torque=1.0)


def test_swing_style_refuses_other_plants_before_any_work(capsys, tmp_path):
    rc, out, err = run_main(capsys, "swing", "--plan-style", "optimal", "--plant", "hil",
                            "--out", tmp_path / "o", "--fmu-dir", tmp_path / "f")
    assert rc == 2 and "golfrig's own plant FMU only" in err.strip().splitlines()[-1]
    assert not (tmp_path / "o" / "plan.csv").exists()
