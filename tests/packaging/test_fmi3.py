"""golfrig's FMI 3.0 co-simulation FMUs (native/fmi3_fmu.py, and native/fmi3_pythonfmu3.py
where pythonfmu3 is installed; issue 24 item 3): built once per session from the session's
pythonfmu FMUs, valid for fmpy, the same interface as the FMI 2.0 FMUs, and the same swing
through golfrig's master."""

from __future__ import annotations

import importlib.util
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.verify.metrics import impact  # noqa: E402

T_END = 1.0  # s: the default swing's impact is at ~0.6 s
V_TOL = 1e-9  # m/s: issue 24's bound (the same C maths: equal to round-off)


@pytest.fixture(scope="session")
def all_fmi3(built_fmus, tmp_path_factory) -> dict[str, Path]:
    """Every FMI 3.0 FMU build_fmus makes here: the native pair, and the pythonfmu3 pair
    where pythonfmu3 is installed."""
    return build_fmus.build_fmi3_fmus(tmp_path_factory.mktemp("fmi3"), built_fmus)


@pytest.fixture(scope="session")
def fmi3_fmus(all_fmi3) -> dict[str, Path]:
    return {"plant": all_fmi3["plant_fmi3"], "controller": all_fmi3["controller_fmi3"]}


@pytest.fixture(scope="session")
def pythonfmu3_fmus(all_fmi3) -> dict[str, Path]:
    if "plant_pythonfmu3" not in all_fmi3:
        # installed (the test extra has it) but not built is a build failure, not a skip
        assert importlib.util.find_spec("pythonfmu3") is None, "pythonfmu3 is importable " \
            "but build_fmus built no FMI 3.0 pythonfmu FMUs"
        pytest.skip("pythonfmu3 is not installed (pip install pythonfmu3): the pythonfmu "
                    "FMUs are not built as FMI 3.0 here")
    return {"plant": all_fmi3["plant_pythonfmu3"],
            "controller": all_fmi3["controller_pythonfmu3"]}


def _md(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _vx_impact(data) -> float:
    k, w = impact(data[data["time"] > 0.1])
    d = data[data["time"] > 0.1]
    return float(d["v_head_x"][k] + w * (d["v_head_x"][k + 1] - d["v_head_x"][k]))


@pytest.mark.parametrize("kind", ["plant", "controller"])
@pytest.mark.parametrize("build", ["fmi3_fmus", "pythonfmu3_fmus"])
def test_fmi3_fmus_validate_with_the_fmi2_interface(request, built_fmus, build, kind):
    # fmpy validate accepts them (build_fmi3_fmus checked it too: re-checked on the file)
    from fmpy.validation import validate_fmu

    fmu = request.getfixturevalue(build)[kind]
    assert validate_fmu(str(fmu)) == []
    md3, md2 = _md(fmu), _md(built_fmus[kind])
    assert md3.get("fmiVersion") == "3.0" and md3.get("instantiationToken")
    # every FMI 2.0 variable, same value reference, causality, unit and start: a master
    # that looks variables up by name sees one interface (plus the independent time)
    v2 = {sv.get("name"): (sv.get("valueReference"), sv.get("causality"),
                           next(iter(sv)).get("unit"), next(iter(sv)).get("start"))
          for sv in md2.find("ModelVariables")}
    v3 = {v.get("name"): (v.get("valueReference"), v.get("causality"), v.get("unit"),
                          v.get("start")) for v in md3.find("ModelVariables")}
    assert v3.pop("time")[1] == "independent"
    for name, (vr, causality, unit, start) in v2.items():
        assert v3[name][:3] == (vr, causality, unit), name
        if start is not None and v3[name][3] not in ("true", "false"):
            assert float(v3[name][3]) == float(start), name


@pytest.mark.parametrize("build", ["fmi3_fmus", "pythonfmu3_fmus"])
def test_fmi3_swing_equals_the_fmi2_swing(request, built_fmus, build):
    # the same maths behind an FMI 3.0 API (the generated C, or the FMI 2.0 class behind
    # pythonfmu3): impact speed within 1e-9 m/s of the pythonfmu FMI 2.0 pair through the
    # same master (issue 24's acceptance bound)
    fmi3 = request.getfixturevalue(build)
    r2 = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=T_END)
    r3 = cosimulate(fmi3["plant"], fmi3["controller"], t_end=T_END)
    assert r2.error is None and r3.error is None, (r2.error, r3.error)
    assert abs(_vx_impact(r3.data) - _vx_impact(r2.data)) <= V_TOL
    assert np.max(np.abs(r3.data["theta"] - r2.data["theta"])) <= 1e-9  # rad, whole run


def test_fmi3_plant_passes_the_plant_contract(built_fmus, fmi3_fmus):
    # a vendor FMI 3.0 plant: the contract check with its probe passes, and it swings with
    # golfrig's FMI 2.0 controller (mixed versions) to the same impact speed
    from rigs.plants.check_plant import check_plant

    rep = check_plant(fmi3_fmus["plant"], probe=True)
    assert rep.ok, rep.format(show_info=False)
    r2 = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=T_END)
    mixed = cosimulate(fmi3_fmus["plant"], built_fmus["controller"], t_end=T_END)
    assert mixed.error is None, mixed.error
    assert abs(_vx_impact(mixed.data) - _vx_impact(r2.data)) <= V_TOL


def test_fmi3_refusal_reaches_the_fmi3_logger(fmi3_fmus, tmp_path):
    # a refused call is fmi3Error with the FMI 2.0 layer's message through the FMI 3.0
    # logger, and the time variable reads the communication point
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    fmu = fmi3_fmus["plant"]
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    messages = []
    slave = FMU3Slave(guid=md.guid, unzipDirectory=extract(fmu, str(tmp_path)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    slave.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg:
                      messages.append((status, msg.decode())))
    try:
        slave.enterInitializationMode(startTime=0.0, stopTime=1.0)
        slave.exitInitializationMode()
        slave.doStep(0.0, 1e-3)
        assert slave.getFloat64([vr["time"]]) == [pytest.approx(1e-3, abs=1e-15)]
        with pytest.raises(FMICallException) as exc:
            slave.doStep(1e-3, -1e-3)
        assert exc.value.status == 3
        assert any(s == 3 and "fmi2DoStep" in m for s, m in messages), messages
    finally:
        slave.freeInstance()
        slave.freeLibrary()


@pytest.mark.parametrize("build", ["fmi3_fmus", "pythonfmu3_fmus"])
def test_fmi3_fmu_state_replays_bit_for_bit(request, build, tmp_path):
    # canGetAndSetFMUState/canSerializeFMUState are declared: a saved (and a serialized and
    # restored) state replays the same step to the same outputs, bit for bit
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    fmu = request.getfixturevalue(build)["plant"]
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    out = [v.valueReference for v in md.modelVariables
           if v.causality == "output" and v.type == "Float64"]
    slave = FMU3Slave(guid=md.guid, unzipDirectory=extract(fmu, str(tmp_path)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    slave.instantiate()
    try:
        slave.setFloat64([vr["dtheta1_0"]], [0.4])
        slave.enterInitializationMode(startTime=0.0, stopTime=1.0)
        slave.exitInitializationMode()
        slave.setFloat64([vr["tau1"], vr["tau2"]], [5.0, 1.0])
        slave.doStep(0.0, 1e-3)
        state = slave.getFMUState()
        blob = slave.serializeFMUState(state)
        replays = []
        for restore in (None, state, slave.deserializeFMUState(blob)):
            if restore is not None:
                slave.setFMUState(restore)
            slave.doStep(1e-3, 1e-3)
            replays.append(slave.getFloat64(out))
        assert replays[0] == replays[1] == replays[2]
    finally:
        slave.terminate()
        slave.freeInstance()


def test_fmi3_plant_runs_in_a_plain_c_host(built_fmus, fmi3_fmus, fmu_slave, tmp_path):
    # no Python in the host process (native/fmi3_host.c, empty environment): the FMI 3.0
    # plant's trajectory under a held torque equals the pythonfmu FMI 2.0 plant's in fmpy
    # (the same generated maths; 1e-12: v_head's hypot may differ by an ulp)
    import subprocess

    from native.fmi3_fmu import compile_fmi3_host

    host = compile_fmi3_host(tmp_path / "fmi3_host")
    folder = tmp_path / "plant3"
    with zipfile.ZipFile(fmi3_fmus["plant"]) as z:
        z.extractall(folder)
    md = _md(fmi3_fmus["plant"])
    vr = {v.get("name"): v.get("valueReference") for v in md.find("ModelVariables")}
    names, n, h = ("theta1", "theta2", "dtheta1", "dtheta2", "v_head"), 200, 1e-3
    lib = folder / "binaries" / "x86_64-linux" / "GolfrigPlantNative3.so"
    proc = subprocess.run(
        [str(host), str(folder), str(lib), md.get("instantiationToken"), repr(h), str(n),
         f"{vr['tau1']},{vr['tau2']}", ",".join(vr[k] for k in names)],
        input="5.0,1.0\n" * n, capture_output=True, text=True, timeout=60, env={})
    assert proc.returncode == 0, proc.stderr
    rows = [list(map(float, line.split(","))) for line in proc.stdout.splitlines()[1:]]
    slave, vr2 = fmu_slave(built_fmus["plant"])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    for k in range(n):
        slave.setReal([vr2["tau1"], vr2["tau2"]], [5.0, 1.0])
        slave.doStep(k * h, h)
        ref = slave.getReal([vr2[x] for x in names])
        assert max(abs(a - b) for a, b in zip(rows[k][1:], ref)) <= 1e-12, k
