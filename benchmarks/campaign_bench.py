"""Benchmark (not a test): campaign throughput, planned swings and ``golfrig campaign``.

First (``--swings``, default 16; 0 skips it) the campaign rows of
``benchmarks/benchmark_swing.py``: that many planned swings (the paper's planned swing at
v_x from 24 to 30 m/s, the full planner) with :func:`rigs.campaign.throughput.run_many` on 1 and 2
processes, compiled core, twice each, and for each run the swings per second (target >= 8
on 2 processes), the median plan and co-simulation time per swing, and the CPU seconds
per swing of this process and its workers together (``resource``: the share of the
machine the campaign used; on a machine other jobs load, swings/s falls with the load,
CPU s per swing much less). Every run must give the same plans and impact speeds
(checked, printed).

Then it runs one campaign (planned mode, light club, ``--cases`` speeds from 22 m/s in 0.5 m/s
steps, omega and dE_finish given so the planner searches E_margin only, ``--t-end`` s)
into a fresh folder on

* 1 and 2 local processes (``--processes``), and
* a Dask ``LocalCluster`` of 1 and 2 worker processes (``--scheduler`` with its address:
  the cluster path, FMUs shipped as bytes), the cluster started before the clock starts,

and prints cases per second for each and the overhead per case: the campaign's wall time
minus the sum of the cases' own plan + co-simulation times (``seconds`` of each row),
divided by the number of cases (for 1 process / 1 worker, where the cases run one after
the other). The scheduler's overhead per case is the 1-worker Dask overhead minus the
1-process local one (task submission, FMU shipping and unpacking, result transfer, the
worker's own first FMU load). Every run must give the same table (checked, printed).

Usage:
    python benchmarks/campaign_bench.py              # 16 swings; 8 cases, t_end 2 s
    python benchmarks/campaign_bench.py --cases 4 --t-end 1.5 --no-dask --swings 0
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import build_fmus  # noqa: E402
from rigs.campaign import runner as campaign  # noqa: E402

KEEP = ("case", "verdict") + tuple(f"{q}.{f}" for q in campaign.REQUIREMENTS
                                   for f in ("verdict", "value", "margin"))


def _run(src, out, fmus, **kw):
    camp = campaign.load_campaign(src)  # fresh, unplanned scenarios
    with open(os.devnull, "w") as null:  # no progress lines in the benchmark's output
        s = campaign.run_campaign(camp, out, fmus=fmus, log=lambda *_: None, figures=False,
                                  stream=null, **kw)
    rows = campaign.read_results(out / campaign.RESULTS,
                                 campaign.columns(camp.axes, camp.requirements))
    return s, sum(float(r["seconds"]) for r in rows), [{k: r[k] for k in KEEP} for r in rows]


def _cpu() -> float:
    """CPU seconds of this process and of its finished (joined) children so far."""
    return sum(resource.getrusage(who).ru_utime + resource.getrusage(who).ru_stime
               for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))


def swings(fmus, n: int, rounds: int = 2) -> bool:
    """The planned-swing rows (see the module docstring); True if every run agreed."""
    from rigs.campaign.throughput import run_many
    from rigs.plan.scenarios import paper_scenario

    os.environ.pop("GOLFRIG_CCORE", None)  # the compiled core (the FMUs' and the planner's)
    first = None
    same = True
    for r in range(rounds):
        for procs in (1, 2):
            scs = [paper_scenario("planned", v_x=24.0 + 6.0 * i / max(n - 1, 1))
                   for i in range(n)]
            c0, t0 = _cpu(), time.perf_counter()
            res = run_many(scs, procs, plant_fmu=fmus["plant"],
                           controller_fmu=fmus["controller"])
            wall, cpu = time.perf_counter() - t0, _cpu() - c0
            key = [(x["error"], x["plan"].get("E_margin"), x.get("vx_impact"),
                    x.get("theta_end")) for x in res]
            first = first or key
            same = same and key == first
            bad = sum(1 for x in res if x["error"] or not x["plan"].get("converged"))
            plan = statistics.median(x["seconds_plan"] for x in res)
            cos = statistics.median(x["seconds_cosim"] for x in res)
            print(f"round {r + 1}, {procs} process(es): {n} planned swings in {wall:.2f} s = "
                  f"{n / wall:.2f} swings/s (target >= 8 on 2); per swing (median) plan "
                  f"{1e3 * plan:.0f} ms, co-simulation {1e3 * cos:.0f} ms; CPU "
                  f"{1e3 * cpu / n:.0f} ms per swing (all processes); failed or "
                  f"unconverged: {bad}; load {os.getloadavg()[0]:.2f}", flush=True)
    print(f"same plans and impacts on every run: {same}")
    return same


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--swings", type=int, default=16,
                    help="planned swings of the run_many rows (default 16; 0: skip them)")
    ap.add_argument("--cases", type=int, default=8,
                    help="cases of the golfrig campaign rows (default 8; 0: skip them)")
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--no-dask", action="store_true", help="local processes only")
    a = ap.parse_args()
    fmus = build_fmus.build()
    fmus = dict(plant=fmus["plant"], controller=fmus["controller"])
    ok = swings(fmus, a.swings) if a.swings > 0 else True
    if a.cases <= 0:
        return 0 if ok else 1
    runs, tables = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "bench.toml"
        stop = 22.0 + 0.5 * (a.cases - 1)
        src.write_text(f"format_version = 1\nname = \"bench\"\n[base]\nt_end = {a.t_end}\n"
                       f"[base.gains]\nomega = 7.0\ndE_finish = 10.0\n"
                       f"[axes]\nv_x = {{start = 22.0, stop = {stop}, step = 0.5}}\n")
        for n in (1, 2):
            s, own, tables[f"local {n}"] = _run(src, Path(tmp) / f"local{n}", fmus,
                                                processes=n)
            runs[f"local {n}"] = (s["seconds"], own, s["cases"])
        if not a.no_dask:
            from distributed import Client, LocalCluster

            for n in (1, 2):
                t0 = time.perf_counter()
                with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50) as cl:
                    with Client(cl.scheduler_address) as c:
                        c.wait_for_workers(n)
                    up = time.perf_counter() - t0
                    s, own, tables[f"dask {n}"] = _run(src, Path(tmp) / f"dask{n}", fmus,
                                                       scheduler=cl.scheduler_address)
                runs[f"dask {n}"] = (s["seconds"], own, s["cases"])
                print(f"(LocalCluster of {n} worker(s) up in {up:.2f} s, not counted)")
    for name, (wall, own, n) in runs.items():
        print(f"{name:8s}: {n} cases in {wall:6.2f} s = {n / wall:.3f} cases/s "
              f"(cases' own time {own:.2f} s)")
    print(f"speed-up 2 vs 1 local process: {runs['local 1'][0] / runs['local 2'][0]:.2f}x")
    over = {k: (w - own) / n for k, (w, own, n) in runs.items()}
    print(f"campaign overhead per case, 1 local process: {1e3 * over['local 1']:.1f} ms")
    if "dask 1" in runs:
        print(f"speed-up 2 vs 1 Dask worker: {runs['dask 1'][0] / runs['dask 2'][0]:.2f}x")
        print(f"campaign overhead per case, 1 Dask worker: {1e3 * over['dask 1']:.1f} ms; "
              f"scheduler overhead per case (Dask 1 worker - local 1 process): "
              f"{1e3 * (over['dask 1'] - over['local 1']):.1f} ms")
    same = all(t == tables["local 1"] for t in tables.values())
    print(f"same table on every run: {same}")
    return 0 if same and ok else 1


if __name__ == "__main__":
    sys.exit(main())
