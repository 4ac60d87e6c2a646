"""The warm swing (issue 26 item 4): ``golfrig swing`` takes its plan and its post-impact
stability line from the on-disk cache when the inputs and the code are the same, and the
result is the uncached run's.

Every swing here plans on the model alone (``--uncertainty none``: the ladders, ~6 runs)
for 1 s (the impact is at ~0.83 s) into a cache folder of the test's own (``--cache-dir``),
so no test reads or writes the user's cache.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import run_main

from rigs.outputs.store import ResultStore, cache_root, content_key, tree_digest
from rigs.plan.plan import Plan
from rigs.plan.plan_cache import plan_key, plan_record
from rigs.plan.scenarios import paper_scenario

ROOT = Path(__file__).resolve().parents[2]
CACHED = "planner: cached plan "


@pytest.fixture
def swing(built_fmus, tmp_path, capsys):
    """``swing(name, *extra) -> (status, stdout, stderr, out folder)``: one cheap swing into
    ``tmp_path/name`` with the test's cache folder ``tmp_path/cache``."""
    def run(name, *extra):
        out = tmp_path / name
        rc, stdout, err = run_main(capsys, *_argv(built_fmus, tmp_path, name), *extra)
        assert rc in (0, 3), err  # 3: a requirement failed; the run itself worked
        return rc, stdout, err, out
    return run


def _argv(built_fmus, tmp_path, name) -> list[str]:
    return [str(a) for a in ("swing", "--t-end", "1.0", "--uncertainty", "none", "--no-plots",
                             "--fmu-dir", built_fmus["plant"].parent, "--cache-dir",
                             tmp_path / "cache", "--out", tmp_path / name)]


def _planner_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("planner:") and CACHED not in ln]


def _stability_line(stdout: str) -> str:
    return "".join(ln for ln in stdout.splitlines()
                   if ln.startswith("post-impact target dynamics"))


def _entries(tmp_path, sub: str) -> list[Path]:
    return sorted((tmp_path / "cache" / sub).glob("*.json"))


def test_a_second_swing_loads_the_cache_and_writes_the_same_metrics(swing, tmp_path):
    rc1, out1, err1, a = swing("a")
    rc2, out2, err2, b = swing("b")
    # the first run plans and fills both caches; the second says it took the plan
    assert CACHED not in err1 and err2.count(CACHED) == 1, err2
    assert len(_entries(tmp_path, "plans")) == 1 and len(_entries(tmp_path, "stability")) == 1
    # the planner's own lines are replayed unchanged, in order
    assert _planner_lines(err2) == _planner_lines(err1) != []
    # metrics.json byte for byte (the plan, verdicts, sensitivities: a cached plan is the
    # planned one exactly, floats included) and the impact speed to 1e-12
    assert (a / "metrics.json").read_text() == (b / "metrics.json").read_text()
    m1, m2 = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    assert abs(m1["metrics"]["vx_impact"] - m2["metrics"]["vx_impact"]) <= 1e-12
    assert math.isfinite(m1["metrics"]["vx_impact"]) and rc1 == rc2
    # the cached stability line is the computed one
    assert _stability_line(out2) == _stability_line(out1) != ""


def test_a_changed_input_misses_and_no_cache_plans_again(swing, tmp_path):
    swing("a")
    _, _, err, _ = swing("vx", "--v-x", "26.5")
    # another v_x is another plan: planned, stored under a second key
    assert CACHED not in err and "planner: E_margin" in err
    assert len(_entries(tmp_path, "plans")) == 2
    before = {p: p.stat().st_mtime_ns for p in _entries(tmp_path, "plans")}
    _, _, err, _ = swing("again", "--no-cache")
    # --no-cache: planned again, and nothing read or written in the cache
    assert CACHED not in err and "planner: E_margin" in err
    assert {p: p.stat().st_mtime_ns for p in _entries(tmp_path, "plans")} == before


def test_a_corrupt_entry_is_reported_and_planned_again(swing, tmp_path):
    _, out1, _, a = swing("a")
    (plan_file,), (line_file,) = _entries(tmp_path, "plans"), _entries(tmp_path, "stability")
    plan_file.write_text('{"format": 1, "kind": "plan", "key": "trunc')  # a torn write
    line_file.write_bytes(b"\xff\xfe not text")
    _, out2, err2, b = swing("b", "--quiet")
    # both are named in a warning each (shown even with --quiet), recomputed (no crash)
    # and the results unchanged
    assert f"ignoring corrupt plan entry {plan_file}" in err2
    assert f"ignoring unreadable stability entry {line_file}" in err2
    m1, m2 = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    # planned twice: the same plan and verdicts; only the planning's wall time differs
    assert m1["plan"].pop("seconds") > 0 and m2["plan"].pop("seconds") > 0
    assert json.dumps(m1) == json.dumps(m2)
    assert _stability_line(out2) == _stability_line(out1) != ""
    # ... and rewritten whole: the next run takes them from the cache again
    _, _, err3, _ = swing("c")
    assert err3.count(CACHED) == 1 and "ignoring" not in err3


_PROBE = """\
import sys
from rigs.cli.main import main
rc = main(sys.argv[1:])
print(' '.join(sorted({m.split('.')[0] for m in sys.modules})), file=sys.stderr)
sys.exit(rc)
"""


def test_a_warm_swing_imports_neither_control_nor_scipy_nor_matplotlib(swing, built_fmus,
                                                                       tmp_path):
    swing("a")  # fills the cache
    r = subprocess.run([sys.executable, "-c", _PROBE, *_argv(built_fmus, tmp_path, "b"),
                        "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 3), r.stderr[-3000:]
    mods = set(r.stderr.split())
    # python-control (and matplotlib through it) for the stability line, scipy for the
    # planner's polish: a warm run with --no-plots needs none of them (~2.5 s of imports)
    assert {"control", "scipy", "matplotlib"} & mods == set(), sorted(mods)
    assert "fmpy" in mods  # the probe saw the co-simulation's imports: it did swing


# ---------------------------------------------------------------- the store and the key


def test_content_key_is_exact_and_refuses_what_it_cannot_hash():
    sc = paper_scenario("planned", t_end=1.0)
    # equal inputs, equal keys; one ulp of v_x or another uncertainty set is another key
    assert content_key(sc.pc, sc.pm) == content_key(sc.pc, sc.pm)
    assert content_key(sc.pc) != content_key(sc.pc._replace(v_x=math.nextafter(27.0, 28.0)))
    assert content_key((0.1,)) != content_key(["0.1"])  # a float is not its text
    assert content_key(math.nan) != content_key("nan")
    with pytest.raises(TypeError, match="object"):
        content_key(object())  # an incomplete key would serve another run's result


def test_plan_key_follows_every_input():
    base = paper_scenario("planned", t_end=1.0)
    k = plan_key(base)
    assert plan_key(paper_scenario("planned", t_end=1.0)) == k
    for other in (paper_scenario("planned", t_end=1.0, v_x=26.5),
                  paper_scenario("planned", t_end=1.0, model={"m2": 0.35}),
                  paper_scenario("planned", t_end=1.0, gains={"omega": 6.0}),
                  paper_scenario("planned", t_end=1.0, h=5e-4)):
        assert plan_key(other) != k
    sc = paper_scenario("planned", t_end=1.0)
    sc.uncertainty = ()
    assert plan_key(sc) != k
    sc = paper_scenario("planned", t_end=1.0)
    sc.style = "stops"
    assert plan_key(sc) != k


def test_tree_digest_changes_with_any_source_file(tmp_path):
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "sub" / "b.py").write_text("y = 2\n")
    d = tree_digest(tmp_path, ["pkg"])
    (tmp_path / "pkg" / "notes.txt").write_text("not source")
    assert tree_digest(tmp_path, ["pkg"]) == d  # only the suffixes asked for count
    (tmp_path / "pkg" / "sub" / "b.py").write_text("y = 3\n")
    assert tree_digest(tmp_path, ["pkg"]) != d  # a one-character edit of the code misses


def test_plan_record_round_trips_exactly():
    p = Plan(E_margin=1.0083812345678901, omega=5.18, planned=("E_margin", "omega"),
             given=("v_x",), vx_planned=26.99912345678901, runs=6, converged=True,
             failed=("slew",), fig10=0.019, seconds=0.5, robust=False,
             corner_failures=("club low: -0.1",), robust_margin=-0.1)
    back = Plan(**json.loads(json.dumps(plan_record(p))))
    # equal, the fields left out of Plan's == included (metrics.json records them)
    assert back == p and plan_record(back) == plan_record(p)


def test_store_reports_a_foreign_entry_and_survives_an_unwritable_folder(tmp_path):
    said = []
    store = ResultStore(tmp_path / "s", "plan", said.append)
    assert store.get("k1") is None and said == []  # no entry: a silent miss
    assert store.put("k1", {"x": [1.5, math.inf]}) == store.path("k1")
    assert store.get("k1") == {"x": [1.5, math.inf]}
    store.path("k2").write_text(store.path("k1").read_text())  # another key's entry
    assert store.get("k2") is None and "ignoring corrupt plan entry" in said[-1]
    (tmp_path / "file").write_text("")
    blocked = ResultStore(tmp_path / "file", "plan", said.append)  # a file, not a folder
    assert blocked.put("k", 1) is None and "cannot write the plan entry" in said[-1]


def test_cache_root_precedence(tmp_path):
    env = {"GOLFRIG_CACHE_DIR": str(tmp_path / "env")}
    # --cache-dir, then $GOLFRIG_CACHE_DIR, then the FMU folder (next to the FMUs)
    assert cache_root(tmp_path / "opt", "build/fmus", env) == tmp_path / "opt"
    assert cache_root(None, "build/fmus", env) == tmp_path / "env"
    assert cache_root(None, "build/fmus", {}) == Path("build/fmus")
