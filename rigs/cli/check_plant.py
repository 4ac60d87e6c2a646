"""``golfrig check-plant``: can this FMU replace golfrig's plant, and if not, what to change.

The command of the plant checker (:func:`rigs.plants.check_plant.check_plant`, with
``--write-mapping`` :func:`rigs.plants.mapping_draft.draft_mapping`): its arguments, the
reference robot of ``--variant``/``--param``, and the report.

Exit status of the command: 0 no errors (warnings allowed unless ``--strict``), 1 errors
found, 2 usage or file errors (unreadable FMU or mapping).
"""

from __future__ import annotations

from pathlib import Path

from rigs.cli.console import console_of


def cmd_check_plant(args) -> int:
    """``golfrig check-plant`` (returns the exit status)."""
    import sys

    from fmu_src.model.params import ParameterError
    from rigs.plants.check_plant import PlantFileError, check_plant
    from rigs.plants.mapping import MappingError

    try:
        reference, text = reference_from_args(args.variant, args.param)
        mapping = args.mapping
        if args.write_mapping:
            from rigs.outputs.atomic import writable_file
            writable_file(args.write_mapping, "--write-mapping")  # before any work
            from rigs.plants.mapping import write_mapping
            from rigs.plants.mapping_draft import draft_mapping
            with console_of(args).step("drafting the mapping"):
                draft, notes = draft_mapping(args.fmu, mapping=args.mapping, h=args.step,
                                             reference=reference)
            write_mapping(draft, args.write_mapping, source=Path(args.fmu).name,
                          name="golfrig-draft-mapping")
            mapping = args.write_mapping
        with console_of(args).step("checking the plant"):
            rep = check_plant(args.fmu, mapping=mapping, probe=args.probe or bool(
                args.write_mapping), h=args.step, reference=reference, reference_text=text)
    except (PlantFileError, MappingError, ValueError, ParameterError) as e:
        print(f"golfrig check-plant: {e}", file=sys.stderr)
        return 2
    if args.write_mapping:
        print(f"draft mapping written: {args.write_mapping} (review it; the check below is "
              "of the draft)")
        for n in notes:
            print(f"  {n}")
    print(rep.format(show_info=not args.quiet))
    return rep.exit_status(strict=args.strict)


def reference_from_args(variant=None, params=None):
    """``(PlantParams or None, text)``: the robot given by ``--variant``/``--param``."""
    from fmu_src.model.params import plant_params

    params = dict(params or [])
    if variant is None and not params:
        return None, ""
    p = plant_params(variant=variant or "light", **params)
    text = " ".join([f"--variant {variant or 'light'}"]
                    + [f"--param {k}={v:g}" for k, v in params.items()])
    return p, text


def _plant_param_arg(text: str):
    """``NAME=VALUE`` of a golfrig plant parameter (argparse type of --param)."""
    import argparse

    from fmu_src.model.params import PLANT_TABLE, ParameterError

    names = {p.name: p for p in PLANT_TABLE}
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--param expects NAME=VALUE, got {text!r}")
    if name not in names:
        raise argparse.ArgumentTypeError(f"{name!r} is not a plant parameter; known: "
                                         f"{sorted(names)}")
    try:
        return name, names[name].check(value)
    except ParameterError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def register_cli(subparsers) -> None:
    """Add the ``check-plant`` subcommand to golfrig's argparse ``subparsers``."""
    p = subparsers.add_parser(
        "check-plant", help="check a (vendor) plant FMU against golfrig's plant contract",
        description=__doc__.split("\n\n")[0] + " Exit status: 0 no errors, 1 errors found, "
        "2 usage or file errors. The contract: docs/plant-contract.md.")
    p.add_argument("fmu", help="the plant FMU (FMI 2.0 or 3.0 co-simulation)")
    p.add_argument("--mapping", metavar="SSD", help="SSP 1.0 .ssd file mapping the FMU's "
                   "variables onto the contract (default: golfrig's own names)")
    p.add_argument("--probe", action="store_true", help="also run open-loop torque pulses "
                   "and compare posture, signs and magnitudes with golfrig's plant")
    p.add_argument("--step", type=float, default=1e-3, metavar="H",
                   help="the master's macro step [s] (default 0.001)")
    p.add_argument("--variant", choices=("light", "heavy"), default=None,
                   help="the golfrig robot the probe compares with (default: the golfrig "
                   "parameters the mapping binds, else light, and the probe estimates it)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   type=_plant_param_arg, help="a golfrig plant parameter of the reference "
                   "robot (repeatable, on top of --variant)")
    p.add_argument("--write-mapping", metavar="SSD", help="write the best mapping the "
                   "checker can infer (names, units, signs and offsets from the probe, start "
                   "push, optional outputs) to this .ssd file; exit 0 if it passes the check")
    p.add_argument("--strict", action="store_true", help="exit 1 on warnings too")
    p.add_argument("--quiet", action="store_true", help="hide info findings; only warnings "
                   "and errors on stderr")
    p.set_defaults(func=cmd_check_plant)
