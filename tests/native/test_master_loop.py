"""The master's stepping loops give the same run: the compiled loop
(``native/golfrig_master_loop.c``) and the one Python loop on the lean link ("python") and
on the general link ("general").

Tier: built FMUs (the native pair and the pythonfmu pair) through the project's master.
``cosimulate(loop=...)`` picks the loop; ``res.loop`` says which one ran, so no test passes
on a silent fallback. The loops make the same FMI calls in the same order and the table is
filled from what the FMUs returned, so every comparison is exact (bytes), not a tolerance:
the full table in both couplings and both modes, a run that fails mid-way (same partial
table, same blamed FMU, same message), a stop request, a raising hook, the progress calls.
"""

from __future__ import annotations

import math
import shutil

import pytest

from native import master_loop
from native.native_fmu import build_native
from rigs.cosim.master import MasterError, cosimulate
from rigs.plan.scenarios import fmu_parameters, paper_scenario

DEG = math.pi / 180
LOOPS = ("c", "python", "general")


@pytest.fixture(scope="module")
def native_pair(built_fmus, tmp_path_factory):
    f = build_native(tmp_path_factory.mktemp("loop_native"), built_fmus, win64=False)
    return f["plant"], f["controller"]


@pytest.fixture(scope="module")
def python_pair(built_fmus):
    return built_fmus["plant"], built_fmus["controller"]


def _runs(pair, **kw):
    """{loop: CosimResult} of the same run through each loop."""
    out = {}
    for loop in LOOPS:
        res = cosimulate(pair[0], pair[1], logging_on=False, loop=loop, **kw)
        assert res.loop == loop  # the loop asked for ran (no silent fallback)
        out[loop] = res
    return out


def _same(runs):
    ref = runs["general"]
    for loop in ("c", "python"):
        res = runs[loop]
        assert res.data.dtype == ref.data.dtype and len(res.data) == len(ref.data), loop
        for name in ref.data.dtype.names:  # bit for bit, every column
            assert res.data[name].tobytes() == ref.data[name].tobytes(), (loop, name)
        assert (res.error, res.failed, res.interrupted) == \
            (ref.error, ref.failed, ref.interrupted), loop
        assert res.meta == ref.meta, loop


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("mode", [1.0, 0.0], ids=["planned", "literal"])
def test_native_swing_is_bit_identical_in_every_loop(native_pair, coupling, mode):
    # the 6 s swing: same calls, same order, same doubles (t0 + k h as Python computes it)
    runs = _runs(native_pair, t_end=6.0, controller_params={"mode": mode}, coupling=coupling)
    assert runs["c"].error is None and len(runs["c"].data) == 6001
    _same(runs)


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_pythonfmu_swing_is_bit_identical_in_every_loop(python_pair, coupling):
    # pythonfmu's binaries export the same fmi2* symbols: the compiled loop drives them too
    runs = _runs(python_pair, t_end=0.4, coupling=coupling)
    assert runs["c"].error is None and len(runs["c"].data) == 401
    _same(runs)


@pytest.mark.parametrize("which", ["native", "pythonfmu"])
def test_failing_step_gives_the_same_partial_table_and_message(native_pair, python_pair,
                                                               which):
    # a stop scale at its lower bound with a 20 ms step: the state blows up in the first
    # stop contact and an FMU refuses a call mid-run (test_swing's failure case)
    sc = paper_scenario("literal", t_end=3.0, h=0.02)
    pp, cp = fmu_parameters(sc)
    pp.update(sigma=0.05 * DEG, h_int_max=0.01)
    pair = native_pair if which == "native" else python_pair
    runs = _runs(pair, t_end=3.0, h=0.02, plant_params=pp, controller_params=cp)
    res = runs["c"]
    assert res.failed in ("plant", "controller") and res.error  # the FMU's own words
    assert 1 < len(res.data) < 151  # a partial table
    _same(runs)


def test_stop_request_ends_every_loop_at_the_same_row(native_pair):
    n = 300  # stop on the (n+1)-th question: after n steps, mid-chunk of the C loop

    def runs_with(loop):
        calls, seen = [], []

        def should_stop():
            calls.append(1)
            return len(calls) > n

        res = cosimulate(*native_pair, t_end=1.0, logging_on=False, loop=loop,
                         should_stop=should_stop, progress=lambda k, m: seen.append((k, m)))
        assert res.loop == loop
        return res, len(calls), seen

    out = {loop: runs_with(loop) for loop in LOOPS}
    for loop, (res, calls, seen) in out.items():
        assert res.interrupted and res.failed is None, loop
        assert res.error == f"interrupted at t = {n * 1e-3:.6g} s"
        assert calls == n + 1 and len(res.data) == n + 1  # asked once per step, before it
        assert seen == [(k, 1000) for k in range(n)]  # progress after each completed row
    _same({loop: r[0] for loop, r in out.items()})


@pytest.mark.parametrize("hook", ["should_stop", "progress"])
def test_a_raising_hook_is_blamed_as_in_the_python_loop(native_pair, hook):
    n = 200

    def make():
        count = []

        def f(*_):
            count.append(1)
            if len(count) > n:
                raise ValueError(f"hook gave up after {n} calls")
            return False
        return f

    runs = {}
    for loop in LOOPS:
        runs[loop] = cosimulate(*native_pair, t_end=1.0, logging_on=False, loop=loop,
                                **{hook: make()})
    res = runs["c"]
    # a raising should_stop is the master's failure; progress runs after the controller's
    # step, where both Python loops blame the controller
    assert res.failed == ("master" if hook == "should_stop" else "controller")
    assert "hook gave up after 200 calls" in res.error
    _same(runs)


def test_auto_falls_back_to_the_python_loop_without_a_compiler(native_pair, monkeypatch,
                                                               tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("GOLFRIG_CACHE_DIR", str(tmp_path / "cache"))
    res = cosimulate(*native_pair, t_end=0.2, logging_on=False)
    assert res.loop == "python" and "no C compiler" in res.loop_note
    assert res.error is None and len(res.data) == 201
    with pytest.raises(MasterError, match="compiled loop is unavailable: no C compiler"):
        cosimulate(*native_pair, t_end=0.2, logging_on=False, loop="c")


def test_loop_library_is_built_lazily_into_the_cache(native_pair, monkeypatch, tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    assert cc, "the native FMUs were just compiled, so a compiler exists"
    monkeypatch.setenv("CC", cc)  # a compiler string of its own: a fresh build, not the cache
    monkeypatch.setenv("GOLFRIG_CACHE_DIR", str(tmp_path / "cache"))
    assert not master_loop.library_path(cc).exists()
    master_loop._load_cached.cache_clear()  # forget this process's loaded library
    try:
        res = cosimulate(*native_pair, t_end=0.2, logging_on=False, loop="c")
    finally:
        master_loop._load_cached.cache_clear()
    assert res.loop == "c" and res.error is None and len(res.data) == 201
    # one library, named by the hash of source, compiler and flags; no temp file left
    assert list((tmp_path / "cache" / "master_loop").iterdir()) == \
        [master_loop.library_path(cc)]


def test_loop_choice_is_checked(native_pair):
    with pytest.raises(MasterError, match="loop = 'fast'; choose one of"):
        cosimulate(*native_pair, t_end=0.1, loop="fast")
    # the compiled loop runs golfrig's own interface only: a real-time run is refused
    with pytest.raises(MasterError, match="loop = 'c': the compiled loop runs golfrig's"):
        cosimulate(*native_pair, t_end=0.01, loop="c", realtime=True)


def test_a_signal_during_the_compiled_loop_is_handled_within_the_run(native_pair):
    # Python runs signal handlers only between bytecodes: the compiled loop returns to
    # Python every 128 rows, so a handler's exception ends the run mid-way, not after it
    import signal

    class Alarm(BaseException):  # like KeyboardInterrupt: not an FMU failure, it propagates
        pass

    def handler(signum, frame):
        if frame.f_code.co_name == "run_compiled" and "ctx" in frame.f_locals:
            raise Alarm  # the compiled loop is running
        signal.setitimer(signal.ITIMER_REAL, 0.005)  # setup not done yet: try again soon

    old = signal.signal(signal.SIGALRM, handler)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.02)
        with pytest.raises(Alarm) as info:  # 60 s of swing and hold: >= 0.1 s in the loop
            cosimulate(*native_pair, t_end=60.0, logging_on=False, loop="c")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    tb = info.tb
    while tb is not None and tb.tb_frame.f_code.co_name != "run_compiled":
        tb = tb.tb_next
    assert tb is not None, "raised inside the compiled loop (FastTables.run_compiled)"
    ctx = tb.tb_frame.f_locals["ctx"]  # the compiled loop's context: it stopped mid-run
    assert 0 < ctx.k < 60_001 and ctx.k % 128 == 0, ctx.k  # at a chunk's end
    res = cosimulate(*native_pair, t_end=0.1, logging_on=False, loop="c")  # FMUs were freed
    assert res.error is None and len(res.data) == 101
