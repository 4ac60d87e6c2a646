"""The SSP 1.0 mapping files: reading, unit conversion, round trip, and clear errors.

The expected Links of acme_arm.ssd follow from the vendor's documented conventions
(tests/fixtures/vendor_plant/arm_model.h: degrees, kN.m, clockwise wrist, shoulder angle
from the upward vertical), not from a run.
"""

from __future__ import annotations

import math
from pathlib import Path

import fmpy
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lxml import etree

from rigs.plants import contract
from rigs.plants.mapping import (
    Link,
    Mapping,
    MappingError,
    dump_mapping,
    identity_mapping,
    load_mapping,
    write_mapping,
)

FIX = Path(__file__).parents[1] / "fixtures" / "vendor_plant"
ACME = FIX / "acme_arm.ssd"
ACME_UNITS = FIX / "acme_arm_units.ssd"
ACME_FLIPPED = FIX / "acme_arm_flipped.ssd"
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def ssd_schema():
    """SSP 1.0's normative schema as shipped with fmpy."""
    xsd = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
    return etree.XMLSchema(etree.parse(str(xsd)))


def test_acme_mapping_follows_the_vendor_conventions():
    m = load_mapping(ACME)
    expected_in = {"tau1": ("drive.shoulder_torque_kNm", 1e-3, 0.0),   # N.m -> kN.m
                   "tau2": ("drive.wrist_torque_Nm", -1.0, 0.0)}       # clockwise positive
    expected_out = {"theta1": ("shoulder.angle_deg", DEG, -math.pi),    # from the upward vertical
                    "theta2": ("wrist.angle_deg", -DEG, 0.0),
                    "dtheta1": ("shoulder.rate_degps", DEG, 0.0),
                    "dtheta2": ("wrist.rate_degps", -DEG, 0.0),
                    "tau_st": ("wrist.stop_torque_Nm", -1.0, 0.0),
                    "v_head": ("head.speed", 1.0, 0.0),
                    "saturated": ("drive.saturated", 1.0, 0.0)}
    for got, want in ((m.inputs, expected_in), (m.outputs, expected_out)):
        assert set(got) == set(want)
        for name, (vname, scale, offset) in want.items():
            # 1e-15 relative: the file's decimals are the doubles of pi/180 and pi
            assert got[name].name == vname
            # factors parsed from decimal text: equal to the float the test wrote, to 1 ulp
            assert got[name].scale == pytest.approx(scale, rel=1e-15)
            assert got[name].offset == pytest.approx(offset, rel=1e-15, abs=1e-15)
    # the start push of model R8 (-0.01 rad/s) in the vendor's deg/s
    assert m.parameters["init.shoulder_rate_degps"] * DEG == pytest.approx(
        contract.START_STATE["dtheta1"], rel=1e-15)  # one rounding of the decimal
    assert m.parameter_units == {"init.shoulder_rate_degps": "deg/s"}
    assert m.unit_unresolved == ()
    assert m.component == "plant" and m.source == "AcmeArm.fmu"


def test_unit_conversion_equals_explicit_factors():
    explicit, units = load_mapping(ACME), load_mapping(ACME_UNITS)
    assert explicit.parameters == units.parameters
    for a, b in ((explicit.inputs, units.inputs), (explicit.outputs, units.outputs)):
        assert set(a) == set(b)
        for name in a:
            # SSP: unit conversion first, then the LinearTransformation; same doubles up to
            # one rounding of the composed factor
            assert a[name].name == b[name].name
            # a write/read round trip of repr() floats is exact up to 1 ulp
            assert a[name].scale == pytest.approx(b[name].scale, rel=2e-16)
            assert a[name].offset == pytest.approx(b[name].offset, rel=2e-16, abs=1e-300)


def test_link_conversions_are_inverse_of_each_other():
    m = load_mapping(ACME)
    for name in ("theta1", "theta2", "dtheta2"):
        link = m.outputs[name]
        vendor = (1.234 - link.offset) / link.scale
        # exact up to two roundings
        assert m.to_contract(name, vendor) == pytest.approx(1.234, rel=1e-14)
    assert m.to_vendor("tau1", 100.0) == pytest.approx(0.1, rel=1e-15)  # 100 N.m = 0.1 kN.m


@pytest.mark.parametrize("path", [ACME, ACME_UNITS, ACME_FLIPPED], ids=lambda p: p.name)
def test_committed_mappings_are_valid_ssp_1_0(path, ssd_schema):
    ok = ssd_schema.validate(etree.parse(str(path)))
    assert ok, ssd_schema.error_log


def test_round_trip_of_the_acme_mapping(tmp_path, ssd_schema):
    m = load_mapping(ACME)
    text = dump_mapping(m)
    assert ssd_schema.validate(etree.fromstring(text.encode())), ssd_schema.error_log
    back = load_mapping(write_mapping(m, tmp_path / "rt.ssd"))
    # exact: floats are written with repr and read back with float()
    assert back.inputs == m.inputs
    assert back.outputs == m.outputs
    assert back.parameters == m.parameters
    assert back.component == m.component and back.source == m.source


def test_identity_mapping_covers_the_contract_and_round_trips(tmp_path):
    ident = identity_mapping()
    names = {s.name for s in contract.PLANT}
    assert set(ident.inputs) | set(ident.outputs) == names
    assert all(lk == Link(n, 1.0, 0.0) for n, lk in {**ident.inputs, **ident.outputs}.items())
    back = load_mapping(write_mapping(ident, tmp_path / "id.ssd"))
    assert back.inputs == ident.inputs and back.outputs == ident.outputs


_finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False).filter(lambda x: x != 0)


@settings(max_examples=25, deadline=None)
@given(scales=st.lists(_finite, min_size=6, max_size=6),
       offsets=st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=6, max_size=6),
       value=st.one_of(st.floats(-1e3, 1e3, allow_nan=False), st.integers(-1000, 1000),
                       st.booleans()))
def test_round_trip_property(tmp_path_factory, scales, offsets, value):
    names = [s.name for s in contract.required("plant")]
    links = {n: Link(f"vendor.{n}", s, o) for n, s, o in zip(names, scales, offsets)}
    m = Mapping(parameters={"vendor.p": value},
                inputs={n: links[n] for n in ("tau1", "tau2")},
                outputs={n: links[n] for n in names if n not in ("tau1", "tau2")})
    path = tmp_path_factory.mktemp("rt") / "m.ssd"
    back = load_mapping(write_mapping(m, path))
    # exact, including the parameter's type (Real/Integer/Boolean)
    assert back.inputs == m.inputs and back.outputs == m.outputs
    assert back.parameters == m.parameters
    assert type(back.parameters["vendor.p"]) is type(value)


def test_system_level_binding_with_prefix_and_external_parameter_set(tmp_path):
    text = ACME.read_text()
    ssv = tmp_path / "start.ssv"
    ssv.write_text(
        '<?xml version="1.0"?>\n'
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        ' version="1.0" name="start"><ssv:Parameters>'
        '<ssv:Parameter name="wrist_rate_degps"><ssv:Real value="1.5"/></ssv:Parameter>'
        '<ssv:Parameter name="flag"><ssv:Boolean value="true"/></ssv:Parameter>'
        '</ssv:Parameters></ssv:ParameterSet>\n')
    system_binding = ('    <ssd:ParameterBindings>\n'
                      '      <ssd:ParameterBinding source="start.ssv" prefix="plant.init."/>\n'
                      '    </ssd:ParameterBindings>\n    <ssd:Elements>')
    text = text.replace("    <ssd:Elements>", system_binding, 1)
    path = tmp_path / "sys.ssd"
    path.write_text(text)
    m = load_mapping(path)
    assert m.parameters == {"init.shoulder_rate_degps": -0.5729577951308232,
                            "init.wrist_rate_degps": 1.5, "init.flag": True}


# ----------------------------------------------------------------------- malformed files

def _line_of(text: str, marker: str) -> int:
    return text[:text.index(marker)].count("\n") + 1


BASE = ACME.read_text()
_CX_THETA1 = '<ssd:Connection startElement="plant" startConnector="shoulder.angle_deg"'

MALFORMED = [
    # (id, transform of the base text, marker of the line the error must name, message part)
    ("not-xml", lambda t: t.replace("</ssd:Connectors>", "</ssd:Connector>", 1),
     "</ssd:Connector>\n    <ssd:Elements>", "not well-formed"),
    ("wrong-root", lambda t: t.replace("ssd:SystemStructureDescription", "ssd:Structure"),
     "<ssd:Structure", "root element"),
    ("wrong-namespace", lambda t: t.replace("SSP1/SystemStructureDescription",
                                            "SSP2/SystemStructureDescription"),
     "<ssd:SystemStructureDescription", "namespace"),
    ("missing-attribute", lambda t: t.replace('endConnector="theta2" ', ' ', 1),
     '<ssd:Connection startElement="plant" startConnector="wrist.angle_deg"',
     "missing required attribute 'endConnector'"),
    ("unknown-signal", lambda t: t.replace('name="tau_st" kind="output"',
                                           'name="tau_stop" kind="output"'),
     'name="tau_stop"', "unknown contract signal 'tau_stop'"),
    ("non-numeric-factor", lambda t: t.replace('factor="0.001"', 'factor="1e-3 kN"'),
     'factor="1e-3 kN"', "is not a number"),
    ("duplicated-connection", lambda t: t.replace(
        "    </ssd:Connections>",
        '      <ssd:Connection startElement="plant" startConnector="head.speed"\n'
        '          endConnector="theta1"/>\n    </ssd:Connections>'),
     '<ssd:Connection startElement="plant" startConnector="head.speed"\n          '
     'endConnector="theta1"', "connected twice"),
    ("wrong-kind", lambda t: t.replace('name="tau1" kind="input"', 'name="tau1" kind="output"'),
     'name="tau1" kind="output"', "the contract says 'input'"),
    ("undeclared-vendor-connector", lambda t: t.replace(
        'startConnector="head.speed" endConnector="v_head"',
        'startConnector="head.velocity" endConnector="v_head"'),
     'startConnector="head.velocity"', "not declared"),
    ("undefined-unit", lambda t: t.replace(
        'endConnector="drive.shoulder_torque_kNm" suppressUnitConversion="true"',
        'endConnector="drive.shoulder_torque_kNm"').replace('<ssc:Unit name="kN.m">',
                                                            '<ssc:Unit name="kNm">'),
     '<ssd:Connection startConnector="tau1"', "not defined in ssd:Units"),
    ("transformation-on-boolean", lambda t: t.replace(
        'endConnector="saturated"/>',
        'endConnector="saturated"><ssc:LinearTransformation factor="2"/></ssd:Connection>'),
     'endConnector="saturated"><ssc:LinearTransformation', "needs a Real signal"),
    ("zero-factor", lambda t: t.replace('factor="-1"/>', 'factor="0"/>', 1),
     'factor="0"/>', "factor = 0"),
    ("bad-integer-exponent", lambda t: t.replace('<ssc:BaseUnit rad="1"/>',
                                                 '<ssc:BaseUnit rad="one"/>'),
     '<ssc:BaseUnit rad="one"/>', "not an integer exponent"),
]


@pytest.mark.parametrize("transform,marker,message",
                         [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_mapping_names_the_line(tmp_path, transform, marker, message):
    text = transform(BASE)
    assert text != BASE  # the mutation applied
    path = tmp_path / "bad.ssd"
    path.write_text(text)
    with pytest.raises(MappingError) as info:
        load_mapping(path)
    err = info.value
    assert message in str(err)
    assert err.line == _line_of(text, marker), str(err)
    assert str(err).startswith(f"{path}:{err.line}:")


def test_required_signal_not_connected_is_an_error(tmp_path):
    start = BASE.index('      <ssd:Connection startConnector="tau2"')
    end = BASE.index("</ssd:Connection>", start) + len("</ssd:Connection>\n")
    path = tmp_path / "no_tau2.ssd"
    path.write_text(BASE[:start] + BASE[end:])
    with pytest.raises(MappingError, match=r"required contract signal\(s\) not connected: tau2"):
        load_mapping(path)


def test_two_components_are_refused(tmp_path):
    comp = BASE[BASE.index("      <ssd:Component"):BASE.index("    </ssd:Elements>")]
    path = tmp_path / "two.ssd"
    path.write_text(BASE.replace(comp, comp + comp.replace('name="plant"', 'name="other"', 1)))
    with pytest.raises(MappingError, match="exactly one vendor FMU") as info:
        load_mapping(path)
    assert "ssd:Elements" in str(info.value)


def test_missing_file_and_empty_file(tmp_path):
    with pytest.raises(MappingError, match="cannot read"):
        load_mapping(tmp_path / "nope.ssd")
    (tmp_path / "empty.ssd").write_text("")
    with pytest.raises(MappingError, match="not well-formed"):
        load_mapping(tmp_path / "empty.ssd")


def test_entity_declarations_are_refused(tmp_path):
    path = tmp_path / "dtd.ssd"
    path.write_text('<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY a "aaaa">]>\n'
                    + BASE.split("\n", 1)[1])
    with pytest.raises(MappingError, match="entity declarations"):
        load_mapping(path)


def test_vendor_scenario_keeps_the_uncertainty_style_and_timing():
    """A mapping that binds golfrig parameters re-makes the scenario from them; what the
    options set beyond the parameters (the uncertainty set, the plan style, the timing)
    must survive it, or a vendor plant's plan would silently ignore --uncertainty."""
    from rigs.cli.main import build_parser
    from rigs.cli.swing import scenario_from_args
    from rigs.plants.check_plant import vendor_scenario

    zenith = FIX / "zenith_arm.ssd"
    args = build_parser().parse_args(
        ["swing", "--plant", str(zenith), "--uncertainty", "none", "--uncertainty",
         "m2=0.7:1.3", "--plan-style", "stops", "--coupling", "jacobi"])
    sc = scenario_from_args(args)
    new, note = vendor_scenario(sc, args, load_mapping(zenith))
    assert "m2 = 0.855" in note  # the mapping's parameters did replace the model's
    assert [(u.name, u.lo, u.hi) for u in new.uncertainty] == [("m2", 0.7, 1.3)]
    assert new.style == "stops" and new.timing == sc.timing
