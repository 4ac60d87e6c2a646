"""Campaign throughput: many planned swings in one process, and on several processes.

:func:`run_many` plans (planned mode) and co-simulates each scenario with the project's
master and FMUs, without figures or CSV, and returns one plain dict of results per
scenario, in order. Within a process every swing loads the FMUs from the same unzipped
folder (:mod:`rigs.cosim.fmu_cache`) and the shim reuses its parked pythonfmu instances, so a
swing after the first costs no unzip and no new Python instance. With ``processes > 1``
this process and ``processes - 1`` fresh (``spawn``) worker processes take the scenarios
one at a time, each the next one left when it is done (a forked child of a process that
already runs pythonfmu FMUs would inherit their interpreter state and threads
mid-flight).

Where a planned swing's time goes (``benchmarks/throughput.py``, ``docs/throughput.md``):
the planner's sampled-reference runs (:mod:`rigs.plan.planner`; the robust search judges
each candidate on ~12 corner robots: hundreds of runs, ~2.6 CPU s per plan), then the
co-simulation and its verdicts (~30 ms CPU for a 4.5 s swing through the pythonfmu FMUs;
set-up, FMU load and instantiate, a few ms of it). A worker process costs ~1-2 s of
start-up (imports, first FMU load: :func:`warm_up`) before its first swing.
:func:`plan_many` plans scenarios on several processes (for runs that judge the same
plans more than once).
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

from rigs.campaign.pool import spawn_path


def _quiet(*_args, **_kw):
    return None


def run_one(sc, plant_fmu, controller_fmu) -> dict:
    """Plan (planned mode) and co-simulate ``sc``; a dict of the swing's metrics
    (:class:`rigs.verify.metrics.SwingMetrics` fields, when the swing ran), ``v_x``, ``E_margin``,
    ``plan``, ``rows``, ``seconds_plan``, ``seconds_cosim`` and ``error`` (None on success,
    else the planner's or the co-simulation's message: never raises for one swing)."""
    from rigs.cosim.master import cosimulate
    from rigs.plan.plan import plan_json
    from rigs.plan.scenarios import fmu_parameters, plan
    from rigs.verify.metrics import swing_metrics

    t0 = time.perf_counter()
    try:
        plan(sc, log=_quiet)
    except Exception as exc:  # noqa: BLE001 - one failed member must not end the campaign
        return dict(v_x=sc.pc.v_x, E_margin=sc.pc.E_margin, plan=plan_json(sc.plan),
                    error=f"planner: {type(exc).__name__}: {exc}", rows=0,
                    seconds_plan=time.perf_counter() - t0, seconds_cosim=0.0)
    t1 = time.perf_counter()
    pp, cp = fmu_parameters(sc)
    try:
        res = cosimulate(plant_fmu, controller_fmu, t_end=sc.t_end, h=sc.h, plant_params=pp,
                         controller_params=cp)
        error, data = res.error, res.data
    except Exception as exc:  # noqa: BLE001 - e.g. MasterError for a bad set-up
        error, data = f"co-simulation: {type(exc).__name__}: {exc}", ()
    t2 = time.perf_counter()
    out = dict(v_x=sc.pc.v_x, E_margin=sc.pc.E_margin, plan=plan_json(sc.plan), error=error,
               rows=len(data), seconds_plan=t1 - t0, seconds_cosim=t2 - t1)
    if error is None and len(data) >= 2:
        m = swing_metrics(data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max)
        out.update(m.as_dict())
    return out


def _take(counter, n: int):
    """The item indices this process runs: the next one not yet taken by any process
    (``counter``: a shared ``multiprocessing.Value``), until none is left."""
    while True:
        with counter.get_lock():
            i = counter.value
            counter.value = i + 1
        if i >= n:
            return
        yield i


def _share_worker(fn, items, counter, results, warm) -> None:
    """A spawned worker of :func:`share`: ``warm()`` first (if given; its failure is the
    first item's business), then ``fn`` of each item it takes, each result onto
    ``results`` as ``(index, result, None)``, or ``(index, None, message)`` if it raised."""
    if warm is not None:
        try:
            warm()
        except Exception:  # noqa: BLE001, S110 - a cold start only costs time
            pass
    for i in _take(counter, len(items)):
        try:
            r = fn(items[i])
        except BaseException as exc:  # noqa: BLE001 - reported to the parent, then stop
            results.put((i, None, f"{type(exc).__name__}: {exc}"))
            return
        results.put((i, r, None))


def share(fn, items, processes: int, on_result=None, warm=None) -> list:
    """``[fn(item) for item in items]`` on ``processes`` processes, this one included:
    this process and ``processes - 1`` spawned workers each take the next item left when
    done with one (a shared counter, not a fixed share: a swing's cost varies
    several-fold with its scenario, and a fixed split of a sweep gives one process its
    expensive end while the other runs out of work). ``fn`` must be a module-level
    function (the workers import it); ``on_result(result)`` is called in this process as
    each result arrives (this process's own at once, the workers' between its items and
    at the end). ``warm``: a picklable callable a worker runs before it takes its first
    item (imports, FMU unzip, ...: see :func:`warm_up`), so that a worker joining late
    does not take an item it then runs cold while this process has run out of items.

    This process starts at once, with its modules, FMUs and compiled core loaded; a
    worker joins after its start-up (~1 s of imports: scipy.optimize, fmpy, numpy), which
    on a short campaign would otherwise be its first second with a core idle. Spawned,
    not forked: a forked child of a process that already runs pythonfmu FMUs would
    inherit their interpreter state and threads mid-flight. A worker that ends without
    the result of an item it took raises :class:`RuntimeError` here (it is not
    respawned); one that never starts leaves its share to the others. When every result
    is in, a worker still starting is terminated (it holds no item); on an exception
    here (e.g. SIGINT) the workers are terminated at once."""
    import multiprocessing
    import queue

    items = list(items)
    n = len(items)
    out: list = [None] * n
    done = [False] * n
    if processes <= 1 or n <= 1:
        for i, it in enumerate(items):
            out[i] = fn(it)
            if on_result is not None:
                on_result(out[i])
        return out
    ctx = multiprocessing.get_context("spawn")
    counter, results = ctx.Value("q", 0), ctx.Queue()
    workers = [ctx.Process(target=_share_worker, args=(fn, items, counter, results, warm),
                           daemon=True) for _ in range(min(processes, n) - 1)]
    with spawn_path():  # not an FMU's copy of fmu_src in the workers
        for w in workers:
            w.start()

    def got(i, r, err):
        if err is not None:
            raise RuntimeError(f"item {i} raised in a worker process: {err}")
        out[i], done[i] = r, True
        if on_result is not None:
            on_result(r)

    ok = False
    try:
        for i in _take(counter, n):
            got(i, fn(items[i]), None)
            while True:  # what the workers finished meanwhile
                try:
                    got(*results.get_nowait())
                except queue.Empty:
                    break
        ended = 0.0
        while not all(done):
            try:
                got(*results.get(timeout=0.2))
            except queue.Empty:
                if any(w.is_alive() for w in workers):
                    continue
                ended = ended or time.perf_counter()
                if time.perf_counter() - ended < 1.0:  # what a worker sent before it ended
                    continue
                missing = [i for i in range(n) if not done[i]]
                raise RuntimeError(f"worker processes ended (exit codes "
                                   f"{[w.exitcode for w in workers]}) without the results "
                                   f"of items {missing}") from None
        ok = True
    finally:
        with counter.get_lock():
            counter.value = n  # a worker still starting takes nothing
        for w in workers:
            if ok:  # every result is in: a worker still alive holds no item (it is still
                # starting, or leaving): a moment to leave, not the 5 s this waited for
                # one still importing (issue 26: 5 s of a 500-case campaign's ~5 s)
                w.join(timeout=0.1)
            if w.is_alive():
                w.terminate()
            w.join()
    return out


def _run_task(args) -> dict:
    return run_one(*args)


def _plan_task(sc):
    """A worker's plan of one scenario: ``(pc, plan, None)``, or ``(None, None, message)``."""
    from rigs.plan.scenarios import plan

    try:
        plan(sc, log=_quiet)
    except Exception as exc:  # noqa: BLE001 - one failed plan must not end the others
        return None, None, f"planner: {type(exc).__name__}: {exc}"
    return sc.pc, sc.plan, None


def plan_many(scenarios, processes: int = 2) -> list:
    """Plan every scenario (:func:`rigs.plan.scenarios.plan`) on ``processes`` processes
    (:func:`share`), each planned scenario updated in place (``pc`` and ``plan``, as
    ``plan`` leaves them); returns one error message or None per scenario. For runs that
    judge the same plans more than once (``benchmarks/throughput.py``: the judged swings
    without the planning)."""
    scenarios = list(scenarios)
    out = share(_plan_task, scenarios, processes, warm=warm_up)
    errors = []
    for sc, (pc, p, err) in zip(scenarios, out):
        if err is None:
            sc.pc, sc.plan = pc, p
        errors.append(err)
    return errors


def warm_up(plant_fmu=None, controller_fmu=None, batch=False) -> None:
    """What a fresh worker process would otherwise do in its first swing: import the
    planner, the master and scipy.optimize, load the compiled core (``batch``: and the
    batch core, :mod:`rigs.cosim.batch`, the warm starts' runs), and (given both FMU
    paths) unzip and instantiate the FMUs with a 10 ms co-simulation, whose instances the
    shim then keeps for the first real swing."""
    import scipy.optimize  # noqa: F401 - the planner's brentq imports it on first use

    from rigs.cosim.core import compiled_core
    from rigs.cosim.master import cosimulate
    from rigs.plan import planner, scenarios  # noqa: F401

    compiled_core()
    if batch:
        from native.batch import load

        load()
    if plant_fmu is not None and controller_fmu is not None:
        cosimulate(plant_fmu, controller_fmu, t_end=0.01)


def run_many(scenarios, processes: int = 2, *, plant_fmu=None, controller_fmu=None
             ) -> list[dict]:
    """Plan and co-simulate every scenario (:class:`rigs.plan.scenarios.Scenario`); one dict per
    scenario, in order (see :func:`run_one`). ``plant_fmu``/``controller_fmu``: FMU paths
    (default: ``build_fmus.build()``'s, built if missing or stale). ``processes``: the
    processes that run swings, this one included (1 = this process alone); at most one
    per scenario.

    With several processes, this process and ``processes - 1`` spawned workers each take
    the next scenario left when done with one (:func:`share`)."""
    scenarios = list(scenarios)
    if not isinstance(processes, int) or isinstance(processes, bool) or processes < 1:
        raise ValueError(f"processes = {processes!r}; allowed: an integer >= 1")
    if plant_fmu is None or controller_fmu is None:
        import build_fmus
        fmus = build_fmus.build()
        plant_fmu = plant_fmu or fmus["plant"]
        controller_fmu = controller_fmu or fmus["controller"]
    plant_fmu, controller_fmu = str(Path(plant_fmu)), str(Path(controller_fmu))
    if not scenarios:
        return []
    tasks = [(sc, plant_fmu, controller_fmu) for sc in scenarios]
    return share(_run_task, tasks, processes,
                 warm=functools.partial(warm_up, plant_fmu, controller_fmu))
