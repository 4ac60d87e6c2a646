"""Benchmark: how long the ``golfrig`` command line takes to answer, against a bare numpy import.

Issue 26 item 4 and issue 28 item 1 ask for ``golfrig swing --help`` in no more than about
3x ``python -c "import numpy"``. Both are measured here in one run, in rounds that
interleave them (this 2-core machine is shared and noisy: only ratios measured together
mean anything; nothing here is asserted), each a fresh interpreter of this Python with
this tree first on ``PYTHONPATH``:

* ``python -c "import numpy"`` (the yardstick);
* ``python -c "pass"`` (the interpreter's own start-up, for scale);
* ``golfrig --help``, ``golfrig swing --help`` and ``golfrig --version`` (as
  ``python -m rigs.cli ...``, what the ``golfrig`` script runs).

Prints one line per command: the median wall time over the rounds and its ratio to the
numpy import; then one summary line. Also lists any of the heavy packages (python-control,
scipy, matplotlib, dask, distributed, fmpy) that ``golfrig swing --help`` imported
(tests/cli/test_startup.py fails on the first five).

    python benchmarks/cli_startup.py [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

HEAVY = ("control", "scipy", "matplotlib", "dask", "distributed", "fmpy")

COMMANDS = {
    "python -c pass": ["-c", "pass"],
    'python -c "import numpy"': ["-c", "import numpy"],
    "golfrig --help": ["-m", "rigs.cli", "--help"],
    "golfrig swing --help": ["-m", "rigs.cli", "swing", "--help"],
    "golfrig --version": ["-m", "rigs.cli", "--version"],
}


def _env() -> dict:
    path = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    return dict(os.environ, PYTHONPATH=path)


def wall(argv, env) -> float:
    """Wall time [s] of one fresh interpreter running ``argv`` (its output discarded)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *argv], env=env, cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def heavy_imports(env) -> list[str]:
    """The packages of :data:`HEAVY` that ``golfrig swing --help`` imports."""
    code = ("import sys\nfrom rigs.cli.main import main\ntry:\n    main(['swing', '--help'])\n"
            "except SystemExit:\n    pass\n"
            f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules), file=sys.stderr)")
    r = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return r.stderr.split()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=9, help="rounds (default 9)")
    args = ap.parse_args(argv)
    env = _env()
    for a in COMMANDS.values():  # warm the file cache and the byte-code
        wall(a, env)
    times = {name: [] for name in COMMANDS}
    for _ in range(args.repeats):
        for name, a in COMMANDS.items():
            times[name].append(wall(a, env))
    med = {name: statistics.median(ts) for name, ts in times.items()}
    ref = med['python -c "import numpy"']
    print(f"cli start-up, median of {args.repeats} interleaved rounds, {sys.executable} "
          f"on {os.cpu_count()} cores:")
    for name, m in med.items():
        print(f"  {name:<28} {m:7.3f} s  {m / ref:5.2f} x numpy import")
    heavy = heavy_imports(env)
    print(f"golfrig swing --help: {med['golfrig swing --help'] / ref:.2f} x a bare numpy "
          f"import (target <= 3); golfrig --help {med['golfrig --help'] / ref:.2f} x; heavy "
          f"imports at start-up: {', '.join(heavy) or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
