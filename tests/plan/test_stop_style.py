"""Issue 21 item 8: the plan style that uses the magnetic stops (rigs.plan.stop_style), on
the sampled reference (the FMUs equal it to round-off; the table through the FMUs is
``benchmarks/stop_style.py``). The free plan the search starts from is written out (the
planner's robust 27 m/s plan of the light robot, as tests/plan/test_robust.py pins it) and
the search is a short one (one grid point, a few Nelder-Mead steps): what is tested is
that what the search returns uses the stops and is judged like every plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src.model.params import controller_params, plant_params, plant_setup
from fmu_src.model.stops import stop_energy_phys, stop_torque_elastic
from rigs.cli.main import build_parser
from rigs.cli.swing import scenario_from_args
from rigs.plan.planner import plan_energy_margin, plan_swing
from rigs.plan.stop_style import (
    STOP_KNOBS,
    knob_bounds,
    penetration,
    plan_stops,
    reference_energy,
    stop_params,
)
from rigs.verify.metrics import impact
from rigs.verify.requirements import SwingSpec, evaluate

#: the free plan (tests/plan/test_robust.py's ROBUST_PLAN): the search's base
FREE_PLAN = dict(omega=6.8867, K_v=0.3221, E_margin=0.99168, K_ef=4.0, dE_finish=1.901,
                 post_posture_first=1.0)
#: one point of GRID's fractions per knob (a short search from there)
ONE_POINT = {"theta2_pre": (0.35,), "theta1_margin": (0.5,), "w_pre": (0.8,),
             "theta2_post": (0.7,), "w_post": (0.75,), "omega": (0.1,), "theta_top": (0.7,)}


@pytest.fixture(scope="module")
def stop_plan():
    pm, pc = plant_params(), controller_params(mode=1.0)
    s = plan_stops(FREE_PLAN, pc, pm, plant_setup(), solve_margin=plan_energy_margin,
                   spec=SwingSpec(), grid=ONE_POINT, maxfev=8)
    return s, pc._replace(**s.params), pm


def test_the_stop_plan_stores_energy_in_the_clockwise_stop_at_the_top(stop_plan):
    s, c, pm = stop_plan
    d = s.data
    k_imp = impact(d)[0]
    k_top = int(np.argmin(d["theta"][:k_imp]))
    t_top = float(d["time"][k_top])
    # the stop's torque and energy come from theta2 by the stop law: the clockwise stop is
    # entered around the top of the backswing (within 0.1 s of theta's minimum), pushes the
    # club forward (tau_st > 0) and holds energy there
    near = np.abs(d["time"] - t_top) <= 0.1
    assert float(np.max(d["tau_st"][near])) > 0.0, "the clockwise stop is not entered at the top"
    assert s.use.touched and abs(s.use.t_top - t_top) <= 0.1
    e_top = max(stop_energy_phys(float(x), pm) for x in d["theta2"][near])
    assert e_top == pytest.approx(s.use.top_energy, rel=1e-12)  # StopUse reads the same law
    assert e_top > 0.1 * reference_energy(pm)  # a real use, not a graze (>= 10 % of the
    #                                            energy where the stop equals the motor)


def test_the_stop_plan_hits_the_speed_and_meets_the_same_requirements(stop_plan):
    s, c, pm = stop_plan
    spec = SwingSpec()
    vx = next(v for v in s.verdicts if v.name == "speed")
    assert abs(vx.value) <= 1.0  # % of v_x: the first-swing tolerance
    again = evaluate(s.data, c, pm, spec)  # the same requirements as any plan's
    assert [v.name for v in s.verdicts] == [v.name for v in again]
    assert [v.passed for v in s.verdicts] == [v.passed for v in again]
    assert s.passed
    assert float(np.max(np.abs(s.data["tau_st"]))) <= spec.stop_limit(pm)  # 5 x tau2_max


def test_the_stop_plan_brakes_in_the_counter_clockwise_stop(stop_plan):
    s, c, pm = stop_plan
    d = s.data
    k = impact(d)[0] + 1
    # after impact the club enters the other stop, whose torque is negative (it brakes the
    # club's counter-clockwise swing)
    assert float(np.min(d["tau_st"][k:])) < 0.0 and s.use.brake_energy > 0.0
    assert np.all(d["theta2"][k:] > pm.cw_theta_lim)  # and never the clockwise one again


def test_the_knob_bounds_keep_a_held_cock_within_the_stop_limit():
    for variant in ("light", "heavy"):
        pm = plant_params(variant=variant)
        b = knob_bounds(pm)
        assert set(b) == set(STOP_KNOBS)
        # at the deepest cock the static stop torque is the stop limit, to 1e-6 N.m
        assert abs(stop_torque_elastic(b["theta2_pre"][0], pm)) == pytest.approx(
            SwingSpec().stop_limit(pm), abs=1e-6)
        assert b["theta2_post"][1] == pytest.approx(
            pm.ccw_theta_lim + penetration(pm, pm.tau2_max, "ccw"), abs=1e-12)
        p = stop_params([b[k][0] for k in STOP_KNOBS])
        assert p["D_pre"] == pytest.approx(2.0 * math.sqrt(p["K_pre"]))  # critical damping


def test_plan_style_option_reaches_the_scenario_and_a_bad_style_is_refused():
    args = build_parser().parse_args(["swing", "--plan-style", "stops"])
    assert scenario_from_args(args).style == "stops"
    assert scenario_from_args(build_parser().parse_args(["swing"])).style == "free"
    with pytest.raises(ValueError, match="plan style"):
        plan_swing(controller_params(mode=1.0), plant_params(), plant_setup(), style="bogus")
