"""The controlled backswing, release and follow-through of planned mode (fixes 7-10) and
the planner's verdicts.

Pure Python, no FMUs, short horizons: fixes 8, 9 and 10 meet the wrist's posture target
first and the target acceleration second (backswing, follow-through, downswing); fix 7
caps the backswing's energy target and leaves the target acceleration continuous where
the backswing turns; the planner names what a failed plan fails, the downswing
smoothness of tau1 included.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fmu_src.model.control import (
    allocate,
    control_law,
    law_coefficients,
    posture_acceleration,
    slew_box,
)
from fmu_src.model.dynamics import bias, inverse_mass_matrix
from fmu_src.model.params import DEG, controller_params, plant_params, plant_setup
from fmu_src.model.stops import stop_torque
from rigs.cosim.results import DTYPE
from rigs.plan.planner import plan_swing
from rigs.verify.requirements import DEFAULT_SPEC, evaluate

SETTINGS = settings(max_examples=150, deadline=None)


def real(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def wrist_line(th1, th2, dth1, dth2, pm):
    """``(n12, n22, c)``: the wrist's acceleration is n12 tau1 + n22 tau2 + c."""
    n11, n12, n22 = inverse_mass_matrix(th2, pm)
    n1, n2 = bias(th1, th2, dth1, dth2, pm)
    return n12, n22, -n12 * n1 + n22 * (stop_torque(th2, dth2, pm) - n2)


def _big_drives(variant):
    """Drives three times the named ones' (a box that often allows the wrist's target: the
    properties are about the allocation, the limits only decide when they apply)."""
    return plant_params(variant=variant, tau1_max=300.0, tau2_max=30.0, tau1_rate_max=1e5,
                        tau2_rate_max=1e4)


def _meets_wrist_target(x, pc, pm, prev, phase, direction):
    """The law at state ``x`` with previous command ``prev``: ``assume`` it is in
    ``phase`` with ``direction`` (sign of dtheta, 0: any) and that the slew/magnitude box
    can give the wrist's posture acceleration u; then assert the law meets u (round-off of
    the products) inside the box. Returns ``(out, u, n12, n22, c, box)``."""
    th1, th2, dth1, dth2 = x
    out = control_law(th1, th2, dth1, dth2, pc, pm, prev=prev)
    assume(out.phase == phase and (direction == 0 or out.dtheta * direction > 0.0))
    u = posture_acceleration(out.theta, th2, dth2, phase, out.dtheta, pc, pm)
    n12, n22, c = wrist_line(th1, th2, dth1, dth2, pm)
    box = slew_box(prev, pm)
    s = sorted(n12 * a + n22 * b for a in box[:2] for b in box[2:])
    scale = abs(n12) * 100.0 + abs(n22) * 10.0 + abs(c) + abs(u)
    assume(s[0] + 1e-9 * scale < u - c < s[-1] - 1e-9 * scale)  # the box can give u
    # the wrist's acceleration is its posture target (round-off of the products) ...
    assert abs(n12 * out.tau1 + n22 * out.tau2 + c - u) <= 1e-9 * scale
    # ... inside the box (exact: allocate clips to it)
    assert box[0] <= out.tau1 <= box[1] and box[2] <= out.tau2 <= box[3]
    return out, u, n12, n22, c, box


@SETTINGS
@given(variant=st.sampled_from(("light", "heavy")), th1=real(-3.0, -0.05),
       th2=real(-40 * DEG, 40 * DEG), dth1=real(-15.0, -0.5), dth2=real(-3.0, 3.0),
       p1=real(-300.0, 300.0), p2=real(-30.0, 30.0), dt=real(1e-4, 5e-3))
def test_posture_first_meets_the_wrist_target_whenever_the_box_allows(variant, th1, th2,
                                                                      dth1, dth2, p1, p2,
                                                                      dt):
    pm = _big_drives(variant)
    pc = controller_params(pre_posture_first=1.0)
    prev = (p1, p2, dt)
    # the backswing, where fix 8 acts
    out, u, n12, n22, c, box = _meets_wrist_target((th1, th2, dth1, dth2), pc, pm, prev,
                                                   0, -1)
    # and, second, no torque pair on the wrist's line inside the box comes closer to the
    # target acceleration of (6) than the one chosen (the law's R; 1e-9: round-off)
    a1, a2, _ = law_coefficients(th2, pm)
    R = a1 * out.tau1 + a2 * out.tau2 - out.ddtheta_err
    best = math.inf
    for t1 in np.linspace(box[0], box[1], 401):
        t2 = (u - c - n12 * t1) / n22
        if box[2] - 1e-12 <= t2 <= box[3] + 1e-12:
            best = min(best, abs(a1 * t1 + a2 * t2 - R))
    assert abs(out.ddtheta_err) <= best + 1e-9 * (abs(R) + abs(a1) * 100 + abs(a2) * 10)


@SETTINGS
@given(variant=st.sampled_from(("light", "heavy")), th1=real(0.3, 4.0),
       th2=real(-60 * DEG, 130 * DEG), dth1=real(-15.0, 25.0), dth2=real(-40.0, 40.0),
       p1=real(-300.0, 300.0), p2=real(-30.0, 30.0), dt=real(1e-4, 5e-3))
def test_follow_through_posture_first_meets_the_wrist_target_whenever_the_box_allows(
        variant, th1, th2, dth1, dth2, p1, p2, dt):
    # fix 9: after impact the same priority as fix 8 (_big_drives):
    # the wrist's target inside the box, and the target acceleration of (18) is left only
    # as far as the line needs
    pm = _big_drives(variant)
    pc = controller_params(post_posture_first=1.0)
    prev = (p1, p2, dt)
    # the follow-through, where fix 9 acts
    out, u, n12, n22, c, box = _meets_wrist_target((th1, th2, dth1, dth2), pc, pm, prev,
                                                   1, 0)
    scale = abs(n12) * 100.0 + abs(n22) * 10.0 + abs(c) + abs(u)
    free = control_law(th1, th2, dth1, dth2, pc._replace(post_posture_first=0.0), pm,
                       prev=prev)
    if free.ddtheta_err == 0.0 and abs(n12 * free.tau1 + n22 * free.tau2 + c - u) <= (
            1e-9 * scale):
        # where the box gives both targets, the priority changes nothing: theta'' is on
        # its target too (1e-9: round-off of a1 tau1 + a2 tau2)
        a1, a2, _ = law_coefficients(th2, pm)
        R = a1 * out.tau1 + a2 * out.tau2 - out.ddtheta_err
        assert abs(out.ddtheta_err) <= 1e-9 * (abs(a1) * 300 + abs(a2) * 30 + abs(R))


@SETTINGS
@given(variant=st.sampled_from(("light", "heavy")), th1=real(-3.0, -0.05),
       th2=real(-130 * DEG, 130 * DEG), dth1=real(0.5, 25.0), dth2=real(-40.0, 40.0),
       p1=real(-300.0, 300.0), p2=real(-30.0, 30.0), dt=real(1e-4, 5e-3))
def test_controlled_release_meets_the_wrist_target_in_the_downswing(variant, th1, th2, dth1,
                                                                    dth2, p1, p2, dt):
    # fix 10: in the downswing the wrist follows its PD to theta2 = 0 first (three times
    # the drives, as above); off (the paper's free release) with K_rel = D_rel = 0
    pm = _big_drives(variant)
    pc = controller_params(pre_posture_first=1.0, K_rel=100.0, D_rel=20.0)
    prev = (p1, p2, dt)
    # the downswing: the wrist's target is the PD's, met inside the box
    out, u, *_ = _meets_wrist_target((th1, th2, dth1, dth2), pc, pm, prev, 0, +1)
    assert u == -100.0 * th2 - 20.0 * dth2
    assert posture_acceleration(out.theta, th2, dth2, 0, out.dtheta,
                                pc._replace(K_rel=0.0, D_rel=0.0), pm) is None


def test_posture_first_is_the_same_allocation_on_the_wrists_line():
    # allocate() is the one projection for both priorities: on the wrist's line the result
    # equals the allocation with (n12, n22) in place of (a1, a2) (exact: same arithmetic)
    pm, pc = plant_params(variant="heavy"), controller_params(pre_posture_first=1.0)
    x = (-1.5, 0.4, -9.0, 6.0)
    out = control_law(*x, pc, pm)
    assert out.phase == 0 and out.dtheta < 0.0
    n12, n22, c = wrist_line(*x, pm)
    u = posture_acceleration(out.theta, x[1], x[3], 0, out.dtheta, pc, pm)
    t1, t2 = allocate(u - c, n12, n22, out.tau1_unlimited, 0.0, slew_box(None, pm))
    assert abs(t1 - out.tau1) < 1e-9 and abs(t2 - out.tau2) < 1e-9  # 1e-9: c's sum order


def _R(out, th2, pm):
    """The a1 tau1 + a2 tau2 the law asked for (the target acceleration of (6) plus the
    state's bias terms, before the allocation)."""
    a1, a2, _ = law_coefficients(th2, pm)
    return a1 * out.tau1 + a2 * out.tau2 - out.ddtheta_err


@SETTINGS
@given(th1=real(-3.0, -0.3), th2=real(-1.5, 1.5), dth2=real(-12.0, 12.0), tb=real(1.0, 4.0))
def test_backswing_cap_lowers_the_target_and_keeps_ddtheta_continuous(th1, th2, dth2, tb):
    from fmu_src.model.kinematics import dalpha
    pm = plant_params()
    pc = controller_params(theta_back=tb, speed_loop=0.0, start_push=0.0)
    E_i = 0.5 * (27.0 / 1.05) ** 2  # E_i* of (10) at the defaults (E_margin = 1)
    cap = 0.5 * pc.omega ** 2 * tb * tb
    k = dalpha(th2, pm)
    eps = 1e-7
    # the same posture just before and just after the turn of the backswing (dtheta = -+eps)
    back, down = (control_law(th1, th2, s * eps - k * dth2, dth2, pc, pm) for s in (-1, 1))
    assume(back.phase == 0 and down.phase == 0)
    assert back.dtheta < 0.0 < down.dtheta
    # the backswing's target is the capped level, the downswing's E_i* (1e-9: round-off)
    assert abs(back.E_star - min(E_i, cap)) <= 1e-9 * E_i
    assert abs(down.E_star - E_i) <= 1e-9 * E_i
    # the energy term of (6) is proportional to dtheta, so the target acceleration does not
    # jump where the backswing turns: the two R differ by O(eps) (the gain times the
    # target's step, E_i* * E_i*/cap ~ 1e3, times 2 eps) plus round-off of the bias terms
    R_b, R_d = _R(back, th2, pm), _R(down, th2, pm)
    assert abs(R_b - R_d) <= 1e-9 * (1.0 + abs(R_b)) + 2e3 * 2 * eps * pc.K_e * E_i


def test_smoothness_verdict_counts_full_reversals_in_the_downswing():
    # a synthetic swing (theta from its top to impact, never settled: the window runs to
    # the end) whose tau1 swings between the limits one time more than the spec allows
    # fails; as many times as it allows passes (issue 10 item 2, issue 21 item 6)
    n_ok = DEFAULT_SPEC.smooth_full_max
    n = 200
    t = np.arange(n) * 1e-3
    data = np.zeros(n, dtype=DTYPE)
    data["time"] = t
    data["theta"] = np.linspace(-3.0, 0.01, n)  # the top first, impact at the last step
    pm = plant_params()
    for k, ok in ((n_ok, True), (n_ok + 1, False)):
        data["tau1"] = 100.0 * np.cos(np.pi * k * np.linspace(0.0, 1.0, n))
        v = next(v for v in evaluate(data, controller_params(), pm)
                 if v.name == "tau1_smoothness")
        assert v.passed is ok and (v.margin >= 0.0) is ok, v.text


def test_a_failed_plan_names_its_failing_requirements():
    # 60 m/s at the paper's omega needs a backswing far beyond the shoulder's range (the
    # top is about sqrt(2 E_i*)/omega = 11 rad): one cheap candidate (no ladders, a 2 s
    # horizon) fails and says so by requirement name
    pm, pc = plant_params(), controller_params(v_x=60.0)
    p = plan_swing(pc, pm, plant_setup(), ladder=(10.0,), omegas=(), kefs=(), backswings=(),
                   follows=(), t_end=2.0)
    assert not p.plan.passed and "shoulder_range" in p.plan.failed
    assert tuple(v.name for v in p.verdicts if v.passed is False) == p.plan.failed
    assert "tau1_smoothness" in [v.name for v in p.verdicts]  # judged with the others
