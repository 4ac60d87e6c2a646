"""Benchmark (not a test): the planner's reach against the oracle's v_max (issue 22 item 4).

For the named robots (light, heavy) and the developers' family (:func:`rigs.robots.family.
draw_family`, first ``--members`` robots of seed 2026), with the paper's finish theta_f:

* the oracle's v_max (:func:`rigs.limits.verdict.solve_summary`: default grid, the
  requirements of :mod:`rigs.verify.requirements`) and its binding constraints;
* the planner's reach: the highest v_x at which :func:`rigs.plan.planner.plan_swing` (on
  the sampled reference, which equals the co-simulation to round-off) passes every
  requirement, by bisection on v_x between a passing speed (``--lo``, 20 m/s) and v_max,
  to ``--tol`` (0.5 %) of v_max; the requirements failed just above the reach (the
  planner's binding side);
* the efficiency reach / v_max (target >= 98 %) and the planner's verdict at 98 % of v_max.

Writes the table between the ``planner-efficiency`` markers of docs/limits.md and the plot
docs/figures/planner_efficiency.png (``--no-docs``: stdout only).

Usage:
    python benchmarks/planner_efficiency.py --members 10 --jobs 2    # ~12 robots, ~25 min
    python benchmarks/planner_efficiency.py --members 0              # light and heavy only
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmu_src.model.params import BY_NAME, controller_params, plant_params, plant_setup  # noqa: E402,I001
from rigs.limits.verdict import solve_summary  # noqa: E402
from rigs.plan.planner import plan_swing  # noqa: E402
from rigs.robots.family import draw_family  # noqa: E402

DOC = ROOT / "docs" / "limits.md"
FIG = ROOT / "docs" / "figures" / "planner_efficiency.png"
BEGIN, END = "<!-- planner-efficiency -->", "<!-- /planner-efficiency -->"


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def robots(members: int) -> list:
    out = [("light", {"variant": "light"}), ("heavy", {"variant": "heavy"})]
    for k, m in enumerate(draw_family(members) if members else []):
        out.append((f"family {k} ({m['variant']})", m))
    return out


def _plan(pm, v, theta_f):
    sp = plan_swing(controller_params(v_x=v, theta_f=theta_f), pm, plant_setup(), h=1e-3)
    return bool(sp.plan.passed), tuple(sp.plan.failed)


def measure(item, lo=20.0, tol=0.005) -> dict:
    name, over = item
    t0 = time.perf_counter()
    pm = plant_params(**over)
    theta_f = BY_NAME["theta_f"].default
    orc = solve_summary(pm, theta_f=theta_f)
    v_max = orc["v_max"]
    row = {"robot": name, "v_max": v_max, "oracle_binding": orc.get("binding", []),
           "oracle_status": orc["status"], "oracle_s": orc.get("seconds"),
           "reach": math.nan, "planner_fails": (), "at98": None, "at98_fails": ()}
    if v_max is None:
        row["seconds"] = time.perf_counter() - t0
        return row
    a = lo
    ok, fails = _plan(pm, a, theta_f)
    while not ok and a > 10.0:  # a speed the planner passes, below lo if need be
        a -= 2.5
        ok, fails = _plan(pm, a, theta_f)
    if ok:
        b, above = v_max, ()
        while b - a > tol * v_max:
            m = 0.5 * (a + b)
            ok_m, f_m = _plan(pm, m, theta_f)
            if ok_m:
                a = m
            else:
                b, above = m, f_m
            log(f"  {name}: {m:.3f} m/s {'pass' if ok_m else 'FAIL ' + ','.join(f_m)}")
        row["reach"], row["planner_fails"] = a, above
    row["at98"], row["at98_fails"] = _plan(pm, 0.98 * v_max, theta_f)
    row["seconds"] = time.perf_counter() - t0
    log(f"{name}: v_max {v_max:.2f}, reach {row['reach']:.2f} ({row['seconds']:.0f} s)")
    return row


def table(rows) -> str:
    out = ["| robot | oracle v_max [m/s] | oracle binds | planner reach [m/s] | "
           "efficiency | planner fails above its reach | planned swing at 98 % v_max |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        v, reach = r["v_max"], r["reach"]
        eff = f"{100 * reach / v:.0f} %" if v and math.isfinite(reach) else "--"
        at98 = ("--" if r["at98"] is None else "pass" if r["at98"]
                else "FAIL " + ", ".join(r["at98_fails"]))
        out.append(f"| {r['robot']} | {v:.2f} | {', '.join(r['oracle_binding'])} | "
                   f"{reach:.2f} | {eff} | {', '.join(r['planner_fails']) or '--'} | {at98} |"
                   if v is not None else
                   f"| {r['robot']} | not converged ({r['oracle_status']}) | | | | | |")
    effs = [r["reach"] / r["v_max"] for r in rows if r["v_max"] and math.isfinite(r["reach"])]
    if effs:
        out.append("")
        med = sorted(effs)[len(effs) // 2]
        out.append(f"Efficiency over {len(effs)} robots: median {100 * med:.0f} %, "
                   f"lowest {100 * min(effs):.0f} %, highest {100 * max(effs):.0f} %; "
                   f"{sum(e >= 0.98 for e in effs)} of {len(effs)} at the 98 % target.")
    return "\n".join(out)


def plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["v_max"] and math.isfinite(r["reach"])]
    fig, ax = plt.subplots(figsize=(6.5, 5))
    top = max(r["v_max"] for r in ok) * 1.05
    ax.plot([0, top], [0, top], color="grey", lw=0.8, label="reach = v_max")
    ax.plot([0, top], [0, 0.98 * top], color="grey", lw=0.8, ls="--", label="98 % target")
    for r in ok:
        c = "C0" if "light" in r["robot"] else "C3"
        ax.scatter(r["v_max"], r["reach"], color=c, marker="*" if "family" not in r["robot"]
                   else "o", s=80 if "family" not in r["robot"] else 30)
    ax.scatter([], [], color="C0", label="light-club base")
    ax.scatter([], [], color="C3", label="heavy-club base")
    ax.set_xlabel("oracle v_max [m/s]")
    ax.set_ylabel("planner reach [m/s]")
    ax.set_xlim(0.0, top)
    ax.set_ylim(0.0, top)
    ax.set_title("planner reach against the oracle (stars: named robots)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_doc(text: str) -> None:
    doc = DOC.read_text()
    if BEGIN in doc and END in doc:
        head, rest = doc.split(BEGIN, 1)
        doc = head + BEGIN + "\n" + text + "\n" + END + rest.split(END, 1)[1]
    else:
        doc += f"\n{BEGIN}\n{text}\n{END}\n"
    DOC.write_text(doc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=10, help="family robots (default 10)")
    ap.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--lo", type=float, default=20.0, help="bisection's low end [m/s]")
    ap.add_argument("--tol", type=float, default=0.005, help="bisection's width / v_max")
    ap.add_argument("--json", default=None, metavar="FILE", help="also write the rows (and "
                    "read them back: a robot already in FILE is not measured again)")
    ap.add_argument("--no-docs", action="store_true", help="print only")
    a = ap.parse_args(argv)
    items = robots(a.members)
    t0 = time.perf_counter()
    done = {}
    if a.json and Path(a.json).is_file():  # resume: the robots measured before are kept
        done = {r["robot"]: r for r in json.loads(Path(a.json).read_text())}
    todo = [it for it in items if it[0] not in done]
    if a.jobs > 1:
        with multiprocessing.get_context("spawn").Pool(a.jobs) as pool:
            for r in pool.starmap(measure, [(it, a.lo, a.tol) for it in todo]):
                done[r["robot"]] = r
    else:
        for it in todo:
            done[it[0]] = measure(it, a.lo, a.tol)
            if a.json:
                Path(a.json).write_text(json.dumps(list(done.values()), indent=1, default=str))
    rows = [done[name] for name, _ in items]
    wall = time.perf_counter() - t0
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=str))
    text = table(rows) + (f"\n\nMeasured by `benchmarks/planner_efficiency.py --members "
                          f"{a.members} --jobs {a.jobs}` in {wall / 60:.0f} min "
                          f"(bisection to {100 * a.tol:g} % of v_max from {a.lo:g} m/s).")
    print(text)
    if not a.no_docs:
        plot(rows, FIG)
        write_doc(text + f"\n\n![planner reach against v_max](figures/{FIG.name})")
        log(f"wrote {DOC} and {FIG}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
