"""The plan travels with the FMUs: ``golfrig swing --ssp`` writes an SSP 1.0 package that
other SSP tools open and run (rigs/plants/ssp_export.py).

* the package is valid against the SSP 1.0 schemas (fmpy's XSDs: the ``.ssd`` and both
  ``.ssv``) and its parameter sets hold every parameter of the run, the planned E_margin
  round-trip exact;
* libcosim (``CosimExecution.from_ssp_file``: the package's connections, component
  parameter bindings, linear transformations and step annotation) runs it to the impact
  speed of golfrig's master in ``coupling="jacobi"`` (libcosim's timing) within 1e-9 m/s,
  for golfrig's plant and for the vendor plant ZenithArm through its mapping;
* fmpy's basic SSP runner (connectors start at 0, bindings passed by hand) runs it too, to
  within the effect of its zero start, and the parameter sets are what moves it there.

golfrig swing's own table is Gauss-Seidel (no input delay); a Jacobi tool differs from it
by the one-step delay (test_libcosim.py), not by anything in the package. OMSimulator runs
the same package Gauss-Seidel (test_omsimulator.py); docs/interop.md has every host.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd, read_ssv
from lxml import etree

from fmu_src.model.params import ControllerParams, controller_params
from rigs.cli.main import EXIT_REQUIREMENTS, main
from rigs.cosim.master import cosimulate
from rigs.cosim.results import read_csv
from rigs.plan.scenarios import fmu_parameters, paper_scenario, plan
from rigs.plants.libcosim import run_ssp
from rigs.plants.mapping import load_mapping
from rigs.plants.ssp_export import OMS_NS
from rigs.verify.metrics import impact

HERE = Path(__file__).resolve().parents[1]
ZENITH = HERE / "fixtures" / "vendor_plant" / "zenith_arm.ssd"
T_END, H = 2.0, 1e-3  # one swing [s], the macro step [s]


def _impact(t, theta, v) -> float:
    """Club-head speed [m/s] at theta's first upward zero after 0.1 s (interpolated)."""
    s = np.zeros(len(t), dtype=[("time", "f8"), ("theta", "f8"), ("v_head", "f8")])
    s["time"], s["theta"], s["v_head"] = t, theta, v
    s = s[s["time"] > 0.1]
    k, w = impact(s)
    return float(s["v_head"][k] + w * (s["v_head"][k + 1] - s["v_head"][k]))


def _libcosim(ssp, v_name="v_head"):
    """(impact speed, controller E_margin, model.m2) of libcosim running ``ssp``."""
    r = run_ssp(ssp, T_END, H, v_name=v_name, read=("E_margin", "model.m2"))
    return (_impact(r.time, r.theta, r.v), *r.values)


def _master(sc, fmus, plant, mapping=None):
    pp, cp = fmu_parameters(sc)
    if mapping is not None:
        pp = {}
    res = cosimulate(plant, fmus["controller"], t_end=T_END, h=H, plant_params=pp,
                     controller_params=cp, mapping=mapping, coupling="jacobi",
                     logging_on=False)
    assert res.error is None, res.error
    return _impact(res.data["time"], res.data["theta"], res.data["v_head"])


def _swing_ssp(capsys, built_fmus, tmp_path, *extra):
    """`golfrig swing --ssp` into ``tmp_path``: (package, metrics.json). ``capsys`` None:
    the output is captured here (for a module fixture, which cannot take capsys)."""
    import contextlib
    import io

    ssp, out = tmp_path / "run.ssp", tmp_path / "out"
    argv = [str(a) for a in ("swing", "--t-end", T_END, "--ssp", ssp, "--out", out,
                             "--fmu-dir", built_fmus["plant"].parent, "--quiet",
                             "--no-plots", *extra)]
    if capsys is None:
        o, e = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
            rc = main(argv)
        stdout, err = o.getvalue(), e.getvalue()
    else:
        rc = main(argv)
        stdout, err = capsys.readouterr()
    # the package is written whatever the swing's verdict (the heavy club fails its
    # shoulder range: exit 3, rigs.cli.main.EXIT_REQUIREMENTS)
    assert rc in (0, EXIT_REQUIREMENTS), err
    assert f"SSP package {ssp}" in stdout
    return ssp, json.loads((out / "metrics.json").read_text())


@pytest.fixture(scope="module")
def package(built_fmus, tmp_path_factory):
    """The default planned swing's package, made once for the tests that only read it (the
    planner is deterministic: each test made the same package): (package, metrics.json)."""
    return _swing_ssp(None, built_fmus, tmp_path_factory.mktemp("ssp_default"))


def _planned(meta) -> dict:
    """The plan parameters the run's planner found (rigs.plan.planner.plan_swing): every
    controller parameter in the run's plan (E_margin, dE_finish, omega, K_ef and, for the
    controlled backswing, K_e, theta_back, pre_posture_first)."""
    names = set(ControllerParams._fields)
    return {k: v for k, v in meta["plan"].items() if k in names}


def _ssv(ssp, comp) -> dict:
    with zipfile.ZipFile(ssp) as z:
        text = z.read(f"resources/{comp}.ssv")
    path = ssp.parent / f"{comp}.ssv"
    path.write_bytes(text)
    # fmpy gives the values as written (strings); every golfrig parameter is a number
    return {p.name: float(p.value) for p in read_ssv(str(path)).parameters}


def _schema(name):
    """One of SSP 1.0's normative schemas as shipped with fmpy (as in test_mapping.py)."""
    xsd = Path(fmpy.__file__).parent / "ssp" / "schema" / name
    return etree.XMLSchema(etree.parse(str(xsd)))


def _validate(ssp):
    """The package's ``.ssd`` and both ``.ssv`` files against the SSP 1.0 schemas; the
    ``.ssd`` tree."""
    with zipfile.ZipFile(ssp) as z:
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
        ssvs = [etree.fromstring(z.read(f"resources/{c}.ssv")) for c in ("plant", "controller")]
    schema = _schema("SystemStructureDescription.xsd")
    assert schema.validate(ssd), schema.error_log
    schema = _schema("SystemStructureParameterValues.xsd")
    for ssv in ssvs:
        assert schema.validate(ssv), schema.error_log
    return ssd


def test_package_validates_against_the_ssp_1_0_schemas(built_fmus, package):
    ssp, _ = package
    ssd = _validate(ssp)
    # the hosts' step annotations, all at the run's step: OpenModelica's fixed-step master
    # (what OMSimulator builds the system from), OSP's (libcosim) and golfrig's own
    fsm = ssd.findall(f".//{{{OMS_NS}}}FixedStepMaster")
    assert [(f.get("description"), float(f.get("stepSize"))) for f in fsm] == [("oms-ma", H)]
    osp = ssd.findall(".//{http://opensimulationplatform.com/SSP/OSPAnnotations}"
                      "FixedStepAlgorithm")
    assert [float(a.get("baseStepSize")) for a in osp] == [H]


def test_package_is_valid_and_carries_the_plan(built_fmus, package):
    ssp, meta = package
    ssd = read_ssd(str(ssp))  # validates against the SSP 1.0 schema fmpy ships
    assert [c.name for c in ssd.system.elements] == ["plant", "controller"]
    ctrl, plant = _ssv(ssp, "controller"), _ssv(ssp, "plant")
    assert ctrl["E_margin"] == meta["plan"]["E_margin"]  # the planned value, exact
    # the planned omega, not the FMU's default (E_margin may equal its default 1.0)
    assert ctrl["omega"] == meta["plan"]["omega"] != controller_params().omega
    sc = paper_scenario("planned", t_end=T_END)
    sc.pc = sc.pc._replace(**_planned(meta))
    pp, cp = fmu_parameters(sc)
    assert plant == pp and ctrl == cp  # every parameter of the run, nothing else


def test_libcosim_runs_the_package_to_golfrigs_jacobi_numbers(built_fmus, package):
    ssp, meta = package
    v, em, m2 = _libcosim(ssp)
    assert em == meta["plan"]["E_margin"] and m2 == 0.329  # the bindings were applied
    sc = paper_scenario("planned", t_end=T_END)
    sc.pc = sc.pc._replace(**_planned(meta))
    # the same FMUs with the same timing: only round-off may differ (measured ~6e-14)
    assert abs(v - _master(sc, built_fmus, built_fmus["plant"])) < 1e-9


def test_libcosim_runs_the_vendor_package_through_the_mapping(built_fmus, tmp_path, capsys):
    from conftest import _vendor_builder

    zen = _vendor_builder().build_vendor(tmp_path / "vendor", "zenith")
    ssp, meta = _swing_ssp(capsys, built_fmus, tmp_path, "--plant", zen, "--mapping",
                           ZENITH)
    with zipfile.ZipFile(ssp) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    assert 'endConnector="wrist.torque"' in ssd and 'factor="-1.0"' in ssd  # the mapping
    _validate(ssp)  # the transformations too
    v, em, m2 = _libcosim(ssp, v_name="head.speed")
    assert m2 == 0.855  # the controller's model is the mapping's heavy club
    sc = paper_scenario("planned", t_end=T_END, variant="heavy")
    sc.pc = sc.pc._replace(**_planned(meta))
    assert em == meta["plan"]["E_margin"]
    # the transformations are exact in both; the degree interface rounds the same way
    assert abs(v - _master(sc, built_fmus, zen, load_mapping(ZENITH))) < 1e-9


def test_fmpy_runs_the_package_within_its_zero_start(built_fmus, tmp_path, package):
    """fmpy's runner starts every connector at 0 (the controller sees a resting arm at step
    0, the plant gets no torque over it) and ignores the package's bindings: given them,
    it lands near golfrig's Jacobi swing; without them (E_margin = 1) far off."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import ParameterSet

    ssp, meta = package
    params = []
    for comp in ("plant", "controller"):
        with zipfile.ZipFile(ssp) as z:
            (tmp_path / f"{comp}.ssv").write_bytes(z.read(f"resources/{comp}.ssv"))
        for p in read_ssv(str(tmp_path / f"{comp}.ssv")).parameters:
            p.name = f"{comp}.{p.name}"
            params.append(p)

    def run(parameter_set):
        r = simulate_ssp(str(ssp), stop_time=T_END, step_size=H, parameter_set=parameter_set)
        # row j: time t_j, the controller's theta of the x_j it saw, the plant after the step
        return _impact(r["time"][1:], r["controller.theta"][1:], r["plant.v_head"][:-1])

    sc = paper_scenario("planned", t_end=T_END)
    sc.pc = sc.pc._replace(**_planned(meta))
    ref = _master(sc, built_fmus, built_fmus["plant"])
    with_plan = run(ParameterSet(parameters=params))
    without = run(None)
    # the zero start moves the impact speed by ~3e-2 m/s (measured 0.11 %: the slew-limited
    # allocation starts from a zero previous command, the law's own state); 0.3 % bounds it
    assert abs(with_plan - ref) < 3e-3 * ref
    assert abs(without - ref) > 10 * abs(with_plan - ref)  # the plan is what matters
    assert math.isfinite(without)


def test_ssp_option_errors(built_fmus, tmp_path, capsys):
    rc = main(["swing", "--plant", "hil", "--ssp", str(tmp_path / "x.ssp"), "--out",
               str(tmp_path / "o"), "--fmu-dir", str(built_fmus["plant"].parent)])
    assert rc == 2 and "--ssp" in capsys.readouterr().err  # a robot cannot be packaged
    rc = main(["swing", "--ssp", str(tmp_path), "--out", str(tmp_path / "o"), "--fmu-dir",
               str(built_fmus["plant"].parent)])
    assert rc == 2 and "is a folder" in capsys.readouterr().err


def test_libcosim_runs_the_package_to_the_swings_own_numbers(built_fmus, tmp_path, capsys):
    # issue 12: `golfrig swing --coupling jacobi --ssp` writes the package of the very run
    # it makes; an SSP tool (libcosim) steps all FMUs side by side, as that run does
    # --uncertainty none: any plan will do (the robust search's corners of a jacobi run go
    # through the delayed loop's Python steps, ~10 s)
    ssp, meta = _swing_ssp(capsys, built_fmus, tmp_path, "--coupling", "jacobi",
                           "--uncertainty", "none")
    d = read_csv(tmp_path / "out" / "swing.csv")
    v_swing = _impact(d["time"], d["theta"], d["v_head"])
    v, em, _ = _libcosim(ssp)
    assert em == meta["plan"]["E_margin"]
    # same FMUs, same coupling and timing: only round-off may differ (measured ~6e-14)
    assert abs(v - v_swing) < 1e-9


def test_build_writes_the_planned_package(built_fmus, tmp_path, capsys):
    # issue 12 item 4: `golfrig build --ssp` plans the default swing and packages it with the
    # FMUs: the same parameter sets as `golfrig swing --ssp` of that scenario
    ssp = tmp_path / "build.ssp"
    rc = main(["build", "--out", str(built_fmus["plant"].parent), "--ssp", str(ssp)])
    capsys.readouterr()
    assert rc == 0 and ssp.is_file()
    # the planner is deterministic: planning the scenario again gives the package's plan
    sc = plan(paper_scenario("planned"), log=lambda *_: None)
    ctrl = _ssv(ssp, "controller")
    pp, cp = fmu_parameters(sc)
    assert _ssv(ssp, "plant") == pp and ctrl == cp  # every parameter of the planned run
    assert ctrl["omega"] != controller_params().omega  # planned, not the FMU's default
