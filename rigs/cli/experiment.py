"""``golfrig plan`` and ``golfrig experiment``: the planned swing written as a plan file, and
the paper's experiment (IV-B) of :mod:`rigs.experiment.run`: the plan as feedforward + PD on
a robot that is not the model (golfrig's plant with a mismatch, a vendor plant through its
mapping, or a robot emulator over the HIL link)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from fmu_src.model.params import PLANT_TABLE, TRACKING_TABLE, ParameterError, tracking_params
from rigs.cli.console import console_of
from rigs.hil.link import DEFAULT_MAX_LATE_STEPS, DEFAULT_MAX_RTT

log = logging.getLogger(__name__)


def _scenario_args(p) -> None:
    p.add_argument("--v-x", type=float, default=None, metavar="M/S",
                   help="requested hitting speed of the plan (default 27 m/s)")
    p.add_argument("--theta-f", type=float, default=None, metavar="RAD",
                   help="finish pseudo-link angle of the plan (default 4.1061 rad)")
    p.add_argument("--variant", choices=("light", "heavy"), default="light",
                   help="the model's parameter set (default light)")
    p.add_argument("--model-param", action="append", default=[], metavar="NAME=VALUE",
                   help="model (plant table) parameter the plan is made on (repeatable)")
    p.add_argument("--h", type=float, default=1e-3, metavar="S",
                   help="macro step of the plan and the run (default 0.001 s)")
    p.add_argument("--t-end", type=float, default=6.0, metavar="S",
                   help="length of the plan and the run (default 6 s)")


def _pairs(items, table, option) -> dict:
    rows = {r.name: r for r in table}
    out = {}
    for text in items or []:
        name, sep, value = text.partition("=")
        if not sep:
            raise ValueError(f"{option} expects NAME=VALUE, got {text!r}")
        if name not in rows:
            raise ValueError(f"{option} {name!r} is not known; known: {sorted(rows)}")
        try:
            out[name] = rows[name].check(value)
        except ParameterError as e:
            raise ValueError(f"{option}: {e}") from None
    return out


def _scenario(args):
    from rigs.plan.scenarios import paper_scenario

    model = _pairs(args.model_param, PLANT_TABLE, "--model-param")
    return paper_scenario("planned", v_x=args.v_x, theta_f=args.theta_f, variant=args.variant,
                          h=args.h, t_end=args.t_end, plant=model)


def cmd_plan(args) -> int:
    from rigs.outputs.atomic import OutputError, writable_dir
    from rigs.plan.plan_file import make_plan, write_plan
    from rigs.verify.metrics import swing_metrics

    try:
        sc = _scenario(args)
        writable_dir(Path(args.out).parent, "--out")
    except (ParameterError, ValueError, TypeError, OutputError) as e:
        print(f"golfrig plan: {e}", file=sys.stderr)
        return 2
    with console_of(args).step("planning"):
        plan, data = make_plan(sc, log=log.info)
    path = write_plan(args.out, plan)
    m = swing_metrics(data, sc.pc.theta_f, sc.model.tau1_max, sc.model.tau2_max)
    print(f"golfrig plan: {len(plan.t)} samples, impact at {m.t_impact:.4f} s with v_x = "
          f"{m.vx_impact:.3f} m/s, written to {path}")
    return 0 if sc.plan is None or sc.plan.converged else 1


def _mismatch_from_args(args) -> dict:
    from rigs.robots.mismatch import NO_MISMATCH, mismatch

    if args.no_mismatch:
        base = dict(NO_MISMATCH)
    else:
        base = {}
    for name in ("mass_error", "inertia_error", "motor_lag", "encoder_counts", "delay",
                 "velocity_estimate"):
        v = getattr(args, name)
        if v is not None:
            base[name] = v
    if args.motor_constant_error is not None:
        base["motor_constant_error1"], base["motor_constant_error2"] = args.motor_constant_error
    if args.static_friction is not None:
        base["tau_s1"], base["tau_s2"] = args.static_friction
    if args.coulomb_friction is not None:
        base["tau_c1"], base["tau_c2"] = args.coulomb_friction
    try:
        return mismatch(**base)
    except ParameterError as e:
        option = {"tau_s1": "--static-friction", "tau_s2": "--static-friction",
                  "tau_c1": "--coulomb-friction", "tau_c2": "--coulomb-friction",
                  "motor_constant_error1": "--motor-constant-error",
                  "motor_constant_error2": "--motor-constant-error"}.get(
                      e.name, "--" + e.name.replace("_", "-"))
        raise ValueError(f"{option}: {e}") from None


def _reserve_from_args(args) -> tuple:
    from rigs.experiment.run import DEFAULT_RESERVE
    from rigs.plan.plan_file import RESERVE_TABLE

    if args.torque_reserve is None:
        return DEFAULT_RESERVE
    if args.plan is not None:
        raise ValueError("--torque-reserve shapes the plan made here; a --plan has its own")
    try:
        return tuple(row.check(v) for row, v in zip(RESERVE_TABLE, args.torque_reserve))
    except ParameterError as e:
        raise ValueError(f"--torque-reserve: {e}") from None


def cmd_experiment(args) -> int:
    from fmu_src.model.tracking import PlanError
    from rigs.experiment.run import format_metrics, run_experiment
    from rigs.outputs.atomic import (
        OutputBusy,
        OutputError,
        atomic_write_text,
        folder_lock,
        writable_dir,
    )
    from rigs.plan.plan import plan_json
    from rigs.robots.mismatch import mismatch_record, robot_overrides

    try:
        sc = _scenario(args)
        mm = _mismatch_from_args(args)
        from fmu_src.model.integrate import delay_steps
        delay_steps(mm["delay"], sc.h, "--delay")  # whole macro steps, refused before any work
        gains = _pairs(args.gain, TRACKING_TABLE, "--gain")
        tracking_params(**gains)
        reserve = _reserve_from_args(args)
        from rigs.experiment.run import DEFAULT_LEARN_TRIALS
        if args.learn is None:  # one real-time session with the emulator: no trials
            args.learn = 0 if args.plant == "hil" else DEFAULT_LEARN_TRIALS
        if not 0 <= args.learn <= 50:
            raise ValueError(f"--learn {args.learn}: the allowed range is [0, 50] trials")
        mapping = None
        if args.plant == "hil" and args.mapping:
            raise ValueError("--mapping is for a vendor plant (--plant FILE)")
        if args.plant not in ("golfrig", "hil"):
            if not Path(args.plant).is_file():
                raise ValueError(f"--plant {args.plant}: no such file")
            if not args.mapping:
                raise ValueError("--plant FILE needs --mapping SSD (the vendor's names)")
            from rigs.plants.mapping import load_mapping
            mapping = load_mapping(args.mapping)
            from rigs.cli.swing import check_plant_file
            check_plant_file(args)  # one line before any work, as golfrig swing
        elif args.mapping and args.plant == "golfrig":
            raise ValueError("--mapping is for a vendor plant (--plant FILE)")
        if args.plan is not None:  # read and checked before any work
            from rigs.plan.plan_file import read_plan
            read_plan(args.plan)
        out = writable_dir(args.out, "--out")
        fmu_dir = writable_dir(args.fmu_dir, "--fmu-dir")
    except PlanError as e:
        print(f"golfrig experiment: --plan: {e}", file=sys.stderr)
        return 2
    except (ParameterError, ValueError, TypeError, OutputError) as e:
        print(f"golfrig experiment: {e}", file=sys.stderr)
        return 2
    import build_fmus

    try:
        with folder_lock(out, "--out"):
            with console_of(args).step("building the FMUs"):
                fmus = build_fmus.build(out_dir=fmu_dir)
            emulator = None
            try:
                plant, stub = (None if args.plant == "golfrig" else args.plant), None
                if args.plant == "hil":
                    emulator, stub = _start_robot_emulator(args, sc, mm)
                    if emulator is None:
                        return 1
                    plant = fmus["hil_stub"]
                with console_of(args).step("planning and running the experiment"):
                    rep = run_experiment(sc, fmus, out, mm=mm, gains=gains,
                                         plan_path=args.plan, plant=plant, mapping=mapping,
                                         plots=not args.no_plots, plant_params=stub,
                                         realtime=args.plant == "hil", log=log.info,
                                         reserve=reserve, learn=args.learn)
                if args.plant == "hil":
                    rep.robot = robot_overrides(sc.model, mm)
            except PlanError as e:
                print(f"golfrig experiment: --plan: {e}", file=sys.stderr)
                return 2
            finally:
                if emulator is not None:
                    from rigs.hil.procs import stop_process
                    print(f"robot emulator: {stop_process(emulator)}")
            print("golfrig experiment: robot = model with " + (", ".join(
                f"{k} = {v:g}" for k, v in rep.robot.items()) or "the vendor plant"))
            if rep.metrics is None:
                print(f"golfrig experiment: the run failed: {rep.result.error}",
                      file=sys.stderr)
                return 1
            for tr in rep.trials:
                print(f"trial {tr.index}: v_x = {tr.vx_impact:.3f} m/s, RMS PD torque "
                      f"{tr.pd_rms1:.2f} / {tr.pd_rms2:.2f} N.m ({tr.note})"
                      + (", reported" if tr.reported else ""))
            print(format_metrics(rep.metrics))
            atomic_write_text(out / "experiment.json", json.dumps(dict(
                metrics=rep.metrics.as_dict(), robot=rep.robot, mismatch=mismatch_record(mm),
                gains=rep.gains, plan=plan_json(sc.plan), learn=args.learn,
                trials=[tr.as_dict() for tr in rep.trials]), indent=2, default=float))
            print(f"results: {rep.result.csv}; plan: {out / 'plan.csv'}")
            for p in rep.figures:
                print(f"figure:  {p}")
    except OutputBusy as e:
        print(f"golfrig experiment: {e}", file=sys.stderr)
        return 2
    return 0


def _start_robot_emulator(args, sc, mm):
    """``golfrig hw-emulator`` for this run, emulating the mismatched robot (the club mass
    and inertia and the dry friction; the motor lag, the encoders, the delays, the speed
    estimate and the torque constants are the hardware's own)."""
    from rigs.hil.loopback import start_emulator
    from rigs.robots.mismatch import robot_overrides

    robot = robot_overrides(sc.model, mm)
    own = ("motor_lag", "encoder_counts", "sensor_delay", "command_delay", "velocity_estimate",
           "motor_constant_error1", "motor_constant_error2")
    params = [(k, v) for k, v in {**sc.model._asdict(), **robot}.items() if k not in own]
    if any(robot[k] != 0.0 for k in own):
        print("golfrig experiment: --plant hil: the robot emulator models the club and the "
              "friction; the motor lag, the encoders, the delays, the speed estimate and the "
              "torque constants are the hardware's own")
    ns = argparse.Namespace(param=params, variant=args.variant, hil_watchdog=0.05,
                            hil_max_rtt=args.hil_max_rtt,
                            hil_max_late_steps=DEFAULT_MAX_LATE_STEPS)
    return start_emulator(ns, sc)


def register_cli(subparsers) -> None:
    """Add ``plan`` and ``experiment`` to a ``golfrig`` argparse ``subparsers``."""
    p = subparsers.add_parser(
        "plan", help="write the planned swing (on the model) as a plan file",
        description="Plan the swing on the controller's model (planned mode) and write the "
        "plan: time, applied torques, joint angles and speeds, with units and the "
        "scenario's parameters in a header block (format: fmu_src/model/tracking.py, "
        "docs/experiment.md).")
    _scenario_args(p)
    p.add_argument("--out", default="out/plan.csv", help="plan file (default out/plan.csv)")
    p.set_defaults(func=cmd_plan)

    e = subparsers.add_parser(
        "experiment", help="the paper's experiment: plan as feedforward + PD on a "
        "mismatched robot",
        description="Plan on the model, run the tracking FMU (feedforward + PD) against a "
        "robot that differs from the model (with --learn trials first), print the table "
        "and write experiment.csv, plan.csv, plan_sent.csv, experiment.json, Fig. 12 (the "
        "block diagram of the run's wiring, PNG and Mermaid) and Figs. 13-15 to --out.",
        epilog="Exit status: 0 success; 1 the run failed; 2 bad usage or input.")
    _scenario_args(e)
    e.add_argument("--mass-error", type=float, default=None, metavar="REL",
                   help="club mass error of the robot against the model (default 0.10)")
    e.add_argument("--inertia-error", type=float, default=None, metavar="REL",
                   help="club inertia error (default 0.10)")
    e.add_argument("--static-friction", type=float, nargs=2, default=None,
                   metavar=("SHOULDER", "WRIST"), help="static friction [N.m] (default 0.5 "
                   "0.05)")
    e.add_argument("--coulomb-friction", type=float, nargs=2, default=None,
                   metavar=("SHOULDER", "WRIST"),
                   help="Coulomb friction [N.m] (default: equal to the static friction)")
    e.add_argument("--motor-lag", type=float, default=None, metavar="S",
                   help="motor torque lag (default 0.002 s)")
    e.add_argument("--encoder-counts", type=float, default=None, metavar="N",
                   help="encoder counts per turn (default 65536; 0 = ideal)")
    e.add_argument("--delay", type=float, default=None, metavar="S",
                   help="sensor delay and command delay, each, in whole macro steps "
                   "(default 0.001 s)")
    e.add_argument("--velocity-estimate", choices=("exact", "difference", "observer"),
                   default=None, help="the measured joint speeds: exact, the filtered "
                   "difference of the encoder angles (default) or an observer")
    e.add_argument("--motor-constant-error", type=float, nargs=2, default=None,
                   metavar=("REL1", "REL2"), help="torque-constant error of the shoulder "
                   "and wrist motors (applied = saturated command * (1 + REL); default "
                   "0.03 -0.03)")
    e.add_argument("--torque-reserve", type=float, nargs=2, default=None,
                   metavar=("SHOULDER", "WRIST"), help="share of each motor's limit the "
                   "plan's feedforward leaves to the PD (default 0.1 0.3)")
    e.add_argument("--learn", type=int, default=None, metavar="N",
                   help="learning trials before the reported swing: the first re-plans the "
                   "plan's final push on the robot identified from the plan's swing, the "
                   "others learn the feedforward from the last trial's PD effort (default "
                   "3, with --plant hil 0; 0 reports the plan's own first swing)")
    e.add_argument("--no-mismatch", action="store_true",
                   help="the robot equals the model (other mismatch options still apply)")
    e.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                   help="tracking parameter (Kp1, Kd1, Kp2, Kd2, tau1_max, tau2_max, omega)")
    e.add_argument("--plan", default=None, metavar="FILE",
                   help="track this plan file instead of planning")
    e.add_argument("--plant", default="golfrig",
                   help="'golfrig' (default), 'hil' (the HIL stub against a robot emulator "
                   "of the mismatched robot, started for the run, in real time) or a vendor "
                   "plant FMU (with --mapping)")
    e.add_argument("--hil-max-rtt", type=float, default=DEFAULT_MAX_RTT, metavar="S",
                   help=f"with --plant hil: the loop-latency limit (default "
                   f"{DEFAULT_MAX_RTT:g} s)")
    e.add_argument("--mapping", default=None, help="SSP .ssd mapping of a vendor plant")
    e.add_argument("--out", default="out/experiment", help="output folder")
    e.add_argument("--fmu-dir", default="build/fmus", help="where the FMUs are built")
    e.add_argument("--no-plots", action="store_true", help="skip the figures")
    e.set_defaults(func=cmd_experiment)
