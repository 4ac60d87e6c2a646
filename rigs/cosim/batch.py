"""Many co-simulated swings per C call: the FMU path's results without the FMUs (issue 26).

:func:`run_batch` runs a list of :class:`BatchSwing` (a robot, the controller's parameters
with its plan's knobs baked in, the controller's model, the start, ``t_end``, ``h``) in one
call of ``native/golfrig_batch.c`` per chunk (:mod:`native.batch` builds and loads it):
the master's loop on golfrig's own plant and controller FMUs, either coupling, with the
FMUs' per-step logic (the plant's step and its physical-bound and finiteness checks, the
controller's law on the plant's outputs with its committed previous command) sequencing
the functions ``native/codegen.py`` generates from ``fmu_src`` (the one copy of the
equations). Each swing's result table is :func:`rigs.cosim.master.cosimulate`'s, column
for column (the same rows to 1e-12, bit for bit in practice:
``tests/cosim/test_batch.py``), and the FMU path stays the judge of a final swing.

What it is for: the planner's inner searches (a plan judged on ~12 corner robots per
candidate, :mod:`rigs.plan.robust`) and campaigns ask for many short swings whose
tables only feed a metric. The metric stays the caller's (``summarise``: e.g.
:func:`rigs.verify.metrics.swing_metrics` or :func:`rigs.plan.robust.corner_margins`, layers
above this one): with ``keep_tables=False`` only its result is kept per swing.

Not covered (``ValueError`` naming it; run those through the FMUs): the plant's sensing
(``command_delay``, ``sensor_delay``, ``velocity_estimate``), a step needing more than
:data:`fmu_src.model.integrate.MAX_SUBSTEPS` substeps, a start posture the plant FMU refuses
(:func:`check_start`). A swing the FMUs would stop early ends at the same row with
``status`` "plant" (the plant refused step ``steps``) or "controller" (the law of row
``len(data)`` failed), the exception's class and message in ``error`` where one was
raised (the FMUs' own messages, with their context, come from the FMU path).
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field

import numpy as np

from fmu_src.model.dynamics import physical_bound_violation
from fmu_src.model.integrate import MAX_SUBSTEPS, substeps
from fmu_src.model.kinematics import L_START_MIN, pseudo_length_sq
from fmu_src.model.params import PlantSetup, plant_setup
from fmu_src.model.stops import stop_torque
from native import batch as _native
from rigs.cosim.algorithm import COUPLINGS
from rigs.cosim.results import DTYPE, NAMES, step_count

#: swings per C call: bounds the row buffers (a 4.5 s swing at 1 ms is 0.72 MB)
CHUNK = 32
if _native.ROW != len(NAMES):
    raise ImportError(f"native/golfrig_batch.c writes {_native.ROW} columns, the result "
                      f"table has {len(NAMES)}")


@dataclass(frozen=True)
class BatchSwing:
    """One swing: ``plant`` the robot (the plant FMU's PlantParams), ``controller`` the
    ControllerParams (a plan applied: :meth:`rigs.plan.plan.Plan.apply`), ``model`` the
    controller's model (its ``model.*``; None: ``plant``), ``setup`` the PlantSetup (None:
    the FMU's start values, :func:`fmu_src.model.params.plant_setup`), ``t_end`` and ``h`` [s]
    (from t0 = 0)."""

    plant: object
    controller: object
    model: object = None
    setup: object = None
    t_end: float = 6.0
    h: float = 1e-3

    @classmethod
    def of(cls, sc, plant=None) -> BatchSwing:
        """The swing of a :class:`rigs.plan.scenarios.Scenario` (its robot, or ``plant``),
        as :func:`rigs.plan.scenarios.fmu_parameters` hands it to the FMUs."""
        return cls(sc.pm if plant is None else plant, sc.pc, sc.model, sc.setup, sc.t_end,
                   sc.h)


@dataclass
class BatchResult:
    """One swing's outcome: ``data`` the result table (None with ``keep_tables=False``),
    ``status`` ("done", "stopped": the impact stop test met, "plant", "controller",
    "setup": see the module docstring), ``error`` (None, or what failed), ``steps`` the
    macro steps done, ``summary`` what ``summarise`` returned (None without one)."""

    data: np.ndarray | None
    status: str
    error: str | None
    steps: int
    summary: object = None
    rows: int = field(default=0)


def check_start(plant, setup) -> str | None:
    """Why the plant FMU would refuse this start (its ``_initialize``: the pseudo link
    shorter than :data:`fmu_src.model.kinematics.L_START_MIN`, a start beyond the physical
    bounds), or None."""
    x = (setup.theta1_0, setup.theta2_0, setup.dtheta1_0, setup.dtheta2_0)
    ell = math.sqrt(max(pseudo_length_sq(x[1], plant), 0.0))
    if ell < L_START_MIN:
        return f"start posture: pseudo-link length l = {ell!r} m < {L_START_MIN!r} m"
    problem = physical_bound_violation(x, stop_torque(x[1], x[3], plant))
    return f"start posture: {problem}" if problem else None


def _refusal(s: BatchSwing, setup) -> str | None:
    p = s.plant
    if p.command_delay > 0.0 or p.sensor_delay > 0.0 or p.velocity_estimate >= 0.5:
        return ("the plant's sensing (command_delay, sensor_delay, velocity_estimate) is "
                "not in the batch: run this swing through the FMUs")
    if substeps(s.h, setup.h_int_max) > MAX_SUBSTEPS:
        return f"h = {s.h!r} s needs more than {MAX_SUBSTEPS} RK4 substeps"
    return check_start(p, setup)


def available() -> tuple[bool, str]:
    """``(True, path)`` when the batch library builds and loads here, else ``(False,
    why)``."""
    try:
        _native.load()
    except _native.BatchUnavailable as exc:
        return False, str(exc)
    return True, str(_native.build())


def run_batch(swings, *, coupling: str = "gauss-seidel", stop_at_impact: bool = False,
              summarise=None, keep_tables: bool = True, threads: int = 1,
              chunk: int = CHUNK) -> list[BatchResult]:
    """Run ``swings`` (:class:`BatchSwing`) and return one :class:`BatchResult` each, in
    order.

    ``coupling``: "gauss-seidel" or "jacobi" (:mod:`rigs.cosim.algorithm`);
    ``stop_at_impact``: end each swing on the row where theta crosses 0 upward after
    t = 0 (:class:`rigs.plan.reference.CrossingStop`'s test; status "stopped"): the rows
    an impact-speed search needs; ``summarise(data, swing)``: called per swing on its
    table (e.g. a metric), its result in ``summary``; ``keep_tables=False`` drops the
    tables after it (``summarise`` then gets a view into the chunk's row buffer, no
    copy: keep what it computes, not the table); ``threads``: POSIX threads the C shares
    each chunk among (1: this thread; the generated code keeps no global state);
    ``chunk``: swings per C call.
    Raises ``ValueError`` for a swing the batch does not cover (module docstring) and
    :class:`native.batch.BatchUnavailable` when the library cannot be built here."""
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling = {coupling!r}; choose one of {COUPLINGS}")
    swings = list(swings)
    default_setup = None
    prepared = []
    for i, s in enumerate(swings):
        setup = s.setup
        if setup is None:
            default_setup = default_setup or plant_setup()
            setup = default_setup
        if not isinstance(setup, PlantSetup):
            raise TypeError(f"swing {i}: setup {type(setup).__name__}, not a PlantSetup")
        why = _refusal(s, setup)
        if why:
            raise ValueError(f"swing {i}: {why}")
        if not (math.isfinite(s.h) and s.h > 0.0 and math.isfinite(s.t_end)
                and s.t_end > 0.0):
            raise ValueError(f"swing {i}: h = {s.h!r} s, t_end = {s.t_end!r} s: both finite "
                             f"and > 0")
        prepared.append((s, setup))
    lib = _native.load()
    out = []
    for c0 in range(0, len(prepared), max(1, int(chunk))):
        part = prepared[c0:c0 + max(1, int(chunk))]
        out.extend(_run_chunk(lib, part, coupling == "jacobi", stop_at_impact, summarise,
                              keep_tables, threads))
    return out


def _run_chunk(lib, part, jacobi, stop, summarise, keep_tables, threads) -> list:
    """One C call over ``part`` ((swing, setup) pairs); the results."""
    n = len(part)
    steps = [step_count(0.0, s.t_end, s.h) for s, _ in part]
    width = max(steps) + 1
    rows = np.empty((n, width, _native.ROW), dtype=np.float64)
    arr = (_native.Swing * n)()
    keep = []  # the parameter arrays, alive until the call returns
    base, stride = rows.ctypes.data, rows.strides[0]
    for i, ((s, setup), n_steps) in enumerate(zip(part, steps)):
        model = s.plant if s.model is None else s.model
        packed = tuple(np.asarray(t, dtype=np.float64) for t in (s.plant, model,
                                                                   s.controller))
        keep.append(packed)
        w = arr[i]
        w.pp, w.pm, w.pc = (a.ctypes.data for a in packed)
        w.x0[:] = (setup.theta1_0, setup.theta2_0, setup.dtheta1_0, setup.dtheta2_0)
        w.h, w.nsub = s.h, float(substeps(s.h, setup.h_int_max))
        w.n_steps, w.jacobi, w.stop = n_steps, int(jacobi), int(stop)
        w.rows = base + i * stride
    lib.golfrig_batch_run(ctypes.addressof(arr), n, int(threads))
    del keep
    results = []
    for i, (s, _) in enumerate(part):
        w = arr[i]
        k = int(w.n_rows)
        # a copy to keep; a view into the chunk's buffer for summarise alone
        table = rows[i, :k].copy() if keep_tables else rows[i, :k]
        data = table.view(DTYPE).reshape(k)
        status = _native.STATUS_NAMES[w.status]
        error = None
        if w.status >= _native.PLANT:
            raised, msg = (v.decode("utf-8", "replace") for v in (w.type, w.msg))
            what = (f"{raised}: {msg}" if raised else
                    f"the new state left the physical bounds: {msg}" if msg else
                    "an output not finite")
            where = (f"step {k - 1} (from t = {(k - 1) * s.h:.6g} s)"
                     if w.status == _native.PLANT else f"row {k} (t = {k * s.h:.6g} s)")
            error = f"{status}: {where} failed: {what}"
        summary = summarise(data, s) if summarise is not None else None
        results.append(BatchResult(data if keep_tables else None, status, error,
                                   int(w.n_done), summary, k))
    return results
