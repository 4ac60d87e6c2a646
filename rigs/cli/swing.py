"""``golfrig swing``: the paper's swing through the plant and controller FMUs (main job).

:func:`cmd_swing` checks every option, the output folder and a vendor plant's mapping
before any work, then, holding the output folder's lock, builds the FMUs, plans
(:func:`_plan`), co-simulates (:func:`rigs.plan.scenarios.run_swing`; a vendor plant after
its contract pre-check, ``--plant hil`` against a robot emulator started for the run) and
reports (:func:`_report`: the table, the verdicts of :mod:`rigs.verify.requirements`,
metrics.json). Exit status: 0 every requirement met; 1 the run failed; 2 bad usage or input;
3 the swing ran but failed a requirement (:data:`rigs.cli.options.EXIT_REQUIREMENTS`);
130 SIGINT, 143 SIGTERM.
"""

from __future__ import annotations

import json
import logging
import math
import sys
from pathlib import Path

from fmu_src.model.params import BY_NAME, ParameterError
from rigs.cli.console import console_of
from rigs.cli.limits import add_oracle_options, swing_oracle
from rigs.cli.options import (
    DEFAULT_FMU_DIR,
    add_cache_options,
    add_fmi_version,
    fmus_of_version,
    gain_help,
    param_help,
    parse_gain,
    plant_param_parser,
    requirements_status,
)
from rigs.cosim.algorithm import COUPLINGS
from rigs.cosim.interrupts import StopRequest, exit_code, signal_name
from rigs.hil.link import DEFAULT_MAX_LATE_STEPS, DEFAULT_MAX_RTT
from rigs.hil.loopback import (
    RT_PRIORITY_MAX,
    enter_realtime,
    leave_realtime,
    link_limits,
    start_emulator,
)
from rigs.outputs.atomic import OutputBusy, atomic_write_text, folder_lock, writable_dir
from rigs.plants.timeouts import CALL_TIMEOUT

log = logging.getLogger(__name__)


DEFAULT_OUT = Path("out/swing")


def scenario_from_args(args):
    """The :class:`rigs.plan.scenarios.Scenario` of ``golfrig swing``'s options (raises
    ``ParameterError``/``ValueError``/``TypeError`` naming a bad value)."""
    from rigs.plan.scenarios import paper_scenario

    sc = paper_scenario(args.mode, v_x=args.v_x, theta_f=args.theta_f,
                        gains=dict(args.gain or []), variant=args.variant, h=args.h,
                        t_end=args.t_end, plant=dict(args.param or []),
                        model=dict(args.model_param or []))
    sc.uncertainty = uncertainty_of(getattr(args, "uncertainty", None) or [], sc.model)
    sc.style = getattr(args, "plan_style", "free")
    sc.timing = timing_of(args)
    return sc


def timing_of(args):
    """The :class:`rigs.plan.timing.Timing` the planner plans for (issue 21 item 4): the
    master's ``--coupling`` and ``--loop-delay`` periods on top of it (default: the HIL
    link's one period with ``--plant hil``, else none). ValueError names a bad delay."""
    from rigs.plan.timing import Timing, run_timing

    coupling = getattr(args, "coupling", "gauss-seidel")
    delay = getattr(args, "loop_delay", None)
    if delay is None:
        return run_timing(coupling, hil=getattr(args, "plant", "golfrig") == "hil")
    try:
        return Timing(coupling, delay)
    except ValueError as e:
        raise ValueError(f"--loop-delay {delay}: {e}") from None


def uncertainty_of(items, model) -> tuple:
    """The uncertainty set of ``--uncertainty`` items
    (:func:`rigs.robots.uncertainty.uncertainty_set`: issue 21's default set with each
    ``NAME=LO:HI[:abs]`` replacing the default's range of that parameter, ``none``
    emptying it first: ``--uncertainty none`` plans on the model alone by
    :func:`rigs.plan.planner.plan_swing`'s ladders)."""
    from rigs.robots.uncertainty import uncertainty_set

    return uncertainty_set(items, model)


def _check_plant_options(args) -> None:
    """The plant and HIL options, checked before any work (ValueError names the option)."""
    from rigs.hil import wire

    if args.plant == "hil" and args.coupling != "gauss-seidel":
        raise ValueError(f"--coupling {args.coupling}: a hardware link steps at the robot's "
                         f"tick with the command of the state it returned (gauss-seidel)")
    if not 0 <= getattr(args, "hil_rt_priority", 0) <= RT_PRIORITY_MAX:
        raise ValueError(f"--hil-rt-priority {args.hil_rt_priority}: 0 (off) or 1 .. "
                         f"{RT_PRIORITY_MAX} (SCHED_FIFO)")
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
            if args.hil_key:
                try:
                    wire.load_key(args.hil_key)
                except wire.KeyFileError as e:
                    raise ValueError(f"--hil-key: {e}") from None
        else:
            if args.hil_key:
                raise ValueError(f"--hil-key {args.hil_key}: a key is for a robot at "
                                 "--hil-endpoint started with the same --key; the emulator "
                                 "this run starts listens on 127.0.0.1 only")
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
    timeout = getattr(args, "isolate_timeout", CALL_TIMEOUT)
    if not 0.0 < timeout <= 3600.0:  # nan fails too
        raise ValueError(f"--isolate-timeout {timeout}: allowed (0, 3600] s")
    if getattr(args, "isolate", False) and args.plant == "hil":
        raise ValueError("--isolate: the HIL stub is golfrig's own link; isolate --plant "
                         "golfrig or a vendor plant FILE")
    if args.mapping and args.plant in ("golfrig", "hil"):
        raise ValueError(f"--mapping {args.mapping}: a mapping is for a vendor plant "
                         f"(--plant FILE), not for --plant {args.plant}")


def check_plant_file(args) -> None:
    """A vendor plant file (``--plant FILE``) the master cannot load is refused in one line
    (ValueError naming ``--plant``, the file and the problem) before any work."""
    if args.plant in ("golfrig", "hil"):
        return
    from rigs.plants.check_plant import PlantFileError, usable_plant_fmu
    try:
        usable_plant_fmu(args.plant)
    except PlantFileError as e:
        raise ValueError(f"--plant {e}") from None


def cmd_swing(args) -> int:
    if getattr(args, "plan_style", "free") == "optimal":  # issue 22: rigs/cli/optimal_style
        from rigs.cli.optimal_style import check_optimal_options, cmd_optimal
        return run_checked(args, "golfrig swing", cmd_optimal, check_optimal_options)
    return run_checked(args, "golfrig swing", _swing)


def run_checked(args, command: str, body, extra_checks=None) -> int:
    """A swing-like command: 1. every option (``extra_checks(args)`` first), the scenario,
    the mapping, the plant file and the output folders, before any work (one line and exit
    2 on a bad one); 2. ``body(args, sc, out, fmu_dir, mapping, stop)`` under the output
    folder's lock, SIGINT/SIGTERM stopping the co-simulation cleanly. ``golfrig swing`` and
    ``golfrig learn`` run through it."""
    try:
        if extra_checks is not None:
            extra_checks(args)
        sc = scenario_from_args(args)
        _check_plant_options(args)
        mapping = None
        if args.mapping:
            from rigs.plants.mapping import load_mapping
            try:
                mapping = load_mapping(args.mapping)
            except ValueError as e:
                raise ValueError(f"--mapping {e}") from None
        check_plant_file(args)
        out = writable_dir(args.out, "--out")
        fmu_dir = writable_dir(args.fmu_dir, "--fmu-dir")
    except (ParameterError, ValueError, TypeError) as e:
        print(f"{command}: {e}", file=sys.stderr)
        return 2
    try:
        with folder_lock(out, "--out"), StopRequest().installed() as stop:
            return body(args, sc, out, fmu_dir, mapping, stop)
    except OutputBusy as e:
        print(f"{command}: {e}", file=sys.stderr)
        return 2


def _vendor_plant(args, sc, mapping):
    """A vendor plant FMU (``--plant FILE``): its scenario (the mapping's golfrig
    parameters), the links to print and record, and its contract pre-check (in a child
    process with ``--isolate``). Returns ``(sc, plant, stub_params, links)``, or the exit
    status when the check fails or the plant crashes."""
    from rigs.plants.check_plant import (
        describe_links,
        format_links,
        swing_precheck,
        vendor_scenario,
    )
    from rigs.plants.isolate import PlantCrashed, call_isolated

    plant = Path(args.plant)
    stub_params = {} if mapping is None else None  # a foreign plant under its own names
    sc, note = vendor_scenario(sc, args, mapping)  # keeps the uncertainty, style, timing
    if note:
        print(f"golfrig swing: {note}")
    links = describe_links(mapping)
    if args.show_mapping:
        print(format_links(links))
    if args.no_check:
        print("golfrig swing: --no-check: the plant is not checked against the contract")
        links["check"] = "skipped (--no-check)"
        return sc, plant, stub_params, links
    ref = ("the mapping's golfrig parameters" if mapping is not None and mapping.model
           else f"--variant {args.variant}")
    try:  # --isolate: the pre-check loads and probes the plant in a child too
        check = (call_isolated if args.isolate else _call)(swing_precheck, plant, mapping,
                                                           sc, ref)
    except PlantCrashed as e:
        print(f"golfrig swing: {e}; nothing was co-simulated", file=sys.stderr)
        return 1
    if not check.ok:
        print(check.format(show_info=False), file=sys.stderr)
        print(f"golfrig swing: the plant {plant} fails the contract check (above); "
              "nothing was co-simulated. Fix the mapping (golfrig check-plant "
              "--write-mapping drafts one) or run with --no-check", file=sys.stderr)
        return 1
    links["check"] = {"errors": 0, "warnings": [f.message for f in check.of("warning")]}
    return sc, plant, stub_params, links


def _swing(args, sc, out: Path, fmu_dir: Path, mapping, stop) -> int:
    import build_fmus
    from rigs.cosim.master import MasterError
    from rigs.plan.scenarios import run_swing

    con = console_of(args)
    with con.step("building the FMUs"):
        fmus = fmus_of_version(build_fmus.build(out_dir=fmu_dir, force=args.rebuild,
                                                fmi_version=args.fmi_version),
                               args.fmi_version)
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
                               local_port=args.hil_local_port, key_file=args.hil_key or "",
                               **link_limits(args))
    elif args.plant != "golfrig":
        vendor = _vendor_plant(args, sc, mapping)
        if isinstance(vendor, int):
            return vendor
        sc, plant, stub_params, links = vendor
    print(f"golfrig swing: {sc.mode} mode, v_x = {sc.pc.v_x} m/s, theta_f = "
          f"{sc.pc.theta_f} rad, h = {sc.h * 1e3:g} ms, t_end = {sc.t_end} s, "
          f"plant = {plant}", flush=True)
    if sc.model != sc.pm:
        diff = {k: v for k, v in sc.model._asdict().items() if getattr(sc.pm, k) != v}
        print("golfrig swing: the controller's model differs from the plant in "
              + ", ".join(f"{k} = {v:g} (plant {getattr(sc.pm, k):g})"
                          for k, v in diff.items()))
    caches = _caches(args, fmu_dir)
    with con.step("planning"):
        if not _plan(args, sc, caches):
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
        prior = enter_realtime(args.hil_rt_priority if args.plant == "hil" else 0)
    except OSError as e:  # PermissionError included
        print(f"golfrig swing: --hil-rt-priority {args.hil_rt_priority}: {e}", file=sys.stderr)
        return 2
    try:
        if args.plant == "hil" and not args.hil_endpoint:
            emulator, stub_params = start_emulator(args, sc)
            if emulator is None:
                return 1
        try:
            with con.step("co-simulation", then="measuring" + (
                    "" if args.no_plots else ", drawing the figures")) as step:
                rep = run_swing(sc, plant, fmus["controller"], out, plots=not args.no_plots,
                                mapping=mapping, realtime=realtime,
                                plant_params_override=stub_params,
                                progress=step.callback(), log=log.info,
                                should_stop=stop, coupling=args.coupling,
                                plant_slave=_isolated(args))
        except MasterError as e:
            print(f"golfrig swing: {e}", file=sys.stderr)
            if args.plant not in ("golfrig", "hil") and not args.mapping:
                print("  a plant with other names needs an SSP mapping (--mapping FILE); "
                      f"'golfrig check-plant {args.plant}' lists what to map", file=sys.stderr)
            return 2
    finally:
        leave_realtime(prior)
        if emulator is not None:
            from rigs.hil.procs import stop_process
            summary = stop_process(emulator)
            text = json.dumps(summary) if isinstance(summary, dict) else summary
            print(f"robot emulator: {text}")
    if args.plant not in ("golfrig", "hil") and rep.metrics is not None:
        from rigs.plants.check_plant import torque_row
        rep.table = torque_row(rep.table, mapping)
    status = _report(args, sc, out, rep, stop, caches)
    if args.plant not in ("golfrig", "hil") and (out / "metrics.json").is_file():
        meta = json.loads((out / "metrics.json").read_text())
        meta["plant_links"] = links
        atomic_write_text(out / "metrics.json", json.dumps(meta, indent=2, default=float))
    return status


def _call(fn, *args):
    return fn(*args)


def _isolated(args):
    """``--isolate``: the plant FMU in a child process (:mod:`rigs.plants.isolate`)."""
    if not args.isolate:
        return None
    import functools

    from rigs.plants.isolate import IsolatedSlave
    return functools.partial(IsolatedSlave, timeout=args.isolate_timeout)


def _caches(args, fmu_dir: Path) -> Path | None:
    """The run's cache folder (:func:`rigs.outputs.store.cache_root`: ``--cache-dir``, else
    ``$GOLFRIG_CACHE_DIR``, else ``--fmu-dir``), None with ``--no-cache``."""
    from rigs.outputs.store import cache_root

    if getattr(args, "no_cache", False):
        return None
    return cache_root(getattr(args, "cache_dir", None), fmu_dir)


def _plan(args, sc, caches: Path | None = None) -> bool:
    """Planned mode's offline step, before any helper process starts (an emulator would
    sit waiting meanwhile), from the plan cache in ``caches`` (:mod:`rigs.plan.plan_cache`)
    when it has this plan. False (message printed) when the law cannot run on the model."""
    from fmu_src.model.control import ModelError
    from rigs.plan.plan_cache import plan_cached

    try:
        if sc.timing is not None and not sc.timing.nominal and sc.mode == "planned":
            log.info(f"planner: planning for {sc.timing.describe()}")
        plan_cached(sc, log=log.info, root=caches, warn=log.warning)
    except (ModelError, ArithmeticError) as e:
        given = [f"--param {n}={v:g}" for n, v in args.param or []]
        given += [f"--model-param {n}={v:g}" for n, v in args.model_param or []]
        print(f"golfrig swing: the planner cannot plan this swing: {e} (robot: --variant "
              f"{args.variant}{''.join(' ' + g for g in given)})", file=sys.stderr)
        return False
    return True


def _write_metrics(out: Path, sc, rep, args, **extra) -> None:
    from rigs.plan.plan import plan_json

    own_plant = args.plant == "golfrig" or (args.plant == "hil" and not args.hil_endpoint)
    atomic_write_text(out / "metrics.json", json.dumps(dict(
        mode=sc.mode, plan=plan_json(sc.plan),
        metrics=rep.metrics.as_dict() if rep.metrics is not None else None,
        error=rep.result.error, plant=sc.pm._asdict() if own_plant else None,
        model=sc.model._asdict(),
        requirements=[v._asdict() for v in rep.verdicts], **extra), indent=2, default=float))


def _report(args, sc, out: Path, rep, stop, caches: Path | None = None) -> int:
    """Print the swing's table and verdicts, write metrics.json; return the exit status.
    The post-impact stability line comes from the cache in ``caches`` when it has it
    (:mod:`rigs.verify.stability_cache`)."""
    from rigs.verify.requirements import failures, format_verdicts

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
        from rigs.verify.stability_cache import post_impact_line
        line = post_impact_line(sc.pc, sc.pm, root=caches, log=log.warning)
        if sc.model != sc.pm:
            line += " [analysed with the plant's parameters in the law; the model mismatch " \
                    "is not linearised]"
        print(line)
    except Exception as e:  # noqa: BLE001 - the report line is informative only
        print(f"post-impact stability: not available ({e})")
    sens = _sensitivity(args, sc)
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
    oracle = None if res.error else swing_oracle(args, sc, rep.verdicts)  # issue 22 item 3
    _write_metrics(out, sc, rep, args, sensitivity=sens,
                   **({"oracle": oracle} if oracle is not None else {}))
    if res.error:
        print(f"golfrig swing: the {res.failed} FMU failed: {res.error}", file=sys.stderr)
        print(f"  the {len(res.data)} rows computed so far are in {res.csv}", file=sys.stderr)
        return 1
    print()
    print("requirements (rigs.verify.requirements; N/A: the run cannot judge it):")
    print(format_verdicts(rep.verdicts))
    if oracle is not None:
        print(f"oracle: {oracle['text']}")
    failed = failures(rep.verdicts) + ([] if link_passed else ["hil_link"])
    if sc.mode == "planned" and sc.plan is not None and not sc.plan.converged:
        print(f"golfrig swing: the planner did not reach v_x = {sc.pc.v_x} m/s (best "
              f"{sc.plan.vx_planned:.3f} m/s with E_margin = {sc.pc.E_margin:.4f}); try "
              f"a smaller --h or other gains", file=sys.stderr)
    return requirements_status(failed)


def _sensitivity(args, sc) -> list:
    """The speed's sensitivity to each uncertain plant parameter (issue 21 item 5), printed
    and returned for metrics.json; [] for a plant golfrig has no model of (a vendor FMU, a
    real robot) or when the reference cannot run it."""
    if args.plant != "golfrig" and not (args.plant == "hil" and not args.hil_endpoint):
        return []
    from rigs.plan.sensitivity import format_sensitivity, speed_sensitivity

    try:
        rows = speed_sensitivity(sc.pc, sc.model, sc.pm, sc.setup, h=sc.h,
                                 uncertainty=sc.uncertainty)
    except Exception as e:  # noqa: BLE001 - informative only, like the stability line
        print(f"speed sensitivity: not available ({type(e).__name__}: {e})")
        return []
    print(format_sensitivity(rows, sc.pc.v_x, sc.uncertainty))
    return [r.as_dict() for r in rows]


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
        # the link disarms the robot after the last step (HilLink.close); what matters here
        # is whether it dropped to its safe state (brakes) while the swing ran
        safe = np.flatnonzero(extra["safe_state"])
        when = "never" if safe.size == 0 else f"yes, from step {int(safe[0])}"
        rows.append(("robot dropped to its safe state during the swing", when, ""))
    w = max(len(r[0]) for r in rows)
    return "HIL link health:\n" + "\n".join(f"  {a:<{w}}  {b} {c}" for a, b, c in rows)


def register_cli(sub) -> None:
    """Add ``swing`` to a ``golfrig`` argparse ``subparsers``."""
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
    s.add_argument("--gain", type=parse_gain, action="append", metavar="NAME=VALUE",
                   help=gain_help())
    s.add_argument("--variant", choices=("light", "heavy"), default="light",
                   help="plant parameter set: light club (default) or heavy club")
    s.add_argument("--param", type=plant_param_parser("--param"), action="append",
                   metavar="NAME=VALUE", help=param_help())
    s.add_argument("--model-param", type=plant_param_parser("--model-param"), action="append",
                   metavar="NAME=VALUE",
                   help="plant parameter NAME=VALUE (repeatable) for the controller's model "
                   "only, on top of --variant and --param: a deliberate plant/model "
                   "mismatch; the planner plans on the model. Same names and ranges as "
                   "--param")
    s.add_argument("--uncertainty", action="append", metavar="NAME=LO:HI[:abs]",
                   help="planned mode: what the controller's model may get wrong, the set "
                   "the plan is made robust against (repeatable): factors LO..HI on the "
                   "model's value, or with :abs a range in the parameter's unit; each "
                   "replaces the default's range of NAME (default: m2, lc2, I2 x0.8:1.2, "
                   "d1, d2 x0.5:2, motor_lag 0:0.004 s); 'none' empties the set (the plan is "
                   "made on the model alone, by the ladder planner). E.g. --uncertainty "
                   "m2=0.7:1.3 --uncertainty motor_lag=0:0.004:abs")
    s.add_argument("--plan-style", choices=("free", "stops", "optimal"), default="free",
                   help="planned mode: 'free' (default) keeps the wrist out of its magnetic "
                   "stops; 'stops' is the paper's swing, the wrist cocked into the clockwise "
                   "stop at the top of the backswing and braked in the counter-clockwise "
                   "one after impact, searched from the free plan and judged by the same "
                   "requirements (docs/stop-style.md); 'optimal' is not the paper's law but "
                   "direct optimal control: the oracle of 'golfrig limits' solved for --v-x "
                   "with headroom on every limit for the PD and the trajectory kept "
                   "feasible for each end of --uncertainty's mass, geometry and friction "
                   "ranges (robust; the ends that cost the reach most are halved, then dropped "
                   "and named), swung by feedforward + a stiff PD (150 rad/s) through the "
                   "tracking FMU (golfrig's plant only; one to ten solves, 2-20 min; no "
                   "fallback when one does not converge; docs/limits.md)")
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
    _plant_options(s)
    add_fmi_version(s, "are built into --fmu-dir and swung")
    s.add_argument("--rebuild", action="store_true", help="rebuild the FMUs first")
    add_cache_options(s)
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    add_oracle_options(s)
    s.add_argument("--quiet", action="store_true", help="no progress line; only warnings "
                   "and errors on stderr")
    s.set_defaults(func=cmd_swing)


def _plant_options(s) -> None:
    """``golfrig swing``'s options of the plant: golfrig's own, a vendor FMU (with its
    mapping) or the HIL stub's link, and of the coupling and the SSP package."""
    s.add_argument("--plant", default="golfrig",
                   help="'golfrig' (default), 'hil' (the HIL stub against a running "
                   "'golfrig hw-emulator'), or a vendor plant FMU path (with --mapping)")
    s.add_argument("--mapping", default=None, help="SSP .ssd mapping for a vendor plant")
    s.add_argument("--no-check", action="store_true", help="vendor plant: skip the contract "
                   "check and the short open-loop probe run before the co-simulation (by "
                   "default a plant that fails `golfrig check-plant --probe` stops the run, "
                   "exit 1)")
    s.add_argument("--isolate", action="store_true", help="run the plant FMU (and a "
                   "vendor plant's pre-check) in a child process: a crash in its native "
                   "code (a segfault, an abort) fails the run with the signal and the time "
                   "instead of killing golfrig, and one that hangs is killed after "
                   "--isolate-timeout (costs a pipe round trip per macro step: "
                   "docs/safety.md)")
    s.add_argument("--isolate-timeout", type=float, default=CALL_TIMEOUT, metavar="S",
                   help=f"with --isolate: the longest one FMI call of the plant may take "
                   f"before it counts as hung and its process is killed (default "
                   f"{CALL_TIMEOUT:g} s, allowed (0, 3600] s)")
    s.add_argument("--coupling", choices=COUPLINGS, default="gauss-seidel",
                   help="the master's coupling order: gauss-seidel (default: the plant gets "
                   "the command of the state it just output) or jacobi (every FMU steps on "
                   "the others' last outputs, one step of input delay: what SSP tools and "
                   "libcosim run, so a --ssp package reproduces a jacobi run's numbers); "
                   "the planner plans for the coupling given (docs/model.md, 'Timing')")
    s.add_argument("--loop-delay", type=int, default=None, metavar="PERIODS",
                   help="planned mode: the loop delay the planner plans for, in macro steps "
                   "on top of the coupling's (default: 1 with --plant hil, where the robot "
                   "applies each command at its next tick; else 0); every candidate is "
                   "simulated with the coupling and this delay (0 .. 100)")
    s.add_argument("--ssp", metavar="FILE", default=None, help="also write the run as an "
                   "SSP 1.0 package (.ssp: both FMUs, the connections, the run's parameters "
                   "with the planned E_margin) that other SSP tools open; written after "
                   "planning, before the co-simulation (not with --plant hil)")
    s.add_argument("--show-mapping", action="store_true", help="vendor plant: print the "
                   "resolved links (also written to metrics.json as plant_links)")
    s.add_argument("--hil-endpoint", default=None, metavar="HOST:PORT",
                   help="with --plant hil: the robot (or a running 'golfrig hw-emulator'); "
                   "default: start an emulator on 127.0.0.1 for this run")
    s.add_argument("--hil-key", default=None, metavar="FILE",
                   help="with --hil-endpoint: the shared link key file (HMAC-SHA256; the "
                   "robot's --key); without it the link is unauthenticated, fit for "
                   "loopback only (docs/safety.md)")
    s.add_argument("--hil-watchdog", type=float, default=0.05, metavar="S",
                   help="with --plant hil and no --hil-endpoint: the emulator's command "
                   "watchdog (default 0.05 s, allowed [0.0001, 60] s)")
    s.add_argument("--hil-rt-priority", type=int, default=0, metavar="N",
                   help="with --plant hil: run the co-simulation and the "
                   "robot emulator at real-time scheduling priority N (SCHED_FIFO 1 .. 99; "
                   "default 0: the normal priority), as a HIL host runs its loop; needs "
                   "CAP_SYS_NICE (or root). On a loaded host the 1 kHz loop otherwise "
                   "misses deadlines")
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
