"""golfrig campaign (rigs.campaign.runner): a tiny campaign end to end through the real FMUs, its
table against the same cases run one by one with the scenario API, resume, bad files."""

from __future__ import annotations

import csv
import math
import xml.etree.ElementTree as ET

import pytest

from rigs.campaign import runner as campaign
from rigs.cli.main import main
from rigs.plan.scenarios import paper_scenario, run_swing
from rigs.verify.requirements import SwingSpec, evaluate, failures

TINY = """\
format_version = 1
name = "tiny"

[base]
mode = "planned"
h = 0.001
t_end = 2.0

[base.gains]
omega = 7.0        # given: the planner searches E_margin and the backswing only (cheaper)
dE_finish = 10.0

[axes]
v_x = [20.0, 22.0]

[requirements]
stop_peak_max = 300.0
speed_rel = {speed_rel}
"""
GAINS = {"omega": 7.0, "dE_finish": 10.0}  # TINY's [base.gains], for the scenario API's runs


def _write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _rows(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _quiet(*_a, **_k):
    return None


def test_tiny_campaign_matches_one_by_one_and_resumes(tmp_path, built_fmus, capsys):
    # speed_rel = 1e-6 makes the speed requirement fail (no planner hits v_x to 1 ppm):
    # the campaign must report that failure as exit 3 with the requirement's text
    src = _write(tmp_path, TINY.format(speed_rel=1e-6))
    out = tmp_path / "out"
    # --no-figures: matplotlib was ~70 % of this test (the figures and their links:
    # test_funnel_from_the_file_judges_the_swing_against_its_reference)
    argv = ["campaign", str(src), "--out", str(out), "--no-figures", "--processes", "2",
            "--fmu-dir", str(built_fmus["plant"].parent)]
    assert main(argv) == campaign.EXIT_FAILED  # ran, and a requirement failed
    rows = _rows(out / campaign.RESULTS)
    assert [r["v_x"] for r in rows] == ["20.0", "22.0"]  # file order, one row per case
    for r in rows:
        sc = paper_scenario("planned", v_x=float(r["v_x"]), h=1e-3, t_end=2.0, gains=GAINS)
        rep = run_swing(sc, built_fmus["plant"], built_fmus["controller"], None, plots=False,
                        log=_quiet)
        assert rep.verdicts, rep.table
        # the swing's own verdicts, re-judged with the campaign's [requirements] overrides
        verdicts = evaluate(rep.result.data, sc.pc, sc.pm,
                            SwingSpec(speed_rel=1e-6, stop_peak_max=300.0))
        assert [v.value for v in verdicts] == [v.value for v in rep.verdicts]  # same swing
        for v in verdicts:
            # same planner, same FMUs, same master: the numbers must be identical (not close)
            cells = campaign.verdict_cells(v)
            assert {k: r[k] for k in cells} == cells, v.name
            want = {True: "PASS", False: "FAIL"}.get(v.passed, "N/A")
            assert r[f"{v.name}.verdict"] == want, v.name
            assert r[f"{v.name}.margin"] != "-0.0" and campaign.UNITS[v.name] == v.unit
        assert r["finish.verdict"] == "N/A"  # the 2 s run ends before settle_by: not judged
        assert failures(verdicts) == ["speed"]  # only the 1 ppm speed band fails
        assert r["verdict"] == "FAIL" and r["failed"].startswith("speed: v_x at impact")
    root = ET.parse(out / campaign.JUNIT).getroot()
    assert root.tag == "testsuites" and root.get("tests") == "2"
    suite = root.find("testsuite")
    assert suite.get("tests") == "2" and suite.get("failures") == "2"
    assert suite.get("timestamp") and suite.get("timestamp") == root.get("timestamp")
    cases = suite.findall("testcase")
    assert [c.get("name") for c in cases] == [r["case"] for r in rows]
    for c, r in zip(cases, rows):  # each failure carries the failed requirement's text
        assert c.find("failure").text.startswith("speed: v_x at impact")
        props = {p.get("name"): p.get("value") for p in c.findall("properties/property")}
        assert props["v_x [m/s]"] == r["v_x"] and props["speed.verdict"] == "FAIL"
        assert props["speed.margin [%]"] == r["speed.margin"]
        assert props["shoulder_range.value_min [deg]"] == r["shoulder_range.value_min"]
    # results.csv's sidecar schema: every column, in order, with its type and unit
    import json
    schema = json.loads((out / campaign.SCHEMA).read_text())
    fields = {f["name"]: f for f in schema["fields"]}
    assert [f["name"] for f in schema["fields"]] == list(rows[0])
    assert fields["v_x"]["unit"] == "m/s" and fields["speed.margin"]["unit"] == "%"
    assert fields["shoulder_range.limit_max"] == {
        "name": "shoulder_range.limit_max", "type": "number", "unit": "deg",
        "description": "shoulder_range: limit max"}
    for r in rows:  # typed: every number column reads as a float
        for name, f in fields.items():
            if f["type"] == "number" and r[name] != "":
                float(r[name])
    report = (out / campaign.REPORT).read_text()
    assert "| speed | % | 2 | 0 | 0.0 % |" in report  # pass rate of the failing requirement

    # resume: a re-run computes nothing and says so; the table is unchanged
    before = (out / campaign.RESULTS).read_text()
    capsys.readouterr()
    assert main(argv) == campaign.EXIT_FAILED
    text = capsys.readouterr()
    assert "resuming: 2 of 2 cases already" in text.out
    assert "[1/" not in text.err  # no case ran
    assert (out / campaign.RESULTS).read_text() == before

    # an interrupted run's table (one row kept, the last line cut short) resumes to the same
    lines = before.splitlines(keepends=True)
    (out / campaign.RESULTS).write_text(lines[0] + lines[1] + lines[2][:40])
    assert main(argv[:-4] + ["--processes", "1"] + argv[-2:]) == campaign.EXIT_FAILED
    text = capsys.readouterr()
    assert "resuming: 1 of 2 cases already" in text.out and "[1/1] cases done" in text.err
    after = _rows(out / campaign.RESULTS)
    keep = ("case", "verdict", "failed") + tuple(
        c for q in campaign.REQUIREMENTS for c in campaign.requirement_columns(q)
        if not c.rpartition(".")[2].startswith("limit"))
    # the re-run case is deterministic: the same numbers as the uninterrupted run
    assert [{k: r[k] for k in keep} for r in after] == [{k: r[k] for k in keep} for r in rows]


def test_passing_campaign_exits_0(tmp_path, built_fmus):
    # a 50 % speed band is met by any planned swing that hits at all
    src = _write(tmp_path, TINY.format(speed_rel=0.5).replace("[20.0, 22.0]", "[20.0]"))
    out = tmp_path / "out"
    assert main(["campaign", str(src), "--out", str(out), "--no-figures", "--fmu-dir",
                 str(built_fmus["plant"].parent)]) == campaign.EXIT_OK
    (row,) = _rows(out / campaign.RESULTS)
    assert row["verdict"] == "PASS" and abs(float(row["speed.value"])) <= 50.0


BAD = [  # (file text, words the message must hold, line number it must name)
    ("format_version = 1\n[axes]\nv_x = [20.0 25.0]\nvariant = [\"light\"]\n",
     ["not valid TOML", "line 3"], None),
    ("format_version = 2\n", ["format_version", "reads format_version = 1"], 1),
    ("format_version = 1\n[axes]\nv_x = [20.0]\n\"plant.m9\" = [1.0]\n",
     ["axes.plant.m9", "unknown plant parameter 'm9'"], 4),
    ("format_version = 1\n[axes]\nspeed = [20.0]\n", ["axes.speed", "unknown parameter"], 3),
    ("format_version = 1\n\n[axes]\nv_x = {start = 27.0, stop = 20.0, step = 1.0}\n",
     ["axes.v_x", "impossible range", "stop = 20.0 < start = 27.0"], 4),
    ("format_version = 1\n[axes]\nv_x = {start = 20.0, stop = 27.0, step = 0.0}\n",
     ["axes.v_x", "step = 0.0"], 3),
    ("format_version = 1\n[axes]\nv_x = [20.0, 900.0]\n", ["axes.v_x", "v_x", "900"], 3),
    ("format_version = 1\n[base]\nt_end = 1.0\n[base.gains]\nK_zz = 1.0\n",
     ["base.gains.K_zz", "unknown gains parameter"], 5),
    ("format_version = 1\n[requirements]\nspeed_rel = -1.0\n",
     ["requirements.speed_rel", "-1.0", ">= 0"], 3),
    ("format_version = 1\n[requirements]\nspeed_band = 0.1\n",
     ["requirements.speed_band", "unknown requirement setting"], 3),
    ("format_version = 1\n[draws]\nn = 3\nseed = 1\nv_x = {dist = \"uniform\", low = 25.0, "
     "high = 20.0}\n", ["draws.v_x", "impossible range"], 5),
    # the master's coupling: key, value and the allowed values
    ("format_version = 1\n[axes]\ncoupling = [\"gauss-seidel\", \"rk4\"]\n",
     ["axes.coupling", "'rk4'", "allowed ['gauss-seidel', 'jacobi']"], 3),
    ("format_version = 1\n[base]\nt_end = 1.0\ncoupling = \"Jacobi\"\n",
     ["base.coupling", "'Jacobi'", "allowed ['gauss-seidel', 'jacobi']"], 4),
    ("format_version = 1\n[fmus]\nplant = \"hil\"\n[axes]\ncoupling = [\"jacobi\"]\n",
     ["axes.coupling", "'jacobi'", "gauss-seidel"], 5),  # a hardware link cannot
    # a vendor plant's keys: only with plant = "vendor", which needs its FMU
    ("format_version = 1\n[fmus]\nmapping = \"acme.ssd\"\n",
     ["fmus.mapping", "for a vendor plant"], 3),
    ("format_version = 1\n[fmus]\nplant = \"vendor\"\n",
     ["fmus.plant", "needs vendor_fmu"], 3),
    ("format_version = 1\n[fmus]\nplant = \"vendor\"\nvendor_fmu = \"nope.fmu\"\n",
     ["fmus.vendor_fmu", "no such FMU file"], 4),
]


@pytest.mark.parametrize("text,words,line", BAD)
def test_bad_file_is_refused_before_any_case_with_key_and_line(tmp_path, capsys, text, words,
                                                               line):
    src = _write(tmp_path, text)
    out = tmp_path / "out"
    # exit 2 and a message naming the key (and its line); no FMU is needed to refuse it
    assert main(["campaign", str(src), "--out", str(out), "--fmu-dir",
                 str(tmp_path / "nofmus")]) == campaign.EXIT_USAGE
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    if line is not None:
        assert f"{src}:{line}:" in err, err
    assert not (out / campaign.RESULTS).exists()  # nothing ran
    assert not (tmp_path / "nofmus").exists() or not any((tmp_path / "nofmus").iterdir())


def test_grid_and_draws_expand_reproducibly(tmp_path):
    text = ("format_version = 1\n[base]\nt_end = 1.0\n[axes]\n"
            "v_x = {start = 20.0, stop = 21.0, step = 0.5}\nvariant = [\"light\", \"heavy\"]\n"
            "[draws]\nn = 2\nseed = 7\n\"plant.m2\" = {dist = \"normal\", mean = 0.5, "
            "sd = 0.01}\n")
    a = campaign.load_campaign(_write(tmp_path, text))
    b = campaign.load_campaign(_write(tmp_path, text, "d.toml"))
    assert len(a.cases) == 3 * 2 * 2  # grid crossed with the draws (zipped)
    assert [c.key for c in a.cases] == [c.key for c in b.cases]  # seeded: reproducible
    m2 = {c.values["plant.m2"] for c in a.cases}
    assert len(m2) == 2 and all(abs(v - 0.5) < 0.1 for v in m2)  # 10 sd: a broken draw
    assert all(c.scenario.pm.m2 == c.values["plant.m2"] for c in a.cases)  # reaches the plant
    assert math.isclose(a.cases[-1].scenario.pc.v_x, 21.0)  # range stop included


SIGINT_CAMPAIGN = TINY.format(speed_rel=5e-3).replace("[20.0, 22.0]",
                                                      "[20.0, 21.0, 22.0, 23.0]")


@pytest.fixture(scope="module")
def sigint_whole(tmp_path_factory, built_fmus):
    """The uninterrupted run of SIGINT_CAMPAIGN (one process: its cases are deterministic,
    the table is the same on any number of processes), made once for both SIGINT tests:
    (exit status, results.csv)."""
    tmp = tmp_path_factory.mktemp("sigint_whole")
    rc = main(["campaign", str(_write(tmp, SIGINT_CAMPAIGN)), "--out", str(tmp / "whole"),
               "--fmu-dir", str(built_fmus["plant"].parent), "--processes", "1", "--quiet",
               "--no-figures"])
    return rc, tmp / "whole" / campaign.RESULTS


@pytest.mark.parametrize("processes", [1, 2])
def test_sigint_mid_campaign_then_resume_equals_uninterrupted(tmp_path, built_fmus,
                                                             processes, sigint_whole):
    # on 2 processes this process runs cases beside a spawned worker: SIGINT here must
    # still stop both at once and keep only finished cases
    import signal
    import subprocess
    import sys
    from pathlib import Path

    src = _write(tmp_path, SIGINT_CAMPAIGN)
    fmu_dir = str(built_fmus["plant"].parent)
    root = Path(__file__).resolve().parents[2]

    def cmd(out):
        return [sys.executable, "-m", "rigs.cli.main", "campaign", str(src), "--out", str(out),
                "--fmu-dir", fmu_dir, "--processes", str(processes), "--no-figures"]

    p = subprocess.Popen(cmd(tmp_path / "cut"), cwd=root, stderr=subprocess.PIPE, text=True)
    err = []
    for line in p.stderr:  # interrupt as soon as the first case is recorded
        err.append(line)
        if "[1/4] cases done" in line:
            p.send_signal(signal.SIGINT)
            break
    rest = p.communicate(timeout=120)[1]
    assert p.returncode == 130, "".join(err) + rest  # the project's SIGINT status
    assert "run the same command again to resume" in rest
    kept = _rows(tmp_path / "cut" / campaign.RESULTS)
    assert 1 <= len(kept) < 4  # the finished case(s) kept, the rest not run
    again = subprocess.run(cmd(tmp_path / "cut"), cwd=root, capture_output=True, text=True,
                           timeout=300)
    assert f"resuming: {len(kept)} of 4 cases already" in again.stdout, again.stdout
    assert f"[{4 - len(kept)}/{4 - len(kept)}] cases done" in again.stderr  # only the rest ran
    whole_rc, whole_csv = sigint_whole
    assert again.returncode == whole_rc
    keep = ("case", "verdict", "failed") + tuple(
        c for q in campaign.REQUIREMENTS for c in campaign.requirement_columns(q)
        if not c.rpartition(".")[2].startswith("limit"))
    cut = [{k: r[k] for k in keep} for r in _rows(tmp_path / "cut" / campaign.RESULTS)]
    full = [{k: r[k] for k in keep} for r in _rows(whole_csv)]
    assert cut == full  # deterministic cases: the resumed table is the uninterrupted one


def test_documented_example_and_shipped_campaign_load():
    import re
    import tempfile
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    block = re.search(r"```toml\n(.*?)```", (root / "docs" / "campaign.md").read_text(),
                      re.S).group(1)
    with tempfile.TemporaryDirectory() as tmp:
        # the block's funnel reads ref.csv next to the file: a 0..6 s theta reference
        (Path(tmp) / "ref.csv").write_text("time [s],theta [rad]\n0.0,-1.0\n6.0,4.1\n")
        doc = campaign.load_campaign(_write(Path(tmp), block))
    # 3 speeds x 2 clubs x 5 gains (0.5..0.9 step 0.1, stop included) x 20 draws
    assert len(doc.cases) == 600 and doc.cases[0].spec.check_slew is True
    assert doc.requirements[-1] == "tube_theta"  # the documented funnel is a requirement
    assert doc.cases[0].spec.funnels[0].atol_t == 0.01
    shipped = campaign.load_campaign(root / "campaigns" / "speed_variant.toml")
    assert len(shipped.cases) == 6 and {c.scenario.t_end for c in shipped.cases} == {4.5}


def test_a_case_that_cannot_run_becomes_an_error_verdict_and_the_campaign_goes_on(tmp_path,
                                                                                 built_fmus):
    camp = campaign.load_campaign(_write(tmp_path, TINY.format(speed_rel=5e-3)))
    # a readable co-simulation FMU that is not a controller (the plant itself): it passes
    # the check before the run, and every case then fails in the master
    s = campaign.run_campaign(camp, tmp_path / "out", 1, plant_fmu=built_fmus["plant"],
                              controller_fmu=built_fmus["plant"], log=_quiet, figures=False)
    assert (s["cases"], s["failed"], s["passed"]) == (2, 2, 0)  # both ran, neither passed
    rows = _rows(tmp_path / "out" / campaign.RESULTS)
    assert [r["verdict"] for r in rows] == ["ERROR", "ERROR"]  # the second ran after the first
    assert all(r["error"].startswith("MasterError") for r in rows), rows[0]["error"]
    suite = ET.parse(tmp_path / "out" / campaign.JUNIT).getroot().find("testsuite")
    assert suite.get("errors") == "2" and len(suite.findall("testcase/error")) == 2
    assert "2 error" in (tmp_path / "out" / campaign.REPORT).read_text()


def test_unreadable_fmu_is_refused_before_any_case(tmp_path, built_fmus, capsys):
    bad = tmp_path / "broken.fmu"
    bad.write_bytes(b"not a zip archive")
    # named in the file: refused while loading, with the key and its line
    src = _write(tmp_path, TINY.format(speed_rel=5e-3).replace(
        "[base]", '[fmus]\ncontroller_fmu = "broken.fmu"\n\n[base]'))
    out = tmp_path / "out"
    assert main(["campaign", str(src), "--out", str(out), "--fmu-dir",
                 str(built_fmus["plant"].parent)]) == campaign.EXIT_USAGE
    err = capsys.readouterr().err
    assert f"{src}:5: fmus.controller_fmu" in err and "unreadable FMU" in err, err
    assert not (out / campaign.RESULTS).exists()  # nothing ran
    # given to run_campaign: refused before any case runs
    camp = campaign.load_campaign(_write(tmp_path, TINY.format(speed_rel=5e-3), "d.toml"))
    with pytest.raises(campaign.CampaignError, match="the controller FMU: .*unreadable FMU"):
        campaign.run_campaign(camp, tmp_path / "out2", 1, plant_fmu=built_fmus["plant"],
                              controller_fmu=bad, log=_quiet)
    assert not (tmp_path / "out2" / campaign.RESULTS).exists()


def test_funnel_from_the_file_judges_the_swing_against_its_reference(tmp_path, built_fmus):
    from rigs.cosim.results import write_csv

    # the reference: the same planned swing run once by the scenario API, its theta
    sc = paper_scenario("planned", v_x=22.0, h=1e-3, t_end=1.0, gains=GAINS)
    rep = run_swing(sc, built_fmus["plant"], built_fmus["controller"], None, plots=False,
                    log=_quiet)
    write_csv(tmp_path / "ref.csv", rep.result.data)
    text = (TINY.format(speed_rel=0.5).replace("t_end = 2.0", "t_end = 1.0")
            .replace("[20.0, 22.0]", "[22.0, 26.0]")
            + '\n[[funnel]]\nname = "tube_theta"\nsignal = "theta"\nreference = "ref.csv"\n'
              'atol_t = 0.005\natol = 0.02\n')
    camp = campaign.load_campaign(_write(tmp_path, text))
    assert camp.requirements[-1] == "tube_theta"
    s = campaign.run_campaign(camp, tmp_path / "out", 1, plant_fmu=built_fmus["plant"],
                              controller_fmu=built_fmus["controller"], log=_quiet)
    rows = {r["v_x"]: r for r in _rows(tmp_path / "out" / campaign.RESULTS)}
    # its own reference: inside the tube, margin about the value tolerance (0.02 rad)
    assert rows["22.0"]["tube_theta.verdict"] == "PASS"
    assert 0.0 < float(rows["22.0"]["tube_theta.margin"]) <= 0.02 + 1e-12
    # 4 m/s faster swings leave a 0.02 rad tube around the 22 m/s one
    assert rows["26.0"]["tube_theta.verdict"] == "FAIL"
    assert float(rows["26.0"]["tube_theta.value"]) > 0.0
    assert rows["26.0"]["verdict"] == "FAIL" and "tube_theta" in rows["26.0"]["failed"]
    # the failed case's swing figure and the tube's margin figure are in the report
    report = (tmp_path / "out" / campaign.REPORT).read_text()
    assert rows["26.0"]["figure"] and (tmp_path / "out" / rows["26.0"]["figure"]).is_file()
    assert f"]({rows['26.0']['figure']})" in report
    assert (tmp_path / "out" / "figures" / "margin_tube_theta.png").is_file()
    assert "| tube_theta | rad | 2 | 1 | 50.0 % |" in report
    assert s["cases"] == 2


def test_shipped_campaigns_load():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    sizes = {}
    for p in sorted((root / "campaigns").glob("*.toml")):
        sizes[p.stem] = len(campaign.load_campaign(p).cases)  # every shipped file is valid
    assert sizes["family_sweep"] >= 200  # the acceptance's campaign of >= 200 cases
    assert {"robustness_sweep", "hil_faults", "speed_variant"} <= set(sizes)


def test_coupling_axis_runs_each_case_with_its_coupling(tmp_path, built_fmus):
    # literal mode (no planner) and 0.6 s: a short run that still swings
    text = ("format_version = 1\n[base]\nmode = \"literal\"\nv_x = 22.0\nt_end = 0.6\n"
            "[axes]\ncoupling = [\"gauss-seidel\", \"jacobi\"]\nh = [0.001, 0.002]\n")
    camp = campaign.load_campaign(_write(tmp_path, text))
    assert [c.run["coupling"] for c in camp.cases] == ["gauss-seidel"] * 2 + ["jacobi"] * 2
    campaign.run_campaign(camp, tmp_path / "out", 1, plant_fmu=built_fmus["plant"],
                          controller_fmu=built_fmus["controller"], log=_quiet,
                          figures=False)
    rows = {(r["coupling"], r["h"]): r for r in _rows(tmp_path / "out" / campaign.RESULTS)}
    assert len(rows) == 4 and all(r["error"] == "" for r in rows.values())
    # each case is the scenario API's swing with that coupling and macro step, exactly
    for coupling, h in (("jacobi", "0.002"), ("gauss-seidel", "0.001")):
        sc = paper_scenario("literal", v_x=22.0, h=float(h), t_end=0.6)
        rep = run_swing(sc, built_fmus["plant"], built_fmus["controller"], None,
                        plots=False, log=_quiet, coupling=coupling)
        for v in rep.verdicts:
            cells = campaign.verdict_cells(v)
            assert {k: rows[coupling, h][k] for k in cells} == cells, v.name
    # one step of input delay changes the swing: the shoulder range used differs
    assert (rows["jacobi", "0.001"]["shoulder_range.value_min"]
            != rows["gauss-seidel", "0.001"]["shoulder_range.value_min"])


def test_cells_are_typed_ranges_split_and_round_off_is_zero():
    from rigs.verify.requirements import Verdict

    assert campaign.clean_margin(4e-16, 0.5, 0.5) == 0.0
    assert repr(campaign.clean_margin(-0.0)) == "0.0"
    assert campaign.clean_margin(-3e-14, 20000.0000000022, 20000.0) == 0.0  # slew's scale
    assert campaign.clean_margin(1e-6, 0.5, 0.5) == 1e-6  # a real margin is kept
    assert campaign.clean_margin(-math.inf, math.nan, 3.5) == -math.inf
    v = Verdict("shoulder_range", True, (-130.5, 197.25), (-190.0, 210.0), 12.75, "deg", "")
    assert campaign.verdict_cells(v) == {
        "shoulder_range.verdict": "PASS", "shoulder_range.value_min": "-130.5",
        "shoulder_range.value_max": "197.25", "shoulder_range.limit_min": "-190.0",
        "shoulder_range.limit_max": "210.0", "shoulder_range.margin": "12.75"}
    assert list(campaign.verdict_cells(v)) == campaign.requirement_columns("shoulder_range")
    w = Verdict("torque_limits", True, -4e-16, 0.0, 4e-16, "N.m", "")
    assert campaign.verdict_cells(w)["torque_limits.margin"] == "0.0"


def test_base_uncertainty_sets_the_set_each_case_is_planned_against(tmp_path):
    """Issue 21 item 1: a campaign file gives its own uncertainty set as golfrig swing
    --uncertainty does; a bad item is refused while loading, naming the key."""
    src = _write(tmp_path, TINY.format(speed_rel=5e-3).replace(
        "t_end = 2.0", 't_end = 2.0\nuncertainty = ["none", "m2=0.7:1.3"]'))
    camp = campaign.load_campaign(src)
    assert [[(u.name, u.lo, u.hi) for u in c.scenario.uncertainty] for c in camp.cases] \
        == [[("m2", 0.7, 1.3)]] * 2
    for bad, what in (('"m2=1.3"', "uncertainty"), ('["m2=2:1"]', "lo = 2.0 > hi = 1.0")):
        src = _write(tmp_path, TINY.format(speed_rel=5e-3).replace(
            "t_end = 2.0", f"t_end = 2.0\nuncertainty = {bad}"), "bad.toml")
        with pytest.raises(campaign.CampaignError, match=what):
            campaign.load_campaign(src)
