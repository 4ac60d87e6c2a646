"""The experiment of paper IV-B (rigs.experiment.run): the tracking FMU against the plant FMU
through the master, with and without the mismatch; and the plant's non-ideal options
(friction, lag, encoders), each changing the result in the expected direction while the
default (off) run stays bit-identical to the ideal plant of before issue 11.

Tiers: the plant class in-process for the options (imported under a private module name,
as tests/runtime/test_fmu_classes.py does), the built FMUs through the master for the experiment.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
from pathlib import Path

import pytest
from conftest import run_main

import build_fmus
from fmu_src.model.dynamics import dry_friction, total_energy
from fmu_src.model.params import plant_params
from rigs.experiment.run import DEFAULT_RESERVE, SETTLE_TOL, run_experiment
from rigs.plan.scenarios import paper_scenario
from rigs.robots.mismatch import NO_MISMATCH, mismatch

ROOT = Path(__file__).resolve().parents[2]
H = 1e-3


def _plant_class():
    path = ROOT / "plant_fmu" / "golfrig_plant.py"
    spec = importlib.util.spec_from_file_location("_experiment_golfrig_plant", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.GolfrigPlant


def run_plant(n, tau=(0.0, 0.0), **params):
    """The plant class in-process: ``n`` steps of H with torques ``tau`` held; returns
    [(outputs dict, true state)] per communication point."""
    P = _plant_class()(instance_name="t")
    for k, v in params.items():
        P._set_parameter(k, v)
    P.setup_experiment(0.0)
    P.exit_initialization_mode()
    names = P._output_names
    rows = [(dict(zip(names, P.outputs())), P._x)]
    for k in range(n):
        P._set_input("tau1", tau[0])
        P._set_input("tau2", tau[1])
        assert P.do_step(k * H, H)
        rows.append((dict(zip(names, P.outputs())), P._x))
    return rows


# ------------------------------------------------------------------ default: bit-identical
def test_default_plant_is_bit_identical_to_the_committed_reference():
    # tests/crosscheck/GolfrigPlant was generated before issue 11 by the ideal plant
    # (saturation, both stops); the options off must reproduce it bit for bit
    _, _, names, rows = build_fmus.crosscheck_reference("plant")
    with open(ROOT / "tests/crosscheck/GolfrigPlant/GolfrigPlant_ref.csv") as f:
        ref = [tuple(float(v) for v in r[1:]) for r in list(csv.reader(f))[1:]]
    assert [tuple(map(float, r)) for r in rows] == ref


def test_default_plant_class_equals_the_reference_run():
    _, u, _, rows = build_fmus.crosscheck_reference("plant")
    P = _plant_class()(instance_name="t")
    P.setup_experiment(0.0)
    P.exit_initialization_mode()
    grid = build_fmus._grid()  # the reference's h_k = t_(k+1) - t_k, as a CS master has it
    for k in range(100):  # the FMU class with its defaults: the same floats as the reference
        P._set_input("tau1", u[k][0])
        P._set_input("tau2", u[k][1])
        P.do_step(grid[k], grid[k + 1] - grid[k])
        assert tuple(P.outputs()[:4]) == tuple(rows[k + 1][:4])


# ------------------------------------------------------------------ each option's direction
def test_static_friction_holds_and_dissipates():
    # 0.3 N.m on the hanging arm (no gravity torque at theta = 0) is below 0.5 N.m breakaway
    free = run_plant(200, (0.3, 0.0), dtheta1_0=0.0)
    stuck = run_plant(200, (0.3, 0.0), dtheta1_0=0.0, tau_s1=0.5, tau_c1=0.3)
    assert free[-1][1][0] > 0.01  # without friction it swings away (> 10 mrad in 0.2 s)
    # with it the joint only creeps, slower than the regularisation speed w_stick
    assert abs(stuck[-1][1][2]) < plant_params().w_stick
    # coasting from 3 rad/s: dry friction takes energy (dE < the frictionless run's)
    pm0, pm1 = plant_params(), plant_params(tau_c1=0.5, tau_c2=0.05)
    a = run_plant(300, dtheta1_0=3.0)
    b = run_plant(300, dtheta1_0=3.0, tau_c1=0.5, tau_c2=0.05)
    assert total_energy(b[-1][1], pm1) < total_energy(a[-1][1], pm0) - 0.1  # > 0.1 J lost
    f1, f2 = dry_friction(-2.0, 3.0, pm1)
    assert f1 < 0 < f2  # friction torque opposes each joint's motion (added to N)


def test_motor_lag_delays_the_torque():
    T = 2e-3
    ideal = run_plant(20, (10.0, 1.0))
    lag = run_plant(20, (10.0, 1.0), motor_lag=T)
    first = lag[1][0]["tau1_applied"]
    # mean of 1 - exp(-t/T) over the first step: 1 - (T/h)(1 - exp(-h/T))
    assert first == pytest.approx(10.0 * (1 - T / H * (1 - math.exp(-H / T))), rel=1e-12)
    assert lag[-1][1][0] < ideal[-1][1][0]  # the lagged arm is behind
    assert lag[-1][0]["tau1_applied"] == pytest.approx(10.0, rel=1e-4)  # 10 T: settled


def test_encoder_quantises_only_the_measurement():
    n = 2.0 ** 10
    q = 2 * math.pi / n
    ideal = run_plant(50, (20.0, -2.0))
    enc = run_plant(50, (20.0, -2.0), encoder_counts=n)
    errs = []
    for (yi, xi), (ye, xe) in zip(ideal, enc):
        assert xe == xi  # the state (dynamics) is untouched
        for name in ("theta1", "theta2"):
            counts = ye[name] / q
            assert abs(counts - round(counts)) < 1e-9  # a whole number of counts
            assert abs(ye[name] - yi[name]) <= q / 2 + 1e-15  # within half a count
            errs.append(abs(ye[name] - yi[name]))
    assert max(errs) > q / 10  # and it does change the measurement


# ------------------------------------------------------------------ the experiment
@pytest.fixture(scope="module")
def scenario():
    return paper_scenario()


def _run(built_fmus, tmp_path, sc, **kw):
    rep = run_experiment(sc, built_fmus, tmp_path, plots=False, log=lambda *a: None, **kw)
    assert rep.result.error is None, rep.result.error
    return rep


def test_no_mismatch_reproduces_the_plan(built_fmus, tmp_path, scenario):
    rep = _run(built_fmus, tmp_path, scenario, mm=mismatch(**NO_MISMATCH))
    m = rep.metrics
    assert abs(m.vx_error) <= 2e-3  # acceptance: impact speed within 0.2 % of the plan
    assert m.rms_err1 <= 0.01 and m.rms_err2 <= 0.01  # acceptance: RMS <= 0.01 rad
    # stronger, a wiring check: the robot equals the model, the plan is the model's run and
    # the PD part is exactly 0, so the co-simulation reproduces the plan to round-off
    assert max(abs(a - b) for a, b in zip(rep.result.data["theta1"], rep.plan.th1)) < 1e-9


def test_default_mismatch_finish(built_fmus, tmp_path, scenario):
    rep = _run(built_fmus, tmp_path, scenario)
    m = rep.metrics
    assert m.settled and abs(m.finish_err) < SETTLE_TOL  # acceptance: within 0.05 rad
    # the mismatch shows as a deviation in the downswing (the paper's Figs. 13-15)
    assert m.rms_err1 > 1e-3 and m.rms_err2 > 1e-3
    # the plan leaves its reserve to the PD (issue 23): the feedforward stays within
    # (1 - r) tau_max, and neither PD is clipped through much of the downswing
    r1, r2 = DEFAULT_RESERVE
    assert max(map(abs, rep.plan.tau1)) <= (1 - r1) * 100.0 + 1e-9
    assert max(map(abs, rep.plan.tau2)) <= (1 - r2) * 10.0 + 1e-9
    assert m.pd_sat_down1 <= 0.25 and m.pd_sat_down2 <= 0.25


def test_default_mismatch_hitting_speed(built_fmus, tmp_path, scenario):
    m = _run(built_fmus, tmp_path, scenario).metrics
    assert abs(m.vx_error) <= 0.01  # issue 23: within 1 % of the planned hitting speed


def test_heavy_club_default_mismatch(built_fmus, tmp_path):
    # issue 23's done-when: within 1 % and settled. The plan's first swing falls > 1 % short
    # (measured -2.04 %: along the plan the robot's heavier club needs up to 118 N.m of the
    # shoulder's 103 over the last 57 ms before impact); the learning re-plans that final
    # push on the robot identified from the swing (measured +0.25 % on the next trial)
    rep = _run(built_fmus, tmp_path, paper_scenario(variant="heavy"))
    m = rep.metrics
    assert abs(m.vx_error) <= 0.01 and m.settled
    assert abs(m.vx_impact_plan / 27.0 - 1.0) <= 0.01  # the plan itself reaches 27 m/s
    first = rep.trials[0].vx_impact / m.vx_impact_plan - 1.0
    assert first < -0.01 and len(rep.trials) >= 2  # the first swing alone misses
    assert "final push" in rep.trials[1].note


def test_encoders_add_tracking_noise_of_a_few_counts(built_fmus, tmp_path, scenario):
    counts = 2.0 ** 16
    m = _run(built_fmus, tmp_path, scenario,
             mm=mismatch(**{**NO_MISMATCH, "encoder_counts": counts})).metrics
    q = 2 * math.pi / counts
    # quantisation alone: errors appear (> 0.01 count RMS) but stay of the order of a count
    assert 0.01 * q < m.rms_err1 < 3 * q and 0.01 * q < m.rms_err2 < 3 * q
    assert abs(m.vx_error) < 2e-3  # and the swing is the plan's within the 0.2 % band


def test_lag_puts_the_impact_later(built_fmus, tmp_path, scenario):
    ff_only = dict(Kp1=0.0, Kd1=0.0, Kp2=0.0, Kd2=0.0)  # the lag alone, no PD correcting it
    m = _run(built_fmus, tmp_path, scenario, gains=ff_only, compensate=False, learn=0,
             mm=mismatch(**{**NO_MISMATCH, "motor_lag": 2e-3})).metrics
    # every torque arrives ~T late: the swing runs behind the plan (here > 1 ms)
    assert m.t_impact > m.t_impact_plan + 1e-3


def test_experiment_on_a_vendor_plant(built_fmus, vendor, tmp_path, scenario):
    from rigs.plants.mapping import load_mapping

    ssd = ROOT / "tests" / "fixtures" / "vendor_plant" / "acme_arm.ssd"
    rep = _run(built_fmus, tmp_path, scenario, plant=vendor[2], mapping=load_mapping(ssd))
    m = rep.metrics
    # the vendor's arm is golfrig's model integrated at 0.25 ms: the tracking FMU through the
    # mapping reproduces the plan within the no-mismatch acceptance
    assert abs(m.vx_error) <= 2e-3 and m.rms_err1 <= 0.01 and m.rms_err2 <= 0.01
    assert rep.robot == {}  # no golfrig mismatch is applied to a vendor plant


def test_cli_plan_experiment_and_tracking_stability(built_fmus, tmp_path, capsys):
    import subprocess
    import sys

    from rigs.plan.plan_file import read_plan

    def golfrig(*args):
        return subprocess.run([sys.executable, "-m", "rigs.cli.main", *args], capture_output=True,
                              text=True, timeout=300)

    # the first experiment runs the console script in its own interpreter; the other
    # commands run main() in this process (the same parser and commands, without an
    # interpreter start-up each)
    rc, _, err = run_main(capsys, "plan", "--t-end", "1.5", "--out", tmp_path / "p.csv")
    assert rc == 0, err
    assert len(read_plan(tmp_path / "p.csv").t) == 1501  # 1.5 s at 1 ms, both ends
    fmu_dir = str(built_fmus["plant"].parent)
    r = golfrig("experiment", "--t-end", "2", "--out", str(tmp_path / "e"), "--fmu-dir",
                fmu_dir)
    assert r.returncode == 0, r.stderr
    assert "downswing angle error RMS" in r.stdout and "settled" in r.stdout
    for name in ("plan.csv", "plan_sent.csv", "experiment.csv", "experiment.json",
                 "fig12_block_diagram.png", "fig12_block_diagram.mmd",
                 "fig13_input_torques.png", "fig14_joint_angles.png", "fig15_joint_speeds.png"):
        assert (tmp_path / "e" / name).is_file(), name
    # Fig. 12 is the run's wiring: the joint state into the tracking FMU, the torques back
    mmd = (tmp_path / "e" / "fig12_block_diagram.mmd").read_text()
    assert "theta1, theta2, dtheta1, dtheta2" in mmd and '"tau1, tau2" --> plant' in mmd
    rec = json.loads((tmp_path / "e" / "experiment.json").read_text())
    assert rec["learn"] == 3 and rec["trials"][0]["index"] == 1
    assert "downswing with the PD saturated" in r.stdout
    # the robot's sensing and drives, as options and in experiment.json (issue 23)
    rc, _, err = run_main(capsys, "experiment", "--t-end", "2", "--out", tmp_path / "e2",
                          "--fmu-dir", fmu_dir, "--no-plots", "--delay", "0.002",
                          "--velocity-estimate", "observer", "--motor-constant-error", "0.05",
                          "-0.05", "--torque-reserve", "0.1", "0.3", "--learn", "0")
    assert rc == 0, err  # (no learning trials: only the options' record is asserted here)
    rec = json.loads((tmp_path / "e2" / "experiment.json").read_text())
    assert rec["mismatch"]["delay"] == 0.002
    assert rec["mismatch"]["velocity_estimate"] == "observer"
    assert rec["mismatch"]["motor_constant_error"] == [0.05, -0.05]
    assert "pd_sat_down2" in rec["metrics"]
    # usage errors: exit 2, the option, the value and the range named, no traceback
    # (in this process: the same argument checks as the console script's, without one
    # interpreter start-up per case; an exception here fails the test as a traceback would)
    (tmp_path / "bad.csv").write_text("time,tau1\n")
    for args, words in ((("--mass-error", "20"), ("--mass-error", "20", "[-0.9, 10.0]")),
                        (("--static-friction", "-1", "0"),
                         ("--static-friction", "tau_s1", "-1")),
                        (("--plan", str(tmp_path / "bad.csv")), ("--plan", "line 1")),
                        (("--gain", "Kp1=-3"), ("Kp1", "-3")),
                        (("--delay", "0.0015"), ("--delay", "0.0015", "whole number")),
                        (("--motor-constant-error", "0.9", "0"),
                         ("--motor-constant-error", "0.9")),
                        (("--plant", "hil", "--mapping", "x.ssd"), ("--mapping",)),
                        (("--learn", "-1"), ("--learn", "-1", "[0, 50]"))):
        rc, _, err = run_main(capsys, "experiment", "--out", tmp_path / "bad", "--fmu-dir",
                              fmu_dir, *args)
        assert rc == 2 and "Traceback" not in err, err
        assert all(w in err for w in words), (args, err)
    rc, out, err = run_main(capsys, "stability", "--controller", "tracking", "--no-check")
    assert rc == 0, err
    assert "largest stable macro step" in out and "spectral radius" in out
    rc, _, err = run_main(capsys, "stability", "--controller", "tracking", "--gains", "K_ef=1")
    assert rc == 2 and "K_ef" in err  # not a tracking gain
