"""Verdicts that know the limit and the optimum as a plan (issue 22 items 3 and 5).

One coarse pre-impact solve of the light club (40 intervals x 3 substeps, a few seconds,
module fixture) serves every test: the verdict's direction for a reachable and an
unreachable request, the campaign's oracle column, and the plan file of the optimum. The
coarse grid checks the interfaces and the direction of the bound, not the number (the
default grid's numbers are in docs/limits.md).
"""

from __future__ import annotations

import argparse
import math

import pytest

pytest.importorskip("casadi")  # the `limits` extra (pyproject.toml)

from fmu_src.model.integrate import plant_step, substeps  # noqa: E402
from fmu_src.model.params import BY_NAME, plant_params, plant_setup  # noqa: E402
from fmu_src.model.tracking import parse_plan  # noqa: E402
from rigs.campaign.oracle import ORACLE, annotate, applies, read_done  # noqa: E402
from rigs.campaign.report import write_csv  # noqa: E402
from rigs.campaign.spec import load_campaign  # noqa: E402
from rigs.cli.limits import add_oracle_options, swing_oracle  # noqa: E402
from rigs.limits.plan_out import optimum_plan, write_optimum_plan  # noqa: E402
from rigs.limits.problem import Grid  # noqa: E402
from rigs.limits.replay import command_at  # noqa: E402
from rigs.limits.verdict import OracleCache  # noqa: E402
from rigs.plan.scenarios import paper_scenario  # noqa: E402
from rigs.plan.scenarios import swing_spec as spec_of  # noqa: E402
from rigs.verify.requirements import DEFAULT_SPEC, Verdict  # noqa: E402

COARSE = Grid(n_pre=40, n_post=0, substeps=3)
THETA_F = BY_NAME["theta_f"].default


@pytest.fixture(scope="module")
def cache():
    """One coarse solve of the light club, shared (the cache solves each robot once)."""
    return OracleCache(grid=COARSE)


def test_verdict_says_shortfall_below_v_max_and_infeasible_above(cache):
    p = plant_params()
    low = cache.verdict(p, 27.0, THETA_F, failed=["shoulder_range"])
    # the planner passes 27 m/s on this robot (test_limits_cli.py): the oracle must agree
    assert low["feasible"] is True and low["v_max"] >= 27.0
    assert low["text"] == f"feasible up to {low['v_max']:.1f} m/s: planner shortfall"
    high = cache.verdict(p, 99.0, THETA_F, failed=["speed"])
    # a converged optimum below the request is the proof; the shoulder's end binds there
    assert high["feasible"] is False and high["v_max"] == low["v_max"]
    assert high["text"].startswith(f"infeasible: v_max = {high['v_max']:.1f} m/s within the ")
    assert "shoulder range" in high["text"]
    assert len(cache.solved) == 1  # v_max does not depend on the request: solved once
    only_smooth = cache.verdict(p, 27.0, THETA_F, failed=["tau1_smoothness"])
    # what the oracle does not impose, it does not clear
    assert only_smooth["unenforced"] == ["tau1_smoothness"]
    assert "not covered" in only_smooth["text"]


def test_not_converged_is_not_decided():
    p = plant_params()
    v = OracleCache(grid=Grid(n_pre=40, n_post=0, substeps=3, max_iter=3)).verdict(
        p, 27.0, THETA_F, failed=["speed"])
    # IPOPT stopped by its iteration limit proves nothing either way
    assert v["feasible"] is None and v["v_max"] is None
    assert v["text"].startswith("not decided: IPOPT did not converge")


def test_swing_asks_only_for_a_failed_planned_swing_on_its_own_robot():
    ap = argparse.ArgumentParser()
    add_oracle_options(ap)
    with pytest.raises(SystemExit):  # one or the other
        ap.parse_args(["--oracle", "--no-oracle"])
    sc = paper_scenario("planned", v_x=27.0, t_end=6.0)
    ok = [Verdict("speed", True, 0.0, 0.5, 0.5, "%", "")]
    bad = [Verdict("shoulder_range", False, 0.0, 0.0, -1.0, "deg", "")]
    ns = ap.parse_args(["--no-oracle"])
    ns.plant, ns.hil_endpoint = "golfrig", None
    # --no-oracle, a passing swing, a vendor plant: none asks (each would cost 1-2 min)
    assert swing_oracle(ns, sc, bad) is None
    ns = ap.parse_args([])
    ns.plant, ns.hil_endpoint = "golfrig", None
    assert swing_oracle(ns, sc, ok) is None
    ns.plant = "vendor.fmu"
    assert swing_oracle(ns, sc, bad) is None
    ns.plant = "golfrig"
    sc.t_end = 2.0  # a run cut before the finish's deadline fails by its length
    assert swing_oracle(ns, sc, bad) is None


def test_campaign_column_fills_failed_cases_and_resumes_either_layout(cache, tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('format_version = 1\nname = "o"\n[base]\nmode = "planned"\nt_end = 6.0\n'
                 '[axes]\nv_x = [27.0, 99.0]\nmode = ["planned", "literal"]\n')
    camp = load_campaign(f)
    assert spec_of(camp.cases[0].scenario) == camp.cases[0].spec == DEFAULT_SPEC
    rows = [{"case": c.key, "verdict": "FAIL" if c.values["v_x"] > 50 else "PASS",
             "speed.verdict": "FAIL", ORACLE: ""} for c in camp.cases]
    n = annotate(camp, rows, cache, log=lambda *_: None)
    by = {(c.values["v_x"], c.values["mode"]): r for c, r in zip(camp.cases, rows)}
    # only the failed cases get a cell; literal mode is not the oracle's to judge
    assert n == 2 and by[(27.0, "planned")][ORACLE] == ""
    assert by[(99.0, "planned")][ORACLE].startswith("infeasible: v_max = ")
    assert by[(99.0, "literal")][ORACLE] == applies(camp.cases[-1]) != ""
    assert len(cache.solved) == 1  # the same robot as the other test's: not solved again
    cols = ["case", "verdict", "speed.verdict"]
    write_csv(tmp_path / "r.csv", cols, [{c: r[c] for c in cols} for r in rows])
    again = read_done(tmp_path / "r.csv", cols + [ORACLE])  # resumed with --oracle
    assert [r[ORACLE] for r in again] == ["", "", "", ""]
    write_csv(tmp_path / "o.csv", cols + [ORACLE], rows)
    back = read_done(tmp_path / "o.csv", cols)  # and without it
    assert back == [{c: r[c] for c in cols} for r in rows]
    assert read_done(tmp_path / "o.csv", ["case", "other"]) is None


def test_optimum_plan_is_the_plant_run_of_its_feedforward(cache, tmp_path):
    p = plant_params()
    opt = cache.solve(p, THETA_F)[1]  # the other tests' solve
    assert opt.converged and len(cache.solved) == 1
    plan = optimum_plan(opt, p)
    h = 1e-3
    n_sub = substeps(h, plant_setup().h_int_max)
    lag = (0.0, 0.0)
    worst = 0.0
    for k in range(len(plan.t) - 1):
        # the feedforward is the optimum's command mid-step; the reference the plant's step
        assert (plan.tau1[k], plan.tau2[k]) == pytest.approx(
            command_at(opt, plan.t[k] + 0.5 * h), abs=1e-12)
        x = (plan.th1[k], plan.th2[k], plan.dth1[k], plan.dth2[k])
        nxt, lag, _ = plant_step(x, lag, plan.tau1[k], plan.tau2[k], p, h, n_sub)
        ref = (plan.th1[k + 1], plan.th2[k + 1], plan.dth1[k + 1], plan.dth2[k + 1])
        worst = max(worst, max(abs(a - b) for a, b in zip(nxt, ref)))
    assert worst <= 1e-12  # the reference is the model's own run of the feedforward
    assert max(map(abs, plan.tau1)) <= p.tau1_max and max(map(abs, plan.tau2)) <= p.tau2_max
    path = write_optimum_plan(tmp_path / "opt.csv", opt, p)
    back = parse_plan(path.read_text(), str(path))  # what golfrig experiment --plan reads
    assert back.t == plan.t and back.tau1 == plan.tau1 and back.th2 == plan.th2
    head = dict((k, v) for k, v, _ in back.header)
    assert math.isclose(float(head["oracle.v_max"]), opt.v_max, rel_tol=1e-12)
    assert float(head["model.m2"]) == p.m2
