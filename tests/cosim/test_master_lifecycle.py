"""The master's result table, its stop hook and the CSV writer (issue 9, items 3, 5, 9).

* the result is one preallocated table written row by row: a long run equals the sampled
  monolithic reference (which builds its rows as a list), bit for bit;
* ``should_stop`` ends a run cleanly: the rows so far kept and written, nothing left in the
  temp dir, the instances freed (the next run works and gives the same rows);
* ``write_csv`` is atomic: two processes writing one path never leave a mixed or truncated
  file.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rigs.cosim.fmu_cache import FmuCache
from rigs.cosim.master import cosimulate
from rigs.cosim.results import DTYPE, read_csv, write_csv
from rigs.plan.reference import simulate_sampled
from rigs.plan.scenarios import fmu_parameters, paper_scenario

ROOT = Path(__file__).resolve().parents[2]
H = 1e-3


def _scenario(t_end):
    sc = paper_scenario("planned", h=H, t_end=t_end)
    sc.pc = sc.pc._replace(E_margin=1.011)  # fixed: no planner run needed
    return sc


def test_long_run_table_equals_the_list_built_reference(built_fmus):
    # 10 s: the swing, the impact, and 8 s of settled hold (10,001 rows)
    sc = _scenario(10.0)
    pp, cp = fmu_parameters(sc)
    res = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=sc.t_end, h=H,
                     plant_params=pp, controller_params=cp)
    ref = simulate_sampled(sc.pc, sc.pm, sc.setup, h=H, t_end=sc.t_end)
    assert res.error is None and res.data.dtype == DTYPE
    assert len(res.data) == len(ref) == 10_001
    # the same float operations in the same order (docs/style.md practice 8): the table the
    # master fills in place must hold exactly the values of the list-built reference, in
    # every column (measured: identical over 30 s)
    for name in DTYPE.names:
        assert res.data[name].tobytes() == ref[name].tobytes(), name


def test_should_stop_keeps_rows_writes_csv_and_leaves_nothing(built_fmus, tmp_path,
                                                              monkeypatch):
    n = 25  # the hook says stop on its (n+1)-th call, i.e. after n completed steps
    sc = _scenario(1.0)
    pp, cp = fmu_parameters(sc)
    private_tmp = tmp_path / "tmp"  # the temp dir of this test only (others may use /tmp)
    private_tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private_tmp))
    calls = []

    def should_stop():
        calls.append(1)
        return len(calls) > n

    out = tmp_path / "out" / "swing.csv"
    with FmuCache(tmp_path / "fmus") as cache:
        res = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=sc.t_end, h=H,
                         plant_params=pp, controller_params=cp, out_csv=out,
                         should_stop=should_stop, fmu_cache=cache)
        assert res.interrupted and res.failed is None
        assert res.error == f"interrupted at t = {n * H:.6g} s"
        assert res.meta["steps_done"] == n and len(calls) == n + 1  # asked once per step
        assert len(res.data) == n + 1  # x_0 .. x_n
        # the kept rows own their memory: the unused preallocated rows are released
        assert res.data.base is None and res.data.nbytes == (n + 1) * DTYPE.itemsize
        back = read_csv(out)
        assert back.tobytes() == res.data.tobytes()  # repr round-trip: exact
        assert [p.name for p in out.parent.iterdir()] == ["swing.csv"]  # no temp file left
        assert list(private_tmp.iterdir()) == []  # no golfrig_* folder left behind
        # the instances were freed: the same FMUs run again, and the stopped run's rows are
        # exactly the first rows of a full run
        full = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=sc.t_end,
                          h=H, plant_params=pp, controller_params=cp, fmu_cache=cache)
    assert full.error is None and not full.interrupted
    assert full.data[: n + 1].tobytes() == res.data.tobytes()


_WRITER = """
import sys
import numpy as np
from rigs.cosim.results import DTYPE, write_csv
value, path, times = float(sys.argv[1]), sys.argv[2], int(sys.argv[3])
d = np.zeros(20_000, dtype=DTYPE)
d["time"] = np.arange(len(d)) * 1e-3
d["theta1"] = value
for _ in range(times):
    write_csv(path, d, {"writer": value})
"""


def test_two_processes_writing_one_csv_never_mix(tmp_path):
    path = tmp_path / "swing.csv"
    # 20,000 rows (~2 MB, tens of ms per write) written 6 times by each of two processes at
    # once: with a plain open("w") both truncate and write the same file at their own
    # offsets, and a reader sees partial files
    procs = [subprocess.Popen([sys.executable, "-c", _WRITER, str(v), str(path), "6"],
                              cwd=ROOT) for v in (1.0, 2.0)]
    seen = set()
    while any(p.poll() is None for p in procs):
        if path.exists():
            d = read_csv(path)  # every version a reader can open parses completely...
            assert len(d) == 20_000
            vals = set(np.unique(d["theta1"]).tolist())
            assert vals in ({1.0}, {2.0})  # ...and comes from one writer only
            seen |= vals
        time.sleep(0.005)
    assert all(p.returncode == 0 for p in procs)
    final = read_csv(path)
    assert len(final) == 20_000 and set(np.unique(final["theta1"]).tolist()) in ({1.0}, {2.0})
    assert np.array_equal(final["time"], np.arange(20_000) * 1e-3)  # complete, in order
    assert [p.name for p in tmp_path.iterdir()] == ["swing.csv"]  # no temp file left


def test_write_csv_failure_leaves_the_old_file(tmp_path):
    path = tmp_path / "swing.csv"
    good = np.zeros(3, dtype=DTYPE)
    write_csv(path, good)
    before = path.read_bytes()

    # a table whose second column is text: the write fails after the header, half-way
    bad = np.array([(0.0, "x")], dtype=[("time", "f8"), ("note", "U5")])
    try:
        write_csv(path, bad)
    except TypeError:
        pass
    else:
        raise AssertionError("the failing write did not raise")
    assert path.read_bytes() == before  # the complete old result survives
    assert [p.name for p in tmp_path.iterdir()] == ["swing.csv"]  # the temp file is gone


def test_a_controller_refusing_a_parameter_is_blamed_not_the_plant(built_fmus):
    # the controller's own message names the bad value; the master reports that FMU (it
    # used to say "plant" for every set-up call and mark the plant as failed)
    res = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=0.01, h=1e-3,
                     controller_params={"v_x": -5.0})
    assert res.failed == "controller", (res.failed, res.error)
    assert "v_x = -5" in res.error and "[controller]" in res.error
