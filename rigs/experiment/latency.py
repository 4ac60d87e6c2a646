"""The plan as the robot's controller sends it: latency compensation (issue 23).

A real robot's loop has latencies the controls engineer measures once (a step response): the
command reaches the motor ``n_c`` steps late and the motor's current loop lags it by
``T_m``; the measurement is ``n_s`` steps old when it arrives. Tracking the plan on the
clock then runs the robot behind it, and the PD fights the lag as if it were an error
(with 1 ms each way and a 2 ms motor lag, the light club's hitting speed falls 2.5 % more).

:func:`compensate_latency` shifts the plan on its own grid: the feedforward torque is sent
``round((n_c h + T_m) / h)`` steps early (the last held at the end), the measured angles
are compared with the reference of ``n_s`` steps before and the measured speeds with the
reference of ``n_s`` steps plus the speed estimate's lag before
(:func:`fmu_src.model.integrate.velocity_lag`: the filtered difference's 2 ms cost the
light club another 1.5 %; the first sample held at the start). The time column and the
plan's own run are unchanged; the header records the shifts as ``plan.ff_advance``,
``plan.ref_delay`` and ``plan.speed_ref_delay`` [s].
"""

from __future__ import annotations

from fmu_src.model.integrate import velocity_lag
from fmu_src.model.params import plant_params
from fmu_src.model.tracking import Plan


def compensate_latency(plan: Plan, h: float, advance: float, delay: float,
                       speed_delay: float) -> Plan:
    """``plan`` with its feedforward ``advance`` [s] early, its angle reference ``delay``
    [s] and its speed reference ``speed_delay`` [s] late, each rounded to whole steps ``h``
    [s]; ``plan`` itself if all round to 0."""
    a, d, ds = round(advance / h), round(delay / h), round(speed_delay / h)
    if a == 0 and d == 0 and ds == 0:
        return plan
    n = len(plan.t)

    def shifted(col, s):
        return tuple(col[min(max(k + s, 0), n - 1)] for k in range(n))

    head = tuple(plan.header) + (("plan.ff_advance", repr(a * h), "s"),
                                 ("plan.ref_delay", repr(d * h), "s"),
                                 ("plan.speed_ref_delay", repr(ds * h), "s"))
    return Plan(plan.t, shifted(plan.tau1, a), shifted(plan.tau2, a), shifted(plan.th1, -d),
                shifted(plan.th2, -d), shifted(plan.dth1, -ds), shifted(plan.dth2, -ds), head)


def robot_latency(robot: dict, h: float) -> tuple[float, float, float]:
    """``(advance, delay, speed_delay)`` [s] of the robot's plant parameter overrides
    ``robot`` (:func:`rigs.robots.mismatch.robot_overrides`) at macro step ``h``: the
    command delay plus the motor lag; the sensor delay; the sensor delay plus the speed
    estimate's lag."""
    p = plant_params(**robot)
    return (p.command_delay + p.motor_lag, p.sensor_delay,
            p.sensor_delay + velocity_lag(h, p))
