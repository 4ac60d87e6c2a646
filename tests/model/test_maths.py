"""Property tests of the shared maths in ``fmu_src`` (pure Python, no FMUs).

Each test states a physical or algebraic property of the arm dynamics, the joint stops,
the pseudo link or the control law and checks it at random states (hypothesis, bounded
examples) with an explicit tolerance whose reason is given on the assert line.

Where a property is about one of the package's formulas, the test computes the other side
independently (finite differences of the package's own functions, the documented formula
of the control law's target dynamics, the club head's geometry) rather than calling the
same expression twice.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import conftest
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fmu_src.model.control import (
    A1_MIN,
    ModelError,
    control_law,
    derive_b,
    finish_energy,
    impact_energy,
    law_coefficients,
    polynomial,
    posture_acceleration,
    target_energy_post,
)
from fmu_src.model.dynamics import (
    accelerations,
    bias,
    inverse_mass_matrix,
    kinetic_energy,
    mass_matrix,
    power_balance,
    rhs,
    total_energy,
)
from fmu_src.model.integrate import rk4
from fmu_src.model.kinematics import (
    a3_term,
    alpha,
    alpha_inverse,
    club_head,
    dalpha,
    pseudo_length_sq,
    pseudo_link,
)
from fmu_src.model.params import DEG, controller_params, plant_params, plant_setup
from fmu_src.model.stops import stop_energy, stop_energy_phys, stop_torque, stop_torque_elastic

ROOT = Path(__file__).resolve().parents[2]
PI = math.pi
EPS = 2.220446049250313e-16  # IEEE double machine epsilon
SETTINGS = settings(max_examples=100, deadline=None)
VARIANTS = ("light", "heavy")


def real(lo, hi):
    """Finite floats in [lo, hi]."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


variants = st.sampled_from(VARIANTS)


def wide_limits(p):
    """The same plant with actuator limits at the table's upper bound: no limit is active."""
    return p._replace(tau1_max=1e4, tau2_max=1e4)


def central(f, x, h):
    """Central difference of a scalar function f at x with step h."""
    return (f(x + h) - f(x - h)) / (2.0 * h)


def ddtheta_of(x, tau1, tau2, p):
    """Pseudo-link acceleration from the joint accelerations, without a3_term.

    theta = th1 + alpha(th2) gives ddtheta = ddth1 + alpha'(th2) ddth2 + alpha''(th2) dth2^2;
    alpha' is ``dalpha`` (checked against alpha in test_pseudo_link) and alpha'' is its
    central difference. Returns ``(ddtheta, ddth1, ddth2, scale)`` where scale is the sum of
    the magnitudes of the terms (for relative tolerances).
    """
    th1, th2, dth1, dth2 = x
    dd1, dd2 = accelerations(th1, th2, dth1, dth2, tau1, tau2, p)
    k = dalpha(th2, p)
    k_prime = central(lambda s: dalpha(s, p), th2, 1e-6)
    curv = k_prime * dth2 * dth2
    return dd1 + k * dd2 + curv, dd1, dd2, abs(dd1) + abs(k * dd2) + abs(curv)


# ---------------------------------------------------------------- 1. mass matrix


def kinetic_energy_from_geometry(th1, th2, w1, w2, p):
    """½ Σ (m v_c² + I w²) from the centre-of-mass velocities (independent of mass_matrix)."""
    v1x, v1y = p.lc1 * math.cos(th1) * w1, p.lc1 * math.sin(th1) * w1
    w12 = w1 + w2
    v2x = p.l1 * math.cos(th1) * w1 + p.lc2 * math.cos(th1 + th2) * w12
    v2y = p.l1 * math.sin(th1) * w1 + p.lc2 * math.sin(th1 + th2) * w12
    return 0.5 * (p.m1 * (v1x * v1x + v1y * v1y) + p.I1 * w1 * w1
                  + p.m2 * (v2x * v2x + v2y * v2y) + p.I2 * w12 * w12)


@SETTINGS
@given(variant=variants, th1=real(-PI, PI), th2=real(-PI, PI))
def test_mass_matrix_symmetric_positive_definite(variant, th1, th2):
    p = plant_params(variant=variant)
    m11, m12, m22 = mass_matrix(th2, p)
    # M is the matrix of the kinetic-energy quadratic form (symmetric by polarisation):
    e10 = kinetic_energy_from_geometry(th1, th2, 1.0, 0.0, p)
    e01 = kinetic_energy_from_geometry(th1, th2, 0.0, 1.0, p)
    e11 = kinetic_energy_from_geometry(th1, th2, 1.0, 1.0, p)
    scale = m11 + m22
    assert abs(m11 - 2.0 * e10) <= 1e-13 * scale  # round-off of a few products at ~1 kg.m2
    assert abs(m22 - 2.0 * e01) <= 1e-13 * scale  # same
    assert abs(m12 - (e11 - e10 - e01)) <= 1e-13 * scale  # same; M12 = M21 from one form
    # positive definite: both eigenvalues > 0, with margin (physical: every link has inertia)
    tr, det = m11 + m22, m11 * m22 - m12 * m12
    lam_min = 0.5 * tr - math.sqrt(0.25 * tr * tr - det)
    assert lam_min > 1e-3 * tr  # cond(M) < 25 for both plants, so lam_min/tr > 0.04
    # M^-1 M = I
    n11, n12, n22 = inverse_mass_matrix(th2, p)
    prod = ((n11 * m11 + n12 * m12, n11 * m12 + n12 * m22),
            (n12 * m11 + n22 * m12, n12 * m12 + n22 * m22))
    for i in range(2):
        for j in range(2):
            # cond(M) < 25: the 2x2 inverse is exact to ~cond * eps
            assert abs(prod[i][j] - (1.0 if i == j else 0.0)) <= 1e-13
    # kinetic_energy is the same form: round-off of products at speeds ~1 rad/s
    assert abs(kinetic_energy(th2, 0.7, -1.3, p)
               - kinetic_energy_from_geometry(th1, th2, 0.7, -1.3, p)) <= 4e-13 * scale


# ---------------------------------------------------------------- 2. energy conservation


def _stop_stiffness(th2, p):
    """|d tau_st / d th2| [N.m/rad] of the elastic stop at th2 (central difference)."""
    return abs(central(lambda s: stop_torque_elastic(s, p), th2, 1e-7))


def _boundary_stiffness(p):
    """Jump of the stop stiffness at the two boundaries [N.m/rad] (torque is C0 there)."""
    return max(abs(stop_torque_elastic(p.cw_theta_lim - 1e-7, p)),
               abs(stop_torque_elastic(p.ccw_theta_lim + 1e-7, p))) / 1e-7


def _fastest_rate(x, p):
    """Largest rate of the linearised free arm at x [1/s]: joint speeds (Coriolis terms)
    plus sqrt(stiffness / smallest inertia) for gravity and the stop spring."""
    m11, m12, m22 = mass_matrix(x[1], p)
    tr, det = m11 + m22, m11 * m22 - m12 * m12
    lam_min = 0.5 * tr - math.sqrt(0.25 * tr * tr - det)
    k_grav = p.g * (p.m1 * p.lc1 + p.m2 * p.l1 + p.m2 * p.lc2)
    return abs(x[2]) + abs(x[3]) + math.sqrt((k_grav + _stop_stiffness(x[1], p)) / lam_min)


def _in_stop(th2, p):
    return th2 < p.cw_theta_lim or th2 > p.ccw_theta_lim


def _rk4_amplitude_error(z):
    """|exp(iz) - R(iz)|: RK4's local relative amplitude error on an oscillator with
    omega*dt = z, R the RK4 stability polynomial 1 + w + w^2/2 + w^3/6 + w^4/24."""
    w = 1j * z
    r = 1 + w * (1 + w / 2 * (1 + w / 3 * (1 + w / 4)))
    return abs(complex(math.cos(z), math.sin(z)) - r)


def _check_energy_conserved(x, p, dt, n_steps):
    """Integrate with zero torque; assert |E_k - E_0| within RK4's error bound at every step.

    Returns the largest |theta2| reached [rad].
    """
    E0 = total_energy(x, p)
    e_ref = E0 + p.g * (p.m1 * p.lc1 + p.m2 * p.l1 + p.m2 * p.lc2)  # size of the PE terms
    kappa = _boundary_stiffness(p)
    bound = 0.0
    th2_max = abs(x[1])
    for k in range(n_steps):
        x_new = rk4(x, 0.0, 0.0, p, dt, 1)
        rate = max(_fastest_rate(x, p), _fastest_rate(x_new, p))
        # smooth part: E ~ amplitude^2, so twice RK4's amplitude error at the fastest rate
        bound += 2.0 * E0 * _rk4_amplitude_error(rate * dt)
        if _in_stop(x[1], p) != _in_stop(x_new[1], p):
            # step across the stop boundary, where the stiffness jumps by kappa: the step
            # misplaces at most the kink's spring work 1/2 kappa (travel)^2
            bound += 0.5 * kappa * (x_new[1] - x[1]) ** 2
        x = x_new
        th2_max = max(th2_max, abs(x[1]))
        err = abs(total_energy(x, p) - E0)
        # bound above plus round-off of ~10 flops per step on energy terms of size e_ref
        assert err <= bound + 10 * (k + 1) * EPS * e_ref, (k, err, bound, x)
    return th2_max


@settings(max_examples=60, deadline=None)
@given(variant=variants, th1=real(-PI, PI), th2=real(-2.0, 2.0), dth1=real(-10.0, 10.0),
       dth2=real(-15.0, 15.0))
def test_energy_conserved_without_torque_and_friction(variant, th1, th2, dth1, dth2):
    p = plant_params(variant=variant, d1=0.0, d2=0.0, c_stop=0.0)
    dt = plant_setup().h_int_max  # the plant's default RK4 substep
    _check_energy_conserved((th1, th2, dth1, dth2), p, dt, int(round(0.3 / dt)))


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("direction", (-1.0, 1.0))
def test_energy_conserved_through_deep_stop_contact(variant, direction):
    p = plant_params(variant=variant, d1=0.0, d2=0.0, c_stop=0.0)
    dt = plant_setup().h_int_max
    x0 = (0.0, direction * 1.9, 0.0, direction * 16.0)  # wrist slammed in at 16 rad/s (R5)
    th2_max = _check_energy_conserved(x0, p, dt, 300)
    assert th2_max > 125.0 * DEG  # the trajectory really went into the stop (5 deg deep)


# ---------------------------------------------------------------- 3. power balance

torques1 = real(-100.0, 100.0)
torques2 = real(-10.0, 10.0)


#: Wrist range of the random states: up to 20 deg into the stops (~2 kN.m in the light
#: plant's stops, four times the swing's peak); deeper the exponential law is unphysical.
wrist = real(-140.0 * DEG, 140.0 * DEG)


@SETTINGS
@given(variant=variants, th1=real(-PI, PI), th2=wrist, dth1=real(-15.0, 15.0),
       dth2=real(-20.0, 20.0), tau1=torques1, tau2=torques2,
       c_stop=st.sampled_from((0.0, 0.7)))
def test_energy_rate_equals_power_balance(variant, th1, th2, dth1, dth2, tau1, tau2, c_stop):
    p = plant_params(variant=variant, c_stop=c_stop)
    x = (th1, th2, dth1, dth2)
    f = rhs(x, tau1, tau2, p)
    # dE/dt along the flow by the chain rule, dE/dx_i by central differences
    e_abs = total_energy(x, p) + p.g * (p.m1 * p.lc1 + p.m2 * p.l1 + p.m2 * p.lc2)
    dE, floor = 0.0, 0.0
    for i in range(4):
        h = 1e-6 * (1.0 + abs(x[i]))

        def e_i(s, i=i):
            return total_energy(tuple(s if j == i else x[j] for j in range(4)), p)

        dE += central(e_i, x[i], h) * f[i]
        floor += 20.0 * EPS * e_abs / h * abs(f[i])  # round-off of the difference quotient
    pb = power_balance(x, tau1, tau2, p)
    scale = (abs(tau1 * dth1) + abs(tau2 * dth2) + p.d1 * dth1 ** 2 + p.d2 * dth2 ** 2
             + abs(stop_torque(th2, dth2, p) * dth2) + 1.0)
    # truncation h^2 E^(3)/6 < 1e-8 of the power terms (KE is quadratic in the speeds)
    assert abs(dE - pb) <= 1e-7 * scale + floor


def test_power_balance_sees_the_absorber_in_the_stop():
    # the absorber loss counts only inside a stop: same speeds, one state in, one out
    p = plant_params(c_stop=0.7)
    inside = power_balance((0.0, 2.2, 1.0, 3.0), 0.0, 0.0, p)
    free = power_balance((0.0, 2.0, 1.0, 3.0), 0.0, 0.0, p)
    assert abs((free - inside) - 0.7 * 9.0) <= 1e-12  # exact products of short decimals


# ---------------------------------------------------------------- 4. joint stops

depths = real(1e-6, PI - 120.0 * DEG)


@SETTINGS
@given(variant=variants, th2=real(-120.0 * DEG, 120.0 * DEG))
def test_stop_torque_zero_inside_free_range(variant, th2):
    p = plant_params(variant=variant, c_stop=0.7)
    assert stop_torque_elastic(th2, p) == 0.0  # exactly zero: no stop force in free range
    assert stop_torque(th2, 5.0, p) == 0.0  # absorber acts inside the stops only
    assert stop_energy(th2, p) == 0.0  # nothing stored in the free range


@SETTINGS
@given(variant=variants, d_a=depths, d_b=depths)
def test_stop_torque_sign_and_monotonic(variant, d_a, d_b):
    p = plant_params(variant=variant)
    lo, hi = sorted((d_a, d_b))
    # clockwise stop (th2 < -120 deg): positive, increasing with depth
    cw_lo = stop_torque_elastic(p.cw_theta_lim - lo, p)
    cw_hi = stop_torque_elastic(p.cw_theta_lim - hi, p)
    assert cw_lo > 0.0 and cw_hi > 0.0  # R4: pushes the club counter-clockwise
    # counter-clockwise stop (th2 > +120 deg): negative, decreasing with depth
    ccw_lo = stop_torque_elastic(p.ccw_theta_lim + lo, p)
    ccw_hi = stop_torque_elastic(p.ccw_theta_lim + hi, p)
    assert ccw_lo < 0.0 and ccw_hi < 0.0  # R4: pushes the club clockwise
    if hi - lo > 1e-9:  # depths distinguishable after rounding th2 near 2 rad
        assert cw_hi > cw_lo  # monotonic: deeper pushes harder
        assert ccw_hi < ccw_lo  # monotonic: deeper pushes harder
    else:
        assert cw_hi >= cw_lo and ccw_hi <= ccw_lo  # never the wrong way


@SETTINGS
@given(variant=variants, depth=real(1e-5, PI - 120.0 * DEG), side=st.sampled_from((-1, 1)))
def test_stop_energy_is_the_potential_of_the_stop_torque(variant, depth, side):
    p = plant_params(variant=variant)
    lim = p.ccw_theta_lim if side > 0 else p.cw_theta_lim
    th2 = lim + side * depth
    assert stop_energy(th2, p) >= 0.0  # R3: stored energy is non-negative in both stops
    assert stop_energy_phys(th2, p) == p.sigma * stop_energy(th2, p)  # one product
    h = 1e-7  # < the smallest depth: the difference stays inside the stop
    dE = central(lambda s: stop_energy_phys(s, p), th2, h)
    tau = stop_torque_elastic(th2, p)
    # truncation (b1/sigma)^2 h^2/6 ~ 1e-11 and round-off eps*sigma/(b1 h) ~ 1e-10, relative
    assert abs(dE + tau) <= 1e-6 * abs(tau) + 1e-12


@pytest.mark.parametrize("variant", VARIANTS)
def test_stop_energy_and_torque_continuous_at_the_limits(variant):
    p = plant_params(variant=variant)
    for lim, side in ((p.cw_theta_lim, -1.0), (p.ccw_theta_lim, 1.0)):
        assert stop_energy(lim, p) == 0.0  # the limit itself is in the free range
        kappa = abs(p.cw_b0 * p.cw_b1) + abs(p.ccw_b0 * p.ccw_b1)
        # exp(x) - 1 in E_st rounds to ~eps |b0/b1| absolute near the limit (expm1 would not)
        noise = 4.0 * EPS * max(abs(p.cw_b0 / p.cw_b1), abs(p.ccw_b0 / p.ccw_b1))
        for d in (1e-6, 1e-9, 1e-12):
            # E_st ~ kappa/2 (d/sigma)^2 and tau ~ kappa d/sigma near the limit: they vanish
            e = stop_energy(lim + side * d, p)
            assert -noise <= e <= kappa * (d / p.sigma) ** 2 + noise
            assert abs(stop_torque_elastic(lim + side * d, p)) <= 2.0 * kappa * d / p.sigma


# ---------------------------------------------------------------- 5. pseudo link

lengths = real(0.2, 1.2)


@SETTINGS
@given(l1=lengths, l2=lengths, th1=real(-PI, PI), th2=real(-PI, PI), dth1=real(-15.0, 15.0),
       dth2=real(-20.0, 20.0))
def test_pseudo_link_points_at_the_club_head(l1, l2, th1, th2, dth1, dth2):
    p = plant_params(l1=l1, l2=l2)
    ell_sq = pseudo_length_sq(th2, p)
    ell = math.sqrt(ell_sq)
    # before pseudo_link, which divides by l^2: the head is not on the shoulder (l1 = l2,
    # th2 = pi; there the pseudo link has no direction)
    assume(ell > 1e-3)
    theta, dtheta = pseudo_link(th1, th2, dth1, dth2, p)
    x, y, vx, vy = club_head(th1, th2, dth1, dth2, p)
    # head at distance l from the shoulder, at angle theta from the downward vertical
    assert abs(x - ell * math.sin(theta)) <= 1e-13  # round-off on ~1 m coordinates
    assert abs(y + ell * math.cos(theta)) <= 1e-13  # same
    # the angular speed of the head about the shoulder is dtheta: (x vy - y vx) / l^2
    w = (x * vy - y * vx) / ell_sq
    speed = abs(dth1) + abs(dth2)
    # round-off of products of ~1 m and ~speed, divided by l^2 >= 1e-6
    assert abs(w - dtheta) <= 1e-12 * (1.0 + speed) / ell_sq


@SETTINGS
@given(l1=lengths, l2=lengths, th2=real(-PI, PI))
def test_dalpha_is_the_derivative_of_alpha(l1, l2, th2):
    p = plant_params(l1=l1, l2=l2)
    ell_sq = pseudo_length_sq(th2, p)
    assume(ell_sq > 1e-2)  # near l1 = l2, th2 = pi alpha turns by pi within ~l: not smooth
    h = 1e-6
    # alpha jumps by 2 pi at th2 = pi when l2 > l1 (atan2 branch cut): unwrap
    fd = math.remainder(alpha(th2 + h, p) - alpha(th2 - h, p), 2.0 * PI) / (2.0 * h)
    # truncation ~ h^2 alpha''' ~ 1e-12 / l^6, round-off ~ eps/h ~ 1e-10
    assert abs(fd - dalpha(th2, p)) <= 1e-8 * (1.0 + 1.0 / ell_sq ** 2)


@SETTINGS
@given(variant=variants, th2=real(-PI, PI), dth1=real(-15.0, 15.0), dth2=real(-20.0, 20.0))
def test_head_velocity_at_impact_is_l_dtheta(variant, th2, dth1, dth2):
    p = plant_params(variant=variant)
    th1 = -alpha(th2, p)  # theta = 0: head straight below the shoulder
    theta, dtheta = pseudo_link(th1, th2, dth1, dth2, p)
    assert abs(theta) <= 1e-15  # one rounding of th1 + alpha
    _, _, vx, vy = club_head(th1, th2, dth1, dth2, p)
    ell = math.sqrt(pseudo_length_sq(th2, p))
    # eq. (9) reading: horizontal head speed = l dtheta; round-off on ~20 m/s
    assert abs(vx - ell * dtheta) <= 1e-12 * (1.0 + abs(dth1) + abs(dth2))


@SETTINGS
@given(l1=lengths, l2=lengths, th2=real(-PI, PI))
def test_alpha_inverse_on_its_branch(l1, l2, th2):
    p = plant_params(l1=l1, l2=l2)
    ell = math.sqrt(pseudo_length_sq(th2, p))
    # branch through 0: alpha increasing, i.e. cos(th2 - alpha) = (l2 + l1 cos th2)/l > 0
    cos_gap = (l2 + l1 * math.cos(th2)) / ell if ell > 0 else -1.0
    # on the branch, and not within 3 deg of its edge where asin is ill-conditioned
    assume(cos_gap >= 0.05)
    # asin's condition 1/cos_gap <= 20 times a few eps
    assert abs(alpha_inverse(alpha(th2, p), p) - th2) <= 1e-12


def test_alpha_inverse_branch_is_exercised():
    # the branch condition above is met on most of the range for the default plant
    p = plant_params()
    ok = [th2 for th2 in (k * 0.01 for k in range(-314, 315))
          if (p.l2 + p.l1 * math.cos(th2)) > 0.05 * math.sqrt(pseudo_length_sq(th2, p))]
    assert len(ok) > 400  # |th2| < ~150 deg of 629 samples
    assert max(abs(alpha_inverse(alpha(t, p), p) - t) for t in ok) <= 1e-12  # as above


# ---------------------------------------------------------------- 6. a1, a2, a3


@SETTINGS
@given(variant=variants, th1=real(-PI, PI), th2=real(-PI, PI), dth1=real(-15.0, 15.0),
       dth2=real(-20.0, 20.0), tau1=torques1, tau2=torques2,
       c_stop=st.sampled_from((0.0, 0.7)))
def test_law_coefficients_give_ddtheta(variant, th1, th2, dth1, dth2, tau1, tau2, c_stop):
    p = plant_params(variant=variant, c_stop=c_stop)
    x = (th1, th2, dth1, dth2)
    dd_theta, _, _, scale = ddtheta_of(x, tau1, tau2, p)
    a1, a2, _ = law_coefficients(th2, p)
    n1, n2 = bias(th1, th2, dth1, dth2, p)
    tau_st = stop_torque(th2, dth2, p)
    r1, r2 = tau1 - n1, tau2 + tau_st - n2
    model = a1 * r1 + a2 * r2 - a3_term(th2, dth2, p)  # model R2, eq. (11)
    # alpha'' by central difference of dalpha (step 1e-6): ~1e-10 times dth2^2 <= 400
    assert abs(dd_theta - model) <= 1e-7 * (scale + abs(a1 * r1) + abs(a2 * r2) + 1.0)


# ---------------------------------------------------------------- 7. control law


def target_v(x, pc, pm):
    """Target dynamics v of the control law from control.py's docstring, written out here.

    Returns ``(v, phase, scale)``.
    """
    th1, th2, dth1, dth2 = x
    theta, dtheta = pseudo_link(th1, th2, dth1, dth2, pm)
    w2 = pc.omega ** 2
    E = 0.5 * dtheta ** 2 + 0.5 * w2 * theta ** 2 + stop_energy(th2, pm)  # eq. (14), R3
    planned = pc.mode >= 0.5
    L = pm.l1 + pm.l2
    E_i = pc.v_x ** 2 / (2.0 * L * L) * (pc.E_margin if planned else 1.0)  # eq. (10), fix 1
    if theta < 0.0 or (theta == 0.0 and dtheta <= 0.0):  # R7: the continuous-time start
        K = pc.K_e
        if planned and pc.speed_loop >= 0.5:  # fix 11 (theta_back = 0 here)
            if dtheta < 0.0:  # the top at theta_top, pumped above the critical rate 2 omega
                E_top = 0.5 * w2 * pc.theta_top ** 2
                K, E_i = (K * E_i / E_top, E_top) if E_top < E_i else (K, E_i)
                K = max(K, 2.0 * pc.pump_ratio * pc.omega / E_i)
            else:  # the energy v_x needs at impact with the measured l, gain K_v
                w = max(0.0, 1.0 + theta / pc.theta_w)
                l_sq = L * L + w * (pm.l1 ** 2 + pm.l2 ** 2
                                    + 2.0 * pm.l1 * pm.l2 * math.cos(th2) - L * L)
                E_i = E_i * L * L / l_sq + stop_energy(th2, pm)
                K = pc.K_v
        v = -w2 * theta - K * (E - E_i) * dtheta  # eq. (6)/(15)
        if planned and pc.start_push > 0.0 and dtheta <= 0.0 and E < pc.start_push ** 2:
            v = min(v, -pc.start_rate * (pc.start_push + dtheta))  # fix 12: the start
        return v, 0, abs(w2 * theta) + abs(K * (E + E_i) * dtheta)
    E_fin = 0.5 * w2 * pc.theta_f ** 2 - (pc.dE_finish if planned else 0.0)  # R1, fix 3
    tf = pc.theta_f
    E_i = pc.v_x ** 2 / (2.0 * L * L) * (pc.E_post_margin if planned else 1.0)  # fix 1
    b = (E_i - E_fin - pc.a * tf ** 3 - pc.c * tf) / tf ** 2  # constraint of (17)
    b = b if planned else pc.b  # literal mode: the paper's printed b (issue 10)
    E_f = E_i - pc.a * theta ** 3 - b * theta ** 2 - pc.c * theta if theta < tf else E_fin
    if theta >= tf and planned:  # fix 6: past theta_f E_f* follows the pseudo potential
        E_f = E_fin + 0.5 * w2 * (theta ** 2 - tf ** 2)
    err = E - E_f
    if planned:  # fix 6: the energy error has a floor, the term never pumps
        err = max(err, pc.err_floor_share * pc.dE_finish)
    pull = tf * (1.0 - math.exp(-pc.q * theta))
    v = -w2 * (theta - pull) - pc.K_ef * err * dtheta  # eq. (18)
    return v, 1, w2 * (abs(theta) + abs(pull)) + abs(pc.K_ef * (abs(E) + abs(E_f)) * dtheta)


states = dict(th1=real(-3.5, 4.5), th2=wrist, dth1=real(-12.0, 12.0),
              dth2=real(-15.0, 15.0))


@SETTINGS
@given(variant=variants, mode=st.sampled_from((0.0, 1.0)), **states)
def test_control_law_imposes_the_target_dynamics(variant, mode, th1, th2, dth1, dth2):
    pm = wide_limits(plant_params(variant=variant))  # no limit active: the law is exact
    pc = controller_params(mode=mode)
    x = (th1, th2, dth1, dth2)
    out = control_law(*x, pc, pm)
    assert out.comp_active == 0.0 and abs(out.tau1_unlimited) <= pm.tau1_max  # no limit
    v, phase, v_scale = target_v(x, pc, pm)
    assert out.phase == phase  # R7: switch on the sign of theta (fix 4 at theta = 0)
    dd, _, _, scale = ddtheta_of(x, out.tau1, out.tau2, pm)
    a1, a2, _ = law_coefficients(th2, pm)
    # the law is solved exactly; the check's own error is alpha'' by finite difference
    # (~1e-10 dth2^2) and round-off of a1 tau1, a2 tau2 (~1e-15 of them)
    tol = 1e-7 * (scale + v_scale + abs(a1 * out.tau1) + abs(a2 * out.tau2) + 1.0)
    assert abs(dd - v) <= tol


@SETTINGS
@given(variant=variants, mode=st.just(0.0), **states)  # (22) is literal mode's; planned
def test_torque_compensation_leaves_ddtheta_unchanged(variant, mode, th1, th2, dth1, dth2):
    # mode allocates instead (fix 5, tests/plan/test_planner.py)
    pm = plant_params(variant=variant)  # the real limits: tau2_max = 10 N.m
    pc = controller_params(mode=mode)
    x = (th1, th2, dth1, dth2)
    out = control_law(*x, pc, pm)
    if not out.comp_active:
        assert abs(out.tau2) <= pm.tau2_max and out.tau2_over == 0.0  # nothing to move
        return
    assert abs(out.tau2) == pm.tau2_max  # (22): the wrist is set to its limit
    assert abs(out.tau2 + out.tau2_over) > pm.tau2_max  # the moved part was beyond it
    a1, a2, _ = law_coefficients(th2, pm)
    tau2_unc = out.tau2 + out.tau2_over
    tau1_unc = out.tau1_unlimited - a2 * out.tau2_over / a1
    dd_comp, _, _, s1 = ddtheta_of(x, out.tau1_unlimited, out.tau2, pm)
    dd_unc, _, _, s2 = ddtheta_of(x, tau1_unc, tau2_unc, pm)
    # R10: a1 tau1' + a2 tau2' = a1 tau1 + a2 tau2; both sides share the alpha'' difference,
    # so only round-off of the torque terms (~1e-15 relative to them) separates them
    tol = 1e-11 * (s1 + s2 + abs(a1 * tau1_unc) + abs(a2 * tau2_unc) + 1.0)
    assert abs(dd_comp - dd_unc) <= tol
    v, _, v_scale = target_v(x, pc, pm)
    assert abs(dd_unc - v) <= 1e-7 * (s2 + v_scale + abs(a1 * tau1_unc)
                                      + abs(a2 * tau2_unc) + 1.0)  # as the previous test


def test_compensation_cases_are_common():
    # the property above is not vacuous: at the default limits most random states need (22)
    pm, pc = plant_params(), controller_params(mode=0.0)
    hits = sum(control_law(0.1 * k - 2.0, 0.05 * k - 1.0, 3.0, -6.0, pc, pm).comp_active
               for k in range(40))
    assert hits >= 10  # a quarter of a sweep across the swing range


# ---------------------------------------------------------------- 8. null-space posture term


@SETTINGS
@given(variant=variants, **states)
def test_posture_term_acts_in_the_null_space(variant, th1, th2, dth1, dth2):
    pm = wide_limits(plant_params(variant=variant))
    pc_on = controller_params(mode=1.0)
    pc_off = pc_on._replace(K_pre=0.0, D_pre=0.0, K_post=0.0, D_post=0.0)
    x = (th1, th2, dth1, dth2)
    on, off = control_law(*x, pc_on, pm), control_law(*x, pc_off, pm)
    u = posture_acceleration(on.theta, th2, dth2, on.phase, on.dtheta, pc_on, pm)
    dd_on, _, dd2_on, s_on = ddtheta_of(x, on.tau1, on.tau2, pm)
    dd_off, _, dd2_off, s_off = ddtheta_of(x, off.tau1, off.tau2, pm)
    # the same ddtheta to 1e-9 relative: only round-off of the torques separates the two
    assert abs(dd_on - dd_off) <= 1e-9 * (s_on + s_off + 1.0)
    if u is None:  # downswing: no posture term, identical torques
        assert on.tau1 == off.tau1 and on.tau2 == off.tau2  # same arithmetic
        return
    if on.phase == 1:  # the finish posture target, written out from the docstring
        u_doc = -pc_on.K_post * (th2 - pc_on.theta2_post) - pc_on.D_post * dth2
        assert abs(u - u_doc) <= 1e-12 * (1.0 + abs(u))  # same products, other order
    # the wrist acceleration is the posture target; round-off of M^-1 (tau - N) terms
    assert abs(dd2_on - u) <= 1e-9 * (s_on + abs(u) + 1.0)
    # and it moved the wrist: ddth2 changed by u - ddth2_off (the null-space step)
    assert abs((dd2_on - dd2_off) - (u - dd2_off)) <= 1e-9 * (s_on + abs(u) + 1.0)


def test_posture_term_changes_the_wrist():
    # a follow-through state far from the finish posture: the term must change ddth2
    pm = wide_limits(plant_params())
    pc_on = controller_params(mode=1.0)
    pc_off = pc_on._replace(K_post=0.0, D_post=0.0)
    x = (1.0, 0.0, 8.0, 2.0)
    on, off = control_law(*x, pc_on, pm), control_law(*x, pc_off, pm)
    assert on.phase == 1
    _, _, dd2_on, _ = ddtheta_of(x, on.tau1, on.tau2, pm)
    _, _, dd2_off, _ = ddtheta_of(x, off.tau1, off.tau2, pm)
    # K_post (th2 - 120 deg) = 100 * 2.09 rad/s2 ~ 200 rad/s2 of posture pull
    assert abs(dd2_on - dd2_off) > 10.0


# ---------------------------------------------------------------- 9. target energy (17)


@SETTINGS
@given(v_x=real(0.1, 100.0), theta_f=real(0.1, 3 * PI), a=real(-10.0, 10.0),
       c=real(-10.0, 10.0), omega=real(0.5, 20.0), mode=st.sampled_from((0.0, 1.0)))
def test_finish_constraint_of_17(v_x, theta_f, a, c, omega, mode):
    pm = plant_params()
    pc = controller_params(v_x=v_x, theta_f=theta_f, a=a, c=c, omega=omega, mode=mode)
    E_i, a_, b, c_, E_fin = polynomial(pc, pm)[:5]
    if mode < 0.5:
        assert b == pc.b  # literal mode: the paper's printed b (issue 10)
        b = derive_b(E_i, E_fin, theta_f, a, c)
    assert b == derive_b(E_i, E_fin, theta_f, a, c)  # planned, abc_given = 0: b is derived
    below = math.nextafter(theta_f, 0.0)  # theta_f^-
    E_below, _ = target_energy_post(below, (E_i, a_, b, c_, E_fin), theta_f)
    terms = abs(E_i) + abs(a) * theta_f ** 3 + abs(b) * theta_f ** 2 + abs(c) * theta_f
    # cancellation among the polynomial's terms: a few eps of their magnitude
    assert abs(E_below - E_fin) <= 1e-13 * (terms + abs(E_fin))
    E_at, dE_at = target_energy_post(theta_f, (E_i, a_, b, c_, E_fin), theta_f)
    assert E_at == E_fin and dE_at == 0.0  # R7: held at the finish level (exact)
    # continuity of E* at impact: E_f*(0) == E_i* exactly (the polynomial's constant term)
    assert target_energy_post(0.0, (E_i, a_, b, c_, E_fin), theta_f)[0] == E_i


def test_paper_b_for_27_m_s():
    pm = plant_params()
    E_i = impact_energy(27.0, pm)
    E_fin = finish_energy(5.18, 4.1061)
    b = derive_b(E_i, E_fin, 4.1061, 0.0, 1.7611)
    # not exact: the paper's b = 5.7847 follows from L ~ 1.0494 m, golfrig uses L = 1.05 m
    assert abs(b / 5.7847 - 1.0) < 5e-3
    L_paper = 27.0 / math.sqrt(2.0 * (5.7847 * 4.1061 ** 2 + 1.7611 * 4.1061 + E_fin))
    assert abs(L_paper - 1.0494) < 1e-4  # the paper's 4-digit b resolves L to ~1e-4 m
    assert abs(derive_b(impact_energy(27.0, pm._replace(l2=L_paper - pm.l1)), E_fin, 4.1061,
                        0.0, 1.7611) - 5.7847) < 1e-9  # round trip, exact algebra


@pytest.mark.parametrize("mode, loop", ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)))
def test_E_star_continuous_across_impact(mode, loop):
    pm, pc = plant_params(), controller_params(mode=mode, speed_loop=loop)
    th2 = 0.3
    th1 = -alpha(th2, pm)
    before = control_law(math.nextafter(th1, -1.0), th2, 8.0, 3.0, pc, pm)
    after = control_law(th1 + 1e-15, th2, 8.0, 3.0, pc, pm)
    assert before.phase == 0 and after.phase == 1
    # E* jumps by at most b theta^2 + c theta at |theta| ~ 1e-15; with the head-speed loop
    # (fix 11) the downswing's target is the energy v_x needs with the measured l,
    # E_i* (l1 + l2)^2 / l^2 + E_st, and (17) starts at E_i*: a jump by the difference
    L = pm.l1 + pm.l2
    E_i = pc.v_x ** 2 / (2.0 * L * L)
    jump = E_i * (L * L / pseudo_length_sq(th2, pm) - 1.0) if loop else 0.0
    assert abs(before.E_star - after.E_star - jump) <= 1e-12


# ---------------------------------------------------------------- 10. ModelError (R11)


def test_model_error_for_club_mass_far_out():
    # club mass near the head, almost no inertia at the wrist: a1 < 0 at th2 = 0 (R11)
    pm = plant_params(I2=1e-6, m2=1.0, lc2=0.45)
    pc = controller_params(mode=0.0)
    th2 = 0.0
    a1, _, _ = law_coefficients(th2, pm)
    assert a1 <= A1_MIN  # the premise of the check (model R11)
    x = (-0.5, th2, 8.0, -8.0)
    need = control_law(*x, pc, wide_limits(pm))
    assert abs(need.tau2) > pm.tau2_max  # compensation is needed at the real limit
    with pytest.raises(ModelError) as exc:
        control_law(*x, pc, pm)
    msg = str(exc.value)
    assert "a1 = " in msg and "theta2 = " in msg  # names the variables
    assert repr(a1) in msg and repr(th2) in msg  # and their values


@pytest.mark.parametrize("variant", VARIANTS)
def test_default_plants_have_positive_a1(variant):
    p = plant_params(variant=variant)
    a1_min = min(law_coefficients(k * PI / 360.0, p)[0] for k in range(-360, 361))
    assert a1_min > 100 * A1_MIN  # R11: both plants keep a clear margin over the guard


# ---------------------------------------------------------------- 11. hypothesis profile

_PROFILE_PROBE = ("import sys; sys.path.insert(0, 'tests'); import conftest; "
                  "from hypothesis import settings; s = settings.default; "
                  "print(s.derandomize, s.deadline, s.database, s.max_examples)")


@pytest.mark.parametrize("env, expected", [
    ({"CI": "true"}, "True None None 100"),            # CI: fixed examples, no deadline
    ({"CI": "true", "HYPOTHESIS_PROFILE": "sweep"}, "False None None 100"),  # seed sweeps
])
def test_ci_environment_loads_the_derandomised_profile(env, expected):
    # a fresh interpreter, as on a CI machine: the profile follows the environment alone
    clean = {k: v for k, v in os.environ.items() if k not in ("CI", "HYPOTHESIS_PROFILE")}
    out = subprocess.run([sys.executable, "-c", _PROFILE_PROBE], env={**clean, **env},
                         cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.split() == expected.split()  # derandomize, deadline, database, max_examples


def test_this_session_runs_the_profile_its_environment_selects():
    # under .ci/run (CI=true) every property test above ran derandomised
    assert settings._current_profile == conftest.hypothesis_profile(os.environ)
    assert settings.default.derandomize == (settings._current_profile == "ci")  # as named
    run = (ROOT / ".ci" / "run").read_text()
    assert 'export CI="${CI:-true}"' in run and "export HYPOTHESIS_PROFILE=ci" in run


def test_unknown_profile_name_is_a_usage_error():
    with pytest.raises(pytest.UsageError, match="'fast' is not a profile; allowed: ci"):
        conftest.hypothesis_profile({"HYPOTHESIS_PROFILE": "fast"})
