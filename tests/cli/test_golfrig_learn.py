"""``golfrig learn`` through the FMUs (issue 21 item 3), kept short: two swings of 1.5 s."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import pytest
from conftest import run_main

from rigs.cli.learn import KNOBS, convergence_plot, learning_rows
from rigs.plan.learn import learn
from rigs.plan.reference import simulate_sampled
from rigs.plan.scenarios import paper_scenario, plan

MISMATCH = ("--param", "m2=0.4277", "--model-param", "m2=0.329")  # club mass x1.3
#: planned mode's open-loop law (fixes 11 and 12 off), planned on the model alone (the
#: robust planner would find an open-loop plan within 2.5 % on that club): its first swing
#: on that club is far off, so the learning has something to learn in two swings
OPEN_LOOP = ("--gain", "speed_loop=0", "--gain", "start_push=0", "--uncertainty", "none")


def test_learn_through_the_fmus(capsys, built_fmus, tmp_path):
    out = tmp_path / "out"
    rc, stdout, err = run_main(capsys, "learn", "--iterations", "2", "--t-end", "1.5",
                               *MISMATCH, *OPEN_LOOP, "--out", out, "--fmu-dir",
                               built_fmus["plant"].parent, "--quiet", "--no-plots")
    # the 1.5 s run cannot judge the finish (settle_by 4 s): the speed decides
    assert rc == 0, err
    with open(out / "learning.csv", newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    assert header[0] == "iteration"
    for k in KNOBS:
        assert any(h.startswith(f"{k} [") for h in header), k
    for col in ("v_x [m/s]", "speed_error [%]", "finish_error [rad]", "margin_speed [%]",
                "margin_finish [s]", "margin_shoulder_range [deg]", "passed [1]"):
        assert col in header
    assert [r[0] for r in rows[1:]] == ["1", "2"]
    speed = header.index("speed_error [%]")
    assert float(rows[1][speed]) < -90.0 and abs(float(rows[2][speed])) <= 0.5
    meta = json.loads((out / "metrics.json").read_text())
    assert {"plan", "metrics", "requirements", "model", "learning"} <= set(meta)
    assert meta["learning"]["swings"] == 2  # (the finish: not reached in 1.5 s)
    assert meta["plan"]["E_margin"] == pytest.approx(
        meta["learning"]["iterations"][-1]["knobs"]["E_margin"])
    assert (out / "swing.csv").is_file() and "learning (one swing per row)" in stdout


@pytest.mark.parametrize("argv", [("--iterations", "0"), ("--mode", "literal"),
                                  ("--t-end", "-1")])
def test_bad_input_exits_2(capsys, tmp_path, argv):
    rc, _, err = run_main(capsys, "learn", *argv, "--out", tmp_path / "out", "--fmu-dir",
                          tmp_path / "fmus", "--quiet", "--no-plots")
    assert rc == 2 and "golfrig learn" in err


def test_learning_csv_and_convergence_plot(tmp_path):
    """The CSV rows and the PNG of a learning run on the sampled reference."""
    base = plan(paper_scenario(), log=lambda *a: None)
    sc = replace(paper_scenario(plant=dict(d1=0.128), model=dict(d1=0.064)), pc=base.pc,
                 plan=base.plan)
    recs = learn(sc, lambda s: simulate_sampled(s.pc, s.model, s.setup, h=s.h,
                                                t_end=s.t_end, plant=s.pm))
    header, rows = learning_rows(recs)
    assert len(rows) == len(recs) and all(len(r) == len(header) for r in rows)
    png = convergence_plot(recs, tmp_path / "learning.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
