"""Benchmark: what a co-simulated swing costs, against what it must cost, in one run.

Prints, from rounds interleaved in one run (medians; this 2-core machine is shared and
noisy, so only ratios measured together mean anything; nothing here is asserted). Each
row has the wall time and the CPU time of this process (``time.process_time``): on a
loaded machine the wall time includes the time other jobs had the core, the CPU time
only the time this one ran (the real-time factor a free core would give):

* **co-simulation**: ``rigs.cosim.master.cosimulate`` on golfrig's two FMUs (the 6 s planned
  swing, E_margin fixed, h = 1 ms), once on the compiled core the FMUs ship and once with
  ``GOLFRIG_CCORE=off`` (the Python maths), interleaved: µs per macro step of the
  stepping loop, the real-time factor (simulated time / wall time of the whole
  ``cosimulate`` call, setup included), the setup cost per swing (load, instantiate,
  parameters, initialization, result table), and the largest difference between the two
  tables (each FMU's log line says which maths it ran; the run stops if it is not the one
  asked for);
* **baseline** (``--baseline DIR``, e.g. an export of main): the same swing with that
  tree's code and FMUs on both maths (compiled core and ``GOLFRIG_CCORE=off``), in a
  helper process driven round by round (warmed up as ours), and whether its results
  equal ours (impact speed and finish to 1e-12, every column of the table);
* **floor**: two *empty* pythonfmu FMUs (built here, no shim, no model, pythonfmu's
  default get/set) called with the same raw FMI calls per step as the master makes
  (fmi2GetReal 9 values, fmi2SetReal 4, fmi2GetReal 7, fmi2GetInteger 1, fmi2GetBoolean
  1, fmi2SetReal 2, 2 x fmi2DoStep) by the master's compiled loop: every call crosses
  pythonfmu's C++ -> Python boundary. On golfrig's FMUs the shim serves most of them
  from its I/O block (``native/golfrig_shim.c``, ``gr_io``) and only some reach Python:
  the two doSteps on the compiled core, the controller's getReal and the two doSteps on
  the Python maths. The **thin-path floor** is the same loop on the empty FMUs making
  only those calls (the loop's ``skip`` mask): the cost of the Python calls the thin
  path cannot avoid, against which its ratio is taken. For comparison, the 8 calls
  through the master's Python loop (library symbols without ctypes argtypes, straight
  into preallocated rows), through the ctypes functions fmpy bound (with argtypes) and
  through fmpy's public ``FMU2Slave`` methods;
* **maths alone**: the FMUs' per-step maths called in a plain Python loop, no FMI: the
  control law (``fmu_src.model.control.control_law``) and the plant step
  (``fmu_src.model.integrate.plant_step`` + ``plant_outputs``); the same generated flat by
  :mod:`fmu_src.runtime.pyfast` (what the FMUs run on the Python maths), with the time that
  generation takes (each swing's new FMU instances pay it); the same with the compiled
  core (``fmu_src/runtime/ccore.py``: ``control_values`` and ``plant_step`` through ctypes, the
  outputs in Python; on the shim's I/O block the plant FMU's step is one C call with its
  outputs), else "n/a" and why;
* **FMU classes in-process**: the master's 8 calls per step as Python method calls on
  golfrig's two FMU classes in this process (the checks-once path without the shim's
  I/O block), no FMI library: what the FMUs' Python side costs when every call reaches
  it; Python maths and compiled core;
* **planner inner simulation**: one 2.5 s run of the sampled reference
  (:func:`rigs.plan.reference.simulate_sampled`), the unit the planner repeats ~66 times per
  swing, on the Python functions and on the compiled core;
* **campaign**: planned swings per second (planner included, no CSV or figures) with
  :func:`rigs.campaign.throughput.run_many` on 1 and 2 processes (compiled core; the Python maths
  on 2 processes for comparison), with the median plan and co-simulation time per swing
  and the planner's reference runs.

Targets (issue 13): real-time factor >= 40 (Python maths) and >= 80 (compiled core),
co-simulation <= 2.5 x the raw-call floor of two empty pythonfmu FMUs (issue 13's floor: the
empty FMUs called with the master's raw FMI calls per step, the 8-call floor; the ratio to the
stricter thin-path floor is printed for information), >= 8 planned swings/s on 2 processes.

Usage: python benchmarks/benchmark_swing.py [--rounds 5] [--baseline DIR] [--swings 16]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import build_fmus  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.plan.scenarios import fmu_parameters, paper_scenario  # noqa: E402

N_Y, N_U = 9, 7  # Real outputs the master reads from the plant / the controller per step
#: golfrig_master_loop.c's call numbers (GOLFRIG_CALL_*) and the ``skip`` masks of the
#: thin-path floors: the calls that still reach Python on golfrig's shimmed FMUs
P_GET, C_SET, C_GET, C_GETI, C_GETB, P_SET, P_STEP, C_STEP = range(8)
THIN_COMPILED = sum(1 << c for c in (P_GET, C_SET, C_GET, C_GETI, C_GETB, P_SET))
THIN_PYTHON = sum(1 << c for c in (P_GET, C_SET, C_GETI, C_GETB, P_SET))

_EMPTY_PLANT = f"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class GolfrigEmptyPlant(Fmi2Slave):
    # the plant's per-step interface ({N_Y} Real outputs, 2 Real inputs) and no model
    def __init__(self, **kw):
        super().__init__(**kw)
        for i in range({N_Y}):
            setattr(self, f"y{{i}}", 0.0)
            self.register_variable(Real(f"y{{i}}", causality=Fmi2Causality.output))
        for i in range(2):
            setattr(self, f"u{{i}}", 0.0)
            self.register_variable(Real(f"u{{i}}", causality=Fmi2Causality.input))

    def do_step(self, t, h):
        return True
"""

_EMPTY_CONTROLLER = f"""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class GolfrigEmptyController(Fmi2Slave):
    # the controller's per-step interface (4 Real inputs, {N_U} Real, 1 Integer, 1 Boolean
    # outputs) and no model
    def __init__(self, **kw):
        super().__init__(**kw)
        for i in range(4):
            setattr(self, f"x{{i}}", 0.0)
            self.register_variable(Real(f"x{{i}}", causality=Fmi2Causality.input))
        for i in range({N_U}):
            setattr(self, f"y{{i}}", 0.0)
            self.register_variable(Real(f"y{{i}}", causality=Fmi2Causality.output))
        self.phase, self.flag = 0, False
        self.register_variable(Integer("phase", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("flag", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def do_step(self, t, h):
        return True
"""


# ---------------------------------------------------------------- the empty-FMU floor
class _Empty:
    """One instance of an empty FMU with the raw ctypes functions fmpy bound."""

    def __init__(self, fmu: Path, tmp: Path, name: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.s = FMU2Slave(guid=md.guid, modelIdentifier=md.coSimulation.modelIdentifier,
                           unzipDirectory=extract(str(fmu), unzipdir=str(tmp / name)),
                           instanceName=name)
        self.s.instantiate()
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.s.exitInitializationMode()
        self.f = self.s._functions
        self.c = self.s.component

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


def build_empty(tmp: Path) -> tuple[Path, Path]:
    from pythonfmu import FmuBuilder

    out = []
    for text, stem in ((_EMPTY_PLANT, "golfrig_empty_plant"),
                       (_EMPTY_CONTROLLER, "golfrig_empty_controller")):
        script = tmp / f"{stem}.py"
        script.write_text(text)
        out.append(Path(FmuBuilder.build_FMU(script, dest=tmp / "empty")))
        sys.modules.pop(stem, None)
    return out[0], out[1]


def _floor_arrays(p: _Empty, c: _Empty, n: int):
    from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference

    def vrs(fmu, names):
        return (fmi2ValueReference * len(names))(*(fmu.vr[x] for x in names))

    return dict(y_vr=vrs(p, [f"y{i}" for i in range(N_Y)]), pu_vr=vrs(p, ["u0", "u1"]),
                cx_vr=vrs(c, [f"x{i}" for i in range(4)]),
                cy_vr=vrs(c, [f"y{i}" for i in range(N_U)]),
                ci_vr=vrs(c, ["phase"]), cb_vr=vrs(c, ["flag"]),
                Y=(fmi2Real * ((n + 1) * N_Y))(), U=(fmi2Real * ((n + 1) * N_U))(),
                PH=(fmi2Integer * (n + 1))(), CA=(fmi2Boolean * (n + 1))())


def floor_raw(p: _Empty, c: _Empty, n: int, h: float) -> float:
    """Wall time [s] of n steps of the master's 8 raw FMI calls on the empty FMUs, made
    the way the master's lean loop makes them (rigs.cosim.fastloop.FastTables): the libraries'
    own fmi2* symbols without ctypes argtypes, each reading call writing into row k of a
    preallocated table and each setReal reading from it."""
    from ctypes import byref, c_double, c_int, c_size_t, c_void_p

    def sym(e, name):
        fn = e.s.dll[name]
        fn.restype = c_int
        return fn

    a = _floor_arrays(p, c, n)
    y_vr, pu_vr, cx_vr, cy_vr, ci_vr, cb_vr = (a[k] for k in ("y_vr", "pu_vr", "cx_vr",
                                                             "cy_vr", "ci_vr", "cb_vr"))
    Y, U, PH, CA = a["Y"], a["U"], a["PH"], a["CA"]
    sy, su, si = 8 * N_Y, 8 * N_U, 4
    pget, pset, pstep = (sym(p, f) for f in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
    cget, cset, cstep = (sym(c, f) for f in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
    cgeti, cgetb = sym(c, "fmi2GetInteger"), sym(c, "fmi2GetBoolean")
    pc, cc = c_void_p(p.c), c_void_p(c.c)
    ny, nu, nx, n2, n1 = (c_size_t(v) for v in (N_Y, N_U, 4, 2, 1))
    ch = c_double(h)
    t0 = clock()
    for k in range(n):
        t = c_double(k * h)
        yk, uk = byref(Y, k * sy), byref(U, k * su)
        pget(pc, y_vr, ny, yk)
        cset(cc, cx_vr, nx, yk)
        cget(cc, cy_vr, nu, uk)
        cgeti(cc, ci_vr, n1, byref(PH, k * si))
        cgetb(cc, cb_vr, n1, byref(CA, k * si))
        pset(pc, pu_vr, n2, uk)
        pstep(pc, t, ch, 1)
        cstep(cc, t, ch, 1)
    return since(t0)


def floor_loop(p: _Empty, c: _Empty, n: int, h: float, skip: int = 0):
    """The same 8 calls per step made by the master's compiled loop
    (``native/golfrig_master_loop.c``, the loop ``rigs.cosim.master.cosimulate`` runs by default)
    on the empty FMUs: the floor of today's master, or ``None`` when the loop cannot be
    built here (no C compiler). ``skip``: the calls (bit ``GOLFRIG_CALL_*``) left out, for
    the thin-path floors (``THIN_COMPILED``, ``THIN_PYTHON``)."""
    from ctypes import byref, c_void_p, cast

    from native import master_loop

    try:
        lib = master_loop.load()
    except master_loop.LoopUnavailable:
        return None
    a = _floor_arrays(p, c, n)
    ctx = master_loop.LoopContext()

    def fn(e, name):
        return cast(e.s.dll[name], c_void_p).value

    ctx.pc, ctx.cc = p.c, c.c
    ctx.p_get, ctx.p_set, ctx.p_step = (fn(p, f) for f in ("fmi2GetReal", "fmi2SetReal",
                                                           "fmi2DoStep"))
    ctx.c_set, ctx.c_get, ctx.c_geti, ctx.c_getb, ctx.c_step = (
        fn(c, f) for f in ("fmi2SetReal", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean",
                           "fmi2DoStep"))
    for k, name in (("y_vr", "y_vr"), ("pu_vr", "pu_vr"), ("cx_vr", "cx_vr"),
                    ("cu_vr", "cy_vr"), ("ci_vr", "ci_vr"), ("cb_vr", "cb_vr"),
                    ("Y", "Y"), ("U", "U"), ("PH", "PH"), ("CA", "CA")):
        setattr(ctx, k, cast(a[name], c_void_p).value)
    ctx.ny, ctx.nu, ctx.t0, ctx.h, ctx.n_steps = N_Y, N_U, 0.0, h, n
    ctx.skip = skip
    t0 = clock()
    rc = lib.golfrig_loop_run(byref(ctx), n)
    out = since(t0)
    if rc != 0 or ctx.done != n:
        raise RuntimeError(f"the compiled loop on the empty FMUs stopped: code {rc}, "
                           f"{ctx.done} of {n} steps")
    return out


def floor_bound(p: _Empty, c: _Empty, n: int, h: float) -> float:
    """The same 8 calls through the ctypes functions fmpy bound (with argtypes) and fixed
    value arrays: how the master called the FMUs before (issue 13's "raw FMI calls")."""
    from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real

    a = _floor_arrays(p, c, 0)
    y_vr, pu_vr, cx_vr, cy_vr, ci_vr, cb_vr = (a[k] for k in ("y_vr", "pu_vr", "cx_vr",
                                                             "cy_vr", "ci_vr", "cb_vr"))
    y, u = (fmi2Real * N_Y)(), (fmi2Real * N_U)()
    ph, fl = (fmi2Integer * 1)(), (fmi2Boolean * 1)()
    pget, pset, pstep = p.f["fmi2GetReal"], p.f["fmi2SetReal"], p.f["fmi2DoStep"]
    cget, cset, cstep = c.f["fmi2GetReal"], c.f["fmi2SetReal"], c.f["fmi2DoStep"]
    cgeti, cgetb = c.f["fmi2GetInteger"], c.f["fmi2GetBoolean"]
    pc, cc = p.c, c.c
    t0 = clock()
    for k in range(n):
        t = k * h
        pget(pc, y_vr, N_Y, y)
        cset(cc, cx_vr, 4, y)
        cget(cc, cy_vr, N_U, u)
        cgeti(cc, ci_vr, 1, ph)
        cgetb(cc, cb_vr, 1, fl)
        pset(pc, pu_vr, 2, u)
        pstep(pc, t, h, 1)
        cstep(cc, t, h, 1)
    return since(t0)


def floor_public(p: _Empty, c: _Empty, n: int, h: float) -> float:
    """The same calls through fmpy's public FMU2Slave methods."""
    yv = [p.vr[f"y{i}"] for i in range(N_Y)]
    pu, cx = [p.vr["u0"], p.vr["u1"]], [c.vr[f"x{i}"] for i in range(4)]
    cy = [c.vr[f"y{i}"] for i in range(N_U)]
    ci, cb = [c.vr["phase"]], [c.vr["flag"]]
    P, C = p.s, c.s
    t0 = clock()
    for k in range(n):
        t = k * h
        y = P.getReal(yv)
        C.setReal(cx, y[:4])
        u = C.getReal(cy)
        C.getInteger(ci)
        C.getBoolean(cb)
        P.setReal(pu, u[:2])
        P.doStep(t, h)
        C.doStep(t, h)
    return since(t0)


# ---------------------------------------------------------------- the maths alone
def compiled_core():
    """``(CCore, library path)`` of the compiled maths, or ``(None, why not)``: the core
    :func:`rigs.cosim.core.compiled_core` loads (built from this tree's sources, the same C
    the FMUs ship; ``$GOLFRIG_CCORE`` overrides)."""
    from rigs.cosim.core import compiled_core as load
    from rigs.cosim.core import core_library

    core, why = load()
    if core is None:
        return None, f"n/a ({why})"
    return core, core_library()[0]


def maths_alone(sc, n: int, h: float, core=None) -> dict:
    """Wall and CPU times [s] of n steps of the FMUs' per-step maths in a plain loop, no
    FMI: the control law alone, the plant step alone (``plant_step`` + ``plant_outputs``)
    and both; ``core``: a :class:`fmu_src.runtime.ccore.CCore` whose ``control_values`` and
    ``plant_step`` replace the Python ones (the outputs stay Python, as in the plant
    FMU); ``"generated"``: the flat functions :mod:`fmu_src.runtime.pyfast` generates from them
    for these parameters, what the FMUs run on the Python path (generated before the
    timing, the generation itself timed as ``"gen"``); else fmu_src's readable Python."""
    from fmu_src.model import control, integrate
    from fmu_src.runtime import pyfast

    pc, pm, st = sc.pc, sc.pm, sc.setup
    m = integrate.substeps(h, st.h_int_max)
    x0 = (st.theta1_0, st.theta2_0, st.dtheta1_0, st.dtheta2_0)
    outputs = integrate.plant_outputs
    out = {}
    if core == "generated":
        fast = pyfast.Maths()
        poly = control.polynomial(pc, sc.model)
        t0 = clock()  # what each swing's FMU instances generate (new instances per swing)
        law = fast.function("control_values", pc=pc, pm=sc.model, poly=poly)
        step = fast.function("plant_step", p=pm, h=h, n=m)
        outputs = fast.function("plant_outputs", p=pm)
        out["gen"] = since(t0)
        if fast.failures or fast.generated != 3:
            raise SystemExit(f"fmu_src.runtime.pyfast did not generate: {fast.failures}")
    else:
        law = core.control_values if core is not None else control.control_law
        step = core.plant_step if core is not None else integrate.plant_step
        poly = (core or control).polynomial(pc, sc.model)

    def swing(law_on=True, plant=True):
        x, lag = x0, (0.0, 0.0)
        tau1 = tau2 = 0.0
        prev = None
        for _ in range(n):
            if law_on:
                u = law(*x, pc, sc.model, poly, prev)
                tau1, tau2 = u[0], u[1]
                prev = (tau1, tau2, h)
            if plant:
                x, lag, _ = step(x, lag, tau1, tau2, pm, h, m)
                outputs(x, pm)
        return x

    swing()  # warm-up
    for key, kw in (("both", {}), ("law", dict(plant=False)), ("plant", dict(law_on=False))):
        t0 = clock()
        swing(**kw)
        out[key] = since(t0)
    return out


def classes_in_process(sc, n: int, h: float, lib=None):
    """Wall and CPU time of n steps of golfrig's two FMU classes called in this process,
    no FMI library between: the 8 calls the master makes per step, as Python method calls
    on instances set up as the shim in front leaves them (``_shim``: the thin path). This
    is the FMUs' Python side (glue + maths) without pythonfmu's C++, the shim and ctypes.
    ``lib``: the compiled core's library (the instances load it as ``$GOLFRIG_CCORE``),
    else the Python maths."""
    root = Path(__file__).resolve().parents[1]
    for sub in ("plant_fmu", "controller_fmu"):
        if str(root / sub) not in sys.path:
            sys.path.insert(0, str(root / sub))
    from golfrig_controller import GolfrigController
    from golfrig_plant import GolfrigPlant

    from fmu_src.model.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS

    pp, cp = fmu_parameters(sc)

    def make(cls, params):
        s = cls(instance_name="bench")
        vr = {v.name: r for r, v in s.vars.items()}
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
        s.set_real([vr[k] for k in params], [float(v) for v in params.values()])
        s.exit_initialization_mode()
        s._shim = True  # as with the shim in front (it checked every call already)
        return s, vr

    saved = os.environ.get("GOLFRIG_CCORE")
    os.environ["GOLFRIG_CCORE"] = str(lib) if lib is not None else "off"
    try:
        P, pv = make(GolfrigPlant, pp)
        C, cv = make(GolfrigController, cp)
    finally:
        if saved is None:
            del os.environ["GOLFRIG_CCORE"]
        else:
            os.environ["GOLFRIG_CCORE"] = saved
    if (P._core is None) != (lib is None) or (C._core is None) != (lib is None):
        raise SystemExit(f"in-process classes: core {P._core_note} / {C._core_note}, "
                         f"wanted {lib or 'the Python maths'}")
    yv = [pv[k] for k in ("theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head",
                          "v_head_x", "tau1_applied", "tau2_applied")]
    cx = [cv[x.name] for x in CONTROLLER_INPUTS]
    cu = [cv[x.name] for x in CONTROLLER_OUTPUTS if x.type == "Real"]
    ci, cb, pu = [cv["phase"]], [cv["comp_active"]], [pv["tau1"], pv["tau2"]]
    t0 = clock()
    for k in range(n):
        t = k * h
        y = P.get_real(yv)
        C.set_real(cx, y[:4])
        u = C.get_real(cu)
        C.get_integer(ci)
        C.get_boolean(cb)
        P.set_real(pu, u[:2])
        if not (P.do_step(t, h) and C.do_step(t, h)):
            raise SystemExit(f"in-process step refused at t = {t}: {P.log_queue[-1:]}"
                             f"{C.log_queue[-1:]}")
    return since(t0)


def reference_run(sc, t_end: float = 2.5, core=None) -> float:
    """Wall and CPU time [s] of one planner inner simulation: the sampled reference
    (:func:`rigs.plan.reference.simulate_sampled`) of the planned swing to ``t_end`` (the
    planner's impact-speed horizon), on ``core`` (None: the Python functions)."""
    from rigs.plan.reference import simulate_sampled

    pc = sc.pc._replace(mode=1.0)
    t0 = clock()
    simulate_sampled(pc, sc.model, sc.setup, h=sc.h, t_end=t_end, core=core)
    return since(t0)


# ---------------------------------------------------------------- baseline helper
_BASELINE = r"""
import json, os, sys, tempfile, time
from pathlib import Path
root = sys.argv[1]
sys.path.insert(0, root)
import numpy as np
import build_fmus, rigs
from rigs.cosim.master import cosimulate
from rigs.plan.scenarios import fmu_parameters, paper_scenario
assert rigs.__file__.startswith(root), rigs.__file__
tmp = Path(tempfile.mkdtemp(prefix="golfrig_baseline_"))
fmus = build_fmus.build(out_dir=tmp)
sc = paper_scenario("planned", h=float(sys.argv[2]), t_end=float(sys.argv[3]))
sc.pc = sc.pc._replace(E_margin=1.011)
pp, cp = fmu_parameters(sc)
print(json.dumps({"ready": True}), flush=True)
for line in sys.stdin:  # "compiled" or "python": the maths of this swing
    if line.strip() == "python":
        os.environ["GOLFRIG_CCORE"] = "off"
    else:
        os.environ.pop("GOLFRIG_CCORE", None)
    t0, c0 = time.perf_counter(), time.process_time()
    r = cosimulate(fmus["plant"], fmus["controller"], t_end=sc.t_end, h=sc.h,
                   plant_params=pp, controller_params=cp)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = str(tmp / "data.npy")
    np.save(out, r.data)
    print(json.dumps({"wall": wall, "cpu": cpu, "data": out, "error": r.error}), flush=True)
"""


class Baseline:
    """Another tree's master and FMUs in a helper process (both FMUs' ``fmu_src`` would
    share one interpreter with ours: docs/fmi-notes), one swing per :meth:`run`."""

    def __init__(self, root: Path, h: float, t_end: float):
        self.p = subprocess.Popen([sys.executable, "-c", _BASELINE, str(root), repr(h),
                                   repr(t_end)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  text=True, cwd=str(root))
        json.loads(self.p.stdout.readline())

    def run(self, maths: str = "compiled") -> dict:
        """One swing of the baseline on ``maths`` ("compiled" or "python")."""
        self.p.stdin.write(maths + "\n")
        self.p.stdin.flush()
        return json.loads(self.p.stdout.readline())

    def close(self):
        self.p.stdin.close()
        self.p.wait(timeout=30)


def compare(ours: np.ndarray, theirs: np.ndarray, theta_f: float, pm) -> dict:
    """Largest differences between two result tables: impact speed, finish angle, and the
    whole table (every column, every row)."""
    from rigs.verify.metrics import swing_metrics

    a = swing_metrics(ours, theta_f, pm.tau1_max, pm.tau2_max)
    b = swing_metrics(theirs, theta_f, pm.tau1_max, pm.tau2_max)
    cols = [max(float(np.max(np.abs(ours[n] - theirs[n]))), 0.0) for n in ours.dtype.names]
    return dict(d_impact=abs(a.v_impact - b.v_impact), d_vx=abs(a.vx_impact - b.vx_impact),
                d_finish=abs(a.theta_end - b.theta_end),
                d_table=max(cols), same_rows=len(ours) == len(theirs))


# ---------------------------------------------------------------- campaign
def campaign(fmus, swings: int, processes: int, maths: str = "compiled") -> tuple[float, list]:
    """Wall time [s] and results of ``swings`` planned swings with ``run_many`` on
    ``processes`` processes; ``maths="python"`` runs them (planner and FMUs) with
    ``GOLFRIG_CCORE=off`` (the workers inherit the environment)."""
    from rigs.campaign.throughput import run_many

    scs = [paper_scenario("planned", v_x=24.0 + 6.0 * i / max(swings - 1, 1))
           for i in range(swings)]
    with core_env(maths):
        t0 = time.perf_counter()
        res = run_many(scs, processes, plant_fmu=fmus["plant"],
                       controller_fmu=fmus["controller"])
        return time.perf_counter() - t0, res


@contextlib.contextmanager
def core_env(maths: str):
    """``$GOLFRIG_CCORE`` for ``maths``: "compiled" (unset: the FMUs' own core, the
    reference's built one) or "python" (``off``), restored afterwards."""
    saved = os.environ.get("GOLFRIG_CCORE")
    if maths == "python":
        os.environ["GOLFRIG_CCORE"] = "off"
    else:
        os.environ.pop("GOLFRIG_CCORE", None)
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop("GOLFRIG_CCORE", None)
        else:
            os.environ["GOLFRIG_CCORE"] = saved


def clock() -> tuple[float, float]:
    """(wall, CPU) time now [s]: the CPU time of this process counts only the time it ran,
    so it stays meaningful on a machine other jobs load."""
    return time.perf_counter(), time.process_time()


def since(t0) -> tuple[float, float]:
    """(wall, CPU) seconds since ``t0 = clock()``."""
    w, c = clock()
    return w - t0[0], c - t0[1]


def med(xs):
    return statistics.median(xs) if xs else math.nan


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, default=1e-3, help="macro step [s] (default 1e-3)")
    ap.add_argument("--t-end", type=float, default=6.0, help="simulated time [s] (default 6)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="a tree (e.g. an export of main) whose master + FMUs to compare")
    ap.add_argument("--swings", type=int, default=16,
                    help="planned swings per campaign measurement (default 16; 0: skip)")
    a = ap.parse_args(argv)
    n = int(round(a.t_end / a.h))
    print(f"load before: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} "
          f"{os.getloadavg()[2]:.2f} (1/5/15 min), {os.cpu_count()} cores")
    tmp = Path(tempfile.mkdtemp(prefix="golfrig_bench_"))
    fmus = build_fmus.build(out_dir=tmp / "fmus")
    sc = paper_scenario("planned", h=a.h, t_end=a.t_end)
    sc.pc = sc.pc._replace(E_margin=1.011)  # fixed: the planner is timed in the campaign
    pp, cp = fmu_parameters(sc)
    ep, ec = build_empty(tmp)
    core, core_lib = compiled_core()  # core_lib: the library path, or why there is none
    base = Baseline(a.baseline.resolve(), a.h, a.t_end) if a.baseline else None
    w = {k: [] for k in ("cosim", "loop", "setup", "p_cosim", "p_loop", "p_setup", "base",
                         "raw", "c_floor", "t_floor", "tp_floor", "bound", "public", "both",
                         "law", "plant", "g_both", "g_law", "g_plant", "g_gen", "p_base",
                         "c_both", "c_law", "c_plant", "ref", "c_ref", "classes", "c_classes")}
    diffs, core_diffs = [], []
    want = {"compiled": "maths: the compiled core", "python": "maths: the Python maths"}

    def swing(maths="compiled"):
        with core_env(maths):
            t0 = clock()
            r = cosimulate(fmus["plant"], fmus["controller"], t_end=a.t_end, h=a.h,
                           plant_params=pp, controller_params=cp)
            wall = since(t0)
        if r.error:
            raise SystemExit(f"co-simulation failed: {r.error}")
        ran = [ln for ln in r.log if "maths: " in ln]
        if len(ran) != 2 or not all(want[maths] in ln for ln in ran):
            raise SystemExit(f"asked for the {maths} maths, the FMUs ran: {ran}")
        return r, wall

    swing()  # warm-up: unzip, first instantiation, imports
    swing("python")
    if base is not None:  # the same warm-up for the baseline
        base.run("compiled")
        base.run("python")
    for _ in range(a.rounds):
        for maths, pre in (("compiled", ""), ("python", "p_")):
            r, wall = swing(maths)
            w[pre + "cosim"].append(wall)
            sec = getattr(r, "seconds", None) or {}
            w[pre + "loop"].append((sec.get("loop", wall[0]), math.nan))  # wall only
            w[pre + "setup"].append((sec.get("setup", math.nan), math.nan))
            if maths == "compiled":
                fast = r.data
            else:
                core_diffs.append(max(float(np.max(np.abs(fast[k] - r.data[k])))
                                      for k in fast.dtype.names))
        if base is not None:
            for maths, pre in (("compiled", ""), ("python", "p_")):
                b = base.run(maths)
                if b.get("error"):
                    raise SystemExit(f"baseline ({maths}) failed: {b['error']}")
                w[pre + "base"].append((b["wall"], b.get("cpu", math.nan)))
                # r: this round's Python-maths swing (equal to the compiled one, checked)
                diffs.append(compare(r.data, np.load(b["data"]), sc.pc.theta_f, sc.pm))
        p, c = _Empty(ep, tmp, "p"), _Empty(ec, tmp, "c")
        w["raw"].append(floor_raw(p, c, n, a.h))
        for key, skip in (("c_floor", 0), ("t_floor", THIN_COMPILED),
                          ("tp_floor", THIN_PYTHON)):
            fl = floor_loop(p, c, n, a.h, skip)
            w[key].append(fl if fl is not None else (math.nan, math.nan))
        w["bound"].append(floor_bound(p, c, n, a.h))
        w["public"].append(floor_public(p, c, n, a.h))
        p.close()
        c.close()
        for k, v in maths_alone(sc, n, a.h).items():
            w[k].append(v)
        for k, v in maths_alone(sc, n, a.h, "generated").items():
            w["g_" + k].append(v)
        w["ref"].append(reference_run(sc))
        w["classes"].append(classes_in_process(sc, n, a.h))
        if core is not None:
            for k, v in maths_alone(sc, n, a.h, core).items():
                w["c_" + k].append(v)
            w["c_ref"].append(reference_run(sc, core=core))
            w["c_classes"].append(classes_in_process(sc, n, a.h, core_lib))
    if base is not None:
        base.close()
    m = {k: med([x[0] for x in v]) for k, v in w.items()}  # wall
    mc = {k: med([x[1] for x in v]) for k, v in w.items()}  # CPU

    def us(x):
        return 1e6 * x / n

    print(f"macro step {a.h * 1e3:g} ms, {n} steps, {a.t_end:g} s simulated; medians of "
          f"{a.rounds} interleaved rounds")
    print(f"{'configuration':58s} {'us/step':>8s} {'RTF':>7s} {'CPU us':>8s} {'CPU RTF':>8s}")
    rows = [("co-simulation, compiled core: whole cosimulate() call", "cosim"),
            ("co-simulation, compiled core: stepping loop only", "loop"),
            ("co-simulation, Python maths: whole cosimulate() call", "p_cosim"),
            ("co-simulation, Python maths: stepping loop only", "p_loop")]
    if base is not None:
        rows += [("baseline, compiled core: whole cosimulate() call", "base"),
                 ("baseline, Python maths: whole cosimulate() call", "p_base")]
    rows += [("floor: 2 empty pythonfmu FMUs, compiled loop, all 8 calls", "c_floor"),
             ("thin-path floor, compiled core: the 2 doSteps only", "t_floor"),
             ("thin-path floor, Python maths: controller getReal + 2 doSteps", "tp_floor"),
             ("2 empty FMUs, the master's Python loop (raw calls, no argtypes)", "raw"),
             ("2 empty FMUs, raw calls through fmpy's bound functions", "bound"),
             ("2 empty FMUs, fmpy public API", "public"),
             ("FMU classes in-process, 8 calls, no FMI: glue + Python maths", "classes")]
    if core is not None:
        rows.append(("FMU classes in-process, 8 calls, no FMI: glue + compiled", "c_classes"))
    rows += [("maths alone, Python: control law + plant step", "both"),
             ("  control law alone", "law"),
             ("  plant step alone (plant_step + plant_outputs)", "plant"),
             ("maths alone, generated Python (fmu_src.runtime.pyfast): law + plant", "g_both"),
             ("  control law alone", "g_law"),
             ("  plant step alone (plant_step + plant_outputs, as the FMU)", "g_plant")]
    if core is not None:
        rows += [("maths alone, compiled (fmu_src/runtime/ccore.py): law + plant", "c_both"),
                 ("  control law alone", "c_law"),
                 ("  plant step alone (outputs in Python)", "c_plant")]
    for label, key in rows:
        x, c = m[key], mc[key]
        cpu = f"{us(c):8.1f} {a.t_end / c:8.1f}" if math.isfinite(c) else f"{'-':>8s} {'-':>8s}"
        print(f"{label:58s} {us(x):8.1f} {a.t_end / x:7.1f} {cpu}")
    if core is None:
        print(f"{'maths alone, compiled':58s} {core_lib}")
    else:
        print(f"compiled core: {core_lib}")
    print(f"setup per swing (load, instantiate, parameters, init): compiled core "
          f"{1e3 * m['setup']:.2f} ms, Python maths {1e3 * m['p_setup']:.2f} ms")
    print(f"fmu_src.runtime.pyfast generation per swing on the Python maths (control_values, "
          f"plant_step, plant_outputs; each swing's new instances generate them): "
          f"{1e3 * m['g_gen']:.2f} ms = {us(m['g_gen']):.1f} us/step of the swing")
    fk = "c_floor" if math.isfinite(m["c_floor"]) else "raw"  # the floor of the loop run
    print("floors used for the ratios: " + (
        "the compiled loop's thin-path floors (and its 8-call floor)" if fk == "c_floor"
        else "the Python loop's 8 calls (no compiled loop here, no thin-path floor)"))
    for label, pre, tk in (("compiled core", "", "t_floor"), ("Python maths", "p_",
                                                              "tp_floor")):
        tk = tk if fk == "c_floor" else fk
        print(f"{label}: ratio co-simulation loop / 8-call floor = "
              f"{m[pre + 'loop'] / m[fk]:.2f}, whole call / 8-call floor = "
              f"{m[pre + 'cosim'] / m[fk]:.2f} (target <= 2.5); loop / thin-path floor = "
              f"{m[pre + 'loop'] / m[tk]:.2f}, whole call / thin-path floor = "
              f"{m[pre + 'cosim'] / m[tk]:.2f} (CPU time: "
              f"{mc[pre + 'cosim'] / mc[tk]:.2f}; for information); "
              f"real-time factor of the whole call = "
              f"{a.t_end / m[pre + 'cosim']:.1f} (CPU time: "
              f"{a.t_end / mc[pre + 'cosim']:.1f}; target >= "
              f"{80 if pre == '' else 40})")
    print(f"compiled core / Python maths, whole call: {m['cosim'] / m['p_cosim']:.2f} "
          f"(CPU time: {mc['cosim'] / mc['p_cosim']:.2f}); stepping loop: "
          f"{m['loop'] / m['p_loop']:.2f}; largest table difference over the rounds: "
          f"{max(core_diffs):.3g}")
    tp = "tp_floor" if fk == "c_floor" else fk  # the calls that still reach Python
    print(f"Python maths: whole call minus thin-path floor minus maths alone (generated, "
          f"what the FMUs run) = {us(m['p_cosim'] - m[tp] - m['g_both']):.1f} us/step (CPU "
          f"time: {us(mc['p_cosim'] - mc[tp] - mc['g_both']):.1f}): golfrig's glue around "
          f"the maths, the shim's C side, the master; generated / readable maths alone: "
          f"{m['g_both'] / m['both']:.2f} (law {m['g_law'] / m['law']:.2f}, plant "
          f"{m['g_plant'] / m['plant']:.2f})")
    if core is not None:
        tc = "t_floor" if fk == "c_floor" else fk
        print(f"compiled core: whole call minus thin-path floor = "
              f"{us(m['cosim'] - m[tc]):.1f} us/step (CPU time: "
              f"{us(mc['cosim'] - mc[tc]):.1f}): the compiled maths (the law called by the "
              f"shim, the plant's step, outputs and bounds in one C call), the two direct "
              f"steps' Python, the shim's C side, the master, setup; the maths alone "
              f"through ctypes take {us(m['c_both']):.1f}, calls the FMUs no longer make")
    print(f"planner inner simulation (sampled reference, 2.5 s), Python: "
          f"{1e3 * m['ref']:.1f} ms (CPU {1e3 * mc['ref']:.1f} ms) = "
          f"{1e6 * m['ref'] / round(2.5 / a.h):.1f} us/step")
    if core is not None:
        print(f"planner inner simulation, compiled core: {1e3 * m['c_ref']:.1f} ms (CPU "
              f"{1e3 * mc['c_ref']:.1f} ms) = {1e6 * m['c_ref'] / round(2.5 / a.h):.1f} "
              f"us/step; compiled / Python = {m['c_ref'] / m['ref']:.2f} (CPU "
              f"{mc['c_ref'] / mc['ref']:.2f})")
    if base is not None:
        print(f"baseline: {a.baseline}")
        print(f"speed-up against the baseline (whole call, the same maths) = "
              f"{m['p_base'] / m['p_cosim']:.2f} Python maths, {m['base'] / m['cosim']:.2f} "
              f"compiled core (CPU time: {mc['p_base'] / mc['p_cosim']:.2f}, "
              f"{mc['base'] / mc['cosim']:.2f})")
        worst = {k: max(d[k] for d in diffs) for k in diffs[0] if k != "same_rows"}
        print(f"results (Python maths) against the baseline's on both maths (largest over "
              f"rounds): impact "
              f"speed {worst['d_impact']:.3g} m/s, v_x {worst['d_vx']:.3g} m/s, finish theta "
              f"{worst['d_finish']:.3g} rad, any table "
              f"entry {worst['d_table']:.3g}; same row count: "
              f"{all(d['same_rows'] for d in diffs)}")
    if a.swings > 0:
        for procs, maths in ((1, "compiled"), (2, "compiled"), (2, "python")):
            wall, res = campaign(fmus, a.swings, procs, maths)
            bad = [x for x in res if x["error"] or not x["plan"].get("converged")]
            per = med([x["seconds_plan"] for x in res]), med([x["seconds_cosim"] for x in res])
            runs = med([x["plan"].get("iterations", math.nan) for x in res])
            print(f"campaign, {procs} process(es), {maths} maths: {a.swings} planned swings "
                  f"in {wall:.2f} s = {a.swings / wall:.2f} swings/s (target >= 8 on 2); per "
                  f"swing (median): plan {1e3 * per[0]:.0f} ms ({runs:.0f} reference runs), "
                  f"co-simulation {1e3 * per[1]:.0f} ms; failed or unconverged: {len(bad)}")
    print(f"load after: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} "
          f"{os.getloadavg()[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
