"""The Python -> C translator (``native/codegen.py``) and the compiled core it feeds
(``fmu_src/runtime/ccore.py``, issue 13 item 2): the generated C agrees with the Python it is
generated from, and the translator refuses what it cannot translate, naming file and line.

Tier: the generated C compiled with the system compiler and loaded with ctypes; the pure
Python functions of ``fmu_src`` are the oracle.
"""

from __future__ import annotations

import ast
import math
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmu_src.model.control import ModelError, control_law, polynomial  # noqa: E402
from fmu_src.model.integrate import plant_outputs, plant_step, substeps  # noqa: E402
from fmu_src.model.kinematics import SingularPostureError  # noqa: E402
from fmu_src.model.params import controller_params, plant_params  # noqa: E402
from fmu_src.runtime import ccore  # noqa: E402
from native import c_types, codegen  # noqa: E402
from native.native_fmu import build_ccore  # noqa: E402

TOL = 1e-12  # issue 13: the compiled core agrees with the Python to 1e-12


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    lib = build_ccore(tmp_path_factory.mktemp("ccore") / "golfrig_ccore.so")
    c = ccore.load(lib)
    assert c is not None
    return c


def _close(a, b) -> float:
    """Largest |a - b| over two (nested) tuples of numbers, with equal structure."""
    if isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b) and type(a) is type(b)
        return max((_close(x, y) for x, y in zip(a, b)), default=0.0)
    assert type(a) is type(b), (a, b)
    return 0.0 if a == b else abs(a - b)


def _swing(law, step, pc, pm, p, h=1e-3, n_steps=6000):
    """The closed loop of the 6 s swing on bare functions (Gauss-Seidel, as the master)."""
    x, lag, prev = (0.0, 0.0, -0.01, 0.0), (0.0, 0.0), None
    poly = polynomial(pc, pm)
    rows = []
    for _ in range(n_steps):
        out = law(*x, pc, pm, poly, prev)
        x, lag, applied = step(x, lag, out.tau1, out.tau2, p, h, 1)
        prev = (out.tau1, out.tau2, h)
        rows.append(tuple(out) + x + applied[:2])
    return rows


@pytest.mark.parametrize("mode", [1.0, 0.0], ids=["planned", "literal"])
def test_compiled_swing_agrees_with_the_python(core, mode):
    pc, pm = controller_params(mode=mode), plant_params()
    py = _swing(control_law, plant_step, pc, pm, pm)
    cc = _swing(core.control_law, core.plant_step, pc, pm, pm)
    diff = max(max(abs(a - b) for a, b in zip(r, s)) for r, s in zip(py, cc))
    assert diff <= TOL, diff
    assert max(abs(r[2]) for r in py) > 1.0  # the pseudo link swung (not a resting arm)


NON_IDEAL = dict(tau_c1=0.3, tau_c2=0.05, tau_s1=0.5, tau_s2=0.1, motor_lag=0.004,
                 encoder_counts=4096.0, c_stop=0.2)


@pytest.mark.parametrize("params", [{}, NON_IDEAL, {"variant": "heavy"}],
                         ids=["ideal", "non-ideal", "heavy"])
def test_plant_functions_agree(core, params):
    p = plant_params(**params)
    for k in range(60):
        x = (math.sin(k) * 3.0, -2.2 + 0.075 * k, 8.0 * math.cos(k), 20.0 * math.sin(3 * k))
        lag = (5.0 * math.sin(k), -1.0)
        for h, hmax in ((1e-3, 1e-3), (2.5e-3, 1e-3)):
            n = substeps(h, hmax)
            assert core.substeps(h, hmax) == n
            a = plant_step(x, lag, 150.0 * math.sin(k), 12.0 * math.cos(k), p, h, n)
            b = core.plant_step(x, lag, 150.0 * math.sin(k), 12.0 * math.cos(k), p, h, n)
            assert all(map(math.isfinite, a[0])), (x, a)  # inside the model's domain
            assert _close(a, b) <= TOL
        assert _close(plant_outputs(x, p), core.plant_outputs(x, p)) <= 2e-15  # hypot


def test_control_law_agrees_with_and_without_a_previous_command(core):
    pm = plant_params()
    for mode, hold in ((1.0, 0.0), (1.0, 0.0095), (0.0, 0.0)):
        pc = controller_params(mode=mode, alloc_hold_T=hold)
        poly = polynomial(pc, pm)
        assert _close(poly, core.polynomial(pc, pm)) == 0.0
        for k in range(80):
            th = (-2.0 + 0.06 * k, -2.2 + 0.05 * k, 10.0 * math.sin(k), 30.0 * math.cos(k))
            for prev in (None, (40.0 * math.sin(k), 3.0, 1e-3)):
                a = control_law(*th, pc, pm, poly, prev)
                b = core.control_law(*th, pc, pm, poly, prev)
                assert _close(a, b) <= TOL, (th, prev, a, b)


def test_raises_what_the_python_raises(core):
    pm = plant_params(l1=1.0, l2=1.0)  # l1 = l2: theta2 = pi puts the head on the shoulder
    pc = controller_params()
    poly = polynomial(pc, pm)
    with pytest.raises(SingularPostureError) as py_exc:
        control_law(0.0, math.pi, -0.01, 0.0, pc, pm, poly)
    with pytest.raises(SingularPostureError) as c_exc:
        core.control_law(0.0, math.pi, -0.01, 0.0, pc, pm, poly)
    assert str(c_exc.value) == str(py_exc.value)  # the same message, floats as repr
    pm = plant_params(I2=1e-6, lc2=0.4, m2=2.0)  # a1 < 0 (model R11), literal law
    pc = controller_params(mode=0.0)
    poly = polynomial(pc, pm)
    with pytest.raises(ModelError) as py_exc:
        control_law(-1.0, 0.0, 0.0, 30.0, pc, pm, poly)
    with pytest.raises(ModelError) as c_exc:
        core.control_law(-1.0, 0.0, 0.0, 30.0, pc, pm, poly)
    assert str(c_exc.value) == str(py_exc.value)


def test_the_pythonfmu_fmus_ship_a_loadable_core(built_fmus, tmp_path):
    for name in ("plant", "controller"):
        with zipfile.ZipFile(built_fmus[name]) as z:
            z.extractall(tmp_path / name)
        lib = tmp_path / name / "resources" / "golfrig_ccore" / "linux64" / "golfrig_ccore.so"
        core = ccore.load(lib)
        assert core is not None, name
        p = plant_params()
        x = (0.1, 0.2, 0.3, 0.4)
        assert core.plant_step(x, (0.0, 0.0), 1.0, 0.5, p, 1e-3, 1) == \
            plant_step(x, (0.0, 0.0), 1.0, 0.5, p, 1e-3, 1)


def test_load_falls_back_to_none(tmp_path, monkeypatch):
    monkeypatch.delenv("GOLFRIG_CCORE", raising=False)
    assert ccore.load(tmp_path / "missing.so") is None  # no library: the Python path
    bad = tmp_path / "golfrig_ccore.so"
    bad.write_bytes(b"not a shared library")
    assert ccore.load(bad) is None


def test_generation_is_deterministic_and_names_its_source():
    h1, c1 = codegen.generate()
    h2, c2 = codegen.generate()
    assert (h1, c1) == (h2, c2)
    assert "GENERATED by native/codegen.py" in c1
    for name in ("golfrig_control_law", "golfrig_plant_step", "golfrig_polynomial"):
        assert name in h1


BAD_SOURCES = {
    "while loop": ("def bad(x):\n    while x > 0.0:\n        x -= 1.0\n    return x\n",
                   "statement While", 2),
    "dict": ("def bad(x):\n    d = {}\n    return x\n", "expression Dict", 2),
    "unknown call": ("def bad(x):\n    return print(x)\n", "a call of print()", 2),
    "reserved name": ("def bad(x):\n    double = x\n    return double\n", "'double'", 2),
}


@pytest.mark.parametrize("case", BAD_SOURCES, ids=list(BAD_SOURCES))
def test_untranslatable_code_fails_loudly_with_file_and_line(case):
    src, what, line = BAD_SOURCES[case]
    gen = codegen.Generator()
    node = ast.parse(src).body[0]
    gen.funcs["bad"] = c_types.Func("dynamics", "bad", node, "fmu_src/bad.py")
    with pytest.raises(c_types.CodegenError) as exc:
        gen.generate(roots=[("dynamics", "bad", (c_types.F,))])
    msg = str(exc.value)
    assert f"fmu_src/bad.py:{line}: bad:" in msg and what in msg, msg
