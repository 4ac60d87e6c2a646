"""The native loader shim (``native/``): golfrig's FMUs in a plain C host, and the C-level
checks of bad input.

Tier: built FMUs through real importers — ``native/c_host.c`` compiled with the system C
compiler (no Python in the process, no LD_PRELOAD, ``dlopen(RTLD_LOCAL | RTLD_NOW)``) and
fmpy's ``FMU2Slave``. Bad-input calls are made through fmpy with ``loggingOn=False``: the
shim's messages must reach the logger anyway.
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2DoStepStatus,
    free,
)
from fmpy.logging import addLoggerProxy

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmu_src.model.integrate import MAX_SUBSTEPS  # noqa: E402
from fmu_src.model.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, PLANT_OUTPUTS  # noqa: E402
from native.build_native import compile_c_host, install_shim  # noqa: E402

H = 1e-3  # communication step [s]
OK, ERROR = 0, 3
PLANT_REAL_OUTPUTS = [s.name for s in PLANT_OUTPUTS if s.type == "Real"]
CTRL_REAL_OUTPUTS = [s.name for s in CONTROLLER_OUTPUTS if s.type == "Real"]
HOST_TIMEOUT = 120  # s, bound on one c_host run (a few hundred ms expected)


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    return compile_c_host(tmp_path_factory.mktemp("host") / "c_host")


class Unzipped:
    """An FMU unzipped with Python's zipfile, as the C host expects it."""

    def __init__(self, fmu: Path, dest: Path):
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dest)
        for so in (dest / "binaries" / "linux64").iterdir():
            so.chmod(0o755)
        self.dir = dest
        self.md = read_model_description(str(dest))
        self.id = self.md.coSimulation.modelIdentifier
        self.library = dest / "binaries" / "linux64" / f"{self.id}.so"
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}


@pytest.fixture(scope="module")
def unzipped(built_fmus, tmp_path_factory) -> dict[str, Unzipped]:
    return {name: Unzipped(path, tmp_path_factory.mktemp(name)) for name, path in
            built_fmus.items()}


def host_env(**extra) -> dict[str, str]:
    """The environment of a plain host: no LD_PRELOAD, nothing Python-specific added."""
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    env.update(extra)
    return env


def run_host(host, fmu: Unzipped, inputs, rows, outputs, library=None, h=H, env=None):
    """Run ``c_host``; return (process, [[t, outputs...] per step])."""
    env = host_env() if env is None else env
    assert "LD_PRELOAD" not in env  # the point: a host as OpenModelica or Simulink runs it
    args = [str(host), str(fmu.dir), str(library or fmu.library), fmu.md.guid, repr(h),
            str(len(rows)), ",".join(str(fmu.vr[n]) for n in inputs) or "-",
            ",".join(str(fmu.vr[n]) for n in outputs)]
    stdin = "".join(",".join(repr(float(x)) for x in row) + "\n" for row in rows)
    proc = subprocess.run(args, input=stdin, capture_output=True, text=True, env=env,
                          timeout=HOST_TIMEOUT)
    lines = proc.stdout.strip().splitlines()[1:]
    return proc, [[float(x) for x in ln.split(",")] for ln in lines]


class Probe:
    """One FMU instance through fmpy, loggingOn=False, with every log message recorded."""

    def __init__(self, fmu: Unzipped, name="probe", guid=None):
        self.fmu, self.log = fmu, []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, inst, status, cat, msg: self.log.append(
                (status, inst.decode(), cat.decode(), msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(cb))
        self.cb = cb  # keep the ctypes callbacks alive as long as the instance
        self.s = FMU2Slave(guid=guid or fmu.md.guid, unzipDirectory=str(fmu.dir),
                           modelIdentifier=fmu.id, instanceName=name)
        self.s.instantiate(callbacks=cb, loggingOn=False)

    def init(self):
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.s.exitInitializationMode()
        return self

    def call(self, method, *args):
        """(status, messages logged during the call)."""
        n = len(self.log)
        try:
            getattr(self.s, method)(*args)
            status = OK
        except FMICallException as exc:
            status = exc.status
        return status, self.log[n:]

    def set_real(self, name, value):
        return self.call("setReal", [self.fmu.vr[name]], [value])

    def real(self, names):
        return self.s.getReal([self.fmu.vr[n] for n in names])

    def close(self):
        self.s.fmi2FreeInstance(self.s.component)


def torque_sequence(n):
    """Shoulder/wrist commands [N.m] over n steps; both exceed the motor limits (saturation)."""
    w1, w2 = 2 * math.pi * 2.0, 2 * math.pi * 3.0  # [rad/s]
    return [(150.0 * math.sin(w1 * k * H), 12.0 * math.cos(w2 * k * H)) for k in range(n)]


def fmpy_run(fmu: Unzipped, inputs, rows, outputs):
    """The same run as ``c_host`` does, in this (Python) process."""
    p = Probe(fmu, name="fmpy_run").init()
    out = []
    for k, row in enumerate(rows):
        p.s.setReal([fmu.vr[n] for n in inputs], list(row))
        p.s.doStep(k * H, H)
        out.append([(k + 1) * H] + p.real(outputs))
    p.close()
    return out


def max_abs_diff(a, b):
    assert len(a) == len(b) and a
    return max(abs(x - y) for ra, rb in zip(a, b) for x, y in zip(ra, rb))


# ----------------------------------------------------------------------------- C host runs
def test_plain_pythonfmu_binary_does_not_load_in_a_c_host(c_host, unzipped):
    fmu = unzipped["plant"]
    inner = fmu.library.with_name(f"{fmu.id}_pythonfmu.so")
    proc, _ = run_host(c_host, fmu, ["tau1", "tau2"], torque_sequence(1), ["theta1"],
                       library=inner)
    # the problem the shim solves: pythonfmu's own library needs libpython's symbols
    assert proc.returncode == 3
    assert "undefined symbol" in proc.stderr


def test_plant_in_c_host_matches_fmpy(c_host, unzipped):
    fmu, rows = unzipped["plant"], torque_sequence(400)
    proc, host = run_host(c_host, fmu, ["tau1", "tau2"], rows, PLANT_REAL_OUTPUTS)
    assert proc.returncode == 0, proc.stderr
    ref = fmpy_run(fmu, ["tau1", "tau2"], rows, PLANT_REAL_OUTPUTS)
    # same Python arithmetic in both hosts, inputs and outputs passed exactly (%.17g):
    # anything above round-off is a marshalling bug (acceptance bound 1e-12)
    assert max_abs_diff(host, ref) <= 1e-12
    # and the run is not trivial: the arm moved and the motors saturated
    assert max(abs(r[1 + PLANT_REAL_OUTPUTS.index("dtheta1")]) for r in host) > 0.1
    assert max(abs(r[1 + PLANT_REAL_OUTPUTS.index("tau1_applied")]) for r in host) == 100.0


def test_controller_in_c_host_matches_fmpy(c_host, unzipped):
    fmu = unzipped["controller"]
    inputs = [s.name for s in CONTROLLER_INPUTS]
    rows = [(0.3, -0.5, -2.0, 1.0)] * 5  # a fixed joint state [rad, rad, rad/s, rad/s]
    proc, host = run_host(c_host, fmu, inputs, rows, CTRL_REAL_OUTPUTS)
    assert proc.returncode == 0, proc.stderr
    ref = fmpy_run(fmu, inputs, rows, CTRL_REAL_OUTPUTS)
    # same arithmetic in both hosts (see the plant test)
    assert max_abs_diff(host, ref) <= 1e-12
    theta = host[0][1 + CTRL_REAL_OUTPUTS.index("theta")]
    assert theta != 0.0  # the law saw the state: theta = theta1 + alpha(theta2) != 0


def test_c_host_bad_step_is_an_error_with_message(c_host, unzipped):
    fmu = unzipped["plant"]
    proc, out = run_host(c_host, fmu, ["tau1", "tau2"], torque_sequence(1), ["theta1"],
                         h=-1e-3)
    assert proc.returncode == 5 and out == []  # no step was taken
    assert "communicationStepSize = -0.001 s must be finite and > 0" in proc.stderr


def test_c_host_nan_input_is_an_error_with_message(c_host, unzipped):
    fmu = unzipped["plant"]
    proc, _ = run_host(c_host, fmu, ["tau1", "tau2"], [(math.nan, 0.0)], ["theta1"])
    assert proc.returncode == 5
    assert "fmi2SetReal: tau1 = nan N.m is not a finite number" in proc.stderr


def test_c_host_without_python_library_gets_a_clear_message(c_host, unzipped):
    fmu = unzipped["plant"]
    missing = "/nonexistent/libpython3.so"
    proc, _ = run_host(c_host, fmu, ["tau1", "tau2"], torque_sequence(1), ["theta1"],
                       env=host_env(GOLFRIG_PYTHON_LIB=missing))
    assert proc.returncode == 4  # fmi2Instantiate returned NULL: no crash, no abort
    assert f"no Python library found: tried {missing}" in proc.stderr
    assert "GOLFRIG_PYTHON_LIB" in proc.stderr


# ----------------------------------------------------------------------------- bad input
BAD_SET_REAL = [
    # (variable, value, expected message parts)
    ("theta1", 0.1, ["fmi2SetReal: theta1", "causality output", "cannot be set"]),
    ("tau1", math.nan, ["fmi2SetReal: tau1 = nan N.m is not a finite number",
                        "allowed range [-inf, inf] N.m"]),
    ("tau2", math.inf, ["fmi2SetReal: tau2 = inf N.m is not a finite number"]),
    ("l1", 10.0, ["fmi2SetReal: l1 = 10 m is outside the allowed range [0.05, 5.0] m"]),
    ("g", -9.81, ["fmi2SetReal: g = -9.81 m/s2 is outside the allowed range [0.0, 20.0] m/s2"]),
    ("theta1_0", 0.1, ["fmi2SetReal: theta1_0", "fixed parameter can only be set before "
                       "fmi2ExitInitializationMode"]),
]


@pytest.fixture
def plant_probe(unzipped):
    p = Probe(unzipped["plant"]).init()
    yield p
    p.close()


def _one_error(status, msgs, parts):
    assert status == ERROR
    # exactly one message: the shim refused the call before the Python layer saw it
    assert len(msgs) == 1, msgs
    st, inst, cat, text = msgs[0]
    assert (st, inst, cat) == (ERROR, "probe", "logStatusError")
    for part in parts:
        assert part in text, text


@pytest.mark.parametrize("name,value,parts", BAD_SET_REAL, ids=[c[0] for c in BAD_SET_REAL])
def test_bad_set_real_is_refused_with_message(plant_probe, name, value, parts):
    status, msgs = plant_probe.set_real(name, value)
    _one_error(status, msgs, parts)


BAD_CALLS = [
    ("setReal", ([9999], [1.0]), ["fmi2SetReal: GolfrigPlant has no Real variable with value "
                                  "reference 9999"]),
    ("setInteger", ([30], [1]), ["fmi2SetInteger: GolfrigPlant has no Integer variable with "
                                 "value reference 30"]),
    ("setBoolean", ("saturated", [1]), ["fmi2SetBoolean: saturated", "causality output"]),
    ("getReal", ([9999],), ["fmi2GetReal: GolfrigPlant has no Real variable with value "
                            "reference 9999"]),
    ("doStep", (0.0, 0.0), ["communicationStepSize = 0 s must be finite and > 0"]),
    ("doStep", (0.0, -1e-3), ["communicationStepSize = -0.001 s must be finite and > 0"]),
    ("doStep", (0.0, math.nan), ["communicationStepSize = nan s must be finite and > 0"]),
    ("doStep", (0.0, math.inf), ["communicationStepSize = inf s must be finite and > 0"]),
    ("doStep", (math.nan, H), ["currentCommunicationPoint = nan s is not a finite number"]),
    ("doStep", (0.5, H), ["currentCommunicationPoint = 0.5 s does not match the end of the "
                          "previous step, 0 s"]),
    ("enterInitializationMode", (), ["fmi2EnterInitializationMode is not allowed in state "
                                     "stepComplete"]),
]


@pytest.mark.parametrize("method,args,parts", BAD_CALLS,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(BAD_CALLS)])
def test_bad_call_is_refused_with_message(plant_probe, method, args, parts):
    if args and args[0] == "saturated":
        args = ([plant_probe.fmu.vr["saturated"]],) + args[1:]
    status, msgs = plant_probe.call(method, *args)
    _one_error(status, msgs, parts)


def test_refused_calls_change_nothing(unzipped):
    refused_calls_change_nothing(unzipped["plant"])


def refused_calls_change_nothing(fmu):
    """Bad sets and steps on one instance, none on a twin, then three good steps on both:
    the outputs must be identical (also run on the native FMUs by test_native_fmu)."""
    bad, clean = Probe(fmu).init(), Probe(fmu, name="clean").init()
    for name, value, _ in BAD_SET_REAL:
        assert bad.set_real(name, value)[0] == ERROR
    for method, args in (("doStep", (0.0, -H)), ("doStep", (0.5, H))):
        assert bad.call(method, *args)[0] == ERROR
    for p in (bad, clean):
        p.s.setReal([fmu.vr["tau1"], fmu.vr["tau2"]], [50.0, -5.0])
        for k in range(3):
            assert p.call("doStep", k * H, H) == (OK, [])
    # rejected calls must leave the state untouched: identical arithmetic afterwards
    assert bad.real(PLANT_REAL_OUTPUTS) == clean.real(PLANT_REAL_OUTPUTS)
    bad.close()
    clean.close()


def test_guid_mismatch_is_refused(unzipped):
    with pytest.raises(Exception, match="Failed to instantiate"):
        Probe(unzipped["plant"], guid="{not-this-fmu}")


def test_python_layer_error_stops_instance_until_reset(unzipped):
    refusal_stops_instance_until_reset(unzipped["plant"])


def refusal_stops_instance_until_reset(fmu):
    """A step the model refuses puts the instance in the error state until fmi2Reset, which
    gives the same first step as a new instance (also run on the native FMUs)."""
    p = Probe(fmu).init()
    # a step the model itself refuses (more RK4 substeps than its limit): the Python side
    # logs an error and returns fmi2Discard; the shim reports fmi2Error
    h_refused = (MAX_SUBSTEPS + 10) * p.real(["h_int_max"])[0]
    status, msgs = p.call("doStep", 0.0, h_refused)
    assert status == ERROR
    texts = [m[3] for m in msgs]
    assert any("substeps" in t for t in texts), texts
    assert "logged the error above" in texts[-1]
    assert p.s.getStatus(fmi2DoStepStatus) == ERROR
    status, msgs = p.set_real("tau1", 1.0)  # every other call is refused now
    assert status == ERROR and "refused: the instance is in the error state" in msgs[0][3]
    # fmi2Reset gives a fresh, usable instance: the same first step as a new instance
    assert p.call("reset") == (OK, [])
    p.init()
    fresh = Probe(fmu, name="fresh").init()
    for q in (p, fresh):
        q.s.setReal([fmu.vr["tau1"]], [20.0])
        assert q.call("doStep", 0.0, H) == (OK, [])
    assert p.real(PLANT_REAL_OUTPUTS) == fresh.real(PLANT_REAL_OUTPUTS)  # same arithmetic
    p.close()
    fresh.close()


# ----------------------------------------------------------------------------- a fatal error
RAISING_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class golfrig_native_probe(Fmi2Slave):
    """Integrates u; do_step raises for u > 100 (an exception pythonfmu turns into fatal)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        if self.u > 100.0:
            raise ValueError("u above 100: the probe refuses")
        self.y += self.u * step_size
        return True
'''


@pytest.fixture(scope="module")
def raising_fmu(tmp_path_factory) -> Unzipped:
    from pythonfmu.builder import FmuBuilder

    tmp = tmp_path_factory.mktemp("raising")
    script = tmp / "golfrig_native_probe.py"  # a unique script name (shared interpreter)
    script.write_text(RAISING_SLAVE)
    saved_path = list(sys.path)
    try:
        fmu = Path(FmuBuilder.build_FMU(script, dest=tmp))
    finally:  # the builder imports the script from tmp: leave no trace of it
        sys.modules.pop("golfrig_native_probe", None)
        sys.path[:] = saved_path
    install_shim(fmu)
    return Unzipped(fmu, tmp / "unzipped")


def test_python_exception_is_contained(raising_fmu):
    p = Probe(raising_fmu).init()
    p.s.setReal([raising_fmu.vr["u"]], [500.0])
    status, msgs = p.call("doStep", 0.0, H)
    assert status == ERROR  # pythonfmu's fmi2Fatal, reported as fmi2Error
    texts = [m[3] for m in msgs]
    # the exception's text reaches the host although logging is off
    assert any("u above 100: the probe refuses" in t for t in texts), texts
    assert all(m[0] == ERROR for m in msgs)
    # after a fatal error nothing is forwarded (pythonfmu would touch freed objects)
    for method, args in (("doStep", (H, H)), ("getReal", ([raising_fmu.vr["y"]],))):
        status, msgs = p.call(method, *args)
        assert status == ERROR and "refused" in msgs[0][3]
    assert p.call("reset") == (OK, [])
    p.init()
    assert p.real(["u", "y"]) == [0.0, 0.0]  # a fresh instance: start values
    p.s.setReal([raising_fmu.vr["u"]], [2.0])
    assert p.call("doStep", 0.0, H) == (OK, [])
    assert p.real(["y"]) == [2.0 * H]  # y = u h exactly (one multiplication)
    p.close()


def check_state_restores_the_communication_point(p, replay_saved=True):
    """An FMU state saved after one step brings back its communication point: the next
    doStep must start at the state's time (t = h), not at the time the FMU had reached;
    ``replay_saved``: also replay from the saved state itself before its serialized copy.
    ``p``: a plant probe (this file's, or tests/native/test_native_fmu.py's for the native FMU)."""
    vr = p.fmu.vr
    p.s.setReal([vr["tau1"], vr["tau2"]], [80.0, 4.0])
    p.s.doStep(0.0, H)
    saved = p.s.getFMUstate()
    p.s.doStep(H, H)
    y2 = p.real(PLANT_REAL_OUTPUTS)
    blob = p.s.serializeFMUstate(saved)
    if replay_saved:
        p.s.setFMUstate(saved)
        assert p.call("doStep", H, H) == (OK, [])  # the state's time is t = h again
        assert p.real(PLANT_REAL_OUTPUTS) == y2  # a replay repeats the same arithmetic
    restored = p.s.deSerializeFMUstate(blob)
    p.s.setFMUstate(restored)
    status, msgs = p.call("doStep", 2 * H, H)  # the time after the step, not the state's
    _one_error(status, msgs, ["does not match the end of the previous step, 0.001 s"])
    assert p.call("doStep", H, H) == (OK, [])
    assert p.real(PLANT_REAL_OUTPUTS) == y2  # the serialized state holds the same state
    p.s.freeFMUstate(saved)
    p.s.freeFMUstate(restored)


def test_fmu_state_restores_the_communication_point(plant_probe):
    check_state_restores_the_communication_point(plant_probe)


def test_install_shim_again_keeps_pythonfmu_library(raising_fmu, tmp_path):
    fmu = next(raising_fmu.dir.parent.glob("*.fmu"))
    lib = f"binaries/linux64/{raising_fmu.id}"
    with zipfile.ZipFile(fmu) as z:
        inner = z.read(f"{lib}_pythonfmu.so")
    again = tmp_path / fmu.name
    again.write_bytes(fmu.read_bytes())
    install_shim(again)
    with zipfile.ZipFile(again) as z:
        names = z.namelist()
        assert z.read(f"{lib}_pythonfmu.so") == inner  # the original is never wrapped twice
    assert names.count(f"{lib}.so") == 1 and names.count(f"{lib}_pythonfmu.so") == 1


def test_no_compiler_is_a_clear_error(monkeypatch):
    from native.build_native import NativeBuildError, find_compiler

    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(NativeBuildError, match="no C compiler found .*/nonexistent/cc"):
        find_compiler()
