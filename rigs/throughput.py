"""Campaign throughput: many planned swings in one process, and on several processes.

:func:`run_many` plans (planned mode) and co-simulates each scenario with the project's
master and FMUs, without figures or CSV, and returns one plain dict of results per
scenario, in order. Within a process every swing loads the FMUs from the same unzipped
folder (:mod:`rigs.fmu_cache`) and the shim reuses its parked pythonfmu instances, so a
swing after the first costs no unzip and no new Python instance. With ``processes > 1``
that many fresh (``spawn``) worker processes take the scenarios one at a time, each the
next one left when it is done (a forked child of a process that already runs pythonfmu
FMUs would inherit their interpreter state and threads mid-flight).

Where a planned swing's time goes (``benchmarks/benchmark_swing.py``): the planner's
sampled-reference runs (:mod:`rigs.planner`, 46-78 runs of 2.5-4.5 s simulated per
swing), then the co-simulation; set-up (FMU load, instantiate) is a few ms.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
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


def _run_task(args) -> dict:
    sc, plant_fmu, controller_fmu = args
    return run_one(sc, plant_fmu, controller_fmu)


def run_many(scenarios, processes: int = 2, *, plant_fmu=None, controller_fmu=None
             ) -> list[dict]:
    """Plan and co-simulate every scenario (:class:`rigs.scenarios.Scenario`); one dict per
    scenario, in order (see :func:`run_one`). ``plant_fmu``/``controller_fmu``: FMU paths
    (default: ``build_fmus.build()``'s, built if missing or stale). ``processes``: worker
    processes (1 = this process, no pool); at most one per scenario.

    With several processes each worker takes the next scenario when it is done with one
    (one task per scenario, not a fixed share): a plan's cost varies several-fold with the
    scenario (measured: 46 to 78 reference runs between 24 and 30 m/s), and a fixed split
    of a sweep gives one worker its expensive end while the other runs out of work."""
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
    tasks = [(sc, plant_fmu, controller_fmu) for sc in scenarios]
    if processes == 1:
        return [_run_task(t) for t in tasks]
    # concurrent.futures, not multiprocessing.Pool: a worker that dies (e.g. cannot import
    # the caller's __main__) raises BrokenProcessPool here instead of being respawned forever
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=processes, mp_context=ctx) as pool:
        return list(pool.map(_run_task, tasks, chunksize=1))  # in the scenarios' order
