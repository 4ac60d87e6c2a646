"""golfrig's Python API (issue 28 item 5, rigs/api.py, docs/api.md): ``import golfrig``
gives swing, plan, limits and campaign with typed results, the project's own errors and no
output unless asked; docs/api.md's example runs as written (extracted from the file, so the
document cannot drift from the code)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

import golfrig
from rigs import api

ROOT = Path(__file__).resolve().parents[1]


def _python_blocks(text: str) -> list[str]:
    """The ```python fenced blocks of a Markdown text (``py`` blocks are not run)."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_golfrig_reexports_the_api_only():
    for name in golfrig.__all__:
        assert getattr(golfrig, name) is getattr(api, name)
    assert set(golfrig.__all__) == set(api.__all__)
    own = [n for n, v in vars(golfrig).items() if callable(v) and not n.startswith("_")
           and getattr(v, "__module__", "").startswith("golfrig")]
    assert not own, f"golfrig.py defines {own}: it should only re-export rigs.api"


def test_bad_values_raise_the_projects_errors_before_any_work(tmp_path):
    with pytest.raises(golfrig.ParameterError, match=r"v_x = 500.*\[0.1, 100.0\] m/s"):
        golfrig.swing(v_x=500.0, fmu_dir=tmp_path / "never")
    assert not (tmp_path / "never").exists()  # refused before the FMUs were built
    with pytest.raises(golfrig.ParameterError, match="h = "):
        golfrig.plan(h=1.0)
    with pytest.raises(TypeError, match="nonsense"):
        golfrig.plan(plant={"nonsense": 1.0})
    with pytest.raises(ValueError, match="mode"):
        golfrig.swing(mode="fast", fmu_dir=tmp_path / "never")
    with pytest.raises(ValueError, match="coupling"):
        golfrig.swing(coupling="magic", fmu_dir=tmp_path / "never")
    with pytest.raises(ValueError, match="out="):
        golfrig.swing(plots=True, fmu_dir=tmp_path / "never")
    from rigs.campaign.spec import CampaignError
    with pytest.raises(CampaignError, match="processes"):
        golfrig.campaign("x.toml", out=tmp_path / "c", processes=0)


def test_limits_names_the_missing_module(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_limits(name, *a, **kw):
        if name.startswith("rigs.limits"):
            raise ModuleNotFoundError(f"No module named {name!r}", name="rigs.limits")
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_limits)
    with pytest.raises(NotImplementedError, match="rigs.limits"):
        golfrig.limits(variant="heavy")
    with pytest.raises(golfrig.ParameterError, match="theta_f"):
        golfrig.limits(theta_f=100.0)


def test_plan_is_typed_and_silent(capsys):
    seen = []
    p = golfrig.plan(variant="heavy", v_x=25.0, log=seen.append)
    assert dataclasses.is_dataclass(p) and p.passed and abs(p.vx_planned - 25.0) < 0.2
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.E_margin = 1.0
    # the planner's lines (the plan, then its robustness on the uncertainty set) go to log
    assert seen and seen[0].startswith("planner: E_margin")
    assert all(s.startswith("planner") for s in seen), seen
    golfrig.plan(variant="heavy", v_x=25.0)
    assert capsys.readouterr() == ("", "")


def test_plan_with_a_cache_dir_plans_once(tmp_path):
    first, second = [], []
    p1 = golfrig.plan(v_x=25.0, t_end=1.0, cache_dir=tmp_path, log=first.append)
    p2 = golfrig.plan(v_x=25.0, t_end=1.0, cache_dir=tmp_path, log=second.append)
    # the second call takes the stored plan (one line says so, then the planner's lines as
    # they were) and it is the planned one, every field equal
    assert second[0].startswith("planner: cached plan ") and second[1:] == first
    assert p2 == p1 and p2.seconds == p1.seconds and p2.robust_margin == p1.robust_margin
    assert len(list((tmp_path / "plans").glob("*.json"))) == 1


def test_swing_matches_run_swing_and_prints_nothing(built_fmus, capsys):
    from rigs.plan.scenarios import paper_scenario, run_swing

    rep = golfrig.swing(v_x=24.0, t_end=2.0, fmu_dir=built_fmus["plant"].parent)
    assert capsys.readouterr() == ("", "")
    ref = run_swing(paper_scenario(v_x=24.0, t_end=2.0), built_fmus["plant"],
                    built_fmus["controller"], plots=False, log=lambda *_: None)
    assert rep.verdicts == ref.verdicts
    assert (rep.result.data == ref.result.data).all()
    assert rep.figures == []  # out=None: nothing written


def test_the_documented_example_runs(built_fmus, tmp_path, monkeypatch, capsys):
    blocks = _python_blocks((ROOT / "docs" / "api.md").read_text())
    assert blocks, "docs/api.md has no ```python example"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "fmus").symlink_to(built_fmus["plant"].parent)  # no rebuild
    for code in blocks:
        exec(compile(code, "docs/api.md", "exec"), {"__name__": "__docs__"})
    out = capsys.readouterr().out
    assert "refused: v_x = 500" in out and "2/2 cases pass" in out
    assert (tmp_path / "out" / "api-swing" / "swing.csv").is_file()
    assert (tmp_path / "out" / "api-campaign" / "junit.xml").is_file()


def test_import_golfrig_is_cheap():
    # the machinery (fmpy, the planner's numpy-heavy modules, matplotlib, dask, scipy) is
    # imported inside the functions, so a script's `import golfrig` answers at once
    import subprocess
    import sys

    code = ("import sys, golfrig; print(sorted(m for m in ('fmpy', 'matplotlib', 'scipy', "
            "'dask', 'control', 'rigs.plan.planner', 'rigs.campaign.runner') "
            "if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]", p.stdout
