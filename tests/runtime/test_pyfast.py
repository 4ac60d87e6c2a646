"""The flat Python generated from fmu_src (``fmu_src/runtime/pyfast.py``, issue 13): what the FMUs
run when no compiled core does (``GOLFRIG_CCORE=off``). The readable fmu_src functions
are the oracle and agree *bit for bit*: same floats, same result types, same exceptions
with the same messages, over whole swings in both modes, light and heavy, ideal and with
every non-ideal option (motor lag, dry friction, encoder quantisation, stop absorber),
with the RK4 substeps unrolled or looped. The generator refuses constructs it does not
handle, naming file and line; an FMU whose generation fails runs the readable functions
and logs why.

Tier: plain functions (the generator's output exec'd in this process), the two FMU
classes in-process, and the two pythonfmu FMUs through fmpy and ``rigs.cosim.master``.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from fmu_src.model.control import ModelError, control_law, polynomial
from fmu_src.model.integrate import plant_outputs, plant_step, rk4, substeps
from fmu_src.model.kinematics import SingularPostureError
from fmu_src.model.params import controller_params, plant_params, plant_setup
from fmu_src.model.signals import MODEL_PREFIX
from fmu_src.runtime import pyfast
from fmu_src.runtime.pygen import statements
from rigs.cosim.master import cosimulate
from rigs.plan.reference import simulate_sampled
from rigs.plan.scenarios import fmu_parameters, paper_scenario

ROOT = Path(__file__).resolve().parents[2]
#: every non-ideal option on, at levels the arm still swings with in both modes and
#: variants (tau_s1 = 0.5 N.m, test_codegen's, holds the light arm at the start)
NON_IDEAL = dict(tau_c1=0.1, tau_c2=0.02, tau_s1=0.15, tau_s2=0.03, motor_lag=0.004,
                 encoder_counts=4096.0, c_stop=0.2)
STOP = 120 * math.pi / 180  # both wrist stops start at +-120 deg (PLANT_TABLE defaults)


def _generated(f) -> bool:
    """Whether ``f`` is a function fmu_src.runtime.pyfast generated (not a readable one)."""
    return getattr(f, "__code__", None) is not None and \
        f.__code__.co_filename.startswith("<fmu_src.runtime.pyfast ")


def _loop(law, step, outputs, pc, model, p, h=1e-3, t_end=6.0):
    """The master's Gauss-Seidel loop on bare functions: the controller reads the plant's
    outputs (the encoders' angles), the plant steps with the command; one row per step."""
    n = substeps(h, plant_setup().h_int_max)
    poly = polynomial(pc, model)
    x, lag, prev = (0.0, 0.0, -0.01, 0.0), (0.0, 0.0), None
    rows = []
    for _ in range(int(round(t_end / h))):
        y = outputs(x, p)
        u = law(y[0], y[1], y[2], y[3], pc, model, poly, prev)
        x, lag, applied = step(x, lag, u[0], u[1], p, h, n)
        prev = (u[0], u[1], h)
        rows.append((y, tuple(u), x, lag, applied))
    return rows


def _same(a, b) -> bool:
    """Equal bit for bit, with the same types (NaN and -0.0 included: repr)."""
    return repr(a) == repr(b) and type(a) is type(b)


@pytest.mark.parametrize("robot", ["ideal", "non-ideal"])
@pytest.mark.parametrize("variant", ["light", "heavy"])
@pytest.mark.parametrize("mode", [1.0, 0.0], ids=["planned", "literal"])
def test_whole_swing_is_bit_identical_to_the_readable_functions(mode, variant, robot):
    pc = controller_params(mode=mode, theta_top=0.0)  # no top: a deep backswing, the stops
    model = plant_params(variant=variant)
    p = plant_params(variant=variant, **(NON_IDEAL if robot == "non-ideal" else {}))
    m = pyfast.Maths()
    want = _loop(control_law, plant_step, plant_outputs, pc, model, p)
    got = _loop(m.control_values, m.plant_step, m.plant_outputs, pc, model, p)
    assert m.failures == {} and m.generated == 3  # law, step, outputs: once each
    assert all(map(_generated, (m.control_values, m.plant_step, m.plant_outputs)))
    # the readable law returns a ControlOutput, the generated one the same plain values
    assert _same([(r[0], tuple(r[1]), *r[2:]) for r in want], got)
    assert max(abs(r[1][2]) for r in want) > 3.0  # the pseudo link swung (impact and on)
    assert min(r[2][1] for r in want) < -STOP  # the wrist entered the clockwise stop


@pytest.mark.parametrize("option", ["motor_lag", "dry friction", "encoder_counts", "c_stop"])
def test_each_non_ideal_option_alone_is_bit_identical(option):
    dry = {k: NON_IDEAL[k] for k in ("tau_c1", "tau_c2", "tau_s1", "tau_s2")}
    extra = dry if option == "dry friction" else {option: NON_IDEAL[option]}
    pc, model, p = controller_params(), plant_params(), plant_params(**extra)
    m = pyfast.Maths()
    want = _loop(control_law, plant_step, plant_outputs, pc, model, p, t_end=2.0)
    got = _loop(m.control_values, m.plant_step, m.plant_outputs, pc, model, p, t_end=2.0)
    assert m.failures == {}
    assert _same([(r[0], tuple(r[1]), *r[2:]) for r in want], got)
    # the option acted: the run differs from the ideal plant's
    ideal = _loop(control_law, plant_step, plant_outputs, pc, model, model, t_end=2.0)
    assert [r[2] for r in ideal] != [r[2] for r in want], option


@pytest.mark.parametrize("h, lag", [(2.5e-3, 0.0), (5e-3, 0.0), (5e-3, 0.004)],
                         ids=["3 substeps unrolled", "5 substeps looped", "lag, looped"])
def test_substeps_unrolled_or_looped_are_bit_identical(h, lag):
    n = substeps(h, 1e-3)
    assert (n > statements.UNROLL) == (h == 5e-3)  # both code shapes are exercised
    pc, p = controller_params(), plant_params(motor_lag=lag)
    m = pyfast.Maths()
    want = _loop(control_law, plant_step, plant_outputs, pc, p, p, h=h, t_end=2.0)
    got = _loop(m.control_values, m.plant_step, m.plant_outputs, pc, p, p, h=h, t_end=2.0)
    assert m.failures == {} and _same([(r[0], tuple(r[1]), *r[2:]) for r in want], got)
    x = (0.3, -2.3, 4.0, -9.0)  # rk4 as a root of its own (a state inside the stop)
    assert _same(rk4(x, 3.0, -1.0, p, h, n), m.rk4(x, 3.0, -1.0, p, h, n))


def _outcome(f, *args):
    try:
        r = f(*args)
    except Exception as exc:  # noqa: BLE001 - the exception is what is compared
        return type(exc), str(exc)
    return "ok", tuple(r) if isinstance(r, tuple) else r


def test_raises_what_the_readable_functions_raise():
    m = pyfast.Maths()
    inf, nan = math.inf, math.nan
    same_l = plant_params(l1=0.5, l2=0.5)  # theta2 = pi puts the head on the shoulder
    weak_a1 = plant_params(I2=1e-6, lc2=0.4, m2=2.0)  # a1 < 0: ModelError, literal (R11)
    seen = set()
    for pm, mode in ((same_l, 1.0), (same_l, 0.0), (weak_a1, 0.0), (plant_params(), 1.0)):
        pc = controller_params(mode=mode)
        poly = polynomial(pc, pm)
        for x in ((0.1, math.pi, 1.0, 2.0), (-1.0, 0.0, 0.0, 30.0), (inf, 0.1, 0.0, 0.0),
                  (0.1, nan, 0.0, 0.0), (0.1, 0.3, inf, -inf), (1.0, 2.9, 30.0, -40.0)):
            for prev in (None, (1.0, 2.0, 1e-3), (1.0, 2.0), (500.0, -50.0, 1e-3)):
                want = _outcome(control_law, *x, pc, pm, poly, prev)
                assert _same(_outcome(m.control_law, *x, pc, pm, poly, prev), want), (x, prev)
                seen.add(want[0])
            for tau, lag in (((1.0, 2.0), (0.0, 0.0)), ((inf, -inf), (0.0, 0.0)),
                             ((nan, 1.0), (0.0, 0.0)), ((1.0, 2.0), (1.0,))):
                want = _outcome(plant_step, x, lag, *tau, pm, 1e-3, 1)
                assert _same(_outcome(m.plant_step, x, lag, *tau, pm, 1e-3, 1), want), x
            assert _same(_outcome(m.plant_outputs, x[:3], pm), _outcome(plant_outputs, x[:3],
                                                                        pm))
    assert m.failures == {}
    # every kind of failure was met, so the comparison covered them
    assert {"ok", SingularPostureError, ModelError, ValueError} <= seen, seen


def test_a_parameter_change_regenerates_and_equal_values_reuse_the_cache():
    m = pyfast.Maths()
    x, p1, p2 = (0.2, -1.0, 3.0, 4.0), plant_params(), plant_params(m2=0.4)
    args = (x, (0.0, 0.0), 5.0, -2.0)
    assert _same(m.plant_step(*args, p1, 1e-3, 1), plant_step(*args, p1, 1e-3, 1))
    assert m.generated == 1 and _generated(m.plant_step)
    assert _same(m.plant_step(*args, p2, 1e-3, 1), plant_step(*args, p2, 1e-3, 1))
    assert m.generated == 2  # another parameter set: generated for it
    copy = p1._replace()  # equal values, another object: the cached code, a new guard
    assert copy is not p1
    assert _same(m.plant_step(*args, copy, 1e-3, 1), plant_step(*args, p1, 1e-3, 1))
    assert m.generated == 2
    assert _same(m.plant_step(*args, p1, 2e-3, 2), plant_step(*args, p1, 2e-3, 2))
    assert m.generated == 3  # h and n are specialised on too


def test_parameters_become_literals_and_branches_fold():
    p = plant_params()
    src, _ = pyfast.generate("plant_step", dict(p=p, h=1e-3, n=1))
    assert "p." not in src.split("return _miss")[1]  # no parameter read at run time
    assert repr(p.tau1_max) in src  # a field as its exact repr
    assert "_exp(" in src and "_tanh(" not in src  # the stops, no dry friction (off)
    wet, _ = pyfast.generate("plant_step", dict(p=plant_params(tau_c2=0.05), h=1e-3, n=1))
    assert "_tanh(" in wet  # dry friction on: its branch is generated
    # ((m2 * l1) * lc2) * sin(th2) is K * sin: the parameter-only prefix folded exactly
    assert repr(p.m2 * p.l1 * p.lc2) in src


def test_a_wrong_call_raises_what_python_raises_and_generation_stays_on():
    m, p, x = pyfast.Maths(), plant_params(), (0.1, 0.2, 0.3, 0.4)
    for args in ((x, (0.0, 0.0), 1.0, 2.0, p, 1e-3, 1, 9), (x, (0.0, 0.0), 1.0, 2.0, 5, 1e-3,
                                                            1), (x, (0.0, 0.0), 1.0, 2.0, p,
                                                                 1e-3, 1.0)):
        assert _same(_outcome(m.plant_step, *args), _outcome(plant_step, *args))
    assert m.failures == {} and m.generated == 0  # none of them reached the generator
    pc = controller_params()  # keywords as the readable function takes them
    assert tuple(m.control_law(0.1, 0.2, 0.3, 0.4, pc, p, prev=(1.0, 2.0, 1e-3))) == tuple(
        control_law(0.1, 0.2, 0.3, 0.4, pc, p, prev=(1.0, 2.0, 1e-3)))
    assert m.generated == 1 and _generated(m.control_law)


def test_the_owner_attribute_follows_the_generated_function():
    class Owner:
        pass

    o = Owner()
    m = pyfast.Maths(o, {"plant_step": "_step"})
    first = o._step
    assert not _generated(first)  # before a call: the stub that generates
    x, p = (0.1, 0.2, 0.3, 0.4), plant_params()
    assert _same(o._step(x, (0.0, 0.0), 1.0, 0.5, p, 1e-3, 1),
                 plant_step(x, (0.0, 0.0), 1.0, 0.5, p, 1e-3, 1))
    assert _generated(o._step) and o._step is m.plant_step


def test_a_failed_generation_logs_and_binds_the_readable_function():
    class Owner:
        pass

    o, logged = Owner(), []
    m = pyfast.Maths(o, {"control_values": "_law"}, logged.append,
                     sources=pyfast.Sources(()))  # no source text: generation must fail
    pc, pm = controller_params(), plant_params()
    poly = polynomial(pc, pm)
    got = o._law(0.0, 0.0, -0.01, 0.0, pc, pm, poly, None)
    assert tuple(got) == tuple(control_law(0.0, 0.0, -0.01, 0.0, pc, pm, poly, None))
    assert o._law is control_law and "control_values" in m.failures
    assert len(logged) == 1 and "generating control_values failed" in logged[0] \
        and "fmu_src.model.control" in logged[0] and "readable" in logged[0], logged


def test_a_step_size_changing_every_step_gives_up_generating_and_logs():
    logged = []
    m, p, x = pyfast.Maths(log=logged.append), plant_params(), (0.1, 0.2, 0.3, 0.4)
    n_sets = pyfast.THRASH[0]
    for k in range(n_sets + 3):  # a new h each call: a new function each call
        h = 1e-3 * (1.0 + 0.01 * k)
        assert _same(m.plant_step(x, (0.0, 0.0), 1.0, 0.5, p, h, 1),
                     plant_step(x, (0.0, 0.0), 1.0, 0.5, p, h, 1))
    assert m.generated == n_sets  # the last of them gave up: the readable runs since
    assert m.plant_step is plant_step and "plant_step" in m.failures
    assert len(logged) == 1 and "within" in logged[0] and "readable" in logged[0], logged


BAD = {
    "while loop": ("def bad(x):\n    while x > 0.0:\n        x -= 1.0\n    return x\n",
                   "the statement While", 2),
    "try": ("def bad(x):\n    try:\n        return x\n    except ValueError:\n"
            "        return 0.0\n", "the statement Try", 2),
    "dict": ("def bad(x):\n    d = {}\n    return x\n", "the expression Dict", 2),
    "lambda": ("def bad(x):\n    f = lambda y: y\n    return x\n", "the expression Lambda", 2),
    "unknown call": ("def bad(x):\n    return print(x)\n", "a call of 'print'", 2),
    "keyword argument": ("def bad(x):\n    return round(x, ndigits=2)\n",
                         "a call with keyword or starred arguments", 2),
    "return in a loop": ("def bad(x, n):\n    for _ in range(n):\n        if x > 1.0:\n"
                         "            return x\n        x = x * 2.0\n    return x\n",
                         "return inside a loop that is not unrolled", 2),
    "unbound name": ("def bad(x):\n    if x > 0.0:\n        y = 1.0\n    return y\n",
                     "the name 'y' where it may be unbound", 4),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_unsupported_code_fails_loudly_with_file_and_line(case):
    src, what, line = BAD[case]
    scope = {"__name__": "fmu_src.fake", "math": math}
    exec(compile(src, "fmu_src/fake.py", "exec"), scope)  # noqa: S102 - the test's source
    build = statements.Build(pyfast.Sources((("fmu_src.fake", "fmu_src/fake.py", src),)))
    static = {"n": 50} if "n" in scope["bad"].__code__.co_varnames[:2] else {}
    with pytest.raises(pyfast.GenError) as exc:
        build.root(scope["bad"], static, "bad")
    msg = str(exc.value)
    assert f"fmu_src/fake.py:{line}: bad: {what}" in msg, msg


# ----------------------------------------------------------------------------- the FMUs
def _load(path: Path, cls: str):
    spec = importlib.util.spec_from_file_location(f"_pyfast_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, cls)


def test_the_fmu_classes_run_the_generated_maths(monkeypatch):
    monkeypatch.setenv("GOLFRIG_CCORE", "off")
    plant_cls = _load(ROOT / "plant_fmu" / "golfrig_plant.py", "GolfrigPlant")
    ctrl_cls = _load(ROOT / "controller_fmu" / "golfrig_controller.py", "GolfrigController")
    p, pc = plant_params(**NON_IDEAL), controller_params()
    slaves = []
    for cls, params in ((plant_cls, p._asdict()), (ctrl_cls, {
            **pc._asdict(), **{MODEL_PREFIX + k: v for k, v in p._asdict().items()}})):
        s = cls(instance_name="pyfast")
        vr = {v.name: r for r, v in s.vars.items()}
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
        s.set_real([vr[k] for k in params], [float(v) for v in params.values()])
        s.exit_initialization_mode()
        slaves.append((s, vr))
    (plant, pv), (ctrl, cv) = slaves
    state = ("theta1", "theta2", "dtheta1", "dtheta2")
    want = _loop(control_law, plant_step, plant_outputs, pc, p, p, t_end=0.2)
    for k, row in enumerate(want):
        y = plant.get_real([pv[n] for n in state])
        ctrl.set_real([cv[n] for n in state], y)
        u = ctrl.get_real([cv["tau1"], cv["tau2"]])
        plant.set_real([pv["tau1"], pv["tau2"]], u)
        assert ctrl.do_step(k * 1e-3, 1e-3) and plant.do_step(k * 1e-3, 1e-3)
        assert _same(tuple(y), row[0][:4]) and _same(tuple(u), row[1][:2]), k
    assert _generated(plant._plant_step) and _generated(ctrl._law)


def test_cosimulated_swing_through_fmpy_equals_the_readable_loop(built_fmus, monkeypatch):
    monkeypatch.setenv("GOLFRIG_CCORE", "off")  # the Python maths: the generated code
    sc = paper_scenario("planned", t_end=3.0)
    pp, cp = fmu_parameters(sc)
    pp.update(NON_IDEAL)  # the plant FMU is the non-ideal robot, the model ideal
    r = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=sc.t_end,
                   plant_params=pp, controller_params=cp)
    assert r.error is None, r.error
    assert not [ln for ln in r.log if "pyfast" in ln], r.log  # nothing fell back
    assert sum("maths: the Python maths" in ln for ln in r.log) == 2
    want = _loop(control_law, plant_step, plant_outputs, sc.pc, sc.model,
                 plant_params(**NON_IDEAL), t_end=sc.t_end)
    d = r.data
    assert len(d) >= len(want)
    for k, name in enumerate(("theta1", "theta2", "dtheta1", "dtheta2")):
        assert np.array_equal(d[name][:len(want)], [row[0][k] for row in want]), name
    for k, name in enumerate(("tau1_cmd", "tau2_cmd", "theta", "dtheta", "E", "E_star")):
        assert np.array_equal(d[name][:len(want)], [row[1][k] for row in want]), name
    assert np.array_equal(d["v_head"][:len(want)], [row[0][5] for row in want])


@pytest.mark.parametrize("mode", ["planned", "literal"])
def test_the_sampled_reference_without_a_compiled_core_runs_the_generated_maths(
        monkeypatch, mode):
    monkeypatch.setenv("GOLFRIG_CCORE", "off")  # "auto" finds no compiled core
    sc = paper_scenario(mode)
    # test_ccore_swing's non-ideal plant: NON_IDEAL's static friction holds this arm
    plant = plant_params(motor_lag=0.004, tau_c1=0.02, tau_c2=0.02, c_stop=0.2)
    readable = simulate_sampled(sc.pc, sc.model, sc.setup, t_end=1.5, plant=plant, core=None)
    kept = pyfast.Maths()
    for core in ("auto", kept, kept):  # a new Maths; one kept across runs (generated once)
        d = simulate_sampled(sc.pc, sc.model, sc.setup, t_end=1.5, plant=plant, core=core)
        assert all(np.array_equal(readable[n], d[n]) for n in readable.dtype.names)
    assert kept.generated == 2 and kept.failures == {}  # the law and the RK4 step
    assert _generated(kept.control_values) and _generated(kept.rk4)
    assert np.ptp(readable["theta1"]) > 0.1  # the arm moved
