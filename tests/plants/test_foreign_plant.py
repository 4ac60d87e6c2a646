"""A second foreign plant, ZenithArm: golfrig's heavy club, the arm angle from the horizontal
(a 90 deg offset), a clockwise wrist, N.m, applied-torque outputs and other names
(tests/fixtures/vendor_plant, built by build_vendor.py with other interface constants).

* ``check-plant --probe`` with the correct mapping (which binds golfrig's heavy parameters)
  passes; each single mapping mistake is named with its fix; without a reference the probe
  estimates the variant;
* ``--write-mapping`` drafts a mapping that passes unchanged (ZenithArm and AcmeArm);
* ``golfrig swing`` checks the plant first: each mistake exits 1 before co-simulating; the
  correct mapping's golfrig parameters reach the controller's model and the run matches
  golfrig's own heavy club; the links are printed and written to metrics.json.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
from conftest import run_main

from fmu_src.model.params import plant_params
from rigs.cli.main import EXIT_REQUIREMENTS
from rigs.plants.check_plant import check_plant
from rigs.plants.mapping import load_mapping

HERE = Path(__file__).resolve().parents[1]
ZENITH = HERE / "fixtures" / "vendor_plant" / "zenith_arm.ssd"
DEG = math.pi / 180.0


@pytest.fixture(scope="session")
def zenith(tmp_path_factory):
    from conftest import _vendor_builder

    return _vendor_builder().build_vendor(tmp_path_factory.getbasetemp() / "vendor_fmus",
                                          "zenith")




_TEXT = ZENITH.read_text()


def _mutate(old, new):
    assert _TEXT.count(old) == 1, old  # the fixture still has the line the mistake edits
    return _TEXT.replace(old, new)


#: name -> (mapping text with one mistake, signal named, words of the message, of the fix)
MISTAKES = {
    "wrist sign": (
        _mutate('<ssc:LinearTransformation factor="-1"/></ssd:Connection>\n      '
                '<ssd:Connection startElement="plant" startConnector="arm.angle"',
                '<ssc:LinearTransformation factor="1"/></ssd:Connection>\n      '
                '<ssd:Connection startElement="plant" startConnector="arm.angle"'),
        "tau2", "sign flip", "negate the factor of the tau2 connection (mapping line 102): -1"),
    "angle sign": (
        _mutate('endConnector="theta2" suppressUnitConversion="true">\n        '
                '<ssc:LinearTransformation factor="-0.017453292519943295"/>',
                'endConnector="theta2" suppressUnitConversion="true">\n        '
                '<ssc:LinearTransformation factor="0.017453292519943295"/>'),
        "theta2", "sign flip", "negate the factor of the theta2 connection"),
    "missing offset": (
        _mutate('\n            offset="1.5707963267948966"/>', '/>'),
        "theta1", "measured from the horizontal", "set the offset of the theta1 connection "
        "to 1.5708"),
    "torque factor": (
        _mutate('endConnector="arm.torque"\n          suppressUnitConversion="true"/>',
                'endConnector="arm.torque"\n          suppressUnitConversion="true">'
                '<ssc:LinearTransformation factor="0.001"/></ssd:Connection>'),
        "tau1", "0.001 x golfrig's", "set the factor of the tau1 connection (mapping line "
        "100) to 1"),
    "missing start push": (
        _mutate('<ssv:Parameter name="start.arm_rate">\n                    <ssv:Real '
                'value="-0.5729577951308232" unit="deg/s"/></ssv:Parameter>', ''),
        "dtheta1", "missing start push", "bind the FMU's parameter 'start.arm_rate' = "
        "-0.5729577951308232"),
    "nonexistent variable": (
        _TEXT.replace('"arm.angle"', '"arm.angel"'),
        "theta1", "names 'arm.angel'", "found 'arm.angle' [deg]? map it with factor 0.0174533"),
}


def _no_reference():
    """The correct mapping without its golfrig parameters (a user who binds none)."""
    a = _TEXT.index("    <ssd:ParameterBindings>\n      <ssd:ParameterBinding>")
    b = _TEXT.index("    </ssd:ParameterBindings>\n    <ssd:Elements>")
    text = _TEXT[:a] + _TEXT[b + len("    </ssd:ParameterBindings>\n"):]
    names = "m1|lc1|I1|m2|lc2|I2|d1|d2|sigma"
    text = re.sub(rf'      <ssd:Connection startConnector="({names})".*?(/>|</ssd:Connection>)'
                  r'\n', "", text, flags=re.S)
    return re.sub(rf'      <ssd:Connector name="({names})" kind="parameter">.*\n', "", text)


def _write(tmp_path, name, text):
    path = tmp_path / f"{name.replace(' ', '_')}.ssd"
    path.write_text(text)
    return path


# ----------------------------------------------------------------------- check-plant

def test_zenith_mapping_carries_golfrigs_heavy_parameters():
    m = load_mapping(ZENITH)
    heavy = plant_params(variant="heavy")
    assert plant_params(**m.model) == heavy  # the bound set is exactly the heavy club
    # sigma [rad] reaches the vendor's stop.sigma_deg [deg] through the connection's factor
    assert m.parameters["stop.sigma_deg"] == pytest.approx(6.0, rel=1e-15)


def test_correct_mapping_of_the_heavy_plant_passes_the_probe(zenith):
    rep = check_plant(zenith, ZENITH, probe=True)
    assert rep.of("error") == [] and rep.of("warning") == [], rep.format()
    # same equations, RK4 at 0.25 ms vs 1 ms over 0.1 s: the ratios agree far below 1e-6
    assert all(abs(r - 1.0) < 1e-6 for r in rep.probe["ratios"].values()), rep.probe
    assert rep.probe["reference"]["m1"] == 6.98  # compared with the mapping's heavy club
    # the applied-torque outputs read the pulse (same double, one sign flip)
    assert rep.probe["applied"] == {"tau1_applied": 1.0, "tau2_applied": 1.0}


@pytest.mark.parametrize("mistake", list(MISTAKES))
def test_each_mistake_is_named_with_its_fix(zenith, tmp_path, mistake):
    text, signal, message, fix = MISTAKES[mistake]
    rep = check_plant(zenith, _write(tmp_path, mistake, text), probe=True)
    errors = rep.of("error")
    assert errors and {f.signal for f in errors} == {signal}, rep.format()
    assert any(message in f.message for f in errors), rep.format()
    assert any(fix in f.fix for f in errors), rep.format()


def test_without_a_reference_the_probe_estimates_the_heavy_club(zenith, tmp_path):
    path = _write(tmp_path, "noref", _no_reference())
    rep = check_plant(zenith, path, probe=True)
    assert rep.of("error") == [], rep.format()  # an estimate, not a contract violation
    (w,) = rep.of("warning")
    assert w.signal == "parameters" and "match golfrig's heavy club" in w.message
    assert "m1 = 6.98" in w.message and "--variant heavy" in w.fix
    assert rep.probe["estimated_variant"] == "heavy"
    # told it is the light club, the same plant is an error; told heavy, it is clean
    light = check_plant(zenith, path, probe=True, reference=plant_params())
    assert [f.signal for f in light.of("error")] == ["parameters"], light.format()
    heavy = check_plant(zenith, path, probe=True, reference=plant_params(variant="heavy"))
    assert heavy.of("error") == [] and heavy.of("warning") == [], heavy.format()


def test_check_plant_command_takes_the_reference(zenith, tmp_path, capsys):
    path = _write(tmp_path, "noref", _no_reference())
    rc, out, _ = run_main(capsys, "check-plant", zenith, "--mapping", path, "--probe",
                           "--variant", "light")
    assert rc == 1 and "do not match --variant light" in out
    rc, out, _ = run_main(capsys, "check-plant", zenith, "--mapping", path, "--probe",
                           "--variant", "heavy")
    assert rc == 0, out
    rc, out, _ = run_main(capsys, "check-plant", zenith, "--mapping", path, "--probe",
                           "--variant", "heavy", "--param", "m2=0.5")
    assert rc == 1 and "--param m2=0.5" in out  # a wrong club mass is not this plant
    rc, _, err = run_main(capsys, "check-plant", zenith, "--param", "m2=-1")
    assert rc == 2 and "m2" in err  # out of range: a usage error naming it


@pytest.mark.parametrize("plant", ["zenith", "acme"])
def test_draft_mapping_passes_unchanged(zenith, vendor, tmp_path, capsys, plant):
    fmu = zenith if plant == "zenith" else vendor[2]
    draft = tmp_path / "draft.ssd"
    rc, out, _ = run_main(capsys, "check-plant", fmu, "--write-mapping", draft)
    assert rc == 0, out
    rep = check_plant(fmu, draft, probe=True)  # the written file, read back
    assert rep.of("error") == [] and rep.of("warning") == [], rep.format()
    m = load_mapping(draft)
    assert m.outputs["theta2"].scale == pytest.approx(-DEG, rel=1e-15)  # clockwise wrist
    assert m.outputs["tau_st"].scale == -1.0   # the stop torque follows the wrist
    assert m.outputs["v_head"].name == "head.speed"
    assert m.outputs["tau_st"].name.startswith("wrist.stop_torque")
    if plant == "zenith":
        assert m.outputs["theta1"].offset == pytest.approx(math.pi / 2, abs=1e-12)
        assert m.parameters["start.arm_rate"] == pytest.approx(-0.01 / DEG, rel=1e-12)
        assert plant_params(**m.model) == plant_params(variant="heavy")  # estimated, bound
        assert m.outputs["tau2_applied"].scale == -1.0  # from the probe's pulse
    else:
        assert m.outputs["theta1"].offset == pytest.approx(-math.pi, abs=1e-12)
        assert m.inputs["tau1"].scale == pytest.approx(1e-3, rel=1e-15)  # kN.m
        assert m.model == {}  # the light club: nothing to bind


# ----------------------------------------------------------------------- golfrig swing

def _swing(capsys, built_fmus, tmp_path, zenith, mapping, *extra, quiet=True):
    out = tmp_path / "out"
    rc, stdout, err = run_main(capsys, "swing", "--plant", zenith, "--mapping", mapping,
                                "--out", out, "--fmu-dir", built_fmus["plant"].parent,
                                *(("--quiet",) if quiet else ()), "--no-plots", *extra)
    return rc, stdout, err, out


@pytest.mark.parametrize("mistake", list(MISTAKES) + ["forgotten --variant heavy"])
def test_swing_refuses_each_mistake_before_cosimulating(zenith, built_fmus, tmp_path, capsys,
                                                        mistake):
    if mistake in MISTAKES:
        text, signal, message, _ = MISTAKES[mistake]
    else:
        text, signal, message = _no_reference(), "parameters", "match golfrig's heavy club"
    path = _write(tmp_path, mistake, text)
    # not --quiet: the planner's line (INFO, on stderr) would show had it planned
    rc, stdout, err, out = _swing(capsys, built_fmus, tmp_path, zenith, path, quiet=False)
    assert rc == 1, (stdout, err)
    assert f"ERROR   {signal}: " in err and message in err, err
    assert "nothing was co-simulated" in err
    assert not (out / "swing.csv").exists()  # stopped before the co-simulation
    assert "planner:" not in stdout + err  # nor planned (its line goes to stderr's log)


def test_swing_on_the_heavy_vendor_plant_uses_its_parameters(zenith, built_fmus, tmp_path,
                                                             capsys):
    # --uncertainty none in both swings: one plan of the ladders on the same model serves
    # the comparison of the two plants (two robust heavy-club searches cost ~5 s)
    rc, stdout, err, out = _swing(capsys, built_fmus, tmp_path, zenith, ZENITH,
                                  "--show-mapping", "--uncertainty", "none")
    # the heavy club fails only its shoulder range (docs/model.md): exit 3, a verdict
    assert rc in (0, EXIT_REQUIREMENTS), err
    assert "controller's model takes the golfrig parameters of the mapping: m1 = 6.98" in stdout
    assert "theta1       <- arm.angle" in stdout and "+ 1.5708" in stdout  # --show-mapping
    assert "peak |tau1|,|tau2| applied by the plant" in stdout
    meta = json.loads((out / "metrics.json").read_text())
    assert meta["model"]["m1"] == 6.98  # the controller's model is the heavy club
    assert meta["plant_links"]["links"]["theta2"]["vendor"] == "wrist.angle"
    assert meta["plant_links"]["check"]["errors"] == 0
    rc, _, err = run_main(capsys, "swing", "--variant", "heavy", "--out", tmp_path / "own",
                           "--fmu-dir", built_fmus["plant"].parent, "--quiet", "--no-plots",
                           "--uncertainty", "none")
    # the heavy club fails only its shoulder range (docs/model.md): exit 3, a verdict
    assert rc in (0, EXIT_REQUIREMENTS), err
    own = json.loads((tmp_path / "own" / "metrics.json").read_text())
    # same equations; golfrig's plant takes 1 ms RK4 steps, the vendor 0.25 ms: ~1e-6 m/s
    assert meta["metrics"]["v_impact"] == pytest.approx(own["metrics"]["v_impact"], abs=1e-4)
    assert meta["plan"]["E_margin"] == pytest.approx(own["plan"]["E_margin"], rel=1e-12)


def test_swing_no_check_runs_a_failing_mapping(zenith, built_fmus, tmp_path, capsys):
    path = _write(tmp_path, "flip", MISTAKES["wrist sign"][0])
    rc, stdout, err, out = _swing(capsys, built_fmus, tmp_path, zenith, path, "--no-check",
                                  "--uncertainty", "none")  # any plan: the check is asked
    assert "--no-check" in stdout and "ERROR" not in err
    assert (out / "swing.csv").is_file()  # it co-simulated (and swung wrongly)
    meta = json.loads((out / "metrics.json").read_text())
    assert meta["plant_links"]["check"] == "skipped (--no-check)"


def test_probe_names_the_parameter_that_disagrees(zenith, tmp_path):
    """A plant that matches neither variant: ZenithArm with its club's centre of mass at
    0.5 m (heavy club: 0.447 m), bound directly on the FMU; compared with the heavy club
    the probe finds the one parameter that explains the responses."""
    old = '<ssv:Parameter name="start.arm_rate">'
    text = _no_reference().replace(old, '<ssv:Parameter name="club.com"><ssv:Real '
                                   'value="0.5"/></ssv:Parameter>\n' + old, 1)
    path = _write(tmp_path, "lc2", text)
    rep = check_plant(zenith, path, probe=True, reference=plant_params(variant="heavy"))
    (err,) = rep.of("error")
    assert err.signal == "parameters" and "lc2 = 0.5 (not 0.447)" in err.message, rep.format()
    # the golden-section search ends well inside the 5 % ratio tolerance: 1e-4 relative
    assert rep.probe["estimated"]["lc2"] == pytest.approx(0.5, rel=1e-4)


def test_write_mapping_to_an_unwritable_place_is_a_usage_error(zenith, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc, _, err = run_main(capsys, "check-plant", zenith, "--write-mapping",
                           blocker / "draft.ssd")
    assert rc == 2 and "--write-mapping" in err  # checked before the probe, no traceback
