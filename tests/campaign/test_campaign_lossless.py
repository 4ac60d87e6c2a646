"""Campaigns that lose nothing (issue 27 item 3): a worker killed with SIGKILL, the campaign
itself stopped by SIGTERM, a disk that fills while results.csv is written. Afterwards
results.csv holds whole rows only, each case once; a re-run runs exactly the missing cases
and the table equals an uninterrupted run's, row for row.

The disk: a real tmpfs needs root (mount) or a user namespace, which CI machines do not
give, so the campaign process gets a file-size limit instead (``RLIMIT_FSIZE`` lowered with
``prlimit`` to a few bytes past results.csv's size once a case is in it, ``SIGXFSZ``
ignored): its next ``write`` to results.csv then writes up to the limit and returns
short, and the one after fails with ``EFBIG``, which is what a write on a full tmpfs does
with ``ENOSPC`` (a short write, then an error): the same syscall, the same partial state
of the file, the same ``OSError`` in Python.

Tiny campaign: E_margin given (no planner run), t_end 1.5 s, six cases: ~0.3 s a case.
"""

from __future__ import annotations

import csv
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rigs.campaign import runner as campaign
from rigs.campaign.executors import run_local
from rigs.campaign.pool import run_pool

ROOT = Path(__file__).resolve().parents[2]
TEXT = """\
format_version = 1
name = "lossless"
[base]
t_end = 1.5
[base.gains]
E_margin = 1.011   # given: no planner run (a short test)
omega = 7.0
dE_finish = 10.0
[axes]
v_x = [22.0, 23.0, 24.0, 25.0, 26.0, 27.0]
"""
N = 6


def _quiet(*_a, **_k):
    return None


def _rows(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _table(path):
    """Every column but the timing (``seconds``): what an uninterrupted run must give."""
    return [{k: v for k, v in r.items() if k != "seconds"} for r in _rows(path)]


def _whole_rows_once(path):
    """results.csv ends in a newline, has the header and each case at most once."""
    raw = path.read_bytes()
    assert raw.endswith(b"\n"), raw[-200:]  # never half a row
    keys = [r["case"] for r in _rows(path)]
    assert len(keys) == len(set(keys)), keys  # never a case twice
    return keys


@pytest.fixture(scope="module")
def src(tmp_path_factory):
    p = tmp_path_factory.mktemp("lossless") / "c.toml"
    p.write_text(TEXT)
    return p


@pytest.fixture(scope="module")
def reference(src, built_fmus, tmp_path_factory):
    """The uninterrupted run's table (this process alone)."""
    out = tmp_path_factory.mktemp("reference")
    campaign.run_campaign(campaign.load_campaign(src), out, 1, fmus=built_fmus, log=_quiet,
                          figures=False, stream=open(os.devnull, "w"))
    return _table(out / campaign.RESULTS)


def _resume(src, out, fmus, ran_before):
    lines = []
    s = campaign.run_campaign(campaign.load_campaign(src), out, 1, fmus=fmus,
                              log=lines.append, figures=False, stream=open(os.devnull, "w"))
    assert s["ran"] == N - ran_before and s["cases"] == N, (s, lines)  # just the missing
    return _table(out / campaign.RESULTS)


def _cli(src, out, fmu_dir, *extra, wrapper=()):
    code = ("import signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            "from rigs.cli.main import main; sys.exit(main(sys.argv[1:]))")
    cmd = ([sys.executable, "-c", code] if wrapper else [sys.executable, "-m", "rigs.cli"])
    return subprocess.Popen(cmd + ["campaign", str(src), "--out", str(out), "--fmu-dir",
                                   str(fmu_dir), "--no-figures", *extra], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))


def _children(pid) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        kids += [int(k) for k in text]
    return kids


def _alive(pid) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


# -- the pool: a killed worker's items run again, once ----------------------------------
def _item(item):
    """``("wait", d, parent)``: wait (here) until workers died twice; ``"once"``: kill
    its worker the first time; ``"always"``: kill any worker that runs it."""
    kind, d, parent = item
    if kind == "wait":
        t0 = time.monotonic()
        while len(list(Path(d).glob("dead-*"))) < 2 and time.monotonic() - t0 < 60.0:
            time.sleep(0.02)
        return kind
    if os.getpid() != parent and (kind == "always" or not (Path(d) / "once").exists()):
        (Path(d) / f"dead-{kind}-{os.getpid()}").touch()
        if kind == "once":
            (Path(d) / "once").touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return kind


def test_pool_reruns_a_killed_workers_items_and_reports_a_case_that_always_kills(tmp_path):
    parent = os.getpid()
    items = [(k, str(tmp_path), parent) for k in ("wait", "once", "always", "ok")]
    got, deaths = [], []
    out = run_pool(_item, items, 3, on_result=got.append, log=deaths.append,
                   on_lost=lambda it, why: f"lost {it[0]}: {why}")
    # this process waits in item 0 while the two workers take 1 (dies once) and 2 (dies
    # always); fresh workers then run 1 and 2 again, this process takes 3
    assert out == ["wait", "once", "lost always: died: signal 9 (SIGKILL)", "ok"], out
    assert sorted(got) == sorted(out)  # on_result once per item, none twice
    # three deaths: "once", then "always" twice (a fresh worker each time; never run here)
    assert len(deaths) == 3 and all("signal 9 (SIGKILL)" in d for d in deaths), deaths


# -- kill -9 a worker of a campaign ---------------------------------------------------
def test_kill_9_a_worker_mid_campaign_loses_no_case(src, built_fmus, reference, tmp_path):
    camp = campaign.load_campaign(src)
    fmus = {n: built_fmus[n] for n in ("plant", "controller")}
    seen, killed = [], []

    def record(r):  # the first case a worker finished: it holds the next one; kill it
        seen.append(r)
        if not killed and r["pid"] != os.getpid():
            killed.append(r["pid"])
            os.kill(r["pid"], signal.SIGKILL)
        elif not killed:  # a slow record here (a slow disk) while the worker starts
            time.sleep(1.5)

    deaths = []
    run_local(camp.cases, fmus, 2, record, log=deaths.append)
    assert killed, "no worker finished a case: nothing was killed"
    assert any(f"pid {killed[0]}) died: signal 9 (SIGKILL)" in d for d in deaths), deaths
    assert sorted(r["key"] for r in seen) == sorted(c.key for c in camp.cases)  # each once
    assert all(r["error"] is None for r in seen), [r["error"] for r in seen]
    # the killed worker's case re-ran on a fresh worker: the rows of an uninterrupted run
    rows = {r["key"]: campaign.result_row({k: v for k, v in r.items() if k != "data"}, "")
            for r in seen}
    assert [{k: str(v) for k, v in rows[ref["case"]].items() if k != "seconds"}
            for ref in reference] == reference


# -- SIGTERM the campaign ----------------------------------------------------------------
def test_sigterm_mid_campaign_keeps_whole_rows_and_resume_equals_uninterrupted(
        src, built_fmus, reference, tmp_path):
    out = tmp_path / "cut"
    p = _cli(src, out, built_fmus["plant"].parent, "--processes", "2")
    err, workers = [], []
    for line in p.stderr:  # stop it as soon as the first case is recorded
        err.append(line)
        if f"[1/{N}] cases done" in line:
            workers = _children(p.pid)
            p.send_signal(signal.SIGTERM)
            break
    rest = p.communicate(timeout=120)[1]
    assert p.returncode == 143, "".join(err) + rest  # SIGTERM's status
    assert "interrupted (SIGTERM)" in rest and "run the same command again" in rest, rest
    t0 = time.monotonic()  # the worker is terminated; multiprocessing's resource tracker
    while any(_alive(w) for w in workers) and time.monotonic() - t0 < 10.0:  # leaves on EOF
        time.sleep(0.05)
    assert workers and not any(_alive(w) for w in workers), workers  # none left running
    kept = _whole_rows_once(out / campaign.RESULTS)
    assert 1 <= len(kept) < N, kept
    assert _resume(src, out, built_fmus, len(kept)) == reference


# -- a full disk -----------------------------------------------------------------------
def test_full_disk_keeps_whole_rows_and_resume_equals_uninterrupted(src, built_fmus,
                                                                     reference, tmp_path):
    out = tmp_path / "full"
    p = _cli(src, out, built_fmus["plant"].parent, wrapper=True)
    err = []
    for line in p.stderr:  # the disk "fills" once the first case is in results.csv
        err.append(line)
        if f"[1/{N}] cases done" in line:
            size = (out / campaign.RESULTS).stat().st_size
            resource.prlimit(p.pid, resource.RLIMIT_FSIZE, (size + 100, size + 100))
            break
    rest = p.communicate(timeout=120)[1]
    assert p.returncode == campaign.EXIT_USAGE, "".join(err) + rest
    assert "cannot append to" in rest and "File too large" in rest, rest  # EFBIG, one line
    assert "free space and run the same command again to resume" in rest, rest
    assert "Traceback" not in rest, rest
    kept = _whole_rows_once(out / campaign.RESULTS)  # the short write was cut back
    assert 1 <= len(kept) < N, kept
    assert _resume(src, out, built_fmus, len(kept)) == reference


def test_a_row_cut_short_is_dropped_and_its_case_runs_again(src, built_fmus, reference,
                                                            tmp_path):
    out = tmp_path / "cut"
    out.mkdir()
    cols = campaign.columns(campaign.load_campaign(src).axes, campaign.REQUIREMENTS)
    path = out / campaign.RESULTS
    campaign.write_csv(path, cols, [{**r, "seconds": "0.1"} for r in reference[:2]])
    path.write_text(path.read_text()[:-40])  # the second row cut in its last cells
    # the cut row still has every column (csv reads it): only its missing newline tells
    assert len(_rows(path)) == 2 and _rows(path)[1]["case"] == reference[1]["case"]
    assert _resume(src, out, built_fmus, 1) == reference  # it ran again, the first did not
