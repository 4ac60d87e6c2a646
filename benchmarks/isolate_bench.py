"""What ``--isolate`` costs (issue 27 item 2): the plant FMU in a child process
(:mod:`rigs.plants.isolate`) against the same plant in the rig's process.

    python benchmarks/isolate_bench.py [--t-end 2] [--repeat 3]

For the vendor plant (the AcmeArm C FMU of tests/fixtures, through its SSP mapping) and
golfrig's own plant FMU, it co-simulates the same fixed-plan swing in process (the general
link: what a vendor plant always runs; for golfrig's plant also the default, compiled
loop) and isolated, checks the tables are equal bit for bit, and prints the best-of
``--repeat`` loop time per macro step and the setup time (an isolated run's includes
starting its child: a fork of the fork server, and loading the FMU there).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.plan.scenarios import fmu_parameters, paper_scenario  # noqa: E402
from rigs.plants.isolate import IsolatedSlave  # noqa: E402
from rigs.plants.mapping import load_mapping  # noqa: E402


def _vendor(out):
    spec = importlib.util.spec_from_file_location("bv", ROOT / "tests/fixtures/build_vendor.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.build_vendor(out, 2), load_mapping(mod.MAPPING)


def _best(runs):
    steps = [r.meta["steps_done"] for r in runs]
    return (min(r.seconds["loop"] / n for r, n in zip(runs, steps)) * 1e6,
            min(r.seconds["setup"] for r in runs) * 1e3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    sc = paper_scenario("planned", v_x=22.0, t_end=a.t_end)
    sc.pc = sc.pc._replace(E_margin=1.011)
    pp, cp = fmu_parameters(sc)
    with tempfile.TemporaryDirectory(prefix="golfrig_iso_") as tmp:
        fmus = build_fmus.build(Path(tmp) / "fmus")
        acme, mapping = _vendor(Path(tmp) / "vendor")
        cases = [("vendor AcmeArm (C)", acme, dict(mapping=mapping), [("in process", {})]),
                 ("golfrig plant", fmus["plant"], dict(plant_params=pp),
                  [("in process, compiled loop", {}),
                   ("in process, general link", dict(loop="general"))])]
        print(f"{a.t_end} s swings, h = 1 ms, best of {a.repeat}:")
        print(f"{'plant':<20} {'run':<28} {'us/step':>8} {'setup ms':>9}")
        for name, plant, kw, ways in cases:
            ways = ways + [("isolated", dict(plant_slave=IsolatedSlave))]
            ref = None
            for how, extra in ways:
                runs = [cosimulate(plant, fmus["controller"], t_end=a.t_end,
                                   controller_params=cp, **kw, **extra)
                        for _ in range(a.repeat)]
                assert all(r.error is None for r in runs), runs[0].error
                ref = ref if ref is not None else runs[0].data.tobytes()
                same = all(r.data.tobytes() == ref for r in runs)
                us, ms = _best(runs)
                print(f"{name:<20} {how:<28} {us:>8.1f} {ms:>9.1f}"
                      + ("" if same else "  TABLE DIFFERS"), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
