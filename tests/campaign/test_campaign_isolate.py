"""golfrig campaign with the plant FMU isolated (``[fmus] isolate = true``, ``golfrig
campaign --isolate``): a vendor plant that segfaults in ``fmi2DoStep`` makes its case an
ERROR naming the signal and the time, and the campaign goes on to the next case.

The vendor FMU crashes at t = 0.31 s (tests/fixtures/build_crashing.py): the case with
t_end = 0.2 s ends before, the one with 0.5 s does not. E_margin given: no planner run.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from conftest import run_main

from rigs.campaign import runner as campaign

FIX = Path(__file__).resolve().parents[1] / "fixtures"
TEXT = """\
format_version = 1
name = "crash"
[fmus]
plant = "vendor"
vendor_fmu = "{fmu}"
mapping = "{ssd}"
{isolate}
[base]
v_x = 22.0
[base.gains]
E_margin = 1.011
omega = 7.0
dE_finish = 10.0
[axes]
t_end = [0.5, 0.2]
"""


def _write(tmp_path, fmu, isolate="isolate = true"):
    p = tmp_path / "c.toml"
    p.write_text(TEXT.format(fmu=fmu, ssd=FIX / "vendor_plant" / "acme_arm.ssd",
                             isolate=isolate))
    return p


@pytest.mark.parametrize("how", ["file", "option"])
def test_a_segfaulting_case_is_an_error_and_the_campaign_goes_on(tmp_path, crashing,
                                                                built_fmus, capsys, how):
    src = _write(tmp_path, crashing["segv"], "isolate = true" if how == "file" else "")
    out = tmp_path / "out"
    rc, stdout, err = run_main(capsys, "campaign", src, "--out", out, "--fmu-dir",
                               built_fmus["plant"].parent, "--no-figures",
                               *(["--isolate"] if how == "option" else []))
    assert rc == campaign.EXIT_FAILED, err  # a case errored; the campaign itself finished
    assert "each case's plant FMU in a child process" in stdout
    with (out / campaign.RESULTS).open(newline="") as f:
        rows = {r["case"]: r for r in csv.DictReader(f)}
    assert list(rows) == ["t_end=0.5", "t_end=0.2"]  # both cases, the one after the crash too
    crash = rows["t_end=0.5"]
    assert crash["verdict"] == "ERROR"
    assert crash["error"] == ("co-simulation: [plant] plant FMU crashed: signal 11 (SIGSEGV) "
                              "in fmi2DoStep at t = 0.31 s (it ran in a child process)")
    assert rows["t_end=0.2"]["error"] == "" and rows["t_end=0.2"]["verdict"] != "ERROR"


@pytest.mark.parametrize("isolate,words", [
    ('isolate = "yes"', ["fmus.isolate", "allowed true or false"]),
    ("isolate = 1", ["fmus.isolate", "allowed true or false"]),
])
def test_a_bad_isolate_setting_is_refused_with_key_and_line(tmp_path, vendor, capsys,
                                                            isolate, words):
    src = _write(tmp_path, vendor[2], isolate)
    rc, _, err = run_main(capsys, "campaign", src, "--out", tmp_path / "out", "--fmu-dir",
                          tmp_path / "nofmus")
    assert rc == campaign.EXIT_USAGE and f"{src}:7:" in err, err
    for w in words:
        assert w in err, err


def test_isolate_is_refused_for_a_hil_plant(tmp_path, capsys):
    src = tmp_path / "h.toml"
    src.write_text('format_version = 1\n[fmus]\nplant = "hil"\nisolate = true\n'
                   "[base]\nt_end = 0.1\n")
    rc, _, err = run_main(capsys, "campaign", src, "--out", tmp_path / "out", "--fmu-dir",
                          tmp_path / "nofmus")
    assert rc == campaign.EXIT_USAGE and "isolation runs the plant FMU" in err, err
    assert len(err.strip().splitlines()) == 1, err
