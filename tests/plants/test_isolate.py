"""The plant FMU in a child process (rigs.plants.isolate, ``golfrig swing --isolate``): the
same table bit for bit as in process, and a vendor FMU that segfaults or aborts in
``fmi2DoStep`` fails the run with its signal and time while the rig goes on.

The crashing FMU is the AcmeArm C plant of tests/fixtures linked with a ``doStep`` that
crashes at t = 0.31 s (tests/fixtures/build_crashing.py): until then it is AcmeArm, step
for step. Short runs (0.5 s), no planner (E_margin given).
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest
from conftest import fixture_module, run_main

from rigs.cosim.master import cosimulate
from rigs.plan.scenarios import fmu_parameters, paper_scenario
from rigs.plants.isolate import IsolatedSlave, PlantCrashed, call_isolated
from rigs.plants.mapping import load_mapping

FIX = Path(__file__).resolve().parents[1] / "fixtures"
ACME = FIX / "vendor_plant" / "acme_arm.ssd"
CRASH_AT, T_END = fixture_module("build_crashing").CRASH_AT, 0.5
GAINS = ("--gain", "E_margin=1.011", "--gain", "omega=7", "--gain", "dE_finish=10")


@pytest.fixture(scope="module")
def run(built_fmus):
    sc = paper_scenario("planned", v_x=22.0, t_end=T_END)
    sc.pc = sc.pc._replace(E_margin=1.011)
    cp = fmu_parameters(sc)[1]
    mapping = load_mapping(ACME)

    def go(plant, **kw):
        return cosimulate(plant, built_fmus["controller"], t_end=T_END, controller_params=cp,
                          mapping=mapping, **kw)
    return go


def test_isolated_plant_gives_the_in_process_table_bit_for_bit(vendor, run):
    here, there = run(vendor[2]), run(vendor[2], plant_slave=IsolatedSlave)
    assert here.error is None and there.error is None, (here.error, there.error)
    # the same FMI calls with the same arguments in the same order, only in another process
    assert len(here.data) == round(T_END / 1e-3) + 1
    assert here.data.tobytes() == there.data.tobytes()
    assert there.log == here.log  # the FMU's log lines travel back


@pytest.mark.parametrize("kind,sig", [("segv", "signal 11 (SIGSEGV)"),
                                      ("abort", "signal 6 (SIGABRT)")])
def test_a_crash_in_dostep_fails_the_run_with_its_signal_and_time(vendor, crashing, run,
                                                                  kind, sig):
    res = run(crashing[kind], plant_slave=IsolatedSlave)
    assert res.failed == "plant", res.error
    assert f"plant FMU crashed: {sig} in fmi2DoStep at t = {CRASH_AT:g} s" in res.error
    # the rows before the crash are kept (t = 0 .. 0.31 s): AcmeArm's own, bit for bit
    ref = run(vendor[2])  # the rig went on: this process runs the next swing
    n = round(CRASH_AT / 1e-3) + 1
    assert len(res.data) == n, len(res.data)
    assert res.data.tobytes() == ref.data[:n].tobytes()
    assert np.all(np.isfinite(res.data["theta1"]))


def test_golfrig_swing_isolate_reports_the_crash_in_one_line(crashing, built_fmus, capsys,
                                                             tmp_path):
    rc, out, err = run_main(capsys, "swing", "--plant", crashing["segv"], "--mapping", ACME,
                            "--v-x", "22", "--t-end", T_END, *GAINS, "--isolate", "--out",
                            tmp_path / "sw", "--fmu-dir", built_fmus["plant"].parent,
                            "--quiet", "--no-plots")
    assert rc == 1, err  # the run failed; golfrig did not die with the FMU
    assert "Traceback" not in err, err
    line = next(ln for ln in err.splitlines() if "crashed" in ln)
    assert "the plant FMU failed: [plant] plant FMU crashed: signal 11 (SIGSEGV) in " \
           f"fmi2DoStep at t = {CRASH_AT:g} s" in line, err
    rows = (tmp_path / "sw" / "swing.csv").read_text().splitlines()
    assert sum(not r.startswith("#") for r in rows) == round(CRASH_AT / 1e-3) + 2  # + header


def test_golfrig_swing_isolate_kills_a_plant_that_hangs(crashing, built_fmus, capsys,
                                                        tmp_path):
    """A doStep that never returns (a deadlock in the vendor's code) must not hang the rig:
    after --isolate-timeout the child is killed, the run fails in one line naming the call
    and the time, and the rows before it are written."""
    import time

    t0 = time.perf_counter()
    rc, _, err = run_main(capsys, "swing", "--plant", crashing["hang"], "--mapping", ACME,
                          "--v-x", "22", "--t-end", T_END, *GAINS, "--isolate",
                          "--isolate-timeout", "1", "--out", tmp_path / "sw", "--fmu-dir",
                          built_fmus["plant"].parent, "--quiet", "--no-plots")
    assert rc == 1 and "Traceback" not in err, err
    assert "plant FMU hung: no answer from fmi2DoStep at t = " f"{CRASH_AT:g} s within 1 s" \
        in err, err
    assert time.perf_counter() - t0 < 60.0  # the 1 s limit, not the default 30 s, nor ever
    rows = (tmp_path / "sw" / "swing.csv").read_text().splitlines()
    assert sum(not r.startswith("#") for r in rows) == round(CRASH_AT / 1e-3) + 2  # + header


def test_a_crash_in_the_pre_checks_probe_is_one_line_too(built_fmus, capsys, tmp_path):
    # crashes at 0.05 s: inside the pre-check's 0.1 s open-loop probe, run in a child too
    early = fixture_module("build_crashing").build_crashing(tmp_path / "early", 0.05, "segv")
    rc, _, err = run_main(capsys, "swing", "--plant", early, "--mapping", ACME, "--v-x", "22",
                          "--t-end", T_END, *GAINS, "--isolate", "--out", tmp_path / "sw",
                          "--fmu-dir", built_fmus["plant"].parent, "--quiet", "--no-plots")
    assert rc == 1 and "Traceback" not in err, err
    assert "golfrig swing: the plant FMU crashed in swing_precheck: signal 11 (SIGSEGV)" in err
    assert "nothing was co-simulated" in err, err


def test_isolate_refuses_the_hil_stub(capsys, tmp_path):
    rc, _, err = run_main(capsys, "swing", "--plant", "hil", "--isolate", "--out", tmp_path)
    assert rc == 2 and "--isolate" in err and len(err.strip().splitlines()) == 1, err


def test_call_isolated_reports_a_crash_and_relays_an_exception():
    with pytest.raises(PlantCrashed, match=r"crashed in kill: signal 9 \(SIGKILL\)"):
        call_isolated(kill)  # a module-level function: the child imports it
    with pytest.raises(ValueError, match="invalid literal"):
        call_isolated(int, "x")  # the child's own exception, raised again here
    assert call_isolated(divmod, 7, 2) == (3, 1)


def kill(sig=signal.SIGKILL):
    os.kill(os.getpid(), sig)
