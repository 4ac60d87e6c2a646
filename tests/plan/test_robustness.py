"""Issue 21 items 2 and 7: planned swings on a robot the controller's model gets wrong,
and a start that does not hang on the start state's push.

The physics of the head-speed loop (fix 11, docs/model.md) pinned on the sampled reference
(``rigs.plan.reference.simulate_sampled``, equal to the co-simulation to round-off and
~100x cheaper than the FMUs): the plant differs from the controller's model in one club
parameter, the plan is the one the planner makes on the model (its parameters written out
here, so no planner runs), and the impact speed stays within a stated tolerance. The full
table through the FMUs is ``benchmarks/robustness_table.py`` (a benchmark, not a test).
"""

from __future__ import annotations

import numpy as np
import pytest

from fmu_src.model.control import control_law
from fmu_src.model.params import controller_params, plant_params, plant_setup
from rigs.plan.reference import simulate_sampled
from rigs.verify.metrics import impact

#: the planner's 27 m/s plan for the light robot with the loop (``plan_swing`` on the
#: default model: the paper's omega and K_e, the wrist's posture first after impact)
LOOP_PLAN = dict(E_margin=1.00838, K_ef=4.0, dE_finish=1.901, post_posture_first=1.0)
#: its plan before issue 21 (``speed_loop = start_push = 0``): omega = 8 for the shoulder range
OPEN_PLAN = dict(speed_loop=0.0, start_push=0.0, omega=8.0, E_margin=1.17060)


def _impact(pc, plant, t_end=1.6, setup=None):
    d = simulate_sampled(pc, plant_params(), setup or plant_setup(), plant=plant, t_end=t_end)
    k, w = impact(d)
    vx = float(d["v_head_x"][k] + w * (d["v_head_x"][k + 1] - d["v_head_x"][k]))
    return vx, float(np.min(d["theta"][:k + 1])), float(d["time"][k] + w * 1e-3)


@pytest.mark.parametrize("name, plant", [
    ("m2 x1.1", dict(m2=0.3619)),
    ("lc2 x1.1", dict(lc2=0.341)),
])
def test_head_speed_loop_holds_the_speed_on_a_mismatched_club(name, plant):
    pp = plant_params(**plant)
    vx_loop, top_loop, _ = _impact(controller_params(**LOOP_PLAN), pp)
    vx_nom, top_nom, _ = _impact(controller_params(**LOOP_PLAN), plant_params())
    # measured 27.032 and 26.942 m/s (the model: 27.001): 1 % is the criterion
    assert abs(vx_nom / 27.0 - 1.0) < 2e-3
    assert abs(vx_loop / 27.0 - 1.0) < 0.01, name
    # the top of the backswing is where E reaches omega^2 theta_top^2 / 2 on either robot
    assert abs(top_loop - top_nom) < 0.05
    # before it (the open-loop margin, omega = 8) the same plant collapsed: 13.84 and
    # 8.84 m/s, because its backswing turned at -0.78 and -0.47 rad instead of -2.07
    vx_open, top_open, _ = _impact(controller_params(**OPEN_PLAN), pp)
    assert vx_open < 0.6 * 27.0 and top_open > -1.0


def test_literal_mode_ignores_the_loop():
    # the head-speed loop and the start are planned mode's: the paper's law is the same
    rng = np.random.default_rng(21)
    pm = plant_params()
    on = controller_params(mode=0.0)
    off = controller_params(mode=0.0, speed_loop=0.0, start_push=0.0)
    for th1, th2, dth1, dth2 in rng.uniform((-4.0, -2.0, -12.0, -15.0),
                                            (1.0, 2.0, 12.0, 15.0), (200, 4)):
        x = (float(th1), float(th2), float(dth1), float(dth2))
        assert repr(control_law(*x, on, pm)) == repr(control_law(*x, off, pm))


def test_the_planned_swing_starts_itself():
    # item 7 (fix 12): from exact rest, with static friction and with other pushes the
    # planned swing is the same swing (measured: v_x within 0.06 %, impact within 3 ms);
    # without the start push, rest is an equilibrium of (6) and nothing moves
    pc = controller_params(**LOOP_PLAN)
    vx0, _, t0 = _impact(pc, plant_params())
    runs = [_impact(pc, plant_params(), setup=plant_setup(dtheta1_0=0.0)),
            _impact(pc, plant_params(), setup=plant_setup(dtheta1_0=-0.02)),
            _impact(pc, plant_params(tau_c1=0.1, tau_c2=0.02, tau_s1=0.15, tau_s2=0.03))]
    for vx, _, t in runs:
        assert abs(vx / vx0 - 1.0) < 1e-3 and abs(t - t0) < 5e-3
    d = simulate_sampled(pc._replace(start_push=0.0), plant_params(),
                         plant_setup(dtheta1_0=0.0), t_end=1.0)
    assert np.max(np.abs(d["theta"])) == 0.0
