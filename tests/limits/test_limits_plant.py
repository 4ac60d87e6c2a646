"""The oracle's CasADi plant is fmu_src.model's plant: equal to 1e-12 at random states.

rigs/limits/plant.py is a second spelling of the equations (CasADi symbols cannot go through
``math``); this test is what keeps it one copy in meaning. Every function is compared with
its fmu_src.model counterpart on the light and heavy plants and on plants with every
optional term switched on (dry friction, the stop absorber, the motor lag), at states
inside and deep inside both joint stops.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

ca = pytest.importorskip("casadi")  # the `limits` extra (pyproject.toml)

from fmu_src.model import dynamics, kinematics, stops  # noqa: E402
from fmu_src.model.params import plant_params  # noqa: E402
from rigs.limits import plant as cp  # noqa: E402

#: relative agreement required; the two spellings do the same float operations in the same
#: order, so they differ by round-off of a few ulp (1e-16) at most
TOL = 1e-12

PLANTS = {
    "light": plant_params(),
    "heavy": plant_params(variant="heavy"),
    "every_term": plant_params(tau_c1=0.8, tau_c2=0.3, tau_s1=1.5, tau_s2=0.2, c_stop=0.4,
                               motor_lag=0.004, l2=0.7, g=9.7),
}


def _states(n=300, seed=7):
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(-4.0, 4.0, n), rng.uniform(-2.9, 2.9, n),
                         rng.uniform(-40.0, 40.0, n), rng.uniform(-60.0, 60.0, n),
                         rng.uniform(-100.0, 100.0, n), rng.uniform(-10.0, 10.0, n)])
    x[:5, 1] = [-2.0944, -2.2, 2.0944, 2.3, 0.0]  # at and inside both stops' starts
    x[5:9, 3] = [0.0, 1e-4, -1e-4, 0.02]          # near rest: the dry-friction slopes
    return x


def _close(a, b):
    a, b = float(a), float(b)
    assert abs(a - b) <= TOL * max(1.0, abs(b)), (a, b)


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_every_function_equals_fmu_src(name):
    p = PLANTS[name]
    s = ca.SX.sym("s", 6)
    th1, th2, w1, w2, t1, t2 = (s[i] for i in range(6))
    sym = ca.Function("plant", [s], [ca.vertcat(
        *cp.mass_matrix(th2, p), *cp.bias(th1, th2, w1, w2, p), *cp.dry_friction(w1, w2, p),
        cp.stop_torque(th2, w2, p), *cp.accelerations(th1, th2, w1, w2, t1, t2, p),
        cp.pseudo_theta(th1, th2, p), cp.pseudo_dtheta(th2, w1, w2, p),
        *cp.club_head(th1, th2, w1, w2, p))])
    for row in _states():
        a1, a2, d1, d2, u1, u2 = (float(v) for v in row)
        ref = (*dynamics.mass_matrix(a2, p), *dynamics.bias(a1, a2, d1, d2, p),
               *dynamics.dry_friction(d1, d2, p), stops.stop_torque(a2, d2, p),
               *dynamics.accelerations(a1, a2, d1, d2, u1, u2, p),
               *kinematics.pseudo_link(a1, a2, d1, d2, p), *kinematics.club_head(a1, a2, d1, d2, p))
        got = np.asarray(sym(row)).ravel()
        for g, r in zip(got, ref):
            _close(g, r)


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_model_rhs_equals_fmu_src_rhs(name):
    """TwoLink.rhs (what the problem integrates) is dynamics.rhs; with the motor lag the
    joints see the lag states and the lag follows T dtau_a/dt = tau_cmd - tau_a."""
    p = PLANTS[name]
    m = cp.TwoLink(p, stop_peak_max=300.0, start=([0.0] * 4, [0.0] * 4))
    x, u = ca.SX.sym("x", m.nx), ca.SX.sym("u", 2)
    f = ca.Function("f", [x, u], [m.rhs(x, u), m.theta(x), m.v_x(x), m.path(x)])
    rng = np.random.default_rng(3)
    for row in _states(100):
        xs = list(row[:4]) + ([float(v) for v in rng.uniform(-50, 50, 2)] if m.lag else [])
        cmd = [float(v) for v in rng.uniform(-100, 100, 2)]
        applied = xs[4:6] if m.lag else cmd
        dx, theta, vx, path = (np.asarray(v).ravel() for v in f(xs, cmd))
        ref = dynamics.rhs(tuple(xs[:4]), applied[0], applied[1], p)
        for g, r in zip(dx[:4], ref):
            _close(g, r)
        if m.lag:
            for i in range(2):
                _close(dx[4 + i], (cmd[i] - xs[4 + i]) / p.motor_lag)
        _close(theta[0], kinematics.pseudo_link(*xs[:4], p)[0])
        _close(vx[0], kinematics.club_head(*xs[:4], p)[2])
        _close(path[0], xs[0])
        _close(path[1], stops.stop_torque(xs[1], xs[3], p))
    assert math.isfinite(float(p.motor_lag))
