"""``golfrig build``: build the plant and controller FMUs (build_fmus.py; with
``--fmi-version 3`` also their FMI 3.0 twins from the native C core), and with ``--ssp`` the
planned swing as an SSP package (of the FMI 2.0 FMUs)."""

from __future__ import annotations

import logging
import sys

from fmu_src.model.params import BY_NAME, ParameterError
from rigs.cli.console import console_of
from rigs.cli.options import DEFAULT_FMU_DIR, add_fmi_version
from rigs.outputs.atomic import OutputError, writable_dir

log = logging.getLogger(__name__)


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

    con = console_of(args)
    with con.step("building the FMUs"):
        paths = build_fmus.build(out_dir=out, force=args.force, native=args.native,
                                 fmi_version=args.fmi_version)
    for name, p in paths.items():
        print(f"{name}: {p}")
    if args.ssp:  # the plan travels with the FMUs (issue 12)
        from rigs.plan.scenarios import plan
        from rigs.plants.ssp_export import swing_ssp
        with con.step("planning"):
            plan(sc, log=log.info)
        print(f"SSP package: {swing_ssp(args.ssp, sc, paths['plant'], paths['controller'])}")
    return 0


def register_cli(sub) -> None:
    """Add ``build`` to a ``golfrig`` argparse ``subparsers``."""
    b = sub.add_parser("build", help="build the plant and controller FMUs",
                       description="Build the FMUs with build_fmus.py.")
    b.add_argument("--out", default=str(DEFAULT_FMU_DIR),
                   help=f"output folder (default {DEFAULT_FMU_DIR}); checked writable first")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.add_argument("--native", action="store_true",
                   help="also build GolfrigPlantNative.fmu and GolfrigControllerNative.fmu "
                        "(C generated from fmu_src, no Python at run time; native/README.md)")
    add_fmi_version(b, "in addition to the FMI 2.0 ones, and where pythonfmu3 is installed "
                       "GolfrigPlant3.fmu and GolfrigController3.fmu (the pythonfmu FMUs as "
                       "FMI 3.0; docs/interop.md)")
    b.add_argument("--ssp", metavar="FILE", default=None, help="also plan the planned swing "
                   "(--v-x, --variant) and write it as an SSP 1.0 package (both FMUs, the "
                   "connections, every parameter with the plan), as 'golfrig swing --ssp' does")
    b.add_argument("--v-x", type=float, default=None, metavar="M/S",
                   help=f"with --ssp: hitting speed (default {BY_NAME['v_x'].default} m/s)")
    b.add_argument("--variant", choices=("light", "heavy"), default="light",
                   help="with --ssp: the robot (default light)")
    b.set_defaults(func=cmd_build)
