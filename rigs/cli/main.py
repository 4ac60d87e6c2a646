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

Every subcommand has ``--help``. Exit status: 0 success (``swing``: every requirement of
:mod:`rigs.verify.requirements` met); 1 the run failed (an FMU error, or a robot the law cannot
run on); 2 bad usage or input (a message names the option, the value and its allowed
range), including an output path that cannot be written (checked before any work) and an
output folder another run holds (:mod:`rigs.outputs.atomic`); 3 ``swing`` ran to its end but
failed a requirement (each printed PASS/FAIL with its value, limit and margin; a HIL
link's latency verdict counts too); 130 SIGINT, 143 SIGTERM. ``swing`` stops an interrupted
co-simulation at its next step and keeps the rows so far (:mod:`rigs.cosim.interrupts`).

One module per command, each with a ``register_cli(subparsers)`` that adds its subcommand:
:mod:`rigs.cli.swing`, :mod:`rigs.cli.build`, ``stability`` and ``check-plant`` (their
modules in the tuple of :func:`build_parser`), :mod:`rigs.cli.hw_emulator`,
:mod:`rigs.cli.hw_faults`, :mod:`rigs.cli.experiment` (``plan`` and ``experiment``) and
:mod:`rigs.cli.campaign`; shared option parsing in :mod:`rigs.cli.options`.
:func:`build_parser` asks each module in that order; :func:`main` runs the chosen command.
"""

from __future__ import annotations

import argparse
import sys

from fmu_src.model.params import ParameterError
from rigs.cli.swing import EXIT_REQUIREMENTS  # noqa: F401 - the exit status tests compare
from rigs.cosim.interrupts import Terminated, signal_name


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="golfrig",
        description="golfrig: the Sakai et al. golf-swing planner as FMI 2.0 co-simulation "
        "FMUs, with a co-simulation master, references, stability analysis, vendor-plant "
        "checks and a hardware-in-the-loop link. Main job: 'golfrig swing'.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Run 'golfrig <command> --help' for a command's options.")
    sub = ap.add_subparsers(dest="command", required=True)

    for mod in ("cli.swing", "cli.build", "cli.stability", "cli.check_plant",
                "cli.hw_emulator", "cli.hw_faults", "cli.experiment", "cli.campaign",
                "cli.learn"):
        try:
            m = __import__(f"rigs.{mod}", fromlist=["register_cli"])
        except ImportError:
            continue
        if hasattr(m, "register_cli"):
            m.register_cli(sub)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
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
