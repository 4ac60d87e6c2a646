"""Issue 21: the heavy club's overshoot taken out by fix 11's margin fade (``theta_m``), and
corners the oracle proves infeasible left out of the robust verdict; pinned on the sampled
reference (the plans written out, no planner run). The tables through the FMUs are
``benchmarks/robustness_table.py``; the oracle's proofs are docs/model.md's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src.model.control import control_law
from fmu_src.model.params import controller_params, plant_params, plant_setup
from rigs.plan.reference import simulate_sampled
from rigs.plan.robust import Corner, format_robustness, infeasible_corners, judge_corners
from rigs.robots.uncertainty import robot_at
from rigs.verify.metrics import impact

#: the robust planner's 27 m/s plan for the heavy robot with the margin fade (the
#: controlled backswing; theta_m = 1 rad chosen by the trim stage)
FADE_PLAN = dict(pre_posture_first=1.0, post_posture_first=1.0, omega=7.0, K_v=0.15,
                 theta_back=3.4, theta_m=1.0, K_ef=2.0, dE_finish=3.802, E_margin=1.22161)


def _swing(pc, pm, robot):
    d = simulate_sampled(pc, pm, plant_setup(), t_end=1.3, plant=robot)
    k, w = impact(d)
    vx = float(d["v_head_x"][k] + w * (d["v_head_x"][k + 1] - d["v_head_x"][k]))
    th1 = d["theta1"][:k + 1]
    rng = min(th1.min() - robot.theta1_min, robot.theta1_max - th1.max())
    return vx, math.degrees(rng)


def test_the_margin_fade_brakes_a_lighter_club_to_the_asked_speed():
    # heavy club, m2 x0.8: without the fade the loop's target (E_margin = 1.22 above what
    # impact needs) is never reached and both motors pump to impact, +5.3 % (measured);
    # faded to E_i* over the last rad the lighter club meets E > E* and brakes: +0.28 %,
    # inside the 1 % first-swing criterion, and the shoulder inside its range. On the model
    # the fade keeps the plan's speed (0.5 % requirement).
    pm = plant_params(variant="heavy")
    pc = controller_params(**FADE_PLAN)
    light = robot_at(pm, {"m2": 0.8 * pm.m2})
    v_fade, rng = _swing(pc, pm, light)
    v_open, _ = _swing(pc._replace(theta_m=0.0), pm, light)
    assert abs(v_fade / pc.v_x - 1.0) < 0.01 and rng > 0.0, (v_fade, rng)
    assert v_open / pc.v_x - 1.0 > 0.03, v_open  # the surplus the fade takes out
    v_model, _ = _swing(pc, pm, pm)
    assert abs(v_model / pc.v_x - 1.0) < 0.005, v_model


def test_the_fade_leaves_the_literal_law_and_the_backswing_alone():
    # theta_m acts in planned mode's downswing only: literal mode (the paper's law) and a
    # backswing state give the same torques bit for bit whatever theta_m
    pm = plant_params(variant="heavy")
    states = [(-0.4, -0.3, -6.0, 2.0), (-2.5, -1.5, 3.0, -8.0), (0.3, 0.5, 20.0, 30.0)]
    for mode in (0.0, 1.0):
        pc = controller_params(mode=mode, **({} if mode == 0.0 else FADE_PLAN))
        for th1, th2, dth1, dth2 in states:
            a = control_law(th1, th2, dth1, dth2, pc._replace(theta_m=0.0), pm)
            b = control_law(th1, th2, dth1, dth2, pc._replace(theta_m=2.0), pm)
            downswing = mode == 1.0 and a.phase == 0 and a.dtheta >= 0.0 and a.theta > -2.0
            assert (a != b) == downswing, (mode, th1, th2, dth1, dth2)


def test_a_corner_the_oracle_proves_infeasible_is_not_a_failure_of_the_plan():
    # the oracle's v_max below the asked speed's 1 % is a proof that no plan can: such a
    # corner is not swung, is named, and counts neither in the score nor in the verdict;
    # a v_max above the speed (heavy m2 x1.1: 30.9 m/s, docs/model.md) changes nothing
    pm = plant_params(variant="heavy")
    pc = controller_params(**FADE_PLAN)
    corners = (Corner("m2 x1.3", robot_at(pm, {"m2": 1.3 * pm.m2})),
               Corner("d1 x2", robot_at(pm, {"d1": 2.0 * pm.d1})))
    full = judge_corners(pc, pm, plant_setup(), corners)
    assert not full.robust and any(f.startswith("m2 x1.3") for f in full.failures)
    assert infeasible_corners({"m2 x1.3": 26.0, "d1 x2": 30.0}, 27.0) == {"m2 x1.3": 26.0}
    cut = judge_corners(pc, pm, plant_setup(), corners, proven={"m2 x1.3": 26.0})
    assert cut.runs == 1 and cut.infeasible == ("m2 x1.3 (v_max = 26.00 m/s)",)
    assert cut.robust == (min(full.margins["d1 x2"].values()) >= 0.0)
    assert cut.margins["d1 x2"] == pytest.approx(full.margins["d1 x2"])
    assert "infeasible corner(s), not judged: m2 x1.3" in format_robustness(cut)
    same = judge_corners(pc, pm, plant_setup(), corners, proven={"m2 x1.3": 28.78})
    assert same.failures == full.failures and not same.infeasible
    assert np.isfinite(same.score)
