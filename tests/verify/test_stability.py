"""Linearised stability of the finish (rigs.verify.stability, target_dynamics, stability_checks,
stability_map): the maths and its cross-checks.

Each test states a physical or interface property. The gains that the lead may still tune
(posture terms, finish level) are pinned here so that the tests check the analysis, not
one particular tuning.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmu_src.model.control import control_law
from fmu_src.model.dynamics import accelerations
from fmu_src.model.kinematics import a3_term, alpha, dalpha
from fmu_src.model.params import DEG, controller_params, plant_params
from rigs.verify import linear as L
from rigs.verify import stability as S
from rigs.verify import stability_checks as X
from rigs.verify import stability_map as Map
from rigs.verify import target_dynamics as T

ROOT = Path(__file__).resolve().parents[2]

#: Planned-mode finish pinned strictly inside the free wrist range (th2* = 115 deg).
PLANNED = dict(mode=1.0, K_post=100.0, D_post=20.0, theta2_post=115 * DEG, dE_finish=5.0)


@pytest.fixture(scope="module")
def pm():
    return plant_params()


@pytest.fixture(scope="module")
def planned_loop(pm):
    pc = controller_params(**PLANNED)
    return pc, S.analyse_closed_loop(pc, pm)


def test_equilibrium_solves_its_equation_below_theta_f():
    pc = controller_params(mode=0.0)
    th = T.target_equilibrium(pc)
    # brentq to 1e-15 on a function of slope ~1: the residual is round-off
    assert abs(th - pc.theta_f * (1.0 - math.exp(-pc.q * th))) < 1e-12
    # the root sits below theta_f by theta_f exp(-q theta_eq) (same equation, rearranged)
    assert 0.0 < pc.theta_f - th == pytest.approx(pc.theta_f * math.exp(-pc.q * th), rel=1e-9)


@pytest.mark.parametrize("mode", [0.0, 1.0])
def test_energy_term_off_gives_undamped_oscillator(pm, mode):
    pc = controller_params(mode=mode, K_ef=0.0)
    th = T.target_equilibrium(pc)
    w_eff = pc.omega * math.sqrt(1.0 - pc.theta_f * pc.q * math.exp(-pc.q * th))  # by hand
    eig = np.sort_complex(T.analyse_target(pc, pm).eigenvalues)
    # analytic 2x2 Jacobian: eigenvalues are exact to round-off
    assert np.allclose(eig, [-1j * w_eff, 1j * w_eff], rtol=0, atol=1e-9)


@pytest.mark.parametrize("state", [(4.0, 0.3), (4.10595, 0.0), (4.3, -0.7), (2.0, 5.0)])
@pytest.mark.parametrize("mode", [0.0, 1.0])
def test_analytic_jacobian_equals_central_difference(pm, state, mode):
    pc = controller_params(mode=mode)
    params = {"pc": pc, "pm": pm}
    J = T.target_jacobian(*state, pc, pm)
    J_fd = L.central_jacobian(lambda x: T.target_rhs(0.0, x, None, params), state, 1e-7)
    # central differences with step 1e-7 on smooth terms: truncation ~1e-14, round-off ~1e-8
    assert np.allclose(J_fd, J, rtol=1e-6, atol=1e-6 * np.max(np.abs(J)))


@pytest.mark.parametrize("mode", [0.0, 1.0])
def test_nlsys_linearize_agrees_with_analytic_jacobian(pm, mode):
    rep = T.analyse_target(controller_params(mode=mode), pm)
    # control.linearize uses forward differences (eps 1e-7): error ~ eps * |f''| ~ 1e-8
    assert np.allclose(rep.A, rep.A_analytic, rtol=0, atol=1e-6 * np.max(np.abs(rep.A)))


@pytest.mark.parametrize("mode", [0.0, 1.0])
def test_target_rhs_is_the_acceleration_the_law_imposes(pm, mode):
    # one copy of eq. (18): with the limits out of reach, the law's torques on the plant
    # make ddtheta equal target_rhs (mode 1's posture term acts in the null space only)
    big = plant_params(tau1_max=1e4, tau2_max=1e4)
    pc = controller_params(**{**PLANNED, "mode": mode})
    for th1, th2, dth1, dth2 in [(3.1, 1.9, -0.4, 0.8), (2.0, 0.3, 3.0, -1.0),
                                 (3.5, 2.05, 0.1, 0.0)]:
        out = control_law(th1, th2, dth1, dth2, pc, big)
        dd1, dd2 = accelerations(th1, th2, dth1, dth2, out.tau1, out.tau2, big)
        ddtheta = dd1 + dalpha(th2, big) * dd2 - a3_term(th2, dth2, big)
        f = T.target_rhs(0.0, (out.theta, out.dtheta), None,
                         {"pc": pc, "pm": big, "theta2": th2})
        # the first state derivative is dtheta itself: equal up to the float of one sum
        assert out.theta > 0 and out.dtheta == pytest.approx(f[0], abs=1e-15)
        # the same arithmetic in a different order: agreement to round-off
        assert ddtheta == pytest.approx(f[1], rel=1e-9, abs=1e-9)


def test_closed_loop_equilibrium_is_a_rest_point_with_limits_inactive(pm, planned_loop):
    pc, cl = planned_loop
    e = cl.eq
    assert e.region == "free" and abs(e.x[1]) < 120 * DEG
    assert e.limits_inactive
    # fsolve polished to xtol 1e-14: the accelerations vanish to round-off of M^-1 (tau - N)
    assert e.residual < 1e-9
    # rest with the target law exact: theta sits on the target equilibrium
    assert e.theta == pytest.approx(T.target_equilibrium(pc), abs=1e-10)
    assert e.x[0] == pytest.approx(e.theta - alpha(e.x[1], pm), abs=1e-12)


def test_closed_loop_poles_contain_the_target_eigenvalues(pm, planned_loop):
    pc, cl = planned_loop
    target = T.analyse_target(pc, pm, theta2=cl.eq.x[1]).eigenvalues
    for s in target:
        # exact input-output linearisation; FD of law and plant at step 1e-6 -> ~1e-7 1/s
        assert min(abs(cl.poles - s)) < 1e-5


def test_nlsys_plant_linearisation_agrees_with_central_difference(planned_loop):
    _, cl = planned_loop
    # forward (nlsys, eps 1e-7) vs central differences on a smooth plant inside the free range
    assert np.allclose(cl.A_nlsys, cl.A, rtol=0, atol=1e-5 * np.max(np.abs(cl.A)))
    assert np.allclose(cl.B_nlsys, cl.B, rtol=0, atol=1e-5 * np.max(np.abs(cl.B)))


def test_sampled_matrix_is_the_zoh_series_of_the_closed_loop(planned_loop):
    _, cl = planned_loop
    h = 1e-4
    M = S.sampled_matrix(cl.A, cl.B, cl.K, h)
    Acl = cl.A_cl
    second = np.eye(4) + h * Acl + 0.5 * h * h * cl.A @ Acl  # Phi + Gamma K to O(h^2)
    # the next term is h^3 (A^2 Acl)/6 ~ 1e-9 here; the h^2 term itself is ~1e-5
    assert np.max(np.abs(M - second)) < 1e-7
    assert np.max(np.abs(M - np.eye(4) - h * Acl)) > 1e-7  # ... and the h^2 term is seen
    s = np.log(np.linalg.eigvals(M).astype(complex)) / h
    for p in cl.poles[np.abs(cl.poles.imag) > 0]:
        # a simple pole moves by O(h |p|^2) ~ 3e-3 1/s under ZOH feedback at 0.1 ms
        assert min(abs(s - p)) < 1e-2


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_sampled_verdict_agrees_with_simulation(pm, planned_loop, coupling):
    pc, cl = planned_loop
    lim = S.largest_stable_step(cl.A, cl.B, cl.K, coupling)
    assert lim.h_limit is not None and not lim.beyond_range
    # the radius crosses 1 at the reported limit (bisection to relative width 1e-4)
    assert L.spectral_radius(S.sampled_matrix(cl.A, cl.B, cl.K, lim.h_limit, coupling)) < 1
    assert L.spectral_radius(
        S.sampled_matrix(cl.A, cl.B, cl.K, lim.h_limit * 1.001, coupling)) > 1
    below, above = X.step_limit_demo(pc, pm, cl, lim, factor=1.25)
    assert below["growth_sim"] < 0 < above["growth_sim"]
    for r in (below, above):
        # nonlinear RK4 loop vs ln(rho)/h of the ZOH model; the envelope fit of a sum of
        # modes over ~6 e-folds carries a few-percent bias
        assert r["growth_sim"] == pytest.approx(r["growth_pred"], rel=0.1)


@pytest.mark.parametrize("mode", [0.0, 1.0])
def test_simulated_target_decay_and_frequency_match_dominant_pole(pm, mode):
    pc = controller_params(mode=mode)
    ck = X.crosscheck_target(pc, pm)
    assert not ck["fell_back"] and ck["max_dev"] < T.analyse_target(pc, pm).kink_distance
    # perturbation 1e-5 rad: nonlinear terms shift the rate by O(K_ef * 160 * 1e-5)^2 and
    # the DOP853 run (rtol 1e-12) plus parabola/line interpolation add < 1e-6; at the
    # planned finish's 3.8 1/s the envelope falls to the fit's floor within ~4 s, so its
    # few peaks leave 2e-4 relative (measured 1.3e-4)
    assert ck["rate_sim"] == pytest.approx(ck["rate_lin"], abs=1e-4, rel=2e-4)
    assert ck["freq_sim"] == pytest.approx(ck["freq_lin"], rel=1e-5)


def test_simulated_sampled_loop_matches_discrete_target_pole(pm, planned_loop):
    pc, cl = planned_loop
    ck = X.crosscheck_sampled(pc, pm, cl, h=1e-3, t_end=5.0, perturbation=1e-6)
    # a 1e-6 rad perturbation: quadratic terms are ~1e-5 of the linear ones
    assert ck["lin_rel_err"] < 1e-3
    # fit on the theta mode of the RK4 loop; nonlinear + envelope-fit error ~1e-5 1/s
    assert ck["rate_sim"] == pytest.approx(ck["rate_lin"], abs=1e-4)
    assert ck["freq_sim"] == pytest.approx(ck["freq_lin"], abs=1e-4)


def test_stability_map_margin_is_the_energy_damping(pm, tmp_path):
    pc = controller_params(mode=1.0, dE_finish=5.0)  # underdamped over the whole map
    m = Map.stability_map(pc, pm, "K_ef", (0.0, 1.5, 4), "q", (1.5, 4.0, 3))
    assert m.margin.shape == (3, 4) and m.point == (pc.K_ef, pc.q)
    for j, q in enumerate(m.ys):
        for i, k in enumerate(m.xs):
            rep = T.analyse_target(controller_params(mode=1.0, dE_finish=5.0, K_ef=k, q=q), pm)
            # underdamped at these gains: Re = -K_ef (E - E_f*)/2 exactly (2x2 Jacobian)
            assert m.margin[j, i] == pytest.approx(-k * rep.energy_error / 2, abs=1e-12)
    png = Map.plot_stability_map(m, tmp_path / "map.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_gives_named_errors(pm):
    with pytest.raises(ValueError, match="q"):
        T.target_equilibrium(controller_params(q=0.1))  # q theta_f < 1: no finish point
    with pytest.raises(ValueError, match="coupling"):
        S.sampled_matrix(np.zeros((4, 4)), np.zeros((4, 2)), np.zeros((2, 4)), 1e-3, "x")
    with pytest.raises(ValueError, match="h = "):
        S.sampled_matrix(np.zeros((4, 4)), np.zeros((4, 2)), np.zeros((2, 4)), math.nan)
    line = S.post_impact_verdict(controller_params(q=0.1), pm)
    assert "failed" in line and "q" in line and "\n" not in line


def test_verdict_line_is_one_line_with_poles_and_step(pm):
    line = S.post_impact_verdict(controller_params(**PLANNED), pm)
    assert "\n" not in line and "eigenvalues" in line and "stable up to h =" in line


def test_cli_stability_subcommand(tmp_path):
    cmd = [sys.executable, "-m", "rigs.cli.main", "stability", "--mode", "planned", "--no-check",
           "--gains", "theta2_post=2.0", "--grid-x", "K_ef", "0", "1", "3",
           "--grid-y", "q", "1", "3", "3", "--out", str(tmp_path)]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "verdict" in run.stdout and "rad/s" in run.stdout and "ms" in run.stdout
    assert (tmp_path / "stability_K_ef_q_target.png").is_file()
    bad = subprocess.run(cmd[:6] + ["--gains", "K_ef=-1", "--no-plot"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "K_ef" in bad.stdout + bad.stderr


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_cosimulated_fmus_around_the_largest_stable_step(built_fmus, pm, planned_loop,
                                                         coupling):
    """Issue 4: the built FMUs through the master, started next to the finish rest point,
    decay just below the predicted largest stable macro step and grow just above it."""
    from rigs.cosim.master import cosimulate
    from rigs.plan.scenarios import fmu_parameters, paper_scenario

    pc, cl = planned_loop
    lim = S.largest_stable_step(cl.A, cl.B, cl.K, coupling)
    sc = paper_scenario("planned", gains=PLANNED)
    plant, ctrl = fmu_parameters(sc)
    x0 = cl.eq.x + np.array([1e-4, 1e-4, 0.0, 0.0])
    plant.update(theta1_0=x0[0], theta2_0=x0[1], dtheta1_0=0.0, dtheta2_0=0.0)
    growth = {}
    for side, h in (("below", lim.h_limit / 1.25), ("above", lim.h_limit * 1.25)):
        n = int(min(400, max(30, math.ceil(6.0 / abs(math.log(L.spectral_radius(
            S.sampled_matrix(cl.A, cl.B, cl.K, h, coupling))))))))
        res = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=n * h, h=h,
                         plant_params=plant, controller_params=ctrl, coupling=coupling,
                         logging_on=False)
        d = res.data
        dev = np.hypot(d["theta1"] - cl.eq.x[0], d["theta2"] - cl.eq.x[1])
        if res.error is not None:  # grew until the plant refused: that is growth too
            assert side == "above", res.error
        growth[side] = X.growth_rate(d["time"], dev)
    # the sign of the measured trend is the verdict of the sampled linearisation
    assert growth["below"] < 0 < growth["above"], growth
