"""``golfrig swing --plan-style optimal``: the oracle's swing with headroom through the FMUs.

Direct optimal control, not the paper's energy law (:mod:`rigs.limits.optimal_style`):
the oracle is solved on the controller's model for the requested v_x with every limit
tightened by the :class:`rigs.limits.optimal_style.Headroom` the PD feedback uses and the
trajectory kept feasible for the robots of the scenario's uncertainty set
(:func:`rigs.limits.optimal_style.robust_robots`; ``--uncertainty none``: the model
alone), the optimum written as ``plan.csv`` (feedforward torques and the model's reference), swung
through the plant FMU and the tracking FMU (``GolfrigTracking.fmu``, feedforward + PD,
the path of ``golfrig experiment --plan``, with the PD at
:data:`rigs.limits.optimal_style.BANDWIDTH`) and judged by the requirements of ``golfrig
swing`` (:func:`rigs.verify.requirements.evaluate` with the run's
:func:`rigs.plan.scenarios.swing_spec`). The robot is ``--param``'s, the model
``--model-param``'s, as for the energy law. When IPOPT does not converge nothing is swung
(exit 1): there is no fallback to the energy law.

:func:`swing_optimal` is the library form (the benchmarks use it); :func:`cmd_optimal`
is the body ``golfrig swing`` runs for the style.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from fmu_src.model.tracking import format_plan
from rigs.cli.options import requirements_status
from rigs.cosim.interrupts import exit_code, signal_name
from rigs.cosim.master import cosimulate
from rigs.experiment.run import start_state, tracking_fmu_parameters, tuned_gains
from rigs.limits.optimal_style import BANDWIDTH, Headroom, optimal_plan, robust_robots
from rigs.limits.problem import Grid
from rigs.outputs.atomic import atomic_write_text
from rigs.plan.scenarios import swing_spec
from rigs.verify.metrics import format_table, swing_metrics
from rigs.verify.requirements import evaluate, failures, format_verdicts


@dataclass
class OptimalSwing:
    """One optimal-style swing: the plan (:class:`rigs.limits.optimal_style.OptimalPlan`),
    the co-simulation (None when the solve did not converge), its metrics, table and
    verdicts, and the seconds of the solve and of the co-simulation."""

    planned: object
    result: object = None
    metrics: object = None
    table: str = ""
    verdicts: list = field(default_factory=list)
    seconds: dict = field(default_factory=dict)

    @property
    def v_x(self) -> float:
        return float(self.metrics.vx_impact) if self.metrics is not None else float("nan")


def swing_optimal(sc, fmus: dict, out: Path, *, headroom: Headroom | None = None,
                  grid: Grid | None = None, should_stop=None, log=print,
                  planned=None, bandwidth: float = BANDWIDTH) -> OptimalSwing:
    """Solve, write ``out/plan.csv``, swing it through ``fmus`` (``plant``, ``tracking``)
    into ``out/swing.csv`` and judge it, for the scenario ``sc`` (planned mode: its v_x,
    theta_f, robot ``sc.pm``, model ``sc.model``, h, t_end). ``planned``: an
    :class:`rigs.limits.optimal_style.OptimalPlan` solved before (then no solve here);
    ``bandwidth`` [rad/s]: the PD's (the tuning rule on the model)."""
    out = Path(out)
    spec = swing_spec(sc)
    t0 = time.perf_counter()
    if planned is None:
        planned = optimal_plan(sc.model, v_x=sc.pc.v_x, theta_f=sc.pc.theta_f,
                               headroom=headroom or Headroom(), grid=grid or Grid(),
                               spec=spec, h=sc.h,
                               others=robust_robots(sc.model, sc.uncertainty), log=log)
    sw = OptimalSwing(planned, seconds={"solve": time.perf_counter() - t0})
    s = planned.summary()
    log(f"optimal plan: {s['status']}, {s['iterations']} iterations, {s['seconds']:.1f} s; "
        + (f"v_x at impact {planned.v_plan:.3f} m/s at {s['t_impact']:.3f} s, settled at "
           f"{s['t_settled']:.3f} s" if planned.converged else "IPOPT did not converge"))
    if planned.robust or planned.dropped:
        log("optimal plan: feasible for the model and "
            + (f"{len(planned.robust)} robots of the uncertainty set "
               f"({', '.join(planned.robust)})" if planned.robust else "no other robot")
            + (f"; not robust against {', '.join(planned.dropped)} (their torques bound a "
               f"swing below the request)" if planned.dropped else ""))
    if not planned.converged:
        return sw
    path = out / "plan.csv"
    atomic_write_text(path, format_plan(planned.plan))
    gains = {**tuned_gains(sc, bandwidth), "tau1_max": sc.model.tau1_max,
             "tau2_max": sc.model.tau2_max}
    t1 = time.perf_counter()
    res = cosimulate(fmus["plant"], fmus["tracking"], t_end=sc.t_end, h=sc.h,
                     plant_params={**sc.pm._asdict(), **start_state(sc.setup)},
                     controller_params=tracking_fmu_parameters(sc, path, gains),
                     out_csv=out / "swing.csv", should_stop=should_stop)
    sw.seconds["cosim"] = time.perf_counter() - t1
    sw.result = res
    if len(res.data) < 2:
        return sw
    sw.metrics = swing_metrics(res.data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max)
    sw.table = format_table(sw.metrics, sc.pc.theta_f, sc.pc.v_x,
                            (sc.pm.theta1_min, sc.pm.theta1_max))
    sw.verdicts = evaluate(res.data, sc.pc, sc.pm, spec)
    return sw


def check_optimal_options(args) -> None:
    """What the style cannot do, before any work (ValueError names the option)."""
    if args.plant != "golfrig":
        raise ValueError(f"--plan-style optimal: --plant {args.plant}: the optimal plan is "
                         f"swung on golfrig's own plant FMU only")
    if args.mode != "planned":
        raise ValueError("--plan-style optimal: needs --mode planned")
    if args.ssp or args.coupling != "gauss-seidel":
        raise ValueError("--plan-style optimal: no --ssp and the gauss-seidel coupling only")
    if args.fmi_version != 2:
        raise ValueError("--plan-style optimal: the tracking FMU is FMI 2.0 (--fmi-version 2)")


def cmd_optimal(args, sc, out: Path, fmu_dir: Path, mapping, stop) -> int:
    """``golfrig swing --plan-style optimal``'s body (under ``run_checked``'s lock)."""
    import build_fmus

    fmus = build_fmus.build(out_dir=fmu_dir, force=args.rebuild)
    print(f"golfrig swing: plan style 'optimal' (direct optimal control, not the paper's "
          f"energy law), v_x = {sc.pc.v_x} m/s, theta_f = {sc.pc.theta_f} rad, h = "
          f"{sc.h * 1e3:g} ms, t_end = {sc.t_end} s; solving the oracle with headroom, "
          f"robust against the uncertainty set (2-20 min)", flush=True)
    sw = swing_optimal(sc, fmus, out, should_stop=stop,
                       log=lambda msg: print(msg, flush=True))  # progress through a pipe
    meta = {"mode": sc.mode, "plan_style": "optimal", "optimal": sw.planned.summary(),
            "pd_bandwidth_rad_s": BANDWIDTH,
            "plant": sc.pm._asdict(), "model": sc.model._asdict()}
    if stop():  # SIGINT/SIGTERM: IPOPT or the co-simulation was interrupted
        name = signal_name(stop.signum)
        atomic_write_text(out / "metrics.json", json.dumps({**meta, "interrupted": name},
                                                           indent=2, default=float))
        print(f"golfrig swing: {name}: stopped", file=sys.stderr)
        return exit_code(stop.signum)
    if not sw.planned.converged:
        atomic_write_text(out / "metrics.json", json.dumps(meta, indent=2, default=float))
        print(f"golfrig swing: the optimal plan did not converge "
              f"({sw.planned.optimum.status}); nothing was swung", file=sys.stderr)
        return 1
    res = sw.result
    meta.update(metrics=sw.metrics.as_dict() if sw.metrics is not None else None,
                error=res.error, requirements=[v._asdict() for v in sw.verdicts],
                seconds=sw.seconds)
    atomic_write_text(out / "metrics.json", json.dumps(meta, indent=2, default=float))
    if sw.metrics is None or res.error:
        print(f"golfrig swing: the co-simulation failed: {res.error}", file=sys.stderr)
        return 1
    print()
    print(sw.table)
    print(f"optimal plan solve {sw.seconds['solve']:.1f} s, co-simulation "
          f"{sw.seconds['cosim']:.1f} s; plan: {out / 'plan.csv'}; results: {res.csv}")
    print()
    print("requirements (rigs.verify.requirements; N/A: the run cannot judge it):")
    print(format_verdicts(sw.verdicts))
    return requirements_status(failures(sw.verdicts))
