"""Benchmark (not a test): the planner's reach against the oracle's v_max (issue 22 item 4).

For the named robots (light, heavy) and the developers' family (:func:`rigs.robots.family.
draw_family`, first ``--members`` robots of seed 2026), with the paper's finish theta_f:

* the oracle's v_max (:func:`rigs.limits.verdict.solve_summary`: default grid, the
  requirements of :mod:`rigs.verify.requirements`) and its binding constraints;
* the energy-law planner's reach: the highest v_x at which the planner ``golfrig swing``
  uses (``--planner robust``, default: :func:`rigs.plan.knob_search.plan_robust` against
  the default uncertainty set; ``--planner ladder``: :func:`rigs.plan.planner.plan_swing`)
  passes every requirement on the model (the sampled reference, which equals the
  co-simulation to round-off), by bisection on v_x between a passing speed (``--lo``,
  20 m/s) and v_max, to ``--tol`` (0.5 %) of v_max; the requirements failed just above
  the reach (the planner's binding side);
* the efficiency reach / v_max (target >= 98 %) and the planner's verdict at 98 % of v_max;
* the plan style ``optimal`` (:mod:`rigs.limits.optimal_style`, not the paper's law):
  its reach, the fastest swing of the robot with the style's headroom on every limit
  (one more solve), swung through the plant and tracking FMUs by feedforward + PD and
  judged by every requirement at that speed (:func:`rigs.cli.optimal_style.swing_optimal`;
  ``--no-optimal`` skips it).

Writes the table between the ``planner-efficiency`` markers of docs/limits.md and the plot
docs/figures/planner_efficiency.png (``--no-docs``: stdout only).

Usage:
    python benchmarks/planner_efficiency.py --members 10 --jobs 2    # 12 robots, ~40 min
    python benchmarks/planner_efficiency.py --members 0              # light and heavy only
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmu_src.model.params import BY_NAME, controller_params, plant_params, plant_setup  # noqa: E402,I001
from rigs.limits.verdict import solve_summary  # noqa: E402
from rigs.plan.knob_search import plan_robust  # noqa: E402
from rigs.plan.planner import plan_swing  # noqa: E402
from rigs.robots.family import draw_family  # noqa: E402
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY  # noqa: E402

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


def _plan(pm, v, theta_f, planner="robust"):
    pc, setup = controller_params(v_x=v, theta_f=theta_f), plant_setup()
    sp = (plan_robust(pc, pm, setup, DEFAULT_UNCERTAINTY, h=1e-3) if planner == "robust"
          else plan_swing(pc, pm, setup, h=1e-3))
    return bool(sp.plan.passed), tuple(sp.plan.failed)


def _reach(name, pm, theta_f, v_max, lo, tol, planner):
    """The planner's reach by bisection: ``(reach, failed just above it)``."""
    a = lo
    ok, fails = _plan(pm, a, theta_f, planner)
    while not ok and a > 10.0:  # a speed the planner passes, below lo if need be
        a -= 2.5
        ok, fails = _plan(pm, a, theta_f, planner)
    if not ok:
        return math.nan, fails
    b, above = v_max, ()
    while b - a > tol * v_max:
        m = 0.5 * (a + b)
        ok_m, f_m = _plan(pm, m, theta_f, planner)
        if ok_m:
            a = m
        else:
            b, above = m, f_m
        log(f"  {name}: {m:.3f} m/s {'pass' if ok_m else 'FAIL ' + ','.join(f_m)}")
    return a, above


def _optimal(name, over, theta_f, fmus, keep=None):
    """The plan style ``optimal``'s reach on robot ``over``, swung through the FMUs;
    ``keep``: a folder for the tightened optimum (``<robot>.npz``) and its plan."""
    from rigs.cli.optimal_style import swing_optimal
    from rigs.limits.optimal_style import optimal_plan
    from rigs.plan.scenarios import paper_scenario

    rest = {k: v for k, v in over.items() if k != "variant"}
    pm = plant_params(**over)
    planned = optimal_plan(pm, v_x=1e3, theta_f=theta_f)  # above any reach: the fastest
    out = {"opt_reach": planned.v_reach if planned.converged else None,
           "opt_status": planned.optimum.status, "opt_s": planned.summary()["seconds"],
           "opt_binding": list(planned.optimum.binding), "opt_v_fmu": None,
           "opt_failed": None, "opt_margins": {}}
    if not planned.converged:
        return out
    planned.v_requested = planned.v_reach
    if keep is not None:
        import numpy as np

        o = planned.fastest
        Path(keep).mkdir(parents=True, exist_ok=True)
        np.savez(Path(keep) / f"{name.replace(' ', '_')}.npz", time=o.time, x=o.x, u=o.u,
                 t_impact=o.t_impact, t_settled=o.t_settled, v_max=o.v_max)
    sc = paper_scenario(v_x=round(planned.v_reach, 6), theta_f=theta_f,
                        variant=over.get("variant", "light"), plant=rest, t_end=4.5)
    with tempfile.TemporaryDirectory(prefix="golfrig-opt-") as tmp:
        sw = swing_optimal(sc, fmus, Path(tmp), planned=planned, log=log)
    out["opt_v_fmu"] = sw.v_x
    out["opt_failed"] = [v.name for v in sw.verdicts if v.passed is False]
    out["opt_margins"] = {v.name: v.margin for v in sw.verdicts}
    log(f"{name}: optimal style reach {planned.v_reach:.3f} m/s, through the FMUs "
        f"{sw.v_x:.3f} m/s, fails {out['opt_failed'] or 'nothing'}")
    return out


def measure(item, lo=20.0, tol=0.005, planner="robust", fmus=None, keep=None,
            row=None) -> dict:
    """One robot's row; ``row``: a row measured before, of which only the optimal style
    is measured again."""
    name, over = item
    t0 = time.perf_counter()
    if row is not None:
        row.update(_optimal(name, over, BY_NAME["theta_f"].default, fmus, keep))
        return row
    pm = plant_params(**over)
    theta_f = BY_NAME["theta_f"].default
    orc = solve_summary(pm, theta_f=theta_f)
    v_max = orc["v_max"]
    row = {"robot": name, "v_max": v_max, "oracle_binding": orc.get("binding", []),
           "oracle_status": orc["status"], "oracle_s": orc.get("seconds"),
           "reach": math.nan, "planner_fails": (), "at98": None, "at98_fails": (),
           "planner": planner, "opt_reach": None}
    if v_max is None:
        row["seconds"] = time.perf_counter() - t0
        return row
    row["reach"], row["planner_fails"] = _reach(name, pm, theta_f, v_max, lo, tol, planner)
    row["at98"], row["at98_fails"] = _plan(pm, 0.98 * v_max, theta_f, planner)
    if fmus is not None:
        row.update(_optimal(name, over, theta_f, fmus, keep))
    row["seconds"] = time.perf_counter() - t0
    log(f"{name}: v_max {v_max:.2f}, reach {row['reach']:.2f} ({row['seconds']:.0f} s)")
    return row


def _pct(num, den) -> str:
    return f"{100 * num / den:.1f} %" if den and num is not None and math.isfinite(num) else "--"


def _measure_job(job) -> dict:
    return measure(*job)


def table(rows) -> str:
    out = ["| robot | oracle v_max [m/s] | oracle binds | energy law: reach [m/s] | "
           "efficiency | fails above its reach | at 98 % v_max | optimal style: reach "
           "[m/s] | efficiency | through the FMUs [m/s] | its requirements |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        v, reach = r["v_max"], r["reach"]
        if v is None:
            out.append(f"| {r['robot']} | not converged ({r['oracle_status']}) |"
                       + " |" * 9)
            continue
        at98 = ("--" if r["at98"] is None else "pass" if r["at98"]
                else "FAIL " + ", ".join(r["at98_fails"]))
        o = r.get("opt_reach")
        if o is None:
            opt = (f"-- | -- | -- | {r.get('opt_status', 'not run')}" if "opt_status" in r
                   else "-- | -- | -- | not run")
        else:
            failed = r.get("opt_failed") or []
            opt = (f"{o:.2f} | {_pct(o, v)} | {r['opt_v_fmu']:.2f} | "
                   + ("all pass" if not failed else "FAIL " + ", ".join(failed)))
        out.append(f"| {r['robot']} | {v:.2f} | {', '.join(r['oracle_binding'])} | "
                   f"{reach:.2f} | {_pct(reach, v)} | {', '.join(r['planner_fails']) or '--'} "
                   f"| {at98} | {opt} |")
    for label, key in (("energy law", "reach"), ("optimal style", "opt_reach")):
        effs = [r[key] / r["v_max"] for r in rows if r["v_max"] and r.get(key) is not None
                and math.isfinite(r[key]) and (key == "reach" or not r.get("opt_failed"))]
        if not effs:
            continue
        out.append("")
        med = sorted(effs)[len(effs) // 2]
        out.append(f"{label}: efficiency over {len(effs)} robots median {100 * med:.1f} %, "
                   f"lowest {100 * min(effs):.1f} %, highest {100 * max(effs):.1f} %; "
                   f"{sum(e >= 0.98 for e in effs)} of {len(effs)} at the 98 % target"
                   + (" (counted only where its swing passes every requirement through "
                      "the FMUs)" if key == "opt_reach" else "") + ".")
    return "\n".join(out)


def plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["v_max"]]
    fig, ax = plt.subplots(figsize=(6.5, 5))
    top = max(r["v_max"] for r in ok) * 1.05
    ax.plot([0, top], [0, top], color="grey", lw=0.8, label="reach = v_max")
    ax.plot([0, top], [0, 0.98 * top], color="grey", lw=0.8, ls="--", label="98 % target")
    for r in ok:
        c = "C0" if "light" in r["robot"] else "C3"
        named = "family" not in r["robot"]
        if math.isfinite(r["reach"]):
            ax.scatter(r["v_max"], r["reach"], color=c, marker="*" if named else "o",
                       s=80 if named else 30)
        if r.get("opt_reach") is not None and not r.get("opt_failed"):
            ax.scatter(r["v_max"], r["opt_reach"], facecolors="none", edgecolors=c,
                       marker="D" if named else "s", s=60 if named else 30)
    ax.scatter([], [], color="C0", label="light-club base")
    ax.scatter([], [], color="C3", label="heavy-club base")
    ax.scatter([], [], color="k", marker="o", s=30, label="energy law (knob search)")
    ax.scatter([], [], facecolors="none", edgecolors="k", marker="s", s=30,
               label="plan style 'optimal' (with headroom)")
    ax.set_xlabel("oracle v_max [m/s]")
    ax.set_ylabel("reach [m/s]: highest v_x meeting every requirement")
    ax.set_xlim(0.0, top)
    ax.set_ylim(0.0, top)
    ax.set_title("reach against the oracle (stars, diamonds: named robots)", fontsize=10)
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
    ap.add_argument("--planner", choices=("robust", "ladder"), default="robust",
                    help="the energy-law planner: robust (the knob search golfrig swing "
                    "uses, default) or ladder (plan_swing)")
    ap.add_argument("--no-optimal", action="store_true",
                    help="skip the plan style 'optimal' (one more solve and a swing each)")
    ap.add_argument("--redo-optimal", action="store_true",
                    help="with --json: measure the optimal style again on the robots "
                    "in FILE where it failed or did not converge (their energy-law rows "
                    "kept)")
    ap.add_argument("--keep", default=None, metavar="DIR",
                    help="keep each tightened optimum as DIR/<robot>.npz")
    a = ap.parse_args(argv)
    items = robots(a.members)
    t0 = time.perf_counter()
    done = {}
    if a.json and Path(a.json).is_file():  # resume: the robots measured before are kept
        done = {r["robot"]: r for r in json.loads(Path(a.json).read_text())}
    todo = [it for it in items if it[0] not in done
            or (a.redo_optimal and (done[it[0]].get("opt_failed") or
                                    done[it[0]].get("opt_reach") is None))]
    with tempfile.TemporaryDirectory(prefix="golfrig-eff-") as tmp:
        fmus = None
        if not a.no_optimal:
            import build_fmus

            fmus = build_fmus.build(Path(tmp))
        work = [(it, a.lo, a.tol, a.planner, fmus, a.keep,
                 done.get(it[0]) if a.redo_optimal else None) for it in todo]
        if a.jobs > 1:
            with multiprocessing.get_context("spawn").Pool(a.jobs) as pool:
                for r in pool.imap_unordered(_measure_job, work):
                    done[r["robot"]] = r
                    if a.json:  # kept as each robot ends: a rerun resumes
                        Path(a.json).write_text(json.dumps(list(done.values()), indent=1,
                                                           default=str))
        else:
            for w in work:
                done[w[0][0]] = measure(*w)
                if a.json:
                    Path(a.json).write_text(json.dumps(list(done.values()), indent=1,
                                                       default=str))
    rows = [done[name] for name, _ in items]
    wall = time.perf_counter() - t0
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=str))
    text = table(rows) + (f"\n\nMeasured by `benchmarks/planner_efficiency.py --members "
                          f"{a.members} --jobs {a.jobs}` in {wall / 60:.0f} min "
                          f"(energy law: the {a.planner} planner, bisection to "
                          f"{100 * a.tol:g} % of v_max from {a.lo:g} m/s).")
    print(text)
    if not a.no_docs:
        plot(rows, FIG)
        write_doc(text + f"\n\n![planner reach against v_max](figures/{FIG.name})")
        log(f"wrote {DOC} and {FIG}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
