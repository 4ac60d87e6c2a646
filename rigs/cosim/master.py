"""The co-simulation master: a plant FMU and a controller FMU on fmpy's low-level API.

:func:`cosimulate` sets a run up, runs it and tears it down; the parts it plugs together
are, as in libcosim (cosim/slave, cosim/algorithm, cosim/observer, cosim/execution):

* the slaves (:mod:`rigs.cosim.slave`): one FMU instance each, name-based access;
* the plant as the algorithm sees it (:mod:`rigs.cosim.ports`): golfrig's names, a vendor's
  through a ``mapping`` (:mod:`rigs.plants.mapping`; ``None`` = golfrig's own names), a
  hardware link paced by its own ticks;
* the coupling algorithm (:mod:`rigs.cosim.algorithm`): one macro step's FMI calls,
  ``coupling="gauss-seidel"`` (default, no delay) or ``"jacobi"`` (one step of input delay:
  the result's ``tau1_cmd``/``tau2_cmd`` are then the commands the plant received in each
  step);
* the observers (:mod:`rigs.cosim.observers`): the recorder of the result table, the
  hardware link's health, real-time pacing, the stop flag, progress;
* the one stepping loop (:mod:`rigs.cosim.execution`), or, for golfrig's own FMUs, the
  same calls through raw tables, in C where it can (:mod:`rigs.cosim.fastloop`).

Row k of the result has y_k, u_k and the torques the plant applied over the step
(:mod:`rigs.cosim.results`). Connections are made by variable name (value references are looked
up in each model description).

A plant that cannot handle variable step sizes and declares a DefaultExperiment step is
stepped at that step, several times per macro step; the macro step must be a multiple.

Hardware in the loop: a plant with a ``link_ok`` output is a link to hardware (the HIL
stub, ``plant_fmu/golfrig_hil_stub.py``). The master then refuses a macro step other than
the plant's own period (no step-size change) and, as always, never rolls back (it uses no
FMU state). The hardware is the loop's clock: each plant ``doStep`` returns at the robot's
tick, so in real-time mode the pacer does not wait: it is anchored at the first step's
return and records, for each later step, how late its command left against the tick grid
(:class:`rigs.cosim.ports.TickPacedPlant`). The stub's health outputs are
recorded in ``CosimResult.plant_extra``.

On an FMU error (fmpy raises for fmi2Discard/fmi2Error/fmi2Fatal) the master stops calling
that FMU at once (after a fatal status a further call may crash the process), terminates
and frees the other one, keeps every row computed so far, writes them to the CSV and
reports the FMU's own log message in ``CosimResult.error``. A ``should_stop`` hook (e.g. a
flag set by a SIGINT/SIGTERM handler) is asked before each step; when it says stop, the
run ends the same way, with ``CosimResult.interrupted`` set and no FMU blamed.

Speed: for golfrig's own FMUs (no mapping, FMI 2.0, either coupling, no HIL, no real-time
pacing) the algorithm's link is a lean one (:class:`~rigs.cosim.fastloop.FastTables`): 8
raw FMI calls per step through the libraries' own symbols, each output read straight into
row k of a raw table allocated once, and the result table computed from the raw tables
after the loop, with the same values bit for bit as the general link's recorder. The
cyclic garbage collector is paused during that loop.

The lean link runs in C where it can (``loop="auto"``, the default): the compiled loop
``native/golfrig_master_loop.c``, built at first use with the shim's C compiler into a
cache folder and loaded by ctypes (:mod:`native.master_loop`), makes the same 8 calls in
the same order through the same function pointers into the same tables, so the table is
the same bit for bit; it does not know the model. Each ctypes call from Python costs
about a microsecond, most of a native FMU's step: through the compiled loop the native
pair steps in ~1-2 µs instead of ~10 µs (``benchmarks/native_bench.py``), the pythonfmu
pair gains those microseconds too. It returns to Python every 128 rows (so Ctrl-C is
handled within a chunk) and at the first status above fmi2Warning, non-finite plant
output, stop request or raising hook, with the row, the call and the counters where the
Python loop would have them: the error attribution, messages, partial table and CSV are
the Python loop's. ``should_stop`` and ``progress`` are called from C through ctypes
callbacks exactly where the Python loop calls them (once per step; ~1 µs each when
given). Without a C compiler (or where the library cannot be built or loaded) the lean
link runs in the Python loop; ``CosimResult.loop`` says which loop ran ("c", "python",
"general") and ``CosimResult.loop_note`` why "auto" did not run C. ``loop="python"`` or
``"general"`` forces the Python loop (on the lean or the general link), ``loop="c"``
refuses (``MasterError``) to run without the compiled loop. ``CosimResult.seconds`` has
the wall times of setup, loop, finish and CSV.

Memory: the result table (n_steps + 1 rows) is allocated once and filled in place, so a
long run's memory is the table's (160 B per row; the lean link's raw tables add 136 B per
row until the run ends) and nothing per step; each FMU is unzipped
once per process (:mod:`rigs.cosim.fmu_cache`) and loaded from the same folder every run, so
thousands of runs in one process do not pile up copies of the FMU binaries.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmu_src.model.params import PlantParams, make_params
from fmu_src.model.signals import CONTROLLER_INPUTS, MODEL_PREFIX
from native.master_loop import LoopUnavailable
from rigs.cosim.algorithm import ALGORITHMS, COUPLINGS, RunState
from rigs.cosim.execution import run_steps
from rigs.cosim.fastloop import FastTables
from rigs.cosim.fmu_cache import FmuCache
from rigs.cosim.observers import (
    HEALTH_NAMES,
    HealthRecorder,
    Progress,
    RealTimePacing,
    Recorder,
    StopFlag,
)
from rigs.cosim.ports import PlantNames, SlaveLink, TickPacedPlant
from rigs.cosim.realtime import Pacer
from rigs.cosim.results import DTYPE, step_count, write_csv
from rigs.cosim.slave import MasterError, Slave

#: ``cosimulate(loop=...)``: which stepping loop (see the module docstring, "Speed")
LOOPS = ("auto", "c", "python", "general")


@dataclass
class CosimResult:
    """What :func:`cosimulate` returns."""

    data: np.ndarray                 # rigs.cosim.results structured array, time first
    error: str | None = None         # None, the failing FMU's own message, or "interrupted
                                     # at t = ... s" (``should_stop``)
    failed: str | None = None        # "plant", "controller" (or "master": should_stop
                                     # raised) on a failure; None when interrupted
    log: list = field(default_factory=list)   # FMU log lines "[plant] STATUS category: msg"
    meta: dict = field(default_factory=dict)
    csv: Path | None = None
    realtime: dict | None = None     # pacing statistics in real-time mode
    plant_extra: np.ndarray | None = None  # extra plant outputs (HIL health), time first
    interrupted: bool = False        # stopped early by ``should_stop``
    loop: str = "general"            # the loop that ran: "c", "python" (the lean link, in
                                     # C or in the Python loop) or "general" (the Python
                                     # loop on the general link; ``cosimulate(loop=...)``)
    loop_note: str = ""              # why loop="auto" did not run the compiled loop, if so
    wiring: list = field(default_factory=list)  # the connections the master made:
                                     # (from FMU, variable, to FMU, variable), :func:`wiring`
    seconds: dict = field(default_factory=dict)  # wall time [s]: setup (load, instantiate,
                                     # parameters, initialization), loop (the steps), finish
                                     # (result table, terminate, free), csv (writing it)


def wiring(names: PlantNames) -> list:
    """The connections of one run, ``(from, variable, to, variable)`` with from/to
    "plant", "controller" or "master" (the recorder): the plant's joint-state outputs into
    the controller's inputs, the controller's torques into the plant's inputs (a vendor's
    variable names through its mapping) and the optional outputs the master records."""
    out = [("plant", n, "controller", s.name) for n, s in zip(names.out_names,
                                                             CONTROLLER_INPUTS)]
    out += [("controller", s, "plant", lk.name) for s, lk in zip(("tau1", "tau2"), names.ins)]
    out += [("plant", lk.name, "master", n) for n, lk in names.optional.items()]
    return out


def _last_error(log, role, exc) -> str:
    mine = [ln for ln in log if ln.startswith(f"[{role}]")
            and (" ERROR " in ln or " FATAL " in ln or " DISCARD " in ln)]
    if not mine:
        return f"[{role}] {exc}"
    # the first message is the FMU's own reason; later ones are follow-ups (e.g. the shim)
    return mine[0] + (f" | then: {mine[-1]}" if len(mine) > 1 else "") + f" ({exc})"


def _check_choices(coupling, loop, h, t0, t_end) -> None:
    if coupling not in COUPLINGS:
        raise MasterError(f"coupling = {coupling!r}; choose one of {COUPLINGS}")
    if loop not in LOOPS:
        raise MasterError(f"loop = {loop!r}; choose one of {LOOPS}")
    if not (math.isfinite(h) and h > 0.0):
        raise MasterError(f"h = {h!r} s: the macro step must be finite and > 0")
    if not (math.isfinite(t_end) and t_end > t0):
        raise MasterError(f"t_end = {t_end!r} s must be finite and > t0 = {t0!r} s")


def _open(plant, controller, h, state, slaves, log, logging_on, fmu_cache, plant_slave=None):
    """The two slaves, and whether the plant is a hardware link; ``MasterError`` for a
    macro step the plant cannot take."""
    slaves["plant"] = P = (plant_slave or Slave)(plant, "plant", log, logging_on, fmu_cache)
    state.role = "controller"
    slaves["controller"] = C = Slave(controller, "controller", log, logging_on, fmu_cache)
    state.role = "plant"
    if P.fixed_step is not None:
        ratio = h / P.fixed_step
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise MasterError(
                f"h = {h} s: the plant only steps at multiples of its fixed step "
                f"{P.fixed_step} s (canHandleVariableCommunicationStepSize=false); "
                f"choose h = n * {P.fixed_step}")
    hil = P.has("link_ok")
    if hil and (P.fixed_step is None or abs(h - P.fixed_step) > 1e-12):
        raise MasterError(f"h = {h} s: a hardware link steps only at its own period "
                          f"({P.fixed_step} s); the master does not change it")
    return P, C, hil


def _controller_model(C, controller_params) -> PlantParams:
    """The controller's model of the plant (R12), for derived diagnostics."""
    model = {}
    for name in PlantParams._fields:
        v = C.vars.get(MODEL_PREFIX + name)
        if v is not None and v.start is not None:
            model[name] = float(v.start)
    model.update({k[len(MODEL_PREFIX):]: v for k, v in (controller_params or {}).items()
                  if k.startswith(MODEL_PREFIX)})
    return make_params(PlantParams, **model)


def _set_up(P, C, state, plant_params, controller_params, mapping, t0, t_end):
    """Parameters, the plant's contract names and initialization (``state.role``: who is
    blamed, and stopped, if a call fails); the controller's model of the plant."""
    state.role = "controller"
    C.set_all(controller_params or {})
    state.role = "plant"
    P.set_all(plant_params or {})
    if mapping is not None:
        for name, value in mapping.parameters.items():
            P.set(name, value)
    names = PlantNames(P, mapping)
    pm = _controller_model(C, controller_params)
    P.initialize(t0, t_end)
    state.role = "controller"
    C.initialize(t0, t_end)
    state.role = "plant"
    return names, pm


class _Loop:
    """The loop a run takes: the algorithm of its coupling on the lean or the general
    link, the observers plugged, and the compiled loop when it runs (see :func:`_choose`)."""

    def __init__(self, algorithm, observers, tables=None, compiled=None, note=""):
        self.algorithm, self.observers = algorithm, observers
        self.tables, self.compiled, self.note = tables, compiled, note
        self.ran = "general" if tables is None else ("python" if compiled is None else "c")

    def run(self, state, n_steps) -> None:
        if self.compiled is not None:
            self.tables.run_compiled(self.compiled, state)
        else:
            run_steps(self.algorithm, self.observers, state, n_steps)

    def fill(self, data, written, pm) -> None:
        """The lean link's rows into the result table (the general link's are there)."""
        if self.tables is not None:
            self.tables.fill(data, written, pm, self.algorithm.plant_rows(written))


def _choose(P, C, names, pm, buf, state, algorithm_cls, *, loop, hil, pacer, mapping, health,
            should_stop, progress, n_steps, t0, h) -> _Loop:
    """The algorithm's link and observers for this run: the lean link (in C where it
    builds) for golfrig's own FMUs unless ``loop="general"``, else the general link with
    the recorder; pacing for a real-time run, the tick pacing and health for a HIL link."""
    plant_step = TickPacedPlant(P, pacer).do_step if (pacer is not None and hil) else None
    link = SlaveLink(P, C, names, t0, h, plant_step)
    flags = ([StopFlag(should_stop)] if should_stop is not None else []) + \
        ([Progress(progress, n_steps)] if progress is not None else [])
    tables = FastTables.make(P, C, n_steps, names, t0, h, algorithm_cls.delay) \
        if (loop != "general" and not hil and pacer is None and mapping is None) else None
    if loop == "c" and tables is None:
        raise MasterError("loop = 'c': the compiled loop runs golfrig's own interface "
                          "only (FMI 2.0 plant and controller with golfrig's variables, "
                          "no mapping, no HIL link, no real-time pacing)")
    if tables is not None:
        compiled, note = None, ""
        if loop in ("auto", "c"):
            try:
                compiled = tables.compiled(should_stop, progress)
            except LoopUnavailable as exc:
                if loop == "c":
                    raise MasterError(f"loop = 'c': the compiled loop is unavailable: "
                                      f"{exc}") from None
                note = f"compiled loop unavailable: {exc}"
        return _Loop(algorithm_cls(tables, state, t0, h), flags, tables, compiled, note)
    algorithm = algorithm_cls(link, state, t0, h)
    observers = [RealTimePacing(pacer)] if (pacer is not None and not hil) else []
    observers.append(Recorder(buf, link, algorithm, pm, t0, h))
    if health is not None:
        observers.append(health)
    return _Loop(algorithm, observers + flags)


def _pause_gc() -> bool:
    """Disable the cyclic garbage collector; whether it was enabled."""
    was = gc.isenabled()
    gc.disable()
    return was


def cosimulate(plant, controller, *, t_end=6.0, h=1e-3, t0=0.0, plant_params=None,
               controller_params=None, mapping=None, realtime=False, out_csv=None,
               progress=None, logging_on=True, coupling="gauss-seidel",
               should_stop: Callable[[], bool] | None = None,
               fmu_cache: FmuCache | None = None, loop: str = "auto",
               plant_slave=None) -> CosimResult:
    """Co-simulate ``plant`` and ``controller`` FMUs (paths) and return the result.

    Parameters
    ----------
    plant, controller : path-like      FMUs (FMI 2.0 or 3.0 co-simulation)
    t_end, t0, h : float [s]           stop time, start time, macro step
    plant_params : dict, optional      plant variable name -> value (golfrig names; a
                                       vendor's are set through ``mapping.parameters``)
    controller_params : dict, optional controller variable name -> value (e.g. ``v_x``,
                                       ``model.l1``)
    mapping : rigs.plants.mapping.Mapping, optional   vendor plant mapping
    realtime : bool                    pace macro steps against the wall clock
    out_csv : path-like, optional      CSV written at the end, also after a failure
    progress : callable(k, n), optional
    coupling : "gauss-seidel" (default: no delay) or "jacobi" (one step of input delay)
    should_stop : callable() -> bool, optional
                                       asked once per macro step, before the step (e.g. a
                                       flag a SIGINT/SIGTERM handler sets); True stops the
                                       run cleanly: no further FMU call but terminate and
                                       free, the rows so far kept (and written to
                                       ``out_csv``), ``interrupted = True``, ``error =
                                       "interrupted at t = ... s"``, ``failed = None``
    fmu_cache : rigs.cosim.fmu_cache.FmuCache, optional
                                       where the FMUs are unzipped (once each); default:
                                       the process's :func:`rigs.cosim.fmu_cache.default_cache`
    loop : "auto" (default), "c", "python" or "general"
                                       the stepping loop (module docstring, "Speed"):
                                       "auto" the compiled loop where the lean link
                                       applies and the loop builds, else the Python loop
                                       on the lean link, else on the general one; "c" the
                                       compiled loop or ``MasterError``; "python" the
                                       Python loop on the lean link; "general" the Python
                                       loop on the general link. Every choice gives the
                                       same table bit for bit; ``CosimResult.loop`` is the
                                       one that ran
    plant_slave : class, optional      what opens the plant instead of
                                       :class:`~rigs.cosim.slave.Slave` (same arguments
                                       and interface), e.g.
                                       :class:`rigs.plants.isolate.IsolatedSlave`: the
                                       plant in a child process (the general link)
    """
    _check_choices(coupling, loop, h, t0, t_end)
    n_steps = step_count(t0, t_end, h)
    w_start = time.perf_counter()
    w_loop = None
    log: list = []
    slaves = {}
    state = RunState()
    # the result table, allocated once (pages are touched only as rows are written) and
    # written row by row through a 2-D float view: no per-step lists kept
    data = np.zeros(n_steps + 1, dtype=DTYPE)
    buf = data.view(np.float64).reshape(n_steps + 1, len(DTYPE.names))
    failed = None
    chosen = pacer = health = None
    gc_was_enabled = False
    wired: list = []
    try:
        P, C, hil = _open(plant, controller, h, state, slaves, log, logging_on, fmu_cache,
                          plant_slave)
        health_names = [n for n in HEALTH_NAMES if P.has(n)] if hil else []
        if health_names:
            health = HealthRecorder(P, health_names, n_steps + 1, t0, h)
        names, pm = _set_up(P, C, state, plant_params, controller_params, mapping, t0, t_end)
        wired = wiring(names)
        if realtime:
            pacer = Pacer(h)
            # a full garbage collection can stall the loop for tens of ms (a hardware
            # watchdog trips at 50 ms): collect now, none during the real-time loop
            gc.collect()
            gc_was_enabled = _pause_gc()
        chosen = _choose(P, C, names, pm, buf, state, ALGORITHMS[coupling], loop=loop,
                         hil=hil, pacer=pacer, mapping=mapping, health=health,
                         should_stop=should_stop, progress=progress, n_steps=n_steps,
                         t0=t0, h=h)
        w_loop = time.perf_counter()
        if chosen.tables is not None and not gc_was_enabled:
            # the lean link allocates no container per step that outlives the step, so the
            # cyclic collector would only scan the FMUs' short-lived tuples (~1 % of a loop)
            gc_was_enabled = _pause_gc()
        chosen.run(state, n_steps)
    except MasterError:
        for s in slaves.values():
            s.close()
        raise
    except Exception as exc:  # noqa: BLE001 - an FMU failure: keep the results
        failed = state.role
        state.error = _last_error(log, state.role, exc)
        if state.role in slaves:
            slaves[state.role].failed(exc)
    finally:
        w_end = time.perf_counter()
        if gc_was_enabled:
            gc.enable()
        for s in slaves.values():
            s.close()
    if chosen is not None:
        chosen.fill(data, state.written, pm)
    res = _result(data, state, failed, log, chosen, pacer, health,
                  meta=dict(plant=str(plant), controller=str(controller), h=h, t0=t0,
                            t_end=t_end, steps_done=state.done, error=state.error or ""))
    res.wiring = wired
    w_fin = time.perf_counter()
    if out_csv is not None:
        res.csv = write_csv(out_csv, res.data, res.meta)
    w_csv = time.perf_counter()
    w_loop = w_loop if w_loop is not None else w_end
    res.seconds = dict(setup=w_loop - w_start, loop=w_end - w_loop, finish=w_fin - w_end,
                       csv=w_csv - w_fin)
    return res


def _result(data, state, failed, log, chosen, pacer, health, meta) -> CosimResult:
    written = state.written
    # the rows done, without keeping the unused part of the preallocated table alive
    data = data if written == len(data) else data[:written].copy()
    res = CosimResult(data=data, error=state.error, failed=failed, log=log, meta=meta,
                      interrupted=state.interrupted,
                      loop=chosen.ran if chosen is not None else "general",
                      loop_note=chosen.note if chosen is not None else "")
    if pacer is not None:
        res.realtime = pacer.stats()
    if health is not None:
        res.plant_extra = health.rows(written)
    return res
