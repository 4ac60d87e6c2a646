"""Run-to-run learning (issue 21 item 3) on the sampled reference, no FMUs.

The reference is the co-simulation's exact maths and timing (equal to it to round-off), so
a learning run here is the same as ``golfrig learn`` through the FMUs, ~100x cheaper. The
controller's model is the default light club throughout; the plant differs from it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from rigs.plan.learn import KNOBS, identify, learn, with_knobs
from rigs.plan.reference import SimulationError, simulate_sampled
from rigs.plan.scenarios import paper_scenario, plan


@pytest.fixture(scope="module")
def planned():
    """The plan made on the default model (the same for every plant below)."""
    return plan(paper_scenario(), log=lambda *a: None)


def mismatched(planned, **plant):
    """``planned`` with the plant changed by ``plant`` and the model (and the plan) kept."""
    model = {k: getattr(planned.model, k) for k in plant}
    sc = paper_scenario(plant=plant, model=model)
    return replace(sc, pc=planned.pc, plan=planned.plan)


def swing(sc):
    """The swing runner: the controller (model ``sc.model``) on the plant ``sc.pm``."""
    try:
        return simulate_sampled(sc.pc, sc.model, sc.setup, h=sc.h, t_end=sc.t_end,
                                plant=sc.pm)
    except SimulationError as e:
        return e.partial


@pytest.mark.parametrize("plant", [dict(m2=0.4277), dict(d1=0.128),
                                   dict(lc2=0.341, I2=0.02436)],
                         ids=["m2x1.3", "d1x2", "lc2x1.1+I2x1.2"])
def test_learning_reaches_the_target_within_five_swings(planned, plant):
    sc = mismatched(planned, **plant)
    recs = learn(sc, swing, iterations=5)
    assert 1 <= len(recs) <= 5
    last = recs[-1]
    assert abs(last.speed_err) <= 0.5 and abs(last.finish_err) <= 0.05, recs
    assert last.passed, last.failed
    # the controller's model is never changed: only the knobs
    assert sc.model == planned.model and set(last.knobs) == set(KNOBS)


def test_the_heaviest_club_corner_meets_the_target(planned):
    """m2, lc2 and I2 all x1.3 (the club's inertia about the wrist x2.2): speed and finish
    within the target, the stop peak not (the swing needs omega 10 and a stiffer finish)."""
    nom = planned.model
    sc = mismatched(planned, m2=1.3 * nom.m2, lc2=1.3 * nom.lc2, I2=1.3 * nom.I2)
    recs = learn(sc, swing, iterations=5)
    assert len(recs) <= 5 and recs[-1].target_met(), recs[-1]
    assert recs[-1].knobs["omega"] != planned.pc.omega


@pytest.fixture(scope="module")
def planned_open_loop():
    """The plan of the open-loop law (planned mode's fixes 11 and 12 off: no head-speed
    loop), made on the model alone (``uncertainty = ()``: the robust search would find
    an open-loop plan within 2.5 % on m2 x1.3), whose first swing on a mismatched club is
    far off."""
    gains = {"speed_loop": 0.0, "start_push": 0.0}
    sc = paper_scenario(gains=gains)
    sc.uncertainty = ()
    return plan(sc, log=lambda *a: None)


def test_first_swing_is_the_plan_and_far_off(planned_open_loop):
    """On m2 x1.3 the open-loop law's plan made on the model misses the speed by >90 %
    (the learning's first swing); the next swing is within the requirement."""
    planned = planned_open_loop
    recs = learn(mismatched(planned, m2=0.4277), swing, iterations=5)
    assert recs[0].knobs["E_margin"] == planned.pc.E_margin
    assert recs[0].speed_err < -90.0
    assert len(recs) == 2 and abs(recs[1].speed_err) <= 0.5


def test_first_swing_is_the_plan(planned):
    """On m2 x1.3 the learning's first swing is the plan made on the model: the robust plan
    (issue 21 item 1) with the head-speed loop meets the target on it at the first swing
    (measured +0.39 %, finish +0.048 rad), so the learning stops there."""
    recs = learn(mismatched(planned, m2=0.4277), swing, iterations=5)
    assert recs[0].knobs["E_margin"] == planned.pc.E_margin
    assert abs(recs[0].speed_err) <= 0.5 and abs(recs[0].finish_err) <= 0.05
    assert len(recs) == 1


def test_identify_recovers_the_club_from_one_swing(planned):
    sc = mismatched(planned, m2=0.4277)
    est = identify([swing(sc)], sc.model, sc.h)
    assert est.m2 == pytest.approx(0.4277, rel=2e-3)
    assert est.lc2 == pytest.approx(sc.pm.lc2, rel=2e-3)
    assert est.d1 == pytest.approx(sc.pm.d1, rel=2e-2)
    assert est.l1 == sc.model.l1  # the geometry is the model's


def test_learning_is_deterministic(planned):
    a = learn(mismatched(planned, I2=0.02436), swing, iterations=3)
    b = learn(mismatched(planned, I2=0.02436), swing, iterations=3)
    assert [r.knobs for r in a] == [r.knobs for r in b]
    assert [r.vx for r in a] == [r.vx for r in b]


def test_a_failed_swing_ends_the_learning_with_what_ran(planned):
    # m2 and lc2 x1.3 together: the robust plan's first swing misses (-8.8 %), so the
    # learning swings again (m2 x1.3 alone meets the target at the first swing)
    sc = mismatched(planned, m2=0.4277, lc2=0.403)
    calls = []

    def flaky(s):
        calls.append(s)
        return swing(s) if len(calls) == 1 else None

    lines = []
    recs = learn(sc, flaky, iterations=5, log=lines.append)
    assert len(recs) == 1 and len(calls) == 2
    assert any("swing 2 failed" in line for line in lines)


def test_iterations_must_be_positive(planned):
    with pytest.raises(ValueError, match="iterations"):
        learn(planned, swing, iterations=0)


def test_with_knobs_keeps_the_plan_from_replanning(planned):
    sc = with_knobs(planned, planned.pc._replace(E_margin=1.3, omega=7.0))
    assert sc.pc.E_margin == 1.3 and sc.plan.E_margin == 1.3 and sc.plan.omega == 7.0
    assert plan(sc) is sc and sc.pc.E_margin == 1.3  # a scenario with a plan runs as it is
    assert math.isclose(sc.pc.v_x, planned.pc.v_x)
