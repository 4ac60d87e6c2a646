"""The ``golfrig`` command line.

    golfrig swing        the paper's swing through the plant and controller FMUs (main job)
    golfrig build        build the FMUs (build_fmus.py)
    golfrig stability    linearised stability of the post-impact dynamics and the loop
    golfrig check-plant  check a vendor plant FMU against golfrig's plant contract
    golfrig hw-emulator  run the real-time robot emulator for hardware-in-the-loop tests
    golfrig hw-faults    a UDP fault proxy (loss, delay, jitter) between stub and robot
    golfrig plan         the planned swing on the model, written as a plan file
    golfrig experiment   the paper's IV-B: the plan as feedforward + PD on another robot
    golfrig campaign     many cases from a TOML file: verdicts, results CSV, JUnit, report

Every subcommand has ``--help``. Exit status: 0 success (``swing``: every requirement of
:mod:`rigs.verify.requirements` met); 1 the run failed (an FMU error, or a robot the law cannot
run on); 2 bad usage or input (a message names the option, the value and its allowed
range), including an output path that cannot be written (checked before any work) and an
output folder another run holds (:mod:`rigs.outputs.atomic`); 3 ``swing`` ran to its end but
failed a requirement (each printed PASS/FAIL with its value, limit and margin; a HIL
link's latency verdict counts too); 130 SIGINT, 143 SIGTERM. ``swing`` stops an interrupted
co-simulation at its next step and keeps the rows so far (:mod:`rigs.cosim.interrupts`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from fmu_src.model.params import BY_NAME, CONTROLLER_TABLE, PLANT_TABLE, ParameterError
from rigs.cosim.interrupts import StopRequest, Terminated, exit_code, signal_name
from rigs.cosim.master import COUPLINGS, MasterError
from rigs.hil.link import DEFAULT_MAX_LATE_STEPS, DEFAULT_MAX_RTT
from rigs.hil.loopback import link_limits, start_emulator
from rigs.outputs.atomic import (
    OutputBusy,
    OutputError,
    atomic_write_text,
    folder_lock,
    writable_dir,
)
from rigs.verify.requirements import failures, format_verdicts

#: Exit status of a swing that ran to its end but failed one or more requirements.
EXIT_REQUIREMENTS = 3

DEFAULT_OUT = Path("out/swing")
DEFAULT_FMU_DIR = Path("build/fmus")


def _gain(text: str):
    """Parse ``NAME=VALUE`` for --gain."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--gain expects NAME=VALUE, got {text!r}")
    name, value = text.split("=", 1)
    names = {p.name for p in CONTROLLER_TABLE} - {"mode"}
    if name == "mode":
        raise argparse.ArgumentTypeError("set the mode with --mode, not --gain mode=...")
    if name not in names:
        raise argparse.ArgumentTypeError(f"unknown gain {name!r}; known: {sorted(names)}")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--gain {name}: {value!r} is not a number") from None


def _plant_param(option: str):
    """Parser of ``NAME=VALUE`` for --param / --model-param: NAME of the plant table, VALUE
    inside its range (checked by the table's own ``Param.check``)."""
    names = {p.name: p for p in PLANT_TABLE}

    def parse(text: str):
        name, sep, value = text.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"{option} expects NAME=VALUE, got {text!r}")
        if name not in names:
            raise argparse.ArgumentTypeError(  # argparse prefixes "argument <option>:"
                f"{name!r} is not a plant parameter; known: {sorted(names)}")
        try:
            return name, names[name].check(value)
        except ParameterError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return parse


def _gain_help() -> str:
    rows = [f"{p.name} [{p.unit}] = {p.default:g} ({p.description})" for p in CONTROLLER_TABLE
            if p.name not in ("v_x", "theta_f", "mode")]
    return "controller parameter override NAME=VALUE (repeatable). Defaults: " + "; ".join(rows)


def _param_help() -> str:
    rows = [f"{p.name} [{p.unit}] = {p.default:g} in [{p.min:g}, {p.max:g}]"
            for p in PLANT_TABLE]
    return ("plant parameter NAME=VALUE (repeatable) for the plant FMU (or the emulated robot "
            "with --plant hil) and the controller's model alike; on top of --variant. "
            "Light-club defaults and ranges: " + "; ".join(rows))


def cmd_build(args) -> int:
    try:
        out = writable_dir(args.out, "--out")
        if args.ssp:
            from rigs.outputs.atomic import writable_file
            from rigs.plan.scenarios import paper_scenario
            writable_file(args.ssp, "--ssp")
            sc = paper_scenario("planned", v_x=args.v_x, variant=args.variant)
    except (OutputError, ParameterError, ValueError) as e:
        print(f"golfrig build: {e}", file=sys.stderr)
        return 2
    import build_fmus

    paths = build_fmus.build(out_dir=out, force=args.force, native=args.native)
    for name, p in paths.items():
        print(f"{name}: {p}")
    if args.ssp:  # the plan travels with the FMUs (issue 12)
        from rigs.plan.scenarios import plan
        from rigs.plants.ssp_export import swing_ssp
        plan(sc)
        print(f"SSP package: {swing_ssp(args.ssp, sc, paths['plant'], paths['controller'])}")
    return 0


def scenario_from_args(args):
    """The :class:`rigs.plan.scenarios.Scenario` of ``golfrig swing``'s options (raises
    ``ParameterError``/``ValueError``/``TypeError`` naming a bad value)."""
    from rigs.plan.scenarios import paper_scenario

    return paper_scenario(args.mode, v_x=args.v_x, theta_f=args.theta_f,
                          gains=dict(args.gain or []), variant=args.variant, h=args.h,
                          t_end=args.t_end, plant=dict(args.param or []),
                          model=dict(args.model_param or []))


def _check_plant_options(args) -> None:
    """The plant and HIL options, checked before any work (ValueError names the option)."""
    from rigs.hil import wire

    if args.plant == "hil" and args.coupling != "gauss-seidel":
        raise ValueError(f"--coupling {args.coupling}: a hardware link steps at the robot's "
                         f"tick with the command of the state it returned (gauss-seidel)")
    if args.plant == "hil":
        unmodelled = [n for n, v in args.param or [] if n in ("motor_lag", "encoder_counts")
                      and v != 0.0]
        if unmodelled:  # the emulator's loop is plain RK4 on the robot's dynamics
            raise ValueError(f"--param {unmodelled[0]}: the robot emulator does not model "
                             f"the motor lag or the encoders (its loop is plain RK4); run "
                             f"them on golfrig's plant (--plant golfrig)")
        from rigs.hil.link import LinkConfig
        try:
            LinkConfig(**link_limits(args))  # names the limit and its range
        except ValueError as e:
            raise ValueError(f"--hil-max-rtt/--hil-max-late-steps: {e}") from None
        if args.hil_endpoint:
            wire.parse_endpoint(args.hil_endpoint, "--hil-endpoint")
            wire.check_port(args.hil_local_port, "--hil-local-port")
            if args.param:
                raise ValueError("--param cannot change a real robot (--hil-endpoint); set "
                                 "the controller's model with --model-param")
        else:
            from rigs.hil.emulator import EmulatorConfig
            try:
                EmulatorConfig(watchdog=args.hil_watchdog)  # the emulator's own range
            except ValueError as e:
                raise ValueError(f"--hil-watchdog: {e}") from None
    elif args.plant != "golfrig":
        if not Path(args.plant).is_file():
            raise ValueError(f"--plant {args.plant}: no such file")
        if args.param:
            raise ValueError("--param sets golfrig's own plant parameters; a vendor plant "
                             "(--plant FILE) takes its parameters from its mapping; set the "
                             "controller's model with --model-param")
    if args.ssp:
        if args.plant == "hil":
            raise ValueError(f"--ssp {args.ssp}: a HIL run cannot be packaged (its plant is a "
                             "robot behind a UDP link); use --plant golfrig or --plant FILE")
        from rigs.outputs.atomic import writable_file
        writable_file(args.ssp, "--ssp")  # OutputError is a ValueError naming the option
    if args.mapping and args.plant in ("golfrig", "hil"):
        raise ValueError(f"--mapping {args.mapping}: a mapping is for a vendor plant "
                         f"(--plant FILE), not for --plant {args.plant}")


def cmd_swing(args) -> int:
    # 1. every option, the output folder and the mapping, before any work
    try:
        sc = scenario_from_args(args)
        _check_plant_options(args)
        mapping = None
        if args.mapping:
            from rigs.plants.mapping import load_mapping
            try:
                mapping = load_mapping(args.mapping)
            except ValueError as e:
                raise ValueError(f"--mapping {e}") from None
        out = writable_dir(args.out, "--out")
        fmu_dir = writable_dir(args.fmu_dir, "--fmu-dir")
    except (ParameterError, ValueError, TypeError) as e:
        print(f"golfrig swing: {e}", file=sys.stderr)
        return 2
    # 2. one run per output folder; SIGINT/SIGTERM stop the co-simulation cleanly
    try:
        with folder_lock(out, "--out"), StopRequest().installed() as stop:
            return _swing(args, sc, out, fmu_dir, mapping, stop)
    except OutputBusy as e:
        print(f"golfrig swing: {e}", file=sys.stderr)
        return 2


def _swing(args, sc, out: Path, fmu_dir: Path, mapping, stop) -> int:
    import build_fmus
    from rigs.plan.scenarios import progress_printer, run_swing

    fmus = build_fmus.build(out_dir=fmu_dir, force=args.rebuild)
    realtime = False
    plant = fmus["plant"]
    stub_params = None
    emulator = None
    if args.plant == "hil":
        plant = fmus.get("hil_stub")
        if plant is None:
            print("golfrig swing: no HIL stub FMU was built", file=sys.stderr)
            return 2
        realtime = True
        if args.hil_endpoint:
            from rigs.hil import wire
            host, port = wire.parse_endpoint(args.hil_endpoint, "--hil-endpoint")
            stub_params = dict(endpoint_host=host, endpoint_port=port,
                               local_port=args.hil_local_port, **link_limits(args))
    elif args.plant != "golfrig":
        plant = Path(args.plant)
        if mapping is None:  # a foreign plant is used under its own names: set none of ours
            stub_params = {}
        from rigs.plants.check_plant import (
            describe_links,
            format_links,
            swing_precheck,
            vendor_scenario,
        )
        sc, note = vendor_scenario(sc, args, mapping)
        if note:
            print(f"golfrig swing: {note}")
        links = describe_links(mapping)
        if args.show_mapping:
            print(format_links(links))
        if args.no_check:
            print("golfrig swing: --no-check: the plant is not checked against the contract")
            links["check"] = "skipped (--no-check)"
        else:
            ref = ("the mapping's golfrig parameters" if mapping is not None and mapping.model
                   else f"--variant {args.variant}")
            check = swing_precheck(plant, mapping, sc, ref)
            if not check.ok:
                print(check.format(show_info=False), file=sys.stderr)
                print(f"golfrig swing: the plant {plant} fails the contract check (above); "
                      "nothing was co-simulated. Fix the mapping (golfrig check-plant "
                      "--write-mapping drafts one) or run with --no-check", file=sys.stderr)
                return 1
            links["check"] = {"errors": 0, "warnings": [f.message for f in
                                                        check.of("warning")]}
    print(f"golfrig swing: {sc.mode} mode, v_x = {sc.pc.v_x} m/s, theta_f = "
          f"{sc.pc.theta_f} rad, h = {sc.h * 1e3:g} ms, t_end = {sc.t_end} s, "
          f"plant = {plant}", flush=True)
    if sc.model != sc.pm:
        diff = {k: v for k, v in sc.model._asdict().items() if getattr(sc.pm, k) != v}
        print("golfrig swing: the controller's model differs from the plant in "
              + ", ".join(f"{k} = {v:g} (plant {getattr(sc.pm, k):g})"
                          for k, v in diff.items()))
    if not _plan(args, sc):
        return 1
    if args.ssp:
        from rigs.plants.ssp_export import SspError, swing_ssp
        try:
            path = swing_ssp(args.ssp, sc, plant, fmus["controller"], mapping,
                             plant_params=stub_params)
        except SspError as e:
            print(f"golfrig swing: --ssp {args.ssp}: {e}", file=sys.stderr)
            return 2
        print(f"golfrig swing: SSP package {path} (the two FMUs, the connections, the run's "
              f"parameters with E_margin = {sc.pc.E_margin:.6g}; an SSP tool steps it at "
              f"h = {sc.h:g} s)")
    try:
        if args.plant == "hil" and not args.hil_endpoint:
            emulator, stub_params = start_emulator(args, sc)
            if emulator is None:
                return 1
        try:
            rep = run_swing(sc, plant, fmus["controller"], out, plots=not args.no_plots,
                            mapping=mapping, realtime=realtime,
                            plant_params_override=stub_params,
                            progress=None if args.quiet else progress_printer(),
                            should_stop=stop, coupling=args.coupling)
        except MasterError as e:
            print(f"golfrig swing: {e}", file=sys.stderr)
            if args.plant not in ("golfrig", "hil") and not args.mapping:
                print("  a plant with other names needs an SSP mapping (--mapping FILE); "
                      f"'golfrig check-plant {args.plant}' lists what to map", file=sys.stderr)
            return 2
    finally:
        if emulator is not None:
            from rigs.hil.procs import stop_process
            summary = stop_process(emulator)
            text = json.dumps(summary) if isinstance(summary, dict) else summary
            print(f"robot emulator: {text}")
    if args.plant not in ("golfrig", "hil") and rep.metrics is not None:
        from rigs.plants.check_plant import torque_row
        rep.table = torque_row(rep.table, mapping)
    status = _report(args, sc, out, rep, stop)
    if args.plant not in ("golfrig", "hil") and (out / "metrics.json").is_file():
        meta = json.loads((out / "metrics.json").read_text())
        meta["plant_links"] = links
        atomic_write_text(out / "metrics.json", json.dumps(meta, indent=2, default=float))
    return status


def _plan(args, sc) -> bool:
    """Planned mode's offline step, before any helper process starts (an emulator would
    sit waiting meanwhile). False (message printed) when the law cannot run on the model."""
    from fmu_src.model.control import ModelError
    from rigs.plan.scenarios import plan

    try:
        plan(sc)
    except (ModelError, ArithmeticError) as e:
        given = [f"--param {n}={v:g}" for n, v in args.param or []]
        given += [f"--model-param {n}={v:g}" for n, v in args.model_param or []]
        print(f"golfrig swing: the planner cannot plan this swing: {e} (robot: --variant "
              f"{args.variant}{''.join(' ' + g for g in given)})", file=sys.stderr)
        return False
    return True


def _write_metrics(out: Path, sc, rep, args, **extra) -> None:
    own_plant = args.plant == "golfrig" or (args.plant == "hil" and not args.hil_endpoint)
    atomic_write_text(out / "metrics.json", json.dumps(dict(
        mode=sc.mode, plan=sc.plan,
        metrics=rep.metrics.as_dict() if rep.metrics is not None else None,
        error=rep.result.error, plant=sc.pm._asdict() if own_plant else None,
        model=sc.model._asdict(),
        requirements=[v._asdict() for v in rep.verdicts], **extra), indent=2, default=float))


def _report(args, sc, out: Path, rep, stop) -> int:
    """Print the swing's table and verdicts, write metrics.json; return the exit status."""
    res = rep.result
    if stop():
        name = signal_name(stop.signum)
        _write_metrics(out, sc, rep, args, interrupted=name)
        print(f"golfrig swing: {name}: {res.error or 'stopped after the co-simulation'}; the "
              f"{len(res.data)} rows computed so far are in {res.csv}", file=sys.stderr)
        return exit_code(stop.signum)
    print()
    print(rep.table)
    if rep.metrics is None:
        why = (f"the {res.failed} FMU failed: {res.error}" if res.error else
               f"only {len(res.data)} communication point(s) were computed")
        print(f"golfrig swing: no swing to measure: {why}", file=sys.stderr)
        return 1
    try:
        from rigs.verify.stability import post_impact_verdict
        line = post_impact_verdict(sc.pc, sc.pm)
        if sc.model != sc.pm:
            line += " [analysed with the plant's parameters in the law; the model mismatch " \
                    "is not linearised]"
        print(line)
    except Exception as e:  # noqa: BLE001 - the report line is informative only
        print(f"post-impact stability: not available ({e})")
    rt = rep.scenario.t_end / rep.wall if rep.wall > 0 else math.nan
    sec = getattr(res, "seconds", None) or {}
    steps = max(int(res.meta.get("steps_done", 0) or 0), 1)
    print(f"co-simulation wall time {rep.wall:.3f} s (real-time factor {rt:.1f}; "
          f"setup {1e3 * sec.get('setup', math.nan):.1f} ms, "
          f"{1e6 * sec.get('loop', math.nan) / steps:.1f} us per macro step); "
          f"writing the CSV {rep.io:.3f} s")
    if res.realtime:
        print("real-time pacing: " + json.dumps(res.realtime))
    link_passed = True
    if res.plant_extra is not None and len(res.plant_extra):
        from rigs.hil.verdict import link_verdict
        print(link_health(res.plant_extra))
        link_passed, lines = link_verdict(res.plant_extra, link_limits(args), res.error)
        print("\n".join(lines))
    if res.csv:
        print(f"results: {res.csv}")
    for p in rep.figures:
        print(f"figure:  {p}")
    _write_metrics(out, sc, rep, args)
    if res.error:
        print(f"golfrig swing: the {res.failed} FMU failed: {res.error}", file=sys.stderr)
        print(f"  the {len(res.data)} rows computed so far are in {res.csv}", file=sys.stderr)
        return 1
    print()
    print("requirements (rigs.verify.requirements; N/A: the run cannot judge it):")
    print(format_verdicts(rep.verdicts))
    failed = failures(rep.verdicts) + ([] if link_passed else ["hil_link"])
    if sc.mode == "planned" and not sc.plan.get("converged", True):
        print(f"golfrig swing: the planner did not reach v_x = {sc.pc.v_x} m/s (best "
              f"{sc.plan['vx_planned']:.3f} m/s with E_margin = {sc.pc.E_margin:.4f}); try "
              f"a smaller --h or other gains", file=sys.stderr)
    if failed:
        print(f"golfrig swing: FAIL: the swing did not meet: {', '.join(failed)} "
              f"(exit {EXIT_REQUIREMENTS})", file=sys.stderr)
        return EXIT_REQUIREMENTS
    print("golfrig swing: PASS: every requirement met")
    return 0


def link_health(extra) -> str:
    """One table of the HIL link's health from the stub's recorded outputs."""
    import numpy as np

    last = extra[-1]
    rows = [("link OK, share of steps", f"{100 * float(np.mean(extra['link_ok'])):.1f}", "%")]
    for name, label in (("frames_lost", "state frames lost"),
                        ("deadline_overruns", "steps without a fresh state (overruns)"),
                        ("frames_rejected", "frames rejected (malformed/stale/foreign)")):
        if name in extra.dtype.names:
            rows.append((label, f"{int(last[name])}", ""))
    for name, label in (("rtt", "round-trip latency median / max"),
                        ("sample_age", "sample age median / max")):
        if name in extra.dtype.names:
            v = extra[name][1:] * 1e3
            rows.append((label, f"{np.median(v):.3f} / {np.max(v):.3f}", "ms"))
    if "safe_state" in extra.dtype.names:
        rows.append(("robot in its safe state at the end", str(bool(last["safe_state"])), ""))
    w = max(len(r[0]) for r in rows)
    return "HIL link health:\n" + "\n".join(f"  {a:<{w}}  {b} {c}" for a, b, c in rows)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="golfrig",
        description="golfrig: the Sakai et al. golf-swing planner as FMI 2.0 co-simulation "
        "FMUs, with a co-simulation master, references, stability analysis, vendor-plant "
        "checks and a hardware-in-the-loop link. Main job: 'golfrig swing'.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Run 'golfrig <command> --help' for a command's options.")
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser(
        "swing", help="run the paper's swing through the two FMUs",
        description="Plan (planned mode), co-simulate the plant and controller FMUs with "
        "fmpy, print the swing table and write swing.csv, metrics.json and the figures "
        "of the paper's Figs. 6-11 to --out. Builds the FMUs first if missing or stale. "
        "--out and --fmu-dir are checked writable before any work; each file is written "
        "atomically, and a second run into an --out in use is refused (exit 2).",
        epilog="Exit status: 0 every requirement met; 1 the run failed (an FMU error, a "
        "vendor plant that fails its pre-check, or a robot the law cannot run on); 2 bad "
        "usage or input, an unwritable --out/--fmu-dir or an --out in use by another run; "
        "3 the swing ran but failed a requirement (PASS/FAIL lines); 130 SIGINT, 143 "
        "SIGTERM (the co-simulation stops at its next step, the rows so far are kept in "
        "swing.csv, a robot emulator started for the run is stopped and temporary folders "
        "are removed).")
    s.add_argument("--mode", choices=("planned", "literal"), default="planned",
                   help="planned (default): the paper's law plus golfrig's documented fixes; "
                   "literal: the paper's law exactly")
    s.add_argument("--v-x", type=float, default=None, metavar="M/S",
                   help=f"requested hitting speed (default {BY_NAME['v_x'].default} m/s)")
    s.add_argument("--theta-f", type=float, default=None, metavar="RAD",
                   help=f"finish pseudo-link angle (default {BY_NAME['theta_f'].default} rad)")
    s.add_argument("--gain", type=_gain, action="append", metavar="NAME=VALUE",
                   help=_gain_help())
    s.add_argument("--variant", choices=("light", "heavy"), default="light",
                   help="plant parameter set: light club (default) or heavy club")
    s.add_argument("--param", type=_plant_param("--param"), action="append",
                   metavar="NAME=VALUE", help=_param_help())
    s.add_argument("--model-param", type=_plant_param("--model-param"), action="append",
                   metavar="NAME=VALUE",
                   help="plant parameter NAME=VALUE (repeatable) for the controller's model "
                   "only, on top of --variant and --param: a deliberate plant/model "
                   "mismatch; the planner plans on the model. Same names and ranges as "
                   "--param")
    s.add_argument("--h", type=float, default=1e-3, metavar="S",
                   help="macro (communication) step (default 0.001 s)")
    s.add_argument("--t-end", type=float, default=6.0, metavar="S",
                   help="stop time (default 6 s)")
    s.add_argument("--out", default=str(DEFAULT_OUT),
                   help=f"output folder (default {DEFAULT_OUT}); created and checked "
                   "writable before any work, locked by one run at a time")
    s.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR),
                   help=f"where the FMUs are built (default {DEFAULT_FMU_DIR}); checked "
                   "writable first")
    s.add_argument("--plant", default="golfrig",
                   help="'golfrig' (default), 'hil' (the HIL stub against a running "
                   "'golfrig hw-emulator'), or a vendor plant FMU path (with --mapping)")
    s.add_argument("--mapping", default=None, help="SSP .ssd mapping for a vendor plant")
    s.add_argument("--no-check", action="store_true", help="vendor plant: skip the contract "
                   "check and the short open-loop probe run before the co-simulation (by "
                   "default a plant that fails `golfrig check-plant --probe` stops the run, "
                   "exit 1)")
    s.add_argument("--coupling", choices=COUPLINGS, default="gauss-seidel",
                   help="the master's coupling order: gauss-seidel (default: the plant gets "
                   "the command of the state it just output) or jacobi (every FMU steps on "
                   "the others' last outputs, one step of input delay: what SSP tools and "
                   "libcosim run, so a --ssp package reproduces a jacobi run's numbers); "
                   "the planner plans for gauss-seidel")
    s.add_argument("--ssp", metavar="FILE", default=None, help="also write the run as an "
                   "SSP 1.0 package (.ssp: both FMUs, the connections, the run's parameters "
                   "with the planned E_margin) that other SSP tools open; written after "
                   "planning, before the co-simulation (not with --plant hil)")
    s.add_argument("--show-mapping", action="store_true", help="vendor plant: print the "
                   "resolved links (also written to metrics.json as plant_links)")
    s.add_argument("--hil-endpoint", default=None, metavar="HOST:PORT",
                   help="with --plant hil: the robot (or a running 'golfrig hw-emulator'); "
                   "default: start an emulator on 127.0.0.1 for this run")
    s.add_argument("--hil-watchdog", type=float, default=0.05, metavar="S",
                   help="with --plant hil and no --hil-endpoint: the emulator's command "
                   "watchdog (default 0.05 s, allowed [0.0001, 60] s)")
    s.add_argument("--hil-local-port", type=int, default=47001, metavar="PORT",
                   help="with --hil-endpoint: the stub's local UDP port, the robot's "
                   "configured peer (default 47001)")
    s.add_argument("--hil-max-rtt", type=float, default=DEFAULT_MAX_RTT, metavar="S",
                   help="with --plant hil: the loop-latency limit (rtt + sample age); more "
                   "than --hil-max-late-steps consecutive steps over it disarm the robot and "
                   f"fail the run (default {DEFAULT_MAX_RTT:g} s, derived in "
                   "docs/hil-wire-format.md; allowed [0.0001, 60] s)")
    s.add_argument("--hil-max-late-steps", type=int, default=DEFAULT_MAX_LATE_STEPS,
                   metavar="N", help="with --plant hil: consecutive steps over --hil-max-rtt "
                   f"tolerated (default {DEFAULT_MAX_LATE_STEPS})")
    s.add_argument("--rebuild", action="store_true", help="rebuild the FMUs first")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    s.add_argument("--quiet", action="store_true", help="no progress line")
    s.set_defaults(func=cmd_swing)

    b = sub.add_parser("build", help="build the plant and controller FMUs",
                       description="Build the FMUs with build_fmus.py.")
    b.add_argument("--out", default=str(DEFAULT_FMU_DIR),
                   help=f"output folder (default {DEFAULT_FMU_DIR}); checked writable first")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.add_argument("--native", action="store_true",
                   help="also build GolfrigPlantNative.fmu and GolfrigControllerNative.fmu "
                        "(C generated from fmu_src, no Python at run time; native/README.md)")
    b.add_argument("--ssp", metavar="FILE", default=None, help="also plan the planned swing "
                   "(--v-x, --variant) and write it as an SSP 1.0 package (both FMUs, the "
                   "connections, every parameter with the plan), as 'golfrig swing --ssp' does")
    b.add_argument("--v-x", type=float, default=None, metavar="M/S",
                   help=f"with --ssp: hitting speed (default {BY_NAME['v_x'].default} m/s)")
    b.add_argument("--variant", choices=("light", "heavy"), default="light",
                   help="with --ssp: the robot (default light)")
    b.set_defaults(func=cmd_build)

    for mod in ("verify.stability", "plants.check_plant", "hil.emulator", "hil.faults",
                "experiment.run", "campaign.runner", "cli.limits"):
        try:
            m = __import__(f"rigs.{mod}", fromlist=["register_cli"])
        except ImportError:
            continue
        if hasattr(m, "register_cli"):
            m.register_cli(sub)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as e:
        print(f"golfrig {args.command}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"golfrig {args.command}: interrupted (SIGINT)", file=sys.stderr)
        return 130
    except Terminated as e:
        print(f"golfrig {args.command}: terminated ({signal_name(e.signum)})", file=sys.stderr)
        return int(e.code)


if __name__ == "__main__":
    sys.exit(main())
