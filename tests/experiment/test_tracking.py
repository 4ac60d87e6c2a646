"""The feedforward + PD law (fmu_src.model.tracking) and the tracking FMU: pure maths, then the
built FMU through fmpy and through the plain C host (no Python in the process)."""

from __future__ import annotations

import math
import zipfile

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from fmu_src.model.params import TRACKING_TABLE, controller_params, plant_params, tracking_params
from fmu_src.model.tracking import (
    BANDWIDTH,
    PLAN_RESOURCE,
    ZETA,
    Plan,
    parse_plan,
    pd_gains,
    reference,
    tracking_law,
)

H = 1e-3


def cubic_plan(n=11, dt=0.1):
    """A plan whose angles are a cubic in t (speeds its derivative): Hermite is exact."""
    ts = tuple(k * dt for k in range(n))
    th = tuple(0.3 * t ** 3 - t ** 2 + 0.5 * t for t in ts)
    w = tuple(0.9 * t ** 2 - 2 * t + 0.5 for t in ts)
    tau = tuple(float(k) for k in range(n))
    return Plan(ts, tau, tuple(-x for x in tau), th, tuple(-x for x in th), w,
                tuple(-x for x in w), ())


@given(st.floats(0.0, 1.0))
def test_hermite_is_exact_for_a_cubic(t):
    p = cubic_plan()
    assume(min(abs(t - tk) for tk in p.t) > 2e-9)  # off the snap band T_SNAP of a sample
    r = reference(p, t)
    # cubic Hermite reproduces a cubic to round-off (values of order 1)
    assert abs(r.th1 - (0.3 * t ** 3 - t ** 2 + 0.5 * t)) < 1e-12
    assert abs(r.th2 + r.th1) < 1e-12  # the second joint is the mirror


@given(st.integers(0, 9), st.floats(0.0, 1.0, exclude_max=True))
def test_feedforward_is_held_and_speeds_linear(k, s):
    p = cubic_plan()
    t = p.t[k] + s * (p.t[k + 1] - p.t[k])
    assume(p.t[k] + 2e-9 < t < p.t[k + 1] - 2e-9)  # inside step k, off the snap bands
    r = reference(p, t)
    assert r.tau1_ff == p.tau1[k]  # zero-order hold: the torque the model held over step k
    lin = p.dth1[k] + (t - p.t[k]) / (p.t[k + 1] - p.t[k]) * (p.dth1[k + 1] - p.dth1[k])
    assert abs(r.dth1 - lin) < 1e-12


def test_samples_snap_and_the_end_holds():
    p = cubic_plan()
    # t_{k-1} + h differs from k h by round-off: still sample k (not k-1's torque)
    t = 0.7000000000000001 - 1e-15
    assert reference(p, t).tau1_ff == p.tau1[7]
    end = reference(p, 5.0)
    assert (end.th1, end.dth1, end.dth2, end.tau1_ff) == (p.th1[-1], 0.0, 0.0, p.tau1[-1])
    start = reference(p, -1.0)
    assert (start.th1, start.tau1_ff) == (p.th1[0], p.tau1[0])


@given(st.floats(-0.1, 0.1), st.floats(-1.0, 1.0))
def test_pd_sign_and_saturation(e, de):
    p = cubic_plan()
    g = tracking_params()
    r = reference(p, 0.35)
    out = tracking_law(0.35, r.th1 - e, r.th2, r.dth1 - de, r.dth2, p, g)
    pd = g.Kp1 * e + g.Kd1 * de
    assert out.tau1_pd == pytest.approx(pd, rel=1e-12, abs=1e-12)  # Kp e + Kd de
    # the command is the clipped sum of its parts, never beyond the limit
    u1, u2 = out.tau1_ff + out.tau1_pd, out.tau2_ff + out.tau2_pd
    assert out.tau1 == min(max(u1, -g.tau1_max), g.tau1_max)
    assert out.saturated == (abs(u1) > g.tau1_max or abs(u2) > g.tau2_max)


def test_default_gains_follow_the_rule():
    pc, pm = controller_params(), plant_params()
    rule = pd_gains(pc.theta2_post, pm, BANDWIDTH, ZETA)
    table = [r.default for r in TRACKING_TABLE[:4]]
    for got, want in zip(table, rule):
        assert got == pytest.approx(want, rel=1e-3)  # table rounded to 4 digits


# ------------------------------------------------------------------------ built FMU
def _default_plan(fmu):
    with zipfile.ZipFile(fmu) as z:
        return parse_plan(z.read(f"resources/{PLAN_RESOURCE}").decode())


def test_tracking_fmu_validates_and_carries_a_plan(built_fmus):
    import build_fmus

    assert build_fmus.validate(built_fmus["tracking"]) == []  # fmpy validate: no message
    plan = _default_plan(built_fmus["tracking"])
    assert plan.t[0] == 0.0 and len(plan.t) == 6001  # the default 6 s plan at 1 ms


def _law_rows(plan, inputs, n):
    g = tracking_params()
    return [tracking_law((k + 1) * H, *inputs[k], plan, g) for k in range(n)]


def test_tracking_fmu_in_fmpy_equals_the_law(built_fmus, fmu_slave):
    s, vr = fmu_slave(built_fmus["tracking"])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    plan = _default_plan(built_fmus["tracking"])
    n = 50
    inputs = [(0.01 * k, -0.02 * k, 0.3, -0.1) for k in range(n)]
    want = _law_rows(plan, inputs, n)
    names = ["theta1", "theta2", "dtheta1", "dtheta2"]
    for k in range(n):
        s.setReal([vr[x] for x in names], list(inputs[k]))
        s.doStep(k * H, H)
        s.setReal([vr[x] for x in names], list(inputs[k]))
        tau1, tau2 = s.getReal([vr["tau1"], vr["tau2"]])
        # the same fmu_src function on the same floats: exact
        assert (tau1, tau2) == (want[k].tau1, want[k].tau2)


def test_tracking_fmu_in_plain_c_host(built_fmus, tmp_path):
    from native.build_native import compile_c_host
    from tests.native.test_native import Unzipped, run_host  # the C host harness of the shim tests

    host = compile_c_host(tmp_path / "c_host")
    fmu = Unzipped(built_fmus["tracking"], tmp_path / "tracking")
    n = 30
    inputs = [(0.01 * k, -0.02 * k, 0.3, -0.1) for k in range(n)]
    proc, rows = run_host(host, fmu, ["theta1", "theta2", "dtheta1", "dtheta2"], inputs,
                          ["tau1", "tau2", "tau1_ff"])
    assert proc.returncode == 0, proc.stderr
    plan = _default_plan(built_fmus["tracking"])
    want = _law_rows(plan, inputs, n)
    assert len(rows) == n
    for k, (row, w) in enumerate(zip(rows, want)):
        assert row[0] == pytest.approx((k + 1) * H, rel=1e-12)  # t_{k+1} = (k + 1) h
        # %.17g in the C host: exact round trip of the doubles
        assert (row[1], row[2], row[3]) == (w.tau1, w.tau2, w.tau1_ff)


def _status_and_log(fmu_slave, fmu, setup):
    log = []
    s, vr = fmu_slave(fmu, log)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    try:
        setup(s, vr)
        s.exitInitializationMode()
        s.doStep(0.0, H)
        status = 0
    except Exception as exc:  # fmpy raises FMICallException for Discard/Error
        status = getattr(exc, "status", -1)
    return status, " ".join(m for _, m in log)


def test_bad_gain_is_an_error_with_its_range(built_fmus, fmu_slave):
    status, text = _status_and_log(fmu_slave, built_fmus["tracking"],
                                   lambda s, vr: s.setReal([vr["Kp1"]], [-5.0]))
    assert status == 3  # fmi2Error (the shim)
    assert "Kp1 = -5" in text and "[0.0, 100000.0]" in text  # variable, value, range


def test_bad_plan_is_an_error_naming_the_line(built_fmus, fmu_slave, tmp_path):
    bad = tmp_path / "bad_plan.csv"
    bad.write_text("# golfrig plan\n# format_version = 1\ntime [s],tau1 [N.m],tau2 [N.m],"
                   "theta1 [rad],theta2 [rad],dtheta1 [rad/s],dtheta2 [rad/s]\n"
                   "0.0,0,0,0,0,0,0\n0.001,0,0,inf,0,0,0\n")
    status, text = _status_and_log(
        fmu_slave, built_fmus["tracking"],
        lambda s, vr: s.setString([vr["plan_file"]], [str(bad)]))
    assert status == 3  # fmi2Error from exitInitializationMode
    assert "bad_plan.csv line 5" in text and "theta1" in text and "not finite" in text


def test_plan_file_parameter_replaces_the_resource(built_fmus, fmu_slave, tmp_path):
    from rigs.plan.plan_file import write_plan

    p = Plan((0.0, 1.0), (3.0, 4.0), (0.5, 0.5), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0),
             (0.0, 0.0), ())
    path = write_plan(tmp_path / "flat.csv", p)
    s, vr = fmu_slave(built_fmus["tracking"])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setString([vr["plan_file"]], [str(path)])
    s.exitInitializationMode()
    s.setReal([vr[n] for n in ("theta1", "theta2", "dtheta1", "dtheta2")], [0.0] * 4)
    # on the plan with zero error: the command is the file's feedforward
    assert s.getReal([vr["tau1"], vr["tau2"]]) == [3.0, 0.5]
    assert math.isfinite(s.getReal([vr["E"]])[0])


# ------------------------------------------------------------------------ PD stability
def test_pd_stability_prediction_matches_simulation():
    from rigs.verify.tracking_stability import analyse, finish_posture, simulate_finish

    pc, pm, tp = controller_params(), plant_params(), tracking_params()
    q, T = finish_posture(pc, pm), 2e-3
    rep = analyse(tp, pm, q, T, H)
    assert rep.rho < 1.0 and rep.h_limit is not None and rep.h_limit > 5 * H
    errs, lin = simulate_finish(tp, pm, q, T, H, 300)
    # 1 mrad start error: the nonlinear loop follows the linear recursion to ~1e-3 relative
    assert float(abs(errs - lin).max() / abs(errs).max()) < 1e-2
    # and decays as the spectral radius says: |e_300| ~ rho^300 |e_0| within a factor 10
    ratio = abs(errs[-1][:2]).max() / abs(errs[0][:2]).max()
    assert rep.rho ** 300 / 10 < ratio < rep.rho ** 300 * 10
    # either side of the predicted largest stable step: decays below it, grows above it
    for factor, grows in ((0.8, False), (1.25, True)):
        h = rep.h_limit * factor
        e, _ = simulate_finish(tp, pm, q, T, h, 60)
        end = abs(e[-1][:2]).max() > abs(e[0][:2]).max()
        assert end == grows, (factor, h)


def test_tracking_fmu_state_replays(built_fmus, fmu_slave):
    s, vr = fmu_slave(built_fmus["tracking"])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    names = [vr[n] for n in ("theta1", "theta2", "dtheta1", "dtheta2")]

    def steps(k0, n):
        out = []
        for k in range(k0, k0 + n):
            s.setReal(names, [0.01 * k, 0.0, 0.1, 0.0])
            s.doStep(k * H, H)
            out.append(tuple(s.getReal([vr["tau1"], vr["tau2"], vr["theta1_ref"]])))
        return out

    steps(0, 900)  # into the downswing, where the reference moves fast
    state = s.getFMUstate()
    blob = s.serializeFMUstate(state)
    first = steps(900, 20)
    s.setFMUstate(state)
    assert steps(900, 20) == first  # the time (the plan's position) is part of the state
    s.setFMUstate(s.deSerializeFMUstate(blob))
    assert steps(900, 20) == first  # and survives serialization


def test_tracking_model_description(built_fmus):
    from fmpy import read_model_description

    from fmu_src.model.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS

    md = read_model_description(str(built_fmus["tracking"]))
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        if v.type == "Real":  # units everywhere, in the attribute and the description
            assert v.unit in units and v.description.endswith(f"[{v.unit}]"), v.name
    by_name = {v.name: v for v in md.modelVariables}
    # the energy controller's contract: the master and a mapping take it unchanged
    for s in CONTROLLER_INPUTS:
        assert by_name[s.name].causality == "input"
    for s in CONTROLLER_OUTPUTS:
        assert by_name[s.name].causality == "output" and by_name[s.name].type == s.type
    plan_file = by_name["plan_file"]
    assert (plan_file.type, plan_file.causality, plan_file.variability) == (
        "String", "parameter", "fixed")
    deps = {d.name for o in md.outputs if o.variable.name == "tau1" for d in o.dependencies}
    assert deps == {s.name for s in CONTROLLER_INPUTS}  # direct feedthrough of the state
