"""``golfrig learn``: run-to-run learning of the plan's knobs (issue 21 item 3).

The options of ``golfrig swing`` (the same parser: :func:`rigs.cli.swing.register_cli`
lends its arguments) plus ``--iterations N``. :func:`cmd_learn` checks them as ``swing``
does, plans on the controller's model, then lets :func:`rigs.plan.learn.learn` swing the
plant (golfrig's FMU, a vendor plant by ``--plant FILE``, or ``--plant hil``: one
emulator per swing), identify it from the measured swings and correct the knobs on its
surrogate, swing after swing. ``--out`` gets what a swing writes for the last swing
(swing.csv, metrics.json in the swing's schema plus a ``learning`` block, the figures
unless ``--no-plots``) and ``learning.csv`` (one row per swing: the knobs, v_x at impact,
the finish error, every requirement's margin, units in the header) and
``learning.png`` (speed and finish error per swing). A swing that fails or is interrupted
ends the learning; what was computed so far is written. Exit status as ``swing``: 0 the
last swing meets every requirement, 3 it does not, 1 a run failed, 2 bad input.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path

from fmu_src.model.params import BY_NAME
from rigs.cli import swing as swing_cli
from rigs.outputs.atomic import atomic_write_text
from rigs.plan.learn import KNOBS

DEFAULT_OUT = Path("out/learn")
DEFAULT_ITERATIONS = 5


def cmd_learn(args) -> int:
    return swing_cli.run_checked(args, "golfrig learn", _learn, _learn_options)


def _learn_options(args) -> None:
    """learn's own options, checked before swing's (ValueError names the option)."""
    if args.iterations < 1:
        raise ValueError(f"--iterations {args.iterations}: allowed an integer >= 1")
    if args.mode != "planned":
        raise ValueError("--mode literal: the learning corrects the planned mode's knobs "
                         "(the paper's literal law has none); use --mode planned")
    if args.ssp:
        raise ValueError(f"--ssp {args.ssp}: a learning run is many swings; package "
                         "one with 'golfrig swing --ssp' and the learned gains")


def _plant(args, sc, fmus, mapping):
    """``(scenario, plant FMU, plant parameters or None, realtime)`` of the plant options,
    a vendor plant checked against the contract once; None when it cannot run (printed)."""
    plant, stub, realtime = fmus["plant"], None, False
    if args.plant == "hil":
        plant, realtime = fmus.get("hil_stub"), True
        if plant is None:
            print("golfrig learn: no HIL stub FMU was built", file=sys.stderr)
            return None
        if args.hil_endpoint:
            from rigs.hil import wire
            from rigs.hil.loopback import link_limits
            host, port = wire.parse_endpoint(args.hil_endpoint, "--hil-endpoint")
            stub = dict(endpoint_host=host, endpoint_port=port,
                        local_port=args.hil_local_port, key_file=args.hil_key or "",
                        **link_limits(args))
    elif args.plant != "golfrig":
        from rigs.plants.check_plant import swing_precheck, vendor_scenario
        plant = Path(args.plant)
        stub = {} if mapping is None else None
        sc, note = vendor_scenario(sc, args, mapping)
        if note:
            print(f"golfrig learn: {note}")
        if not args.no_check:
            check = swing_precheck(plant, mapping, sc, f"--variant {args.variant}")
            if not check.ok:
                print(check.format(show_info=False), file=sys.stderr)
                print(f"golfrig learn: the plant {plant} fails the contract check (above)",
                      file=sys.stderr)
                return None
    return sc, plant, stub, realtime


def _learn(args, sc, out: Path, fmu_dir: Path, mapping, stop) -> int:
    import build_fmus
    from rigs.cli.console import console_of
    from rigs.cosim.master import MasterError
    from rigs.plan.learn import learn
    from rigs.plan.scenarios import run_swing

    fmus = build_fmus.build(out_dir=fmu_dir, force=args.rebuild)
    got = _plant(args, sc, fmus, mapping)
    if got is None:
        return 1
    sc, plant, stub, realtime = got
    print(f"golfrig learn: up to {args.iterations} swings, v_x = {sc.pc.v_x} m/s, theta_f "
          f"= {sc.pc.theta_f} rad, plant = {plant}", flush=True)
    caches = swing_cli._caches(args, fmu_dir)
    if not swing_cli._plan(args, sc, caches):
        return 1
    last = {}

    def swing(sc_k):
        if stop():
            return None
        emulator, params = None, stub
        try:
            if args.plant == "hil" and not args.hil_endpoint:
                from rigs.hil.loopback import start_emulator
                emulator, params = start_emulator(args, sc_k)
                if emulator is None:
                    return None
            with console_of(args).step("swing") as step:
                rep = run_swing(sc_k, plant, fmus["controller"], out, plots=False,
                                mapping=mapping, realtime=realtime,
                                plant_params_override=params, log=lambda *a: None,
                                progress=step.callback(), should_stop=stop,
                                coupling=args.coupling)
        except MasterError as e:
            last["error"] = e
            return None
        finally:
            if emulator is not None:
                from rigs.hil.procs import stop_process
                stop_process(emulator)
        last["rep"] = rep
        ok = rep.metrics is not None and not rep.result.error and not stop()
        return rep.result.data if ok else None

    from rigs.hil.loopback import enter_realtime, leave_realtime
    try:  # as golfrig swing: the HIL loop (and the emulator it starts) at SCHED_FIFO
        prior = enter_realtime(args.hil_rt_priority if args.plant == "hil" else 0)
    except OSError as e:  # PermissionError included
        print(f"golfrig learn: --hil-rt-priority {args.hil_rt_priority}: {e}", file=sys.stderr)
        return 2
    try:
        records = learn(sc, swing, args.iterations, log=print)
    finally:
        leave_realtime(prior)
    if "error" in last:
        _write_learning(out, records, args.no_plots)
        print(f"golfrig learn: {last['error']}", file=sys.stderr)
        return 2
    rep = last.get("rep")
    if rep is None:
        return 1
    _write_learning(out, records, args.no_plots)
    if rep.metrics is not None and not args.no_plots and not stop():
        rep.figures = _figures(rep, out)
    print()
    print(format_learning(records))
    status = swing_cli._report(args, rep.scenario, out, rep, stop, caches)
    links = None
    if args.plant not in ("golfrig", "hil"):
        from rigs.plants.check_plant import describe_links
        links = describe_links(mapping)
    _add_block(out, records, links)
    if records:
        r = records[-1]
        print(f"golfrig learn: {len(records)} swing(s); the last: v_x {r.vx:.3f} m/s "
              f"({r.speed_err:+.2f} %), finish error {r.finish_err:+.4f} rad; learning "
              f"target (0.5 %, 0.05 rad) {'met' if r.target_met() else 'not met'} "
              f"(exit {status})")
    return status


def _figures(rep, out: Path) -> list:
    from rigs.outputs.plots import swing_figures

    sc, m = rep.scenario, rep.metrics
    return swing_figures(rep.result.data, out, theta_f=sc.pc.theta_f, tau1_max=sc.pm.tau1_max,
                         tau2_max=sc.pm.tau2_max, theta1_min=sc.pm.theta1_min,
                         theta1_max=sc.pm.theta1_max, t_impact=m.t_impact,
                         title=f"golfrig learn, last swing, v_x = {sc.pc.v_x} m/s")


# -- learning.csv, learning.png, metrics.json's block --------------------------------------
def learning_rows(records) -> tuple[list, list]:
    """``(header, rows)`` of learning.csv: units in brackets in the header."""
    reqs = list(dict.fromkeys(v.name for r in records for v in r.verdicts))
    units = {v.name: v.unit for r in records for v in r.verdicts}
    header = (["iteration"] + [f"{k} [{BY_NAME[k].unit}]" for k in KNOBS]
              + ["v_x [m/s]", "speed_error [%]", "finish_error [rad]", "t_settled [s]",
                 "predicted_v_x [m/s]"]
              + [f"margin_{n} [{units[n]}]" for n in reqs] + ["passed [1]"])
    rows = []
    for r in records:
        m = r.margins
        rows.append([r.index] + [r.knobs[k] for k in KNOBS]
                    + [r.vx, r.speed_err, r.finish_err, r.t_settled, r.predicted_vx]
                    + [m.get(n, math.nan) for n in reqs] + [int(r.passed)])
    return header, rows


def _write_learning(out: Path, records, no_plots: bool) -> None:
    header, rows = learning_rows(records)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows([[f"{x:.10g}" if isinstance(x, float) else x for x in r] for r in rows])
    atomic_write_text(out / "learning.csv", buf.getvalue())
    print(f"learning: {out / 'learning.csv'}")
    if not no_plots and records:
        print(f"figure:   {convergence_plot(records, out / 'learning.png')}")


def convergence_plot(records, path: Path) -> Path:
    """learning.png: |speed error| [%] and |finish error| [rad] per swing, log scale, with
    the learning's targets (0.5 %, 0.05 rad)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rigs.outputs.atomic import atomic_path

    k = [r.index for r in records]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for ax, ys, lim, label in (
            (a1, [abs(r.speed_err) for r in records], 0.5, "|speed error| [%]"),
            (a2, [abs(r.finish_err) for r in records], 0.05, "|finish error| [rad]")):
        ax.semilogy(k, [max(y, 1e-6) if math.isfinite(y) else math.nan for y in ys], "o-")
        ax.axhline(lim, color="C3", ls="--", label=f"target {lim:g}")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    a2.set_xlabel("swing [1]")
    a2.set_xticks(k)
    a1.set_title("golfrig learn: convergence")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return path


def learning_block(records) -> dict:
    """metrics.json's ``learning`` block: every swing's knobs, measurements and margins."""
    return dict(swings=len(records),
                target_met=bool(records and records[-1].target_met()),
                iterations=[dict(index=r.index, knobs=r.knobs, v_x=r.vx,
                                 speed_error=r.speed_err, finish_error=r.finish_err,
                                 t_settled=r.t_settled, predicted_v_x=r.predicted_vx,
                                 identified=r.identified, margins=r.margins,
                                 failed=r.failed) for r in records])


def _add_block(out: Path, records, links=None) -> None:
    path = out / "metrics.json"
    if path.is_file():
        meta = json.loads(path.read_text())
        meta["learning"] = learning_block(records)
        if links is not None:  # a vendor plant's resolved links, as golfrig swing writes
            meta["plant_links"] = links
        atomic_write_text(path, json.dumps(meta, indent=2, default=float))


def format_learning(records) -> str:
    lines = ["learning (one swing per row):",
             f"  {'swing':>5}  {'E_margin':>9}  {'omega':>6}  {'v_x [m/s]':>10}  "
             f"{'speed err [%]':>13}  {'finish err [rad]':>16}  failed"]
    for r in records:
        lines.append(f"  {r.index:>5}  {r.knobs['E_margin']:>9.5f}  {r.knobs['omega']:>6g}  "
                     f"{r.vx:>10.3f}  {r.speed_err:>+13.3f}  {r.finish_err:>+16.4f}  "
                     + (", ".join(r.failed) or "-"))
    return "\n".join(lines)


def register_cli(sub) -> None:
    """Add ``learn`` to a ``golfrig`` argparse ``subparsers``: ``golfrig swing``'s options
    (taken from its parser) plus ``--iterations``."""
    scratch = argparse.ArgumentParser(add_help=False).add_subparsers()
    swing_cli.register_cli(scratch)
    s = sub.add_parser(
        "learn", parents=[scratch.choices["swing"]], conflict_handler="resolve",
        help="run-to-run learning: swing, identify the plant, correct the plan, swing again",
        description="Plan on the controller's model, swing the plant, identify its "
        "dynamics from the measured swings, correct the plan's knobs (E_margin, omega, "
        "the finish, the backswing style) on a surrogate of the plant, and swing again: "
        "the controller's model is never changed. --out gets the last swing's outputs "
        "(as golfrig swing, metrics.json with a 'learning' block), learning.csv and "
        "learning.png. Every option of golfrig swing applies.",
        epilog="Exit status: 0 the last swing meets every requirement; 1 a run failed; 2 "
        "bad usage or input; 3 the last swing failed a requirement; 130 SIGINT, 143 "
        "SIGTERM (what was computed so far is written).")
    s.add_argument("--iterations", type=int, default=DEFAULT_ITERATIONS, metavar="N",
                   help=f"swings at most (default {DEFAULT_ITERATIONS}); the learning stops "
                   "earlier once a swing meets every requirement")
    s.set_defaults(func=cmd_learn, out=str(DEFAULT_OUT))
    for a in s._actions:  # the swing's --out help names its own default
        if a.dest == "out":
            a.help = (f"output folder (default {DEFAULT_OUT}); created and checked writable "
                      "before any work, locked by one run at a time")
