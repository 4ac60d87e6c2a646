"""Memory growth of repeated instantiate/free cycles of golfrig's FMUs through fmpy.

pythonfmu 0.7.0 leaks on every instantiate/free pair (docs: ~15 kB per cycle; its slave class
is rebuilt for each instance and never released). The native shim parks a freed instance,
resets it and hands it to the next fmi2Instantiate with the same resource location, whatever
the instance name (native/golfrig_shim.c, "Leak reduction"). This script measures both, for
both FMUs, each in a fresh process, with a new instance name per cycle (as rigs.cosim.master does)
or, with ``--same-name``, one name for all:

    python benchmarks/leak_cycles.py [--cycles 1000] [--warmup 20] [--same-name]

One cycle is what a parameter sweep with fmpy does: ``FMU2Slave(...)`` (loads the binary),
``instantiate``, ``setupExperiment``, ``enter/exitInitializationMode``, one ``doStep``,
``terminate``, ``freeInstance`` (frees the instance and unloads the binary). The resident set
size (RSS, /proc/self/statm) and the number of memory maps (/proc/self/maps) are read after
the warm-up cycles and after the measured ones.
Target: < 2 MB growth per 1000 cycles with the shim. Memory is noisy: read the ratios.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_MB = 2.0  # growth allowed per 1000 cycles [MB]






def measure(fmu: str, cycles: int, warmup: int, same_name: bool = False) -> dict:
    """Run the cycles in this process; return RSS [B] and map count before/after."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from rigs.outputs.procstat import map_count, rss_bytes

    unzipped = extract(fmu)
    md = read_model_description(unzipped)

    count = [0]

    def cycle():
        count[0] += 1
        name = "leak" if same_name else f"leak#{count[0]}"
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(0.0, 1e-3)
        s.terminate()
        s.freeInstance()

    for _ in range(warmup):
        cycle()
    before, maps = rss_bytes(), map_count()
    for _ in range(cycles):
        cycle()
    shutil.rmtree(unzipped, ignore_errors=True)
    return {"before": before, "after": rss_bytes(), "maps_before": maps,
            "maps_after": map_count()}


def run_child(fmu: Path, cycles: int, warmup: int, same_name: bool) -> dict:
    """:func:`measure` in a fresh interpreter (each FMU and variant starts from zero)."""
    out = subprocess.run([sys.executable, __file__, "--child", str(fmu), "--cycles",
                          str(cycles), "--warmup", str(warmup)]
                         + (["--same-name"] if same_name else []), capture_output=True,
                         text=True, timeout=1800, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--same-name", action="store_true",
                    help="one instance name for every cycle (default: a new one each)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.child, args.cycles, args.warmup, args.same_name)))
        return 0

    sys.path.insert(0, str(ROOT))
    import build_fmus

    with tempfile.TemporaryDirectory(prefix="golfrig_leak_") as tmp:
        variants = {"shim": build_fmus.build(Path(tmp, "shim"), force=True),
                    "plain pythonfmu": build_fmus.build(Path(tmp, "plain"), force=True,
                                                        shim=False)}
        names = "one instance name" if args.same_name else "a new instance name per cycle"
        print(f"{args.cycles} instantiate/free cycles through fmpy (after {args.warmup} "
              f"warm-up cycles, {names}), RSS and memory-map growth:")
        print(f"{'FMU':<12} {'binary':<16} {'growth [MB]':>12} {'per cycle [kB]':>15} "
              f"{'maps':>6}")
        growth = {}
        for variant, fmus in variants.items():
            for name, fmu in fmus.items():
                if name not in ("plant", "controller"):
                    continue  # the HIL stub needs a robot to initialise
                r = run_child(fmu, args.cycles, args.warmup, args.same_name)
                g = r["after"] - r["before"]
                growth[(variant, name)] = g
                print(f"{name:<12} {variant:<16} {g / 1e6:>12.2f} "
                      f"{g / args.cycles / 1e3:>15.2f} "
                      f"{r['maps_after'] - r['maps_before']:>+6d}")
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
