"""Planned mode's torque allocation (fix 5) and the family of robots (issue 10).

Pure Python, no FMUs: the allocation keeps the target acceleration of (6)/(18) whenever the
magnitude and slew box allows it, stays inside that box always, and the sampled reference
carries the controller's previous command so the slew limits hold every step.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fmu_src.model.control import allocate, control_law, law_coefficients, slew_box
from fmu_src.model.params import DEG, controller_params, plant_params, plant_setup
from rigs.plan.reference import simulate_sampled
from rigs.robots.family import draw_family

SETTINGS = settings(max_examples=150, deadline=None)


def real(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@SETTINGS
@given(variant=st.sampled_from(("light", "heavy")), th1=real(-4.0, 4.5),
       th2=real(-140 * DEG, 140 * DEG), dth1=real(-20.0, 20.0), dth2=real(-25.0, 25.0),
       p1=real(-100.0, 100.0), p2=real(-10.0, 10.0), dt=real(1e-4, 5e-3))
def test_allocation_keeps_ddtheta_on_target_when_the_box_allows(variant, th1, th2, dth1,
                                                                dth2, p1, p2, dt):
    pm = plant_params(variant=variant)
    pc = controller_params(alloc_hold_T=0.0, speed_loop=0.0, start_push=0.0)  # fixes 11, 12 off
    prev = (p1, p2, dt)
    lo1, hi1, lo2, hi2 = slew_box(prev, pm)
    a1, a2, _ = law_coefficients(th2, pm)
    free = control_law(th1, th2, dth1, dth2, pc, pm._replace(
        tau1_max=1e4, tau2_max=1e4, tau1_rate_max=1e9, tau2_rate_max=1e9))
    R = a1 * free.tau1 + a2 * free.tau2  # what the target acceleration needs
    s = sorted((a1 * x + a2 * y) for x in (lo1, hi1) for y in (lo2, hi2))
    margin = 1e-9 * (abs(a1) * 100.0 + abs(a2) * 10.0)
    assume(s[0] + margin < R < s[-1] - margin)  # the box can give the target
    out = control_law(th1, th2, dth1, dth2, pc, pm, prev=prev)
    # the target acceleration is met: round-off of a1 tau1 + a2 tau2 (~1e-13 of its terms)
    assert abs(out.ddtheta_err) <= 1e-9 * (abs(a1) * 100.0 + abs(a2) * 10.0 + abs(R))
    assert abs(a1 * out.tau1 + a2 * out.tau2 - R) <= 1e-9 * (abs(a1) * 100 + abs(a2) * 10
                                                            + abs(R))


@SETTINGS
@given(R=real(-2000.0, 2000.0), a1=real(-2.0, 2.0), a2=real(0.5, 12.0),
       pref1=real(-300.0, 300.0), c1=real(-100.0, 100.0), c2=real(-10.0, 10.0),
       w1=real(0.0, 40.0), w2=real(0.0, 4.0))
def test_allocation_stays_in_its_box_and_is_best_inside_it(R, a1, a2, pref1, c1, c2, w1, w2):
    box = (max(-100.0, c1 - w1), min(100.0, c1 + w1), max(-10.0, c2 - w2), min(10.0, c2 + w2))
    t1, t2 = allocate(R, a1, a2, pref1, 0.0, box)
    # never outside the box (exact: the result is clipped to it)
    assert box[0] <= t1 <= box[1] and box[2] <= t2 <= box[3]
    # no corner of the box comes closer to R (1e-9: round-off of the products)
    best = min(abs(a1 * x + a2 * y - R) for x in box[:2] for y in box[2:])
    got = abs(a1 * t1 + a2 * t2 - R)
    inside = min(a1 * x + a2 * y for x in box[:2] for y in box[2:]) <= R <= max(
        a1 * x + a2 * y for x in box[:2] for y in box[2:])
    assert got <= (1e-9 * (abs(R) + 1000.0) if inside else best + 1e-9 * (abs(R) + 1000.0))


def test_sampled_swing_keeps_the_slew_limits_every_step():
    # fix 5 on both named robots: the change of each applied torque between two 1 ms steps
    # stays within rate_max * h (1e-9: round-off of prev +- rate * h)
    for variant in ("light", "heavy"):
        pm, pc, setup = plant_params(variant=variant), controller_params(), plant_setup()
        d = simulate_sampled(pc, pm, setup, h=1e-3, t_end=2.0)
        assert np.max(np.abs(np.diff(d["tau1"]))) <= pm.tau1_rate_max * 1e-3 + 1e-9
        assert np.max(np.abs(np.diff(d["tau2"]))) <= pm.tau2_rate_max * 1e-3 + 1e-9
        # and the limits are active (the test is not vacuous): 20 N.m steps occur
        assert np.max(np.abs(np.diff(d["tau1"]))) > 0.99 * pm.tau1_rate_max * 1e-3


def test_family_is_reproducible_and_in_its_documented_ranges():
    a, b = draw_family(12, seed=3), draw_family(12, seed=3)
    assert a == b  # a fixed seed gives the same robots (exact)
    for p in a:
        pm = plant_params(**p)  # every member is a valid plant of the table
        assert abs(pm.l1 + pm.l2 - 1.05) < 1e-12  # the finish constraint of (17), R1
        assert 0.75 - 1e-12 <= pm.l2 / pm.l1 <= 1.4 + 1e-12  # the documented split range
        assert math.isfinite(law_coefficients(0.0, pm)[0])


def _controller_class():
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "controller_fmu" / "golfrig_controller.py"
    spec = importlib.util.spec_from_file_location("_inprocess_ctrl_state", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.GolfrigController


def test_controller_fmu_state_carries_the_previous_command_exactly():
    # the slew box depends on the last command (fix 5): an FMU state saved and restored as
    # JSON (what pythonfmu does) must replay the same commands bit for bit (0 tolerance)
    import json
    ctrl = _controller_class()(instance_name="c")
    vr = {v.name: r for r, v in ctrl.vars.items()}
    ctrl.setup_experiment(0.0)
    ctrl.enter_initialization_mode()
    ctrl.set_real([vr["speed_loop"], vr["start_push"]], [0.0, 0.0])  # fixes 11, 12 off
    ctrl.exit_initialization_mode()
    x_in = [vr[n] for n in ("theta1", "theta2", "dtheta1", "dtheta2")]
    u_out = [vr["tau1"], vr["tau2"]]

    def run(k0, n):
        out = []
        for k in range(k0, k0 + n):  # a fast synthetic swing: the slew limit is active
            ctrl.set_real(x_in, [-2.0 + 0.05 * k, 0.3 * math.sin(k), 12.0, -20.0 * math.cos(k)])
            out.append(tuple(ctrl.get_real(u_out)))
            assert ctrl.do_step(k * 1e-3, 1e-3)
        return out

    first = run(0, 5)
    saved = json.loads(json.dumps(ctrl._get_fmu_state()))
    after = run(5, 4)
    ctrl._set_fmu_state(saved)
    assert run(5, 4) == after  # the restored controller replays exactly
    steps = [abs(b[0] - a[0]) for a, b in zip(first + after, (first + after)[1:])]
    assert max(steps) <= 2e4 * 1e-3 + 1e-9  # and the replayed commands are slew-limited
    assert max(steps) > 19.9  # at the limit (the synthetic inputs ask for more)


def test_item1_ranks_above_the_shoulder_range_when_no_plan_meets_everything():
    # the heavy club at 30 m/s with short ladders (the paper's omega, no capped backswing):
    # the paper's backswing slams the clockwise stop or misses the finish (item 1), the
    # controlled follow-through (fix 9) meets item 1 but leaves the shoulder range. The
    # planner returns the latter and reports the range (issue 10: item 1 before item 3)
    from rigs.plan.planner import ITEM1, _rank, plan_swing

    pm = plant_params(variant="heavy")
    pc = controller_params(v_x=30.0, speed_loop=0.0, start_push=0.0)  # fixes 11, 12 off
    p = plan_swing(pc, pm, plant_setup(), omegas=(), backswings=(), follows=((0.0, 0.0),))
    assert not p.plan.passed and "shoulder_range" in p.plan.failed
    assert not set(p.plan.failed) & set(ITEM1), p.plan.failed  # speed, finish, limits, ...
    assert p.plan.post_posture_first == 1.0 and "post_posture_first" in p.plan.planned
    assert any(set(bad) & set(ITEM1) for _, bad in p.tried)  # there was a choice to make
    # the order itself: one item-1 failure is worse than the range and the smoothness
    assert _rank(["speed"]) > _rank(["tau1_smoothness", "shoulder_range"])
    assert _rank(["tau1_smoothness"]) > _rank(["shoulder_range"])


def _mean_abs_energy_error(data, window=0.5):
    from rigs.verify.metrics import impact

    k, _ = impact(data)
    t = data["time"]
    sel = (t >= t[k + 1]) & (t <= t[k] + window)
    return float(np.mean(np.abs(data["E"][sel] - data["E_star"][sel])))


def test_fig10_preference_brings_the_heavy_club_to_5_percent():
    # issue 10 item 7 on the heavy club at 27 m/s: the stage-2 plan (controlled backswing
    # omega = 8, theta_back = 3.6, K_ef = 4) meets every requirement but tracks E_f* to
    # ~15 %; among the plans meeting every requirement the planner prefers one within 5 %
    # (the wrist's posture first after impact, then the finish polynomial fitted to the
    # follow-through), and the energy really is closer, not only the normalisation
    from rigs.plan.planner import FIG10_MAX, judge, prefer_fig10
    from rigs.verify.metrics import energy_tracking
    from rigs.verify.requirements import failures

    pm, setup = plant_params(variant="heavy"), plant_setup()
    pc = controller_params(v_x=27.0, speed_loop=0.0, start_push=0.0)  # fixes 11, 12 off
    given_plan = dict(E_margin=1.5596436649504344, dE_finish=10.0, K_ef=4.0, omega=8.0,
                      K_e=0.04, theta_back=3.6, pre_posture_first=1.0,
                      post_posture_first=0.0, K_rel=0.0, D_rel=0.0)
    c0 = pc._replace(mode=1.0, **given_plan)
    d0 = simulate_sampled(c0, pm, setup, h=1e-3, t_end=4.5)
    assert not failures(judge(d0, c0, pm))  # the input is a passing plan ...
    assert energy_tracking(d0) > 2 * FIG10_MAX  # ... that misses item 7 by far
    # without the fit: the posture first after impact alone about halves the error
    _, v_a, fig_a, _ = prefer_fig10(given_plan, pc, pm, setup, d0, fit=False)
    assert v_a is not None and not failures(v_a), failures(v_a)
    assert FIG10_MAX < fig_a < 0.6 * energy_tracking(d0), fig_a  # measured 8.2 / 14.8 %
    params, verdicts, fig, runs = prefer_fig10(given_plan, pc, pm, setup, d0)
    assert verdicts is not None and not failures(verdicts), failures(verdicts)
    assert fig <= FIG10_MAX, fig  # item 7's bound (measured 3.2 %)
    assert params["omega"] == given_plan["omega"]  # not by a faster omega's larger E_f*
    c1 = pc._replace(mode=1.0, **params)
    d1 = simulate_sampled(c1, pm, setup, h=1e-3, t_end=4.5)
    # the figure belongs to the plan returned (a rerun of it, bit for bit)
    assert energy_tracking(d1) == fig and not failures(judge(d1, c1, pm))
    # the absolute error falls too (measured 66 rad2/s2 for the stage-2 plan, 12.4 for
    # the plan returned): E is nearer its target, not only the normalisation
    assert _mean_abs_energy_error(d1) < 0.4 * _mean_abs_energy_error(d0)


def test_fitted_finish_polynomial_recovers_a_known_shape():
    # fit_finish_polynomial is a least-squares fit of (17) with b derived: on a
    # follow-through whose E is exactly E_f* of known a, c it must return them (to
    # round-off), whatever the finish level and theta_f
    from fmu_src.model.control import polynomial, target_energy_post
    from rigs.cosim.results import DTYPE
    from rigs.plan.planner import fit_finish_polynomial

    pm = plant_params(variant="heavy")
    for a0, c0, theta_f, omega in ((0.0, 1.7611, 4.1061, 5.18), (-23.0, -170.0, 4.1061, 8.0),
                                   (3.0, 40.0, 3.5, 7.0)):
        pc = controller_params(v_x=27.0, mode=1.0, a=a0, c=c0, theta_f=theta_f,
                               omega=omega)
        poly = polynomial(pc, pm)
        t = np.arange(0.0, 0.8, 1e-3)
        d = np.zeros(len(t), dtype=DTYPE)
        d["time"] = t
        d["theta"] = (t - 0.1005) * theta_f / 0.6  # impact at 0.1005 s, theta_f at 0.7 s
        d["E"] = [target_energy_post(th, poly, theta_f)[0] if th >= 0 else 300.0
                  for th in d["theta"]]
        a, c = fit_finish_polynomial(d, pc, pm)
        assert abs(a - a0) < 1e-6 * (1 + abs(a0)) and abs(c - c0) < 1e-6 * (1 + abs(c0)), \
            (a, c, a0, c0)


def test_fig10_preference_keeps_a_given_polynomial():
    # a user who gives a, b, c or abc_given (rigs.plan.scenarios: --gain) keeps the paper's
    # smoothing: the planner does not fit it (the heavy club at 27 m/s, where it would
    # with the finish allowed up to its deadline: then a fitted plan passes)
    from rigs.plan.planner import plan_swing
    from rigs.plan.scenarios import paper_scenario, plan
    from rigs.verify.requirements import SwingSpec

    sc = paper_scenario("planned", variant="heavy")
    fitted = plan_swing(sc.pc, sc.model, sc.setup, spec=SwingSpec(settle_margin=0.0))
    assert {"a", "c"} <= set(fitted.plan.planned)  # without a given one: fitted
    for gains in ({"c": 1.7611}, {"abc_given": 1.0}):
        sc = plan(paper_scenario("planned", variant="heavy", gains=gains),
                  log=lambda *_: None)
        assert not {"a", "c"} & set(sc.plan.planned), gains
        assert (sc.pc.a, sc.pc.c) == (0.0, 1.7611), gains


def test_fig10_preference_leaves_a_plan_that_already_tracks():
    # the light swing of the open-loop law under issue 10's requirements tracks E_f* to
    # 2.6 %: the preference must not touch its plan (same parameters as without it, no
    # extra runs counted beyond the plan's own)
    from rigs.plan.planner import FIG10_MAX, plan_swing
    from rigs.verify.requirements import ISSUE10_SPEC

    pm, setup = plant_params(variant="light"), plant_setup()
    pc = controller_params(v_x=27.0, speed_loop=0.0, start_push=0.0)  # fixes 11, 12 off
    with_pref = plan_swing(pc, pm, setup, spec=ISSUE10_SPEC)
    without = plan_swing(pc, pm, setup, spec=ISSUE10_SPEC, fig10=None)
    assert with_pref.plan.passed and with_pref.plan.fig10 <= FIG10_MAX, with_pref.plan.fig10
    assert with_pref.plan.overrides() == without.plan.overrides()
    assert with_pref.plan.runs == without.plan.runs
