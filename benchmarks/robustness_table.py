"""Benchmark (not a test): planned swings on a robot the controller's model gets wrong
(issue 21, item 2: the head-speed loop, fix 11 of docs/model.md).

For each named robot and v_x the planner plans once on the controller's model (the
robot's defaults: what an identification would give), exactly as ``golfrig swing
--model-param`` does; the plan then swings plants that differ from the model in one
parameter each (the club's mass, centre of mass and inertia, the shoulder's friction),
through the built FMUs (``rigs.plan.scenarios.run_swing``, Gauss-Seidel, 1 ms), and each
swing is judged by :func:`rigs.verify.requirements.evaluate` (the verdicts ``golfrig
swing`` prints; exit 0 = all PASS). Prints one table per robot and speed: impact speed,
its error, the finish error at the end of the run, and the failed requirements; with
``--markdown`` also the light and heavy tables side by side, the form docs/model.md
carries (its "Robust plan selection" section), with the plan each was swung with.

``--compare`` adds the same table with the head-speed loop and the start push off
(``speed_loop = start_push = 0``: the law and planner as before issue 21), for the
before/after of docs/model.md.

``--plan-style optimal`` swings the robust optimal plan instead
(:func:`optimal_table`: ``golfrig swing --plan-style optimal``, solved once per robot and
speed on the model against the default uncertainty set, feedforward + PD).

``--oracle`` also asks the optimal-control oracle (:func:`rigs.limits.verdict.solve_summary`,
what ``golfrig limits --param ... --json`` prints; needs CasADi, ~60-95 s a row, one after
another) for each mismatched plant that misses the speed: its v_max with every
requirement, so a row below the asked speed is proven impossible for any plan
("infeasible") and a row above it is the law's or the plan's shortfall ("feasible").

Usage:
    python benchmarks/robustness_table.py                      # light and heavy, 27 m/s
    python benchmarks/robustness_table.py --markdown           # + docs/model.md's table
    python benchmarks/robustness_table.py --variant light --v-x 20 25 27 30
    python benchmarks/robustness_table.py --variant light --compare
    python benchmarks/robustness_table.py --variant light --gain omega=8
    python benchmarks/robustness_table.py --variant heavy --oracle   # + the proofs
    python benchmarks/robustness_table.py --plan-style optimal --markdown
    python benchmarks/robustness_table.py --plan-style optimal --variant heavy \
        --uncertainty m2=0.8:1.3 --uncertainty lc2=0.9:1.1 --bandwidth 40 60 100 150
    python benchmarks/robustness_table.py --plan-style optimal --member 3 --variant heavy
    python benchmarks/robustness_table.py --members 6 --oracle   # the family, the proofs
Progress (the planner's line) goes to stderr; the tables to stdout.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmu_src.model.params import plant_params  # noqa: E402
from rigs.plan.scenarios import paper_scenario, plan, run_swing  # noqa: E402

#: (row name, {parameter: factor on the robot's value}): issue 21's table
MISMATCHES = (
    ("none", {}),
    ("club mass m2 x1.1", {"m2": 1.1}),
    ("m2 x1.3", {"m2": 1.3}),
    ("m2 x0.8", {"m2": 0.8}),
    ("club centre of mass lc2 x1.1", {"lc2": 1.1}),
    ("club inertia I2 x1.2", {"I2": 1.2}),
    ("shoulder friction d1 x2", {"d1": 2.0}),
)
#: the family's seed (rigs.robots.family.draw_family) for --member and --members
FAMILY_SEED = 2026


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def robot_of(variant: str, member: int | None) -> tuple[str, dict, object]:
    """``(variant, base, model)``: the robot the table is about, ``--variant``'s defaults
    or (``member``) ``rigs.robots.family.draw_family``'s member of that index (seed 2026)
    with its base variant; ``base`` the parameters set on top of the variant's, ``model``
    the :class:`PlantParams` (what the controller's model is: the robot's own)."""
    base = {}
    if member is not None:
        from rigs.robots.family import draw_family

        base = dict(draw_family(member + 1, seed=FAMILY_SEED)[member])
        variant = base.pop("variant")
    return variant, base, plant_params(variant=variant, **base)


def mismatched(variant, v_x, base, model, factors, **kw):
    """The scenario of one row: the plant is the robot with ``factors`` applied, the
    controller's model keeps the robot's own values of those parameters."""
    plant = {**base, **{k: f * getattr(model, k) for k, f in factors.items()}}
    return plant, paper_scenario(v_x=v_x, variant=variant, plant=plant,
                                 model={k: getattr(model, k) for k in factors}, **kw)


def table(variant: str, v_x: float, fmus, *, loop: float = 1.0, gains=None,
          mismatches=MISMATCHES, member: int | None = None) -> tuple[list[dict], str]:
    """``(rows, the plan in words)``: one row per mismatch, the plan made once on the model
    and swung on each plant. ``member``: the robot is that family member (:func:`robot_of`)."""
    variant, base_params, model = robot_of(variant, member)
    gains = dict(gains or {}, **({} if loop >= 0.5 else {"speed_loop": 0.0, "start_push": 0.0}))
    base = plan(paper_scenario(v_x=v_x, variant=variant, gains=gains, plant=base_params),
                _log)
    rows = []
    for name, factors in mismatches:
        plant, sc = mismatched(variant, v_x, base_params, model, factors, gains=gains)
        sc.pc, sc.plan = base.pc, base.plan  # the plan of the model, kept as it is
        rep = run_swing(sc, fmus["plant"], fmus["controller"], None, plots=False, log=_log)
        m = rep.metrics
        failed = [v.name for v in rep.verdicts if not v.passed]
        rows.append(dict(name=name, variant=variant, plant=plant, vx=m.vx_impact,
                         err=100.0 * (m.vx_impact / v_x - 1.0),
                         finish=float(rep.result.data["theta"][-1]) - sc.pc.theta_f,
                         failed=failed))
    pc = base.pc
    return rows, (f"omega = {pc.omega:.4g}, K_v = {pc.K_v:.4g}, theta_top = "
                  f"{pc.theta_top:.4g}, theta_back = {pc.theta_back:.4g}, K_ef = "
                  f"{pc.K_ef:.4g}, E_margin = {pc.E_margin:.4f}")


def optimal_table(variant: str, v_x: float, fmus, *, mismatches=MISMATCHES,
                  out: Path | None = None, uncertainty=(), member: int | None = None,
                  bandwidths=None) -> tuple[list[dict], str]:
    """The same rows for the plan style ``optimal`` (``golfrig swing --plan-style
    optimal``): the robust optimal plan solved once on the model against the robots
    (:func:`rigs.limits.optimal_style.robust_robots`) of the uncertainty set
    (``uncertainty``: ``NAME=LO:HI`` items on top of the default set, as ``golfrig swing
    --uncertainty``), swung by feedforward + PD through the plant and tracking FMUs on
    each plant, at each PD bandwidth of ``bandwidths`` [rad/s] (default
    :data:`rigs.limits.optimal_style.BANDWIDTH`; more than one: a row per bandwidth).
    ``member``: the robot is ``rigs.robots.family.draw_family``'s member of that index
    (seed 2026) instead of the variant's defaults. ``out``: where the swings are written
    (default a temporary folder)."""
    import tempfile

    from rigs.cli.optimal_style import swing_optimal
    from rigs.limits.optimal_style import BANDWIDTH
    from rigs.robots.uncertainty import uncertainty_set

    variant, base, model = robot_of(variant, member)
    root = Path(out or tempfile.mkdtemp(prefix="golfrig-robust-optimal-"))
    sc0 = paper_scenario(v_x=v_x, variant=variant, plant=base, t_end=6.0)
    sc0.uncertainty = uncertainty_set(uncertainty, sc0.model)
    (root / "model").mkdir(parents=True, exist_ok=True)
    planned = swing_optimal(sc0, fmus, root / "model", log=_log).planned
    if not planned.converged:
        raise SystemExit(f"{variant} {v_x:g} m/s: the optimal plan did not converge")
    bandwidths = list(bandwidths or [BANDWIDTH])
    rows = []
    for bw in bandwidths:
        for name, factors in mismatches:
            plant, sc = mismatched(variant, v_x, base, model, factors, t_end=6.0)
            label = name if len(bandwidths) == 1 else f"{name} @ {bw:g} rad/s"
            d = root / "".join(c if c.isalnum() else "_" for c in label)
            d.mkdir(exist_ok=True)
            sw = swing_optimal(sc, fmus, d, planned=planned, log=lambda *_: None,
                               bandwidth=bw)
            rows.append(dict(name=label, variant=variant, plant=plant, vx=sw.v_x,
                             err=100.0 * (sw.v_x / v_x - 1.0),
                             finish=float(sw.metrics.theta_err),
                             failed=[v.name for v in sw.verdicts if not v.passed]))
    s = planned.summary()
    who = f"family member {member}" if member is not None else variant
    return rows, (f"{who}, plan style optimal, solved in {s['seconds']:.0f} s, robust "
                  f"against {', '.join(planned.robust) or 'no other robot'}"
                  + (f", not against {', '.join(planned.dropped)}" if planned.dropped else ""))


def oracle_rows(variant: str, v_x: float, rows, log=_log) -> None:
    """Add ``v_max`` [m/s] and ``binding`` (the oracle's optimum on the row's plant, the
    swing's requirements and finish) to each row of ``rows`` missing the speed by more
    than 0.5 % (None where the oracle did not converge)."""
    from rigs.limits.verdict import solve_summary
    from rigs.verify.requirements import DEFAULT_SPEC

    for r in rows:
        if abs(r["err"]) <= 0.5:
            continue
        variant = r.get("variant", variant)
        theta_f = paper_scenario(v_x=v_x, variant=variant, plant=r["plant"]).pc.theta_f
        log(f"oracle: {variant} {r['name']} ...")
        out = solve_summary(plant_params(variant=variant, **r["plant"]), theta_f=theta_f,
                            spec=DEFAULT_SPEC)
        r["v_max"], r["binding"] = out.get("v_max"), out.get("binding", [])
        r["oracle_s"] = out.get("seconds")


def print_table(variant, v_x, rows, loop, plan_text):
    law = "fixes 11, 12 on" if loop >= 0.5 else "speed_loop = start_push = 0, as before"
    who = variant if variant.startswith("family") else f"{variant} robot"
    print(f"\n{who}, v_x = {v_x:g} m/s, {law} (plan: {plan_text})")
    print(f"| {'plant vs model':30s} | impact v_x [m/s] | error | finish error [rad] | "
          f"failed requirements |")
    print(f"|{'-' * 32}|------------------|-------|--------------------|"
          f"---------------------|")
    for r in rows:
        print(f"| {r['name']:30s} | {r['vx']:16.3f} | {r['err']:+5.2f} % | "
              f"{r['finish']:+18.4f} | {', '.join(r['failed']) or 'none (exit 0)'} |")
    for r in rows:
        if "v_max" in r:
            v = r["v_max"]
            verdict = ("not decided" if v is None else
                       "infeasible: no plan can" if v < v_x * 0.995 else
                       "feasible: the law's or the plan's shortfall")
            print(f"oracle, {r['name']}: v_max = "
                  f"{'n/a' if v is None else f'{v:.3f}'} m/s, binding "
                  f"{', '.join(r['binding']) or '-'} ({r.get('oracle_s')} s): {verdict}")
    worst = max(abs(r["err"]) for r in rows)
    fin = max(abs(r["finish"]) for r in rows)
    ok = sum(not r["failed"] for r in rows)
    print(f"worst speed error {worst:.2f} %, worst finish error {fin:.4f} rad, "
          f"{ok}/{len(rows)} swings meet every requirement")


def markdown_table(v_x, by_variant) -> str:
    """The light and heavy tables side by side, as docs/model.md prints them:
    ``by_variant = {variant: (rows, the plan in words)}``."""
    names = list(by_variant)
    head = " | ".join(f"{n}: v_x, finish error | fails" for n in names)
    lines = [f"| plant vs model | {head} |", "|---|" + "---|---|" * len(names)]
    rows0 = by_variant[names[0]][0]
    for i, r0 in enumerate(rows0):
        cells = []
        for n in names:
            r = by_variant[n][0][i]
            cells.append(f"{r['vx']:.3f} ({r['err']:+.2f} %), {r['finish']:+.4f} | "
                         f"{', '.join(r['failed']) or '–'}")
        lines.append(f"| {r0['name']} | " + " | ".join(cells) + " |")
    for n in names:
        rows, plan_text = by_variant[n]
        ok = sum(not r["failed"] for r in rows)
        first = sum(abs(r["err"]) <= 1.0 and abs(r["finish"]) <= 0.05 for r in rows)
        lines.append(f"\n{n}, {v_x:g} m/s: worst speed error "
                     f"{max(abs(r['err']) for r in rows):.2f} %, worst finish error "
                     f"{max(abs(r['finish']) for r in rows):.4f} rad; {first}/{len(rows)} "
                     f"within 1 % and 0.05 rad, {ok}/{len(rows)} meet every requirement "
                     f"(plan: {plan_text})")
    return "\n".join(lines)


def first_swing(r) -> bool:
    """Issue 21's first-swing criterion, the robust planner's corner tolerances
    (:data:`rigs.plan.robust.CORNER_SPEED`, 1 % of the asked speed, and
    :data:`~rigs.plan.robust.CORNER_FINISH`, the finish within 0.05 rad)."""
    from rigs.plan.robust import CORNER_FINISH, CORNER_SPEED

    return abs(r["err"]) <= 100.0 * CORNER_SPEED and abs(r["finish"]) <= CORNER_FINISH


def family_summary(v_x, by_robot) -> str:
    """Per robot and over the family: rows meeting the first-swing criterion and every
    requirement (``by_robot = {label: (rows, plan text) or None}``, None: no plan)."""
    lines = [f"\nfamily summary, {v_x:g} m/s (first swing: within 1 % and 0.05 rad):"]
    first = every = n = whole = 0
    for label, got in by_robot.items():
        if got is None:
            lines.append(f"  {label}: no plan")
            continue
        rows = got[0]
        f, e = sum(map(first_swing, rows)), sum(not r["failed"] for r in rows)
        worst = max(rows, key=lambda r: abs(r["err"]))
        lines.append(f"  {label}: {f}/{len(rows)} first swing, {e}/{len(rows)} every "
                     f"requirement (worst {worst['name']} {worst['err']:+.2f} %)")
        first, every, n, whole = first + f, every + e, n + len(rows), whole + (f == len(rows))
    lines.append(f"  all: {first}/{n} rows first swing, {every}/{n} every requirement; "
                 f"{whole}/{len(by_robot)} robots with every row a first swing")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variant", choices=("light", "heavy", "both"), default="both")
    ap.add_argument("--v-x", type=float, nargs="+", default=[27.0])
    ap.add_argument("--compare", action="store_true",
                    help="also the tables with fixes 11 and 12 off (speed_loop = start_push = 0)")
    ap.add_argument("--markdown", action="store_true",
                    help="also print the variants side by side as docs/model.md's table")
    ap.add_argument("--oracle", action="store_true",
                    help="also the oracle's v_max on each plant that misses the speed "
                         "(CasADi, ~60-95 s a row)")
    ap.add_argument("--plan-style", choices=("free", "optimal"), default="free",
                    help="free: the energy law's robust plan (default); optimal: the robust "
                         "optimal plan swung by feedforward + PD (golfrig swing "
                         "--plan-style optimal; CasADi, 2-20 min a robot)")
    ap.add_argument("--uncertainty", action="append", default=[], metavar="NAME=LO:HI",
                    help="--plan-style optimal: the set its plan is robust against, as "
                         "golfrig swing --uncertainty (default: issue 21's set)")
    ap.add_argument("--member", type=int, default=None, metavar="K",
                    help="the robot is family member K (rigs.robots.family.draw_family, "
                         "seed 2026) instead of --variant's")
    ap.add_argument("--members", type=int, default=None, metavar="N",
                    help="the first N family members (seed 2026), one table each, then the "
                         "family's first-swing summary")
    ap.add_argument("--bandwidth", type=float, nargs="+", default=None, metavar="RAD_S",
                    help="--plan-style optimal: the PD bandwidths to swing the plan with "
                         "(default rigs.limits.optimal_style.BANDWIDTH, 150 rad/s)")
    ap.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                    help="a controller parameter the planner keeps (as golfrig swing --gain)")
    args = ap.parse_args(argv)
    gains = {k: float(v) for k, v in (g.split("=", 1) for g in args.gain)}
    import build_fmus

    fmus = build_fmus.build(out_dir=Path("build/fmus"))
    variants = ("light", "heavy") if args.variant == "both" else (args.variant,)
    robots = [(v, None) for v in variants]
    if args.members is not None:
        robots = [(f"family member {k}", k) for k in range(args.members)]
    elif args.member is not None:  # the member's own base: one table
        robots = [(f"family member {args.member}", args.member)]
    loops = (1.0, 0.0) if args.compare else (1.0,)
    t0 = time.perf_counter()
    for v_x in args.v_x:
        for loop in loops:
            by_robot = {}
            for label, member in robots:
                variant = label if member is None else "light"
                try:
                    rows, text = (optimal_table(variant, v_x, fmus,
                                                uncertainty=args.uncertainty, member=member,
                                                bandwidths=args.bandwidth)
                                  if args.plan_style == "optimal" else
                                  table(variant, v_x, fmus, loop=loop, gains=gains,
                                        member=member))
                except (SystemExit, ArithmeticError, ValueError) as e:  # said, not hidden
                    print(f"\n{label}, v_x = {v_x:g} m/s: no plan ({e})")
                    by_robot[label] = None
                    continue
                if args.oracle:
                    oracle_rows(variant, v_x, rows)
                print_table(label, v_x, rows, loop, text)
                by_robot[label] = (rows, text)
            if args.markdown:
                print(f"\nmarkdown ({'fixes 11, 12 on' if loop >= 0.5 else 'loop off'}):")
                print(markdown_table(v_x, {k: v for k, v in by_robot.items() if v}))
            if len(robots) > 1:
                print(family_summary(v_x, by_robot))
    _log(f"robustness_table: {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
