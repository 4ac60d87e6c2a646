"""The native source-code FMUs (``build_fmus.py --native``, ``native/native_fmu.py``): the
plant and the controller with C generated from ``fmu_src``, no Python at run time.

Tier: built FMUs through real importers: the project's master (``rigs.cosim.master.cosimulate``),
fmpy's ``FMU2Slave``, ``fmpy validate``, fmpy's CMake build of ``sources/`` and the plain C
host ``native/c_host.c``. The bad-input tables are the pythonfmu FMUs' own
(``tests/native/test_native.py``, ``tests/packaging/test_build.py``), run against the native
FMUs. The native FMUs are built once per session (Linux binary only; the win64 cross build is
``build_fmus.py --native``'s).
"""

from __future__ import annotations

import math
import random
import resource
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import test_build  # noqa: E402 - the pythonfmu FMUs' tables and helpers, reused as they are
import test_fmu_faults  # noqa: E402
import test_native  # noqa: E402

import build_fmus  # noqa: E402
from native.build_native import compile_c_host  # noqa: E402
from native.native_fmu import NATIVE, build_native  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402

Probe, Unzipped = test_native.Probe, test_native.Unzipped
H, OK, ERROR = test_native.H, test_native.OK, test_native.ERROR
DISCARD = 2
STATE = ("theta1", "theta2", "dtheta1", "dtheta2")
TOL = 1e-12  # issue 15: native and pythonfmu agree to 1e-12 in every output column


@pytest.fixture(scope="session")
def native_fmus(built_fmus, tmp_path_factory) -> dict[str, Path]:
    return build_native(tmp_path_factory.mktemp("native_fmus"), built_fmus, win64=False)


@pytest.fixture(scope="module")
def native_unzipped(native_fmus, tmp_path_factory) -> dict[str, Unzipped]:
    return {k: Unzipped(p, tmp_path_factory.mktemp(f"native_{k}")) for k, p in
            native_fmus.items()}


@pytest.fixture(scope="module")
def swings(built_fmus, native_fmus):
    """The 6 s swing in both modes through the master: {mode: (pythonfmu, native)}."""
    out = {}
    for mode in (1.0, 0.0):
        runs = [cosimulate(f["plant"], f["controller"], controller_params={"mode": mode})
                for f in (built_fmus, native_fmus)]
        out[mode] = runs
    return out


def _max_diff(a, b) -> dict[str, float]:
    assert a.dtype.names == b.dtype.names and len(a) == len(b)
    return {n: float(np.max(np.abs(a[n].astype(float) - b[n].astype(float))))
            for n in a.dtype.names}


# ----------------------------------------------------------------------------- agreement
@pytest.mark.parametrize("mode", [1.0, 0.0], ids=["planned", "literal"])
def test_swing_agrees_with_pythonfmu_in_every_column(swings, mode):
    py, nat = swings[mode]
    assert py.error is None and nat.error is None, (py.error, nat.error)
    assert len(nat.data) == 6001  # the whole 6 s at 1 ms
    diff = _max_diff(py.data, nat.data)
    worst = max(diff, key=diff.get)
    assert diff[worst] <= TOL, (worst, diff[worst])  # one copy of the maths, same numbers
    assert float(np.max(nat.data["v_head"])) > 20.0  # a real swing, not two empty runs


@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_fmpy_validate_is_clean_and_the_interface_is_the_pythonfmus(built_fmus, native_fmus,
                                                                    kind):
    assert build_fmus.validate(native_fmus[kind]) == []
    py, nat = (read_model_description(str(f[kind])) for f in (built_fmus, native_fmus))
    key = [(v.name, v.valueReference, v.type, v.causality, v.variability, v.unit, v.min,
            v.max, v.start) for v in py.modelVariables]
    assert key == [(v.name, v.valueReference, v.type, v.causality, v.variability, v.unit,
                    v.min, v.max, v.start) for v in nat.modelVariables]
    assert nat.coSimulation.modelIdentifier == NATIVE[kind][0]
    assert not nat.coSimulation.needsExecutionTool
    assert nat.guid != py.guid


@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_no_python_on_the_target(native_fmus, kind):
    with zipfile.ZipFile(native_fmus[kind]) as z:
        names = z.namelist()
        md = z.read("modelDescription.xml").decode()
    assert not [n for n in names if n.endswith(".py") or "pythonfmu" in n], names
    assert all(n.startswith(("sources/", "binaries/", "modelDescription")) for n in names)
    assert "<SourceFiles>" in md and 'File name="golfrig_gen.c"' in md
    lib = next(n for n in names if n.startswith("binaries/linux64/"))
    with zipfile.ZipFile(native_fmus[kind]) as z:
        blob = z.read(lib)
    assert b"libpython" not in blob and b"Py_Initialize" not in blob  # no Python linked


def test_c_host_runs_the_native_plant_as_fmpy_does(native_unzipped):
    host = compile_c_host(native_unzipped["plant"].dir.parent / "c_host")
    fmu = native_unzipped["plant"]
    rows = test_native.torque_sequence(300)
    outs = test_native.PLANT_REAL_OUTPUTS
    proc, got = test_native.run_host(host, fmu, ["tau1", "tau2"], rows, outs)
    assert proc.returncode == 0, proc.stderr
    ref = test_native.fmpy_run(fmu, ["tau1", "tau2"], rows, outs)
    assert test_native.max_abs_diff(got, ref) == 0.0  # the same binary, the same arithmetic


def test_c_host_runs_the_native_controller(native_unzipped):
    host = compile_c_host(native_unzipped["controller"].dir.parent / "c_host_c")
    fmu = native_unzipped["controller"]
    rows = [(-0.01 * k, 0.02 * k, -0.5, 1.0) for k in range(50)]
    inputs, outs = list(STATE), test_native.CTRL_REAL_OUTPUTS
    proc, got = test_native.run_host(host, fmu, inputs, rows, outs)
    assert proc.returncode == 0, proc.stderr
    ref = test_native.fmpy_run(fmu, inputs, rows, outs)
    assert test_native.max_abs_diff(got, ref) == 0.0


def test_recompiled_from_sources_gives_the_same_swing(native_fmus, swings, tmp_path):
    """Delete binaries/, rebuild from sources/ with fmpy's CMake build, run the swing."""
    from fmpy.build import build_platform_binary

    rebuilt = {}
    for kind, fmu in native_fmus.items():
        d = tmp_path / kind
        with zipfile.ZipFile(fmu) as z:
            z.extractall(d)
        shutil.rmtree(d / "binaries")
        (tmp_path / f"build_{kind}").mkdir()
        build_platform_binary(d, build_dir=tmp_path / f"build_{kind}")
        out = tmp_path / fmu.name
        with zipfile.ZipFile(out, "w") as z:
            for f in sorted(d.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(d).as_posix())
        rebuilt[kind] = out
    r = cosimulate(rebuilt["plant"], rebuilt["controller"], controller_params={"mode": 1.0})
    assert r.error is None, r.error
    diff = _max_diff(swings[1.0][1].data, r.data)
    assert max(diff.values()) <= TOL, diff  # any conforming compile of the sources


# ----------------------------------------------------------------------------- bad input
def _native_parts(parts):
    return [p.replace("GolfrigPlant ", "GolfrigPlantNative ") for p in parts]


@pytest.fixture
def plant_probe(native_unzipped):
    p = Probe(native_unzipped["plant"]).init()
    yield p
    p.close()


@pytest.mark.parametrize("name,value,parts", test_native.BAD_SET_REAL,
                         ids=[c[0] for c in test_native.BAD_SET_REAL])
def test_bad_set_real_is_refused_with_the_shims_message(plant_probe, name, value, parts):
    test_native._one_error(*plant_probe.set_real(name, value), parts)


@pytest.mark.parametrize("method,args,parts", test_native.BAD_CALLS,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(test_native.BAD_CALLS)])
def test_bad_call_is_refused_with_the_shims_message(plant_probe, method, args, parts):
    if args and args[0] == "saturated":
        args = ([plant_probe.fmu.vr["saturated"]],) + args[1:]
    test_native._one_error(*plant_probe.call(method, *args), _native_parts(parts))


def test_refused_calls_change_nothing(native_unzipped):
    test_native.refused_calls_change_nothing(native_unzipped["plant"])


@pytest.mark.parametrize("name, value, words", test_build.BAD_SETS)
def test_bad_set_refused_and_never_used(native_fmus, fmu_slave, name, value, words):
    log = []
    s, vr = test_build._start(fmu_slave(native_fmus["plant"], log), dtheta1_0=0.4)
    twin, _ = test_build._start(fmu_slave(native_fmus["plant"]), dtheta1_0=0.4)
    for x in (s, twin):
        x.setReal([vr["tau1"], vr["tau2"]], [4.0, 1.0])
        x.doStep(0.0, H)
    log.clear()
    assert test_build._status(s.setReal, [vr[name]], [value]) == ERROR  # as the shim build
    errors = [m for st, m in log if st >= ERROR]
    assert any(all(w in m for w in words) for m in errors), errors
    for x in (s, twin):  # a check refusal does not stop the instance
        assert test_build._status(x.doStep, H, H) == OK
    names = [vr[n] for n in STATE + ("tau1_applied", "tau2_applied")]
    assert s.getReal(names) == twin.getReal(names)  # the refused value was never used


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan])
def test_bad_step_size_refused(native_fmus, fmu_slave, h):
    log = []
    s, vr = test_build._start(fmu_slave(native_fmus["plant"], log), dtheta1_0=0.4)
    before = s.getReal([vr[n] for n in STATE])
    assert test_build._status(s.doStep, 0.0, h) == ERROR
    assert any(f"{h:g}" in m or repr(h) in m for st, m in log if st >= ERROR), log
    assert s.getReal([vr[n] for n in STATE]) == before  # nothing moved
    assert test_build._status(s.doStep, 0.0, H) == OK  # a check refusal does not stop it


def _errors(log):
    return [m for s, m in log if s >= ERROR]


def test_singular_start_is_refused_by_the_plant(native_fmus, fmu_slave):
    log = []
    s, vr = fmu_slave(native_fmus["plant"], log)
    s.setReal([vr["l1"], vr["l2"], vr["theta2_0"]], [1.0, 1.0, math.pi])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    assert test_build._status(s.exitInitializationMode) == ERROR
    msg = _errors(log)[0]
    assert "l1 = 1.0 m, l2 = 1.0 m, theta2_0 = 3.141592653589793 rad" in msg  # the cause
    assert "pseudo-link length l = 0.0 m" in msg
    assert test_build._status(s.doStep, 0.0, H) == ERROR  # never steps
    assert 4 not in [st for st, _ in log]  # never fatal


def test_singular_posture_is_named_by_the_controller(native_fmus, fmu_slave):
    log = []
    s, vr = fmu_slave(native_fmus["controller"], log)
    s.setReal([vr["model.l1"], vr["model.l2"]], [1.0, 1.0])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    saved = s.getFMUstate()
    s.setReal([vr[n] for n in STATE], [0.0, math.pi, -0.01, 0.0])  # the head on the shoulder
    assert test_build._status(s.getReal, [vr["tau1"], vr["tau2"]]) == ERROR
    msg = _errors(log)[0]
    assert "SingularPostureError" in msg and "l1 = 1.0 m, l2 = 1.0 m" in msg
    assert "theta2 = 3.141592653589793 rad" in msg
    assert test_build._status(s.doStep, 0.0, H) == ERROR
    assert test_build._status(s.setFMUstate, saved) == OK  # FMI 2.0's restart after an error
    assert test_build._status(s.doStep, 0.0, H) == OK
    assert all(math.isfinite(v) for v in s.getReal([vr["tau1"], vr["tau2"]]))
    s.freeFMUstate(saved)


def test_step_beyond_physical_bounds_is_refused(native_fmus, fmu_slave):
    log = []
    s, vr = fmu_slave(native_fmus["plant"], log)
    test_fmu_faults.start_beyond_physical_bounds(s, vr)
    assert test_build._status(s.doStep, 0.0, H) == ERROR
    assert "beyond the physical bound |dtheta| <= 10000.0" in _errors(log)[0]
    y = s.getReal([vr[n] for n in STATE + ("tau_st",)])
    assert y[:4] == [0.0, 2.0, -0.01, 100.0]  # not committed (exact start)
    assert all(math.isfinite(v) for v in y)


def test_model_refusal_stops_the_instance_until_reset(native_unzipped):
    test_native.refusal_stops_instance_until_reset(native_unzipped["plant"])


def test_literal_model_error_is_reported(native_fmus, fmu_slave):
    log = []
    c, vc = test_build._start(fmu_slave(native_fmus["controller"], log),
                              **{"model.I2": 1e-6, "model.lc2": 0.4, "model.m2": 2.0,
                                 "mode": 0.0})  # a1 < 0 (model R11), literal law
    c.setReal([vc["theta1"], vc["dtheta2"]], [-1.0, 30.0])
    assert test_build._status(c.getReal, [vc["tau1"]]) == ERROR
    assert "ModelError: a1 = " in _errors(log)[0] and "model R11" in _errors(log)[0]


# ----------------------------------------------------------------------------- FMU state
@pytest.mark.parametrize("serialize", [False, True])
def test_fmu_state_replay_is_bit_identical(native_fmus, fmu_slave, serialize):
    plant = test_build._start(fmu_slave(native_fmus["plant"]))
    ctrl = test_build._start(fmu_slave(native_fmus["controller"]))
    test_build._loop(plant, ctrl, 0, 700)
    states = [s.getFMUstate() for s, _ in (plant, ctrl)]
    if serialize:
        blobs = [s.serializeFMUstate(st) for (s, _), st in zip((plant, ctrl), states)]
    first = test_build._loop(plant, ctrl, 700, 300)
    plant[0].setReal([plant[1]["m2"]], [0.9])  # disturb a parameter after the save
    if serialize:
        states = [s.deSerializeFMUstate(b) for (s, _), b in zip((plant, ctrl), blobs)]
    for (s, _), st in zip((plant, ctrl), states):
        s.setFMUstate(st)
    replay = test_build._loop(plant, ctrl, 700, 300)
    assert first == replay  # bit-identical: parameters, inputs and state restored


def test_fmu_state_restores_the_communication_point(plant_probe):
    # the pythonfmu plant's check, on the native plant (its own refusal of the time)
    test_native.check_state_restores_the_communication_point(plant_probe, replay_saved=False)


def test_garbage_state_bytes_are_refused_with_a_reason(plant_probe):
    p = plant_probe
    p.s.doStep(0.0, H)
    valid = bytes(p.s.serializeFMUstate(p.s.getFMUstate()))
    n = len(valid)
    payload = bytearray(valid[16:])
    struct.pack_into("<d", payload, 8, math.nan)  # t_expected = NaN, checksums made valid
    import zlib
    forged = valid[:12] + struct.pack("<I", zlib.crc32(bytes(payload))) + bytes(payload)
    cases = {
        "random": (bytes(random.Random(7).getrandbits(8) for _ in range(n)), "magic"),
        "truncated": (valid[: n // 2], "truncated"),
        "corrupted": (valid[:-4] + b"%n%s", "CRC-32"),
        "empty": (b"", "shorter than the 16-byte header"),
        "forged, valid checksums": (forged, "time"),
    }
    for name, (data, word) in cases.items():
        status, msgs = p.call("deSerializeFMUstate", data)
        assert status == ERROR and len(msgs) == 1 and word in msgs[0][3], (name, msgs)
        assert "%n" not in msgs[0][3] or name == "corrupted"
    assert p.call("doStep", H, H) == (OK, [])  # the instance is unchanged and usable


def test_no_leak_over_10000_instantiate_step_free_cycles(native_unzipped):
    fmu = native_unzipped["controller"]
    p = Probe(fmu, name="leak")

    def cycles(n):
        for _ in range(n):  # fmpy's freeInstance would also unload the library
            p.s.fmi2FreeInstance(p.s.component)
            p.s.instantiate(callbacks=p.cb, loggingOn=False)
            p.init()
            p.s.doStep(0.0, H)

    cycles(1000)  # warm up (allocator pools, fmpy's own first-call costs)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # [kB] on Linux
    cycles(10_000)
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0
    assert grown < 512, grown  # an instance is ~1 kB: a leak would grow ~10 MB
    p.close()


def test_clang_and_gcc_compile_the_sources_with_every_warning(native_unzipped, tmp_path):
    src = native_unzipped["plant"].dir / "sources"
    compilers = [c for c in ("gcc", "clang") if shutil.which(c)]
    assert compilers  # at least the build's own compiler
    for cc in compilers:
        proc = subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror",
                               "-ffp-contract=off", "-fsyntax-only", f"-I{src}",
                               str(src / "golfrig_native.c"), str(src / "golfrig_gen.c")],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, (cc, proc.stderr)
