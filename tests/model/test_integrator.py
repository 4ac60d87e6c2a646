"""Accuracy of the plant's internal integrator (fmu_src.model.integrate), pure Python.

The plant FMU advances its state with classical RK4 on ``substeps(h, h_int_max)`` fixed
substeps per communication step. These tests check that the default substep is accurate
on the paper's swing (against an eight times finer substep) and that ``rk4`` converges with
order 4 on a smooth segment.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.params import DEG, controller_params, plant_params, plant_setup
from rigs.plan.reference import simulate_sampled
from rigs.verify.metrics import swing_metrics

FINE = 1.25e-4  # s, one eighth of the default substep


def test_substeps_cover_the_step():
    # n substeps of h/n never exceed h_int_max, and one more would be unnecessary
    for h, hmax in ((1e-3, 1e-3), (1e-3, 1.25e-4), (0.05, 1e-2), (1e-3, 3e-4), (2e-3, 1e-3)):
        n = substeps(h, hmax)
        assert h / n <= hmax * (1 + 1e-9)  # the 1e-9 slack of substeps() for h/hmax ~ int
        assert n == 1 or h / (n - 1) > hmax  # the smallest such n


@pytest.mark.parametrize("mode", (0.0, 1.0), ids=("literal", "planned"))
def test_default_substep_matches_fine_substep_on_the_swing(mode):
    # no top of the backswing (fix 11's theta_top = 0): a deep one, into the clockwise stop
    pm, pc = plant_params(), controller_params(mode=mode, theta_top=0.0)
    coarse_setup = plant_setup()
    fine_setup = plant_setup(h_int_max=FINE)
    assert substeps(1e-3, coarse_setup.h_int_max) == 1  # the default: one substep per step
    coarse = simulate_sampled(pc, pm, coarse_setup, t_end=2.0)
    fine = simulate_sampled(pc, pm, fine_setup, t_end=2.0)
    m_c = swing_metrics(coarse, pc.theta_f, pm.tau1_max, pm.tau2_max)
    m_f = swing_metrics(fine, pc.theta_f, pm.tau1_max, pm.tau2_max)
    # the swing exercises the stiff part: an impact and a stop contact
    peak = max(m_f.stop_cw_peak, -m_f.stop_ccw_peak)
    assert math.isfinite(m_f.t_impact) and peak > 10.0  # N.m, a real contact, not a graze
    d_angle = max(float(np.max(np.abs(coarse[n] - fine[n]))) for n in ("theta1", "theta2"))
    # 1e-3 rad: well below anything a plot or a metric of the swing would resolve
    assert d_angle < 1e-3
    # 0.05 %: an order below the 0.5 % coupling error the rigs are compared with
    assert abs(m_c.v_impact / m_f.v_impact - 1.0) < 5e-4
    assert abs(m_c.vx_impact / m_f.vx_impact - 1.0) < 5e-4


def _smooth_segment_error(p, x0, tau1, tau2, T, n, ref):
    x = rk4(x0, tau1, tau2, p, T, n)
    return max(abs(a - b) for a, b in zip(x, ref))


@pytest.mark.parametrize("variant", ("light", "heavy"))
def test_rk4_is_fourth_order_on_a_smooth_segment(variant):
    p = plant_params(variant=variant)
    x0, tau1, tau2, T = (0.3, 0.2, 1.0, -0.5), 5.0, 1.0, 0.2
    # the segment stays in the free range (no stop kink, torques held): the flow is smooth
    x = x0
    for _ in range(200):
        x = rk4(x, tau1, tau2, p, T / 200, 1)
        assert abs(x[1]) < 120.0 * DEG
    ref = rk4(x0, tau1, tau2, p, T, 1280)  # error ~(1/64)^4 of the n = 20 one: negligible
    e = [_smooth_segment_error(p, x0, tau1, tau2, T, n, ref) for n in (20, 40, 80)]
    assert e[2] > 1e3 * 1e-15  # still far above round-off, so the ratio measures truncation
    for coarse, fine in zip(e, e[1:]):
        # 2^4 = 16 for a 4th-order method; [10, 22] allows the next-order term at 10 ms
        assert 10.0 <= coarse / fine <= 22.0
