"""The oracle on cases with a known answer (issue 22 item 6).

* One link on a torque-limited motor, no gravity, no friction, from rest at th = 0 to the
  impact at th = 0 inside th >= th_min: the kinetic energy at impact is the work since the
  last turning point th_r >= th_min, at most tau_max |th_min|, so the best swing is
  bang-bang (back at -tau_max, brake and swing through at +tau_max from th_min / 2) and
  v_max = l sqrt(2 tau_max |th_min| / I), by hand.
* The light club (the planner's passing 27 m/s swing is a lower bound on v_max) is in
  test_limits_cli.py, through the command a user runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("casadi")  # the `limits` extra (pyproject.toml)

from rigs.limits.plant import SingleLink  # noqa: E402
from rigs.limits.problem import Grid, SwingProblem  # noqa: E402


def test_single_link_bang_bang_by_hand():
    I, tau, th_min, l = 0.8, 12.0, -2.5, 0.9
    v_hand = l * math.sqrt(2.0 * tau * abs(th_min) / I)  # 7.794 m/s
    m = SingleLink(I=I, tau_max=tau, th_min=th_min, th_max=3.0, l=l)
    opt = SwingProblem(m, theta_f=0.0, grid=Grid(n_pre=40, n_post=0, substeps=2,
                                                 t_impact_max=4.0)).solve()
    assert opt.converged, opt.status
    # 0.1 %: the range is enforced at the RK4 substeps only, so the grid's optimum may dip
    # a little below th_min between them and gain that much work (it converges from above:
    # 0.14 % at 20 intervals, 0.03 % at 40, 0.007 % at 80)
    assert v_hand * (1 - 1e-4) <= opt.v_max <= v_hand * (1 + 1e-3), (opt.v_max, v_hand)
    # from the last turning point (at th_min) to the impact: full forward torque
    turn = int(np.flatnonzero(opt.x[:-1, 1] <= 0.0)[-1]) + 1
    assert opt.x[turn, 0] == pytest.approx(th_min, abs=1e-2)  # the turn falls between nodes
    assert np.all(opt.u[turn + 1:opt.k_impact + 1, 0] >= tau * (1 - 1e-4))
    assert {"tau_max", "th_min"} <= set(opt.binding)


def test_single_link_with_gravity_by_energy():
    """With gravity the bound is the work plus the fall from the turning point: the best
    swing turns at th_min (if the motor can get there) and v^2 = 2 (tau |th_min| +
    m g lc (1 - cos th_min)) l^2 / I."""
    I, tau, th_min, m_, lc, g = 1.0, 30.0, -1.5, 2.0, 0.4, 9.81
    v_hand = math.sqrt(2.0 * (tau * abs(th_min) + m_ * g * lc * (1 - math.cos(th_min))) / I)
    model = SingleLink(I=I, tau_max=tau, th_min=th_min, th_max=3.0, m=m_, lc=lc, g=g)
    opt = SwingProblem(model, theta_f=0.0, grid=Grid(n_pre=40, n_post=0, substeps=3,
                                                     t_impact_max=4.0)).solve()
    assert opt.converged, opt.status
    assert opt.v_max == pytest.approx(v_hand, rel=1e-3)  # as above: the sampled range
