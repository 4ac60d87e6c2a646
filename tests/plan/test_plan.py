"""The plan as one typed object (rigs.plan.plan.Plan, issue 25 item 4): validated fields,
the paper's gains told from golfrig's additions, the JSON and plan-file round trips, and
the controller FMU receiving the plan's knobs."""

from __future__ import annotations

import json
import math
from dataclasses import FrozenInstanceError, fields, replace

import pytest

from fmu_src.model.params import CONTROLLER_TABLE, ParameterError, controller_params
from rigs.plan.plan import Plan, plan_json
from rigs.plan.plan_file import make_plan, plan_of, read_plan, write_plan
from rigs.plan.scenarios import fmu_parameters, paper_scenario, plan

#: Plans as the planner of before issue 25 item 4 wrote them into metrics.json (its dict
#: ``SwingPlan.params``, recorded with that code): what :meth:`Plan.from_dict` must still
#: read.
BEFORE = {
    "light": {"E_margin": 1.1705977412572897, "dE_finish": 10.0, "K_ef": 0.7604, "omega": 8.0,
              "K_e": 0.04, "theta_back": 0.0, "pre_posture_first": 0.0,
              "post_posture_first": 0.0, "K_rel": 0.0, "D_rel": 0.0},
    "heavy": {"E_margin": 1.5596436649504344, "dE_finish": 1.901, "K_ef": 4.0, "omega": 8.0,
              "K_e": 0.04, "theta_back": 3.6, "pre_posture_first": 1.0,
              "post_posture_first": 1.0, "K_rel": 0.0, "D_rel": 0.0,
              "a": -22.858816097453087, "c": -168.98739773745035},
}
#: metrics.json's "plan" keys of before issue 25 item 4, after the planned knobs.
OUTCOME_KEYS = ["vx_planned", "iterations", "converged", "planned_failures", "seconds"]


@pytest.fixture(scope="module", params=["light", "heavy"])
def planned(request):
    return request.param, plan(paper_scenario(variant=request.param), log=lambda *_: None)


def test_fields_are_the_controller_table():
    # one knob field per table row, in table order, with the row's default
    knobs = [f for f in fields(Plan) if "row" in f.metadata]
    assert [f.name for f in knobs] == [r.name for r in CONTROLLER_TABLE] == list(Plan.KNOBS)
    assert all(f.metadata["row"] is r and f.default == r.default
               for f, r in zip(knobs, CONTROLLER_TABLE))
    assert Plan().knobs() == controller_params()._asdict()


def test_paper_gains_and_golfrig_additions_from_the_source_column():
    assert Plan.PAPER == ("omega", "K_e", "K_ef", "K_H", "K_Hf", "theta_f", "q", "v_x", "a",
                          "b", "c")
    assert "E_margin" in Plan.GOLFRIG and "mode" in Plan.GOLFRIG and "theta2_post" in Plan.GOLFRIG
    assert set(Plan.PAPER) | set(Plan.GOLFRIG) == set(Plan.KNOBS)
    assert not set(Plan.PAPER) & set(Plan.GOLFRIG)


@pytest.mark.parametrize("name, value, words", [
    ("E_margin", 3.0, ["E_margin = 3.0", "[0.5, 2.5]"]),
    ("omega", -1.0, ["omega = -1.0 rad/s", "[0.01, 100.0] rad/s"]),
    ("dE_finish", math.nan, ["dE_finish = nan", "[0.0, 100.0] rad2/s2"]),
    ("K_ef", "stiff", ["K_ef = 'stiff'", "[0.0, 100.0] s/rad2"]),
])
def test_a_bad_value_names_field_value_and_range(name, value, words):
    with pytest.raises(ParameterError) as err:
        Plan(**{name: value})
    assert err.value.name == name
    assert all(w in str(err.value) for w in words), str(err.value)


def test_outcome_is_checked_and_the_plan_is_frozen():
    with pytest.raises(TypeError, match="unknown controller parameter"):
        Plan(planned=("E_margn",))
    with pytest.raises(ValueError, match="runs"):
        Plan(runs=-1)
    with pytest.raises(ValueError, match="converged"):
        Plan(converged=None)
    p = Plan(planned=["E_margin"], failed="speed")  # JSON lists and a lone name: tuples
    assert p.planned == ("E_margin",) and p.failed == ("speed",) and not p.passed
    with pytest.raises(FrozenInstanceError):
        p.E_margin = 1.2


def test_the_controller_fmu_receives_the_plan(planned):
    # the FMU's parameters are the scenario's before planning with the planned knobs on top
    # (nothing else moves), the model as model.*, and every knob equal to the Plan's
    variant, sc = planned
    pp, cp = fmu_parameters(sc)
    before = paper_scenario(variant=variant)
    pp0, cp0 = fmu_parameters(before)
    assert pp == pp0 and list(cp) == list(cp0)
    moved = {k for k in cp if cp[k] != cp0[k]}
    assert moved <= set(sc.plan.planned), moved - set(sc.plan.planned)
    assert {k: cp[k] for k in Plan.KNOBS} == sc.plan.knobs()
    assert {k: cp[k] for k in sc.plan.planned} == sc.plan.overrides()


def test_metrics_json_keeps_its_keys(planned):
    variant, sc = planned
    j = json.loads(json.dumps(plan_json(sc.plan), default=float))
    assert list(j)[:len(sc.plan.planned) + len(OUTCOME_KEYS)] == [*sc.plan.planned,
                                                                  *OUTCOME_KEYS]
    assert j["converged"] is True and j["planned_failures"] == []
    assert abs(j["vx_planned"] / 27.0 - 1.0) < 0.01 and j["iterations"] == sc.plan.runs
    assert j["paper"]["omega"] == sc.pc.omega and j["golfrig"]["E_margin"] == sc.pc.E_margin
    assert set(j["paper"]) == set(Plan.PAPER) and set(j["golfrig"]) == set(Plan.GOLFRIG)
    assert plan_json(None) == {}  # literal mode: as before, an empty plan


def test_json_round_trip(planned):
    _, sc = planned
    back = Plan.from_dict(json.loads(json.dumps(sc.plan.to_json(), default=float)))
    assert back == sc.plan and back.seconds == sc.plan.seconds
    assert back.given == sc.given and back.planned == sc.plan.planned


def test_given_margin_plan_and_its_round_trips(tmp_path):
    sc = paper_scenario(gains={"E_margin": 1.2}, t_end=1.0)
    assert sc.plan == Plan.kept(sc.pc, sc.given) and not sc.plan.searched
    assert plan(sc, log=lambda *_: None).pc.E_margin == 1.2  # the planner keeps it
    j = sc.plan.to_json()
    assert {k: j[k] for k in ("E_margin", "given", "converged")} == dict(
        E_margin=1.2, given=True, converged=True)  # the keys of before
    assert Plan.from_dict(json.loads(json.dumps(j))) == sc.plan
    traj, _ = make_plan(sc, log=lambda *_: None)
    assert plan_of(read_plan(write_plan(tmp_path / "p.csv", traj))) == sc.plan


def test_old_metrics_json_reads_back():
    # a "plan" of before the paper/golfrig blocks: the knobs it lacks are the table's
    old = dict(BEFORE["light"], vx_planned=27.0, iterations=46, converged=True,
               planned_failures=[], seconds=1.5)
    p = Plan.from_dict(old)
    assert p.overrides() == BEFORE["light"] and p.runs == 46 and p.theta_f == 4.1061
    assert math.isnan(p.fig10)


def test_plan_file_round_trip(planned, tmp_path):
    # the module's plan (a planned scenario is not planned again), on a short run
    _, sc = planned
    sc = replace(sc, t_end=1.0)
    traj, _ = make_plan(sc, log=lambda *_: None)
    back = read_plan(write_plan(tmp_path / "plan.csv", traj))
    got = plan_of(back)
    assert got == sc.plan  # every field but the wall time (not written)
    assert math.isnan(got.seconds)
    head = {k: v for k, v, _ in back.header}
    assert float(head["planner.E_margin"]) == sc.plan.E_margin  # the keys of before
    assert float(head["planner.vx_planned"]) == sc.plan.vx_planned
    assert head["planner.planned"] == ",".join(sc.plan.planned)


def test_literal_plan_file_has_no_plan(tmp_path):
    sc = paper_scenario("literal", t_end=1.0)
    traj, _ = make_plan(sc, log=lambda *_: None)
    assert sc.plan is None and plan_of(read_plan(write_plan(tmp_path / "l.csv", traj))) is None
