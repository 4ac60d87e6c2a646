"""The paper's experiment (IV-B, Figs. 12-15): the offline plan as feedforward + PD on a robot
that is not the model.

Steps of :func:`run_experiment`:

1. plan on the controller's model (:func:`rigs.plan.plan_file.make_plan`; or read a given plan
   file) and write it as ``plan.csv``;
2. make the "real" robot: the model with the mismatch of
   :data:`rigs.robots.mismatch.MISMATCH_TABLE` (club mass and inertia errors, dry friction,
   motor lag, encoders; :func:`rigs.robots.mismatch.robot_overrides`);
3. co-simulate the plant FMU (or a vendor plant through its mapping) against the tracking
   FMU (``GolfrigTracking.fmu``) reading that plan (``experiment.csv``);
4. measure against the plan (:func:`experiment_metrics`) and draw Figs. 13-15 (input
   torques, joint angles, joint speeds: reference against measured).

CLI: ``golfrig plan`` and ``golfrig experiment`` (:func:`register_cli`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from fmu_src.model.params import (
    PLANT_TABLE,
    TRACKING_TABLE,
    ParameterError,
    tracking_params,
)
from fmu_src.model.signals import MODEL_PREFIX
from fmu_src.model.tracking import PlanError, reference, tracking_law
from rigs.hil.link import DEFAULT_MAX_LATE_STEPS, DEFAULT_MAX_RTT
from rigs.robots.mismatch import NO_MISMATCH, mismatch, robot_overrides
from rigs.verify.metrics import swing_metrics


@dataclass
class ExperimentMetrics:
    """The experiment's table (units in the comments); "plan" is the swing on the model."""

    t_impact: float            # s
    t_impact_plan: float       # s
    vx_impact: float           # m/s, horizontal club-head speed at impact
    vx_impact_plan: float      # m/s
    vx_error: float            # 1, vx_impact / vx_impact_plan - 1
    rms_err1: float            # rad, shoulder angle error RMS in the plan's downswing
    rms_err2: float            # rad, wrist
    peak_err1: float           # rad, max |error| in the downswing
    peak_err2: float           # rad
    finish_err: float          # rad, pseudo-link angle at the end minus the plan's
    finish_err1: float         # rad, shoulder angle at the end minus the plan's final one
    finish_err2: float         # rad
    settled: bool              # |finish_err| < SETTLE_TOL and both speeds < SETTLE_SPEED
    pd_share1: float           # 1, peak |PD torque| / tau1_max
    pd_share2: float           # 1
    sat_share: float           # 1, share of the run's steps with a command clipped
    sat_share_down: float      # 1, same in the plan's downswing
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


SETTLE_TOL = 0.05    # rad, the finish tolerance of the acceptance
SETTLE_SPEED = 0.05  # rad/s, as rigs.verify.metrics.settle_time


def experiment_metrics(data, plan, plan_data, tp, pm_model, theta_f: float) -> ExperimentMetrics:
    """Compare the measured run ``data`` (rigs.cosim.results array) with ``plan`` (and the plan's
    own result array ``plan_data``); ``tp`` the TrackingParams the FMU ran with."""
    mp = swing_metrics(plan_data, theta_f, tp.tau1_max, tp.tau2_max)
    mr = swing_metrics(data, theta_f, tp.tau1_max, tp.tau2_max)
    t = data["time"]
    rows = [tracking_law(float(tk), float(a), float(b), float(c), float(d), plan, tp)
            for tk, a, b, c, d in zip(t, data["theta1"], data["theta2"], data["dtheta1"],
                                      data["dtheta2"])]
    e1 = data["theta1"] - np.array([r.theta1_ref for r in rows])
    e2 = data["theta2"] - np.array([r.theta2_ref for r in rows])
    down = (t >= mp.t_downswing) & (t <= mp.t_impact)
    sat = np.array([r.saturated for r in rows], dtype=bool)
    end = reference(plan, float(t[-1]))
    from fmu_src.model.kinematics import pseudo_link
    theta_plan_end = pseudo_link(end.th1, end.th2, 0.0, 0.0, pm_model)[0]
    last = data[-1]
    finish = float(last["theta"] - theta_plan_end)
    return ExperimentMetrics(
        t_impact=mr.t_impact, t_impact_plan=mp.t_impact, vx_impact=mr.vx_impact,
        vx_impact_plan=mp.vx_impact, vx_error=mr.vx_impact / mp.vx_impact - 1.0,
        rms_err1=float(np.sqrt(np.mean(e1[down] ** 2))) if down.any() else math.nan,
        rms_err2=float(np.sqrt(np.mean(e2[down] ** 2))) if down.any() else math.nan,
        peak_err1=float(np.max(np.abs(e1[down]))) if down.any() else math.nan,
        peak_err2=float(np.max(np.abs(e2[down]))) if down.any() else math.nan,
        finish_err=finish, finish_err1=float(last["theta1"] - end.th1),
        finish_err2=float(last["theta2"] - end.th2),
        settled=bool(abs(finish) < SETTLE_TOL and abs(last["dtheta1"]) < SETTLE_SPEED
                     and abs(last["dtheta2"]) < SETTLE_SPEED),
        pd_share1=max(abs(r.tau1_pd) for r in rows) / tp.tau1_max,
        pd_share2=max(abs(r.tau2_pd) for r in rows) / tp.tau2_max,
        sat_share=float(np.mean(sat)), sat_share_down=float(np.mean(sat[down]))
        if down.any() else math.nan)


def format_metrics(m: ExperimentMetrics) -> str:
    """The experiment's table, aligned, with units."""
    rows = [
        ("time of impact (plan)", f"{m.t_impact:.4f} ({m.t_impact_plan:.4f})", "s"),
        ("horizontal head speed at impact (plan)",
         f"{m.vx_impact:.3f} ({m.vx_impact_plan:.3f})", "m/s"),
        ("  error to the plan", f"{100 * m.vx_error:+.2f}", "%"),
        ("downswing angle error RMS: shoulder, wrist", f"{m.rms_err1:.4f}, {m.rms_err2:.4f}",
         "rad"),
        ("downswing angle error peak: shoulder, wrist",
         f"{m.peak_err1:.4f}, {m.peak_err2:.4f}", "rad"),
        ("finish error: pseudo link (shoulder, wrist)",
         f"{m.finish_err:+.4f} ({m.finish_err1:+.4f}, {m.finish_err2:+.4f})", "rad"),
        (f"settled within {SETTLE_TOL} rad of the planned finish", str(m.settled), ""),
        ("peak PD torque / motor limit: shoulder, wrist",
         f"{100 * m.pd_share1:.1f}, {100 * m.pd_share2:.1f}", "%"),
        ("steps with a command clipped: run, downswing",
         f"{100 * m.sat_share:.1f}, {100 * m.sat_share_down:.1f}", "%"),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    return "\n".join(f"{a:<{w0}}  {b:>{w1}}  {c}" for a, b, c in rows)


@dataclass
class ExperimentReport:
    plan: object               # fmu_src.model.tracking.Plan
    plan_data: np.ndarray      # the plan's own run (rigs.cosim.results array)
    result: object             # rigs.cosim.master.CosimResult
    metrics: ExperimentMetrics | None
    robot: dict                # plant parameter overrides of the robot
    figures: list


def tracking_fmu_parameters(sc, plan_path, gains: dict | None = None) -> dict:
    """Tracking FMU parameters: its table's values (``gains`` on top), the model as
    ``model.<name>`` and the plan file."""
    tp = tracking_params(**(gains or {}))
    cp = dict(tp._asdict())
    cp.update({MODEL_PREFIX + k: v for k, v in sc.model._asdict().items()})
    cp["plan_file"] = str(Path(plan_path).resolve())
    return cp


def run_experiment(sc, fmus: dict, out_dir, *, mm: dict | None = None, gains=None,
                   plan_path=None, plant=None, mapping=None, plots=True, log=print,
                   should_stop=None, plant_params=None, realtime=False) -> ExperimentReport:
    """Plan, build the robot, co-simulate the tracking FMU against it, measure, draw.

    ``fmus``: :func:`build_fmus.build`'s dict; ``mm``: :func:`mismatch` (default: the
    issue's); ``gains``: tracking parameter overrides; ``plan_path``: use this plan file
    (its header must name the model it was made on; the scenario's model is used for the
    diagnostics); ``plant``/``mapping``: a vendor plant FMU and its SSP mapping (then the
    robot mismatch is the vendor's own and ``mm`` is not applied); ``plant_params``: the
    parameters of such a plant (e.g. the HIL stub's link settings) and ``realtime`` for
    hardware in the loop.
    """
    from rigs.cosim.master import cosimulate
    from rigs.plan.plan_file import make_plan, plan_from_result, read_plan, write_plan
    from rigs.plan.reference import simulate_sampled
    from rigs.plan.scenarios import plan as plan_scenario

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mm = mismatch() if mm is None else mm
    if plan_path is None:
        plan, plan_data = make_plan(sc, log)
        plan_path = write_plan(out / "plan.csv", plan)
    else:
        plan = read_plan(plan_path)
        plan_scenario(sc, log)
        plan_data = simulate_sampled(sc.pc, sc.model, sc.setup, h=sc.h, t_end=sc.t_end)
        if plan_from_result(plan_data).t != plan.t:
            log("experiment: the given plan's time grid differs from the scenario's run; "
                "the plan's own impact is taken from the scenario's run")
    robot = robot_overrides(sc.model, mm) if plant is None else {}
    pp = {**sc.model._asdict(), **robot} if plant is None else dict(plant_params or {})
    cp = tracking_fmu_parameters(sc, plan_path, gains)
    res = cosimulate(plant or fmus["plant"], fmus["tracking"], t_end=sc.t_end, h=sc.h,
                     plant_params=pp, controller_params=cp, mapping=mapping,
                     out_csv=out / "experiment.csv", should_stop=should_stop,
                     realtime=realtime)
    if len(res.data) < 2 or res.error:
        return ExperimentReport(plan, plan_data, res, None, robot, [])
    tp = tracking_params(**(gains or {}))
    m = experiment_metrics(res.data, plan, plan_data, tp, sc.model, sc.pc.theta_f)
    figs = experiment_figures(res.data, plan, out, tp, m) if plots else []
    return ExperimentReport(plan, plan_data, res, m, robot, figs)


def experiment_figures(data, plan, out_dir, tp, m) -> list[Path]:
    """Figs. 13-15: input torques, joint angles, joint speeds, reference against measured."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rigs.outputs.atomic import atomic_path

    t = data["time"]
    refs = [reference(plan, float(tk)) for tk in t]
    deg = 180.0 / math.pi
    figs = [
        ("fig13_input_torques", "Input torques (Fig. 13)", "torque [N·m]",
         [("τ1", [r.tau1_ff for r in refs], data["tau1"]),
          ("τ2", [r.tau2_ff for r in refs], data["tau2"])], "plan (feedforward)", "applied"),
        ("fig14_joint_angles", "Joint angles (Fig. 14)", "angle [deg]",
         [("θ1", [r.th1 * deg for r in refs], data["theta1"] * deg),
          ("θ2", [r.th2 * deg for r in refs], data["theta2"] * deg)], "reference",
         "measured"),
        ("fig15_joint_speeds", "Angular velocities (Fig. 15)", "speed [rad/s]",
         [("dθ1/dt", [r.dth1 for r in refs], data["dtheta1"]),
          ("dθ2/dt", [r.dth2 for r in refs], data["dtheta2"])], "reference", "measured"),
    ]
    paths = []
    for name, title, ylabel, curves, ref_label, meas_label in figs:
        fig, ax = plt.subplots(figsize=(7, 4))
        for i, (sym, ref, meas) in enumerate(curves):
            ax.plot(t, ref, color=f"C{i}", ls="--", lw=1.0, label=f"{sym} {ref_label}")
            ax.plot(t, meas, color=f"C{i}", lw=1.2, alpha=0.8, label=f"{sym} {meas_label}")
        if math.isfinite(m.t_impact_plan):
            ax.axvline(m.t_impact_plan, color="k", ls=":", lw=0.8, label="planned impact")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        p = Path(out_dir) / f"{name}.png"
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


# ------------------------------------------------------------------------------ CLI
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

    try:
        sc = _scenario(args)
        writable_dir(Path(args.out).parent, "--out")
    except (ParameterError, ValueError, TypeError, OutputError) as e:
        print(f"golfrig plan: {e}", file=sys.stderr)
        return 2
    plan, data = make_plan(sc)
    path = write_plan(args.out, plan)
    m = swing_metrics(data, sc.pc.theta_f, sc.model.tau1_max, sc.model.tau2_max)
    print(f"golfrig plan: {len(plan.t)} samples, impact at {m.t_impact:.4f} s with v_x = "
          f"{m.vx_impact:.3f} m/s, written to {path}")
    return 0 if sc.plan is None or sc.plan.converged else 1


def _mismatch_from_args(args) -> dict:
    if args.no_mismatch:
        base = dict(NO_MISMATCH)
    else:
        base = {}
    for name in ("mass_error", "inertia_error", "motor_lag", "encoder_counts"):
        v = getattr(args, name)
        if v is not None:
            base[name] = v
    if args.static_friction is not None:
        base["tau_s1"], base["tau_s2"] = args.static_friction
    if args.coulomb_friction is not None:
        base["tau_c1"], base["tau_c2"] = args.coulomb_friction
    try:
        return mismatch(**base)
    except ParameterError as e:
        option = {"tau_s1": "--static-friction", "tau_s2": "--static-friction",
                  "tau_c1": "--coulomb-friction", "tau_c2": "--coulomb-friction"}.get(
                      e.name, "--" + e.name.replace("_", "-"))
        raise ValueError(f"{option}: {e}") from None


def cmd_experiment(args) -> int:
    from rigs.outputs.atomic import (
        OutputBusy,
        OutputError,
        atomic_write_text,
        folder_lock,
        writable_dir,
    )

    try:
        sc = _scenario(args)
        mm = _mismatch_from_args(args)
        gains = _pairs(args.gain, TRACKING_TABLE, "--gain")
        tracking_params(**gains)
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
            fmus = build_fmus.build(out_dir=fmu_dir)
            emulator = None
            try:
                plant, stub = (None if args.plant == "golfrig" else args.plant), None
                if args.plant == "hil":
                    emulator, stub = _start_robot_emulator(args, sc, mm)
                    if emulator is None:
                        return 1
                    plant = fmus["hil_stub"]
                rep = run_experiment(sc, fmus, out, mm=mm, gains=gains, plan_path=args.plan,
                                     plant=plant, mapping=mapping, plots=not args.no_plots,
                                     plant_params=stub, realtime=args.plant == "hil")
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
            print(format_metrics(rep.metrics))
            atomic_write_text(out / "experiment.json", json.dumps(dict(
                metrics=rep.metrics.as_dict(), robot=rep.robot, mismatch=mm,
                gains=tracking_params(**gains)._asdict(),
                plan=sc.plan.to_json() if sc.plan is not None else {}), indent=2,
                default=float))
            print(f"results: {rep.result.csv}; plan: {out / 'plan.csv'}")
            for p in rep.figures:
                print(f"figure:  {p}")
    except OutputBusy as e:
        print(f"golfrig experiment: {e}", file=sys.stderr)
        return 2
    return 0


def _start_robot_emulator(args, sc, mm):
    """``golfrig hw-emulator`` for this run, emulating the mismatched robot (the club mass
    and inertia and the dry friction; the emulator has no motor lag or encoder model)."""
    from rigs.hil.loopback import start_emulator

    robot = robot_overrides(sc.model, mm)
    params = [(k, v) for k, v in {**sc.model._asdict(), **robot}.items()
              if k not in ("motor_lag", "encoder_counts")]
    if mm["motor_lag"] > 0 or mm["encoder_counts"] > 0:
        print("golfrig experiment: --plant hil: the robot emulator models the club and the "
              "friction; the motor lag and the encoders are the hardware's own")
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
        "robot that differs from the model, print the table and write experiment.csv, "
        "plan.csv, experiment.json and Figs. 13-15 to --out.",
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
