"""``golfrig stability``: the linearised stability of the finish, as a report and a map.

``--controller energy`` (default) prints the target dynamics (18)
(:mod:`rigs.verify.target_dynamics`), the closed loop and the sampled loop with the
largest stable macro steps (:mod:`rigs.verify.stability`), the simulation cross-checks
(:mod:`rigs.verify.stability_checks`) in the words of :mod:`rigs.verify.stability_report`,
and writes a stability map (:mod:`rigs.verify.stability_map`); ``--controller tracking``
the feedforward + PD loop at the finish (:mod:`rigs.verify.tracking_stability`).

The analysis modules (python-control, scipy) are imported by the command functions, not
here, so that ``golfrig --help`` stays fast. Stand-alone entry:
``python -m rigs.cli.stability [options]``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from fmu_src.model.params import (
    TRACKING_TABLE,
    ControllerParams,
    Param,
    ParameterError,
    PlantParams,
)
from rigs.cli.console import console_of
from rigs.verify.linear import H_RANGE

#: The macro step of ``golfrig stability --h``: from the rig's smallest step to the top of
#: the step-limit search (above it the zero-order hold's matrix exponential overflows).
STEP = Param("h", "s", 1e-3, 1e-5, H_RANGE[1], "macro step of the sampled-loop analysis",
             "golfrig")


def _parse_gains(items):
    out = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"--gains item {it!r} is not NAME=VALUE")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise ValueError(f"--gains {k}: value {v!r} is not a number") from None
    return out


def _grid_arg(vals, flag):
    name, lo, hi, n = vals
    try:
        lo, hi, n = float(lo), float(hi), int(n)
    except ValueError:
        raise ValueError(f"{flag} expects NAME LO HI N, got {vals}") from None
    if not 2 <= n <= 400:
        raise ValueError(f"{flag} N = {n} is outside the allowed range [2, 400]")
    if name not in ControllerParams._fields and name not in PlantParams._fields:
        raise ValueError(f"{flag} NAME = {name!r} is not a controller or plant parameter")
    for what, v in (("LO", lo), ("HI", hi)):
        if not math.isfinite(v):
            raise ValueError(f"{flag} {name} {what} = {v!r} must be a finite number")
    if not lo < hi:
        raise ValueError(f"{flag} {name}: LO = {lo!r} must be below HI = {hi!r}")
    return name, (lo, hi, n)


def _oscillates(rep) -> bool:
    """Whether the linearised (18) has an oscillating mode (what the cross-check fits)."""
    import numpy as np

    return bool(np.any(np.abs(rep.eigenvalues.imag) > 0.0))


def _energy_setup(args):
    """``(gains, pc, pm, (gx, rx), (gy, ry))`` from the arguments; ValueError,
    ParameterError or TypeError name a bad one."""
    from fmu_src.model.params import controller_params, plant_params
    from rigs.outputs.atomic import writable_dir
    from rigs.verify.stability_map import with_values

    gains = _parse_gains(args.gains)
    pc0 = controller_params(mode=0.0 if args.mode == "literal" else 1.0)
    pc, pm = with_values(pc0, plant_params(), **gains)
    grid_x = _grid_arg(args.grid_x, "--grid-x")
    grid_y = _grid_arg(args.grid_y, "--grid-y")
    try:
        STEP.check(args.h)
    except ParameterError as e:
        raise ValueError(f"--h: {e}") from None
    if not args.no_plot:  # before any work, not when the map is done
        writable_dir(args.out, "--out")
    return gains, pc, pm, grid_x, grid_y


def _print_target_checks(pc, pm, rep) -> None:
    """The simulation cross-checks of (18): near the finish, and from the impact state."""
    from fmu_src.model.control import polynomial
    from rigs.verify.stability_checks import crosscheck_target, simulate_target

    ck = crosscheck_target(pc, pm)
    print(f"  simulation (solve_ivp, start {ck['perturbation']:.2e} rad above theta_eq):"
          f" rate {ck['rate_sim']:+.6f} 1/s (linear {ck['rate_lin']:+.6f}), "
          f"frequency {ck['freq_sim']:.6f} rad/s (linear {ck['freq_lin']:.6f})")
    E_i = polynomial(pc, pm)[0]
    t, x, fell = simulate_target(pc, pm, (0.0, math.sqrt(2.0 * E_i)), 20.0, n_out=2001)
    print("  from the impact state (theta = 0, dtheta = sqrt(2 E_i*)): "
          + (f"falls back below theta = 0 at t = {t[-1]:.3f} s" if fell else
             f"|theta - theta_eq| = {abs(x[-1, 0] - rep.theta_eq):.2e} rad at "
             f"t = {t[-1]:g} s"))


def _print_sampled_checks(pc, pm, cl, limits, h: float) -> None:
    """The simulation cross-checks of the sampled loop: at ``h`` and around each limit."""
    from rigs.verify.stability_checks import crosscheck_sampled, step_limit_demo

    ck = crosscheck_sampled(pc, pm, cl, h=h)
    print(f"  simulation at h = {h * 1e3:g} ms (RK4 substeps): theta mode rate "
          f"{ck['rate_sim']:+.5f} 1/s (linear {ck['rate_lin']:+.5f}), frequency "
          f"{ck['freq_sim']:.5f} rad/s (linear {ck['freq_lin']:.5f}); "
          f"max deviation from the linear recursion {ck['lin_rel_err']:.1e} "
          "(relative)")
    for lim in limits:
        for r in step_limit_demo(pc, pm, cl, lim):
            print(f"  {lim.coupling} at h = {r['h'] * 1e3:.4g} ms: rho "
                  f"{r['rho']:.6f}, growth simulated {r['growth_sim']:+.4f} 1/s, "
                  f"predicted {r['growth_pred']:+.4f} 1/s "
                  f"({'decays' if r['growth_sim'] < 0 else 'grows'})")


def _print_closed_loop(pc, pm, args) -> int:
    """The closed-loop and sampled-loop parts of the report; 1 if there is no analysable
    rest equilibrium (the reason printed), else 0."""
    from rigs.verify.stability import (
        COUPLINGS,
        analyse_closed_loop,
        closed_loop_equilibria,
        largest_stable_step,
    )
    from rigs.verify.stability_report import format_closed_loop, format_sampled
    from rigs.verify.target_dynamics import analyse_target

    try:
        eqs = closed_loop_equilibria(pc, pm)
        if not eqs:
            raise ValueError("no closed-loop rest equilibrium at theta = theta_eq")
        cl = analyse_closed_loop(pc, pm, eqs[0])
        print()
        print(format_closed_loop(cl, eqs, analyse_target(pc, pm, theta2=cl.eq.x[1]), pm))
        limits = [largest_stable_step(cl.A, cl.B, cl.K, c) for c in COUPLINGS]
        print()
        print(format_sampled(cl, args.h, limits))
        if not args.no_check:
            _print_sampled_checks(pc, pm, cl, limits, args.h)
    except (ParameterError, ValueError, ArithmeticError) as exc:
        print(f"closed loop: {exc}")
        return 1
    return 0


def run_cli(args) -> int:
    """``golfrig stability``: print the report, write the map. Returns the exit status."""
    if args.controller == "tracking":  # the feedforward + PD loop
        return run_tracking(args)
    from rigs.verify.stability import post_impact_verdict
    from rigs.verify.stability_map import plot_stability_map, stability_map
    from rigs.verify.stability_report import format_target
    from rigs.verify.target_dynamics import analyse_target

    try:
        gains, pc, pm, (gx, rx), (gy, ry) = _energy_setup(args)
    except (ValueError, ParameterError, TypeError) as exc:
        print(f"golfrig stability: {exc}", file=sys.stderr)
        return 2
    given = ", ".join(f"{k}={v:g}" for k, v in gains.items())
    try:
        rep = analyse_target(pc, pm)
    except (ParameterError, ValueError) as exc:  # gains outside the analysable range
        print(f"golfrig stability: target dynamics: {exc}", file=sys.stderr)
        return 2
    if not args.no_check and not _oscillates(rep):
        poles = ", ".join(f"{z.real:.4g}" for z in rep.eigenvalues)
        print(f"golfrig stability: --gains {given or '(defaults)'}: the linearised target "
              f"dynamics (18) do not oscillate (real poles {poles} 1/s), so the simulation "
              "cross-check has no oscillation to fit; the cross-check needs complex poles. "
              "Rerun with --no-check for the analysis alone", file=sys.stderr)
        return 2
    print(f"golfrig stability: mode {args.mode}, "
          + (f"gains {given}" if gains else "table defaults"))
    print(format_target(rep))
    if not args.no_check:
        _print_target_checks(pc, pm, rep)
    status = _print_closed_loop(pc, pm, args)
    print()
    print(post_impact_verdict(pc, pm, args.h))
    if not args.no_plot:
        with console_of(args).step("stability map"):
            m = stability_map(pc, pm, gx, rx, gy, ry, metric=args.metric, h=args.h)
            path = plot_stability_map(m, Path(args.out) /
                                      f"stability_{gx}_{gy}_{args.metric}.png")
        print(f"stability map written to {path}")
    return status


def _tracking_setup(args):
    """``(TrackingParams, motor lag [s])`` from ``--gains`` and ``--motor-lag``."""
    from fmu_src.model.params import PLANT_TABLE, tracking_params

    STEP.check(args.h)
    over = {}
    for item in args.gains:
        name, sep, value = item.partition("=")
        rows = {r.name: r for r in TRACKING_TABLE}
        if not sep or name not in rows:
            raise ValueError(f"--gains {item!r}: expected NAME=VALUE with NAME one of "
                             f"{sorted(rows)} (tracking controller)")
        over[name] = rows[name].check(value)
    lag_row = {r.name: r for r in PLANT_TABLE}["motor_lag"]
    return tracking_params(**over), lag_row.check(args.motor_lag)


def run_tracking(args) -> int:
    """``golfrig stability --controller tracking``: the rule, poles and step limits for the
    model and for the experiment's default robot."""
    import numpy as np

    from fmu_src.model.params import controller_params, plant_params
    from fmu_src.model.tracking import BANDWIDTH, ZETA, pd_gains
    from rigs.robots.mismatch import mismatch, robot_overrides
    from rigs.verify.tracking_stability import (
        analyse,
        finish_posture,
        format_report,
        simulate_finish,
    )

    try:
        tp, T = _tracking_setup(args)
    except (ValueError, ParameterError) as exc:
        print(f"golfrig stability: {exc}", file=sys.stderr)
        return 2
    pc, pm = controller_params(), plant_params()
    q = finish_posture(pc, pm)
    g = pd_gains(pc.theta2_post, pm, BANDWIDTH, ZETA)
    print(f"golfrig stability --controller tracking: tuning rule Kp_i = M_ii w^2, Kd_i = "
          f"2 zeta M_ii w at the finish wrist angle theta2_post = {pc.theta2_post:.4f} rad, "
          f"w = {BANDWIDTH:g} rad/s, zeta = {ZETA:g}:")
    print(f"  rule: Kp1 = {g[0]:.4g} N.m/rad, Kd1 = {g[1]:.4g} N.m.s/rad, Kp2 = {g[2]:.4g} "
          f"N.m/rad, Kd2 = {g[3]:.4g} N.m.s/rad")
    print(f"  used: Kp1 = {tp.Kp1:g}, Kd1 = {tp.Kd1:g}, Kp2 = {tp.Kp2:g}, Kd2 = {tp.Kd2:g}")
    rep = analyse(tp, pm, q, T, args.h)
    print(format_report(rep, "model"))
    robot = pm._replace(**{k: v for k, v in robot_overrides(pm, mismatch()).items()
                           if k in ("m2", "I2")})
    print(format_report(analyse(tp, robot, q, T, args.h),
                        "robot (club mass and inertia +10 %)"))
    if not args.no_check:
        n = 300
        errs, lin = simulate_finish(tp, pm, q, T, args.h, n)
        dev = float(np.max(np.abs(errs - lin)) / np.max(np.abs(errs)))
        print(f"  simulation (nonlinear, lagged RK4, 1 mrad start error, {n} steps): max "
              f"deviation from the linear recursion {dev:.1e} (relative); |e| after "
              f"{n * args.h:g} s {np.max(np.abs(errs[-1][:2])):.2e} rad")
    return 0 if rep.rho < 1.0 else 1


def register_cli(subparsers) -> argparse.ArgumentParser:
    """Add the ``stability`` subcommand to a ``golfrig`` argparse ``subparsers``."""
    p = subparsers.add_parser(
        "stability", help="linearised stability of the finish and of the sampled loop",
        description="Linearise the post-impact target dynamics (18) and the closed loop "
                    "about the finish, report poles, the largest stable macro step "
                    "(Gauss-Seidel and Jacobi) and plot a stability map.")
    p.add_argument("--controller", choices=("energy", "tracking"), default="energy",
                   help="energy (default): the energy controller; tracking: the feedforward "
                   "+ PD loop at the finish (its --gains are Kp1, Kd1, Kp2, Kd2; "
                   "--motor-lag; no map)")
    p.add_argument("--motor-lag", type=float, default=2e-3, metavar="S",
                   help="with --controller tracking: motor lag [s] (default 0.002)")
    p.add_argument("--mode", choices=("literal", "planned"), default="planned",
                   help="controller mode (default planned)")
    p.add_argument("--gains", "--gain", nargs="*", action="extend", default=[],
                   metavar="NAME=VALUE",
                   help="override controller or plant parameters, e.g. --gains K_ef=0.5 q=3 "
                   "or, as in 'golfrig swing', --gain K_ef=0.5 --gain q=3")
    p.add_argument("--grid-x", nargs=4, default=["K_ef", "0", "2", "41"],
                   metavar=("NAME", "LO", "HI", "N"), help="map x axis (default K_ef 0 2 41)")
    p.add_argument("--grid-y", nargs=4, default=["q", "0.5", "5", "41"],
                   metavar=("NAME", "LO", "HI", "N"), help="map y axis (default q 0.5 5 41)")
    p.add_argument("--metric", choices=("target", "sampled"), default="target",
                   help="map margin: max real part of (18) or spectral radius at --h")
    p.add_argument("--h", type=float, default=1e-3,
                   help=f"macro step [s] (default 1e-3, allowed [{STEP.min:g}, {STEP.max:g}])")
    p.add_argument("--out", default="build/stability",
                   help="output directory for the PNG (checked writable first; the PNG is "
                   "written atomically)")
    p.add_argument("--no-plot", action="store_true", help="skip the map")
    p.add_argument("--no-check", action="store_true", help="skip the simulation cross-checks")
    p.set_defaults(func=run_cli)
    return p


def main(argv=None) -> int:
    """Stand-alone entry: ``python -m rigs.cli.stability [options]``."""
    parser = argparse.ArgumentParser(prog="golfrig")
    sub = parser.add_subparsers(dest="command", required=True)
    register_cli(sub)
    args = parser.parse_args(["stability", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
