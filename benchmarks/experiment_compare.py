"""Two ways to run the robot on the same mismatched plants (issue 11, item 5).

* ``energy``: the energy controller (target dynamics + PCH, planned mode) in closed loop at
  1 kHz, with its model of the robot (what golfrig's HIL path runs);
* ``tracking``: the plan made on that model, as feedforward + PD (the paper's experiment).

Both plan on the model and run against a robot with one mismatch swept at a time (club mass
and inertia error 0-30 %, dry friction 0-2x the issue's 0.5/0.05 N.m, motor lag 0-5 ms;
encoders 2^16 counts throughout the mismatched cases) and the issue's combined default. For
each: the horizontal hitting speed against the plan's (the model's swing), and the finish
(pseudo-link angle at the end against theta_f; "settled" = within 0.05 rad with both
speeds below 0.05 rad/s). One run each, printed as a table; ``--plot FILE`` draws it.

    python benchmarks/experiment_compare.py [--fmu-dir build/fmus] [--plot compare.png]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.experiment.run import run_experiment  # noqa: E402
from rigs.plan.scenarios import fmu_parameters, paper_scenario, plan  # noqa: E402
from rigs.robots.mismatch import NO_MISMATCH, mismatch, robot_overrides  # noqa: E402
from rigs.verify.metrics import swing_metrics  # noqa: E402


def cases():
    """(label, sweep name, sweep value, mismatch overrides)."""
    enc = {"encoder_counts": 2.0 ** 16}
    out = [("model = robot", "none", 0.0, dict(NO_MISMATCH))]
    for e in (0.1, 0.2, 0.3):
        out.append((f"club +{100 * e:.0f} %", "mass", e,
                    {**NO_MISMATCH, **enc, "mass_error": e, "inertia_error": e}))
    for f in (1.0, 2.0):
        out.append((f"friction {f:g}x", "friction", f,
                    {**NO_MISMATCH, **enc, "tau_s1": 0.5 * f, "tau_s2": 0.05 * f}))
    for T in (2.5e-3, 5e-3):
        out.append((f"lag {T * 1e3:g} ms", "lag", T, {**NO_MISMATCH, **enc, "motor_lag": T}))
    out.append(("issue default (all)", "default", 0.0, {}))
    return out


def energy_run(sc, fmus, mm):
    pp, cp = fmu_parameters(sc)
    pp.update(robot_overrides(sc.model, mm))
    res = cosimulate(fmus["plant"], fmus["controller"], t_end=sc.t_end, h=sc.h,
                     plant_params=pp, controller_params=cp)
    if res.error or len(res.data) < 2:
        return None, res.error
    return swing_metrics(res.data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max), None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("--plot", default=None, help="write the comparison figure here")
    args = ap.parse_args(argv)
    fmus = build_fmus.build(Path(args.fmu_dir))
    sc = paper_scenario()
    plan(sc, log=lambda *a: None)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, kind, value, over) in enumerate(cases()):
            mm = mismatch(**over)
            rep = run_experiment(sc, fmus, Path(tmp) / f"c{i}", mm=mm, plots=False,
                                 log=lambda *a: None)
            tm = rep.metrics
            em, err = energy_run(sc, fmus, mm)
            vx_plan = tm.vx_impact_plan if tm else math.nan
            row = dict(label=label, kind=kind, value=value,
                       trk_vx=100 * tm.vx_error if tm else math.nan,
                       trk_fin=tm.finish_err if tm else math.nan,
                       trk_settled=bool(tm and tm.settled),
                       en_vx=100 * (em.vx_impact / vx_plan - 1) if em else math.nan,
                       en_fin=em.theta_err if em else math.nan,
                       en_settled=bool(em and math.isfinite(em.t_settled)), en_err=err)
            rows.append(row)
    print(f"hitting speed error against the plan ({rows[0]['label']}: the model's swing) "
          f"and finish error; 'S' = settled within 0.05 rad")
    head = f"{'robot':<22} {'energy v_x':>11} {'tracking v_x':>13} {'energy fin':>11} " \
           f"{'tracking fin':>13}"
    print(head)
    print("-" * len(head))
    def vx(v):  # a swing that never gets going (stuck by static friction) has no hit
        return f"{v:>+10.2f}%" if math.isfinite(v) and v > -90.0 else f"{'no swing':>11}"

    for r in rows:
        print(f"{r['label']:<22} {vx(r['en_vx'])} {vx(r['trk_vx']):>13} "
              f"{r['en_fin']:>+9.4f}{'S' if r['en_settled'] else ' '} "
              f"{r['trk_fin']:>+11.4f}{'S' if r['trk_settled'] else ' '}"
              + (f"  energy run failed: {r['en_err']}" if r['en_err'] else ""))
    print("finish error [rad]: energy = theta_end - theta_f; tracking = theta_end - the "
          "plan's final theta; 'no swing': no impact, or under 10 % of the planned speed")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        labels = [r["label"] for r in rows]
        x = range(len(rows))
        for ax, key, ylabel in ((axes[0], "vx", "hitting speed error [%]"),
                                (axes[1], "fin", "finish error [rad]")):
            ax.bar([i - 0.2 for i in x], [r[f"en_{key}"] for r in rows], 0.4, label="energy")
            ax.bar([i + 0.2 for i in x], [r[f"trk_{key}"] for r in rows], 0.4,
                   label="feedforward + PD")
            ax.set_xticks(list(x), labels, rotation=45, ha="right", fontsize=7)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"figure: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
