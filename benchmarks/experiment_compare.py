"""Four controllers on the same emulated robots (issue 23, item 3): a fair comparison.

* ``energy planned``: the energy controller (target dynamics + PCH) in closed loop at 1 kHz,
  with the planner's knobs, on its model of the robot (what golfrig swing runs);
* ``energy literal``: the same law with the paper's own gains (no planner);
* ``FF+PD``: the plan (made on the model, with the torque reserve) as feedforward + PD, the
  paper's experiment (``golfrig experiment --learn 0``);
* ``FF+PD learned``: the same after up to three learning trials (``golfrig experiment``: the
  robot identified from the plan's swing and the final push re-planned on it, then
  iterative learning of the feedforward, :mod:`rigs.experiment.ilc`).

The same stated start state for every controller and for the plans: the address posture
(theta1 = theta2 = 0, dtheta2 = 0) with the shoulder pushed back at ``--push`` (default
1 rad/s). The default 0.01 rad/s push of the model is swallowed by the 0.5 N.m static
friction when a law's torque at rest is below it (the energy law's is), which was a start
the feedforward's -6 N.m never had to win. Both clubs, on a mismatch sweep: the model
itself, the issue's default mismatch, and that with the club +20 %, a 2 ms delay, 2x the
friction, or the club +50 %. Each speed error is to the requested 27 m/s (every
controller's target); a finish is "settled" within 0.05 rad of theta_f with both speeds
below 0.05 rad/s at the end.

    python benchmarks/experiment_compare.py [--fmu-dir build/fmus] [--push 1.0]
                                            [--write-docs]   # the table and the figure
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402
from fmu_src.model.params import plant_setup  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.experiment.run import DEFAULT_RESERVE, run_experiment, start_state  # noqa: E402
from rigs.plan.plan_file import make_plan, write_plan  # noqa: E402
from rigs.plan.scenarios import fmu_parameters, paper_scenario, plan  # noqa: E402
from rigs.plan.timing import Timing  # noqa: E402
from rigs.robots.mismatch import NO_MISMATCH, mismatch, robot_overrides  # noqa: E402
from rigs.verify.metrics import swing_metrics  # noqa: E402

CONTROLLERS = ("energy planned", "energy literal", "FF+PD", "FF+PD learned")
V_REQUEST = 27.0
SETTLE_TOL = 0.05
DOC = ROOT / "docs" / "experiment.md"
FIGURE = ROOT / "docs" / "experiment_compare.png"
BEGIN, END = "<!-- experiment_compare:begin -->", "<!-- experiment_compare:end -->"


def cases():
    """(label, mismatch overrides) of the sweep."""
    return [("model = robot", dict(NO_MISMATCH)), ("issue default", {}),
            ("default, club +20 %", dict(mass_error=0.2, inertia_error=0.2)),
            ("default, delay 2 ms", dict(delay=2e-3)),
            ("default, friction 2x", dict(tau_s1=1.0, tau_s2=0.1)),
            ("default, club +50 %", dict(mass_error=0.5, inertia_error=0.5))]


def _verdict(data, theta_f, lim1, lim2):
    """(v_x error to the request [%], finish error [rad], settled) of a results array."""
    m = swing_metrics(data, theta_f, lim1, lim2)
    vx = 100.0 * (m.vx_impact / V_REQUEST - 1.0) if math.isfinite(m.vx_impact) else math.nan
    last = data[-1]
    settled = bool(abs(m.theta_err) < SETTLE_TOL and abs(last["dtheta1"]) < 0.05
                   and abs(last["dtheta2"]) < 0.05)
    return vx, float(m.theta_err), settled


def energy_run(sc, fmus, mm):
    pp, cp = fmu_parameters(sc)
    pp.update(robot_overrides(sc.model, mm))
    pp.update(start_state(sc.setup))
    res = cosimulate(fmus["plant"], fmus["controller"], t_end=sc.t_end, h=sc.h,
                     plant_params=pp, controller_params=cp)
    if res.error or len(res.data) < 2:
        return math.nan, math.nan, False
    return _verdict(res.data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max)


def tracking_run(sc, fmus, mm, plan_path, tmp, learn):
    rep = run_experiment(sc, fmus, tmp, mm=mm, plan_path=plan_path, plots=False,
                         log=lambda *a: None, learn=learn)
    if rep.metrics is None:
        return math.nan, math.nan, False
    vx, _, settled = _verdict(rep.result.data, sc.pc.theta_f, 100.0, 10.0)
    return vx, rep.metrics.finish_err, rep.metrics.settled


def club_rows(variant, fmus, push, tmp):
    """Every case of :func:`cases` for one club: {label: {controller: (vx, fin, settled)}}."""
    setup = plant_setup(dtheta1_0=-abs(push))
    quiet = lambda *a: None  # noqa: E731
    sc_e = dataclasses.replace(paper_scenario(variant=variant), setup=setup)
    # the energy loop is planned for the emulated robot's loop delay (the default
    # mismatch's sensor + command delay, in macro steps), as `golfrig swing --loop-delay`
    # plans for a declared one (issue 21 item 4): the robot's engineer knows it
    d = mismatch()["delay"]
    sc_e.timing = Timing(delay=round(2 * d / sc_e.h))
    plan(sc_e, log=quiet)
    sc_l = dataclasses.replace(paper_scenario("literal", variant=variant), setup=setup)
    sc_t = dataclasses.replace(paper_scenario(variant=variant), setup=setup)
    trajectory, _ = make_plan(sc_t, quiet, DEFAULT_RESERVE)
    plan_path = write_plan(Path(tmp) / f"plan_{variant}.csv", trajectory)
    out = {}
    for i, (label, over) in enumerate(cases()):
        mm = mismatch(**over)
        out[label] = {
            "energy planned": energy_run(sc_e, fmus, mm),
            "energy literal": energy_run(sc_l, fmus, mm),
            "FF+PD": tracking_run(sc_t, fmus, mm, plan_path, Path(tmp) / f"{variant}{i}a", 0),
            "FF+PD learned": tracking_run(sc_t, fmus, mm, plan_path,
                                          Path(tmp) / f"{variant}{i}b", 3),
        }
        print(f"  {variant}: {label} done", flush=True)
    return out


def _cell(r) -> str:
    vx, fin, settled = r
    if not math.isfinite(vx) or vx < -90.0:
        return "no swing"
    return f"{vx:+.2f} %" + (" S" if settled else f" ({fin:+.2f} rad)")


def table(rows: dict) -> str:
    """Markdown: one row per club and case, one column per controller."""
    head = "| club | robot | " + " | ".join(CONTROLLERS) + " |"
    lines = [head, "|" + "---|" * (len(CONTROLLERS) + 2)]
    for club, cs in rows.items():
        for label, res in cs.items():
            lines.append(f"| {club} | {label} | " + " | ".join(_cell(res[c])
                                                             for c in CONTROLLERS) + " |")
    return "\n".join(lines)


def best(rows: dict) -> dict:
    """Per controller: the cases within 1 % and settled, and the mean |v_x error|."""
    out = {}
    for c in CONTROLLERS:
        vals = [r[c] for cs in rows.values() for r in cs.values()]
        ok = sum(1 for vx, _, s in vals if math.isfinite(vx) and abs(vx) <= 1.0 and s)
        errs = [abs(vx) if math.isfinite(vx) else 100.0 for vx, _, _ in vals]
        out[c] = (ok, len(vals), sum(errs) / len(errs))
    return out


def figure(rows: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rows), figsize=(12, 4.2), sharey=True)
    for ax, (club, cs) in zip(axes, rows.items()):
        labels = list(cs)
        for j, c in enumerate(CONTROLLERS):
            v = [max(cs[k][c][0], -30.0) if math.isfinite(cs[k][c][0]) else -30.0
                 for k in labels]
            ax.bar([i + 0.2 * (j - 1.5) for i in range(len(labels))], v, 0.2, label=c)
        ax.axhspan(-1, 1, color="g", alpha=0.12, label="within 1 %")
        ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right", fontsize=7)
        ax.set_title(f"{club} club", fontsize=9)
        ax.set_ylim(-30, 10)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("v_x error to 27 m/s [%] (clipped at -30)")
    axes[-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_docs(text: str) -> None:
    doc = DOC.read_text(encoding="utf-8")
    block = f"{BEGIN}\n{text}\n{END}"
    if BEGIN in doc:
        doc = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: block, doc,
                     flags=re.S)
    else:
        doc = doc.rstrip() + "\n\n" + block + "\n"
    DOC.write_text(doc, encoding="utf-8")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("--push", type=float, default=1.0, metavar="RAD/S",
                    help="the start's shoulder push for every controller (default 1 rad/s)")
    ap.add_argument("--write-docs", action="store_true",
                    help="write the table into docs/experiment.md and the figure beside it")
    args = ap.parse_args(argv)
    fmus = build_fmus.build(Path(args.fmu_dir))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        rows = {v: club_rows(v, fmus, args.push, tmp) for v in ("light", "heavy")}
    text = (f"Start: theta1 = theta2 = 0, dtheta1 = -{abs(args.push):g} rad/s, dtheta2 = 0 "
            f"for every controller and plan. Cells: v_x error to {V_REQUEST:g} m/s; "
            f"S = settled within {SETTLE_TOL} rad, else the finish error. "
            f"One run, {time.perf_counter() - t0:.0f} s.\n\n" + table(rows) + "\n\n"
            + "\n".join(f"- {c}: within 1 % and settled in {ok} of {n} cases, mean "
                        f"|v_x error| {mean:.2f} %" for c, (ok, n, mean) in
                        best(rows).items()))
    print(text)
    if args.write_docs:
        figure(rows, FIGURE)
        write_docs(text + f"\n\n![comparison]({FIGURE.name})")
        print(f"written: {DOC}, {FIGURE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
