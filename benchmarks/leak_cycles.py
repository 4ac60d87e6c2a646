"""Memory growth of repeated instantiate/free cycles of golfrig's FMUs through fmpy.

pythonfmu 0.7.0 leaks on every instantiate/free pair (docs: ~15 kB per cycle; its slave class
is rebuilt for each instance and never released). The native shim parks a freed instance,
resets it and hands it to the next fmi2Instantiate with the same name and resource location
(native/golfrig_shim.c, "Leak reduction"). This script measures both, for both FMUs, each in
a fresh process:

    python benchmarks/leak_cycles.py [--cycles 1000] [--warmup 20]

One cycle is what a parameter sweep with fmpy does: ``FMU2Slave(...)`` (loads the binary),
``instantiate``, ``setupExperiment``, ``enter/exitInitializationMode``, one ``doStep``,
``terminate``, ``freeInstance`` (frees the instance and unloads the binary). The resident set
size (RSS, /proc/self/statm) is read after the warm-up cycles and after the measured ones.
Target: < 2 MB growth per 1000 cycles with the shim. Memory is noisy: read the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_MB = 2.0  # growth allowed per 1000 cycles [MB]


def rss_bytes() -> int:
    """Resident set size of this process [B]."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def measure(fmu: str, cycles: int, warmup: int) -> dict:
    """Run the cycles in this process; return RSS before/after [B]."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    unzipped = extract(fmu)
    md = read_model_description(unzipped)

    def cycle():
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="leak")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(0.0, 1e-3)
        s.terminate()
        s.freeInstance()

    for _ in range(warmup):
        cycle()
    before = rss_bytes()
    for _ in range(cycles):
        cycle()
    return {"before": before, "after": rss_bytes()}


def run_child(fmu: Path, cycles: int, warmup: int) -> dict:
    """:func:`measure` in a fresh interpreter (each FMU and variant starts from zero)."""
    out = subprocess.run([sys.executable, __file__, "--child", str(fmu), "--cycles",
                          str(cycles), "--warmup", str(warmup)], capture_output=True,
                         text=True, timeout=1800, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.child, args.cycles, args.warmup)))
        return 0

    sys.path.insert(0, str(ROOT))
    import build_fmus

    with tempfile.TemporaryDirectory(prefix="golfrig_leak_") as tmp:
        variants = {"shim": build_fmus.build(Path(tmp, "shim"), force=True),
                    "plain pythonfmu": build_fmus.build(Path(tmp, "plain"), force=True,
                                                        shim=False)}
        print(f"{args.cycles} instantiate/free cycles through fmpy (after {args.warmup} "
              f"warm-up cycles), RSS growth:")
        print(f"{'FMU':<12} {'binary':<16} {'growth [MB]':>12} {'per cycle [kB]':>15}")
        growth = {}
        for variant, fmus in variants.items():
            for name, fmu in fmus.items():
                if name not in ("plant", "controller"):
                    continue  # the HIL stub needs a robot to initialise
                r = run_child(fmu, args.cycles, args.warmup)
                g = r["after"] - r["before"]
                growth[(variant, name)] = g
                print(f"{name:<12} {variant:<16} {g / 1e6:>12.2f} "
                      f"{g / args.cycles / 1e3:>15.2f}")
        scale = 1000 / args.cycles
        for name in ("plant", "controller"):
            shim, plain = growth[("shim", name)], growth[("plain pythonfmu", name)]
            ok = "meets" if shim * scale / 1e6 < TARGET_MB else "MISSES"
            ratio = f"{plain / shim:.1f}x less" if shim > 0 else "no growth"
            print(f"{name}: shim {ok} the < {TARGET_MB} MB / 1000 cycles target; "
                  f"{ratio} than plain pythonfmu")
    return 0


if __name__ == "__main__":
    sys.exit(main())
