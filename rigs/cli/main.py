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
    golfrig learn        run-to-run learning: swing, measure, correct the plan, swing again
    golfrig limits       the best the robot can do: the optimal-control oracle (CasADi + IPOPT)

``golfrig --version`` prints the installed version. Every subcommand has ``--help``, and
``--quiet`` (warnings and errors only on stderr; ``swing``: no progress line either,
``check-plant``: no info findings) and ``--verbose`` (debug detail too): :func:`main`
configures :mod:`logging` once per run and makes the run's :class:`rigs.cli.console.Console`
(stderr's log records and, on a terminal, the progress of a long step); tables and verdicts
are printed on stdout. Exit status: 0 success (``swing``: every requirement of
:mod:`rigs.verify.requirements` met); 1 the run failed (an FMU error, or a robot the law cannot
run on); 2 bad usage or input (a message names the option, the value and its allowed
range), including an output path that cannot be written (checked before any work) and an
output folder another run holds (:mod:`rigs.outputs.atomic`); 3 ``swing`` ran to its end but
failed a requirement (each printed PASS/FAIL with its value, limit and margin; a HIL
link's latency verdict counts too); 130 SIGINT, 143 SIGTERM. ``swing`` stops an interrupted
co-simulation at its next step and keeps the rows so far (:mod:`rigs.cosim.interrupts`).

One module per command, each with a ``register_cli(subparsers)`` that adds its subcommand:
:mod:`rigs.cli.swing`, :mod:`rigs.cli.build`, :mod:`rigs.cli.stability`,
:mod:`rigs.cli.check_plant`, :mod:`rigs.cli.hw_emulator`, :mod:`rigs.cli.hw_faults`,
:mod:`rigs.cli.experiment` (``plan`` and ``experiment``), :mod:`rigs.cli.campaign`,
:mod:`rigs.cli.learn` and :mod:`rigs.cli.limits` (:data:`COMMANDS`); shared option parsing
in :mod:`rigs.cli.options`. :func:`build_parser` asks each module in that order (a module
that fails to import is a broken install: its error is raised, the command does not
silently vanish); :func:`main` runs the chosen command.
Registering is cheap: a command module imports at its top only what its options need
(parameter tables, defaults), and the machinery of its command (fmpy, python-control,
scipy, matplotlib, dask) inside the command function, so ``golfrig --help`` and ``golfrig
swing --help`` answer at once (tests/cli/test_startup.py,
benchmarks/cli_startup.py).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from fmu_src.model.params import ParameterError
from rigs.cli import console
from rigs.cli.options import EXIT_REQUIREMENTS  # noqa: F401 - the exit status tests compare
from rigs.cosim.interrupts import Terminated, signal_name


def version() -> str:
    """The installed distribution's version, else (running from a source tree that is not
    installed) the package's own ``fmu_src.__version__``."""
    from importlib import metadata

    try:
        return metadata.version("golfrig")
    except metadata.PackageNotFoundError:
        from fmu_src import __version__
        return __version__


class _Version(argparse.Action):
    """``--version``: the version is looked up only when asked for (importlib.metadata)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="print golfrig's version and exit"):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"golfrig {version()}")
        parser.exit()


#: The command modules, in --help's order; each has ``register_cli(subparsers)``.
COMMANDS = ("cli.swing", "cli.build", "cli.stability", "cli.check_plant", "cli.hw_emulator",
            "cli.hw_faults", "cli.experiment", "cli.campaign", "cli.learn", "cli.limits")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="golfrig",
        description="golfrig: the Sakai et al. golf-swing planner as FMI 2.0 co-simulation "
        "FMUs, with a co-simulation master, references, stability analysis, vendor-plant "
        "checks and a hardware-in-the-loop link. Main job: 'golfrig swing'.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Run 'golfrig <command> --help' for a command's options.")
    ap.add_argument("--version", action=_Version)
    sub = ap.add_subparsers(dest="command", required=True)

    # Every command module is the project's own: one that fails to import is a broken
    # install and must say so (a traceback naming the module), not vanish from --help.
    for mod in COMMANDS:
        importlib.import_module(f"rigs.{mod}").register_cli(sub)
    for parser in sub.choices.values():  # every command: --quiet, --verbose
        console.add_options(parser)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    args.console = console.Console(status=not args.quiet)  # --quiet: no progress line
    try:
        with console.configured_logging(console.level_of(args), args.console):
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
