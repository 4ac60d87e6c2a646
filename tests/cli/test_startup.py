"""A command line that answers at once (issue 26 item 4, issue 28 item 1): ``golfrig --help``
and ``golfrig swing --help`` import none of the heavy packages, ``golfrig --version``.

What is checked is what the help imports, not how long it takes (a timed test on a shared
machine would be noise): the time against a bare numpy import is benchmarks/cli_startup.py's.
"""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

import fmu_src
from rigs.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[2]

#: What a help must not import: each costs a large part of a second, and only the command
#: that uses it should pay it (fmpy: the co-simulation's and the plant checker's).
HEAVY = ("control", "scipy", "matplotlib", "dask", "distributed", "fmpy")

_PROBE = """\
import sys
from rigs.cli.main import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(' '.join(sorted({m.split('.')[0] for m in sys.modules})), file=sys.stderr)
"""


def _imported(*argv) -> tuple[set, str]:
    """The top-level packages imported by a fresh interpreter running ``golfrig *argv``, and
    what it printed on stdout."""
    r = subprocess.run([sys.executable, "-c", _PROBE, *argv], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    return set(r.stderr.split()), r.stdout


@pytest.mark.parametrize("argv", [["--help"], ["swing", "--help"]])
def test_help_imports_no_heavy_package(argv):
    mods, out = _imported(*argv)
    assert "usage: golfrig" in out  # the help was printed
    heavy = sorted(set(HEAVY) & mods)
    # each of them belongs inside the command function that uses it, not at the top of a
    # command module (python -X importtime -m rigs.cli swing --help shows who imports it)
    assert heavy == [], f"golfrig {' '.join(argv)} imported {heavy}"


def test_version():
    r = subprocess.run([sys.executable, "-m", "rigs.cli", "--version"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    try:
        want = metadata.version("golfrig")
    except metadata.PackageNotFoundError:  # a source tree that is not installed
        want = fmu_src.__version__
    # argparse's convention: the version on stdout, exit 0, no command needed
    assert r.returncode == 0 and r.stdout == f"golfrig {want}\n", r.stderr


def test_every_command_has_quiet_and_verbose():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert len(sub.choices) >= 9  # swing, build, ..., campaign
    for name, parser in sub.choices.items():
        options = {s for a in parser._actions for s in a.option_strings}
        assert {"--quiet", "--verbose"} <= options, name
