"""Benchmark (not a test): planned mode on the documented family of robots (issue 10).

For each robot of ``rigs.robots.family.draw_family(members, seed)`` and each requested v_x, the
offline planner (``--planner robust``, the default: :func:`rigs.plan.knob_search.plan_robust`,
the planner ``golfrig swing`` uses; ``--planner ladder``: :func:`rigs.plan.planner.plan_swing`,
the ladders with the robust selection on top; both on the sampled reference) finds the plan
parameters; the plan is then confirmed through the built FMUs (``rigs.cosim.master.cosimulate``
at a 1 ms macro step) and judged with :func:`rigs.verify.requirements.evaluate`, the one
mechanism that decides success. Prints

* the success rate per v_x: issue 10 item 2's requirements (speed 0.5 %, settled by 4 s
  and staying settled, torque limits, slew limits, stop peak <= 300 N.m), and all of them
  with the shoulder range (item 3);
* every failure with its reason (the verdict texts), the plan, the sampled runs it took,
  and the runs per plan over the sweep (mean, median, largest);
* the feasibility frontier per named variant (highest v_x meeting every requirement,
  shoulder range and tau1 smoothness included, by bisection on the sampled reference),
  with each scanned speed's figures and plan;
* torque smoothness in the downswing for light and heavy at 27 m/s through the FMUs
  (reversals, full +-limit reversals, total variation, peak slew; literal for contrast);
* the Fig. 10 figure: mean |E - E*|/E* over the first 0.5 s after impact;
* the share of robust plans (issue 21 item 1, :mod:`rigs.plan.robust`: the plan holds on
  every corner robot of the default uncertainty set), the corners that fail and the
  planning time per swing;
* with ``--oracle`` (issue 22): the oracle's v_max for every robot of the sweep
  (:func:`rigs.limits.verdict.solve_summary`, default grid) and its verdict on every swing
  (a passing swing called infeasible would be a contradiction, and is flagged); for every
  failing swing the oracle says "infeasible" (proven) or "planner shortfall", and a
  shortfall is tried again with the plan style ``optimal``
  (:func:`rigs.cli.optimal_style.swing_optimal`: the oracle with headroom, swung by
  feedforward + PD through the tracking FMU, judged by the same requirements). A table
  gives each failing swing's outcome: closed by the optimal style, proven infeasible, or
  a shortfall neither planner closes (with its numbers).

Usage:
    python benchmarks/family_sweep.py --fast            # 6 robots, 2 speeds, ~3 min
    python benchmarks/family_sweep.py --jobs 2          # 40 robots x 4 speeds (full),
                                                        # two processes: ~2.5 min
    python benchmarks/family_sweep.py --frontier-only --jobs 2 --frontier-scan 18 2
    python benchmarks/family_sweep.py --members 48 --seed 7 --no-frontier
    python benchmarks/family_sweep.py --fast --jobs 2 --no-frontier --oracle  # + ~10 min
Progress goes to stderr; the tables to stdout.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import build_fmus  # noqa: E402
from fmu_src.model.params import controller_params, plant_params, plant_setup  # noqa: E402
from fmu_src.model.signals import MODEL_PREFIX  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.plan.knob_search import plan_robust  # noqa: E402
from rigs.plan.planner import judge, plan_swing, speed_frontier  # noqa: E402
from rigs.robots.family import draw_family  # noqa: E402
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY  # noqa: E402
from rigs.verify.metrics import energy_tracking, torque_smoothness  # noqa: E402
from rigs.verify.requirements import DEFAULT_SPEC, SwingSpec, evaluate  # noqa: E402

THETA_F = controller_params().theta_f  # the finish every swing of the sweep is asked for

ITEM2 = ("speed", "finish", "torque_limits", "slew", "stop_peak")
ITEM3 = ("shoulder_range",)


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def fmu_swing(fmus, pc, pm, setup, t_end, h=1e-3):
    ctrl = dict(pc._asdict())
    ctrl.update({MODEL_PREFIX + k: v for k, v in pm._asdict().items()})
    plant = dict(pm._asdict())
    plant.update(setup._asdict())
    res = cosimulate(fmus["plant"], fmus["controller"], t_end=t_end, h=h,
                     plant_params=plant, controller_params=ctrl)
    return res.data, res.error


def one_swing(job):
    """Plan and judge one (robot, v_x): the unit of work of :func:`sweep` (a process each
    with ``--jobs``). Returns the row dict."""
    i, mem, v_x, fmus, spec, use_fmu, planner = job
    t0 = time.perf_counter()
    setup = plant_setup()
    pm = plant_params(**mem)
    pc = controller_params(v_x=v_x)
    if planner == "robust":
        found = plan_robust(pc, pm, setup, DEFAULT_UNCERTAINTY, spec=spec)
    else:
        found = plan_swing(pc, pm, setup, spec=spec)
    plan = found.plan
    pc = plan.apply(pc)
    if use_fmu:
        data, err = fmu_swing(fmus, pc, pm, setup, spec.settle_by + 0.5)
        verdicts = judge(data, pc, pm, spec)
        fig10 = energy_tracking(data)
    else:
        err, verdicts, fig10 = None, found.verdicts, plan.fig10
    bad = [v for v in verdicts if v.passed is False]
    return dict(member=i, base=mem["variant"], ratio=mem["l2"] / mem["l1"], v_x=v_x,
                plan=plan, verdicts=verdicts, error=err, runs=plan.runs,
                item2=not [v for v in bad if v.name in ITEM2],
                all=not [v for v in bad if v.name in ITEM2 + ITEM3],
                smooth=not [v for v in bad if v.name == "tau1_smoothness"],
                fig10=fig10,
                seconds=time.perf_counter() - t0)


def sweep(fmus, members, speeds, spec, use_fmu, jobs=1, planner="robust"):
    """Every (robot, v_x) through :func:`one_swing`, on ``jobs`` processes."""
    work = [(i, mem, v, fmus, spec, use_fmu, planner) for i, mem in enumerate(members)
            for v in speeds]
    rows, t0 = [], time.perf_counter()
    pool = multiprocessing.get_context("spawn").Pool(jobs) if jobs > 1 else None
    try:
        it = pool.imap_unordered(one_swing, work) if pool else map(one_swing, work)
        for r in it:
            rows.append(r)
            bad = [v.name for v in r["verdicts"] if v.passed is False]
            log(f"  [{len(rows)}/{len(work)}] robot {r['member']} ({r['base']}, l2/l1 = "
                f"{r['ratio']:.2f}) v_x = {r['v_x']:g}: "
                f"{'ok' if r['item2'] else 'FAIL'}{' ' + ','.join(bad) if bad else ''}"
                f"  ({r['seconds']:.0f} s; {time.perf_counter() - t0:.0f} s in all)")
    finally:
        if pool:
            pool.close()
            pool.join()
    rows.sort(key=lambda r: (r["member"], r["v_x"]))
    return rows


def _plan_text(plan):
    """One line of a :class:`rigs.plan.plan.Plan`'s knobs."""
    back = (f", controlled backswing theta_back = {plan.theta_back:g}"
            if plan.pre_posture_first >= 0.5 else "")
    back += ", controlled release" if plan.K_rel or plan.D_rel else ""
    back += ", controlled follow-through" if plan.post_posture_first >= 0.5 else ""
    return (f"omega = {plan.omega:g}, E_margin = {plan.E_margin:.4f}, dE_finish = "
            f"{plan.dE_finish:g}, K_ef = {plan.K_ef:g}{back}")


def print_table(rows, speeds, n_members, use_fmu=True):
    where = "through the FMUs, 1 ms" if use_fmu else "sampled reference, 1 ms"
    print(f"\nSuccess rate over {n_members} robots ({where}):")
    cols = ("item 2 (speed, finish, limits, slew, stop)", "+ shoulder range (item 3)",
            "tau1 smooth (<= 1 full rev., TV <= 800)")
    print(f"{'v_x [m/s]':>10}  " + "  ".join(f"{c:>{max(len(c), 16)}}" for c in cols))

    def cell(sel, key, width):
        a = sum(r[key] for r in sel)
        return f"{f'{a}/{len(sel)} = {100 * a / len(sel):5.1f} %':>{width}}"
    for v in (*speeds, None):
        sel = [r for r in rows if v is None or r["v_x"] == v]
        name = "all" if v is None else f"{v:g}"
        print(f"{name:>10}  " + "  ".join(cell(sel, k, max(len(c), 16))
                                         for k, c in zip(("item2", "all", "smooth"), cols)))
    print("\nFailures (robot, base, l2/l1, v_x: requirement: reason; the plan):")
    for r in rows:
        bad = [v for v in r["verdicts"] if v.passed is False]
        if not bad:
            continue
        for v in bad:
            print(f"  robot {r['member']:2d} {r['base']:5s} {r['ratio']:.2f} "
                  f"{r['v_x']:4g} m/s: {v.name}: {v.text}")
        print(f"      plan: {_plan_text(r['plan'])} ({r['runs']} planner runs)")
        if r["error"]:
            print(f"      co-simulation error: {r['error']}")
    names = {}
    for r in rows:
        for v in r["verdicts"]:
            if v.passed is False:
                names[v.name] = names.get(v.name, 0) + 1
    print("failed requirement counts (all swings):", names)
    ctrl = sum(r["plan"].pre_posture_first >= 0.5 for r in rows)
    follow = sum(r["plan"].post_posture_first >= 0.5 for r in rows)
    runs = sorted(r["runs"] for r in rows)
    print(f"plans with the controlled backswing (fixes 7-8): {ctrl}/{len(rows)}, with the "
          f"controlled follow-through (fix 9): {follow}/{len(rows)}; "
          f"planner time per swing {sum(r['seconds'] for r in rows) / len(rows):.1f} s "
          f"(mean, incl. the FMU run)")
    rob = [r for r in rows if r["plan"].robust is not None]
    if rob:
        n_rob = sum(r["plan"].robust for r in rob)
        print(f"robust plans (issue 21 item 1: every corner robot of the default uncertainty "
              f"set within 1 % and 0.05 rad, settled, in range): {n_rob}/{len(rob)}; "
              f"planning time per swing {sum(r['plan'].seconds for r in rob) / len(rob):.1f} s "
              f"(mean, sampled reference, robust search included)")
        worst = {}
        for r in rob:
            for corner in {f.split(": ")[0] for f in r["plan"].corner_failures}:
                worst[corner] = worst.get(corner, 0) + 1
        print("corner failures (plans failing each corner):", worst)
    print("\nFig. 10 (mean |E - E_f*|/E_f* over 0.5 s after impact, issue 10 item 7) of the "
          "swings meeting every requirement:")
    for v in (*speeds, None):
        f = sorted(r["fig10"] for r in rows if r["all"] and r["smooth"]
                   and (v is None or r["v_x"] == v))
        name = "all" if v is None else f"{v:g} m/s"
        if f:
            print(f"  {name:>8}: {sum(x <= 0.05 for x in f)}/{len(f)} at <= 5 %, median "
                  f"{100 * f[len(f) // 2]:.1f} %, max {100 * f[-1]:.1f} %")
    ok = [r["runs"] for r in rows if r["all"] and r["smooth"]]
    print(f"sampled runs per plan: mean {sum(runs) / len(runs):.0f}, median "
          f"{runs[len(runs) // 2]}, max {runs[-1]}; plans meeting every requirement: mean "
          f"{sum(ok) / len(ok) if ok else math.nan:.0f}")


def smoothness(fmus, spec):
    print("\nDownswing torque smoothness at 27 m/s (through the FMUs, 1 ms):")
    print(f"{'robot, mode':>16} {'tau1 rev.':>9} {'full':>5} {'TV [N.m]':>9} "
          f"{'peak slew [N.m/s]':>18} {'tau2 TV':>8} {'Fig.10 [%]':>10} {'verdicts':>9}")
    setup = plant_setup()
    for variant in ("light", "heavy"):
        pm = plant_params(variant=variant)
        for mode in ("planned", "literal"):
            pc = controller_params(v_x=27.0, mode=1.0 if mode == "planned" else 0.0)
            if mode == "planned":
                pc = plan_swing(pc, pm, setup, spec=spec).plan.apply(pc)
            data, _ = fmu_swing(fmus, pc, pm, setup, spec.settle_by + 0.5)
            s1 = torque_smoothness(data, pm.tau1_max, "tau1")
            s2 = torque_smoothness(data, pm.tau2_max, "tau2")
            sp = spec if mode == "planned" else SwingSpec(check_slew=False)
            bad = [v.name for v in evaluate(data, pc, pm, sp) if v.passed is False]
            print(f"{variant + ', ' + mode:>16} {s1['reversals']:>9d} "
                  f"{s1['full_reversals']:>5d} {s1['total_variation']:>9.0f} "
                  f"{s1['peak_slew']:>18.0f} {s2['total_variation']:>8.1f} "
                  f"{100 * energy_tracking(data):>10.1f} "
                  f"{'all pass' if not bad else ','.join(bad):>9}")


def _frontier_one(job):
    variant, spec, tol, lo, scan = job
    t0 = time.perf_counter()
    v, plan, scanned = speed_frontier(controller_params(), plant_params(variant=variant),
                                      plant_setup(), spec=spec, tol=tol, lo=lo, scan=scan)
    return variant, v, plan, scanned, time.perf_counter() - t0


def frontier(spec, tol, jobs=1, lo=15.0, scan=1.0):
    print("\nFeasibility frontier (highest v_x meeting every requirement incl. the shoulder"
          f" range and the tau1 smoothness; scan {lo:g}..30 m/s by {scan:g} m/s, then bisection;"
          " sampled reference):")
    work = [(variant, spec, tol, lo, scan) for variant in ("light", "heavy")]
    if jobs > 1:
        with multiprocessing.get_context("spawn").Pool(min(jobs, len(work))) as pool:
            results = pool.map(_frontier_one, work)
    else:
        results = [_frontier_one(w) for w in work]
    for variant, v, plan, scanned, sec in results:
        txt = (f"{v:.2f} m/s" + (" (the top of the scan: at least this)" if v >= 30.0 else "")
               if math.isfinite(v) else f"none in {lo:g}..30 m/s")
        print(f"  {variant:5s}: {txt}  [{sec:.0f} s]")
        if math.isfinite(v):
            print(f"      plan at the frontier: {_plan_text(plan.plan)}")
        for vx, p in scanned:
            by = {x.name: x for x in p.verdicts}
            rng, stop = by["shoulder_range"].value, by["stop_peak"].value
            ok = "pass" if p.plan.passed else "fails " + ", ".join(p.plan.failed)
            print(f"      {vx:6.2f} m/s: {ok}"
                  f"  [{by['speed'].text}; {by['finish'].text}; shoulder {rng[0]:.1f}.."
                  f"{rng[1]:.1f} deg; stop peak {stop:.0f} N.m; {by['tau1_smoothness'].text}; "
                  f"{_plan_text(p.plan)}]")


def _oracle_one(job):
    """The oracle's optimum of one robot (``(member index, overrides)``), as plain data."""
    from rigs.limits.verdict import solve_summary

    i, mem = job
    over = {k: v for k, v in mem.items() if k != "variant"}
    return i, solve_summary(plant_params(variant=mem["variant"], **over), theta_f=THETA_F)


def _optimal_one(job):
    """One shortfall swung again in the plan style ``optimal``: a row dict."""
    from rigs.cli.optimal_style import swing_optimal
    from rigs.plan.scenarios import paper_scenario

    i, mem, v_x, fmus, out = job
    over = {k: v for k, v in mem.items() if k != "variant"}
    sc = paper_scenario(v_x=v_x, variant=mem["variant"], plant=over, t_end=4.5)
    t0 = time.perf_counter()
    sw = swing_optimal(sc, fmus, Path(out), log=lambda _m: None)
    s = sw.planned.summary()
    bad = [v.name for v in sw.verdicts if v.passed is False]
    return dict(member=i, v_x=v_x, converged=sw.planned.converged, status=s["status"],
                v_plan=s["v_plan"], v_fmu=sw.v_x, failed=bad,
                passed=sw.planned.converged and bool(sw.verdicts) and not bad,
                margins={v.name: v.margin for v in sw.verdicts}, solve_s=s["seconds"],
                seconds=time.perf_counter() - t0)


def oracle_table(rows, members, fmus, jobs, tmp):
    """``--oracle``: every robot's v_max, the verdict on every swing, the optimal style on
    the shortfalls; prints the table and returns the outcome per failing swing."""
    from rigs.limits.verdict import judge

    t0 = time.perf_counter()
    pool = multiprocessing.get_context("spawn").Pool(jobs) if jobs > 1 else None
    try:
        mapper = pool.imap_unordered if pool else map
        summ = dict(mapper(_oracle_one, list(enumerate(members))))
        log(f"oracle: {len(summ)} robots solved ({time.perf_counter() - t0:.0f} s)")
        verdicts = {(r["member"], r["v_x"]): judge(summ[r["member"]], r["v_x"],
                                                   [v.name for v in r["verdicts"]
                                                    if v.passed is False]) for r in rows}
        short = [r for r in rows if not (r["all"] and r["smooth"])
                 and verdicts[(r["member"], r["v_x"])]["feasible"]]
        work = [(r["member"], members[r["member"]], r["v_x"], fmus,
                 str(Path(tmp) / f"optimal_{r['member']}_{r['v_x']:g}")) for r in short]
        t1 = time.perf_counter()
        opt = {(o["member"], o["v_x"]): o for o in mapper(_optimal_one, work)}
        log(f"optimal style: {len(opt)} shortfalls swung ({time.perf_counter() - t1:.0f} s)")
    finally:
        if pool:
            pool.close()
            pool.join()
    print("\nThe oracle (issue 22; default grid) on every robot of the sweep:")
    print(f"{'robot':>5} {'base':>5} {'v_max [m/s]':>11} {'IPOPT':>22} {'iter':>5} "
          f"{'[s]':>5}  binding")
    for i in sorted(summ):
        s = summ[i]
        v = f"{s['v_max']:.3f}" if s["v_max"] is not None else "--"
        print(f"{i:>5} {members[i]['variant']:>5} {v:>11} {s['status']:>22} "
              f"{s['iterations']:>5} {s['seconds']:>5.0f}  {', '.join(s['binding'])}")
    contra = [r for r in rows if r["all"] and r["smooth"]
              and verdicts[(r["member"], r["v_x"])]["feasible"] is False]
    print(f"passing swings the oracle calls infeasible (a contradiction): {len(contra)}"
          + "".join(f"\n  robot {r['member']} at {r['v_x']:g} m/s" for r in contra))
    print("\nFailing swings (energy law) and what became of them:")
    print(f"{'robot':>5} {'base':>5} {'v_x':>5}  {'energy law fails':<24} {'oracle':<44} "
          f"outcome")
    outcome = {}
    for r in rows:
        if r["all"] and r["smooth"]:
            continue
        key = (r["member"], r["v_x"])
        vd = verdicts[key]
        bad = ",".join(v.name for v in r["verdicts"] if v.passed is False)
        if vd["feasible"] is False:
            out = f"proven infeasible (v_max {vd['v_max']:.2f} < {r['v_x']:g} m/s)"
        elif vd["feasible"] is None:
            out = "unexplained: the oracle did not converge"
        else:
            o = opt[key]
            if o["passed"]:
                out = (f"closed by the optimal style: {o['v_fmu']:.3f} m/s through the FMUs, "
                       f"every requirement (solve {o['solve_s']:.0f} s)")
            elif not o["converged"]:
                out = f"shortfall not closed: the optimal style did not converge ({o['status']})"
            else:
                out = (f"shortfall not closed: optimal style {o['v_fmu']:.3f} m/s (plan "
                       f"{o['v_plan']:.3f}) fails {', '.join(o['failed'])}")
        outcome[key] = out
        print(f"{r['member']:>5} {r['base']:>5} {r['v_x']:>5g}  {bad:<24} {vd['text']:<44} "
              f"{out}")
        if key in opt and opt[key]["margins"]:
            m = opt[key]["margins"]
            print("      optimal style margins: " + ", ".join(
                f"{k} {v:.4g}" for k, v in m.items() if v is not None))
    n_fail = len(outcome)
    n_closed = sum(o.startswith("closed") for o in outcome.values())
    n_inf = sum(o.startswith("proven") for o in outcome.values())
    print(f"{len(rows) - n_fail} passing swings; of {n_fail} failing: {n_closed} closed by the "
          f"optimal style, {n_inf} proven infeasible, {n_fail - n_closed - n_inf} not closed "
          f"(oracle and optimal style {time.perf_counter() - t0:.0f} s)")
    return outcome


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=40, help="robots drawn (default 40)")
    ap.add_argument("--seed", type=int, default=2026, help="family seed (default 2026)")
    ap.add_argument("--speeds", type=float, nargs="+", default=[20.0, 25.0, 27.0, 30.0])
    ap.add_argument("--fast", action="store_true", help="6 robots at 20 and 27 m/s")
    ap.add_argument("--no-fmu", action="store_true",
                    help="judge the sampled reference instead of the FMUs (equal to "
                         "round-off; faster)")
    ap.add_argument("--no-frontier", action="store_true")
    ap.add_argument("--frontier-only", action="store_true", help="only the frontier")
    ap.add_argument("--frontier-tol", type=float, default=0.25, help="m/s")
    ap.add_argument("--frontier-scan", type=float, nargs=2, default=[15.0, 1.0],
                    metavar=("LO", "STEP"), help="frontier scan from LO to 30 m/s by STEP "
                    "(default 15 1)")
    ap.add_argument("--planner", choices=("robust", "ladder"), default="robust",
                    help="robust: the knob search golfrig swing uses (default); ladder: "
                    "plan_swing's ladders with the robust selection on top")
    ap.add_argument("--jobs", type=int, default=1,
                    help="processes for the sweep (default 1; 2 uses both cores of CI)")
    ap.add_argument("--oracle", action="store_true",
                    help="ask the optimal-control oracle about every robot (v_max, the "
                    "verdict on each swing) and swing each planner shortfall again in the "
                    "plan style 'optimal' (issue 22; ~1-2 min per robot and shortfall)")
    args = ap.parse_args(argv)
    if args.fast:
        args.members, args.speeds = 6, [20.0, 27.0]
    spec = DEFAULT_SPEC
    t0 = time.perf_counter()
    if args.frontier_only:
        frontier(spec, args.frontier_tol, args.jobs, *args.frontier_scan)
        return 0
    with tempfile.TemporaryDirectory(prefix="golfrig-family-") as tmp:
        fmus = build_fmus.build(Path(tmp))
        members = draw_family(args.members, seed=args.seed)
        log(f"family: {len(members)} robots, seed {args.seed}; speeds {args.speeds}")
        log(f"planner: {args.planner}")
        rows = sweep(fmus, members, args.speeds, spec, not args.no_fmu, jobs=args.jobs,
                     planner=args.planner)
        print_table(rows, args.speeds, len(members), not args.no_fmu)
        smoothness(fmus, spec)
        if args.oracle:
            oracle_table(rows, members, fmus, args.jobs, tmp)
    if not args.no_frontier:
        frontier(spec, args.frontier_tol, args.jobs, *args.frontier_scan)
    print(f"\nwall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
