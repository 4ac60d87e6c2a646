"""The plant contract (rigs.plants.contract) and the checker (rigs.plants.check_plant) on real FMUs.

The foreign plant is the C "vendor" arm AcmeArm (tests/fixtures/vendor_plant), built with
gcc; golfrig's own plant comes from the session fixture ``built_fmus``. The expected
suggestions follow from the vendor's documented conventions (arm_model.h), not from a run.
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fmu_src.model import signals
from fmu_src.model.params import plant_setup
from rigs.cli.check_plant import register_cli
from rigs.plants import contract
from rigs.plants.check_plant import PlantFileError, check_plant
from rigs.plants.mapping import MappingError

HERE = Path(__file__).resolve().parents[1]
ROOT = HERE.parent
FIX = HERE / "fixtures" / "vendor_plant"
ACME, ACME_UNITS, ACME_FLIPPED = (FIX / "acme_arm.ssd", FIX / "acme_arm_units.ssd",
                                  FIX / "acme_arm_flipped.ssd")
DEG = math.pi / 180.0


# ----------------------------------------------------------------------- the contract

def test_plant_contract_is_fmu_src_signals():
    sigs = {s.name: s for s in signals.PLANT_INPUTS + signals.PLANT_OUTPUTS}
    assert [s.name for s in contract.PLANT] == list(sigs)
    for s in contract.PLANT:
        assert (s.type, s.unit, s.description) == (sigs[s.name].type, sigs[s.name].unit,
                                                   sigs[s.name].description)
        assert s.variability == ("continuous" if s.type == "Real" else "discrete")
    connected = {name for end in signals.CONNECTIONS for fmu, name in end if fmu == "plant"}
    assert {s.name for s in contract.PLANT if s.required} == connected
    assert {s.name for s in contract.required("plant", "input")} == {"tau1", "tau2"}


def test_controller_contract_mirrors_the_plant():
    plant_out = {(s.name, s.unit, s.type) for s in contract.required("plant", "output")}
    plant_in = {(s.name, s.unit, s.type) for s in contract.required("plant", "input")}
    assert {(s.name, s.unit, s.type) for s in contract.required("controller", "input")} \
        == plant_out
    assert {(s.name, s.unit, s.type) for s in contract.required("controller", "output")} \
        == plant_in


def test_start_state_is_the_address_posture_with_the_push():
    setup = plant_setup()
    assert contract.START_STATE == {"theta1": setup.theta1_0, "theta2": setup.theta2_0,
                                    "dtheta1": setup.dtheta1_0, "dtheta2": setup.dtheta2_0}
    assert contract.START_STATE["theta1"] == 0.0 and contract.START_STATE["theta2"] == 0.0


def test_docs_carry_the_generated_tables():
    text = (ROOT / "docs" / "plant-contract.md").read_text()
    assert contract.render_markdown() in text, \
        "run: python -m rigs.plants.contract --write docs/plant-contract.md"


def test_unit_conversions():
    a, b = contract.conversion(contract.KNOWN_UNITS["deg"], contract.KNOWN_UNITS["rad"])
    assert (a, b) == (pytest.approx(DEG, rel=1e-16), 0.0)  # exact double of pi/180
    a, _ = contract.conversion(contract.KNOWN_UNITS["kN.m"], contract.KNOWN_UNITS["N.m"])
    assert a == 1000.0
    with pytest.raises(contract.UnitError, match="dimensions differ"):
        contract.conversion(contract.KNOWN_UNITS["rad/s"], contract.KNOWN_UNITS["rad"])


@given(st.sampled_from(sorted(contract.KNOWN_UNITS)), st.sampled_from(sorted(contract.KNOWN_UNITS)),
       st.floats(-1e6, 1e6, allow_nan=False))
def test_conversion_is_invertible(u, v, x):
    ua, ub = contract.KNOWN_UNITS[u], contract.KNOWN_UNITS[v]
    if contract.dimension(ua) != contract.dimension(ub):
        return
    a, b = contract.conversion(ua, ub)
    c, d = contract.conversion(ub, ua)
    # two roundings of values up to 1e6 * 1e3
    assert c * (a * x + b) + d == pytest.approx(x, rel=1e-12, abs=1e-9)


# ----------------------------------------------------------------------- the checker

#: contract signal -> (vendor variable, factor its unit needs), from arm_model.h
VENDOR_NAMES = {"tau1": ("drive.shoulder_torque_kNm", "0.001"),
                "tau2": ("drive.wrist_torque_Nm", None),
                "theta1": ("shoulder.angle_deg", "0.0174533"),
                "theta2": ("wrist.angle_deg", "0.0174533"),
                "dtheta1": ("shoulder.rate_degps", "0.0174533"),
                "dtheta2": ("wrist.rate_degps", "0.0174533")}


def test_checker_without_mapping_lists_every_problem(vendor):
    rep = check_plant(vendor[2], probe=True)
    errors = {f.signal: f for f in rep.of("error")}
    assert set(errors) == set(VENDOR_NAMES)  # each required signal, nothing else
    for name, (var, factor) in VENDOR_NAMES.items():
        fix = errors[name].fix
        assert f"found '{var}'" in fix, fix
        assert (f"factor {factor}" in fix) if factor else ("factor" not in fix), fix
    warned = {f.signal for f in rep.of("warning")}
    assert warned == {"drive.shoulder_torque_kNm", "drive.wrist_torque_Nm"}  # undriven
    assert any(f.signal == "probe" and "not run" in f.message for f in rep.of("info"))
    assert rep.exit_status() == 1


@pytest.mark.parametrize("version,mapping", [(2, ACME), (2, ACME_UNITS), (3, ACME)],
                         ids=["fmi2-explicit", "fmi2-units", "fmi3-explicit"])
def test_checker_with_mapping_is_clean(vendor, version, mapping):
    rep = check_plant(vendor[version], mapping, probe=True)
    assert rep.of("error") == [] and rep.of("warning") == [], rep.format()
    assert rep.exit_status(strict=True) == 0
    for name, value in rep.probe["start"].items():
        # the vendor starts in the address posture with golfrig's push, through degrees
        assert value == pytest.approx(contract.START_STATE[name], abs=1e-15)
    for key, r in rep.probe["ratios"].items():
        # same equations and RK4; golfrig's default plant takes one 1 ms substep where the
        # vendor takes four of 0.25 ms: over the 0.1 s probe that differs by ~1e-10
        assert r == pytest.approx(1.0, abs=1e-6), key


def test_checker_on_golfrigs_own_plant_is_clean(built_fmus):
    rep = check_plant(built_fmus["plant"], probe=True)
    assert rep.of("error") == [] and rep.of("warning") == [], rep.format()
    for key, r in rep.probe["ratios"].items():
        assert r == pytest.approx(1.0, abs=1e-12), key  # the same fmu_src code: round-off


def test_checker_probe_catches_a_flipped_sign(vendor):
    static = check_plant(vendor[2], ACME_FLIPPED)
    assert static.of("error") == []  # names and units are right: only the probe can see it
    rep = check_plant(vendor[2], ACME_FLIPPED, probe=True)
    errors = rep.of("error")
    assert [f.signal for f in errors] == ["tau2"], rep.format()
    assert "sign flip" in errors[0].message
    assert errors[0].fix.endswith(": -1")  # the factor acme_arm.ssd has
    factors = rep.probe["factors"]
    assert factors["tau2"] == pytest.approx(-1.0, abs=1e-3)  # 1e-3: see the ratio tolerance
    assert all(v == 1.0 for k, v in factors.items() if k != "tau2")
    assert rep.exit_status() == 1


def _edit(tmp_path, name, old, new, base=ACME):
    text = base.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


def test_checker_probe_catches_a_zero_offset(vendor, tmp_path):
    path = _edit(tmp_path, "no_offset.ssd", '\n            offset="-3.141592653589793"/>', "/>")
    assert check_plant(vendor[2], path).of("error") == []  # statically fine
    rep = check_plant(vendor[2], path, probe=True)
    errors = rep.of("error")
    assert [f.signal for f in errors] == ["theta1"], rep.format()
    assert "zero-position mismatch" in errors[0].message
    assert "upward vertical" in errors[0].message
    offset = float(re.search(r"offset of the theta1 connection to (\S+)", errors[0].fix)[1])
    assert offset == pytest.approx(-math.pi, rel=1e-5)  # printed with 6 significant digits


def test_checker_catches_a_unit_error_statically_and_in_the_probe(vendor, tmp_path):
    old = ('endConnector="theta2" suppressUnitConversion="true">\n'
           '        <ssc:LinearTransformation factor="-0.017453292519943295"/>')
    path = _edit(tmp_path, "deg.ssd", old, old.replace("-0.017453292519943295", "-1"))
    rep = check_plant(vendor[2], path)
    errors = rep.of("error")
    assert [f.signal for f in errors] == ["theta2"]
    assert "deg -> rad needs a factor of 0.0174533" in errors[0].message
    assert "factor -0.0174533" in errors[0].fix  # the sign of the link is kept
    probed = check_plant(vendor[2], path, probe=True)
    theta2 = [f for f in probed.of("error") if f.signal == "theta2" and "x golfrig" in f.message]
    assert theta2 and "rad read as deg" in theta2[0].message, probed.format()
    # the probe's pulse-response ratio of two RK4 runs: 1e-3 is far below the 57x it detects
    assert probed.probe["factors"]["theta2"] == pytest.approx(180 / math.pi, rel=1e-3)


def test_checker_catches_wrong_causality_and_bad_parameters(vendor, tmp_path):
    path = _edit(tmp_path, "causality.ssd",
                 '<ssd:Connector name="head.speed" kind="output">',
                 '<ssd:Connector name="init.shoulder_angle_deg" kind="output"><ssc:Real/>'
                 '</ssd:Connector>\n          <ssd:Connector name="head.speed" kind="output">')
    text = path.read_text().replace('startConnector="head.speed" endConnector="v_head"',
                                    'startConnector="init.shoulder_angle_deg" '
                                    'endConnector="v_head"')
    text = text.replace('startConnector="wrist.stop_torque_Nm"',  # a Boolean for a Real
                        'startConnector="drive.saturated"')
    text = text.replace(
        '</ssv:Parameters>',
        '<ssv:Parameter name="init.bogus"><ssv:Real value="1"/></ssv:Parameter>'
        '<ssv:Parameter name="arm.mass"><ssv:Real value="-1"/></ssv:Parameter>'
        '<ssv:Parameter name="stop.sigma_deg"><ssv:Real value="0.05" unit="rad"/>'
        '</ssv:Parameter></ssv:Parameters>')
    path.write_text(text)
    rep = check_plant(vendor[2], path)
    by: dict = {}
    for f in rep.findings:
        by[(f.signal, f.severity)] = by.get((f.signal, f.severity), "") + f.message + "\n"
    assert "causality parameter" in by[("v_head", "warning")]  # optional: a warning
    assert "variability fixed" in by[("v_head", "warning")]
    assert "is Boolean; the contract signal is Real" in by[("tau_st", "warning")]
    assert "does not have" in by[("init.bogus", "error")]
    assert "outside its range" in by[("arm.mass", "error")]
    assert "does not convert" in by[("stop.sigma_deg", "warning")]


def test_checker_refuses_a_step_that_is_not_a_multiple(vendor):
    rep = check_plant(vendor[2], ACME, h=1.5e-3)
    errs = [f for f in rep.of("error") if f.signal == "variable step"]
    assert errs and "not a whole multiple" in errs[0].message
    ok = check_plant(vendor[2], ACME, h=2e-3)
    assert not ok.of("error") and any("2 time(s)" in f.message for f in ok.of("info"))


def test_checker_file_errors(tmp_path, vendor):
    with pytest.raises(PlantFileError, match="no such file"):
        check_plant(tmp_path / "missing.fmu")
    (tmp_path / "junk.fmu").write_text("not a zip")
    with pytest.raises(PlantFileError, match="not an FMU"):
        check_plant(tmp_path / "junk.fmu")
    (tmp_path / "bad.ssd").write_text("<ssd:")
    with pytest.raises(MappingError):
        check_plant(vendor[2], tmp_path / "bad.ssd")


def _cli(*argv) -> int:
    ap = argparse.ArgumentParser()
    register_cli(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(["check-plant", *map(str, argv)])
    return args.func(args)


def test_check_plant_exit_status(vendor, tmp_path, capsys):
    assert _cli(vendor[2], "--mapping", ACME, "--probe") == 0
    assert _cli(vendor[2], "--mapping", ACME_FLIPPED, "--probe") == 1
    assert _cli(vendor[2]) == 1
    assert _cli(tmp_path / "missing.fmu") == 2
    (tmp_path / "bad.ssd").write_text("<x/>")
    assert _cli(vendor[2], "--mapping", tmp_path / "bad.ssd") == 2
    err = capsys.readouterr().err
    assert "bad.ssd:1: x: root element" in err


def test_golfrig_check_plant_command(vendor):
    run = subprocess.run([sys.executable, "-m", "rigs.cli.main", "check-plant", str(vendor[2]),
                          "--mapping", str(ACME_FLIPPED), "--probe"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    assert "ERROR   tau2: sign flip" in run.stdout
