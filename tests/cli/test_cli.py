"""The ``golfrig`` command line as a user meets it (issue 9 items 3, 4, 5, 8; issue 10 item 4).

Usage errors go through ``rigs.cli.main.main([...])`` in-process (capsys); the interrupt and
concurrency tests need a real child process (signals, a second process holding a lock).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import zipfile
from pathlib import Path

import pytest
from conftest import run_main

import build_fmus
from fmu_src.model.params import BY_NAME
from rigs.cli.main import build_parser
from rigs.cli.swing import scenario_from_args
from rigs.cosim.results import read_csv
from rigs.outputs.atomic import OutputBusy, atomic_path, atomic_write_text, folder_lock
from rigs.plan.scenarios import fmu_parameters, paper_scenario

ROOT = Path(__file__).resolve().parents[2]




# ------------------------------------------------------------------ item 8: messages

@pytest.fixture
def dirs(tmp_path):
    """Swing options that keep every output inside tmp_path."""
    return ["--out", tmp_path / "out", "--fmu-dir", tmp_path / "fmus", "--quiet", "--no-plots"]


def _vendor_file(tmp_path):
    p = tmp_path / "vendor.fmu"
    p.write_bytes(b"not looked at: the mapping is checked first")
    return p


@pytest.mark.parametrize("argv, names", [
    # a run shorter than one macro step used to say "the None FMU failed: None"
    (["--h", "4e-3", "--t-end", "1e-3"], ["t_end = 0.001 s", "h = 0.004 s", "[h, 600.0]"]),
    (["--plant", "hil", "--hil-endpoint", "foo"], ["--hil-endpoint", "'foo'", "IPV4:PORT"]),
    (["--plant", "hil", "--hil-watchdog", "0"], ["--hil-watchdog", "0.0 s", "[0.0001, 60.0]"]),
    (["--plant", "hil", "--hil-watchdog", "nan"], ["--hil-watchdog", "nan", "[0.0001, 60.0]"]),
    (["--plant", "hil", "--hil-max-rtt", "0"],
     ["--hil-max-rtt", "max_rtt = 0.0 s", "[0.0001, 60.0]"]),
    (["--plant", "hil", "--hil-max-late-steps", "-1"],
     ["--hil-max-late-steps", "max_late_steps = -1", "[0, 1000000]"]),
    (["--plant", "hil", "--coupling", "jacobi"], ["--coupling jacobi", "gauss-seidel"]),
    (["--plant", "hil", "--param", "motor_lag=0.002"], ["--param motor_lag", "emulator"]),
    (["--param", "l1=9"], ["--param", "l1 = '9' m", "[0.05, 5.0]"]),
    (["--param", "arm=1"], ["--param", "'arm' is not a plant parameter", "l1"]),
    (["--model-param", "d1=nan"], ["--model-param", "d1 = 'nan'", "[0.0, 100.0]"]),
    (["--plant", "hil", "--hil-endpoint", "127.0.0.1:47000", "--param", "l1=0.6"],
     ["--param cannot change a real robot", "--model-param"]),
])
def test_swing_usage_errors_name_the_option_and_value(capsys, dirs, tmp_path, argv, names):
    rc, out, err = run_main(capsys, "swing", *dirs, *argv)
    # a usage error: exit 2, one message naming option/value/range, no traceback, no work
    assert rc == 2, err
    for n in names:
        assert n in err, (n, err)
    assert "Traceback" not in err and "planner" not in out + err
    assert not (tmp_path / "fmus").exists() or not any((tmp_path / "fmus").iterdir())


@pytest.mark.parametrize("content, names", [
    (None, ["--mapping", "missing.ssd", "No such file"]),
    ("this is not XML <", ["--mapping", "bad.ssd", "not well-formed XML"]),
])
def test_swing_bad_mapping_is_a_usage_error(capsys, dirs, tmp_path, content, names):
    ssd = tmp_path / ("missing.ssd" if content is None else "bad.ssd")
    if content is not None:
        ssd.write_text(content)
    rc, _, err = run_main(capsys, "swing", *dirs, "--plant", _vendor_file(tmp_path),
                           "--mapping", ssd)
    # exit 2 naming the option and the file, instead of a MappingError traceback (rc 1)
    assert rc == 2 and all(n in err for n in names) and "Traceback" not in err, err


@pytest.mark.parametrize("argv, names", [
    (["--grid-x", "K_ef", "nan", "2", "5"], ["--grid-x", "K_ef", "LO = nan"]),
    (["--grid-y", "q", "5", "1", "5"], ["--grid-y", "LO = 5.0", "HI = 1.0"]),
    (["--h", "1e9"], ["--h", "1000000000.0 s", "[1e-05, 0.5]"]),
    # omega = 0.01 is inside the table, but its finish does not oscillate: the
    # cross-check (a damped-oscillation fit) cannot run and says so
    (["--gains", "omega=0.01"], ["omega=0.01", "real poles", "--no-check"]),
])
def test_stability_usage_errors_name_the_value(capsys, tmp_path, argv, names):
    rc, _, err = run_main(capsys, "stability", "--out", tmp_path, *argv)
    assert rc == 2, err
    assert all(n in err for n in names) and "Traceback" not in err, err


@pytest.mark.parametrize("argv, names", [
    (["--spin", "nan"], ["spin = nan s", "[0, period = 0.001] s"]),  # was a Pacer traceback
    (["--bind", "foo"], ["bind = 'foo'", "IPv4"]),  # was "Expected 4 octets in 'foo'"
])
def test_emulator_usage_errors_name_the_option(capsys, argv, names):
    # checked before the socket is bound (a short --duration in case it were not)
    rc, _, err = run_main(capsys, "hw-emulator", "--duration", "0.1", "--port", "47391",
                           *argv)
    assert rc == 2 and all(n in err for n in names) and "Traceback" not in err, err


# ------------------------------------------------------------------ item 4: bad outputs

def _a_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    return f


@pytest.mark.parametrize("case", ["proc", "out_is_file", "fmu_dir_is_file", "below_a_file"])
def test_swing_unwritable_output_is_refused_before_any_work(capsys, tmp_path, case):
    f = _a_file(tmp_path)
    out, fmus = tmp_path / "out", tmp_path / "fmus"
    option, bad = {"proc": ("--out", "/proc/golfrig_x"), "out_is_file": ("--out", f),
                   "fmu_dir_is_file": ("--fmu-dir", f),
                   "below_a_file": ("--out", f / "sub")}[case]
    argv = {"--out": out, "--fmu-dir": fmus}
    argv[option] = bad
    rc, stdout, err = run_main(capsys, "swing", "--out", argv["--out"], "--fmu-dir",
                                argv["--fmu-dir"], "--quiet", "--no-plots")
    # exit 2 with the option and the path, before building, planning or co-simulating
    assert rc == 2 and option in err and str(bad) in err and "Traceback" not in err, err
    assert "planner" not in stdout + err and not list(tmp_path.rglob("*.fmu"))


def test_build_stability_and_emulator_check_their_outputs_first(capsys, tmp_path):
    f = _a_file(tmp_path)
    for argv, option in ((["build", "--out", f], "--out"),
                         (["stability", "--out", f, "--no-check"], "--out"),
                         (["hw-emulator", "--log", f / "log.csv", "--port", "0"], "--log"),
                         (["hw-emulator", "--log", tmp_path, "--port", "0"], "--log")):
        rc, out, err = run_main(capsys, *argv)
        # refused with the option named, not a traceback when the work is done
        assert rc == 2 and option in err and "Traceback" not in err, (argv, err)
        assert "Target dynamics" not in out  # stability did no analysis first


# ------------------------------------------------------------------ item 3: atomic, locks

def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    p = atomic_write_text(tmp_path / "m.json", "old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(p) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt  # an interrupt mid-write
    # the old content survives and no temporary is left next to it
    assert p.read_text() == "old" and sorted(x.name for x in tmp_path.iterdir()) == ["m.json"]


def test_a_second_lock_on_one_folder_is_refused_with_the_holder(tmp_path):
    with folder_lock(tmp_path, "--out"):
        with pytest.raises(OutputBusy, match=rf"--out {re.escape(str(tmp_path))}.*pid "
                                             rf"{os.getpid()}"):
            with folder_lock(tmp_path, "--out"):
                pass
        with folder_lock(tmp_path, "--fmu-dir", name=".build.lock"):
            pass  # the build lock is another lock: a folder may be --out and --fmu-dir
    with folder_lock(tmp_path, "--out"):
        pass  # released when the holder left


def test_concurrent_builds_into_one_folder_both_succeed(tmp_path):
    out = tmp_path / "fmus"
    # --force: both really build, so without the lock they overlap on every FMU
    cmd = [sys.executable, "-m", "rigs.cli.main", "build", "--out", str(out), "--force"]
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    results = [p.communicate(timeout=600) for p in procs]
    # both exit 0 (before the lock one crashed with zlib.error in install_shim)
    assert [p.returncode for p in procs] == [0, 0], results
    fmus = sorted(out.glob("*.fmu"))
    assert [f.name for f in fmus] == sorted(f"{c}.fmu" for _, c in build_fmus.FMUS.values())
    for f in fmus:  # every FMU is a complete zip with the current fmu_src
        with zipfile.ZipFile(f) as z:
            assert z.testzip() is None
        assert build_fmus.recorded_hash(f) == build_fmus.bundled_hash(f)
    # no temporary left behind: only the FMUs and the lock file
    assert sorted(p.name for p in out.iterdir()) == [".build.lock", *[f.name for f in fmus]]


# ------------------------------------------------------------------ item 5: interrupts

def _alive(pid: int) -> bool:
    """Running (a zombie awaiting its reaper counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


def _start_swing(built_fmus, tmp_path, *extra, t_end="30"):
    """A long literal swing in a child with its own TMPDIR; returns (proc, out, tmpdir).
    ``--verbose``: piped, the co-simulation's progress is logged (every 10 %) only then."""
    tmpdir, out = tmp_path / "tmp", tmp_path / "out"
    tmpdir.mkdir()
    env = dict(os.environ, TMPDIR=str(tmpdir))
    cmd = [sys.executable, "-m", "rigs.cli.main", "swing", "--mode", "literal", "--t-end", t_end,
           "--fmu-dir", str(built_fmus["plant"].parent), "--out", str(out), "--no-plots",
           "--verbose", *extra]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc, out, tmpdir


def _wait_for(stream, pattern: str, proc, seen: list) -> re.Match:
    """Read ``stream`` until a line matches ``pattern`` (the child is killed after 300 s so
    a broken run fails instead of hanging the suite)."""
    guard = threading.Timer(300, proc.kill)
    guard.start()
    try:
        for line in stream:
            seen.append(line)
            m = re.search(pattern, line)
            if m:
                return m
    finally:
        guard.cancel()
    raise AssertionError(f"no line matching {pattern!r}: {''.join(seen)[-2000:]}")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_mid_cosimulation_stops_cleanly(built_fmus, tmp_path, capsys, sig, code):
    proc, out, tmpdir = _start_swing(built_fmus, tmp_path)
    err: list = []
    try:
        _wait_for(proc.stderr, r"co-simulation\s+10\.0 %", proc, err)
        if sig == signal.SIGINT:
            # item 3: a second run into the busy folder is refused at once, naming the holder
            rc, _, msg = run_main(capsys, "swing", "--out", out, "--fmu-dir",
                                   built_fmus["plant"].parent, "--quiet", "--no-plots")
            assert rc == 2 and f"pid {proc.pid}" in msg and str(out) in msg, msg
        proc.send_signal(sig)
        rest, tail = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    err.append(tail)
    text = "".join(err)
    # the documented exit code, no "Fatal py exception" from inside an FMU
    assert proc.returncode == code, text[-3000:]
    assert "Fatal" not in text and "Traceback" not in text, text[-3000:]
    assert signal.Signals(sig).name in text and "rows computed so far" in text
    d = read_csv(out / "swing.csv")
    # the rows so far are kept: at least the 10 % the progress line reported (3000 of the
    # 30000 steps), fewer than a full run, time strictly increasing from 0
    assert 3000 <= len(d) < 30001 and d["time"][0] == 0.0
    assert (d["time"][1:] > d["time"][:-1]).all()
    # both FMUs' unzipped folders are removed
    assert not [p.name for p in tmpdir.iterdir() if p.name.startswith("golfrig_")]


def test_sigterm_while_planning_exits_143(built_fmus, tmp_path):
    # outside the co-simulation the signal stops the run at once (no FMU is running)
    tmpdir, out = tmp_path / "tmp", tmp_path / "out"
    tmpdir.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "rigs.cli.main", "swing", "--t-end", "3", "--fmu-dir",
         str(built_fmus["plant"].parent), "--out", str(out), "--no-plots"], cwd=ROOT,
        env=dict(os.environ, TMPDIR=str(tmpdir)), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    seen: list = []
    try:
        _wait_for(proc.stdout, r"planned mode", proc, seen)  # printed just before planning
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143 and "terminated (SIGTERM)" in stderr, stderr[-3000:]
    # stopped while planning: no plan logged (stderr, as progress and chatter are)
    assert "planner:" not in stdout + stderr and "Traceback" not in stderr
    assert not (out / "swing.csv").exists()
    assert not [p.name for p in tmpdir.iterdir() if p.name.startswith("golfrig_")]


def test_sigterm_with_the_robot_emulator_stops_it(built_fmus, tmp_path):
    proc, out, tmpdir = _start_swing(built_fmus, tmp_path, "--plant", "hil",
                                     "--hil-watchdog", "0.5", "--hil-max-rtt", "0.05")
    seen: list = []
    try:
        pid = int(_wait_for(proc.stdout, r"robot emulator \(pid (\d+)\)", proc, seen).group(1))
        # signalled as soon as the real-time loop runs: a loaded machine can stall a long
        # hardware run past the link's 0.1 s sample-age limit, a short one rarely
        _wait_for(proc.stderr, r"co-simulation\s+0\.0 %", proc, seen)
        assert _alive(pid)  # the emulator runs during the swing
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, stderr[-3000:]
    assert "SIGTERM: interrupted at t = " in stderr  # stopped inside the co-simulation
    # the emulator was stopped by the CLI (its summary printed) and is gone
    assert "robot emulator: {" in stdout and not _alive(pid)
    assert len(read_csv(out / "swing.csv")) >= 1  # the rows so far (from t = 0) kept
    assert not [p.name for p in tmpdir.iterdir() if p.name.startswith("golfrig_")]


def test_the_emulator_does_not_outlive_a_killed_parent(built_fmus, tmp_path):
    proc, _, _ = _start_swing(built_fmus, tmp_path, "--plant", "hil", "--hil-watchdog", "0.5",
                              "--hil-max-rtt", "0.05")
    seen: list = []
    try:
        pid = int(_wait_for(proc.stdout, r"robot emulator \(pid (\d+)\)", proc, seen).group(1))
        _wait_for(proc.stderr, r"co-simulation", proc, seen)
        proc.kill()  # SIGKILL: no handler, no finally in the parent
        # killed while running (not ended by itself, which would stop the emulator too)
        assert proc.wait(timeout=60) == -signal.SIGKILL
        # the orphan notices its parent is gone at its next tick; it would otherwise run
        # t_end + 60 = 90 s. Polled (no speed claim): gone well before that.
        for _ in range(600):
            if not _alive(pid):
                break
            threading.Event().wait(0.05)
        assert not _alive(pid)
    finally:
        if proc.poll() is None:
            proc.kill()
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


# ------------------------------------------------------------------ issue 10 item 4

def test_param_sets_plant_and_model_model_param_only_the_model():
    args = build_parser().parse_args(["swing", "--param", "l2=0.52", "--param", "m2=0.4",
                                      "--model-param", "d1=0.1", "--variant", "heavy"])
    sc = scenario_from_args(args)
    pp, cp = fmu_parameters(sc)
    # --param reaches both FMUs, on top of the variant (heavy m1 = 6.98 kg kept)
    assert pp["l2"] == cp["model.l2"] == 0.52 and pp["m2"] == cp["model.m2"] == 0.4
    assert pp["m1"] == cp["model.m1"] == 6.98
    # --model-param only the controller's model: a deliberate mismatch
    assert cp["model.d1"] == 0.1 and pp["d1"] == sc.pm.d1 != 0.1
    # the planner's view is the model
    assert sc.model.d1 == 0.1 and sc.pm.d1 != sc.model.d1


def test_scenario_api_plant_and_model():
    sc = paper_scenario("literal", plant={"l1": 0.5}, model={"g": 9.0})
    assert sc.pm.l1 == sc.model.l1 == 0.5 and sc.pm.g == BY_NAME["g"].default
    assert sc.model.g == 9.0
    assert paper_scenario("literal").model == paper_scenario("literal").pm  # default equal
    with pytest.raises(TypeError, match="arm"):
        paper_scenario("literal", model={"arm": 1.0})
    with pytest.raises(ValueError, match=r"l2 = 9\.0 m is outside the allowed range"):
        paper_scenario("literal", plant={"l2": 9.0})


def test_a_robot_the_law_cannot_run_is_a_named_failure(built_fmus, capsys, tmp_path):
    # m2 = 0.4 kg (light club 0.329) makes a1 of (22) negative near theta2 = 0 (measured
    # -0.087 1/(kg.m2)): the paper's compensation (22) divides by a1, so literal mode stops
    # with a named error (exit 1) and keeps the rows; planned mode's allocation (fix 5) has
    # no division by a1 and runs the same robot to a verdict (l2 = 0.5 m is the default,
    # given to show the options reach the run)
    common = ["--param", "m2=0.4", "--param", "l2=0.5", "--fmu-dir",
              built_fmus["plant"].parent, "--quiet", "--no-plots"]
    rc, _, err = run_main(capsys, "swing", "--mode", "literal", *common,
                           "--out", tmp_path / "literal")
    assert rc == 1 and "ModelError: a1 = " in err and "rows computed so far" in err, err
    assert "Traceback" not in err
    rc, out, err = run_main(capsys, "swing", *common, "--out", tmp_path / "planned")
    assert rc in (0, 3) and "Traceback" not in err, err  # a verdict, not a failure
    assert "speed" in out and ("PASS" in out or "FAIL" in out)


def test_param_values_reach_the_fmu_variables(built_fmus, fmu_slave):
    args = build_parser().parse_args(["swing", "--param", "l2=0.52", "--param", "tau1_max=90",
                                      "--model-param", "d2=0.09"])
    pp, cp = fmu_parameters(scenario_from_args(args))
    values = {}
    for role, params in (("plant", pp), ("controller", cp)):
        slave, vrs = fmu_slave(built_fmus[role])
        for name, v in params.items():  # every name is one of the FMU's Real parameters
            slave.setReal([vrs[name]], [v])
        slave.setupExperiment(startTime=0.0, stopTime=1.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        names = [n for n in ("l2", "tau1_max", "d2", "model.l2", "model.tau1_max",
                             "model.d2") if n in vrs]
        values[role] = dict(zip(names, slave.getReal([vrs[n] for n in names])))
    # read back from the initialised FMUs: the plant got the plant set, the controller's
    # model the model set (exact: the values are stored, not computed)
    assert values["plant"] == {"l2": 0.52, "tau1_max": 90.0, "d2": BY_NAME["d2"].default}
    assert values["controller"] == {"model.l2": 0.52, "model.tau1_max": 90.0,
                                    "model.d2": 0.09}
