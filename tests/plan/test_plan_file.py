"""The plan file (rigs.plan.plan_file, format in fmu_src.model.tracking): exact round trip, and
every kind of malformed plan rejected with the line that is wrong."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from fmu_src.model.tracking import PLAN_HEADER_LINE, Plan, PlanError, format_plan, parse_plan
from rigs.plan.plan_file import header_value, make_plan, read_plan, write_plan
from rigs.plan.scenarios import paper_scenario


@pytest.fixture(scope="module")
def short_plan():
    sc = paper_scenario(t_end=1.5)  # through impact: enough samples, a short test
    return sc, make_plan(sc, log=lambda *a: None)[0]


def test_round_trip_identical(short_plan, tmp_path):
    sc, plan = short_plan
    back = read_plan(write_plan(tmp_path / "plan.csv", plan))
    for name in ("t", "tau1", "tau2", "th1", "th2", "dth1", "dth2"):
        a, b = getattr(plan, name), getattr(back, name)
        assert len(a) == len(b)
        # repr floats: the round trip is exact; 1e-12 is the bound
        assert max(abs(x - y) for x, y in zip(a, b)) <= 1e-12, name
    assert back.header == plan.header  # scenario parameters and units survive too
    assert header_value(back, "model.m2") == sc.model.m2
    assert header_value(back, "scenario.h") == sc.h


def test_plan_is_what_the_model_applied(short_plan):
    sc, plan = short_plan
    # the plan's torques are the model's applied (saturated) torques: within the limits
    assert max(abs(v) for v in plan.tau1) <= sc.model.tau1_max
    assert max(abs(v) for v in plan.tau2) <= sc.model.tau2_max
    assert max(abs(v) for v in plan.tau1) == sc.model.tau1_max  # the paper: saturates


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(st.lists(st.tuples(*(finite,) * 6), min_size=2, max_size=20),
       st.floats(1e-6, 1.0))
def test_round_trip_any_floats(rows, dt):
    t = tuple(k * dt for k in range(len(rows)))
    assume(all(b > a for a, b in zip(t, t[1:])))  # strictly increasing (dt > 0 rounds)
    cols = list(zip(*rows))
    plan = Plan(t, *cols, (("note", "x = 1", "m"),))
    back = parse_plan(format_plan(plan))
    assert tuple(back[:7]) == tuple(plan[:7])  # repr: bit-exact, any finite float
    assert back.header[1:] == plan.header


GOOD = ["# golfrig plan", "# format_version = 1", "# scenario.h = 0.001 [s]",
        PLAN_HEADER_LINE, "0.0,1,2,3,4,5,6", "0.001,1,2,3,4,5,6", "0.002,1,2,3,4,5,6"]


def _with(line_no, text):
    lines = list(GOOD)
    lines[line_no - 1] = text
    return "\n".join(lines) + "\n"


def test_good_plan_parses():
    p = parse_plan("\n".join(GOOD) + "\n")  # the template of the malformed cases is valid
    assert p.t == (0.0, 0.001, 0.002) and p.header[1] == ("scenario.h", "0.001", "s")


@pytest.mark.parametrize("line_no, text, words", [
    (1, "golfrig plan", "not a golfrig plan"),
    (2, "# format_version = 2", "format_version"),
    (3, "# no equals sign here", "not '# key = value"),
    (4, PLAN_HEADER_LINE.replace("tau1 [N.m]", "tau1"), "no unit"),
    (4, PLAN_HEADER_LINE.replace("theta2 [rad]", "theta2 [deg]"), "[deg]"),
    (4, PLAN_HEADER_LINE.replace("tau2", "torque2"), "torque2"),
    (5, "0.0,1,2,3,4,5", "6 fields"),
    (6, "0.001,1,two,3,4,5,6", "'two' is not a number"),
    (6, "0.001,1,2,nan,4,5,6", "not finite"),
    (6, "0.0,1,2,3,4,5,6", "increase strictly"),
    (7, "0.0005,1,2,3,4,5,6", "increase strictly"),
])
def test_malformed_plan_names_its_line(line_no, text, words):
    with pytest.raises(PlanError) as err:
        parse_plan(_with(line_no, text), "bad.csv")
    assert err.value.line == line_no  # the line that is wrong, 1-based
    assert f"bad.csv line {line_no}:" in str(err.value) and words in str(err.value)


def test_missing_version_and_too_short():
    with pytest.raises(PlanError, match="format_version"):
        parse_plan("\n".join([GOOD[0]] + GOOD[2:]))
    with pytest.raises(PlanError, match="at least 2") as err:
        parse_plan("\n".join(GOOD[:5]))
    assert err.value.line == 5


def test_unreadable_file(tmp_path):
    with pytest.raises(PlanError, match="cannot be read"):
        read_plan(tmp_path / "missing.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(PlanError):
        read_plan(tmp_path / "bin.csv")


def test_plan_times_are_the_macro_grid(short_plan):
    sc, plan = short_plan
    # t_k = k h exactly as the master counts steps (the FMU snaps to these)
    assert all(t == k * sc.h for k, t in enumerate(plan.t))
    assert math.isclose(plan.t[-1], 1.5)
