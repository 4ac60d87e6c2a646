"""Option parsing shared by ``golfrig`` commands: ``NAME=VALUE`` parameter options checked
against golfrig's parameter tables, their help texts, and the default FMU folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from fmu_src.model.params import CONTROLLER_TABLE, PLANT_TABLE, ParameterError

DEFAULT_FMU_DIR = Path("build/fmus")

#: Exit status of a swing that ran to its end but failed one or more requirements.
EXIT_REQUIREMENTS = 3


def requirements_status(failed, cmd: str = "golfrig swing") -> int:
    """The last line of a judged swing and its exit status: ``FAIL`` naming the
    requirements ``failed`` (stderr, :data:`EXIT_REQUIREMENTS`), else ``PASS`` (stdout, 0)."""
    import sys

    if failed:
        print(f"{cmd}: FAIL: the swing did not meet: {', '.join(failed)} "
              f"(exit {EXIT_REQUIREMENTS})", file=sys.stderr)
        return EXIT_REQUIREMENTS
    print(f"{cmd}: PASS: every requirement met")
    return 0


def parse_gain(text: str):
    """Parse ``NAME=VALUE`` for --gain."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--gain expects NAME=VALUE, got {text!r}")
    name, value = text.split("=", 1)
    names = {p.name for p in CONTROLLER_TABLE} - {"mode"}
    if name == "mode":
        raise argparse.ArgumentTypeError("set the mode with --mode, not --gain mode=...")
    if name not in names:
        raise argparse.ArgumentTypeError(f"unknown gain {name!r}; known: {sorted(names)}")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--gain {name}: {value!r} is not a number") from None


def plant_param_parser(option: str):
    """Parser of ``NAME=VALUE`` for --param / --model-param: NAME of the plant table, VALUE
    inside its range (checked by the table's own ``Param.check``)."""
    names = {p.name: p for p in PLANT_TABLE}

    def parse(text: str):
        name, sep, value = text.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"{option} expects NAME=VALUE, got {text!r}")
        if name not in names:
            raise argparse.ArgumentTypeError(  # argparse prefixes "argument <option>:"
                f"{name!r} is not a plant parameter; known: {sorted(names)}")
        try:
            return name, names[name].check(value)
        except ParameterError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return parse


def gain_help() -> str:
    rows = [f"{p.name} [{p.unit}] = {p.default:g} ({p.description})" for p in CONTROLLER_TABLE
            if p.name not in ("v_x", "theta_f", "mode")]
    return "controller parameter override NAME=VALUE (repeatable). Defaults: " + "; ".join(rows)


def param_help() -> str:
    rows = [f"{p.name} [{p.unit}] = {p.default:g} in [{p.min:g}, {p.max:g}]"
            for p in PLANT_TABLE]
    return ("plant parameter NAME=VALUE (repeatable) for the plant FMU (or the emulated robot "
            "with --plant hil) and the controller's model alike; on top of --variant. "
            "Light-club defaults and ranges: " + "; ".join(rows))


def add_fmi_version(parser, what: str) -> None:
    """``--fmi-version {2,3}`` on ``parser``; ``what`` ends the help text."""
    parser.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                        help="FMI version of golfrig's plant and controller FMUs (default 2); "
                             "3: the native C core as FMI 3.0 co-simulation FMUs "
                             f"(GolfrigPlantNative3.fmu, GolfrigControllerNative3.fmu) {what}")


def add_cache_options(parser) -> None:
    """``--no-cache`` and ``--cache-dir`` on a swing-like command's ``parser``: the plan and
    the post-impact stability line cached on disk (:mod:`rigs.plan.plan_cache`,
    :mod:`rigs.verify.stability_cache`; docs/throughput.md, "Warm swing")."""
    parser.add_argument("--no-cache", action="store_true",
                        help="plan again and recompute the post-impact stability line "
                        "instead of taking them from the cache (nothing is read or written "
                        "there). By default both are cached under a key hashing every "
                        "input and the planner's and the analysis' source code, so a "
                        "repeated swing does not plan again (--plan-style optimal's plan "
                        "is the oracle's and is not cached)")
    parser.add_argument("--cache-dir", default=None, metavar="DIR",
                        help="the cache folder (plans/ and stability/ in it; default "
                        "$GOLFRIG_CACHE_DIR if set, else --fmu-dir)")


def fmus_of_version(fmus: dict, fmi_version: int) -> dict:
    """``build_fmus.build``'s FMUs with the FMI 3.0 plant and controller as ``plant`` and
    ``controller`` when ``fmi_version`` is 3 (built with ``fmi_version=3``)."""
    if fmi_version != 3:
        return fmus
    return {**fmus, "plant": fmus["plant_fmi3"], "controller": fmus["controller_fmi3"]}
