"""The paper's swing through the two built FMUs, co-simulated by fmpy (issue 2).

Uses the session fixture ``built_fmus`` (tests/conftest.py): the plant and controller FMUs
built once by build_fmus.py into a temporary folder.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import run_main

from fmu_src.model.params import DEG
from rigs.cosim.master import cosimulate
from rigs.cosim.results import read_csv
from rigs.plan.reference import simulate_continuous, simulate_sampled
from rigs.plan.scenarios import fmu_parameters, paper_scenario, plan, run_swing
from rigs.verify.metrics import swing_metrics, torque_smoothness
from rigs.verify.requirements import SwingSpec, evaluate, failures, format_verdicts

T_END = 4.0  # s: the planned swing settles by ~3 s (impact ~1.2 s)


def _run(built_fmus, sc, tmp_path=None):
    return run_swing(sc, built_fmus["plant"], built_fmus["controller"], tmp_path, plots=False,
                     log=lambda *_: None)


@pytest.fixture(scope="module")
def literal(built_fmus):
    return _run(built_fmus, paper_scenario("literal", t_end=T_END))


@pytest.fixture(scope="module")
def planned27(built_fmus):
    return _run(built_fmus, paper_scenario("planned", t_end=T_END))


def _limits_hold(d, sc):
    # the applied torques never exceed the motor limits (1e-9: float round-off of the clip)
    assert np.max(np.abs(d["tau1"])) <= sc.pm.tau1_max + 1e-9
    assert np.max(np.abs(d["tau2"])) <= sc.pm.tau2_max + 1e-9
    # the controller's own commands respect them too (R9: clip after compensation)
    assert np.max(np.abs(d["tau1_cmd"])) <= sc.pm.tau1_max + 1e-9
    assert np.max(np.abs(d["tau2_cmd"])) <= sc.pm.tau2_max + 1e-9


def test_literal_reproduction(literal):
    rep = literal
    m, d, sc = rep.metrics, rep.result.data, rep.scenario
    assert rep.result.error is None
    # docs/model.md "open problems": a little under 27 m/s, within 5 % (both motors saturate)
    assert 0.95 * 27.0 < m.vx_impact < 27.0
    # and the literal law leaves the shoulder's range (documented, not a target)
    assert m.theta1_min < sc.pm.theta1_min or m.theta1_max > sc.pm.theta1_max
    _limits_hold(d, sc)
    # Fig. 6: both motors reach their limits in the downswing (share > 10 %)
    assert m.sat1_share > 0.1 and m.sat2_share > 0.1


def test_planned_27(planned27):
    rep = planned27
    m, d, sc = rep.metrics, rep.result.data, rep.scenario
    assert rep.result.error is None
    assert abs(m.vx_impact / 27.0 - 1.0) < 0.01  # issue 2: +-1 % of the requested v_x
    # the finish: |theta - theta_f| < 0.05 rad and both speeds < 0.05 rad/s before the end
    assert math.isfinite(m.t_settled) and m.t_settled < sc.t_end
    assert abs(m.theta_err) < 0.05
    _limits_hold(d, sc)
    # finish posture "arm up, wrist at +120 deg" (docs/model.md); 1.5 deg: the wrist target
    # theta2_post is 1 deg inside the free range, the arm takes up the difference in alpha
    assert abs(d["theta2"][-1] - 120 * DEG) < 1.5 * DEG
    assert abs(d["theta1"][-1] - math.pi) < 1.5 * DEG
    # the follow-through stays inside the shoulder's upper limit
    assert m.theta1_max < sc.pm.theta1_max
    # issue 10 item 3: on the default robot the planned 27 m/s swing keeps the shoulder in
    # its range (the planner raised omega for a shorter backswing) and meets every
    # requirement of rigs.verify.requirements
    assert m.theta1_min >= sc.pm.theta1_min
    assert [v.name for v in rep.verdicts if v.passed is not True] == []
    # fix 5: every step's change of the applied torques stays within the drive's slew
    # limit times h (1e-9: round-off of prev +- rate * h), and the limit is reached
    steps = (np.abs(np.diff(d["tau1"])), np.abs(np.diff(d["tau2"])))
    assert np.max(steps[0]) <= sc.pm.tau1_rate_max * sc.h + 1e-9
    assert np.max(steps[1]) <= sc.pm.tau2_rate_max * sc.h + 1e-9
    assert np.max(steps[0]) > 0.99 * sc.pm.tau1_rate_max * sc.h  # not vacuous


@pytest.mark.parametrize("v_x", [20.0, 30.0])
def test_planned_other_speeds(built_fmus, v_x):
    rep = _run(built_fmus, paper_scenario("planned", v_x=v_x, t_end=T_END))
    m = rep.metrics
    assert rep.result.error is None
    assert abs(m.vx_impact / v_x - 1.0) < 0.01  # issue 2: same gains, +-1 %
    assert math.isfinite(m.t_settled) and abs(m.theta_err) < 0.05  # finish reached
    _limits_hold(rep.result.data, rep.scenario)


def test_cosim_equals_sampled_reference(built_fmus, planned27):
    # the sampled reference has the rig's exact timing: any gap is a wiring bug
    sc = planned27.scenario
    ref = simulate_sampled(sc.pc, sc.pm, sc.setup, h=sc.h, t_end=sc.t_end)
    d = planned27.result.data
    assert len(ref) == len(d)
    for name in ("theta1", "theta2", "dtheta1", "dtheta2", "tau1", "tau2", "E", "theta"):
        # 1e-9: the same float operations in the same order; only JSON-free float transfer
        assert np.max(np.abs(d[name] - ref[name])) < 1e-9, name


def test_cosim_vs_continuous_reference(literal):
    # the gap to the continuous law is the zero-order hold of the macro step: first order
    def gap(sc, d, pc, pm):
        cont = simulate_continuous(pc, pm, sc.setup, t_end=1.6)
        mc = swing_metrics(cont, pc.theta_f, pm.tau1_max, pm.tau2_max)
        m = swing_metrics(d, pc.theta_f, pm.tau1_max, pm.tau2_max)
        return abs(m.vx_impact / mc.vx_impact - 1.0)
    sc = literal.scenario
    # literal mode at the default 1 ms: issue 2's bound, 0.5 % (measured 0.18 %)
    assert gap(sc, literal.result.data, sc.pc, sc.pm) < 0.005
    # planned mode without its sampled state (slew limits, hold preference: fix 5), which
    # the continuous law cannot have: the gap halves with h (0.65 leaves room for O(h^2)
    # terms) and is inside 0.5 % at h = 0.5 ms (measured 0.62 % at 1 ms, 0.38 % at 0.5 ms)
    # (without fix 11's head-speed loop, which closes on that error: 0.10 % at both h)
    # (the plan of the model alone, the ladders: the robust planner's open-loop plan
    # already agrees to 0.05 % at 1 ms, below what halving h can show)
    sc = paper_scenario("planned", t_end=1.6, gains={"speed_loop": 0, "start_push": 0})
    sc.uncertainty = ()
    sc = plan(sc, log=lambda *_: None)
    pm = sc.pm._replace(tau1_rate_max=1e9, tau2_rate_max=1e9)
    pc = sc.pc._replace(alloc_hold_T=0.0)
    g1 = gap(sc, simulate_sampled(pc, pm, sc.setup, h=1e-3, t_end=1.6), pc, pm)
    g05 = gap(sc, simulate_sampled(pc, pm, sc.setup, h=5e-4, t_end=1.6), pc, pm)
    assert g05 <= 0.65 * g1 and g05 < 0.005


def test_results_csv_written(built_fmus, tmp_path):
    sc = paper_scenario("literal", t_end=0.5)
    rep = _run(built_fmus, sc, tmp_path)
    back = read_csv(tmp_path / "swing.csv")
    assert back.dtype.names[0] == "time"  # time first, as fmpy's results
    assert len(back) == 501  # t_k = k h for k = 0..500
    assert np.max(np.abs(back["theta1"] - rep.result.data["theta1"])) == 0.0  # repr round-trip


def test_fmu_failure_keeps_results(built_fmus, tmp_path):
    # a stop scale at its lower bound with a 20 ms step makes the plant's state blow up in
    # the first stop contact; the master must stop, keep the rows and report the FMU's text
    sc = paper_scenario("literal", t_end=3.0, h=0.02)
    pp, cp = fmu_parameters(sc)
    pp.update(sigma=0.05 * DEG, h_int_max=0.01)
    res = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=3.0, h=0.02,
                     plant_params=pp, controller_params=cp, out_csv=tmp_path / "f.csv")
    # whichever FMU meets the blow-up first reports it: the plant's RK4 or the controller's
    # law evaluated on the huge (still finite) state the plant hands it
    assert res.error is not None and res.failed in ("plant", "controller")
    assert "not finite" in res.error or "failed" in res.error
    assert 1 < len(res.data) < 151  # some rows, not all
    assert len(read_csv(tmp_path / "f.csv")) == len(res.data)  # written despite the failure


def test_planner_converges_for_heavy_variant():
    sc = plan(paper_scenario("planned", variant="heavy", t_end=2.0), log=lambda *_: None)
    # the offline correction works on the heavy plant too (+-1 %)
    assert sc.plan.converged and abs(sc.plan.vx_planned / 27.0 - 1) < 0.01


def test_cli_swing_subprocess(built_fmus, tmp_path, capsys):
    fmu_dir = built_fmus["plant"].parent
    out = tmp_path / "swing"
    r = subprocess.run([sys.executable, "-m", "rigs.cli.main", "swing", "--t-end", "1.5",
                        "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "club-head speed at impact" in r.stdout and "error to theta_f" in r.stdout
    for name in ("swing.csv", "metrics.json", "fig6_torques.png", "fig10_energy.png"):
        assert (out / name).is_file(), name
    # a bad value gives exit 2 and a message naming the variable, the value and the range
    # (in this process: the same parser and check, without a second interpreter start-up)
    rc, _, err = run_main(capsys, "swing", "--v-x", "-3", "--fmu-dir", fmu_dir)
    assert rc == 2 and "v_x" in err and "-3" in err


def test_cli_swing_against_the_robot_emulator(built_fmus, tmp_path):
    # issue 6: the same swing table plus the link's health, end to end on loopback; the
    # emulator's watchdog and the link's latency limit are relaxed to 0.5 s so a loaded
    # machine's stalls cannot trip them (measured: an 85 ms stall at a load of 5; the limits
    # have their own tests); --uncertainty none: the ladders plan for the link's one-period
    # delay (the robust search's corners would run the delayed loop's Python steps, ~10 s)
    fmu_dir = built_fmus["plant"].parent
    r = subprocess.run([sys.executable, "-m", "rigs.cli.main", "swing", "--plant", "hil",
                        "--t-end", "1.6", "--hil-watchdog", "0.5", "--hil-max-rtt", "0.5",
                        "--uncertainty", "none",
                        "--out", str(tmp_path),
                        "--fmu-dir", str(fmu_dir), "--quiet", "--no-plots"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 3), r.stdout[-2000:] + r.stderr[-2000:]
    assert "HIL link health" in r.stdout and "real-time pacing" in r.stdout
    assert "N/A   finish" in r.stdout  # 1.6 s cannot show the finish settled by 4 s
    assert "HIL link verdict: PASS" in r.stdout  # the verdict is printed and passes
    m = json.loads((tmp_path / "metrics.json").read_text())["metrics"]
    # the robot applies each command one period late (sampled hardware): the impact speed
    # stays within 6 % of the requested 27 m/s (measured: -0.9 % on a quiet machine, down
    # to -4.8 % at a load of 5 on 2 cores, where the emulator misses ticks); the run is too
    # short to judge the finish (N/A), and the delay usually costs more than the 0.5 %
    # speed band, so the swing's own verdict may be a FAIL on speed (exit 3)
    assert abs(m["vx_impact"] / 27.0 - 1.0) < 0.06


def test_heavy_club_at_27_passes_the_requirements_through_the_fmus(built_fmus):
    # issue 10: the heavy club's finish used to end 1.38 rad off theta_f and its shoulder
    # swept -317..362 deg; with the controlled backswing the planner finds (fixes 7-8) it
    # meets every requirement at a 1 ms step through the FMUs: speed (0.5 %), finish
    # (settled by 4 s, staying), torque and slew limits, the shoulder range and the 300 N.m
    # stop peak
    sc = plan(paper_scenario("planned", variant="heavy", t_end=4.5), log=lambda *_: None)
    rep = _run(built_fmus, sc)
    v = evaluate(rep.result.data, sc.pc, sc.pm)
    assert rep.result.error is None
    assert failures(v) == [], format_verdicts(v)
    rng = next(x for x in v if x.name == "shoulder_range")
    assert sc.pm.theta1_min / DEG <= rng.value[0] and "shoulder used" in rng.text
    # and the downswing's tau1 is one a drive can follow (issue 10 item 2): at most one
    # full reversal, total variation <= 800 N.m
    s = torque_smoothness(rep.result.data, sc.pm.tau1_max)
    assert s["full_reversals"] <= 1 and s["total_variation"] <= 800.0, s


def test_literal_mode_is_not_judged_on_slew(literal):
    # the paper's law has no slew limit (fix 5 is planned mode's); its own verdicts exist
    sc, d = literal.scenario, literal.result.data
    names = [x.name for x in evaluate(d, sc.pc, sc.pm, SwingSpec(check_slew=False))]
    assert "slew" not in names and "speed" in names
    # and it does reverse faster than the drive could follow (why fix 5 exists)
    assert np.max(np.abs(np.diff(d["tau1"]))) > sc.pm.tau1_rate_max * sc.h


def test_link_health_names_when_the_robot_dropped_to_its_safe_state():
    """The HIL table reports a trip into the safe state during the swing (not the disarm
    that follows the last step), and 'never' when the robot stayed armed."""
    import numpy as np

    from rigs.cli.swing import link_health

    dt = [("link_ok", bool), ("safe_state", bool), ("frames_lost", int)]
    ok = np.zeros(5, dtype=dt)
    ok["link_ok"] = True
    assert "during the swing  never" in link_health(ok)
    tripped = ok.copy()
    tripped["safe_state"][3:] = True
    assert "yes, from step 3" in link_health(tripped)
