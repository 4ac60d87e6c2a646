"""The compiled core in use (issue 13 item 2): the FMUs and the sampled reference run the
maths compiled when the core is there, and give what the pure-Python maths give.

* The 6 s swing through ``rigs.cosim.master`` and the two pythonfmu FMUs, planned and literal:
  with the compiled core and with ``GOLFRIG_CCORE=off`` (the Python oracle) every column
  of the result table agrees to 1e-12 (bit for bit in practice), and each FMU's log says
  which maths it ran, so the comparison cannot pass by running Python twice.
* The choice follows the environment from one run to the next in one process (the shim
  reuses a reset instance, whose Python object was made at the previous run's free).
* A ``GOLFRIG_CCORE`` that names no library falls back to the Python maths.
* :func:`rigs.plan.reference.simulate_sampled` (the planner's inner simulation) gives the same
  rows on the compiled core as on the Python functions, also for a non-ideal true plant.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src.model.params import plant_params
from rigs.cosim.core import compiled_core
from rigs.cosim.fmu_cache import FmuCache
from rigs.cosim.master import cosimulate
from rigs.plan.reference import simulate_sampled
from rigs.plan.scenarios import fmu_parameters, paper_scenario

TOL = 1e-12  # issue 13: compiled and Python maths agree to 1e-12 over the swing
COMPILED, PYTHON = "maths: the compiled core", "maths: the Python maths"


def _swing(fmus, cache, mode, t_end=6.0):
    sc = paper_scenario(mode, t_end=t_end)
    pp, cp = fmu_parameters(sc)
    r = cosimulate(fmus["plant"], fmus["controller"], t_end=t_end, plant_params=pp,
                   controller_params=cp, fmu_cache=cache)
    assert r.error is None, r.error
    return r


def _maths(log) -> dict:
    """role -> the maths line its FMU logged at exitInitializationMode."""
    out = {}
    for line in log:
        for role in ("plant", "controller"):
            if line.startswith(f"[{role}] ") and "maths: " in line:
                out[role] = line[line.index("maths: "):]
    return out


def _largest_difference(a, b) -> float:
    assert a.dtype == b.dtype and len(a) == len(b)
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in a.dtype.names)


@pytest.mark.parametrize("mode", ["planned", "literal"])
def test_swing_on_the_compiled_core_equals_the_python_maths(built_fmus, tmp_path,
                                                            monkeypatch, mode):
    cache = FmuCache(tmp_path / "cache")  # one cache: the shim reuses its instances
    monkeypatch.delenv("GOLFRIG_CCORE", raising=False)
    fast = _swing(built_fmus, cache, mode)
    monkeypatch.setenv("GOLFRIG_CCORE", "off")
    oracle = _swing(built_fmus, cache, mode)
    monkeypatch.delenv("GOLFRIG_CCORE")
    again = _swing(built_fmus, cache, mode)
    # which maths ran is the FMUs' own word, per run (the compiled core ships in the FMUs)
    for r, want in ((fast, COMPILED), (oracle, PYTHON), (again, COMPILED)):
        maths = _maths(r.log)
        assert set(maths) == {"plant", "controller"}, r.log
        assert all(m.startswith(want) for m in maths.values()), maths
    assert len(fast.data) == 6001 and np.ptp(fast.data["v_head"]) > 10.0  # a real swing
    assert _largest_difference(fast.data, oracle.data) <= TOL
    assert _largest_difference(fast.data, again.data) == 0.0  # deterministic


def test_a_missing_library_falls_back_to_python(built_fmus, tmp_path, monkeypatch):
    cache = FmuCache(tmp_path / "cache")
    monkeypatch.setenv("GOLFRIG_CCORE", "off")
    oracle = _swing(built_fmus, cache, "planned", t_end=0.5)
    monkeypatch.setenv("GOLFRIG_CCORE", str(tmp_path / "no_such_core.so"))
    r = _swing(built_fmus, cache, "planned", t_end=0.5)
    maths = _maths(r.log)
    assert all(m.startswith(f"{PYTHON} (no compiled core at") for m in maths.values()), maths
    assert _largest_difference(r.data, oracle.data) == 0.0  # the same Python maths


@pytest.mark.parametrize("mode", ["planned", "literal"])
@pytest.mark.parametrize("plant", [None, dict(motor_lag=0.004, tau_c1=0.02, tau_c2=0.02,
                                               c_stop=0.2)], ids=["model", "non-ideal"])
def test_sampled_reference_rows_equal_on_the_compiled_core(monkeypatch, mode, plant):
    monkeypatch.delenv("GOLFRIG_CCORE", raising=False)
    core, why = compiled_core()
    assert core is not None, why  # a C compiler is part of the build (the shim needs one)
    sc = paper_scenario(mode)
    pp = plant_params(**plant) if plant else None
    py = simulate_sampled(sc.pc, sc.model, sc.setup, t_end=1.2, plant=pp, core=None)
    cc = simulate_sampled(sc.pc, sc.model, sc.setup, t_end=1.2, plant=pp, core=core)
    assert len(py) == 1201 and np.ptp(py["theta1"]) > 0.1  # the arm moved
    assert _largest_difference(py, cc) <= TOL
    monkeypatch.setenv("GOLFRIG_CCORE", "off")
    assert compiled_core()[0] is None  # the documented way to force the Python path


def _both(monkeypatch, **kw):
    """``simulate_sampled(**kw)`` on the Python loop and on the compiled run: (table or
    exception, what the hooks saw) for each. ``stop_at``: the hook stops at the first row
    with time >= it; every row it is asked about and every progress call is recorded."""
    monkeypatch.delenv("GOLFRIG_CCORE", raising=False)
    core, why = compiled_core()
    assert core is not None, why
    stop_at, watch = kw.pop("stop_at", None), kw.pop("watch", False)
    out = []
    for c in (None, core):
        seen, calls = [], []

        def stop(row, seen=seen):
            seen.append(tuple(map(float, row)))
            return row[0] >= stop_at

        hooks = dict(stop=stop if stop_at is not None else None,
                     progress=(lambda k, n, calls=calls: calls.append((k, n))) if watch
                     else None)
        try:
            res = simulate_sampled(**kw, **hooks, core=c)
        except Exception as exc:  # noqa: BLE001 - compared below
            res = exc
        out.append((res, seen, calls))
    return out


@pytest.mark.parametrize("stop_at,watch", [(0.2, False), (0.255, False), (0.256, True),
                                           (9.0, True)],
                         ids=["in-chunk", "chunk-end", "next-chunk+progress", "never"])
def test_sampled_hooks_see_what_the_python_loop_shows_them(monkeypatch, stop_at, watch):
    # the compiled run asks the hooks after each 256-row chunk: the same rows, in the same
    # order, and the table ends on the same row (the chunk's later C steps are discarded)
    sc = paper_scenario("planned")
    (py, seen_py, calls_py), (cc, seen_cc, calls_cc) = _both(
        monkeypatch, pc=sc.pc, pm=sc.model, setup=sc.setup, t_end=0.6, stop_at=stop_at,
        watch=watch)
    want = min(int(round(stop_at * 1e3)) + 1, 601)
    assert len(py) == len(cc) == want  # stopped on the row the hook named (or ran out)
    assert _largest_difference(py, cc) == 0.0  # bit for bit
    # every row asked once, in order, but the run's last (the loop ends there anyway)
    assert seen_py == seen_cc and len(seen_py) == min(want, 600)
    assert calls_py == calls_cc and len(calls_py) == (want - 1 if watch else 0)


def test_sampled_failures_are_the_python_loops(monkeypatch):
    from fmu_src.model.kinematics import SingularPostureError
    from fmu_src.model.params import controller_params, plant_setup
    from rigs.plan.reference import SimulationError

    # a diverging run (10 ms substeps over a stop contact): the same message and partial
    # rows; then a hook that stops on the row before the failing step: no error at all
    pm, pc = plant_params(), controller_params(mode=0.0)
    kw = dict(pc=pc, pm=pm, setup=plant_setup(h_int_max=1e-2), h=0.02, t_end=3.0)
    (py, *_), (cc, *_) = _both(monkeypatch, **kw)
    assert isinstance(py, SimulationError) and type(cc) is type(py)
    assert str(cc) == str(py) and "not finite" in str(py)
    assert _largest_difference(py.partial, cc.partial) == 0.0 and len(py.partial) > 1
    last = float(py.partial["time"][-1])
    (py, *_), (cc, *_) = _both(monkeypatch, **kw, stop_at=last - 1e-9)
    assert not isinstance(py, Exception) and len(py) == len(cc)
    assert _largest_difference(py, cc) == 0.0 and abs(float(cc["time"][-1]) - last) < 1e-12
    # the law raising on the first row (the head on the shoulder): the same exception
    pm = plant_params(l1=1.0, l2=1.0)
    (py, *_), (cc, *_) = _both(monkeypatch, pc=controller_params(), pm=pm,
                               setup=plant_setup(), x0=(0.0, math.pi, -0.01, 0.0), t_end=0.1)
    assert isinstance(py, SingularPostureError) and type(cc) is type(py)
    assert str(cc) == str(py)


@pytest.mark.parametrize("name,level,after", [("theta", 0.0, 0.0), ("dtheta2", 5.0, 0.3),
                                              ("E", 1e9, 0.0)],
                         ids=["impact", "other-column", "never"])
def test_a_crossing_stop_tested_in_c_ends_where_the_hook_would(monkeypatch, name, level,
                                                                after):
    # CrossingStop's test runs inside the compiled loop: the same last row as the Python
    # loop asking it row by row, and as the planner's own impact hook for theta
    from rigs.plan.planner import _stop_at_impact
    from rigs.plan.reference import CrossingStop

    monkeypatch.delenv("GOLFRIG_CCORE", raising=False)
    core, why = compiled_core()
    assert core is not None, why
    sc = paper_scenario("planned")
    pc = sc.pc._replace(E_margin=1.25, omega=8.0)
    kw = dict(pc=pc, pm=sc.model, setup=sc.setup, t_end=2.5)
    hooks = [CrossingStop(name, level, after) for _ in range(2)]
    py = simulate_sampled(**kw, stop=hooks[0], core=None)
    cc = simulate_sampled(**kw, stop=hooks[1], core=core)
    assert len(py) == len(cc) and _largest_difference(py, cc) == 0.0  # bit for bit
    assert hooks[0].last == hooks[1].last  # the hook left as if asked every row
    if name == "theta":  # the planner's hook stops on the same row (the impact's)
        ref = simulate_sampled(**kw, stop=_stop_at_impact(), core=None)
        assert 500 < len(ref) == len(cc) < 2501
    elif level > 1e8:
        assert len(cc) == 2501  # never met: the whole run
    else:
        hit = cc[name][-2] < level <= cc[name][-1] and cc["time"][-1] > after
        assert hit and len(cc) < 2501
