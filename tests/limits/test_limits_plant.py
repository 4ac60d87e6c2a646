"""The oracle's CasADi plant is fmu_src.model's plant: equal to 1e-12 at random states.

rigs/limits/plant.py is a second spelling of the equations (CasADi symbols cannot go through
``math``); this test is what keeps it one copy in meaning. Every function is compared with
its fmu_src.model counterpart on the light and heavy plants and on plants with every
optional term switched on (dry friction, the stop absorber, the motor lag), at states
inside and deep inside both joint stops.
"""

from __future__ import annotations

import numpy as np
import pytest

ca = pytest.importorskip("casadi")  # the `limits` extra (pyproject.toml)

from fmu_src.model import dynamics, integrate, kinematics, stops  # noqa: E402
from fmu_src.model.params import plant_params  # noqa: E402
from rigs.limits import plant as cp  # noqa: E402
from rigs.limits.problem import Grid, SwingProblem  # noqa: E402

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
def test_model_equals_fmu_src(name):
    """TwoLink's rhs, impact variables and path signals are fmu_src.model's."""
    p = PLANTS[name]
    m = cp.TwoLink(p, stop_peak_max=300.0, start=([0.0] * 4, [0.0] * 4))
    x, u = ca.SX.sym("x", m.nx), ca.SX.sym("u", 2)
    f = ca.Function("f", [x, u], [m.rhs(x, u), m.theta(x), m.dtheta(x), m.v_x(x), m.path(x)])
    rng = np.random.default_rng(3)
    for row in _states(100):
        xs = [float(v) for v in row[:4]] + [0.0] * (m.nx - 4)
        tau = [float(v) for v in rng.uniform(-100, 100, 2)]
        dx, theta, dtheta, vx, path = (np.asarray(v).ravel() for v in f(xs, tau))
        for g, r in zip(dx, dynamics.rhs(tuple(xs[:4]), tau[0], tau[1], p)):
            _close(g, r)
        th, dth = kinematics.pseudo_link(*xs[:4], p)
        _close(theta[0], th)
        _close(dtheta[0], dth)
        _close(vx[0], kinematics.club_head(*xs[:4], p)[2])
        _close(path[0], xs[0])
        _close(path[1], stops.stop_torque(xs[1], xs[3], p))


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_interval_with_a_held_command_is_the_plant_step(name):
    """The problem's interval integrator with u0 = u1 is fmu_src's RK4 (or, with the motor
    lag, lagged_rk4: exact lag per substep, the joints under its mean) with that command."""
    p = PLANTS[name]
    m = cp.TwoLink(p, stop_peak_max=300.0, start=([0.0] * 4, [0.0] * 4))
    F = SwingProblem(m, theta_f=4.0, grid=Grid(substeps=5)).interval()
    rng = np.random.default_rng(5)
    for row in _states(40):
        # a few degrees into the stops at most, moderate speeds: 5 substeps of 2 ms resolve
        # them (deep in a stop both integrators blow up alike, to NaN)
        x = (float(row[0]), 0.79 * float(row[1]), 0.2 * float(row[2]), 0.2 * float(row[3]))
        lag = tuple(float(v) for v in rng.uniform(-50, 50, 2))
        u = tuple(float(v) for v in row[4:6])
        dt = 0.01
        x_end, path = F(list(x) + (list(lag) if m.lag else []), u, u, dt)
        x_end = np.asarray(x_end).ravel()
        if m.lag:
            ref, ref_lag, _ = integrate.lagged_rk4(x, lag, u[0], u[1], p, dt, 5)
            for g, r in zip(x_end[4:], ref_lag):
                _close(g, r)
        else:
            ref = integrate.rk4(x, u[0], u[1], p, dt, 5)
        for g, r in zip(x_end[:4], ref):
            _close(g, r)
        _close(np.asarray(path)[0, -1], ref[0])


def test_motor_lag_equals_fmu_src():
    a, c, dt, T = ca.SX.sym("a"), ca.SX.sym("c"), ca.SX.sym("dt"), ca.SX.sym("T")
    f = ca.Function("lag", [a, c, dt, T], [ca.vertcat(*cp.motor_lag(a, c, dt, T))])
    for args in ((0.0, 100.0, 1e-3, 2e-3), (-40.0, 3.0, 4e-4, 1e-2), (7.0, -7.0, 0.01, 1e-3)):
        got = np.asarray(f(*args)).ravel()
        for g, r in zip(got, dynamics.motor_lag(*args)):
            _close(g, r)
