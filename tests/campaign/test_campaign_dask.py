"""golfrig campaign --scheduler: the same campaign on a Dask LocalCluster started here (its
scheduler address given explicitly, the FMUs shipped to the workers as bytes) gives the
local run's table exactly, and a worker killed mid-campaign loses no case."""

from __future__ import annotations

import csv
import io
import os
import signal

import pytest

from rigs.campaign import runner as campaign

distributed = pytest.importorskip("distributed")  # a project dependency (pyproject.toml)

TEXT = """\
format_version = 1
name = "dask"
[base]
t_end = 1.0
[base.gains]
omega = 7.0        # given: the planner searches E_margin only (a short test)
dE_finish = 10.0
[axes]
v_x = [22.0, 25.0, 28.0]
"""

# every column but the timings, the figure path (same here) and the worker-dependent ones
KEEP = ("case", "verdict", "error", "failed", "figure") + tuple(
    c for q in campaign.REQUIREMENTS for c in campaign.requirement_columns(q))


def _table(path):
    with path.open(newline="") as f:
        return [{k: r[k] for k in KEEP} for r in csv.DictReader(f)]


class KillOnFirstCase:
    """A progress stream that SIGKILLs one worker process when the first case is done: the
    other cases are then in flight or queued, so the killed worker's case is lost."""

    def __init__(self, pids):
        self.pids, self.killed, self.lines = list(pids), None, []

    def write(self, text):
        self.lines.append(text)
        if self.killed is None and "[1/" in text:
            self.killed = self.pids[0]
            os.kill(self.killed, signal.SIGKILL)

    def flush(self):
        pass


def test_dask_localcluster_equals_local_run_and_survives_a_killed_worker(tmp_path, built_fmus,
                                                                          project_sys_path):
    src = tmp_path / "c.toml"
    src.write_text(TEXT)
    fmus = dict(plant=built_fmus["plant"], controller=built_fmus["controller"])
    local = campaign.run_campaign(campaign.load_campaign(src), tmp_path / "local", 1,
                                  fmus=fmus, log=lambda *_: None, figures=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50) as cluster, \
            distributed.Client(cluster.scheduler_address) as client:
        pids = client.run(os.getpid)  # the worker processes: one is killed mid-campaign
        killer = KillOnFirstCase(pids.values())
        s = campaign.run_campaign(campaign.load_campaign(src), tmp_path / "dask",
                                  scheduler=cluster.scheduler_address, fmus=fmus,
                                  log=lambda *_: None, stream=killer, figures=False)
    assert killer.killed is not None  # a worker really died during the campaign
    # no case lost: every case has its row, re-run elsewhere if it was on the dead worker
    assert (s["cases"], s["ran"]) == (3, 3) and sum(s["executions"].values()) == 3
    assert s["workers"] == 2 and local["cases"] == 3
    # same planner, FMUs and master on the workers: identical numbers, not close ones
    assert _table(tmp_path / "dask" / campaign.RESULTS) == _table(
        tmp_path / "local" / campaign.RESULTS)
    raw = (tmp_path / "dask" / campaign.RESULTS).read_text()
    assert raw.endswith("\n") and len(raw.splitlines()) == 4  # the header, 3 whole rows once
    assert "[3/3] cases done" in "".join(killer.lines)  # the campaign finished


def test_dask_ships_the_vendor_plant_and_its_mapping(tmp_path, built_fmus, vendor,
                                                    project_sys_path):
    from pathlib import Path

    ssd = Path(__file__).resolve().parents[1] / "fixtures" / "vendor_plant" / "acme_arm.ssd"
    src = tmp_path / "v.toml"
    # uncertainty none: the ladders plan the jacobi case; the robust search would run its
    # corners through the delayed loop's Python steps (~11 s a plan, once here and once on
    # the worker) and is not what this test is about
    src.write_text(f'format_version = 1\n[fmus]\nplant = "vendor"\nvendor_fmu = '
                   f'"{vendor[2]}"\nmapping = "{ssd}"\n' + TEXT.split("\n", 2)[2]
                   .replace("[22.0, 25.0, 28.0]", "[22.0]")
                   .replace("t_end = 1.0\n", 't_end = 1.0\nuncertainty = ["none"]\n')
                   + 'coupling = ["jacobi"]\n')
    fmus = dict(controller=built_fmus["controller"])
    local = campaign.run_campaign(campaign.load_campaign(src), tmp_path / "local", 1,
                                  fmus=fmus, log=lambda *_: None, figures=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50) as cluster, \
            distributed.Client(cluster.scheduler_address) as client:
        s = campaign.run_campaign(campaign.load_campaign(src), tmp_path / "dask",
                                  scheduler=cluster.scheduler_address, fmus=fmus,
                                  log=lambda *_: None, stream=io.StringIO(),
                                  figures=False)
        # the worker ran the vendor FMU from its own folder: the bytes were shipped
        shipped = client.run(lambda dask_worker: sorted(
            p.name for p in Path(dask_worker.local_directory).glob("golfrig-fmus/*/*.fmu")))
    assert [sorted(v) for v in shipped.values()] == [
        sorted([vendor[2].name, built_fmus["controller"].name])]
    assert (s["cases"], s["ran"], local["cases"]) == (1, 1, 1)
    rows = _table(tmp_path / "dask" / campaign.RESULTS)
    assert rows[0]["error"] == ""  # the mapping arrived: without it the vendor names fail
    # the worker's run is the local one: identical numbers
    assert rows == _table(tmp_path / "local" / campaign.RESULTS)
