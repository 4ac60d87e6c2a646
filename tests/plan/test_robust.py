"""Issue 21 item 1: robust plans by construction (rigs.plan.robust and the planner's robust
search), pinned on the sampled reference (no FMU, no planner run: the plans are written
out). The table through the FMUs is ``benchmarks/robustness_table.py``."""

from __future__ import annotations

import json
import math

import pytest

from fmu_src.model.params import controller_params, plant_params, plant_setup
from rigs.plan.plan import Plan
from rigs.plan.robust import Corner, corner_robots, format_robustness, judge_corners
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY, parse_uncertainty, robot_at

#: the planner's robust 27 m/s plan for the light robot (rigs.plan.knob_search.plan_robust
#: on the default model and uncertainty set): the controlled backswing, omega, K_v,
#: theta_back, the trim window theta_m and K_ef (dE_finish matched) searched
ROBUST_PLAN = dict(pre_posture_first=1.0, post_posture_first=1.0, omega=8.7986, K_v=0.0926,
                   theta_back=3.412, theta_m=2.0, K_ef=2.0, dE_finish=3.802, E_margin=1.0)
#: the trim's first robust plan, on the 18 corners before the drive's: a 4 ms motor lag
#: takes tau1 past its smoothness margin
TRIM_PLAN = dict(ROBUST_PLAN, omega=8.7681, K_v=0.1035, theta_back=3.4459)
#: its plan before the trim and the stop peak margin (the free backswing, no trim)
FREE_PLAN = dict(omega=6.956, K_v=0.2719, theta_top=2.3886, E_margin=0.99523, K_ef=1.0,
                 dE_finish=7.604, post_posture_first=1.0)
#: the ladders' plan before the robust search (the paper's omega, K_v the table's 0.1)
LADDER_PLAN = dict(E_margin=1.00838, K_ef=4.0, dE_finish=1.901, post_posture_first=1.0)

#: issue 21's mismatch table (the plant moved, the model at the defaults)
TABLE = (("m2 x1.1", {"m2": 1.1}), ("m2 x1.3", {"m2": 1.3}), ("m2 x0.8", {"m2": 0.8}),
         ("lc2 x1.1", {"lc2": 1.1}), ("I2 x1.2", {"I2": 1.2}), ("d1 x2", {"d1": 2.0}))


def _table_corners(pm):
    return tuple(Corner(n, robot_at(pm, {k: f * getattr(pm, k) for k, f in fs.items()}))
                 for n, fs in TABLE)


def test_the_default_set_gives_twenty_corners_in_a_fixed_order():
    cs = corner_robots(plant_params())
    names = [c.name for c in cs]
    assert names == ["m2 x0.8", "m2 x1.2", "m2 x0.9", "m2 x1.1", "lc2 x0.8", "lc2 x1.2",
                     "lc2 x0.9", "lc2 x1.1", "I2 x0.8", "I2 x1.2", "I2 x0.9", "I2 x1.1",
                     "d1 x0.5", "d1 x2", "d2 x0.5", "d2 x2", "club low (m2, lc2, I2)",
                     "club high (m2, lc2, I2)",  # then the drive's, on the batch core
                     "motor_lag 4 ms", "command delay +1 ms"]
    assert len(corner_robots(plant_params(), midpoints=False)) == 14
    assert names == [c.name for c in corner_robots(plant_params())]
    hi = cs[-3].robot
    pm = plant_params()
    assert hi.m2 == pytest.approx(1.2 * pm.m2) and hi.I2 == pytest.approx(1.2 * pm.I2)
    own = corner_robots(pm, parse_uncertainty(["m2=0.7:1.3", "motor_lag=0:0.004:abs"]))
    assert [c.name for c in own] == ["m2 x0.7", "m2 x1.3", "m2 x0.85", "m2 x1.15",
                                     "motor_lag 4 ms"]


def test_the_robust_plan_holds_the_first_swing_table():
    # speed within 1 % and the finish within 0.05 rad, settled and tau1 smooth, on every
    # row of issue 21's table (measured on the sampled reference: worst 0.47 % and
    # 0.030 rad, m2 x1.3)
    pm = plant_params()
    pc = controller_params(**ROBUST_PLAN)
    r = judge_corners(pc, pm, plant_setup(), _table_corners(pm))
    assert r.robust, format_robustness(r)
    for name, m in r.margins.items():
        assert m["speed"] > 0.0 and m["finish"] > 0.0, name
    # the ladders' plan (omega = 5.18) misses the finish on the club's mass
    r0 = judge_corners(controller_params(**LADDER_PLAN), pm, plant_setup(), _table_corners(pm))
    assert not r0.robust and "m2 x1.3: finish" in r0.failures


def test_a_plan_that_is_not_robust_names_its_failing_corner():
    pm = plant_params()
    r = judge_corners(controller_params(**LADDER_PLAN), pm, plant_setup(), corner_robots(pm))
    assert not r.robust and r.worst < 0.0
    assert "m2 x0.8: finish" in r.failures and "club high (m2, lc2, I2): finish" in r.failures
    assert r.worst_at in r.failures
    line = format_robustness(r)
    assert line.startswith("NOT robust") and "m2 x0.8: finish" in line
    # the plan before the trim failed the club's all-low and all-high corners and, with
    # the stop peak a corner margin, the 50 N.m stop limit on I2 x0.8 and d2 x0.5 (112
    # and 171 N.m, measured); the robust search's plan holds all 18 corners
    r1 = judge_corners(controller_params(**FREE_PLAN), pm, plant_setup(), corner_robots(pm))
    assert {f.split(":")[0] for f in r1.failures} == {
        "club low (m2, lc2, I2)", "club high (m2, lc2, I2)", "I2 x0.8", "d2 x0.5"}
    assert "I2 x0.8: stop_peak" in r1.failures
    r2 = judge_corners(controller_params(**ROBUST_PLAN), pm, plant_setup(), corner_robots(pm))
    assert r2.robust and not r2.failures, format_robustness(r2)
    assert r2.score > 0.0 > r1.score > r.score
    # the drive's corners are judged: the trim's first plan fails the motor lag's alone
    r3 = judge_corners(controller_params(**TRIM_PLAN), pm, plant_setup(), corner_robots(pm))
    assert r3.failures == ("motor_lag 4 ms: smoothness",), format_robustness(r3)


def test_the_plan_records_its_robustness():
    p = Plan.of(controller_params(**ROBUST_PLAN), planned=("omega", "K_v", "E_margin"),
                robust=False, corner_failures=("club high (m2, lc2, I2): finish",),
                robust_margin=-4.7, runs=3)
    j = json.loads(json.dumps(p.to_json()))
    assert j["robust"] is False and j["corner_failures"] == ["club high (m2, lc2, I2): finish"]
    back = Plan.from_dict(j)
    assert back.robust is False and back.corner_failures == p.corner_failures
    assert back.robust_margin == -4.7
    assert Plan.of(controller_params()).robust is None
    assert math.isnan(Plan.of(controller_params()).robust_margin)
    with pytest.raises(ValueError, match="robust"):
        Plan.of(controller_params(), robust="yes")


def test_the_default_uncertainty_is_issue_21s():
    assert [u.text() for u in DEFAULT_UNCERTAINTY] == [
        "m2 x0.8 .. x1.2", "lc2 x0.8 .. x1.2", "I2 x0.8 .. x1.2", "d1 x0.5 .. x2",
        "d2 x0.5 .. x2", "motor_lag x0.5 .. x2", "command_delay 0 .. 0.001 s"]


def test_golfrig_swing_uncertainty_option_builds_the_set():
    # --uncertainty NAME=LO:HI[:abs] replaces the default's range of NAME; none empties it
    from rigs.cli.swing import uncertainty_of

    pm = plant_params()
    assert uncertainty_of([], pm) == DEFAULT_UNCERTAINTY
    u = uncertainty_of(["m2=0.7:1.3", "motor_lag=0:0.004:abs"], pm)
    assert [x.text() for x in u][:1] == ["m2 x0.7 .. x1.3"] and len(u) == 7
    lag = next(x for x in u if x.name == "motor_lag")
    assert lag.absolute and lag.hi == 0.004
    assert [x.name for x in uncertainty_of(["none", "d1=0.5:3"], pm)] == ["d1"]
    assert uncertainty_of(["none"], pm) == ()
    with pytest.raises(ValueError, match="NAME=LO:HI"):
        uncertainty_of(["m2=1.3"], pm)
    with pytest.raises(ValueError, match="must be > 0"):
        uncertainty_of(["m2=0:1.3"], pm)


def test_plan_swing_reports_a_plan_that_is_not_robust():
    # the ladders' plan alone (search=()) on m2 x0.8..1.2: the Plan names the failing
    # corners (the finish on the club's mass at omega = 5.18, -0.060 and +0.057 rad)
    from rigs.plan.planner import plan_swing

    pm = plant_params()
    r = plan_swing(controller_params(mode=1.0), pm, plant_setup(), search=(),
                   uncertainty=parse_uncertainty(["m2=0.8:1.2"]))
    p = r.plan
    assert p.passed and p.robust is False and p.robust_margin < 0.0
    assert "m2 x0.8: finish" in p.corner_failures and "m2 x1.2: finish" in p.corner_failures
    assert r.robustness.failures == p.corner_failures
    assert p.to_json()["corner_failures"] == list(p.corner_failures)
