"""Benchmark (not a test): issue 26's throughput figures, measured together in one run.

Writes ``docs/throughput.md`` (``--no-doc``: prints only; the sections of
``benchmarks/campaign_throughput.py`` in it are kept) with the machine it ran
on (``lscpu``, the load average before and after) and:

1. **Per-step cost against a plain-Python baseline** measured in the same run (medians
   of ``--rounds`` interleaved rounds, CPU time of this process): the baseline is the
   FMU path's maths in a plain Python loop, the readable ``fmu_src`` functions
   (``control_law`` on the plant's outputs, ``plant_step``, ``plant_outputs``), no FMI;
   against it the native FMUs and the pythonfmu FMUs through the master's compiled loop
   (``rigs.cosim.master.cosimulate``, the stepping loop alone), the batch core
   (:func:`rigs.cosim.batch.run_batch`, whole call with the tables, 1 and 12 swings per
   call) and the planner's inner run today (:func:`rigs.plan.reference.simulate_sampled`).
   Issue 26's target: native <= 0.3 of the baseline.
2. **Corner evaluations per second**: the robust planner's unit, one candidate plan judged
   on the 12 corner robots (:func:`rigs.plan.robust.judge_corners`: one sampled-reference
   run and its margins per corner) against the same margins from one
   :func:`~rigs.cosim.batch.run_batch` call (``summarise`` = the corner margins,
   ``keep_tables=False``) on 1 and 2 threads, and the largest margin difference.
3. **The issue's campaign** (``[family] members``, ``seed = 7``, ``v_x = [25, 27]``, planned,
   t_end 4.5 s, ``--processes`` local processes, no figures; ``--members`` robots of the
   250, default 10 = 20 cases): swings/s everything included (start-up of the workers,
   FMU load, planning, report); the planning alone
   (:func:`rigs.campaign.throughput.plan_many`); the judged swings through the pythonfmu
   FMUs with those plans made beforehand (the campaign runner, the plans carried in the
   cases, each case judged ``--repeat`` times so that a worker's start-up is not the
   measurement: issue 26 item 3's >= 30/s, without planning); and the same judged swings on the
   batch core in this one process (``run_batch`` + ``rigs.verify.requirements.evaluate``)
   with whether its verdicts equal the FMUs'.

The machine is shared by other jobs: only the ratios measured in one run mean anything.

Usage: python benchmarks/throughput.py [--rounds 3] [--members 10] [--processes 2]
       [--repeat 10] [--no-doc]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402
from fmu_src.model.control import control_law, polynomial  # noqa: E402
from fmu_src.model.integrate import plant_outputs, plant_step, substeps  # noqa: E402
from fmu_src.runtime.pyfast import Maths  # noqa: E402
from rigs.campaign import runner as campaign  # noqa: E402
from rigs.campaign.throughput import plan_many  # noqa: E402
from rigs.cosim.batch import BatchSwing, run_batch  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.cosim.results import step_count  # noqa: E402
from rigs.plan.reference import simulate_sampled  # noqa: E402
from rigs.plan.robust import corner_margins, corner_robots, judge_corners  # noqa: E402
from rigs.plan.scenarios import fmu_parameters, paper_scenario  # noqa: E402
from rigs.verify.requirements import DEFAULT_SPEC, evaluate  # noqa: E402

T_END, H = 4.5, 1e-3
DOC = ROOT / "docs" / "throughput.md"


def _cpu() -> float:
    return time.process_time()


def _cpu_all() -> float:
    """CPU seconds of this process and its joined children."""
    return sum(resource.getrusage(w).ru_utime + resource.getrusage(w).ru_stime
               for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))


# ----------------------------------------------------------------- 1. per step
def baseline_us(sc, n: int, flat: bool = False) -> float:
    """The plain-Python baseline: CPU µs per step of the FMU path's maths, no FMI: the
    readable ``fmu_src`` functions, or (``flat``) the flat ones
    :mod:`fmu_src.runtime.pyfast` generates from them (the FMUs' Python maths)."""
    pc, pm, pp, h = sc.pc, sc.model, sc.pm, sc.h
    poly = polynomial(pc, pm)
    x = (sc.setup.theta1_0, sc.setup.theta2_0, sc.setup.dtheta1_0, sc.setup.dtheta2_0)
    lag, prev = (0.0, 0.0), None
    nsub = substeps(h, sc.setup.h_int_max)
    law, step, outputs = control_law, plant_step, plant_outputs
    if flat:
        m = Maths()
        law = m.function("control_values", pc=pc, pm=pm, poly=poly)
        step = m.function("plant_step", p=pp, h=h, n=nsub)
        outputs = m.function("plant_outputs", p=pp)
    y = outputs(x, pp)
    c0 = _cpu()
    for _ in range(n):
        out = law(y[0], y[1], y[2], y[3], pc, pm, poly, prev)
        x, lag, _applied = step(x, lag, out[0], out[1], pp, h, nsub)
        y = outputs(x, pp)
        prev = (out[0], out[1], h)
    return 1e6 * (_cpu() - c0) / n


def master_us(fmus, sc, n: int) -> float:
    """CPU µs per step of the master's stepping loop on ``fmus`` (plant, controller)."""
    pp, cp = fmu_parameters(sc)
    c0 = _cpu()
    r = cosimulate(fmus[0], fmus[1], t_end=sc.t_end, h=sc.h, plant_params=pp,
                   controller_params=cp, logging_on=False)
    cpu = _cpu() - c0
    if r.error or r.loop != "c":
        raise SystemExit(f"co-simulation: loop {r.loop}, error {r.error}")
    # the loop's share of the call's CPU: its wall share (one thread, nothing else here)
    total = sum(r.seconds.values())
    return 1e6 * cpu * (r.seconds["loop"] / total) / n


def batch_us(sc, n: int, per_call: int) -> float:
    swings = [BatchSwing.of(sc)] * per_call
    c0 = _cpu()
    run_batch(swings)
    return 1e6 * (_cpu() - c0) / (n * per_call)


def sampled_us(sc, n: int) -> float:
    c0 = _cpu()
    simulate_sampled(sc.pc, sc.model, sc.setup, h=sc.h, t_end=sc.t_end)
    return 1e6 * (_cpu() - c0) / n


def per_step(fmus, rounds: int) -> list:
    sc = paper_scenario("planned", v_x=27.0, t_end=T_END, gains={"E_margin": 1.05})
    n = step_count(0.0, T_END, H)
    rows = {
        "plain-Python baseline: the FMU path's maths, readable fmu_src, no FMI": (
            lambda: baseline_us(sc, n)),
        "the same maths generated flat (fmu_src.runtime.pyfast, the FMUs' Python maths)": (
            lambda: baseline_us(sc, n, flat=True)),
        "native FMUs through the master's compiled loop (loop only)": (
            lambda: master_us((fmus["plant_native"], fmus["controller_native"]), sc, n)),
        "pythonfmu FMUs (compiled core, shim I/O block) through the compiled loop": (
            lambda: master_us((fmus["plant"], fmus["controller"]), sc, n)),
        "batch core, 1 swing per call (whole call, table included)": (
            lambda: batch_us(sc, n, 1)),
        "batch core, 12 swings per call": lambda: batch_us(sc, n, 12),
        "sampled reference on the compiled core (the planner's inner run today)": (
            lambda: sampled_us(sc, n)),
    }
    for fn in rows.values():  # warm: builds, FMU unzip, first instances
        fn()
    got = {k: [] for k in rows}
    for _ in range(rounds):
        for k, fn in rows.items():
            got[k].append(fn())
    base, flat = (statistics.median(got[k]) for k in list(rows)[:2])
    return [(k, statistics.median(v), statistics.median(v) / base, statistics.median(v) / flat)
            for k, v in got.items()]


# ----------------------------------------------------------------- 2. corners
def corners(rounds: int) -> dict:
    sc = paper_scenario("planned", v_x=27.0, t_end=T_END, gains={"E_margin": 1.05})
    cs = corner_robots(sc.model)
    t_end = DEFAULT_SPEC.settle_by + 0.5
    swings = [BatchSwing(c.robot, sc.pc, sc.model, sc.setup, t_end, sc.h) for c in cs]

    def margins(data, s):
        return corner_margins(data, sc.pc, s.plant, DEFAULT_SPEC)[0]

    def single():
        return judge_corners(sc.pc, sc.model, sc.setup, cs, h=sc.h, t_end=t_end)

    def batch(threads):
        return run_batch(swings, summarise=margins, keep_tables=False, threads=threads)

    ref, got = single(), batch(1)
    diff = max(abs(ref.margins[c.name][m] - g.summary[m]) for c, g in zip(cs, got)
               for m in g.summary)
    times = {"single": [], "batch 1 thread": [], "batch 2 threads": []}
    for _ in range(rounds):
        for name, fn in (("single", single), ("batch 1 thread", lambda: batch(1)),
                         ("batch 2 threads", lambda: batch(2))):
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return dict(n=len(cs), diff=diff, per_s={k: len(cs) / statistics.median(v)
                                             for k, v in times.items()})


# ----------------------------------------------------------------- 3. campaign
def _campaign_file(tmp: Path, members: int) -> Path:
    src = tmp / "issue26.toml"
    src.write_text("format_version = 1\nname = \"issue26\"\n[fmus]\nplant = \"golfrig\"\n"
                   "controller = \"energy\"\n[base]\nmode = \"planned\"\nh = 0.001\n"
                   f"t_end = {T_END}\n[family]\nmembers = {members}\nseed = 7\n"
                   "[axes]\nv_x = [25.0, 27.0]\n", encoding="utf-8")
    return src


def _run(camp, out, fmus, processes):
    with open(os.devnull, "w") as null:
        c0, t0 = _cpu_all(), time.perf_counter()
        s = campaign.run_campaign(camp, out, fmus=fmus, processes=processes,
                                  log=lambda *_: None, figures=False, stream=null)
        wall, cpu = time.perf_counter() - t0, _cpu_all() - c0
    rows = campaign.read_results(out / campaign.RESULTS,
                                 campaign.columns(camp.axes, camp.requirements))
    return s, wall, cpu, {r["case"]: r["verdict"] for r in rows}


def campaign_rows(fmus, members: int, processes: int, repeat: int) -> dict:
    fm = {"plant": fmus["plant"], "controller": fmus["controller"]}
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = _campaign_file(tmp, members)
        t0 = time.perf_counter()
        camp = campaign.load_campaign(src)  # the file's loading counted too
        s, _, cpu, full = _run(camp, tmp / "full", fm, processes)
        wall = time.perf_counter() - t0
        n = s["cases"]
        res["full"] = (n, wall, cpu)
        camp = campaign.load_campaign(src)
        scs = [c.scenario for c in camp.cases]
        c0, t0 = _cpu_all(), time.perf_counter()
        errors = plan_many(scs, processes)
        res["plan"] = (n, time.perf_counter() - t0, _cpu_all() - c0)
        res["plan_errors"] = sum(e is not None for e in errors)
        planned = list(camp.cases)
        # the planned cases, judged `repeat` times (each a case of its own): enough swings
        # that a worker's start-up (~1-2 s: imports, FMU load) is not the measurement
        camp.cases = [dataclasses.replace(c, key=f"{c.key};repeat={r}",
                                          index=r * len(planned) + c.index)
                      for r in range(repeat) for c in planned]
        s, wall, cpu, judged = _run(camp, tmp / "judged", fm, processes)
        res["judged"] = (len(camp.cases), wall, cpu)
        res["same_as_full"] = all(v == full[k.rsplit(";repeat=", 1)[0]]
                                  for k, v in judged.items())
        judged = {c.key: judged[f"{c.key};repeat=0"] for c in planned}
        camp.cases = planned
        # the same judged swings on the batch core, this process alone
        c0, t0 = _cpu(), time.perf_counter()
        ok = [c for c, e in zip(camp.cases, errors) if e is None]
        swings = [BatchSwing.of(c.scenario) for c in ok]
        case_of = {id(sw): c for sw, c in zip(swings, ok)}

        def judge(data, sw):
            c = case_of[id(sw)]
            vs = evaluate(data, c.scenario.pc, c.scenario.pm, c.spec)
            return "PASS" if all(v.passed is not False for v in vs) else "FAIL"

        verdicts = {c.key: r.summary if r.error is None else "FAIL" for c, r in
                    zip(ok, run_batch(swings, summarise=judge, keep_tables=False))}
        res["batch"] = (len(ok), time.perf_counter() - t0, _cpu() - c0)
        same = [verdicts[k] == ("PASS" if judged[k] == "PASS" else "FAIL") for k in verdicts]
        res["batch_same"] = (sum(same), len(same))
        res["pass"] = sum(v == "PASS" for v in judged.values())
    return res


# ----------------------------------------------------------------- report
def machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        out = ""
    keep = ("Architecture", "CPU(s)", "Model name", "Thread(s) per core", "Core(s) per socket",
            "Socket(s)", "CPU max MHz", "L2 cache", "L3 cache", "Hypervisor vendor")
    lines = [ln for ln in out.splitlines() if ln.split(":")[0].strip() in keep]
    return "\n".join(lines) or f"(no lscpu) {platform.processor()} {os.cpu_count()} CPUs"


#: how the planner calls the batch core (docs/throughput.md, after the tables)
PLANNER = """## Calling the batch core from the planner

`rigs.cosim.batch.run_batch` takes a list of `BatchSwing(plant, controller, model, setup,
t_end, h)` and returns one `BatchResult` each (`status`, `error`, `steps`, and `data` or
the `summary` of the caller's `summarise(data, swing)`): the metric stays the planner's.

```python
from rigs.cosim.batch import BatchSwing, run_batch
from rigs.plan.robust import corner_margins

swings = [BatchSwing(c.robot, pc, model, setup, t_end, h) for c in corners]
res = run_batch(swings, keep_tables=False,
                summarise=lambda d, s: corner_margins(d, pc, s.plant, spec))
margins = {c.name: r.summary[0] for c, r in zip(corners, res)}
```

* One call for every (candidate, corner) pair of a search step (e.g. 8 E_margin values x
  12 corners = 96 swings; one C call per `chunk` of 32), `threads=2` when the planner runs
  alone (`golfrig swing`), `threads=1` in campaign workers (they already fill the cores).
* Impact-speed searches: `stop_at_impact=True` (the rows up to theta's upward crossing,
  `CrossingStop("theta")`'s test) with `summarise` taking `v_head_x` interpolated at
  `rigs.verify.metrics.impact(d)`.
* The semantics are the FMU path's (the law on the plant's outputs, encoder counts, motor
  lag, the plant's bound checks); they equal the sampled reference's where the two
  coincide (no lag, no encoder counts: the default corners, margin difference 0 above).
  The final swing stays judged through the FMUs.
* What it gains: the generated C costs the same per step in both (batch and sampled
  reference rows above); a batch saves the Python around each run and shares the runs
  among threads. On this loaded machine the second thread gave little (table above); what
  it gives on two free cores was not measured here.
"""


def report(steps, corner, camp, args, loads, when=None) -> str:
    when = when or time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    md = ["# Throughput (issue 26): measured together in one run", "",
          "Written by `python benchmarks/throughput.py "
          f"--rounds {args.rounds} --members {args.members} --processes {args.processes} "
          f"--repeat {args.repeat}` "
          f"on {when}; load average "
          f"{loads[0]:.2f} before, {loads[1]:.2f} after (the machine is shared: only the "
          "ratios of one run mean anything; each row's definition is in the script's "
          "docstring).", "", "## Per step (4.5 s planned swing, h = 1 ms, CPU time)", "",
          "| configuration | CPU µs/step | / baseline (readable) | / generated flat |",
          "|---|---|---|---|"]
    md += [f"| {k} | {us:.2f} | {r:.3f} | {f:.3f} |" for k, us, r, f in steps]
    md += ["", "## Corner evaluations (one candidate plan on its corner robots)", "",
           f"{corner['n']} corners of the default uncertainty set, the margins of "
           "`rigs.plan.robust.corner_margins`; largest margin difference batch against "
           f"single: {corner['diff']:.3g}.", "", "| path | corner evaluations/s |",
           "|---|---|"]
    md += [f"| {k} | {v:.0f} |" for k, v in corner["per_s"].items()]
    if camp:
        n, wall, cpu = camp["full"]
        pn, pwall, pcpu = camp["plan"]
        jn, jwall, jcpu = camp["judged"]
        bn, bwall, bcpu = camp["batch"]
        md += ["", f"## The issue's campaign ({args.members} family members x 2 speeds = "
               f"{n} cases, {args.processes} processes)", "",
               "CPU s per case: every process's CPU (workers' start-up included) over the "
               "cases; the last column is what that CPU would give on free cores "
               f"({args.processes} processes; 1 for the batch row), the machine's load "
               "aside.", "",
               "| run | cases | wall s | swings/s | CPU s per case | swings/s from CPU |",
               "|---|---|---|---|---|---|",
               f"| everything included (plans, FMUs, verdicts, report) | {n} | {wall:.1f} | "
               f"{n / wall:.2f} | {cpu / n:.2f} | {args.processes * n / cpu:.2f} |",
               f"| planning alone (`plan_many`) | {pn} | {pwall:.1f} | {pn / pwall:.2f} | "
               f"{pcpu / pn:.2f} | {args.processes * pn / pcpu:.2f} |",
               f"| judged through the pythonfmu FMUs, plans made beforehand (each case "
               f"{args.repeat} times) | {jn} | "
               f"{jwall:.2f} | {jn / jwall:.1f} | {jcpu / jn:.3f} | "
               f"{args.processes * jn / jcpu:.0f} |",
               f"| judged on the batch core, 1 process (run_batch + evaluate) | {bn} | "
               f"{bwall:.2f} | {bn / bwall:.1f} | {bcpu / bn:.3f} | {bn / bcpu:.0f} |", "",
               f"Cases passing: {camp['pass']} of {n}; plan errors {camp['plan_errors']}; "
               f"the judged run's verdicts equal the full run's: {camp['same_as_full']}; "
               f"the batch core's PASS/FAIL equals the FMUs' on {camp['batch_same'][0]} of "
               f"{camp['batch_same'][1]} cases."]
    md += ["", PLANNER, "## Machine", "", "```", machine(),
           f"Python {platform.python_version()}", "```", ""]
    return "\n".join(md)


def keep_sections(md: str) -> str:
    """``md`` with the sections ``benchmarks/campaign_throughput.py`` and
    ``benchmarks/warm_swing.py`` wrote into the doc (between their ``<!-- campaign_throughput
    ...: begin/end -->`` and ``<!-- warm_swing ...: begin/end -->`` markers) kept, before
    the batch core's section."""
    import re

    old = DOC.read_text(encoding="utf-8") if DOC.exists() else ""
    blocks = [m.group(0) for m in re.finditer(
        r"<!-- (campaign_throughput|warm_swing) (\S+): begin -->.*?<!-- \1 \2: end -->",
        old, flags=re.S)]
    if not blocks:
        return md
    at = md.find("\n## Calling the batch core")
    at = at if at >= 0 else len(md)
    return md[:at] + "\n" + "\n\n".join(blocks) + "\n" + md[at:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--members", type=int, default=10,
                    help="family members of the campaign (x 2 speeds; 0: no campaign)")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=10,
                    help="times the planned cases are judged in the judged-only run")
    ap.add_argument("--no-doc", action="store_true", help=f"do not write {DOC.name}")
    a = ap.parse_args(argv)
    fmus = build_fmus.build(native=True)
    loads = [os.getloadavg()[0]]
    steps = per_step(fmus, a.rounds)
    for k, us, r, f in steps:
        print(f"{k}: {us:.2f} µs/step, {r:.3f} of the baseline, {f:.3f} of the flat one",
              flush=True)
    corner = corners(a.rounds)
    print(f"corners: {corner}", flush=True)
    camp = campaign_rows(fmus, a.members, a.processes, a.repeat) if a.members > 0 else None
    if camp:
        print(f"campaign: {camp}", flush=True)
    loads.append(os.getloadavg()[0])
    md = report(steps, corner, camp, a, loads)
    print(md)
    if not a.no_doc:
        DOC.write_text(keep_sections(md), encoding="utf-8")
        print(f"wrote {DOC}")
    return 0 if (camp is None or camp["same_as_full"]) and math.isfinite(corner["diff"]) \
        else 1


if __name__ == "__main__":
    sys.exit(main())
