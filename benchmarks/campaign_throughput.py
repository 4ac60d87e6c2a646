"""Benchmark (not a test): issue 26's campaign in the fast configuration, everything included.

Runs the issue's campaign exactly (``[family] members = 250, seed = 7``, ``v_x = [25,
27]``: 500 cases, planned, t_end 4.5 s) as ``golfrig campaign FILE --processes 2
--no-figures`` in a child process, with the fast configuration's keys added
(``[fmus] native = true``: judged through the native FMUs; ``[planning] warm = true``:
anchors planned in full, every other case warm-started, :mod:`rigs.campaign.warm`), and
measures from the command's start to its exit (interpreter start-up, imports, the
workers' start-up, FMU load, planning, judging, every report): swings/s, and the CPU of
the command and its workers (``RUSAGE_CHILDREN``) per case. The FMUs are built first
(not timed: ``golfrig campaign`` reuses built FMUs).

Then where the time went, from ``results.csv`` (each row's ``seconds``: its planning
and judging in its process): by ``plan_path`` (warm / full) and verdict. And the pass
share against the full planner: a subsample of ``--check`` warm-planned cases (every
k-th) planned in full and judged through the same FMUs (:func:`rigs.campaign.executors.
run_local` without warm starts, 2 processes): how many verdicts agree.

``--uncertainty`` sets ``[base] uncertainty`` (default: omitted, the issue 21 default set
the campaign file means; ``none``: the ladders on the model alone). Writes its section of
``docs/throughput.md`` (between the markers :data:`BEGIN` and :data:`END`, one per
``--uncertainty``; ``benchmarks/throughput.py`` keeps them) with the machine and the load
average before and after; ``--no-doc`` prints only.

``--baseline``: also the same campaign without the fast keys (every case planned in full,
judged through the pythonfmu FMUs), timed the same way.

Usage: python benchmarks/campaign_throughput.py [--members 250] [--processes 2]
       [--uncertainty none] [--anchors 8] [--check 20] [--baseline] [--no-doc]
"""

from __future__ import annotations

import argparse
import collections
import csv
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402
from rigs.campaign.executors import run_local  # noqa: E402
from rigs.campaign.report import result_row  # noqa: E402
from rigs.campaign.runner import load_campaign  # noqa: E402

DOC = ROOT / "docs" / "throughput.md"
BEGIN = "<!-- campaign_throughput {which}: begin -->"
END = "<!-- campaign_throughput {which}: end -->"


def campaign_file(members: int, uncertainty: str | None, anchors: int, fast: bool) -> str:
    """The issue's campaign (and, ``fast``, the fast configuration's keys)."""
    unc = "" if uncertainty is None else f"uncertainty = [\"{uncertainty}\"]\n"
    text = (f"format_version = 1\nname = \"issue26\"\n[fmus]\nplant = \"golfrig\"\n"
            f"controller = \"energy\"\n{'native = true' if fast else ''}\n"
            f"[base]\nmode = \"planned\"\nh = 0.001\nt_end = 4.5\n{unc}"
            f"[family]\nmembers = {members}\nseed = 7\n[axes]\nv_x = [25.0, 27.0]\n")
    if fast:
        text += f"[planning]\nwarm = true\nanchors = {anchors}\n"
    return text


def run_cli(path: Path, out: Path, processes: int, fmu_dir: Path) -> tuple[float, float]:
    """``golfrig campaign`` as a user runs it: (wall s, CPU s of it and its workers)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-m", "rigs.cli", "campaign", str(path), "--out",
                        str(out), "--processes", str(processes), "--no-figures", "--quiet",
                        "--fmu-dir", str(fmu_dir)], env=env, cwd=ROOT,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode not in (0, 3):
        raise SystemExit(f"golfrig campaign exited {r.returncode}:\n{r.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def by_path(rows) -> dict:
    """(plan_path, verdict) -> (cases, sum of their seconds)."""
    out = collections.defaultdict(lambda: [0, 0.0])
    for r in rows:
        k = (r["plan_path"] or "-", r["verdict"])
        out[k][0] += 1
        out[k][1] += float(r["seconds"])
    return dict(sorted(out.items()))


def check_full(path: Path, rows, n: int, fmus: dict, processes: int) -> tuple:
    """The verdicts of ``n`` warm-planned cases (every k-th) planned in full and judged
    through the same FMUs: (agree, compared, [disagreeing keys])."""
    camp = load_campaign(path)
    warm = [r["case"] for r in rows if r["plan_path"] == "warm"]
    step = max(1, len(warm) // max(n, 1))
    pick = set(warm[::step][:n])
    cases = [c for c in camp.cases if c.key in pick]
    got = []
    run_local(cases, fmus, processes, got.append)
    by = {r["case"]: r["verdict"] for r in rows}
    verdict = {r["key"]: result_row(r)["verdict"] for r in got}
    bad = sorted(k for k in verdict if verdict[k] != by[k])
    return len(verdict) - len(bad), len(verdict), bad


def machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    except OSError:
        return platform.platform()
    keep = ("Architecture", "CPU(s):", "Model name", "Thread(s) per core", "Core(s) per",
            "Socket(s)", "Hypervisor vendor")
    return ", ".join(" ".join(ln.split()) for ln in out.splitlines()
                     if ln.strip().startswith(keep))


def section(a, res, loads) -> str:
    which = a.uncertainty or "default"
    n, wall, cpu = res["cases"], res["wall"], res["cpu"]
    unc = ("`[base] uncertainty` omitted: issue 21's default set (20 corner robots)"
           if a.uncertainty is None else f"`[base] uncertainty = [\"{a.uncertainty}\"]`")
    md = [BEGIN.format(which=which),
          f"## The issue's campaign, fast configuration ({unc})", "",
          f"Written by `python benchmarks/campaign_throughput.py --members {a.members} "
          f"--processes {a.processes}" + (f" --uncertainty {a.uncertainty}"
                                          if a.uncertainty else "")
          + f" --anchors {a.anchors} --check {a.check}` on "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; load average "
          f"{loads[0]:.2f} before, {loads[1]:.2f} after (the machine is shared: the CPU "
          f"rows are the measure); {machine()}; Python {platform.python_version()}.", "",
          f"`golfrig campaign FILE --processes {a.processes} --no-figures` on {n} cases "
          f"({a.members} family members x 2 speeds) with `[fmus] native = true` (judged "
          f"through GolfrigPlantNative.fmu / GolfrigControllerNative.fmu) and `[planning] "
          f"warm = true, anchors = {a.anchors}` (tries 3), timed from the command's start "
          f"to its exit:", "",
          "| | value |", "|---|---|",
          f"| wall s, everything included | {wall:.1f} |",
          f"| **judged swings/s** | **{n / wall:.2f}** |",
          f"| CPU s (the command and its workers) | {cpu:.1f} |",
          f"| CPU ms per case | {1e3 * cpu / n:.0f} |",
          f"| swings/s that CPU gives on {a.processes} free cores | "
          f"{a.processes * n / cpu:.1f} |",
          f"| cases passing | {res['passed']} of {n} |", *(
              [f"| the same campaign without the fast keys (full plans, pythonfmu FMUs): "
               f"wall s / CPU s / swings/s from CPU on {a.processes} cores | "
               f"{res['baseline'][0]:.1f} / {res['baseline'][1]:.1f} / "
               f"{a.processes * n / res['baseline'][1]:.1f} |"] if "baseline" in res else []),
          "",
          "Where it went (each row's `seconds`: its planning and judging, wall, in its "
          "process; the rest of the wall is start-up, the anchors' phase ending unevenly, "
          "and the reports):", "",
          "| plan_path | verdict | cases | s in all | s per case |", "|---|---|---|---|---|"]
    for (p, v), (k, s) in res["paths"].items():
        md.append(f"| {p} | {v} | {k} | {s:.1f} | {s / k:.3f} |")
    agree, compared, bad = res["check"]
    md += ["", f"Against the full planner: {compared} warm-planned cases (every k-th) "
           f"planned in full and judged through the same FMUs: {agree} of {compared} "
           f"verdicts agree" + (f" (differ: {', '.join(bad)})" if bad else "") + ".",
           END.format(which=which)]
    return "\n".join(md)


def write_section(text: str, which: str, tool: str = "campaign_throughput") -> None:
    """``text`` as the section ``which`` of benchmark ``tool`` in docs/throughput.md: in
    place of the one between its markers, else before the batch core's section
    (``benchmarks/throughput.py`` keeps these sections when it rewrites the file)."""
    doc = DOC.read_text(encoding="utf-8") if DOC.exists() else ""
    b = BEGIN.replace("campaign_throughput", tool).format(which=which)
    e = END.replace("campaign_throughput", tool).format(which=which)
    if b in doc and e in doc:
        doc = doc[:doc.index(b)] + text + doc[doc.index(e) + len(e):]
    else:
        at = doc.find("\n## Calling the batch core")
        doc = (doc[:at] + "\n" + text + "\n" + doc[at:] if at >= 0
               else doc.rstrip("\n") + "\n\n" + text + "\n")
    DOC.write_text(doc, encoding="utf-8")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--members", type=int, default=250)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--uncertainty", default=None, help="[base] uncertainty (e.g. none)")
    ap.add_argument("--anchors", type=int, default=8)
    ap.add_argument("--check", type=int, default=20,
                    help="warm-planned cases planned in full too (the pass share)")
    ap.add_argument("--baseline", action="store_true",
                    help="also the same campaign without the fast keys (full plans, the "
                    "pythonfmu FMUs)")
    ap.add_argument("--no-doc", action="store_true")
    a = ap.parse_args(argv)
    fmus = build_fmus.build(native=True)
    fmu_dir = Path(fmus["plant"]).parent
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory(prefix="golfrig-ct-") as tmp:
        path = Path(tmp) / "issue26.toml"
        path.write_text(campaign_file(a.members, a.uncertainty, a.anchors, True))
        wall, cpu = run_cli(path, Path(tmp) / "out", a.processes, fmu_dir)
        with open(Path(tmp) / "out" / "results.csv", newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        res = dict(cases=len(rows), wall=wall, cpu=cpu, paths=by_path(rows),
                   passed=sum(r["verdict"] == "PASS" for r in rows))
        print(f"{len(rows)} cases in {wall:.1f} s: {len(rows) / wall:.2f} swings/s; CPU "
              f"{cpu:.1f} s; {res['paths']}", flush=True)
        if a.baseline:
            slow = Path(tmp) / "issue26_full.toml"
            slow.write_text(campaign_file(a.members, a.uncertainty, a.anchors, False))
            bw, bc = run_cli(slow, Path(tmp) / "out_full", a.processes, fmu_dir)
            res["baseline"] = (bw, bc)
            print(f"baseline: {bw:.1f} s wall, {bc:.1f} s CPU", flush=True)
        native = {**{k: str(v) for k, v in fmus.items()}, "plant": str(fmus["plant_native"]),
                  "controller": str(fmus["controller_native"])}
        res["check"] = check_full(path, rows, a.check, native, a.processes)
    loads.append(os.getloadavg()[0])
    md = section(a, res, loads)
    print(md)
    if not a.no_doc:
        write_section(md, a.uncertainty or "default")
        print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
