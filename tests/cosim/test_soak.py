"""Many swings in one process: memory and memory maps stay flat (issue 9, item 1).

Each co-simulation used to unzip the FMUs into a new folder and load a new copy of their
binaries, which stayed mapped: ~0.9 MB of RSS and 26 memory maps per swing, until the
kernel's map limit aborted the process after ~2,500 swings. Now each FMU is unzipped once
per process (rigs.cosim.fmu_cache) and the shim hands its parked instances to the next
fmi2Instantiate whatever the instance name. ``benchmarks/soak.py`` runs 10,000 swings;
this test runs 300 and bounds the growth.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np

from rigs.cosim.fmu_cache import FmuCache
from rigs.cosim.master import cosimulate
from rigs.cosim.slave import Slave
from rigs.outputs.procstat import map_count, rss_bytes
from rigs.plan.scenarios import fmu_parameters, paper_scenario

H = 1e-3
T_END = 0.02  # s: 20 macro steps are enough to make every FMI call of a swing
WARMUP = 150  # swings before the baseline: first loads, the allocator's and the shim pool's
#                warm-up (RSS rises ~1.5 MB over the first ~100 swings, then stays flat)
SWINGS = 300






def _params():
    sc = paper_scenario("planned", h=H, t_end=T_END)
    sc.pc = sc.pc._replace(E_margin=1.011)  # fixed: no planner run needed
    return fmu_parameters(sc)


def _soak(plant: str, controller: str) -> dict:
    """The swings of the soak test, run in a fresh interpreter (the ``python -c`` child of
    test_300_swings_...): RSS and map growth over SWINGS swings after WARMUP, and whether
    the last swing's rows equal the first's."""
    pp, cp = _params()

    def swing():
        r = cosimulate(plant, controller, t_end=T_END, h=H, plant_params=pp,
                       controller_params=cp)
        assert r.error is None, r.error
        return r.data

    first = swing()
    for _ in range(WARMUP - 1):
        swing()
    rss0, maps0 = rss_bytes(), map_count()
    for _ in range(SWINGS):
        last = swing()
    return dict(d_rss=rss_bytes() - rss0, d_maps=map_count() - maps0,
                same=last.tobytes() == first.tobytes())


def test_300_swings_keep_rss_and_map_count_flat(built_fmus):
    # in a child process: this process's RSS also moves with what earlier tests left
    # running (threads of a Dask cluster, HIL sockets, the garbage collector's timing),
    # which failed the bound once in a full suite (3.1 MB) while the swings alone grow
    # ~0.4 kB each (benchmarks/soak.py)
    code = ("import json, sys; sys.path.insert(0, sys.argv[3]); import test_soak; "
            "print(json.dumps(test_soak._soak(sys.argv[1], sys.argv[2])))")
    here = Path(__file__).resolve().parent
    out = subprocess.run([sys.executable, "-c", code, str(built_fmus["plant"]),
                          str(built_fmus["controller"]), str(here)], capture_output=True,
                         text=True, timeout=300, cwd=here.parents[1])
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    d_rss, d_maps = res["d_rss"], res["d_maps"]
    # the same swing gives the same rows, bit for bit (no state carried over by the
    # reused, reset instances)
    assert res["same"]
    # the old leak was 26 maps per swing (7,800 here); 20 leaves room for the allocator
    # mapping a new arena or two (measured: 0 after the warm-up)
    assert d_maps < 20, f"{d_maps} new memory maps after {SWINGS} swings"
    # the old leak was ~900 kB per swing (270 MB here); without the shim's instance reuse
    # pythonfmu alone leaks ~25 kB per swing (7.5 MB here); 3 MB separates the two and
    # leaves room for allocator noise (measured: 0.2-0.7 MB over 2,000-10,000 swings)
    assert d_rss < 3e6, f"RSS grew {d_rss / 1e6:.2f} MB over {SWINGS} swings"


def test_cache_unzips_each_fmu_once_and_again_when_it_changes(built_fmus, tmp_path):
    pp, cp = _params()
    with FmuCache(tmp_path / "cache") as cache:
        for _ in range(3):
            r = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=T_END, h=H,
                           plant_params=pp, controller_params=cp, fmu_cache=cache)
            assert r.error is None, r.error
        assert cache.extractions == 2  # plant and controller, once each
        # a changed file is unzipped anew (the old folder is kept for live instances)
        copy = tmp_path / "plant_copy.fmu"
        copy.write_bytes(built_fmus["plant"].read_bytes())
        assert cache.get(copy).dir == cache.get(built_fmus["plant"]).dir  # same bytes
        with zipfile.ZipFile(copy, "a") as z:  # the same FMU plus one file: other bytes
            z.writestr("documentation/changed.txt", "rebuilt")
        assert cache.get(copy).dir != cache.get(built_fmus["plant"]).dir
        assert cache.extractions == 3
        root = cache.root
    assert not root.exists()  # close() removes every extracted folder (and the root it made)
    # a folder the caller already had keeps everything but the extractions
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "important.txt").write_text("keep")
    with FmuCache(mine) as cache:
        cache.get(built_fmus["plant"])
        assert len(list(mine.iterdir())) == 2
    assert [p.name for p in mine.iterdir()] == ["important.txt"]


def test_two_live_instances_of_one_fmu_are_independent(built_fmus):
    # two plants from the same unzipped folder at once (the second cannot take the first's
    # pooled instance): each must follow its own start state, as a plant run alone does
    log: list = []

    def run(slaves, n=50):
        outs = []
        for s, th in slaves:
            s.set("theta1_0", th)
            s.set("tau1", 0.0)
            s.set("tau2", 0.0)
            s.initialize(0.0, 1.0)
        getters = [s.getter(["theta1", "theta2", "dtheta1", "dtheta2"]) for s, _ in slaves]
        for k in range(n):
            for s, _ in slaves:
                s.do_step(k * H, H)
        outs = [np.array(g()) for g in getters]
        for s, _ in slaves:
            s.close()
        return outs

    a, b = (Slave(built_fmus["plant"], "plant", log) for _ in range(2))
    out_a, out_b = run([(a, 0.3), (b, -0.6)])
    alone_b, = run([(Slave(built_fmus["plant"], "plant", log), -0.6)])
    assert not any(" ERROR " in ln or " FATAL " in ln for ln in log), log
    assert out_a[0] != out_b[0]  # different start angles, different states
    # the same operations on the same start state: bit-identical, with or without a
    # second instance alive beside it
    assert out_b.tobytes() == alone_b.tobytes()
