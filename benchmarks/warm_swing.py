"""Benchmark (not a test): a warm ``golfrig swing --no-plots --quiet`` (issue 26 item 4:
"about 1 s"), against the same swing planned and analysed again and a bare numpy import.

Each round runs, as fresh interpreters of this Python on this tree, interleaved (the
2-core machine is shared and noisy: only what is measured together means anything;
nothing is asserted):

* ``python -c "import numpy"`` (the yardstick of ``benchmarks/cli_startup.py``);
* ``golfrig swing --no-plots --quiet --no-cache`` (what every swing cost before the caches:
  the robust planner, python-control's import and the stability analysis);
* ``golfrig swing --no-plots --quiet`` warm: the plan and the stability line from the
  cache (:mod:`rigs.plan.plan_cache`, :mod:`rigs.verify.stability_cache`), filled by one
  run before the rounds in a cache folder of this benchmark's own (``--cache-dir``: the
  user's cache is neither read nor written).

Prints the medians of wall and CPU time (the child's user + system time, ``os.wait4``) and
their ratios, which heavy packages the warm swing imported, and its largest imports
(``python -X importtime``: the top-level modules by cumulative time). Writes the section
"Warm swing" of ``docs/throughput.md`` between its ``<!-- warm_swing swing: begin/end -->``
markers (``benchmarks/throughput.py`` keeps it when it rewrites the file; ``--no-doc``:
print only). The FMUs are built (or found up to date) in ``build/fmus`` first.

    python benchmarks/warm_swing.py [--rounds 5] [--no-doc]
"""

from __future__ import annotations

import argparse
import datetime
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from campaign_throughput import machine, write_section  # noqa: E402
from cli_startup import _env  # noqa: E402  (this tree first on PYTHONPATH)

import build_fmus  # noqa: E402

#: Imports a warm swing with --no-plots should not need (each costs a large part of a
#: second); fmpy is the co-simulation's and stays.
HEAVY = ("control", "scipy", "matplotlib", "dask", "distributed", "casadi")

_PROBE = ("import sys\nfrom rigs.cli.main import main\nrc = main(sys.argv[1:])\n"
          "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})), file=sys.stderr)\n"
          "sys.exit(rc)\n")


def timed(argv, env) -> tuple[float, float]:
    """(wall s, CPU s) of one fresh interpreter running ``argv``, output discarded."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, *argv], env=env, cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode not in (0, 3):  # 3: a requirement failed, the swing itself ran
        raise SystemExit(f"{' '.join(argv)} exited {p.returncode}")
    return wall, ru.ru_utime + ru.ru_stime


def top_imports(argv, env, n: int = 8) -> list[tuple[str, float]]:
    """The ``n`` top-level imports of ``argv`` with the largest cumulative time [ms]."""
    r = subprocess.run([sys.executable, "-X", "importtime", *argv], env=env, cwd=ROOT,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rows = []
    for line in r.stderr.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[2].startswith(" ") and not parts[2].startswith("  ") \
                and parts[1].strip().isdigit():
            rows.append((parts[2].strip(), int(parts[1]) / 1e3))
    return sorted(rows, key=lambda r: -r[1])[:n]


def bytecode() -> str:
    """Whether the project's modules start from cached byte-code: how many of its .py files
    have a current ``__pycache__`` file (with ``PYTHONDONTWRITEBYTECODE`` set and none, each
    run compiles every module it imports: about 0.2 s for a warm swing's 107)."""
    import importlib.util

    files = [f for d in ("rigs", "fmu_src", "native") for f in (ROOT / d).rglob("*.py")
             if "__pycache__" not in f.parts]
    cached = sum(Path(importlib.util.cache_from_source(str(f))).is_file() for f in files)
    flag = os.environ.get("PYTHONDONTWRITEBYTECODE", "")
    return (f"project byte-code cached for {cached} of {len(files)} modules"
            + (f", PYTHONDONTWRITEBYTECODE={flag}" if flag else ""))


def section(med, heavy, imports, rounds, loads) -> str:
    (nw, nc), (cw, cc), (ww, wc) = med["numpy"], med["no-cache"], med["warm"]
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return "\n".join([
        "<!-- warm_swing swing: begin -->",
        "## Warm swing (issue 26 item 4): `golfrig swing --no-plots --quiet`, FMUs built", "",
        f"Written by `python benchmarks/warm_swing.py --rounds {rounds}` on {when}; load "
        f"average {loads[0]:.2f} before, {loads[1]:.2f} after; medians of {rounds} "
        f"interleaved rounds, each a fresh interpreter; {bytecode()}; {machine()}.", "",
        "| run | wall s | CPU s | wall / numpy import |",
        "|---|---|---|---|",
        f"| `python -c \"import numpy\"` | {nw:.3f} | {nc:.3f} | 1.00 |",
        f"| `--no-cache`: planned and analysed again (every swing before the caches) | "
        f"{cw:.3f} | {cc:.3f} | {cw / nw:.2f} |",
        f"| warm: the plan and the stability line from the cache | {ww:.3f} | {wc:.3f} | "
        f"{ww / nw:.2f} |", "",
        f"The warm swing takes {ww / cw:.3f} of the wall time of the uncached one "
        f"({wc / cc:.3f} of its CPU) and imports "
        + (", ".join(heavy) if heavy else "none of " + ", ".join(HEAVY)) + ". Its largest "
        "imports (`python -X importtime`, top-level modules, cumulative): "
        + ", ".join(f"{m} {t:.0f} ms" for m, t in imports) + ".",
        "<!-- warm_swing swing: end -->"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-doc", action="store_true", help="print only")
    a = ap.parse_args(argv)
    build_fmus.build()
    env = _env()
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory(prefix="golfrig-warm-") as tmp:
        swing = ["-m", "rigs.cli", "swing", "--no-plots", "--quiet", "--out",
                 str(Path(tmp) / "out"), "--cache-dir", str(Path(tmp) / "cache")]
        runs = {"numpy": ["-c", "import numpy"], "no-cache": [*swing, "--no-cache"],
                "warm": swing}
        timed(swing, env)  # fills the cache (and the byte-code, the file cache)
        times = {k: [] for k in runs}
        for _ in range(a.rounds):
            for k, argv_k in runs.items():
                times[k].append(timed(argv_k, env))
        r = subprocess.run([sys.executable, "-c", _PROBE, *swing[2:]], env=env, cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        heavy = sorted(set(HEAVY) & set(r.stderr.split()))
        imports = top_imports(swing, env)
    loads.append(os.getloadavg()[0])
    med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
           for k, v in times.items()}
    for k, (w, c) in med.items():
        print(f"{k:<9} wall {w:6.3f} s  CPU {c:6.3f} s  {w / med['numpy'][0]:5.2f} x numpy")
    md = section(med, heavy, imports, a.rounds, loads)
    print(md)
    if not a.no_doc:
        write_section(md, "swing", tool="warm_swing")
        print("wrote docs/throughput.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
