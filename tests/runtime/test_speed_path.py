"""The thin FMI path (issue 13) computes what the checked path computes.

* The Python side trusts the C shim only when the shim is really its front end.
* A swing through the shimmed FMUs (Python-side input and step checks skipped) equals a
  swing through plain pythonfmu FMUs (every Python-side check on), bit for bit.
* The master's lean loop fills the same table as its general loop, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract

from fmu_src.runtime.shim import shim_in_front
from rigs.cosim import fastloop
from rigs.cosim.fmu_cache import FmuCache
from rigs.cosim.master import Slave, cosimulate
from rigs.plan.scenarios import fmu_parameters, paper_scenario


def _swing(fmus, cache, t_end=1.5):
    sc = paper_scenario("planned", t_end=t_end)
    sc.pc = sc.pc._replace(E_margin=1.011)
    pp, cp = fmu_parameters(sc)
    r = cosimulate(fmus["plant"], fmus["controller"], t_end=t_end, plant_params=pp,
                   controller_params=cp, fmu_cache=cache)
    assert r.error is None, r.error
    return r.data


def test_shim_detected_only_when_loaded(built_fmus, plain_fmus, tmp_path):
    cache = FmuCache(tmp_path / "cache")
    # a folder whose shim no one loaded: not trusted (the files alone prove nothing)
    fresh = extract(str(built_fmus["plant"]), unzipdir=str(tmp_path / "fresh"))
    assert not shim_in_front(f"{fresh}/resources", "GolfrigPlant")
    s = Slave(built_fmus["plant"], "plant", [], cache=cache)
    try:
        res = f"{s.dir}/resources"
        assert shim_in_front(res, "GolfrigPlant")           # the shim is loaded from here
        assert shim_in_front(f"file://{res}", "GolfrigPlant")  # also given as a file URI
        assert not shim_in_front(res, "GolfrigController")  # another model's binary
    finally:
        s.close()
    p = Slave(plain_fmus["plant"], "plant", [], cache=cache)
    try:  # plain pythonfmu binary loaded: no shim, the Python side keeps every check
        assert not shim_in_front(f"{p.dir}/resources", "GolfrigPlant")
    finally:
        p.close()
    assert not shim_in_front(None, "GolfrigPlant")


def test_thin_path_equals_checked_path(built_fmus, plain_fmus, tmp_path):
    # same maths, only the checks differ: any difference is a bug of the thin path
    shimmed = _swing(built_fmus, FmuCache(tmp_path / "a"))
    plain = _swing(plain_fmus, FmuCache(tmp_path / "b"))
    assert shimmed.dtype == plain.dtype and len(shimmed) == len(plain) == 1501
    for name in shimmed.dtype.names:
        np.testing.assert_array_equal(shimmed[name], plain[name], err_msg=name)


def test_lean_loop_equals_general_loop(built_fmus, tmp_path, monkeypatch):
    cache = FmuCache(tmp_path / "c")
    lean = _swing(built_fmus, cache)
    monkeypatch.setattr(fastloop.FastTables, "make", classmethod(lambda cls, *a: None))
    general = _swing(built_fmus, cache)
    assert len(lean) == len(general) == 1501
    for name in lean.dtype.names:  # bit for bit: the table is the same computation
        np.testing.assert_array_equal(lean[name], general[name], err_msg=name)


@pytest.mark.parametrize("stop_at", [0, 7])
def test_lean_loop_interrupted_keeps_rows(built_fmus, tmp_path, stop_at):
    calls = []

    def stop():
        calls.append(1)
        return len(calls) > stop_at

    sc = paper_scenario("planned", t_end=0.1)
    sc.pc = sc.pc._replace(E_margin=1.011)
    pp, cp = fmu_parameters(sc)
    r = cosimulate(built_fmus["plant"], built_fmus["controller"], t_end=0.1, plant_params=pp,
                   controller_params=cp, should_stop=stop, fmu_cache=FmuCache(tmp_path / "d"))
    # stop asked before step stop_at: rows 0..stop_at were read, stop_at steps done
    assert r.interrupted and len(r.data) == stop_at + 1
    assert r.meta["steps_done"] == stop_at
    np.testing.assert_allclose(r.data["time"], np.arange(stop_at + 1) * 1e-3, rtol=0,
                               atol=1e-15)  # t_k = k*h, the rows in order
    # the last row's applied torques are the clip of its command (no y_{k+1} read)
    m1, m2 = sc.pm.tau1_max, sc.pm.tau2_max
    assert r.data["tau1"][-1] == min(max(r.data["tau1_cmd"][-1], -m1), m1)
    assert r.data["tau2"][-1] == min(max(r.data["tau2_cmd"][-1], -m2), m2)


def test_run_many_same_swings_on_two_processes(built_fmus):
    from rigs.campaign.throughput import run_many

    def scenarios():
        # this process takes the first scenario at once: its full robust search (~2 s) lasts
        # longer than the worker's start-up (~1.5 s), so the worker takes the second one;
        # that one has omega and dE_finish given (its search, E_margin for the speed and the
        # backswing, is ~2x cheaper than the full one)
        return [paper_scenario("planned", v_x=25.0, t_end=1.5),
                paper_scenario("planned", v_x=27.0, t_end=1.5,
                               gains={"omega": 7.0, "dE_finish": 10.0})]

    kw = dict(plant_fmu=built_fmus["plant"], controller_fmu=built_fmus["controller"])
    one = run_many(scenarios(), 1, **kw)
    two = run_many(scenarios(), 2, **kw)
    assert [r["v_x"] for r in two] == [25.0, 27.0]  # results in the scenarios' order
    for a, b in zip(one, two):
        assert a["error"] is None and b["error"] is None
        # the same planned swing in another process: same plan and impact, bit for bit
        assert a["E_margin"] == b["E_margin"] and a["vx_impact"] == b["vx_impact"]
        # the planner met its tolerance (2e-3 relative) for the requested speed
        assert abs(a["vx_impact"] / a["v_x"] - 1.0) < 5e-3
    with pytest.raises(ValueError, match="processes = 0"):
        run_many(scenarios(), 0, **kw)


def test_reference_stop_gives_the_full_runs_first_rows():
    # the planner's early stop (rigs.plan.reference.simulate_sampled(stop=...)) must not change
    # a single row it keeps: the rows are the same computation, only fewer of them
    from rigs.plan.reference import simulate_sampled

    sc = paper_scenario("planned")
    pc = sc.pc._replace(mode=1.0, E_margin=1.15)
    full = simulate_sampled(pc, sc.model, sc.setup, t_end=2.0)
    names = list(full.dtype.names)
    i_th, i_t = names.index("theta"), names.index("time")
    seen = []

    def after_impact(row):  # first upward crossing of theta = 0 after the start
        hit = bool(seen) and seen[-1] < 0.0 <= row[i_th] and row[i_t] > 0.0
        seen.append(row[i_th])
        return hit

    short = simulate_sampled(pc, sc.model, sc.setup, t_end=2.0, stop=after_impact)
    assert 100 < len(short) < len(full)  # the swing hits the ball well before 2 s
    assert short["theta"][-2] < 0.0 <= short["theta"][-1]
    assert short.dtype == full.dtype and short.tobytes() == full[:len(short)].tobytes()


def test_reference_table_is_to_array_bit_for_bit():
    # to_array (the reference's and the delayed loop's table) converts the rows in one float
    # conversion: ints (phase) and floats must come out as a record-by-record conversion's
    from rigs.cosim.results import DTYPE, to_array

    rng = np.random.default_rng(3)
    rows = [tuple(float(v) for v in rng.normal(size=len(DTYPE.names) - 1)) + (int(k % 2),)
            for k in range(50)]
    rows = [r[:15] + (r[-1],) + r[15:-1] for r in rows]  # phase (an int) in its column
    a, b = to_array(rows), np.rec.fromrecords(rows, dtype=DTYPE).view(np.ndarray)
    assert a.dtype == b.dtype == DTYPE and a.shape == b.shape == (50,)
    assert a.tobytes() == b.tobytes()
    assert to_array([]).shape == (0,) and to_array([]).dtype == DTYPE


# ------------------------------------------------------------ the shim's I/O block
_PER_STEP = ("get_real", "get_integer", "get_boolean", "set_real", "do_step")


def _count_glue_calls(fmus, monkeypatch, names, t_end=0.05):
    """Calls of the GlueSlave methods ``names`` (fmi_glue) made while the instances were
    initialized, per (class, method), for a short swing; and its result table."""
    from fmu_src.runtime import fmi_glue

    calls: dict = {}
    for name in names:
        orig = getattr(fmi_glue.GlueSlave, name)

        def counted(self, *args, _orig=orig, _name=name):
            if self._initialized:
                key = (type(self).__name__, _name)
                calls[key] = calls.get(key, 0) + 1
            return _orig(self, *args)

        monkeypatch.setattr(fmi_glue.GlueSlave, name, counted)
    sc = paper_scenario("planned", t_end=t_end)
    pp, cp = fmu_parameters(sc)
    r = cosimulate(fmus["plant"], fmus["controller"], t_end=t_end, plant_params=pp,
                   controller_params=cp)
    assert r.error is None, r.error
    return calls, r


def _count_python_calls(fmus, monkeypatch, t_end=0.05):
    """Calls that reached the FMUs' Python side (fmi_glue.GlueSlave) while the instances
    were initialized, per (class, method), for a short swing; and its result table."""
    return _count_glue_calls(fmus, monkeypatch, _PER_STEP, t_end)


@pytest.mark.parametrize("maths", ["compiled", "python"])
def test_shim_serves_the_per_step_reads_and_writes(built_fmus, monkeypatch, maths):
    # issue 13: of the master's 8 calls per step only the doSteps reach Python (and, with
    # the Python maths, the controller's one read after new inputs: its law is Python)
    if maths == "python":
        monkeypatch.setenv("GOLFRIG_CCORE", "off")
    calls, r = _count_python_calls(built_fmus, monkeypatch)
    assert sum("I/O: the shim's shared block" in ln for ln in r.log) == 2, r.log
    n = len(r.data) - 1  # 50 steps, 51 rows
    want = {("GolfrigPlant", "do_step"): n, ("GolfrigController", "do_step"): n}
    if maths == "python":
        want[("GolfrigController", "get_real")] = n + 1  # every row's command
    assert calls == want


@pytest.mark.parametrize("maths", ["compiled", "python"])
def test_io_block_reads_the_law_of_the_inputs_just_set(built_fmus, plain_fmus, fmu_slave,
                                                       monkeypatch, maths):
    # direct feedthrough through the block: each read after new inputs is the law of those
    # inputs (bit for bit the plain pythonfmu build's), two instances share nothing, and
    # a restored FMU state brings back the inputs set through the block; on the Python
    # maths the read after new inputs is the controller's direct read
    _maths(monkeypatch, maths)
    sc = paper_scenario("planned")
    _, cp = fmu_parameters(sc)

    def controller(path):
        s, vr = fmu_slave(path)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr[k] for k in cp], [float(v) for v in cp.values()])
        s.exitInitializationMode()
        return s, [vr[k] for k in ("theta1", "theta2", "dtheta1", "dtheta2")], [
            vr[k] for k in ("tau1", "tau2", "theta", "dtheta", "E", "E_star", "tau2_over")]

    a, x, u = controller(built_fmus["controller"])
    b, _, _ = controller(built_fmus["controller"])
    ref, _, _ = controller(plain_fmus["controller"])
    samples = ([0.1, 2.0, 0.0, 0.0], [0.4, 1.5, 2.0, -3.0], [-0.3, 2.5, 5.0, 1.0])
    b.setReal(x, samples[2])
    b_out = b.getReal(u)
    for k, th in enumerate(samples):
        for s in (a, ref):
            s.setReal(x, th)
        assert a.getReal(u) == ref.getReal(u), th  # the law of the inputs just set
        assert b.getReal(u) == b_out  # the other instance is untouched
        if k == 0:
            saved = a.getFMUstate()
            want = a.getReal(u)
        a.doStep(k * 1e-3, 1e-3)
        ref.doStep(k * 1e-3, 1e-3)
        assert a.getReal(u) == ref.getReal(u)  # after the step: the committed command
    a.setFMUstate(saved)
    assert a.getReal(u) == want  # the inputs set through the block are in the state
    a.freeFMUstate(saved)


@pytest.mark.parametrize("maths", ["compiled", "python"])
def test_step_commits_the_law_of_the_last_inputs_set(built_fmus, plain_fmus, fmu_slave,
                                                     monkeypatch, maths):
    # a master that sets inputs, reads, sets other inputs and steps without reading again:
    # the step commits the law of the inputs set last (as the plain pythonfmu build does),
    # never the outputs the shim computed for the earlier ones
    _maths(monkeypatch, maths)
    _, cp = fmu_parameters(paper_scenario("planned"))
    runs = []
    for path in (built_fmus["controller"], plain_fmus["controller"]):
        s, vr = fmu_slave(path)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr[k] for k in cp], [float(v) for v in cp.values()])
        s.exitInitializationMode()
        x = [vr[k] for k in ("theta1", "theta2", "dtheta1", "dtheta2")]
        u = [vr[k] for k in ("tau1", "tau2", "theta", "E")]
        got = []
        for k, (a, b) in enumerate((([0.1, 2.0, 0.0, 0.0], [0.4, 1.5, 2.0, -3.0]),
                                    ([-0.3, 2.5, 5.0, 1.0], [0.2, 1.0, -1.0, 4.0]))):
            s.setReal(x, a)
            got.append(s.getReal(u))   # the law of a (computed by the shim or Python)
            s.setReal(x, b)
            s.doStep(k * 1e-3, 1e-3)   # commits the law of b
            got.append(s.getReal(u))
        runs.append(got)
    assert runs[0] == runs[1]
    assert runs[0][1] != runs[0][0]  # the inputs differ enough to tell the laws apart


# ------------------------------------------------------------ the direct steps
def _maths(monkeypatch, maths):
    """The FMUs' maths for the instances made next: their compiled core or the Python."""
    if maths == "python":
        monkeypatch.setenv("GOLFRIG_CCORE", "off")
    else:
        monkeypatch.delenv("GOLFRIG_CCORE", raising=False)

def _count_slow_path(fmus, monkeypatch, t_end=0.05):
    """Per class, how often the general per-step path ran during a short swing: the
    inputs taken from the shim's block by the glue (``_io_sync``) and the plant's outputs
    published after a Python step (``_publish_quiet``)."""
    return _count_glue_calls(fmus, monkeypatch, ("_io_sync", "_publish_quiet"), t_end)


def test_compiled_core_steps_take_the_direct_path(built_fmus, monkeypatch):
    # issue 13: on the compiled core each step is one C call in the plant (step, outputs,
    # bounds) and a commit from the block in the controller; only the plant's first step
    # (which arms the direct one) goes the general way. The results cannot show a fall
    # back to the general path (it computes the same), so count it
    monkeypatch.delenv("GOLFRIG_CCORE", raising=False)
    calls, r = _count_slow_path(built_fmus, monkeypatch)
    assert sum("maths: the compiled core" in ln for ln in r.log) == 2, r.log
    assert calls == {("GolfrigPlant", "_io_sync"): 1, ("GolfrigPlant", "_publish_quiet"): 1}


def test_python_maths_steps_and_reads_take_the_direct_path(built_fmus, monkeypatch):
    # issue 13: on the Python maths the plant's step (generated step and outputs, bounds,
    # outputs into the block), the controller's read after new inputs and its step skip
    # the glue's general path; only the plant's first step (it arms the direct one) and
    # the controller's first two reads (the first plans the list of references, the
    # second makes it the last list read, which the direct read takes) go the general way
    monkeypatch.setenv("GOLFRIG_CCORE", "off")
    calls, r = _count_slow_path(built_fmus, monkeypatch)
    assert sum("maths: the Python maths" in ln for ln in r.log) == 2, r.log
    assert calls == {("GolfrigPlant", "_io_sync"): 1, ("GolfrigPlant", "_publish_quiet"): 1,
                     ("GolfrigController", "_io_sync"): 2}


def _bounds_run(fmu_slave, path, n=40, theta2_0=1.5):
    """Plant ``path`` started at ``theta2_0`` (1.5: 0.6 rad) before an extreme CCW stop at
    100 rad/s, stepped at 1 ms until a step is refused: ``(refused step or None, status,
    outputs per step, error messages)``."""
    from fmpy.fmi1 import FMICallException

    log = []
    s, vr = fmu_slave(path, log)
    start = {"ccw_b0": 10.0, "ccw_b1": -100.0, "sigma": 0.05 * np.pi / 180,
             "theta2_0": theta2_0, "dtheta2_0": 100.0}
    s.setReal([vr[k] for k in start], list(start.values()))
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    y_ref = [vr[k] for k in ("theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head",
                             "v_head_x", "tau1_applied", "tau2_applied")]
    rows = [s.getReal(y_ref)]
    for k in range(n):
        s.setReal([vr["tau1"], vr["tau2"]], [1.0, 2.0])
        try:
            s.doStep(k * 1e-3, 1e-3)
        except FMICallException as exc:
            rows.append(s.getReal(y_ref))
            return k, exc.status, rows, [m for st, m in log if st >= 3]
        rows.append(s.getReal(y_ref))
    return None, 0, rows, [m for st, m in log if st >= 3]


@pytest.mark.parametrize("maths", ["compiled", "python"])
@pytest.mark.parametrize("theta2_0, why", [(1.5, "is not finite"),
                                           (1.55, "is beyond the physical bound")])
def test_direct_step_beyond_the_bounds_is_refused_as_on_the_plain_build(
        built_fmus, plain_fmus, fmu_slave, monkeypatch, maths, theta2_0, why):
    # the direct step declines a step beyond the physical bounds once it runs the steps
    # (armed by the first), and the general path refuses it with the plain build's message:
    # the same step, the same outputs before and after it (not committed), bit for bit;
    # from 1.5 rad the refused step's state is not finite, from 1.55 rad it is finite
    # (|dtheta1| ~ 1e84 rad/s) and only the bound check refuses it
    _maths(monkeypatch, maths)
    k, status, rows, errors = _bounds_run(fmu_slave, built_fmus["plant"], theta2_0=theta2_0)
    k_plain, status_plain, rows_plain, errors_plain = _bounds_run(
        fmu_slave, plain_fmus["plant"], theta2_0=theta2_0)
    assert k is not None and k >= 2, k  # refused after direct steps, not at the first
    assert (k, status, status_plain) == (k_plain, 3, 2)  # shim: Error, plain: Discard
    assert rows == rows_plain and rows[-1] == rows[-2]  # the refused step left no trace
    assert errors[0] == errors_plain[0] and "the step was not committed" in errors[0]
    assert why in errors[0], errors[0]


def _plant_rows(fmu_slave, path, n=12, change_at=5):
    """A plant stepped n times at 1 ms with a tunable parameter (m2) and the step size
    changed at step ``change_at``, its outputs read after every step."""
    s, vr = fmu_slave(path)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    y_ref = [vr[k] for k in ("theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head",
                             "v_head_x", "tau1_applied", "tau2_applied")]
    rows, t, h = [s.getReal(y_ref)], 0.0, 1e-3
    for k in range(n):
        if k == change_at:
            s.setReal([vr["m2"]], [0.9])
        if k == change_at + 3:
            h = 2e-3
        s.setReal([vr["tau1"], vr["tau2"]], [30.0 * np.sin(k), 5.0])
        s.doStep(t, h)
        t += h
        rows.append(s.getReal(y_ref))
    return rows


@pytest.mark.parametrize("maths", ["compiled", "python"])
def test_direct_step_follows_parameter_and_step_size_changes(built_fmus, plain_fmus,
                                                             fmu_slave, monkeypatch, maths):
    # a parameter set or a new step size between steps re-arms the direct step with the
    # new plan: every output after it equals the plain pythonfmu build's, bit for bit
    _maths(monkeypatch, maths)
    shimmed = _plant_rows(fmu_slave, built_fmus["plant"])
    plain = _plant_rows(fmu_slave, plain_fmus["plant"])
    assert shimmed == plain
    assert shimmed[6] != shimmed[5]  # the swing moved (the comparison is not of constants)


def _controller_run(fmu_slave, path):
    """A controller read and stepped on regular inputs, then read on the singular posture
    (l1 = l2, theta2 = pi), restored and stepped again: ``(statuses, outputs, errors)``."""
    from fmpy.fmi1 import FMICallException

    log = []
    s, vr = fmu_slave(path, log)
    s.setReal([vr["model.l1"], vr["model.l2"]], [1.0, 1.0])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    x = [vr[k] for k in ("theta1", "theta2", "dtheta1", "dtheta2")]
    u = [vr[k] for k in ("tau1", "tau2", "theta", "dtheta", "E", "E_star", "tau2_over")]
    statuses, rows = [], []

    def call(f, *args):
        try:
            rows.append(f(*args))
            statuses.append(0)
        except FMICallException as exc:
            statuses.append(exc.status)

    for k in range(3):  # direct reads after the first
        s.setReal(x, [0.1 * k, 2.0, 0.5, -0.2])
        call(s.getReal, u)
        call(s.doStep, k * 1e-3, 1e-3)
    saved = s.getFMUstate()
    s.setReal(x, [0.0, np.pi, -0.01, 0.0])  # the law raises SingularPostureError
    call(s.getReal, u)
    call(s.doStep, 3e-3, 1e-3)
    s.setFMUstate(saved)
    s.setReal(x, [0.3, 2.0, 0.5, -0.2])
    call(s.getReal, u)
    call(s.doStep, 3e-3, 1e-3)
    s.freeFMUstate(saved)
    return statuses, rows, [m for st, m in log if st >= 3]


def test_python_direct_read_refusal_is_the_general_paths(built_fmus, plain_fmus, fmu_slave,
                                                         monkeypatch):
    # a law that raises in the direct read (Python maths on the shim's block) is computed
    # again and reported by the general read: the plain build's message, the shim's
    # fmi2Error for the read and the step (plain: NaN outputs, Discard), then the same
    # outputs as the plain build after a restore, bit for bit
    monkeypatch.setenv("GOLFRIG_CCORE", "off")
    st, rows, errors = _controller_run(fmu_slave, built_fmus["controller"])
    st_plain, rows_plain, errors_plain = _controller_run(fmu_slave, plain_fmus["controller"])
    assert st == [0] * 6 + [3, 3, 0, 0] and st_plain == [0] * 6 + [0, 2, 0, 0]
    assert errors[0] == errors_plain[0] and "SingularPostureError" in errors[0]
    assert rows == rows_plain[:6] + rows_plain[7:]  # the plain read's NaN row left out
    assert all(np.isnan(rows_plain[6])) and rows[0] != rows[2]  # the inputs moved the law


def _replay(fmu_slave, plant_path, controller_path, n=8, save_at=3):
    """Plant and controller coupled by hand (Gauss-Seidel, 1 ms) for ``n`` steps, both FMU
    states saved after step ``save_at`` and restored at the end, and the steps after it
    taken again: ``(rows, replayed rows)``."""
    sc = paper_scenario("planned")
    pp, cp = fmu_parameters(sc)
    slaves = []
    for path, params in ((plant_path, pp), (controller_path, cp)):
        s, vr = fmu_slave(path)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr[k] for k in params], [float(v) for v in params.values()])
        s.exitInitializationMode()
        slaves.append((s, vr))
    (p, pv), (c, cv) = slaves
    y = [pv[k] for k in ("theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head",
                         "v_head_x", "tau1_applied", "tau2_applied")]
    x = [cv[k] for k in ("theta1", "theta2", "dtheta1", "dtheta2")]
    u = [cv[k] for k in ("tau1", "tau2", "theta", "dtheta", "E", "E_star", "tau2_over")]

    def step(k):
        yk = p.getReal(y)
        c.setReal(x, yk[:4])
        uk = c.getReal(u)
        p.setReal([pv["tau1"], pv["tau2"]], uk[:2])
        p.doStep(k * 1e-3, 1e-3)
        c.doStep(k * 1e-3, 1e-3)
        return yk + uk

    rows = [step(k) for k in range(save_at)]
    saved = p.getFMUstate(), c.getFMUstate()
    rows += [step(k) for k in range(save_at, n)]
    p.setFMUstate(saved[0])
    c.setFMUstate(saved[1])
    again = [step(k) for k in range(save_at, n)]
    p.freeFMUstate(saved[0])
    c.freeFMUstate(saved[1])
    return rows, again


@pytest.mark.parametrize("maths", ["compiled", "python"])
def test_fmu_state_replay_through_the_direct_paths(built_fmus, plain_fmus, fmu_slave,
                                                   monkeypatch, maths):
    # the FMU state saved between direct steps and reads restores what they committed:
    # the steps taken again are the same bit for bit, and so is every row against the
    # plain pythonfmu build (general path only)
    _maths(monkeypatch, maths)
    rows, again = _replay(fmu_slave, built_fmus["plant"], built_fmus["controller"])
    plain, _ = _replay(fmu_slave, plain_fmus["plant"], plain_fmus["controller"])
    assert rows[3:] == again and rows == plain
    assert rows[-1] != rows[3]  # the swing moved
