"""``golfrig limits``: the best swing the robot can do, by trajectory optimisation (issue 22).

The plant options are ``golfrig swing``'s (``--variant``, ``--param NAME=VALUE``, ``--v-x``,
``--theta-f``); the oracle is :mod:`rigs.limits`. Exit status: 0 the requested v_x is
feasible; 3 it is infeasible (proven: a converged optimum below the request); 1 IPOPT did
not converge (``feasible`` is null); 2 bad usage or input (one line naming the option).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys

from fmu_src.model.params import BY_NAME, ParameterError, plant_params
from rigs.cli.options import plant_param_parser
from rigs.outputs.atomic import (
    OutputBusy,
    OutputError,
    folder_lock,
    writable_dir,
    writable_file,
)

EXIT_INFEASIBLE = 3
EXIT_NOT_CONVERGED = 1

def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= v <= 2000:
        raise argparse.ArgumentTypeError(f"{v} is outside the allowed range [1, 2000]")
    return v


def _inputs(args):
    """Validated ``(plant, v_x, theta_f, grid)``; raises ParameterError/ValueError."""
    from rigs.limits.problem import Grid

    p = plant_params(variant=args.variant, **dict(args.param or []))
    v_x = BY_NAME["v_x"].check(args.v_x if args.v_x is not None else BY_NAME["v_x"].default)
    theta_f = BY_NAME["theta_f"].check(args.theta_f if args.theta_f is not None
                                       else BY_NAME["theta_f"].default)
    n_post = 0 if args.pre_impact else args.n_post
    grid = Grid(n_pre=args.n_pre, n_post=n_post, substeps=args.substeps,
                max_iter=args.max_iter)
    return p, v_x, theta_f, grid


def cmd_limits(args) -> int:
    try:
        p, v_x, theta_f, grid = _inputs(args)
        out = writable_dir(args.out, "--out") if args.out else None
        if args.plan_out:
            if args.pre_impact:
                raise ValueError("--plan-out: a plan needs the finish; drop --pre-impact")
            writable_file(args.plan_out, "--plan-out")
        import casadi  # noqa: F401  (the `limits` extra)
    except (ParameterError, ValueError, OutputError) as e:
        print(f"golfrig limits: {e}", file=sys.stderr)
        return 2
    except ImportError:
        print("golfrig limits: needs CasADi: pip install 'golfrig[limits]'", file=sys.stderr)
        return 2
    with contextlib.ExitStack() as stack:
        if out is not None:  # one run at a time per folder, checked before any work
            try:
                stack.enter_context(folder_lock(out, "--out"))
            except OutputBusy as e:
                print(f"golfrig limits: {e}", file=sys.stderr)
                return 2
        ans = _solve(args, p, v_x, theta_f, grid, out)
    if ans["feasible"] is None:
        return EXIT_NOT_CONVERGED
    return 0 if ans["feasible"] else EXIT_INFEASIBLE


def _solve(args, p, v_x, theta_f, grid, out) -> dict:
    """Solve, check, print and (``out``) write; return the answer (rigs.limits.report)."""
    from rigs.limits.problem import SwingProblem, two_link
    from rigs.limits.replay import defects, replay
    from rigs.limits.report import (
        answer,
        smoothness,
        text_lines,
        witness_summary,
        write_outputs,
    )
    from rigs.verify.requirements import DEFAULT_SPEC

    spec = DEFAULT_SPEC
    problem = SwingProblem(two_link(p, spec), theta_f=theta_f, grid=grid, spec=spec)
    opt = problem.solve()
    ans = answer(opt, v_requested=v_x, speed_rel=spec.speed_rel,
                 replay_v_x=replay(opt, p)[1], defect=defects(opt, problem),
                 smooth=smoothness(opt, p, spec), grid=grid, variant=args.variant,
                 params=dict(args.param or []))
    witness = None
    if args.witness and ans["feasible"]:
        witness = problem.solve(v_target=v_x)  # from the first guess: see docs/limits.md
        ans["witness"] = witness_summary(witness, replay(witness, p)[1])
    if out is not None:
        write_outputs(out, opt, p, ans, spec.stop_limit(p), plots=not args.no_plots,
                      witness=witness)
    plan_path = _plan_out(args, opt, p)
    if plan_path is not None:
        ans["plan_out"] = str(plan_path)
    plan_note = ("" if plan_path is None else f"wrote the optimal swing as a plan file: "
                 f"{plan_path} (swing it: golfrig experiment --plan {plan_path})")
    if args.json:
        print(json.dumps(ans))
        return ans
    print("\n".join(text_lines(ans) + ([plan_note] if plan_note else [])))
    if out is not None:
        names = ["limits.csv", "limits.json"] + ([] if args.no_plots else ["limits.png"])
        names += ["witness.csv"] if witness is not None and witness.converged else []
        print("wrote " + ", ".join(str(out / n) for n in names))
    return ans


def _plan_out(args, opt, p):
    """``--plan-out FILE``: the converged optimum written as a plan file
    (:mod:`rigs.limits.plan_out`); its path, or None."""
    if not args.plan_out:
        return None
    if not opt.converged:
        print(f"golfrig limits: --plan-out {args.plan_out}: not written (IPOPT did not "
              f"converge)", file=sys.stderr)
        return None
    from rigs.limits.plan_out import write_optimum_plan

    return write_optimum_plan(args.plan_out, opt, p)


def add_oracle_options(s) -> None:
    """``golfrig swing``'s ``--oracle``/``--no-oracle`` (issue 22 item 3)."""
    g = s.add_mutually_exclusive_group()
    g.add_argument("--oracle", action="store_true",
                   help="also ask the optimal-control oracle ('golfrig limits') whether the "
                   "requested v_x is feasible for this robot when it is not asked by "
                   "default: by default it is asked (1-2 min) when a planned swing on "
                   "golfrig's own robot that ran to the finish's deadline (--t-end >= 4 s) "
                   "fails a requirement; metrics.json's 'oracle'")
    g.add_argument("--no-oracle", action="store_true",
                   help="do not ask the oracle, not even when the swing fails")


def swing_oracle(args, sc, verdicts) -> dict | None:
    """The oracle's verdict on a ``golfrig swing`` run (metrics.json's ``oracle``), or None
    when it is not asked: it is asked when a planned swing on golfrig's own robot (its
    plant, or the HIL emulator of it) that ran to the finish's deadline (``--t-end`` >=
    settle_by: a shorter run fails by its length, not the robot's) failed a requirement,
    or with ``--oracle``; never with ``--no-oracle``. Prints one line while it solves
    (:mod:`rigs.limits.verdict`)."""
    from rigs.limits.verdict import oracle_verdict
    from rigs.plan.scenarios import swing_spec
    from rigs.verify.requirements import failures

    own = args.plant == "golfrig" or (args.plant == "hil" and not args.hil_endpoint)
    failed = failures(verdicts)
    judged = sc.t_end >= swing_spec(sc).settle_by  # a shorter run fails by its length
    if getattr(args, "no_oracle", False) or not own or not (
            getattr(args, "oracle", False) or (failed and sc.mode == "planned" and judged)):
        return None
    print("oracle: solving for this robot's v_max (golfrig limits; --no-oracle skips it)",
          flush=True)
    return oracle_verdict(sc.pm, v_x=sc.pc.v_x, theta_f=sc.pc.theta_f, failed=failed,
                          spec=swing_spec(sc))


def register_cli(subparsers) -> None:
    """Add ``limits`` to a ``golfrig`` argparse ``subparsers``."""
    s = subparsers.add_parser(
        "limits", help="the highest hitting speed the robot can reach (optimal control)",
        description="Pose the swing as a trajectory optimisation on the plant model (the "
        "same equations as the plant FMU; multiple shooting, CasADi + IPOPT) and print "
        "v_max, the highest horizontal club-head speed at impact that meets the torque, "
        "slew, shoulder-range and stop-peak limits and (unless --pre-impact) the finish, "
        "the constraints that bind at the optimum, and whether the requested --v-x is "
        "feasible. 'golfrig swing --plan-style optimal' swings this optimum, with headroom "
        "on every limit for the PD, through the FMUs. docs/limits.md has the formulation.",
        epilog="Exit status: 0 the requested v_x is feasible; 3 infeasible (a converged "
        "optimum below the request: v_max is the proof); 1 IPOPT did not converge "
        "(feasible: null); 2 bad usage or input.")
    s.add_argument("--variant", choices=("light", "heavy"), default="light",
                   help="plant parameter set: light club (default) or heavy club")
    s.add_argument("--param", type=plant_param_parser("--param"), action="append",
                   metavar="NAME=VALUE",
                   help="plant parameter override (repeatable), on top of --variant; the "
                   "names and ranges of 'golfrig swing --param'")
    s.add_argument("--v-x", type=float, default=None, metavar="M/S",
                   help=f"requested hitting speed (default {BY_NAME['v_x'].default} m/s)")
    s.add_argument("--theta-f", type=float, default=None, metavar="RAD",
                   help=f"finish pseudo-link angle (default {BY_NAME['theta_f'].default} rad)")
    s.add_argument("--pre-impact", action="store_true",
                   help="optimise up to the impact only (no finish): v_max is then an upper "
                   "bound on what a swing that also has to stop can do")
    s.add_argument("--n-pre", type=_positive_int, default=80, metavar="N",
                   help="grid intervals before impact (default 80)")
    s.add_argument("--n-post", type=_positive_int, default=60, metavar="N",
                   help="grid intervals of the finish (default 60)")
    s.add_argument("--substeps", type=_positive_int, default=12, metavar="N",
                   help="RK4 substeps per interval (default 12: short enough for the stiff "
                   "joint stop near its peak torque, docs/limits.md)")
    s.add_argument("--max-iter", type=_positive_int, default=1500, metavar="N",
                   help="IPOPT iteration limit (default 1500)")
    s.add_argument("--witness", action="store_true",
                   help="when --v-x is feasible, also solve for a swing that hits at exactly "
                   "--v-x, from the oracle's first guess (commands as close as can be to "
                   "its): the witness; with --out written as witness.csv")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--out", default=None, metavar="DIR",
                   help="also write limits.csv (the optimal trajectory at the grid's "
                   "nodes), limits.json and limits.png to DIR (checked writable first)")
    s.add_argument("--no-plots", action="store_true", help="with --out: skip limits.png")
    s.add_argument("--plan-out", default=None, metavar="FILE",
                   help="also write the optimal swing as a plan file (feedforward torques "
                   "and the reference they give on the model, per 1 ms step) that 'golfrig "
                   "experiment --plan FILE' swings by feedforward + PD (not with "
                   "--pre-impact)")
    s.set_defaults(func=cmd_limits)
