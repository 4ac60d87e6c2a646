"""The paper's experiment (IV-B, Figs. 12-15): the offline plan as feedforward + PD on a robot
that is not the model.

Steps of :func:`run_experiment`:

1. plan on the controller's model (:func:`rigs.plan.plan_file.make_plan`, keeping the torque
   reserve :data:`DEFAULT_RESERVE` of each motor for the PD; or read a given plan file) and
   write it as ``plan.csv``;
2. make the "real" robot: the model with the mismatch of
   :data:`rigs.robots.mismatch.MISMATCH_TABLE` (club mass and inertia errors, dry friction,
   motor lag, encoders, sensor and command delay, estimated speeds, torque-constant errors;
   :func:`rigs.robots.mismatch.robot_overrides`);
3. send the plan shifted by the robot's known latencies
   (:func:`rigs.experiment.latency.compensate_latency`) and co-simulate the plant FMU (or
   a vendor plant through its mapping) against the tracking FMU (``GolfrigTracking.fmu``)
   reading that plan (``experiment.csv``);
4. learn over trial swings (:func:`learned_trials`, ``learn`` of them at most): the robot
   identified from the plan's swing and the plan's final push re-planned on it
   (:mod:`rigs.experiment.replan`), then the feedforward learned from each trial's PD
   effort (:mod:`rigs.experiment.ilc`), until a trial is within :data:`LEARN_TARGET` of
   the plan's speed; the trial closest to it is reported;
5. measure against the plan (:func:`experiment_metrics`) and draw Figs. 12-15
   (:mod:`rigs.experiment.figures`: the block diagram of the run's wiring; input torques,
   joint angles, joint speeds, reference against measured, with the run's numbers).

CLI: ``golfrig plan`` and ``golfrig experiment`` (:mod:`rigs.cli.experiment`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from fmu_src.model.kinematics import pseudo_link
from fmu_src.model.params import tracking_params
from fmu_src.model.signals import MODEL_PREFIX
from fmu_src.model.tracking import ZETA, pd_gains, reference, tracking_law
from rigs.cosim.master import cosimulate
from rigs.cosim.results import write_csv
from rigs.experiment.figures import experiment_figures
from rigs.experiment.ilc import LEAD, LEARN_AFTER_IMPACT, learn_step, trial_record
from rigs.experiment.latency import compensate_latency, robot_latency
from rigs.experiment.replan import final_push, identify_robot
from rigs.plan.learn import impact_vx
from rigs.plan.plan_file import header_value, write_plan
from rigs.robots.mismatch import mismatch, robot_overrides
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
    pd_sat_down1: float        # 1, share of the downswing's steps with the shoulder clipped
    pd_sat_down2: float        # 1, same for the wrist (its PD cannot act fully there)
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


SETTLE_TOL = 0.05    # rad, the finish tolerance of the acceptance
SETTLE_SPEED = 0.05  # rad/s, as rigs.verify.metrics.settle_time
#: the experiment's torque reserve for the PD (shoulder, wrist): the share of each motor's
#: limit the plan's feedforward leaves free (rigs.plan.plan_file.RESERVE_TABLE). The shoulder's
#: is bounded by the heavy club: its 27 m/s plan needs ~90 % of tau1_max (0.15 plans 26.5
#: m/s, 0.2 25.6 m/s); the wrist's 0.3 still plans 27.03 m/s
DEFAULT_RESERVE = (0.1, 0.3)
#: rad/s, the PD bandwidth of the experiment's tuning rule (fmu_src.model.tracking.pd_gains):
#: stiffer than the table's 30 rad/s, as the heavy club's model error needs (with the
#: reserve 0.2/0.4 it falls 1.1 % short of its plan at 30 rad/s, 0.8 % at 40); with the
#: robot's latencies (2 x 1 ms delay, 2 ms lag, 2 ms speed estimate, h/2) omega * latency
#: is still 0.26 rad
EXPERIMENT_BANDWIDTH = 40.0
#: learning trials before the reported swing (:func:`learned_trials`): the first re-plans
#: the final push on the robot identified from the plan's swing, the others learn the
#: feedforward (rigs.experiment.ilc); each trial is one co-simulation (~0.6 s)
DEFAULT_LEARN_TRIALS = 3
#: the learning stops at the first trial this close [1] to the plan's hitting speed (the
#: target of the run-to-run learning of rigs.plan.learn, issue 21: 0.5 %)
LEARN_TARGET = 5e-3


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
    sat1 = np.array([abs(r.tau1_ff + r.tau1_pd) > tp.tau1_max for r in rows], dtype=bool)
    sat2 = np.array([abs(r.tau2_ff + r.tau2_pd) > tp.tau2_max for r in rows], dtype=bool)
    end = reference(plan, float(t[-1]))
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
        if down.any() else math.nan,
        pd_sat_down1=float(np.mean(sat1[down])) if down.any() else math.nan,
        pd_sat_down2=float(np.mean(sat2[down])) if down.any() else math.nan)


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
        ("downswing with the PD saturated: shoulder, wrist",
         f"{100 * m.pd_sat_down1:.1f}, {100 * m.pd_sat_down2:.1f}", "%"),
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
    gains: dict = field(default_factory=dict)  # the TrackingParams the FMU ran with
    trials: list = field(default_factory=list)  # rigs.experiment.ilc.Trial, one per swing


def planned_on(plan, sc):
    """``(controller params, model)`` a plan file's header says it was made with (its
    ``controller.*`` and ``model.*`` keys, e.g. the limits a torque reserve reduced) on top
    of ``sc``'s: the plan's own run is that swing."""
    head = {k: v for k, v, _ in plan.header}

    def pick(prefix, nt):
        return nt._replace(**{k: float(head[prefix + k]) for k in nt._fields
                              if prefix + k in head})
    return pick("controller.", sc.pc), pick(MODEL_PREFIX, sc.model)


def start_state(setup) -> dict:
    """The plant FMU's start-state parameters of a PlantSetup (the address posture and the
    push): the same start for the plan, the robot and every controller compared."""
    return {k: getattr(setup, k) for k in ("theta1_0", "theta2_0", "dtheta1_0", "dtheta2_0")}


def tuned_gains(sc, bandwidth: float = EXPERIMENT_BANDWIDTH) -> dict:
    """The PD gains of the tuning rule (:func:`fmu_src.model.tracking.pd_gains`:
    ``bandwidth`` [rad/s], critically damped, at the finish wrist angle ``theta2_post``) on
    the scenario's model, rounded to 4 digits as :data:`fmu_src.model.params.TRACKING_TABLE`'s
    defaults are (at ``BANDWIDTH`` = 30 rad/s and the light club they are those defaults;
    the heavy club's inertias are 1.3 and 3.8 times the light one's, and the light gains
    would halve the wrist's bandwidth)."""
    g = pd_gains(sc.pc.theta2_post, sc.model, bandwidth, ZETA)
    return {k: float(f"{v:.4g}") for k, v in zip(("Kp1", "Kd1", "Kp2", "Kd2"), g)}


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
                   should_stop=None, plant_params=None, realtime=False,
                   reserve=DEFAULT_RESERVE, compensate=True,
                   learn: int = DEFAULT_LEARN_TRIALS) -> ExperimentReport:
    """Plan, build the robot, co-simulate the tracking FMU against it, learn, measure, draw.

    ``fmus``: :func:`build_fmus.build`'s dict; ``mm``: :func:`mismatch` (default: the
    issue's); ``gains``: tracking parameter overrides on top of :func:`tuned_gains`;
    ``plan_path``: use this plan file (its header must name the model it was made on; the
    scenario's model is used for the diagnostics); ``plant``/``mapping``: a vendor plant
    FMU and its SSP mapping (then the robot mismatch is the vendor's own and ``mm`` is not
    applied); ``plant_params``: the parameters of such a plant (e.g. the HIL stub's link
    settings) and ``realtime`` for hardware in the loop; ``reserve``: the plan's torque
    reserve (shoulder, wrist) for the PD (:func:`rigs.plan.plan_file.make_plan`; a given
    plan has its own); ``compensate``: on golfrig's plant, send the plan shifted by the
    robot's known latencies (:func:`rigs.experiment.latency.compensate_latency`, written as
    ``plan_sent.csv``; the metrics judge the run against it, the speed against the plan);
    ``learn``: learning trials before the reported swing (:func:`learned_trials`: the
    robot identified from the first and the plan's final push re-planned on it, then
    iterative learning of the feedforward); 0 reports the first swing.
    """
    from rigs.plan.plan_file import make_plan, plan_from_result, read_plan
    from rigs.plan.reference import simulate_sampled
    from rigs.plan.scenarios import plan as plan_scenario

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mm = mismatch() if mm is None else mm
    gains = {**tuned_gains(sc), **(gains or {})}
    if plan_path is None:
        plan, plan_data = make_plan(sc, log, reserve)
        plan_path = write_plan(out / "plan.csv", plan)
    else:
        plan = read_plan(plan_path)
        plan_scenario(sc, log)
        pc, model = planned_on(plan, sc)
        plan_data = simulate_sampled(pc, model, sc.setup, h=sc.h, t_end=sc.t_end)
        if plan_from_result(plan_data).t != plan.t:
            log("experiment: the given plan's time grid differs from the scenario's run; "
                "the plan's own impact is taken from the scenario's run")
    robot = robot_overrides(sc.model, mm) if plant is None else {}
    latency = robot_latency(robot, sc.h) if compensate and plant is None else (0.0, 0.0, 0.0)
    # golfrig's robot starts where the plan starts (the scenario's start state)
    pp = ({**sc.model._asdict(), **robot, **start_state(sc.setup)} if plant is None
          else dict(plant_params or {}))
    tp = tracking_params(**gains)

    def trial(sent):
        """One swing of the robot with the sent plan ``sent`` (a CosimResult)."""
        path = plan_path if sent is plan else write_plan(out / "plan_sent.csv", sent)
        return cosimulate(plant or fmus["plant"], fmus["tracking"], t_end=sc.t_end, h=sc.h,
                          plant_params=pp,
                          controller_params=tracking_fmu_parameters(sc, path, gains),
                          mapping=mapping, out_csv=out / "experiment.csv",
                          should_stop=should_stop, realtime=realtime)

    sent = compensate_latency(plan, sc.h, *latency)
    res = trial(sent)
    if len(res.data) < 2 or res.error:
        return ExperimentReport(plan, plan_data, res, None, robot, [], gains)
    mp = swing_metrics(plan_data, sc.pc.theta_f, tp.tau1_max, tp.tau2_max)
    trials = []
    if learn > 0:
        res, sent, trials = learned_trials(
            trial, res, plan, sent, sc, tp, mp, learn, latency, robot, log,
            reserve1=float(header_value(plan, "plan.torque_reserve1", 0.0)))
        if len(res.data) < 2 or res.error:
            return ExperimentReport(sent, plan_data, res, None, robot, [], gains,
                                    trials=trials)
    m = experiment_metrics(res.data, sent, plan_data, tp, sc.model, sc.pc.theta_f)
    used = plan_path if sent is plan else out / "plan_sent.csv"
    figs = experiment_figures(res, sent, out, m, trials, plan_file=used) if plots else []
    return ExperimentReport(sent, plan_data, res, m, robot, figs, tp._asdict(), trials=trials)


def learned_trials(trial, res, plan, sent, sc, tp, mp, learn, latency, robot, log,
                   reserve1=0.0):
    """Up to ``learn`` more trials after the first (``res``, with ``sent``), until a trial's
    hitting speed is within :data:`LEARN_TARGET` of the plan's: after the first, the
    robot is identified from it (:func:`rigs.experiment.replan.identify_robot`) and, when
    the plan ends in a shoulder bang, its final push is re-planned on the identified robot
    (:func:`rigs.experiment.replan.final_push`) and sent; every other trial learns the
    feedforward from the last (:func:`rigs.experiment.ilc.learn_step`, its lead the loop's
    latency: the command delay, the motor lag, the sensor delay and the speed estimate's
    lag; :data:`rigs.experiment.ilc.LEAD` without latencies). The trial closest to the
    plan's speed is the reported swing (a learning trial may overshoot: the operator keeps
    the best feedforward; its CSV and sent plan are written back). Returns its
    ``(result, sent plan)`` and every ``Trial``."""
    h = sc.h
    t_learn = mp.t_impact + LEARN_AFTER_IMPACT
    lead = latency[0] + latency[2] or LEAD  # the loop's latency: command + lag + sensing
    vx = impact_vx(res.data)
    trials = [trial_record(1, res.data, sent, tp, mp.t_impact, vx, "the plan as sent")]
    log(f"experiment: trial 1: v_x = {vx:.3f} m/s")
    pushed = False
    best = (abs(vx / mp.vx_impact - 1.0), res, sent, 1)
    for j in range(2, learn + 2):
        note = "feedforward learned from the last trial"
        if abs(vx / mp.vx_impact - 1.0) <= LEARN_TARGET:
            break  # the last trial met the target
        if not pushed:
            pushed = True
            p_id, _ = identify_robot(res.data, sc.model,
                                     round(robot.get("sensor_delay", 0.0) / h),
                                     round(robot.get("command_delay", 0.0) / h),
                                     robot.get("motor_lag", 0.0),
                                     t_until=mp.t_impact + 0.05)
            new = final_push(plan, p_id, sc.model, reserve1, mp.vx_impact, h)
            if new is not plan:
                t_s = header_value(new, "plan.final_push_from")
                note = (f"final push from {t_s:.3f} s re-planned on the identified robot "
                        f"(predicted v_x {header_value(new, 'plan.final_push_vx'):.3f} m/s)")
                sent = compensate_latency(new, h, *latency)
            else:
                sent = learn_step(sent, res.data, tp, t_learn, lead=lead)
        else:
            sent = learn_step(sent, res.data, tp, t_learn, lead=lead)
        res = trial(sent)
        if len(res.data) < 2 or res.error:
            break
        vx = impact_vx(res.data)
        trials.append(trial_record(j, res.data, sent, tp, mp.t_impact, vx, note))
        log(f"experiment: trial {j}: v_x = {vx:.3f} m/s ({note})")
        if abs(vx / mp.vx_impact - 1.0) < best[0]:
            best = (abs(vx / mp.vx_impact - 1.0), res, sent, j)
    _, res_b, sent_b, j_b = best
    if res_b is not res:  # the best trial is the reported swing: its files back in place
        log(f"experiment: trial {j_b} came closest to the plan's speed: reported")
        res_b.csv = write_csv(res_b.csv or res.csv, res_b.data, res_b.meta)
        write_plan(Path(res_b.csv).parent / "plan_sent.csv", sent_b)
    trials = [replace(t, reported=t.index == j_b) for t in trials]
    return res_b, sent_b, trials
