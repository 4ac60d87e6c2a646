"""Soak benchmark: thousands of co-simulated swings in one process, RSS and memory maps.

A campaign runs many swings in one process. Each swing used to leave ~0.9 MB of RSS and
26 memory maps behind (each run unzipped the FMUs into a new folder and loaded a new copy
of their binaries), until the process hit the kernel's map limit after ~2,500 swings and
aborted. Now the FMUs are unzipped once per process (rigs.cosim.fmu_cache) and the shim reuses
its parked instances whatever their name. This script measures it:

    python benchmarks/soak.py [--swings 10000] [--t-end 0.05] [--warmup 100]

It builds the FMUs into a temp folder, runs ``--warmup`` swings, reads RSS
(/proc/self/statm) and the number of lines of /proc/self/maps, runs the rest and prints the
growth every ``--every`` swings and at the end. Target (issue 9): RSS growth < 20 MB after
the warm-up and no growth of the map count, over 10,000 swings. The first swing's result
is compared with every ``--every``-th one (the same run must give the same rows, bit for
bit). Memory is noisy: read the trend, not one number. Not a test (no timed or memory
assertion in the suite; ``tests/cosim/test_soak.py`` bounds a short run).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import build_fmus  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.outputs.procstat import map_count, rss_bytes  # noqa: E402
from rigs.plan.scenarios import fmu_parameters, paper_scenario  # noqa: E402

TARGET_MB = 20.0  # RSS growth allowed after the warm-up [MB]






def map_limit() -> int | None:
    """The kernel's per-process map limit (vm.max_map_count), if readable."""
    try:
        return int(Path("/proc/sys/vm/max_map_count").read_text())
    except (OSError, ValueError):
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--swings", type=int, default=10_000, help="swings after the warm-up")
    ap.add_argument("--warmup", type=int, default=100, help="swings before the baseline")
    ap.add_argument("--t-end", type=float, default=0.05, help="simulated time per swing [s]")
    ap.add_argument("--h", type=float, default=1e-3, help="macro step [s]")
    ap.add_argument("--every", type=int, default=1000, help="print every N swings")
    a = ap.parse_args(argv)
    sc = paper_scenario("planned", h=a.h, t_end=a.t_end)
    sc.pc = sc.pc._replace(E_margin=1.011)  # fixed: the planner is not what is measured
    pp, cp = fmu_parameters(sc)
    with tempfile.TemporaryDirectory(prefix="golfrig_soak_") as tmp:
        fmus = build_fmus.build(Path(tmp), force=True)

        def swing():
            r = cosimulate(fmus["plant"], fmus["controller"], t_end=a.t_end, h=a.h,
                           plant_params=pp, controller_params=cp)
            if r.error is not None:
                raise SystemExit(f"swing failed: {r.error}")
            return r.data

        first = swing()
        for _ in range(a.warmup - 1):
            swing()
        rss0, maps0, t0 = rss_bytes(), map_count(), time.perf_counter()
        print(f"{a.swings} swings of {a.t_end} s (h = {a.h} s) after {a.warmup} warm-up "
              f"swings; baseline RSS {rss0 / 1e6:.1f} MB, {maps0} maps "
              f"(limit {map_limit()})")
        print(f"{'swings':>8} {'RSS [MB]':>9} {'growth [MB]':>12} {'per swing [kB]':>15} "
              f"{'maps':>6} {'ms/swing':>9}")
        same = True
        for i in range(1, a.swings + 1):
            data = swing()
            if i % a.every == 0 or i == a.swings:
                same = same and data.tobytes() == first.tobytes()
                g = rss_bytes() - rss0
                print(f"{i:>8} {rss_bytes() / 1e6:>9.1f} {g / 1e6:>12.2f} {g / i / 1e3:>15.2f} "
                      f"{map_count():>6} {1e3 * (time.perf_counter() - t0) / i:>9.2f}",
                      flush=True)
        growth = (rss_bytes() - rss0) / 1e6
        dmaps = map_count() - maps0
    ok = growth < TARGET_MB and dmaps <= 0
    print(f"RSS growth {growth:.2f} MB (target < {TARGET_MB} MB), map count change {dmaps:+d} "
          f"(target <= 0): {'meets' if ok else 'MISSES'} the target; every sampled swing "
          f"{'equals' if same else 'DIFFERS FROM'} the first, bit for bit")
    return 0


if __name__ == "__main__":
    sys.exit(main())
