"""Issue 21 item 1: the robust planner's search (rigs.plan.knob_search) and the corner
judging it relies on, pinned cheaply on the sampled reference (no planner run: the plans
are written out; the table through the FMUs is ``benchmarks/robustness_table.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from fmu_src.model.params import controller_params, plant_params, plant_setup
from rigs.plan.knob_search import STRUCTURES, _candidates, _values
from rigs.plan.reference import simulate_sampled
from rigs.plan.robust import corner_robots, judge_corners
from rigs.robots.uncertainty import robot_at
from rigs.verify.metrics import impact

#: the robust planner's 27 m/s plan for the heavy robot before fix 11's margin fade (the
#: controlled backswing): the best worst case it found then, and not robust
HEAVY_PLAN = dict(pre_posture_first=1.0, post_posture_first=1.0, omega=6.548, K_v=0.4601,
                  theta_back=3.5569, K_ef=2.0, dE_finish=3.802, E_margin=1.26993)
#: the ladders' light plan before issue 21's robust search (not robust)
LADDER_PLAN = dict(E_margin=1.00838, K_ef=4.0, dE_finish=1.901, post_posture_first=1.0)


def test_a_judging_stops_once_the_candidate_cannot_win():
    # the search's branch and bound: with a bound above the candidate's score the judging
    # stops early and its score stays below the bound (it could not have won); with a
    # bound below it, the judging is the full one
    pm = plant_params()
    pc = controller_params(**LADDER_PLAN)
    corners = corner_robots(pm)[::-1]  # the club's joint corners first, as the search
    full = judge_corners(pc, pm, plant_setup(), corners)
    assert full.complete and not full.robust and full.runs == len(corners)
    half = 0.5 * full.score  # a best so far with half this candidate's shortfall
    cut = judge_corners(pc, pm, plant_setup(), corners, bound=half)
    assert not cut.complete and cut.runs < full.runs and cut.score < half
    same = judge_corners(pc, pm, plant_setup(), corners, bound=full.score - 1.0)
    assert same.complete and same.score == full.score
    # a robust best so far (bound >= 0): the first corner failing stops the judging
    first = judge_corners(pc, pm, plant_setup(), corners, bound=0.0)
    assert first.runs == 1 and first.score < 0.0


def test_the_search_keeps_what_the_user_gives():
    pc = controller_params()
    all_ = _candidates(pc, set())
    assert [sw.get("pre_posture_first") for sw, _, _ in all_] == [0.0, 1.0, 1.0]
    assert all_[0][1] == ("omega", "K_v", "theta_top", "theta_m", "K_ef")
    assert [fb for _, _, fb in all_] == [s[3] for s in STRUCTURES]
    # a structural knob fixes the structure; a given knob is not searched
    ctl = _candidates(pc._replace(pre_posture_first=1.0), {"pre_posture_first", "omega"})
    assert all(sw.get("pre_posture_first", 1.0) == 1.0 and "omega" not in names
               for sw, names, _ in ctl)
    assert all("K_ef" not in names for _, names, _ in _candidates(pc, {"dE_finish"}))
    assert all("K_v" not in names and "theta_m" not in names for _, names, _ in
               _candidates(pc._replace(speed_loop=0.0), set()))
    # K_ef moves with dE_finish matched: the linearised finish's damping kept
    v = _values(("omega", "K_ef"), (7.00004, 2.0))
    assert v["omega"] == 7.0 and v["K_ef"] * v["dE_finish"] == pytest.approx(7.604)


def test_the_heavy_clubs_limit_is_its_wrist():
    # why no plan holds the heavy club's mass (docs/model.md): from the top to impact the
    # wrist's 10 N.m is at its limit > 95 % of the time on the model and on m2 x1.2, so
    # the release is the free club's: 20 % more mass releases it later (the wrist at
    # impact 22.8 -> -1.5 deg, measured) and the head-speed loop has no torque left to
    # close with (25.6 m/s, > 3 % short)
    pm = plant_params(variant="heavy")
    pc = controller_params(**HEAVY_PLAN)
    out = {}
    for f in (1.0, 1.2):
        robot = robot_at(pm, {"m2": f * pm.m2})
        d = simulate_sampled(pc, pm, plant_setup(), t_end=1.5, plant=robot)
        k, w = impact(d)
        top = int(np.argmin(d["theta"][:k]))
        at_limit = np.abs(d["tau2"][top:k + 1]) >= robot.tau2_max - 1e-9
        assert at_limit.mean() > 0.95, f
        vx = d["v_head_x"][k] + w * (d["v_head_x"][k + 1] - d["v_head_x"][k])
        out[f] = (vx, np.degrees(d["theta2"][k]))
    assert abs(out[1.0][0] / pc.v_x - 1.0) < 0.01 and out[1.2][0] < 0.97 * pc.v_x
    assert out[1.0][1] - out[1.2][1] > 15.0  # deg: the heavier club releases later
