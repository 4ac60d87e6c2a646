"""The monolithic references (rigs.plan.reference) and the offline planner (rigs.plan.planner).

Pure Python, no FMUs: the sampled reference (the co-simulation's exact timing) against the
continuous one (the law inside solve_ivp), the sampled reference's failure report, and the
energy-margin planner's convergence on the paper's 27 m/s swing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src.model.params import controller_params, plant_params, plant_setup
from rigs.plan.planner import plan_energy_margin
from rigs.plan.reference import SimulationError, simulate_continuous, simulate_sampled
from rigs.verify.metrics import swing_metrics

STATE = ("theta1", "theta2", "dtheta1", "dtheta2")


def _metrics(data, pc, pm):
    return swing_metrics(data, pc.theta_f, pm.tau1_max, pm.tau2_max)


def _stateless(pm, pc):
    """The law without its sampled state (fix 5): slew limits and the hold preference off.
    The continuous reference has no previous command, so this is what it evaluates."""
    return (pm._replace(tau1_rate_max=1e9, tau2_rate_max=1e9), pc._replace(alloc_hold_T=0.0))


@pytest.mark.parametrize("mode", (0.0, 1.0), ids=("literal", "planned"))
def test_sampled_matches_continuous_impact_speed(mode):
    pm, pc = _stateless(plant_params(), controller_params(mode=mode))
    setup = plant_setup()
    sampled = simulate_sampled(pc, pm, setup, t_end=1.5)
    continuous = simulate_continuous(pc, pm, setup, t_end=1.5)
    m_s, m_c = _metrics(sampled, pc, pm), _metrics(continuous, pc, pm)
    assert math.isfinite(m_s.t_impact) and math.isfinite(m_c.t_impact)  # both reach impact
    # the coupling error of holding the torques over the 1 ms macro step: 0.5 % in literal
    # mode (measured 0.18 %), 1 % in planned mode (measured 0.80 %, first order in h)
    tol = 5e-3 if mode < 0.5 else 1e-2
    assert abs(m_s.v_impact / m_c.v_impact - 1.0) < tol
    assert abs(m_s.vx_impact / m_c.vx_impact - 1.0) < tol
    # the continuous rows lie on the rig's 1 ms grid up to t_end (round-off of k * 1e-3)
    t = continuous["time"]
    assert np.allclose(t, 1e-3 * np.round(t / 1e-3), rtol=0.0, atol=1e-12)
    assert abs(t[-1] - 1.5) < 1e-12 and np.all(np.diff(t) > 0)  # same grid end, ordered


def test_sampled_reference_reports_divergence_with_partial_rows():
    # 10 ms RK4 substeps (the table's largest) and a 20 ms macro step: the stop contact
    # (~400 rad/s) is beyond RK4's stability limit omega*dt < 2.8, the state blows up
    pm, pc = plant_params(), controller_params(mode=0.0)
    setup = plant_setup(h_int_max=1e-2)
    h, t_end = 0.02, 3.0
    with pytest.raises(SimulationError) as exc:
        simulate_sampled(pc, pm, setup, h=h, t_end=t_end)
    err = exc.value
    assert "not finite" in str(err) and "t = " in str(err)  # says what and when
    part = err.partial
    assert part is not None and 1 <= len(part) < int(round(t_end / h)) + 1  # stopped early
    assert part.dtype.names[0] == "time"  # the rigs' result array, time first
    # rows up to the failure are kept, on the grid t_k = k h (round-off of k * 0.02)
    assert np.allclose(part["time"], h * np.arange(len(part)), rtol=0.0, atol=1e-12)
    for name in STATE:
        assert np.all(np.isfinite(part[name]))  # only finite states are recorded
    t_fail = float(str(err).split("t = ")[1].split(" s")[0])
    assert abs(t_fail - (part["time"][-1] + h)) < 1e-6  # the next step, printed to 6 digits


@pytest.mark.parametrize("variant", ("light", "heavy"))
def test_planner_hits_27_m_s(variant):
    pm, setup = plant_params(variant=variant), plant_setup()
    pc = controller_params(v_x=27.0, speed_loop=0.0, start_push=0.0)  # fixes 11, 12 off
    plan = plan_energy_margin(pc, pm, setup)
    assert plan.converged
    assert abs(plan.vx_impact / 27.0 - 1.0) < 2e-3  # the planner's own 0.2 % criterion
    # independent check: a fresh planned-mode run with the margin found gives the same speed
    data = simulate_sampled(pc._replace(mode=1.0, E_margin=plan.E_margin), pm, setup,
                            t_end=2.5)
    vx = _metrics(data, pc, pm).vx_impact
    assert abs(vx / 27.0 - 1.0) < 2e-3  # 0.2 %, as the planner promises
    assert abs(vx - plan.vx_impact) < 1e-9  # same deterministic run, same number


def test_literal_mode_at_quarter_ms_matches_the_continuous_law():
    # issue 10 item 6: the printed a, b, c and the continuous-time start (theta = 0 moving
    # backward is before impact) make the sampled literal law converge to the continuous
    # one: within 0.2 % in impact speed and 2 ms in impact time at h = 0.25 ms (measured
    # -0.07 % and 1.2 ms; the zero-order hold is first order in h)
    pm, pc, setup = plant_params(), controller_params(mode=0.0), plant_setup()
    sampled = simulate_sampled(pc, pm, setup, h=2.5e-4, t_end=1.5)
    continuous = simulate_continuous(pc, pm, setup, t_end=1.5)
    m_s, m_c = _metrics(sampled, pc, pm), _metrics(continuous, pc, pm)
    assert abs(m_s.vx_impact / m_c.vx_impact - 1.0) < 2e-3
    assert abs(m_s.t_impact - m_c.t_impact) < 2e-3
    assert sampled["E_star"][0] == continuous["E_star"][0]  # the start is before impact
