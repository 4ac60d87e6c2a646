"""Benchmark: the co-simulated swing's real-time factor and its cost against the references.

Prints ratios measured in one run (machines here are shared and noisy; never assert them):

    real-time factor = simulated time / wall time of ``rigs.master.cosimulate``
    cosim / sampled  = wall time of the co-simulation / the monolithic sampled reference
    cosim / solve_ivp = ... / the continuous solve_ivp reference

Target (issue 2): real-time factor >= 20 at a 1 ms macro step on the 2-core machine.
The last line measures the floor of any pythonfmu co-simulation here: two *empty*
pythonfmu FMUs making the same FMI calls per step through fmpy.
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

_EMPTY_SLAVE = """
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class GolfrigEmptySlave(Fmi2Slave):
    # the same interface shape as golfrig's FMUs, and no model at all
    def __init__(self, **kw):
        super().__init__(**kw)
        self.x, self.u, self.i, self.b = 0.0, 0.0, 0, False
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Integer("i", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("b", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def do_step(self, t, h):
        return True
"""


def empty_loop_floor(tmp: Path, n: int, repeat: int) -> float:
    """Wall time [s] of the master's 8 FMI calls per step on two *empty* pythonfmu FMUs
    through fmpy's public API: the floor of any pythonfmu co-simulation on this machine."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from pythonfmu import FmuBuilder

    script = tmp / "golfrig_empty_slave.py"
    script.write_text(_EMPTY_SLAVE)
    fmu = FmuBuilder.build_FMU(script, dest=tmp / "empty")
    sys.modules.pop(script.stem, None)
    md = read_model_description(str(fmu))
    slaves = []
    for name in ("p", "c"):
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), unzipdir=str(tmp / name)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves.append(s)
    p, c = slaves

    def loop():
        for k in range(n):
            y = p.getReal([0])
            c.setReal([1], y)
            u = c.getReal([0])
            c.getInteger([2])
            c.getBoolean([3])
            p.setReal([1], u)
            p.doStep(k * 1e-3, 1e-3)
            c.doStep(k * 1e-3, 1e-3)
    w = timed(loop, repeat)
    for s in slaves:
        s.terminate()
        s.freeInstance()
    return w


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
        w_e = empty_loop_floor(Path(tmp), n, a.repeat)
    print(f"macro step {a.h * 1e3:g} ms, {n} steps, {a.t_end} s simulated, median of "
          f"{a.repeat}")
    print(f"co-simulation (2 FMUs, fmpy):  {w_co:7.3f} s  {1e6 * w_co / n:7.1f} us/step  "
          f"real-time factor {a.t_end / w_co:6.1f}  (target >= 20)")
    print(f"sampled reference (no FMI):    {w_s:7.3f} s  {1e6 * w_s / n:7.1f} us/step  "
          f"real-time factor {a.t_end / w_s:6.1f}")
    print(f"continuous reference (DOP853): {w_c:7.3f} s")
    print(f"floor: 2 empty pythonfmu FMUs: {w_e:7.3f} s  {1e6 * w_e / n:7.1f} us/step  "
          f"real-time factor {a.t_end / w_e:6.1f}  (same 8 FMI calls a step, no model)")
    print(f"ratio cosim / sampled reference   = {w_co / w_s:5.2f}")
    print(f"ratio cosim / continuous reference = {w_co / w_c:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
