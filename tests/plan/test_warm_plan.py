"""Warm-started planning (:mod:`rigs.plan.warm`, issue 26 item 1): a plan kept from a nearby
robot's meets the full planner's requirements on its own model, and a warm start that
fails its check falls back to the full planner's plan.

Cheap: the light robot at 27 m/s on its model alone (``uncertainty = ()``) plans in a
few runs; the warm starts are a handful of batch-core swings.
"""

from __future__ import annotations

import pytest

from rigs.plan.planner import judge
from rigs.plan.reference import simulate_sampled
from rigs.plan.scenarios import paper_scenario, plan, swing_spec
from rigs.plan.warm import REL_TOL, plan_warm, warm_plan
from rigs.verify.metrics import impact_vx
from rigs.verify.requirements import failures


def _scenario(variant="light", **plant):
    sc = paper_scenario("planned", v_x=27.0, variant=variant, t_end=4.5, plant=plant)
    sc.uncertainty = ()  # the model alone: the ladders, a few runs
    return sc


def _planned(variant):
    sc = _scenario(variant)
    plan(sc, log=lambda *_a, **_k: None)
    assert sc.plan.passed  # the anchors themselves are good plans
    return sc


@pytest.fixture(scope="module")
def light():
    return _planned("light")


def test_a_kept_warm_plan_meets_every_requirement_on_its_model(light):
    sc = _scenario(m2=light.model.m2 * 0.95)  # a family member near the anchor
    w = warm_plan(sc, light.plan)
    assert w.plan is not None, w.why
    # judged again on the full planner's own reference (the sampled run, not the batch
    # core the warm check ran on): the same requirements hold
    c = w.plan.apply(sc.pc)
    spec = swing_spec(sc)
    d = simulate_sampled(c, sc.model, sc.setup, h=sc.h, t_end=spec.settle_by + 0.5)
    assert failures(judge(d, c, sc.model, spec)) == []
    # the speed re-solved for this robot within the planner's tolerance
    assert abs(impact_vx(d) / sc.pc.v_x - 1.0) < REL_TOL
    assert abs(w.plan.vx_planned / sc.pc.v_x - 1.0) < REL_TOL  # the plan says so too
    assert w.runs <= 1 + 8  # a few swings, not a search: the solve's and the check's


def test_a_far_anchor_falls_back_to_the_full_plan(light):
    heavy = _planned("heavy")
    sc = _scenario()
    w = warm_plan(sc, heavy.plan)  # the heavy club's plan on the light robot: fails
    assert w.plan is None and w.why
    path, runs = plan_warm(sc, (heavy.plan,))
    assert path == "full"
    full = light  # the same robot planned in full (the planner is deterministic)
    # never a worse verdict silently: the fallback is the full planner's plan itself
    assert sc.plan.overrides() == full.plan.overrides() and sc.plan.passed
    assert runs == w.runs + full.plan.runs  # the warm try is counted in the row's runs
