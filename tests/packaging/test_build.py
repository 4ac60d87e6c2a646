"""The built FMUs through fmpy: modelDescription, ``fmpy validate``, hashes, staleness,
refusal of bad input, and FMU-state replay. Fixtures ``built_fmus``/``plain_fmus``/
``fmu_slave`` are in ``conftest.py``."""

from __future__ import annotations

import ast
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import fmi2Discard, fmi2Error, fmi2OK

import build_fmus
from fmu_src.model.params import BY_NAME, CONTROLLER_TABLE, PLANT_SETUP_TABLE, PLANT_TABLE
from fmu_src.model.signals import CONTROLLER_INPUTS, MODEL_PREFIX

STATE = ("theta1", "theta2", "dtheta1", "dtheta2")
TABLES = {"plant": [("", PLANT_TABLE), ("", PLANT_SETUP_TABLE)],
          "controller": [("", CONTROLLER_TABLE), (MODEL_PREFIX, PLANT_TABLE)]}


def _status(call, *args):
    """fmi2 status of an fmpy call (fmpy raises for anything but OK/warning)."""
    try:
        call(*args)
    except Exception as exc:  # FMICallException carries the status
        return getattr(exc, "status", fmi2Error)
    return fmi2OK


def _start(slave, t0=0.0, **params):
    slave, vr = slave
    slave.setupExperiment(startTime=t0)
    slave.enterInitializationMode()
    if params:
        slave.setReal([vr[n] for n in params], list(params.values()))
    slave.exitInitializationMode()
    return slave, vr


# ----------------------------------------------------------------------------- description
@pytest.mark.parametrize("name", ["plant", "controller"])
def test_model_description_units_bounds_dependencies(built_fmus, name):
    md = read_model_description(str(built_fmus[name]))
    units = {u.name: u for u in md.unitDefinitions}
    rows = {prefix + r.name: r for prefix, table in TABLES[name] for r in table}
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit in units, v.name
            assert v.description.endswith(f"[{v.unit}]"), v.name
        if v.causality == "parameter":
            r = rows[v.name]
            # bounds and start written with repr: exact round trip (0 tolerance)
            assert (float(v.min), float(v.max), float(v.start)) == (r.min, r.max, r.default)
    assert {v.name for v in md.modelVariables if v.causality == "parameter"} == set(rows)
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    for out in md.outputs:
        deps = {d.name for d in out.dependencies}
        # plant: state-only outputs; controller: direct feedthrough of its four inputs
        assert deps == (set() if name == "plant" else {i.name for i in CONTROLLER_INPUTS})
    assert len(inputs) == (2 if name == "plant" else 4)
    initial = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert set(initial) == {o.variable.name for o in md.outputs}
    if name == "plant":
        # the measured angle: the start angle as the encoder reads it
        assert initial["theta1"] == {"theta1_0", "encoder_counts"}
        assert initial["tau1_applied"] == set()
    else:
        assert initial["theta"] == {"theta1", "theta2", "dtheta1", "dtheta2",
                                    "model.l1", "model.l2"}
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    ex = md.defaultExperiment
    assert (ex.startTime, ex.stopTime, ex.stepSize) == ("0.0", "6.0", "0.001")


def test_si_base_units():
    # a few decompositions checked by hand: N.m.s/rad = kg m2 s-1 rad-1, etc.
    assert build_fmus.base_unit("N.m.s/rad") == {"kg": 1, "m": 2, "s": -1, "rad": -1}
    assert build_fmus.base_unit("N.m.s2/rad3") == {"kg": 1, "m": 2, "rad": -3}
    assert build_fmus.base_unit("rad2/s2") == {"rad": 2, "s": -2}
    assert build_fmus.base_unit("1/s2") == {"s": -2}
    assert build_fmus.base_unit("1") == {}
    with pytest.raises(build_fmus.BuildError, match="furlong"):
        build_fmus.base_unit("furlong/s")
    for row in BY_NAME.values():  # every unit of the table decomposes
        build_fmus.base_unit(row.unit)


@pytest.mark.parametrize("name", ["plant", "controller"])
def test_fmpy_validate_has_no_messages(built_fmus, plain_fmus, name):
    for fmus in (built_fmus, plain_fmus):
        assert build_fmus.validate(fmus[name]) == []
    fmpy_cli = Path(sys.executable).with_name("fmpy")
    run = subprocess.run([str(fmpy_cli), "validate", str(built_fmus[name])],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "No problems found.", run.stdout


def test_cli_help():
    run = subprocess.run([sys.executable, str(build_fmus.ROOT / "build_fmus.py"), "--help"],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "--crosscheck" in run.stdout and "--force" in run.stdout


# ----------------------------------------------------------------------------- one interpreter
def test_glue_loads_every_fmu_src_module_the_scripts_use():
    from fmu_src.runtime import fmi_glue

    for script, _ in build_fmus.FMUS.values():
        tree = ast.parse(script.read_text())
        imports = [n for n in tree.body if isinstance(n, ast.ImportFrom)
                   and (n.module or "").startswith("fmu_src.")]
        # `from fmu_src.runtime import fmi_glue` names a module; `from fmu_src.model.params
        # import X` names the module fmu_src.model.params
        used = {f"{n.module}.{a.name}" if f"{n.module}.{a.name}" in sys.modules else n.module
                for n in imports for a in n.names}
        # the script imports the glue at its top, and the glue loads every other fmu_src
        # module the script uses while this FMU's files are still there
        assert "fmu_src.runtime.fmi_glue" in used, script.name
        assert used - {"fmu_src.runtime.fmi_glue"} <= set(fmi_glue.FMU_MODULES), (script.name,
                                                                                  used)


@pytest.mark.parametrize("order", [("plant", "controller"), ("controller", "plant")])
def test_fmpy_simulates_both_fmus_in_one_clean_process(built_fmus, tmp_path, order):
    """Outside the project (no fmu_src on sys.path) fmpy extracts, runs and deletes each FMU
    in turn; the second must still find every fmu_src module it needs."""
    code = ("import sys; from fmpy import simulate_fmu\n"
            "for f in sys.argv[1:]:\n"
            "    r = simulate_fmu(f, stop_time=0.2)\n"
            "    print(len(r))\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run([sys.executable, "-c", code, *(str(built_fmus[n]) for n in order)],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["201", "201"]  # 0.2 s at the DefaultExperiment step 1 ms


# ----------------------------------------------------------------------------- hashes
def _replace_entry(fmu: Path, entry: str, data: bytes) -> None:
    tmp = fmu.with_suffix(".new")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w") as dst:
        for item in src.infolist():
            if item.filename != entry:
                dst.writestr(item, src.read(item.filename))
        dst.writestr(entry, data)
    tmp.replace(fmu)


def test_both_fmus_record_the_current_fmu_src_hash(built_fmus):
    h = build_fmus.source_hash()
    assert build_fmus.check_hashes(built_fmus) == h
    for fmu in built_fmus.values():
        assert build_fmus.recorded_hash(fmu) == h
        assert read_model_description(str(fmu)).version.endswith(h[:12])


def test_hash_mismatch_fails_loudly(built_fmus, tmp_path):
    fmus = {n: Path(shutil.copy(p, tmp_path / p.name)) for n, p in built_fmus.items()}
    ctrl = fmus["controller"]
    with zipfile.ZipFile(ctrl) as z:
        params = z.read("resources/fmu_src/model/params.py")
    # a controller bundling another fmu_src, consistently recorded: the pair must fail
    _replace_entry(ctrl, "resources/fmu_src/model/params.py", params + b"\n# another version\n")
    _replace_entry(ctrl, build_fmus.HASH_ENTRY, (build_fmus.bundled_hash(ctrl) + "\n").encode())
    with pytest.raises(build_fmus.HashMismatchError, match="different fmu_src"):
        build_fmus.check_hashes(fmus)
    # a recorded hash that does not match the bundled files fails on its own
    _replace_entry(ctrl, build_fmus.HASH_ENTRY, b"0" * 64 + b"\n")
    with pytest.raises(build_fmus.HashMismatchError, match="records"):
        build_fmus.check_hashes({"controller": ctrl})


def test_build_fails_loudly_on_an_up_to_date_but_altered_fmu(built_fmus, tmp_path):
    fmus = {n: Path(shutil.copy(p, tmp_path / p.name)) for n, p in built_fmus.items()}
    with zipfile.ZipFile(fmus["plant"]) as z:
        stops = z.read("resources/fmu_src/model/stops.py")
    # same recorded hash and newer than every source: not stale, so build() reuses it ...
    _replace_entry(fmus["plant"], "resources/fmu_src/model/stops.py", stops + b"\n# altered\n")
    with pytest.raises(build_fmus.HashMismatchError, match="GolfrigPlant"):
        build_fmus.build(tmp_path)  # ... and must refuse the pair


def test_staleness(built_fmus, tmp_path):
    fmu = built_fmus["plant"]
    h = build_fmus.source_hash()
    shimmed = build_fmus.is_shimmed(fmu)
    assert not build_fmus.is_stale(fmu, build_fmus.sources("plant"), h, shimmed)
    assert build_fmus.is_stale(tmp_path / "missing.fmu", [], h)
    assert build_fmus.is_stale(fmu, [], "f" * 64)          # another fmu_src
    assert build_fmus.is_stale(fmu, [], h, not shimmed)    # built with/without the shim
    newer = tmp_path / "newer.py"
    newer.write_text("# touched after the build\n")
    os.utime(newer, (fmu.stat().st_mtime + 10.0,) * 2)
    assert build_fmus.is_stale(fmu, [newer], h)


# ----------------------------------------------------------------------------- bad input
BAD_SETS = [  # variable, value, words every refusal message must contain
    ("l1", -1.5, ["l1", "-1.5", "0.05", "5.0"]),
    ("tau1", math.nan, ["tau1", "nan", "inf"]),
    ("tau2", math.inf, ["tau2", "inf"]),
    ("theta1", 3.0, ["theta1", "output"]),
    ("theta1_0", 1.0, ["theta1_0", "fixed"]),
]


@pytest.mark.parametrize("kind", ["built_fmus", "plain_fmus"])
@pytest.mark.parametrize("name, value, words", BAD_SETS)
def test_bad_set_refused_and_never_used(request, fmu_slave, kind, name, value, words):
    """With or without the shim: the set or the next step fails, with a message naming
    variable, value and range, and the model never sees the bad value."""
    fmu = request.getfixturevalue(kind)["plant"]
    log = []
    bad, vr = _start(fmu_slave(fmu, log), dtheta1_0=0.4)
    twin, _ = _start(fmu_slave(fmu), dtheta1_0=0.4)
    h = 1e-3
    for s in (bad, twin):
        s.setReal([vr["tau1"], vr["tau2"]], [4.0, 1.0])
        s.doStep(0.0, h)
    log.clear()
    set_status = _status(bad.setReal, [vr[name]], [value])
    errors = [m for st, m in log if st >= fmi2Error]
    if set_status >= fmi2Error:  # refused at once (shim); FMI 2.0: stop using the instance
        assert any(all(w in m for w in words) for m in errors), errors
        return
    assert set_status == fmi2OK and _status(bad.doStep, h, h) == fmi2Discard
    errors = [m for st, m in log if st >= fmi2Error]
    assert any(all(w in m for w in words) for m in errors), errors
    assert _status(bad.doStep, h, h) == fmi2OK  # refused once, then the old values
    twin.doStep(h, h)
    names = [vr[n] for n in STATE + ("tau1_applied", "tau2_applied")]
    assert bad.getReal(names) == twin.getReal(names)  # bit-identical to the clean twin


@pytest.mark.parametrize("kind", ["built_fmus", "plain_fmus"])
@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan])
def test_bad_step_size_refused(request, fmu_slave, kind, h):
    log = []
    slave, vr = _start(fmu_slave(request.getfixturevalue(kind)["plant"], log), dtheta1_0=0.4)
    before = slave.getReal([vr[n] for n in STATE])
    status = _status(slave.doStep, 0.0, h)
    assert status in (fmi2Discard, fmi2Error)
    errors = [m for st, m in log if st >= fmi2Error]
    assert any(f"{h:g}" in m or repr(h) in m for m in errors), errors
    if status == fmi2Discard:  # the step was refused, the instance stays usable
        assert slave.getReal([vr[n] for n in STATE]) == before  # state unchanged (exact)
        assert _status(slave.doStep, 0.0, 1e-3) == fmi2OK


def test_plain_pythonfmu_statuses(plain_fmus, fmu_slave):
    """The status table of fmu_src.runtime.fmi_glue's docstring, through plain pythonfmu."""
    log = []
    p, vp = _start(fmu_slave(plain_fmus["plant"], log))
    assert _status(p.setReal, [vp["l1"]], [-1.5]) == fmi2OK    # refused, not raised
    assert log[-1][0] == fmi2Error and "[0.05, 5.0]" in log[-1][1]
    assert _status(p.doStep, 0.0, 1e-3) == fmi2Discard          # ... then reported
    assert _status(p.doStep, 0.0, -1e-3) == fmi2Discard
    assert _status(p.doStep, 0.0, 1e-3) == fmi2OK               # still usable
    c, vc = _start(fmu_slave(plain_fmus["controller"], log),
                   **{"model.I2": 1e-6, "model.lc2": 0.4, "model.m2": 2.0,  # a1 < 0 (R11)
                      "mode": 0.0})  # literal: (22) divides by a1; planned mode allocates
    c.setReal([vc["theta1"], vc["dtheta2"]], [-1.0, 30.0])
    log.clear()
    tau = c.getReal([vc["tau1"]])
    assert math.isnan(tau[0]) and "ModelError" in log[-1][1] and log[-1][0] == fmi2Error
    assert _status(c.doStep, 0.0, 1e-3) == fmi2Discard
    assert "ModelError" in log[-1][1]


# ----------------------------------------------------------------------------- FMU state
def _loop(plant, ctrl, k0, n, h=1e-3):
    (p, vp), (c, vc) = plant, ctrl
    y_ref, u_ref = [vp[s] for s in STATE], [vc["tau1"], vc["tau2"]]
    c_in, p_in = [vc[s] for s in STATE], [vp["tau1"], vp["tau2"]]
    rows = []
    for k in range(k0, k0 + n):  # Gauss-Seidel: y_k -> controller -> u_k -> plant
        y = p.getReal(y_ref)
        c.setReal(c_in, y)
        u = c.getReal(u_ref)
        p.setReal(p_in, u)
        p.doStep(k * h, h)
        c.doStep(k * h, h)
        rows.append(y + u)
    return rows


@pytest.mark.parametrize("serialize", [False, True])
def test_fmu_state_replay_is_bit_identical(built_fmus, fmu_slave, serialize):
    plant = _start(fmu_slave(built_fmus["plant"]))
    ctrl = _start(fmu_slave(built_fmus["controller"]))
    _loop(plant, ctrl, 0, 700)  # mid-swing
    states = [s.getFMUstate() for s, _ in (plant, ctrl)]
    if serialize:
        blobs = [s.serializeFMUstate(st) for (s, _), st in zip((plant, ctrl), states)]
    first = _loop(plant, ctrl, 700, 300)
    plant[0].setReal([plant[1]["m2"]], [0.9])  # disturb a parameter after the save
    if serialize:
        states = [s.deSerializeFMUstate(b) for (s, _), b in zip((plant, ctrl), blobs)]
    for (s, _), st in zip((plant, ctrl), states):
        s.setFMUstate(st)
    replay = _loop(plant, ctrl, 700, 300)
    diff = max(abs(a - b) for ra, rb in zip(first, replay) for a, b in zip(ra, rb))
    assert diff == 0.0  # bit-identical: every parameter, input and the state were restored
