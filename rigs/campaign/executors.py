"""Running a campaign's cases (:mod:`rigs.campaign.runner`): one case, and the three executors.

:func:`run_case` plans and co-simulates one case and judges it with
:func:`rigs.verify.requirements.evaluate` (never raises: an error becomes the case's verdict).
The executors hand cases out and give their results back as they finish:

* :func:`run_local`: this process, or this process and N - 1 spawned worker processes
  taking the next case left (:func:`rigs.campaign.pool.run_pool`: a worker killed
  mid-case loses nothing, its cases run again on a fresh worker);
* :func:`run_dask`: an existing Dask distributed scheduler (``--scheduler ADDRESS``; a
  ``distributed.LocalCluster`` is the same code path). The FMUs are shipped to the
  workers as bytes (``Client.scatter``, broadcast once) and written into each worker's
  own ``local_directory`` (by content hash), so no worker relies on the master's file
  paths; a vendor plant's parsed SSP mapping (:class:`rigs.plants.mapping.Mapping`, with its
  ``.ssv`` parameter sets already read) is broadcast to them the same way. A case whose
  worker dies is re-run by the scheduler on another worker (Dask's own rescheduling of
  lost tasks); nothing of the distribution is golfrig's own.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import tempfile
import time
from pathlib import Path


def _quiet(*_a, **_k):
    return None


def _verdict_dict(v) -> dict:
    return v._asdict()


def _hil_link(res, limits) -> dict:
    """The HIL link as one more requirement (:func:`rigs.hil.verdict.link_verdict`'s
    PASS/FAIL): value the longest run of consecutive late steps, limit max_late_steps."""
    import re

    from rigs.hil.verdict import link_verdict

    ok, lines = link_verdict(res.plant_extra, limits, res.error)
    m = re.search(r"longest run (\d+)", " ".join(lines))
    longest = float(m.group(1)) if m else math.nan
    lim = float(limits["max_late_steps"])
    margin = lim - longest if ok else min(lim - longest, -1.0) if m else -math.inf
    return dict(name="hil_link", passed=ok, value=longest, limit=lim, margin=margin,
                unit="steps", text="; ".join(lines))


def _run_hil(sc, case, fmus):
    """One HIL case on loopback: a robot emulator for the case's plant, a fault proxy
    between it and the stub when a fault is set, the stub FMU in real time."""
    from fmu_src.model.params import plant_params
    from rigs.cosim.master import cosimulate
    from rigs.hil import wire
    from rigs.hil.emulator import spawn_emulator
    from rigs.hil.faults import spawn_proxy
    from rigs.hil.procs import stop_process
    from rigs.plan.scenarios import fmu_parameters

    hil = case.run["hil"]
    faults = {k: hil[k] for k in ("loss", "delay", "jitter", "corrupt", "duplicate", "reorder")
              if hil.get(k, 0.0)}
    ref = plant_params(variant=case.run["variant"])
    given = [a for k, v in sc.pm._asdict().items() if getattr(ref, k) != v
             for a in ("--param", f"{k}={v!r}")]
    pe, ps, pl, pu = wire.free_udp_ports(4)
    procs = {}
    limits = dict(max_rtt=hil["max_rtt"], max_late_steps=int(hil["max_late_steps"]))
    try:
        life = sc.t_end + 60
        procs["emulator"] = spawn_emulator(pe, pu if faults else ps, "--variant",
                                           case.run["variant"], *given, duration=life)
        if faults:
            args = [a for k, v in faults.items() for a in (f"--{k}", v)]
            procs["proxy"] = spawn_proxy(pl, ps, pu, pe, *args, "--seed",
                                         int(hil.get("seed", 1)), duration=life)
        params = dict(endpoint_port=pl if faults else pe, local_port=ps, **limits)
        res = cosimulate(fmus["hil_stub"], fmus["controller"], t_end=sc.t_end, h=sc.h,
                         realtime=True, plant_params=params,
                         controller_params=fmu_parameters(sc)[1])
    finally:
        for p in reversed(list(procs.values())):
            stop_process(p)
    return res, limits


def _plant_slave(case):
    """The case's plant in a child process when it says ``isolate``
    (:class:`rigs.plants.isolate.IsolatedSlave`: a crash there is the case's error, not the
    worker's death), else in this one (None)."""
    if not case.run.get("isolate"):
        return None
    from rigs.plants.isolate import IsolatedSlave

    return IsolatedSlave


def _honour(should_stop) -> None:
    """After a co-simulation that ``should_stop`` may have stopped: end the campaign as
    the signal asks (SIGINT: KeyboardInterrupt, SIGTERM: interrupts.Terminated); the
    interrupted case is not recorded, a re-run runs it."""
    if should_stop is None or not should_stop():
        return
    import signal

    from rigs.cosim.interrupts import Terminated

    signum = getattr(should_stop, "signum", None) or signal.SIGINT
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


def run_case(case, fmus: dict, keep_data: bool = True, mapping=None,
             should_stop=None, warm=None) -> dict:
    """Plan and co-simulate one case and judge it; never raises: an error becomes the
    case's verdict. ``fmus``: name -> FMU path (``plant``, ``controller``, ``tracking``,
    ``hil_stub``, ``vendor`` as the case needs); ``mapping``: a vendor plant's
    :class:`rigs.plants.mapping.Mapping` (None: the plant uses golfrig's names). A vendor case
    runs :func:`rigs.plan.scenarios.run_swing` with the mapping, as ``golfrig swing --plant
    FILE --mapping SSD`` does (its pre-check ran once before the campaign). A case with
    ``run["isolate"]`` runs its plant FMU in a child process (:mod:`rigs.plants.isolate`):
    a segfault there is this case's error ("co-simulation: [plant] plant FMU crashed:
    signal 11 (SIGSEGV) in fmi2DoStep at t = ... s ..."). Returns
    ``should_stop`` (this process's :class:`rigs.cosim.interrupts.StopRequest`): a golfrig
    or vendor plant's co-simulation runs with it deferred (a signal inside an FMU's
    Python ``doStep`` would be the FMU's error, not a stop) and a stop it asked for ends
    the campaign (:func:`_honour`). Returns
    ``key``, ``index``, ``values``, ``error``, ``seconds``, ``verdicts``
    (``Verdict._asdict()`` each) and, for a case that failed a requirement and
    ``keep_data``, its result array as ``data`` (for the report's figure).

    ``warm`` (a campaign with ``[planning] warm = true``, :mod:`rigs.campaign.warm`): the
    solved plans of the case's nearest anchors (nearest first; ``()``: an anchor, planned
    in full) an energy case on golfrig's plant is warm-started from
    (:func:`rigs.plan.warm.plan_warm`); the result then has ``plan_path`` ("warm" or
    "full"; "" for a case the planner does not plan), ``plan_runs`` and ``plan`` (the
    case's :class:`rigs.plan.plan.Plan`, for the warm starts of others).
    """
    from rigs.plan.scenarios import fmu_parameters, plan, robot_ticks
    from rigs.verify.requirements import evaluate

    t0 = time.perf_counter()
    sc = case.scenario
    out = dict(key=case.key, index=case.index, values=case.values, error=None, verdicts=[],
               pid=os.getpid())
    if warm is not None:
        out.update(plan_path="", plan_runs="", plan=None)
    try:
        kind = case.run["controller"], case.run["plant"]
        extra = None
        if kind == ("tracking", "golfrig"):
            from rigs.experiment.run import run_experiment

            with tempfile.TemporaryDirectory(prefix="golfrig-case-") as tmp:
                rep = run_experiment(sc, fmus, tmp, mm=case.run["mismatch"], plots=False,
                                     log=_quiet)
            res = rep.result
        elif kind == ("energy", "hil"):
            plan(sc, log=_quiet)
            res, limits = _run_hil(sc, case, fmus)
            if len(res.data) >= 2:
                extra = _hil_link(res, limits)
        elif kind == ("energy", "golfrig"):
            if warm is None:
                plan(sc, log=_quiet)
            elif sc.mode == "planned" and sc.plan is None:
                from rigs.plan.warm import plan_warm

                out["plan_path"], out["plan_runs"] = plan_warm(sc, warm)
                out["plan"] = sc.plan
            pp, cp = fmu_parameters(sc)
            from rigs.cosim.master import cosimulate

            with getattr(should_stop, "deferred", contextlib.nullcontext)():
                res = cosimulate(fmus["plant"], fmus["controller"], t_end=sc.t_end, h=sc.h,
                                 plant_params=pp, controller_params=cp,
                                 coupling=case.run.get("coupling", "gauss-seidel"),
                                 plant_slave=_plant_slave(case), should_stop=should_stop)
            _honour(should_stop)
        elif kind == ("energy", "vendor"):
            from rigs.plan.scenarios import run_swing

            # golfrig swing --plant FILE: with a mapping the master sets the mapping's
            # vendor parameters; without one, none of golfrig's names
            rep = run_swing(sc, fmus["vendor"], fmus["controller"], None, plots=False,
                            mapping=mapping, plant_params_override=None if mapping
                            is not None else {}, log=_quiet,
                            coupling=case.run.get("coupling", "gauss-seidel"),
                            plant_slave=_plant_slave(case), should_stop=should_stop)
            _honour(should_stop)
            res = rep.result
        else:
            raise ValueError(f"controller {kind[0]!r} on plant {kind[1]!r} is not supported")
        if res.error:
            out["error"] = f"co-simulation: {res.error}"
        if len(res.data) < 2:
            out["error"] = out["error"] or "co-simulation: stopped before its first step"
        elif not res.error or extra is not None:
            out["verdicts"] = [_verdict_dict(v) for v in evaluate(
                res.data, sc.pc, sc.pm, case.spec, ticks=robot_ticks(res))]
            if extra is not None:
                out["verdicts"].append(extra)
            if keep_data and any(v["passed"] is False for v in out["verdicts"]):
                out["data"] = res.data
    except Exception as e:  # noqa: BLE001 - one failed case must not end the campaign
        out["error"] = f"{type(e).__name__}: {e}"
    out["seconds"] = time.perf_counter() - t0
    return out


def _local_task(args, should_stop=None):
    case, fmus, mapping, *warm = args  # warm: the anchors' plans (rigs.campaign.warm)
    return run_case(case, fmus, mapping=mapping, should_stop=should_stop,
                    warm=warm[0] if warm else None)


def lost_case(task, reason) -> dict:
    """The result of a case whose worker process died each time it ran it (a crash that
    takes its process down: run it with ``isolate``): an error, not a verdict."""
    case = task[0]
    return dict(key=case.key, index=case.index, values=case.values, verdicts=[], pid=None,
                error=f"the worker process running this case {reason} (twice: the case "
                "kills its process; isolate = true runs its plant FMU in a child)",
                seconds=math.nan)


def run_local(cases, fmus: dict, processes: int, record, mapping=None, log=None,
              should_stop=None, warm=None, batch=False) -> None:
    """Run ``cases`` on ``processes`` processes, this one included (``processes == 1``:
    here alone; else this process and ``processes - 1`` spawned workers, each taking the
    next case left: :func:`rigs.campaign.pool.run_pool`), calling ``record(result)`` in this
    process once per case as each finishes (``mapping``: a vendor plant's, passed to each
    case). A worker that dies (``kill -9``) loses nothing: its cases run again on a fresh
    worker; a case that kills its worker twice is recorded as an error
    (:func:`lost_case`); ``log(line)`` is told of each death. SIGINT or SIGTERM drops the
    cases not yet started and terminates the workers; ``should_stop``: this process's
    stop request, for its own cases (:func:`run_case`). ``warm``: case index -> its
    anchors' plans (:func:`run_case`'s ``warm``; None: not a warm-planned campaign);
    ``batch``: the workers load the batch core before their first case."""
    import functools

    from rigs.campaign.pool import run_pool
    from rigs.campaign.throughput import warm_up

    fmus = {k: str(v) for k, v in fmus.items()}
    tasks = [(c, fmus, mapping) if warm is None else (c, fmus, mapping, warm[c.index])
             for c in cases]
    start = functools.partial(warm_up, fmus.get("plant"), fmus.get("controller"),
                              batch=batch)
    run_pool(_local_task, tasks, processes, on_result=record, warm=start, on_lost=lost_case,
             here=functools.partial(_local_task, should_stop=should_stop),
             log=None if log is None else (lambda m: log(f"golfrig campaign: {m}")))


def fmu_blobs(fmus: dict) -> dict:
    """name -> (sha256, file name, bytes) of each FMU: what is shipped to Dask workers."""
    out = {}
    for name, p in fmus.items():
        data = Path(p).read_bytes()
        out[name] = (hashlib.sha256(data).hexdigest(), Path(p).name, data)
    return out


def materialise(blobs: dict, root) -> dict:
    """Write each shipped FMU under ``root/<sha256>/<name>`` once (atomically: a temporary
    name, then ``os.replace``) and return name -> path."""
    paths = {}
    for name, (sha, fname, data) in blobs.items():
        p = Path(root) / sha / fname
        if not p.is_file():
            p.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=p.parent, suffix=".part")
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, p)
        paths[name] = str(p)
    return paths


def dask_case(case, blobs, mapping=None):
    """The Dask task: the shipped FMUs in this worker's own folder, then :func:`run_case`
    (with the shipped mapping of a vendor plant). The result array of a failed case
    travels back for the report's figure."""
    from distributed import get_worker

    root = Path(get_worker().local_directory) / "golfrig-fmus"
    return run_case(case, materialise(blobs, root), mapping=mapping)


def run_dask(cases, fmus: dict, address: str, record, log=print, timeout: float = 30.0,
             mapping=None) -> dict:
    """Run ``cases`` on the Dask scheduler at ``address``; ``record(result)`` as each
    finishes (in this process). ``mapping``: a vendor plant's, broadcast to the workers
    with the FMUs. Returns ``workers`` (at the start) and ``executions`` (pid -> cases
    finished there). SIGINT cancels the cases not yet finished."""
    from distributed import Client, as_completed

    blobs = fmu_blobs(fmus)
    token = hashlib.sha256(repr(sorted((k, v[0]) for k, v in blobs.items())).encode()
                           ).hexdigest()[:8]
    with Client(address, timeout=timeout, set_as_default=False) as client:
        workers = len(client.scheduler_info().get("workers", {}))
        log(f"golfrig campaign: Dask scheduler {address}: {workers} worker(s); shipping "
            f"{len(blobs)} FMU(s), {sum(len(b[2]) for b in blobs.values()) / 1e6:.1f} MB"
            + (" and the plant's mapping" if mapping is not None else ""))
        shipped = client.scatter(blobs, broadcast=True, hash=False)
        extra = ()
        if mapping is not None:  # one object, not a collection: one future
            extra = (client.scatter(mapping, broadcast=True, hash=False),)
        futs = [client.submit(dask_case, c, shipped, *extra,
                              key=f"golfrig-case-{token}-{c.index}-"
                              f"{hashlib.sha256(c.key.encode()).hexdigest()[:12]}",
                              pure=False) for c in cases]
        seen = {}
        try:
            for fu in as_completed(futs, loop=client.loop):
                r = fu.result()
                seen[r["pid"]] = seen.get(r["pid"], 0) + 1
                record(r)
        except BaseException:
            client.cancel(futs)
            raise
    return dict(workers=workers, executions=seen)
