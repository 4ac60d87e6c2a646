"""golfrig campaign with a vendor plant (the AcmeArm C FMU of tests/fixtures and its SSP
mapping) and the master's coupling as an axis: each case's numbers are the ones `golfrig
swing --plant FMU --mapping SSD [--coupling C]` prints; a bad vendor plant or mapping is
refused before any case runs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import run_main

from rigs.campaign import runner as campaign

FIX = Path(__file__).resolve().parents[1] / "fixtures" / "vendor_plant"
ACME, ACME_FLIPPED = FIX / "acme_arm.ssd", FIX / "acme_arm_flipped.ssd"

# t_end 1.6 s: past the impact (about 1.2 s at 22 m/s); omega and dE_finish given, so the
# planner searches E_margin only (a short test)
TEXT = """\
format_version = 1
name = "vendor"
[fmus]
plant = "vendor"
vendor_fmu = "{fmu}"
mapping = "{ssd}"
[base]
v_x = 22.0
t_end = 1.6
[base.gains]
omega = 7.0
dE_finish = 10.0
[axes]
coupling = {couplings}
"""


def _write(tmp_path, fmu, ssd=ACME, couplings='["gauss-seidel", "jacobi"]', extra="",
           name="c.toml"):
    p = tmp_path / name
    p.write_text(TEXT.format(fmu=fmu, ssd=ssd, couplings=couplings) + extra)
    return p


def _rows(path):
    with path.open(newline="") as f:
        return {r["case"]: r for r in csv.DictReader(f)}




def test_vendor_campaign_equals_golfrig_swing_and_varies_the_coupling(tmp_path, vendor,
                                                                      built_fmus, capsys):
    fmu_dir = built_fmus["plant"].parent
    # uncertainty none (here and in the swing): the ladders on the model plan each case for
    # its coupling; the robust search's corner runs of the jacobi case go through the
    # delayed loop's Python steps (~11 s a plan, ~20 s of this test) and robust plans are
    # not what this test is about (tests/plan/test_robust.py, test_timing.py)
    src = _write(tmp_path, vendor[2])
    src.write_text(src.read_text().replace("t_end = 1.6\n",
                                           't_end = 1.6\nuncertainty = ["none"]\n'))
    out = tmp_path / "out"
    rc, stdout, err = run_main(capsys, "campaign", src, "--out", out, "--fmu-dir", fmu_dir,
                           "--no-figures")
    assert rc in (campaign.EXIT_OK, campaign.EXIT_FAILED), err
    # the pre-check ran once (one plant reference, one macro step), before the cases
    assert stdout.count("passes the contract check and its probe") == 1, stdout
    rows = _rows(out / campaign.RESULTS)
    assert list(rows) == ["coupling=gauss-seidel", "coupling=jacobi"]
    for row in rows.values():
        assert row["error"] == "", row["error"]  # the mapping reached the runs
    # one case against golfrig swing: the jacobi one (the vendor plant and the coupling)
    row = rows["coupling=jacobi"]
    sw = tmp_path / "swing"
    rc_sw, _, err = run_main(capsys, "swing", "--plant", vendor[2], "--mapping", ACME, "--v-x",
                         "22", "--t-end", "1.6", "--gain", "omega=7", "--gain",
                         "dE_finish=10", "--uncertainty", "none", "--coupling", "jacobi",
                         "--out", sw, "--fmu-dir", fmu_dir, "--quiet", "--no-plots")
    assert rc_sw in (0, 3), err  # ran to its end (3: a requirement failed)
    meta = json.loads((sw / "metrics.json").read_text())
    assert meta["plant_links"]["check"]["errors"] == 0  # swing's own pre-check passed
    assert len(meta["requirements"]) == len(campaign.REQUIREMENTS)
    for v in meta["requirements"]:
        # same planner, vendor FMU, mapping, master and coupling: identical numbers
        cells = campaign.verdict_cells(v)
        assert {k: row[k] for k in cells} == cells, v["name"]
        want = {True: "PASS", False: "FAIL"}.get(v["passed"], "N/A")
        assert row[f"{v['name']}.verdict"] == want, v["name"]
    assert (row["verdict"] == "PASS") == (rc_sw == 0)  # same overall verdict
    speeds = {k: float(r["speed.value"]) for k, r in rows.items()}
    # jacobi feeds the plant the command of the previous state (one step of input delay):
    # the two runs differ, and each, planned for its own coupling (docs/model.md,
    # "Timing"), meets the speed (planned for gauss-seidel, the jacobi run was > 0.01 % off)
    assert speeds["coupling=jacobi"] != speeds["coupling=gauss-seidel"], speeds
    assert all(r["speed.verdict"] == "PASS" for r in rows.values()), speeds


def test_flipped_mapping_is_refused_before_any_case(tmp_path, vendor, built_fmus, capsys):
    # names and units are right, the wrist-torque sign is wrong: only the probe sees it
    src = _write(tmp_path, vendor[2], ACME_FLIPPED)
    out = tmp_path / "out"
    rc, _, err = run_main(capsys, "campaign", src, "--out", out, "--fmu-dir",
                      built_fmus["plant"].parent)
    assert rc == campaign.EXIT_USAGE, err
    assert "fails golfrig swing's contract check" in err and "no case was run" in err, err
    assert "ERROR   tau2: " in err and "sign flip" in err, err  # the checker's finding
    assert not (out / campaign.RESULTS).exists()  # nothing ran


@pytest.mark.parametrize("what,words,line", [
    ("bad mapping", ["fmus.mapping", "cannot use the mapping", "not well-formed XML"], 6),
    ("broken FMU", ["fmus.vendor_fmu", "unreadable FMU"], 5),
    ("plant axis", ["axes.plant.m1", "a vendor plant takes its parameters from its mapping"],
     15),
    ("mismatch", ["base.mismatch.mass_error", "the vendor's robot is its own"], 16),
    ("tracking", ["fmus.controller", "'tracking'", "energy controller"], 5),
])
def test_bad_vendor_settings_are_refused_with_key_and_line(tmp_path, vendor, capsys, what,
                                                           words, line):
    fmu, ssd, extra, text = vendor[2], ACME, "", None
    if what == "bad mapping":
        ssd = tmp_path / "bad.ssd"
        ssd.write_text("this is not XML <")
    elif what == "broken FMU":
        fmu = tmp_path / "broken.fmu"
        fmu.write_bytes(b"not a zip archive")
    elif what == "plant axis":
        extra = '"plant.m1" = [1.0]\n'
    elif what == "mismatch":
        extra = "[base.mismatch]\nmass_error = 0.1\n"
    elif what == "tracking":
        text = _write(tmp_path, fmu).read_text().replace('plant = "vendor"\n',
                                                        'plant = "vendor"\ncontroller = '
                                                        '"tracking"\n')
    src = _write(tmp_path, fmu, ssd, extra=extra)
    if text is not None:
        src.write_text(text)
    out = tmp_path / "out"
    rc, _, err = run_main(capsys, "campaign", src, "--out", out, "--fmu-dir",
                      tmp_path / "nofmus")
    assert rc == campaign.EXIT_USAGE, err  # refused while loading: no FMU built, none run
    for w in words:
        assert w in err, err
    assert f"{src}:{line}:" in err, err
    assert not (out / campaign.RESULTS).exists()
