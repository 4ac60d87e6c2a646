"""Benchmark: the co-simulated swing's real-time factor and its cost against the references.

Prints ratios measured in one run (machines here are shared and noisy; never assert them):

    real-time factor = simulated time / wall time of ``rigs.master.cosimulate``
    cosim / sampled  = wall time of the co-simulation / the monolithic sampled reference
    cosim / solve_ivp = ... / the continuous solve_ivp reference

Target (issue 2): real-time factor >= 20 at a 1 ms macro step on the 2-core machine.
Usage: python benchmarks/benchmark_swing.py [--h 1e-3] [--t-end 6] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import build_fmus  # noqa: E402
from rigs.master import cosimulate  # noqa: E402
from rigs.reference import simulate_continuous, simulate_sampled  # noqa: E402
from rigs.scenarios import fmu_parameters, paper_scenario  # noqa: E402


def timed(fn, repeat):
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, default=1e-3, help="macro step [s] (default 1e-3)")
    ap.add_argument("--t-end", type=float, default=6.0, help="simulated time [s] (default 6)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case, median (default 3)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_fmus.build(out_dir=Path(tmp))
        sc = paper_scenario("planned", h=a.h, t_end=a.t_end)
        sc.pc = sc.pc._replace(E_margin=1.011)  # fixed: the planner is not what is timed
        pp, cp = fmu_parameters(sc)
        w_co = timed(lambda: cosimulate(fmus["plant"], fmus["controller"], t_end=a.t_end,
                                        h=a.h, plant_params=pp, controller_params=cp),
                     a.repeat)
        w_s = timed(lambda: simulate_sampled(sc.pc, sc.pm, sc.setup, h=a.h, t_end=a.t_end),
                    a.repeat)
        w_c = timed(lambda: simulate_continuous(sc.pc, sc.pm, sc.setup, t_end=a.t_end), 1)
    n = int(round(a.t_end / a.h))
    print(f"macro step {a.h * 1e3:g} ms, {n} steps, {a.t_end} s simulated, median of "
          f"{a.repeat}")
    print(f"co-simulation (2 FMUs, fmpy):  {w_co:7.3f} s  {1e6 * w_co / n:7.1f} us/step  "
          f"real-time factor {a.t_end / w_co:6.1f}  (target >= 20)")
    print(f"sampled reference (no FMI):    {w_s:7.3f} s  {1e6 * w_s / n:7.1f} us/step  "
          f"real-time factor {a.t_end / w_s:6.1f}")
    print(f"continuous reference (DOP853): {w_c:7.3f} s")
    print(f"ratio cosim / sampled reference   = {w_co / w_s:5.2f}")
    print(f"ratio cosim / continuous reference = {w_co / w_c:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
