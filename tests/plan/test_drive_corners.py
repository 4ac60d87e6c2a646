"""The drive's corner robots (rigs.plan.drive_corners): the motor lag and the command
delay of the default uncertainty set, which the sampled reference does not model."""

from __future__ import annotations

import numpy as np

from fmu_src.model.params import controller_params, plant_params, plant_setup
from rigs.plan.drive_corners import drive_corners, periods_of, run_drive_corner
from rigs.plan.robust import corner_robots
from rigs.plan.timing import simulate_delayed
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY

PC = controller_params(mode=1.0, E_margin=1.0)
H, T_END = 1e-3, 0.8  # the downswing's first part: the lag and the delay act from the start


def test_the_default_set_has_a_lag_and_a_delay_corner():
    """Issue 21's default set names a motor lag T x0.5..x2 (0..4 ms on a lag-free model)
    and one macro step of command delay: each must be a corner the plan is judged on."""
    pm = plant_params()
    got = [(n, r.motor_lag, d) for n, r, d in drive_corners(pm, DEFAULT_UNCERTAINTY)]
    assert got == [("motor_lag 4 ms", 4e-3, 0.0), ("command delay +1 ms", 0.0, 1e-3)]
    names = [c.name for c in corner_robots(pm)]
    assert names[-2:] == ["motor_lag 4 ms", "command delay +1 ms"] and len(names) == 20


def test_periods_round_a_delay_up_to_whole_macro_steps():
    """A delay shorter than a step still delays the command by one (a fieldbus cycle
    does not split a controller period)."""
    assert [periods_of(d, 2e-3) for d in (0.0, 1e-3, 2e-3, 2.5e-3)] == [0, 1, 1, 2]


def test_the_delay_corner_is_the_jacobi_loop_of_the_delayed_reference():
    """One period of command delay on the batch core (its Jacobi loop) must be the
    delayed sampled reference with one period (both: the command of x_k acts over step
    k + 1), so the corner means what its name says."""
    pm, setup = plant_params(), plant_setup()
    a = run_drive_corner(PC, pm, setup, pm, 1e-3, H, T_END)
    b = simulate_delayed(PC, pm, setup, 1, h=H, t_end=T_END)
    assert len(a) == len(b) == round(T_END / H) + 1
    for col in ("theta1", "theta2", "dtheta1", "dtheta2", "tau1", "tau2", "v_head_x"):
        np.testing.assert_allclose(a[col], b[col], rtol=0, atol=1e-9, err_msg=col)


def test_the_lag_corner_lags_the_applied_torque():
    """On the lag corner the applied torque follows the command through T dtau/dt =
    tau_cmd - tau: it must trail the command (and so differ from the lag-free run)."""
    pm, setup = plant_params(), plant_setup()
    lagged = drive_corners(pm, DEFAULT_UNCERTAINTY)[0][1]
    d = run_drive_corner(PC, pm, setup, lagged, 0.0, H, T_END)
    gap = np.abs(d["tau1"] - d["tau1_cmd"])
    assert gap.max() > 1.0  # N.m: the lag shows where the command moves fast
    free = run_drive_corner(PC, pm, setup, pm, 0.0, H, T_END)
    assert not np.array_equal(d["theta1"], free["theta1"])
