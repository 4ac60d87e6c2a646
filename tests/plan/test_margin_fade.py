"""Issue 21: the heavy club's overshoot taken out by fix 11's trim (``theta_m``), and
corners the oracle proves infeasible left out of the robust verdict; pinned on the sampled
reference (the plans written out, no planner run). The tables through the FMUs are
``benchmarks/robustness_table.py``; the oracle's proofs are docs/model.md's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src.model.control import control_law
from fmu_src.model.params import controller_params, plant_params, plant_setup
from rigs.plan.proofs import proven_for
from rigs.plan.reference import simulate_sampled
from rigs.plan.robust import (
    Corner,
    corner_robots,
    format_robustness,
    infeasible_corners,
    judge_corners,
)
from rigs.robots.uncertainty import robot_at
from rigs.verify.metrics import impact
from rigs.verify.requirements import DEFAULT_SPEC, SwingSpec

#: the robust planner's 27 m/s plan for the heavy robot with the trim (the controlled
#: backswing; the trim window theta_m = 2 rad)
FADE_PLAN = dict(pre_posture_first=1.0, post_posture_first=1.0, omega=6.6875, K_v=0.24,
                 theta_back=3.425, theta_m=2.0, K_ef=4.0, dE_finish=1.901, E_margin=1.19932)


def _swing(pc, pm, robot):
    d = simulate_sampled(pc, pm, plant_setup(), t_end=1.3, plant=robot)
    k, w = impact(d)
    vx = float(d["v_head_x"][k] + w * (d["v_head_x"][k + 1] - d["v_head_x"][k]))
    th1 = d["theta1"][:k + 1]
    rng = min(th1.min() - robot.theta1_min, robot.theta1_max - th1.max())
    return vx, math.degrees(rng)


def test_the_trim_brakes_a_lighter_club_to_the_asked_speed():
    # heavy club, m2 x0.8: without the trim the loop's target (E_margin = 1.2 above what
    # impact needs) is never reached and both motors pump to impact (measured +3.4 %);
    # with it the lighter club's predicted impact energy is above the need over the last
    # 2 rad and it brakes: +0.89 %, inside the 1 % first-swing criterion, the shoulder
    # inside its range. On the model the plan's speed holds (0.5 % requirement).
    pm = plant_params(variant="heavy")
    pc = controller_params(**FADE_PLAN)
    light = robot_at(pm, {"m2": 0.8 * pm.m2})
    v_fade, rng = _swing(pc, pm, light)
    v_open, _ = _swing(pc._replace(theta_m=0.0), pm, light)
    assert abs(v_fade / pc.v_x - 1.0) < 0.01 and rng > 0.0, (v_fade, rng)
    assert v_open / pc.v_x - 1.0 > 0.03, v_open  # the surplus the trim takes out
    v_model, _ = _swing(pc, pm, pm)
    assert abs(v_model / pc.v_x - 1.0) < 0.005, v_model


def test_the_trim_leaves_the_literal_law_and_the_backswing_alone():
    # theta_m acts in planned mode's downswing only, inside its window: literal mode (the
    # paper's law), a backswing state and a state past the window give the same torques
    # bit for bit whatever theta_m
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


def test_the_oracle_proofs_match_their_corner_only():
    # rigs.plan.proofs: a proof holds for the robot, finish and limits it was solved on;
    # the heavy robot's all-high club corner is 24.55 m/s (golfrig limits, exit 3 at 27)
    spec = DEFAULT_SPEC
    heavy = plant_params(variant="heavy")
    found = proven_for(corner_robots(heavy), 4.1061, spec)
    assert found == {"club high (m2, lc2, I2)": pytest.approx(24.551)}
    assert proven_for(corner_robots(plant_params()), 4.1061, spec) == {}
    assert proven_for(corner_robots(heavy), 4.0, spec) == {}
    assert proven_for(corner_robots(heavy), 4.1061, SwingSpec(stop_peak_factor=6.0)) == {}
