"""Faults through the built FMUs (fmpy), on the shim build and the plain pythonfmu build.

* The singular configuration of issue 9 (l1 = l2, theta2 = pi: the club head on the
  shoulder): the plant refuses the start, the controller names the cause, nothing is fatal.
* A step that leaves the physical bounds is refused, not reported OK.
* Garbage FMU-state bytes are refused with a reason and the process survives (the plain
  build used to segfault: pythonfmu printf'ed the exception text, '%n' included). These run
  in a child process, so a crash fails one test instead of killing pytest.

Statuses: the shim returns fmi2Error for every refused call. Plain pythonfmu 0.7.0 cannot
return fmi2Error from Python (an exception becomes fmi2Fatal and drops the instance), so
there the refusal is an fmi2Error *message* with status OK (init, get, setFMUstate) or
fmi2Discard (doStep); see the table in ``fmu_src/runtime/fmi_glue.py``.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException  # fmi2 raises the same class

ROOT = Path(__file__).resolve().parents[2]
STATE = ("theta1", "theta2", "dtheta1", "dtheta2")
OK, DISCARD, ERROR, FATAL = 0, 2, 3, 4


def _status(call, *args):
    """``(status, result)`` of an fmpy call: fmpy raises on Discard/Error/Fatal."""
    try:
        return OK, call(*args)
    except FMICallException as exc:
        return exc.status, None


def _fmus(request, build):
    return request.getfixturevalue("built_fmus" if build == "shim" else "plain_fmus")


def _errors(log):
    return [m for s, m in log if s >= ERROR]


@pytest.mark.parametrize("build", ["shim", "plain"])
def test_singular_start_is_refused_by_the_plant(request, fmu_slave, build):
    log = []
    s, vr = fmu_slave(_fmus(request, build)["plant"], log)
    s.setReal([vr["l1"], vr["l2"], vr["theta2_0"]], [1.0, 1.0, math.pi])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    status, _ = _status(s.exitInitializationMode)
    assert status == (ERROR if build == "shim" else OK)  # plain cannot say fmi2Error
    msg = _errors(log)[0]
    assert "l1 = 1.0 m, l2 = 1.0 m, theta2_0 = 3.141592653589793 rad" in msg  # the cause
    assert "pseudo-link length l = 0.0 m" in msg
    status, _ = _status(s.doStep, 0.0, 1e-3)
    assert status == (ERROR if build == "shim" else DISCARD)  # never steps, never fatal
    assert FATAL not in [st for st, _ in log]


@pytest.mark.parametrize("build", ["shim", "plain"])
def test_singular_posture_is_named_by_the_controller(request, fmu_slave, build):
    log = []
    s, vr = fmu_slave(_fmus(request, build)["controller"], log)
    s.setReal([vr["model.l1"], vr["model.l2"]], [1.0, 1.0])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()  # inputs still 0: a regular posture
    saved = s.getFMUstate()
    s.setReal([vr[n] for n in STATE], [0.0, math.pi, -0.01, 0.0])  # the head on the shoulder
    status, out = _status(s.getReal, [vr["tau1"], vr["tau2"]])
    msg = _errors(log)[0]
    assert "SingularPostureError" in msg and "l1 = 1.0 m, l2 = 1.0 m" in msg  # the cause
    assert "theta2 = 3.141592653589793 rad" in msg  # and the posture
    if build == "shim":
        assert status == ERROR
    else:  # plain: documented NaN outputs with the error message, then a refused step
        assert status == OK and all(math.isnan(v) for v in out)
    status, _ = _status(s.doStep, 0.0, 1e-3)
    assert status == (ERROR if build == "shim" else DISCARD)
    assert FATAL not in [st for st, _ in log]  # the instance is not dropped
    # not locked: FMI 2.0's restart after fmi2Error, from a state stored before it
    assert _status(s.setFMUstate, saved)[0] == OK
    assert _status(s.doStep, 0.0, 1e-3)[0] == OK
    assert all(math.isfinite(v) for v in s.getReal([vr["tau1"], vr["tau2"]]))  # regular law
    s.freeFMUstate(saved)


def start_beyond_physical_bounds(s, vr):
    """Initialize plant ``s`` in an extreme CCW stop entered at 100 rad/s, where one 1 ms
    step gives ~1e84 rad/s (also run on the native plant, tests/native/test_native_fmu.py)."""
    start = {"ccw_b0": 10.0, "ccw_b1": -100.0, "sigma": 0.05 * math.pi / 180,
             "theta2_0": 2.0, "dtheta2_0": 100.0}
    s.setReal([vr[n] for n in start], list(start.values()))
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()


@pytest.mark.parametrize("build", ["shim", "plain"])
def test_step_beyond_physical_bounds_is_refused(request, fmu_slave, build):
    log = []
    s, vr = fmu_slave(_fmus(request, build)["plant"], log)
    start_beyond_physical_bounds(s, vr)
    status, _ = _status(s.doStep, 0.0, 1e-3)
    assert status == (ERROR if build == "shim" else DISCARD)  # issue 9: it was OK
    assert "beyond the physical bound |dtheta| <= 10000.0" in _errors(log)[0]
    y = s.getReal([vr[n] for n in STATE + ("tau_st",)])
    assert y[:4] == [0.0, 2.0, -0.01, 100.0]  # the step was not committed (exact start)
    assert all(math.isfinite(v) for v in y)  # every output finite


# ---------------------------------------------------------------- garbage FMU state

_CHILD = r'''
import json, random, struct, sys, zlib
from ctypes import byref
sys.path.insert(0, sys.argv[3])
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, free)
from fmpy.logging import addLoggerProxy
from fmu_src.runtime import fmu_state

path, shim = sys.argv[1], sys.argv[2] == "shim"
md = read_model_description(path)
unzipped = extract(path)
log = []

def logger(env, name, status, category, message):
    log.append((status, message.decode(errors="replace")))

def status(call, *args):
    try:
        return 0, call(*args)
    except FMICallException as exc:
        return exc.status, None

def wrap(py_blob):
    """The shim's 32-byte header (GRS2, FMI state 4 = stepping, time 1 ms) around a blob."""
    if not shim:
        return py_blob
    return struct.pack("<IiiIdQ", 0x47525332, 4, 1, zlib.crc32(py_blob), 1e-3,
                       len(py_blob)) + py_blob

def py_blob(payload):
    h = fmu_state.STATE_HEADER
    return h.pack(fmu_state.STATE_MAGIC, fmu_state.STATE_VERSION, 0, len(payload),
                  zlib.crc32(payload)) + payload

def cases(valid):
    inner = valid[32:] if shim else valid
    payload = inner[20:]
    evil = payload.replace(b'"model":"GolfrigPlant"', b'"model":"%s%n%s%n"')
    assert evil != payload
    n = len(valid)
    return {
        "random": bytes(random.Random(7).getrandbits(8) for _ in range(n)),
        "truncated": valid[: n // 2],
        "corrupted payload": valid[:-4] + b"%n%s",
        "percent payload": valid[: n - len(payload)] + (b"%s%n" * n)[: len(payload)],
        "percent, valid checksums": wrap(py_blob(evil)),
        "deep JSON, valid checksums": wrap(py_blob(b"[" * 100000)),
        "not UTF-8": wrap(py_blob(b"\xff%s%n%s%n")),
        "empty": b"",
    }

cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(logger)
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(cb))


def stepped_instance(k):
    """A fresh plant instance after one 1 ms step."""
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"p{k}")
    s.instantiate(callbacks=cb, loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    return s


s = stepped_instance(0)
valid = s.serializeFMUstate(s.getFMUstate())
s.terminate()
s.freeInstance()
results = {}
for k, (name, data) in enumerate(cases(valid).items(), 1):
    s = stepped_instance(k)
    del log[:]
    r = {}
    r["deserialize"], st = status(s.deSerializeFMUstate, data)
    r["set"] = status(s.setFMUstate, st)[0] if st is not None else None
    r["messages"] = [m for lvl, m in log if lvl >= 3]
    r["fatal"] = any(lvl == 4 for lvl, _ in log)
    if shim and (r["set"] or 0) > 0:  # the Python side refused: the shim stopped the instance
        r["reset"] = status(s.reset)[0]
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
    s.setFMUstate(s.deSerializeFMUstate(valid))  # still usable: restore t = 1 ms and step
    r["step_after"] = status(s.doStep, 1e-3, 1e-3)[0]
    r["terminate"] = status(s.terminate)[0]
    s.freeInstance()
    results[name] = r
print(json.dumps(results), flush=True)
if not shim:
    # plain pythonfmu 0.7.0 releases its interpreter state twice at exit and corrupts the
    # C heap (whether that aborts depends on the heap's layout: native/golfrig_shim.c,
    # gr_at_exit, is the shim's fix); every case above ran, so skip the exit handlers
    import os
    os._exit(0)
'''


@pytest.fixture(scope="module")
def garbage_results(request, tmp_path_factory):
    """Per build: the child's results per garbage case, plus its exit code and stderr."""
    script = tmp_path_factory.mktemp("garbage") / "child.py"
    script.write_text(_CHILD)
    out = {}
    for build in ("shim", "plain"):
        fmu = _fmus(request, build)["plant"]
        proc = subprocess.run([sys.executable, str(script), str(fmu), build, str(ROOT)],
                              capture_output=True, text=True, timeout=300)
        lines = proc.stdout.strip().splitlines()
        out[build] = (proc.returncode, json.loads(lines[-1]) if lines else {}, proc.stderr)
    return out


@pytest.mark.parametrize("build", ["shim", "plain"])
def test_garbage_state_bytes_are_refused_and_the_process_survives(garbage_results, build):
    rc, results, stderr = garbage_results[build]
    assert rc == 0, stderr[-2000:]  # no segfault (the plain build died with 139 on '%n')
    assert len(results) == 8  # every case ran
    for name, r in results.items():
        assert not r["fatal"], name  # never fmi2Fatal (pythonfmu drops the instance then)
        assert r["messages"], name  # a reason is always logged as an error
        if build == "shim":
            # refused with fmi2Error: by the shim's header/CRC check at deserialisation, or
            # (checksums forged) by the Python side's check at setFMUstate
            assert ERROR in (r["deserialize"], r["set"]), (name, r)
        else:  # plain: deserialisation hands a marker, setFMUstate refuses it with a message
            assert r["deserialize"] == OK and r["set"] == OK, (name, r)
            assert "instance left unchanged" in r["messages"][0], (name, r)
        assert r["step_after"] == OK and r["terminate"] == OK, (name, r)  # usable, freeable


def test_garbage_messages_name_the_reason(garbage_results):
    _, shim, _ = garbage_results["shim"]
    _, plain, _ = garbage_results["plain"]
    assert "CRC-32" in shim["corrupted payload"]["messages"][0]  # the shim's own check
    assert "truncated" in shim["truncated"]["messages"][0]
    assert "CRC-32" in plain["corrupted payload"]["messages"][0]  # the Python side's check
    assert "truncated" in plain["truncated"]["messages"][0]
    # a forged payload reaches Python on both builds; its '%' arrives literally
    for res in (shim, plain):
        assert "the state belongs to '%s%n%s%n'" in res["percent, valid checksums"]["messages"][0]
        assert "RecursionError" in res["deep JSON, valid checksums"]["messages"][0]


@pytest.mark.parametrize("build", ["shim", "plain"])
def test_valid_state_still_round_trips_bit_identically(request, fmu_slave, build):
    # the framing must not change what a valid state restores
    s, vr = fmu_slave(_fmus(request, build)["plant"])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr["tau1"], vr["tau2"]], [30.0, 2.0])
    s.doStep(0.0, 1e-3)
    blob = s.serializeFMUstate(s.getFMUstate())
    s.doStep(1e-3, 1e-3)
    y = s.getReal([vr[n] for n in STATE])
    s.setFMUstate(s.deSerializeFMUstate(blob))
    s.doStep(1e-3, 1e-3)
    assert s.getReal([vr[n] for n in STATE]) == y  # the same arithmetic again: exact
