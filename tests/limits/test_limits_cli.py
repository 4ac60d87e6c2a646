"""``golfrig limits`` as a user meets it: the JSON answer, the exit status, the outputs.

The solves run on a coarse pre-impact grid (--pre-impact --n-pre 40 --substeps 3, a few
seconds each): it checks the command and the direction of the bound, not the number (its
node defects are ~0.45 rad in the stop, which the text flags); the numbers of the default
grid are in docs/limits.md.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_main

from fmu_src.model.params import plant_params

pytest.importorskip("casadi")  # the `limits` extra (pyproject.toml)

COARSE = ("limits", "--pre-impact", "--n-pre", "40", "--substeps", "3")
KEYS = {"v_max", "feasible", "binding", "solver", "v_requested"}


def test_light_club_feasible_at_27_json_outputs_witness(capsys, tmp_path):
    """The light club: the planner's passing 27.0 m/s swing is a lower bound on v_max, so a
    converged optimum below it would be wrong; the optimum keeps the limits."""
    # a 60-interval grid: on 40 the witness at 27 m/s ran out of iterations once the stop
    # limit became 5 x tau2_max (issue 21 item 6) instead of 300 N.m
    n = 60
    rc, out, err = run_main(capsys, *COARSE[:2], "--n-pre", str(n), *COARSE[4:], "--json",
                            "--v-x", "27", "--out", tmp_path, "--witness")
    assert rc == 0, err
    ans = json.loads(out)
    assert KEYS <= set(ans)
    assert ans["feasible"] is True and ans["v_requested"] == 27.0
    assert ans["v_max"] >= 27.0 and ans["scope"] == "pre-impact only"
    assert ans["solver"]["status"] == "Solve_Succeeded" and ans["solver"]["iterations"] > 0
    assert "theta1_min" in ans["binding"]
    assert json.loads((tmp_path / "limits.json").read_text()) == ans
    head, *rows = (tmp_path / "limits.csv").read_text().splitlines()
    assert head.startswith("time [s],phase [1],theta1 [rad]") and len(rows) == n + 1
    table = np.array([[float(v) for v in r.split(",")] for r in rows])
    p = plant_params()
    assert p.theta1_min - 1e-6 <= table[:, 2].min() and table[:, 2].max() <= p.theta1_max
    assert np.abs(table[:, 6]).max() <= p.tau1_max * (1 + 1e-9)
    assert np.abs(table[:, 7]).max() <= p.tau2_max * (1 + 1e-9)
    assert np.abs(table[:, 8]).max() <= 5 * p.tau2_max * (1 + 1e-6)  # stop peak, at nodes
    assert (tmp_path / "limits.png").stat().st_size > 0
    # the witness: a swing of the grid that hits at exactly the requested speed
    assert ans["witness"]["found"] is True
    _, *wrows = (tmp_path / "witness.csv").read_text().splitlines()
    assert float(wrows[n].split(",")[-1]) == pytest.approx(27.0, abs=1e-6)  # v_x at impact


def test_infeasible_request_exits_3_with_the_bound(capsys):
    rc, out, err = run_main(capsys, *COARSE, "--v-x", "99")
    assert rc == 3, err
    assert "v_x = 99 m/s: infeasible: v_max = " in out


def test_not_converged_is_null_not_false(capsys):
    rc, out, _ = run_main(capsys, *COARSE, "--json", "--max-iter", "3")
    assert rc == 1
    ans = json.loads(out)
    assert ans["feasible"] is None and ans["v_max"] is None
    assert ans["solver"]["status"] == "Maximum_Iterations_Exceeded"


@pytest.mark.parametrize("argv, words", [
    (("--param", "l1=99"), "l1 = '99' m is outside the allowed range"),
    (("--param", "nope=1"), "'nope' is not a plant parameter"),
    (("--v-x", "0.01"), "v_x = 0.01 m/s is outside the allowed range"),
    (("--n-pre", "0"), "0 is outside the allowed range [1, 2000]"),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, words):
    rc, out, err = run_main(capsys, "limits", *argv)
    assert rc == 2 and out == ""
    assert words in err.strip().splitlines()[-1]  # one line (after argparse's usage lines)


def test_an_out_folder_in_use_is_refused_before_any_work(capsys, tmp_path):
    from rigs.outputs.atomic import folder_lock

    with folder_lock(tmp_path, "--out"):
        rc, out, err = run_main(capsys, *COARSE, "--out", tmp_path)
    assert rc == 2 and out == ""
    assert "another golfrig run" in err and not (tmp_path / "limits.csv").exists()
