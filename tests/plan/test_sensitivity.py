"""The uncertainty set (rigs.robots.uncertainty) and the speed sensitivities of a swing
(rigs.plan.sensitivity, issue 21 item 5)."""

from __future__ import annotations

import math

import pytest

from fmu_src.model.params import ParameterError, plant_params
from rigs.plan.drive_corners import DRIVE, drive_impact_vx
from rigs.plan.scenarios import paper_scenario, plan
from rigs.plan.sensitivity import NOT_IN_REFERENCE, impact_vx, speed_sensitivity
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY, Uncertain, parse_uncertainty, robot_at


def test_parse_uncertainty_reads_factor_and_absolute_ranges():
    us = parse_uncertainty(["m2=0.7:1.3", "motor_lag=0:0.004:abs"])
    assert us == (Uncertain("m2", 0.7, 1.3), Uncertain("motor_lag", 0.0, 0.004, True))
    pm = plant_params()
    assert us[0].bounds(pm) == pytest.approx((0.7 * pm.m2, 1.3 * pm.m2), rel=1e-15)
    assert us[1].bounds(pm) == (0.0, 0.004)


@pytest.mark.parametrize("item, words", [
    ("m2", ["'m2'", "NAME=LO:HI"]),
    ("m2=a:b", ["LO and HI must be numbers"]),
    ("m2=1.2:0.8", ["lo = 1.2 > hi = 0.8"]),
    ("m2=0:1.2", ["factor lo = 0.0 must be > 0"]),
    ("mass=0.8:1.2", ["'mass' is not a plant parameter"]),
    ("m2=0.8:1.2:rel", ["NAME=LO:HI:abs"]),
])
def test_a_bad_uncertainty_names_the_item_and_the_form(item, words):
    with pytest.raises(ValueError) as err:
        parse_uncertainty([item])
    assert all(w in str(err.value) for w in words), str(err.value)


def test_a_range_beyond_the_parameters_own_is_refused():
    # the robot's value must be a valid plant parameter: lc2 x1000 is 310 m, above 5 m
    with pytest.raises(ParameterError, match="lc2"):
        Uncertain("lc2", 0.5, 1000.0).bounds(plant_params())
    with pytest.raises(TypeError, match="unknown plant parameter"):
        robot_at(plant_params(), {"mass": 1.0})


@pytest.fixture(scope="module")
def light():
    return plan(paper_scenario(), log=lambda *_: None)


def test_sensitivities_predict_a_small_change_to_first_order(light):
    # dv_x/dp from +-1 % central differences predicts a 3 % change of the robot's
    # parameter to within 30 % of the change itself (the response is smooth, not linear),
    # or within 0.04 m/s (0.15 %: the robust plan's m2 and lc2 responses, +0.007 and
    # +0.016 m/s for +3 %, are flat below the curvature's and the non-smoothness's reach)
    sc = light
    rows = speed_sensitivity(sc.pc, sc.model, sc.pm, sc.setup, h=sc.h)
    assert [r.name for r in rows] == [u.name for u in DEFAULT_UNCERTAINTY
                                      if u.name not in NOT_IN_REFERENCE or u.name in DRIVE]
    v0 = impact_vx(sc.pc, sc.model, sc.pm, sc.setup, sc.h)
    for r in rows:
        p = getattr(sc.pm, r.name)
        if r.name in DRIVE:  # 0 on the model: test_the_drive_rows_run_the_batch_core
            continue
        dv = impact_vx(sc.pc, sc.model, robot_at(sc.pm, {r.name: 1.03 * p}), sc.setup,
                       sc.h) - v0
        pred = r.dvx_dp * 0.03 * p
        assert abs(pred - dv) <= 0.3 * abs(dv) + 4e-2, (r.name, pred, dv)
        assert r.elasticity == pytest.approx(r.dvx_dp * p / v0, rel=1e-12)
        assert r.low < r.value < r.high and math.isfinite(r.vx_low) and math.isfinite(r.vx_high)


def test_the_drive_rows_run_the_batch_core(light):
    """The motor lag and the command delay are not in the sampled reference: their rows
    must be the batch core's impact speeds (the planner's drive corners), the delay's
    derivative the secant over its whole steps."""
    sc = light
    rows = {r.name: r for r in speed_sensitivity(sc.pc, sc.model, sc.pm, sc.setup, h=sc.h)}
    lag, delay = rows["motor_lag"], rows["command_delay"]
    assert lag.vx_high == drive_impact_vx(sc.pc, sc.model, sc.setup,
                                          robot_at(sc.pm, {"motor_lag": 4e-3}), 0.0, sc.h, 2.5)
    v_late = drive_impact_vx(sc.pc, sc.model, sc.setup, sc.pm, 1e-3, sc.h, 2.5)
    assert delay.vx_high == v_late and delay.vx_low == impact_vx(sc.pc, sc.model, sc.pm,
                                                                 sc.setup, sc.h)
    assert delay.dvx_dp == pytest.approx((v_late - delay.vx_low) / 1e-3, rel=1e-12)
    assert math.isnan(delay.elasticity) and math.isfinite(lag.dvx_dp)


def test_swing_prints_and_records_the_sensitivities(built_fmus, tmp_path, capsys):
    # golfrig swing on its own plant: one row per modelled uncertain parameter in
    # metrics.json, finite, and the printed table names each with its unit
    import json

    from conftest import run_main

    out = tmp_path / "out"
    rc, stdout, _ = run_main(capsys, "swing", "--fmu-dir", built_fmus["plant"].parent,
                             "--out", out, "--no-plots", "--quiet")
    assert rc == 0
    rows = json.loads((out / "metrics.json").read_text())["sensitivity"]
    assert [r["name"] for r in rows] == [u.name for u in DEFAULT_UNCERTAINTY
                                         if u.name not in NOT_IN_REFERENCE or u.name in DRIVE]
    assert all(math.isfinite(r["dvx_dp"]) and math.isfinite(r["vx_high"]) for r in rows)
    assert "speed sensitivity" in stdout and "dv_x/dp" in stdout and "m/s per kg" in stdout
