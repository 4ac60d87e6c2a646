"""Campaign throughput: many planned swings in one process, and on several processes.

:func:`run_many` plans (planned mode) and co-simulates each scenario with the project's
master and FMUs, without figures or CSV, and returns one plain dict of results per
scenario, in order. Within a process every swing loads the FMUs from the same unzipped
folder (:mod:`rigs.fmu_cache`) and the shim reuses its parked pythonfmu instances, so a
swing after the first costs no unzip and no new Python instance. With ``processes > 1``
this process and ``processes - 1`` fresh (``spawn``) worker processes take the scenarios
one at a time, each the next one left when it is done (a forked child of a process that
already runs pythonfmu FMUs would inherit their interpreter state and threads
mid-flight).

Where a planned swing's time goes (``benchmarks/benchmark_swing.py``): the planner's
sampled-reference runs (:mod:`rigs.planner`, 46-78 runs of 2.5-4.5 s simulated per
swing), then the co-simulation; set-up (FMU load, instantiate) is a few ms.
"""

from __future__ import annotations

import time
from pathlib import Path


def _quiet(*_args, **_kw):
    return None


def run_one(sc, plant_fmu, controller_fmu) -> dict:
    """Plan (planned mode) and co-simulate ``sc``; a dict of the swing's metrics
    (:class:`rigs.metrics.SwingMetrics` fields, when the swing ran), ``v_x``, ``E_margin``,
    ``plan``, ``rows``, ``seconds_plan``, ``seconds_cosim`` and ``error`` (None on success,
    else the planner's or the co-simulation's message: never raises for one swing)."""
    from .master import cosimulate
    from .metrics import swing_metrics
    from .scenarios import fmu_parameters, plan

    t0 = time.perf_counter()
    try:
        plan(sc, log=_quiet)
    except Exception as exc:  # noqa: BLE001 - one failed member must not end the campaign
        return dict(v_x=sc.pc.v_x, E_margin=sc.pc.E_margin, plan=dict(sc.plan),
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
    out = dict(v_x=sc.pc.v_x, E_margin=sc.pc.E_margin, plan=dict(sc.plan), error=error,
               rows=len(data), seconds_plan=t1 - t0, seconds_cosim=t2 - t1)
    if error is None and len(data) >= 2:
        m = swing_metrics(data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max)
        out.update(m.as_dict())
    return out


def _take(counter, n: int):
    """The scenario indices this process runs: the next one not yet taken by any process
    (``counter``: a shared ``multiprocessing.Value``), until none is left."""
    while True:
        with counter.get_lock():
            i = counter.value
            counter.value = i + 1
        if i >= n:
            return
        yield i


def _worker(scenarios, plant_fmu, controller_fmu, counter, results) -> None:
    """A spawned worker: run the scenarios it takes, each result onto ``results`` as
    ``(index, result dict, None)``, or ``(index, None, message)`` if the run raised."""
    for i in _take(counter, len(scenarios)):
        try:
            r = run_one(scenarios[i], plant_fmu, controller_fmu)
        except BaseException as exc:  # noqa: BLE001 - reported to the parent, then stop
            results.put((i, None, f"{type(exc).__name__}: {exc}"))
            return
        results.put((i, r, None))


def run_many(scenarios, processes: int = 2, *, plant_fmu=None, controller_fmu=None
             ) -> list[dict]:
    """Plan and co-simulate every scenario (:class:`rigs.scenarios.Scenario`); one dict per
    scenario, in order (see :func:`run_one`). ``plant_fmu``/``controller_fmu``: FMU paths
    (default: ``build_fmus.build()``'s, built if missing or stale). ``processes``: the
    processes that run swings, this one included (1 = this process alone); at most one
    per scenario.

    With several processes, this process and ``processes - 1`` spawned workers each take
    the next scenario left when done with one (a shared counter; not a fixed share: a
    plan's cost varies several-fold with the scenario, and a fixed split of a sweep gives
    one process its expensive end while the other runs out of work). This process starts
    at once, with its modules, FMUs and compiled core already loaded; a worker joins
    after its start-up (~1 s of imports: scipy.optimize, fmpy, numpy), which on a short
    campaign would otherwise be the campaign's first second with no swing running. A
    worker that ends without reporting a scenario it took raises :class:`RuntimeError`
    (it is not respawned); one that never starts leaves its share to the others."""
    import multiprocessing
    import queue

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
    processes = min(processes, len(scenarios))
    n = len(scenarios)
    if processes == 1:
        return [run_one(sc, plant_fmu, controller_fmu) for sc in scenarios]
    # spawned, not forked: a forked child of a process that already runs pythonfmu FMUs
    # would inherit their interpreter state and threads mid-flight
    ctx = multiprocessing.get_context("spawn")
    counter, results = ctx.Value("q", 0), ctx.Queue()
    workers = [ctx.Process(target=_worker, daemon=True,
                           args=(scenarios, plant_fmu, controller_fmu, counter, results))
               for _ in range(processes - 1)]
    for w in workers:
        w.start()
    out: list = [None] * n
    try:
        for i in _take(counter, n):
            out[i] = run_one(scenarios[i], plant_fmu, controller_fmu)
        missing = {i for i, r in enumerate(out) if r is None}
        ended = 0.0
        while missing:
            try:
                i, r, err = results.get(timeout=0.2)
            except queue.Empty:
                if any(w.is_alive() for w in workers):
                    continue
                ended = ended or time.perf_counter()
                if time.perf_counter() - ended < 1.0:  # what a worker sent before it ended
                    continue
                codes = [w.exitcode for w in workers]
                raise RuntimeError(f"worker processes ended (exit codes {codes}) without "
                                   f"the results of scenarios {sorted(missing)}") from None
            if err is not None:
                raise RuntimeError(f"scenario {i} (v_x = {scenarios[i].pc.v_x}) raised in a "
                                   f"worker process: {err}")
            out[i] = r
            missing.discard(i)
    finally:
        with counter.get_lock():
            counter.value = n  # a worker still starting takes nothing
        for w in workers:
            w.join(timeout=5.0)
            if w.is_alive():
                w.terminate()
                w.join()
    return out
