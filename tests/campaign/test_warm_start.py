"""A warm-planned campaign (``[planning] warm = true``, :mod:`rigs.campaign.warm`): the same
rows on 1 and on 2 processes, each saying how it was planned, and the new keys checked.

Four light robots around the named one at 27 m/s on their models alone, one anchor,
t_end 4.5 s: a few seconds of planning and judging, one spawned worker.
"""

from __future__ import annotations

import csv
import json

import pytest

from rigs.campaign.report import result_row
from rigs.campaign.runner import CampaignError, load_campaign, run_campaign
from rigs.campaign.warm import choose_anchors, run_warm

FILE = """format_version = 1
name = "warm"
[base]
mode = "planned"
variant = "light"
v_x = 27.0
t_end = 4.5
uncertainty = ["none"]
[axes]
"plant.m2" = [0.3125, 0.3175, 0.329, 0.3225]
[planning]
warm = true
anchors = 1
"""


def _rows(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _same(row: dict) -> dict:
    return {k: str(v) for k, v in row.items() if k != "seconds"}  # wall time: differs


def test_one_and_two_processes_give_the_same_rows(tmp_path, built_fmus):
    f = tmp_path / "warm.toml"
    f.write_text(FILE)
    camp = load_campaign(f)
    run_campaign(camp, tmp_path / "p1", 1, fmus=built_fmus, figures=False,
                 log=lambda *_a: None)
    one = _rows(tmp_path / "p1" / "results.csv")
    schema = json.loads((tmp_path / "p1" / "results.schema.json").read_text())
    assert [c["name"] for c in schema["fields"]] == list(one[0])  # the new columns too
    got = []  # the same two phases on 2 processes (the reports: the runner's, above)
    run_warm(load_campaign(f), load_campaign(f).cases,
             {k: str(v) for k, v in built_fmus.items()}, 2, got.append)
    two = {r["key"]: _same({**dict.fromkeys(one[0], ""), **result_row(r)}) for r in got}
    # neighbours fixed by the cases, not by who finished first: the same rows
    assert two == {r["case"]: _same(r) for r in one}
    paths = [r["plan_path"] for r in one]
    order = choose_anchors(load_campaign(f).cases, 1)  # unplanned cases
    assert [order[i] == () for i in range(4)].count(True) == 1  # one anchor
    assert all(p == "full" for i, p in enumerate(paths) if order[i] == ())
    assert "warm" in paths  # the neighbours of the named robot start from its plan
    assert all(int(r["plan_runs"]) >= 1 for r in one)


@pytest.mark.parametrize("table, text, says", [
    ("[planning]", "warm = 1", "allowed true or false"),
    ("[planning]", "anchors = 0", "allowed an integer >= 1"),
    ("[planning]", "seed = 3", "unknown key"),
    ("[fmus]", "native = true\ncontroller = \"tracking\"", "the native FMUs are golfrig's"),
    ("[fmus]", "native = \"yes\"", "allowed true or false"),
])
def test_the_new_keys_are_checked(tmp_path, table, text, says):
    f = tmp_path / "c.toml"
    f.write_text(f"format_version = 1\n{table}\n{text}\n")
    with pytest.raises(CampaignError, match=says):
        load_campaign(f)


def test_native_refuses_a_plant_fmu_given(tmp_path, built_fmus):
    f = tmp_path / "c.toml"
    f.write_text(f"format_version = 1\n[fmus]\nnative = true\n"
                 f"plant_fmu = \"{built_fmus['plant']}\"\n")
    with pytest.raises(CampaignError, match="plant_fmu gives another file"):
        load_campaign(f)
