"""The compiled core in use (issue 13 item 2): the FMUs and the sampled reference run the
maths compiled when the core is there, and give what the pure-Python maths give.

* The 6 s swing through ``rigs.master`` and the two pythonfmu FMUs, planned and literal:
  with the compiled core and with ``GOLFRIG_CCORE=off`` (the Python oracle) every column
  of the result table agrees to 1e-12 (bit for bit in practice), and each FMU's log says
  which maths it ran, so the comparison cannot pass by running Python twice.
* The choice follows the environment from one run to the next in one process (the shim
  reuses a reset instance, whose Python object was made at the previous run's free).
* A ``GOLFRIG_CCORE`` that names no library falls back to the Python maths.
* :func:`rigs.reference.simulate_sampled` (the planner's inner simulation) gives the same
  rows on the compiled core as on the Python functions, also for a non-ideal true plant.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmu_src.params import plant_params
from rigs.fmu_cache import FmuCache
from rigs.master import cosimulate
from rigs.reference import compiled_core, simulate_sampled
from rigs.scenarios import fmu_parameters, paper_scenario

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
