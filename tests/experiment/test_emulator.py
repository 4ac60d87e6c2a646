"""The emulated robot's sensing and drives (issue 23): each plant parameter's effect pinned
on the plant class in-process (as tests/experiment/test_experiment.py runs it).

- ``command_delay`` / ``sensor_delay``: the applied command and the published measurement
  are exactly those of the declared number of steps before; a partial step is refused.
- ``velocity_estimate``: the difference estimate stays within its documented bound
  (fmu_src.model.integrate: A (T + h/2) + dq/h), the observer converges.
- ``motor_constant_error*``: the applied torque is the saturated command times 1 + error.
- FMU state: a saved and restored state replays the delayed, estimated run bit for bit.
"""

from __future__ import annotations

import math

import pytest

from fmu_src.model.integrate import delay_steps, estimate_velocity, observer_gains
from fmu_src.model.params import plant_params
from tests.experiment.test_experiment import H, _plant_class, run_plant

TAU = (20.0, -2.0)


def test_torque_constant_error_scales_the_applied_torque():
    ideal = run_plant(5, (30.0, 50.0))  # the wrist saturates at 10 N.m
    kt = run_plant(5, (30.0, 50.0), motor_constant_error1=0.05, motor_constant_error2=-0.03)
    for (yi, _), (yk, _) in zip(ideal[1:], kt[1:]):
        assert yk["tau1_applied"] == pytest.approx(1.05 * yi["tau1_applied"], rel=1e-15)
        assert yk["tau2_applied"] == pytest.approx(0.97 * 10.0, rel=1e-15)  # after the limit
        assert yk["saturated"] == yi["saturated"]
    assert kt[-1][1][0] > ideal[-1][1][0]  # the stronger shoulder is ahead


@pytest.mark.parametrize("n", (1, 2))
def test_command_delay_applies_the_command_of_n_steps_ago(n):
    P = _plant_class()(instance_name="t")
    P._set_parameter("command_delay", n * H)
    P.setup_experiment(0.0)
    P.exit_initialization_mode()
    cmds = [(1.0 + k, -0.1 * k) for k in range(8)]
    applied = []
    for k, (t1, t2) in enumerate(cmds):
        P._set_input("tau1", t1)
        P._set_input("tau2", t2)
        assert P.do_step(k * H, H)
        out = dict(zip(P._output_names, P.outputs()))
        applied.append((out["tau1_applied"], out["tau2_applied"]))
    assert applied == [(0.0, 0.0)] * n + cmds[:len(cmds) - n]


@pytest.mark.parametrize("n", (1, 2))
def test_sensor_delay_publishes_the_measurement_of_n_steps_ago(n):
    ideal = run_plant(30, TAU, encoder_counts=2.0 ** 12)
    late = run_plant(30, TAU, encoder_counts=2.0 ** 12, sensor_delay=n * H)
    keys = ("theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head", "v_head_x")
    for k, (y, x) in enumerate(late):
        assert x == ideal[k][1]  # the robot itself is not delayed
        src = ideal[max(k - n, 0)][0]
        assert tuple(y[c] for c in keys) == tuple(src[c] for c in keys)
        assert y["tau1_applied"] == ideal[k][0]["tau1_applied"]


def test_a_partial_step_delay_is_refused():
    assert delay_steps(2e-3, 1e-3, "d") == 2 and delay_steps(0.0, 1e-3, "d") == 0
    with pytest.raises(ValueError, match=r"sensor_delay = 0.0015 s is not a whole number"):
        delay_steps(1.5e-3, 1e-3, "sensor_delay")
    P = _plant_class()(instance_name="t")
    P._set_parameter("sensor_delay", 1.5e-3)
    P.setup_experiment(0.0)
    P.exit_initialization_mode()
    assert not P.do_step(0.0, H)


@pytest.mark.parametrize("T", (0.0, 1e-3, 2e-3, 5e-3))
def test_difference_estimate_is_within_its_documented_bound(T):
    counts = 2.0 ** 16
    dq = 2 * math.pi / counts
    p = plant_params(velocity_estimate=1.0, velocity_filter=T)
    # a chirp: speed 3 sin(w t), w up to 40 rad/s, |acceleration| <= A
    w, amp, A = 40.0, 3.0, 120.0

    def theta(t):
        return -amp / w * math.cos(w * t)

    def q(t):
        return round(theta(t) / dq) * dq

    est = (q(0.0), q(0.0), amp * math.sin(0.0), 0.0)
    worst = 0.0
    for k in range(1, 3000):
        t = k * H
        est = estimate_velocity(est, q(t), q(t), H, p)
        if t > 10 * T + H:  # after the start transient
            worst = max(worst, abs(est[2] - amp * math.sin(w * t)))
    bound = A * (T + H / 2) + dq / H
    assert worst <= bound
    assert worst > 0.3 * bound  # and the bound is not loose by orders of magnitude


def test_observer_converges_to_the_speed():
    p = plant_params(velocity_estimate=2.0, observer_bandwidth=300.0)
    a, b = observer_gains(H, 300.0)
    z0 = math.exp(-300.0 * H)  # its error recursion's double pole
    assert (2 - a - b, 1 - a) == pytest.approx((2 * z0, z0 * z0), rel=1e-12)
    est = (0.0, 0.0, 0.0, 0.0)
    for k in range(1, 200):  # constant speed 2 rad/s, exact angles
        est = estimate_velocity(est, 2.0 * k * H, -2.0 * k * H, H, p)
    assert est[2] == pytest.approx(2.0, abs=1e-9) and est[3] == pytest.approx(-2.0, abs=1e-9)


def test_estimated_speeds_only_change_the_measurement():
    ideal = run_plant(200, TAU, encoder_counts=2.0 ** 16)
    est = run_plant(200, TAU, encoder_counts=2.0 ** 16, velocity_estimate=1.0)
    assert [x for _, x in est] == [x for _, x in ideal]
    errs = [abs(ye["dtheta1"] - yi["dtheta1"]) for (ye, _), (yi, _) in zip(est, ideal)]
    assert 0.0 < max(errs[20:]) < 0.5


def test_fmu_state_replays_the_sensing():
    params = dict(encoder_counts=2.0 ** 16, velocity_estimate=1.0, sensor_delay=H,
                  command_delay=2 * H)
    P = _plant_class()(instance_name="t")
    for k, v in params.items():
        P._set_parameter(k, v)
    P.setup_experiment(0.0)
    P.exit_initialization_mode()

    def step(k):
        P._set_input("tau1", 5.0 + k)
        P._set_input("tau2", -0.5)
        assert P.do_step(k * H, H)
        return tuple(P.outputs())

    for k in range(10):
        step(k)
    state = P._get_fmu_state()
    a = [step(k) for k in range(10, 20)]
    P._set_fmu_state(state)
    b = [step(k) for k in range(10, 20)]
    assert a == b


@pytest.mark.parametrize("code, T", ((1.0, 2e-3), (1.0, 0.0), (2.0, 0.0)))
def test_velocity_lag_is_the_estimate_s_lag_under_constant_acceleration(code, T):
    from fmu_src.model.integrate import velocity_lag

    p = plant_params(velocity_estimate=code, velocity_filter=T, observer_bandwidth=300.0)
    est, A = (0.0, 0.0, 0.0, 0.0), 100.0
    for k in range(1, 500):
        est = estimate_velocity(est, 0.5 * A * (k * H) ** 2, 0.0, H, p)
    lag = (A * 499 * H - est[2]) / A
    assert lag == pytest.approx(velocity_lag(H, p), rel=0.02)
