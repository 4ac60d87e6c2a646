"""The experiment's robot and what its controller knows (issue 23): the default mismatch
carries the delay, the estimated speeds and the torque-constant errors, recorded under the
issue's names; the sent plan is shifted by the robot's latencies on its own grid.
"""

from __future__ import annotations

import math

import pytest

from fmu_src.model.integrate import velocity_lag
from fmu_src.model.params import ParameterError, plant_params
from fmu_src.model.tracking import Plan
from rigs.experiment.latency import compensate_latency, robot_latency
from rigs.robots.mismatch import NO_MISMATCH, mismatch, mismatch_record, robot_overrides


def test_default_mismatch_has_the_delay_estimate_and_motor_error():
    mm = mismatch()
    assert mm["delay"] == 1e-3 and mm["velocity_estimate"] == "difference"
    assert (mm["motor_constant_error1"], mm["motor_constant_error2"]) == (0.03, -0.03)
    rec = mismatch_record(mm)
    assert rec["delay"] == 1e-3 and rec["velocity_estimate"] == "difference"
    assert rec["motor_constant_error"] == [0.03, -0.03]
    robot = robot_overrides(plant_params(), mm)
    assert robot["sensor_delay"] == robot["command_delay"] == 1e-3
    assert robot["velocity_estimate"] == 1.0
    plant_params(**robot)  # every override is a valid plant parameter
    off = robot_overrides(plant_params(), mismatch(**NO_MISMATCH))
    assert plant_params(**off) == plant_params()  # no mismatch: the ideal plant


def test_mismatch_checks_the_new_entries():
    assert mismatch(velocity_estimate=2)["velocity_estimate"] == "observer"
    with pytest.raises(ValueError, match="velocity_estimate"):
        mismatch(velocity_estimate="kalman")
    with pytest.raises(ParameterError, match="motor_constant_error2"):
        mismatch(motor_constant_error2=0.9)


def _plan(n=6):
    k = range(n)
    return Plan(tuple(0.1 * i for i in k), tuple(float(i) for i in k),
                tuple(-float(i) for i in k), tuple(10.0 + i for i in k),
                tuple(20.0 + i for i in k), tuple(30.0 + i for i in k),
                tuple(40.0 + i for i in k), (("format_version", "1", ""),))


def test_sent_plan_is_shifted_by_whole_steps():
    p = _plan()
    assert compensate_latency(p, 0.1, 0.0, 0.0, 0.01) is p  # all round to 0 steps
    s = compensate_latency(p, 0.1, 0.3, 0.1, 0.2)
    assert s.t == p.t
    assert s.tau1 == (3.0, 4.0, 5.0, 5.0, 5.0, 5.0)  # sent 3 steps early, the last held
    assert s.th1 == (10.0, 10.0, 11.0, 12.0, 13.0, 14.0)  # compared 1 step late
    assert s.dth2 == (40.0, 40.0, 40.0, 41.0, 42.0, 43.0)  # speeds 2 steps late
    assert dict((k, v) for k, v, _ in s.header)["plan.ff_advance"] == repr(0.30000000000000004)


def test_robot_latency_of_the_default_robot():
    h = 1e-3
    robot = robot_overrides(plant_params(), mismatch())
    adv, d, ds = robot_latency(robot, h)
    assert adv == pytest.approx(1e-3 + 2e-3) and d == 1e-3
    p = plant_params(velocity_estimate=1.0)  # the filter's 2 ms: mean age 1.54 ms + h/2
    assert velocity_lag(h, p) == pytest.approx(0.5 * h + h / math.expm1(0.5))
    assert ds == pytest.approx(1e-3 + velocity_lag(h, p))
