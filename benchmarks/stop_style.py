"""Benchmark (not a test): the stop plan style against the stop-free plan (issue 21 item 8,
docs/stop-style.md), through the FMUs.

For each robot (light, heavy) and v_x (25, 27, 29 m/s) the planner plans twice on the
model, ``style="free"`` (golfrig swing's default) and ``style="stops"``
(:mod:`rigs.plan.stop_style`, ``golfrig swing --plan-style stops``); each plan swings the
built FMUs (``rigs.plan.scenarios.run_swing``: Gauss-Seidel, 1 ms, 6 s) and is judged by
:func:`rigs.verify.requirements.evaluate` (what ``golfrig swing`` prints). One row per
swing: v_x at impact, the finish error theta - theta_f at the end, the largest stop
torque, the stop energy at the top of the backswing and the brake's after impact
(:func:`rigs.plan.stop_style.stop_use`), the shoulder's peak torque and its effort
(integral of |tau1| dt to impact), tau1's total variation from the top to the finish, the
robustness on the corner robots, and every requirement's margin. With ``--figure`` it
draws the stop torque and the stored stop energy over time of the light and heavy
27 m/s swings of both styles.

Usage:
    python benchmarks/stop_style.py                     # light and heavy, 25 27 29 m/s
    python benchmarks/stop_style.py --variant light --v-x 27 --figure docs/figures/stop-style.png
Progress (the planner's lines) goes to stderr; the table (markdown) to stdout.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from fmu_src.model.stops import stop_energy_phys  # noqa: E402
from rigs.plan.scenarios import paper_scenario, plan, run_swing  # noqa: E402
from rigs.plan.stop_style import stop_use  # noqa: E402
from rigs.verify.metrics import impact  # noqa: E402

MARGINS = ("speed", "finish", "tau1_smoothness", "shoulder_range", "stop_peak")


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def swing(variant: str, v_x: float, style: str, fmus) -> dict:
    """One planned swing of ``style`` through the FMUs: its row and its data."""
    sc = paper_scenario(variant=variant, v_x=v_x)
    sc.style = style
    t0 = time.perf_counter()
    notes = []
    plan(sc, log=lambda m: (notes.append(m), _log(m)))
    t_plan = time.perf_counter() - t0
    rep = run_swing(sc, fmus["plant"], fmus["controller"], None, plots=False, log=_log)
    d, pm = rep.result.data, sc.pm
    use = stop_use(d, pm)
    hit = impact(d)
    k = hit[0] + 1 if hit else len(d)
    v = {x.name: x for x in rep.verdicts}
    row = dict(variant=variant, v_x=v_x, style=style, vx=rep.metrics.vx_impact,
               finish=float(d["theta"][-1] - sc.pc.theta_f),
               stop_peak=float(np.max(np.abs(d["tau_st"]))), e_top=use.top_energy,
               tau_top=use.top_torque, e_brake=use.brake_energy,
               tau1_peak=float(np.max(np.abs(d["tau1"]))),
               tau1_effort=float(np.sum(np.abs(d["tau1"][:k])) * sc.h),
               tau1_tv=v["tau1_smoothness"].value, failed=[n for n, x in v.items()
                                                           if x.passed is False],
               margins={n: v[n].margin for n in MARGINS}, robust=sc.plan.robust,
               corner_failures=len(sc.plan.corner_failures), t_plan=t_plan,
               runs=sc.plan.runs, pc=sc.pc, pm=pm, data=d)
    row["note"] = next((m[len("planner: "):] for m in notes if m.startswith("planner: stops:")),
                       "")
    return row


def print_table(rows) -> None:
    print("| robot | v_x | style | v_x at impact [m/s] | finish [rad] | stop peak [N.m] | "
          "stop energy top [J] | brake [J] | tau1 peak [N.m] | int |tau1| dt [N.m.s] | "
          "tau1 TV [N.m] | margins: speed %, finish s, TV N.m, range deg, stop N.m | "
          "fails | corners failing | plan [s] |")
    print("|" + "---|" * 15)
    for r in rows:
        m = r["margins"]
        marg = ", ".join(f"{m[n]:.3g}" for n in MARGINS)
        print(f"| {r['variant']} | {r['v_x']:g} | {r['style']} | {r['vx']:.3f} | "
              f"{r['finish']:+.4f} | {r['stop_peak']:.1f} | {r['e_top']:.3f} | "
              f"{r['e_brake']:.3f} | {r['tau1_peak']:.1f} | {r['tau1_effort']:.1f} | "
              f"{r['tau1_tv']:.0f} | {marg} | {', '.join(r['failed']) or '-'} | "
              f"{r['corner_failures']} | {r['t_plan']:.0f} |")
    for r in rows:
        if r["note"]:
            print(f"\n{r['variant']} {r['v_x']:g} m/s: {r['note']}")

def figure(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = [r for r in rows if r["v_x"] == 27.0] or rows
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for r in sel:
        d, pm = r["data"], r["pm"]
        e = [stop_energy_phys(float(x), pm) for x in d["theta2"]]
        lab = f"{r['variant']} {r['v_x']:g} m/s, {r['style']}"
        ls = "-" if r["style"] == "stops" else ":"
        ax[0].plot(d["time"], d["tau_st"], ls, label=lab)
        ax[1].plot(d["time"], e, ls, label=lab)
    ax[0].set_ylabel("stop torque [N.m]")
    ax[1].set_ylabel("stored stop energy [J]")
    ax[1].set_xlabel("time [s]")
    ax[0].set_xlim(0.0, 1.5)
    ax[0].legend(fontsize=7)
    for a in ax:
        a.grid(True, alpha=0.4)
    ax[0].set_title("The stop plan style: the clockwise stop at the top (+), the brake (-)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    _log(f"figure: {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variant", choices=("light", "heavy", "both"), default="both")
    ap.add_argument("--v-x", type=float, nargs="+", default=[25.0, 27.0, 29.0])
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args(argv)
    import build_fmus

    fmus = build_fmus.build(out_dir=Path("build/fmus"))
    variants = ("light", "heavy") if args.variant == "both" else (args.variant,)
    t0 = time.perf_counter()
    rows = [swing(var, v, style, fmus) for var in variants for v in args.v_x
            for style in ("free", "stops")]
    print_table(rows)
    if args.figure is not None:
        figure(rows, args.figure)
    _log(f"stop_style: {time.perf_counter() - t0:.0f} s")
    return 0 if all(math.isfinite(r["vx"]) for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
