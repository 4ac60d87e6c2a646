"""The lean link and the compiled loop: golfrig's own FMUs driven through raw tables.

For golfrig's own interface (no mapping, FMI 2.0 plant and controller with golfrig's
variables, no HIL link, no real-time pacing) the master's algorithm
(:mod:`rigs.cosim.algorithm`) calls the FMUs through :class:`FastTables`: 8 raw FMI calls
per step through the libraries' own symbols (no ctypes argument conversion), each output
read straight into row k of a raw table allocated once (the plant's joint state goes to
the controller, and the controller's torques to the plant, straight from those rows), and
the result table computed from the raw tables after the loop (:meth:`FastTables.fill`),
with the same values bit for bit as the general link's recorder.

Where it can, the whole loop over those tables runs in C (:meth:`FastTables.compiled`,
:meth:`FastTables.run_compiled`): ``native/golfrig_master_loop.c``, built at first use and
loaded by ctypes (:mod:`native.master_loop`), makes the same 8 calls in the same order
through the same function pointers into the same tables, asks ``should_stop`` and calls
``progress`` exactly where the Python loop does, and returns to Python every
:data:`C_CHUNK` rows (so Ctrl-C is handled within a chunk) and at the first failure, with
the row, the call and the counters where the Python loop would have them.
"""

from __future__ import annotations

import ctypes
import math
from ctypes import byref

import numpy as np
from fmpy.fmi1 import FMICallException

from fmu_src.model.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from fmu_src.model.stops import stop_energy
from native import master_loop as _loop

#: rows per call of the compiled loop: between calls Python handles signals (Ctrl-C)
C_CHUNK = 128


class FastTables:
    """The lean link: what the algorithm's calls on golfrig's own FMUs need, made before
    the first step: the fmi2* functions of the FMUs' libraries, value-reference arrays and
    raw tables (one row per macro step) allocated once; :meth:`fill` turns the raw tables
    into the result table after the loop.

    Used for golfrig's own interface (no mapping), FMI 2.0, either coupling, no HIL, no
    real-time pacing, a plant with every optional output (golfrig's): per step 8 FMI calls
    and nothing else, from the Python loop (the algorithm's calls, :meth:`_bind_calls`)
    or from the compiled loop (:meth:`compiled`). Jacobi: the plant's setReal reads row
    k-1 of ``U`` (row 0 at k = 0), and :meth:`fill` takes the commands the plant received
    from there. Each reading call writes straight into row k of its raw table (the plant's
    getReal of 9 into ``Y``, the controller's getReal of 7 into ``U``, getInteger into
    ``PH``, getBoolean into ``CA``); the controller's setReal of 4 reads the plant's joint
    state from row k of ``Y``, the plant's setReal of 2 the commands from row k of ``U``:
    no copy, no conversion, no Python float per value.

    Why the functions are the library's own, not fmpy's bound ones: fmpy declares
    ``argtypes`` on every fmi2* function, and ctypes then converts each argument through
    ``from_param`` on every call, ~0.5 µs of a 1.5 µs call (measured). These are the same
    symbols of the same loaded library, looked up without ``argtypes``; every argument is
    a ctypes object of the exact C type (the instance pointer, ``c_size_t`` counts,
    ``c_double`` times, arrays and ``byref`` pointers into them) or a small Python int
    for an ``int``, which ctypes passes as is.
    """

    OPTIONAL = ("tau_st", "v_head", "v_head_x", "tau1_applied", "tau2_applied")

    @staticmethod
    def _symbol(slave, name):
        """``fmi2<name>`` of ``slave``'s loaded library without argtypes (restype int: the
        fmi2Status), or None (no library, or an FMI call logger wants every call)."""
        if slave._raw(f"fmi2{name}") is None:
            return None
        dll = getattr(slave.fmu, "dll", None)
        try:
            fn = dll[f"fmi2{name}"]  # a new function object: fmpy's keeps its argtypes
        except (AttributeError, KeyError, TypeError):
            return None
        fn.restype = ctypes.c_int
        return fn

    @classmethod
    def make(cls, P, C, n_steps, plant_names, t0, h, delay):
        """The tables for ``n_steps`` macro steps of ``h`` from ``t0``, or None when the
        lean link does not apply to these FMUs. ``plant_names``: the plant's contract variables
        (:class:`rigs.cosim.ports.PlantNames`); ``delay``: the coupling's input delay in
        steps (:attr:`rigs.cosim.algorithm.GaussSeidel.delay`)."""
        if P.fmi3 or C.fmi3 or P.fixed_step is not None or C.fixed_step is not None:
            return None
        optional = plant_names.optional
        if any(n not in optional for n in cls.OPTIONAL):
            return None
        reals = [s.name for s in CONTROLLER_OUTPUTS if s.type == "Real"]
        ints = [s.name for s in CONTROLLER_OUTPUTS if s.type == "Integer"]
        bools = [s.name for s in CONTROLLER_OUTPUTS if s.type == "Boolean"]
        if reals[:2] != ["tau1", "tau2"] or ints != ["phase"] or bools != ["comp_active"]:
            return None
        kinds = {"Real": ("Real", "Float64"), "Integer": ("Integer",), "Boolean": ("Boolean",)}
        for names, kind in ((reals, "Real"), (ints, "Integer"), (bools, "Boolean")):
            if any(C.vars[n].type not in kinds[kind] for n in names):
                return None
        fns = {}
        for role, slave, names in (("p", P, ("GetReal", "SetReal", "DoStep")),
                                   ("c", C, ("GetReal", "SetReal", "DoStep", "GetInteger",
                                             "GetBoolean"))):
            for name in names:
                fn = cls._symbol(slave, name)
                if fn is None:
                    return None
                fns[role + name] = fn
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference

        def vrs(slave, names):
            return (fmi2ValueReference * len(names))(*(slave.vr(n) for n in names))

        t = cls()
        y_names = list(plant_names.out_names) + [optional[n].name for n in cls.OPTIONAL]
        t.ny, t.nu = len(y_names), len(reals)
        t.y_vr, t.pu_vr = vrs(P, y_names), vrs(P, ["tau1", "tau2"])
        t.cx_vr = vrs(C, [s.name for s in CONTROLLER_INPUTS])
        t.cu_vr, t.ci_vr, t.cb_vr = vrs(C, reals), vrs(C, ints), vrs(C, bools)
        t.n = {k: ctypes.c_size_t(v) for k, v in (("y", t.ny), ("u", t.nu), ("x", 4),
                                                   ("p", 2), ("1", 1))}
        rows = n_steps + 1
        # the raw tables, written in place by the FMUs (ctypes zero-fills them once)
        t.Yc, t.Uc = (fmi2Real * (rows * t.ny))(), (fmi2Real * (rows * t.nu))()
        t.PHc, t.CAc = (fmi2Integer * rows)(), (fmi2Boolean * rows)()
        t.Y = np.frombuffer(t.Yc, dtype=np.float64).reshape(rows, t.ny)
        t.U = np.frombuffer(t.Uc, dtype=np.float64).reshape(rows, t.nu)
        t.PH = np.frombuffer(t.PHc, dtype=np.dtype(fmi2Integer))
        t.CA = np.frombuffer(t.CAc, dtype=np.dtype(fmi2Boolean))
        t.sizes = (ctypes.sizeof(fmi2Real) * t.ny, ctypes.sizeof(fmi2Real) * t.nu,
                   ctypes.sizeof(fmi2Integer), ctypes.sizeof(fmi2Boolean))
        t.u_pos = {n: i for i, n in enumerate(reals)}
        t.n_y = 0  # rows of Y read (and checked finite)
        t.jacobi = bool(delay)
        t.t0, t.h, t.c_h = t0, h, ctypes.c_double(h)
        t.n_steps = n_steps
        t.pc, t.cc = ctypes.c_void_p(P.fmu.component), ctypes.c_void_p(C.fmu.component)
        t.pget, t.pset, t.pstep = fns["pGetReal"], fns["pSetReal"], fns["pDoStep"]
        t.cget, t.cset, t.cstep = fns["cGetReal"], fns["cSetReal"], fns["cDoStep"]
        t.cgeti, t.cgetb = fns["cGetInteger"], fns["cGetBoolean"]
        t._bind_calls()
        return t


    # ------------------------------------------------ the algorithm's calls, in its order
    def _bind_calls(self) -> None:
        """The algorithm's calls on these tables (:class:`rigs.cosim.algorithm.GaussSeidel`
        names them): closures over the functions, arrays and sizes (no attribute look-up
        per call; a step of the native pair is a few microseconds).

        * ``read_plant(k)``: plant getReal of y_k (and the torques applied over the last
          step) into row k of ``Y``; a non-finite joint state raises ``FloatingPointError``;
        * ``feed_controller(k)``: controller setReal of the joint state, the first 4 values
          of row k of ``Y``;
        * ``read_controller(k)``: controller getReal, getInteger, getBoolean of u_k into
          row k of ``U``, ``PH``, ``CA``;
        * ``set_plant(j)``: plant setReal of tau1, tau2, the first 2 commands of row j of
          ``U``;
        * ``step_plant(t)``, ``step_controller(t)``: doStep over [t, t + h).
        """
        Yc, Uc, PHc, CAc = self.Yc, self.Uc, self.PHc, self.CAc
        sy, su, sph, sca = self.sizes
        pget, pset, pstep = self.pget, self.pset, self.pstep
        cset, cget, cgeti, cgetb, cstep = self.cset, self.cget, self.cgeti, self.cgetb, \
            self.cstep
        pc, cc, c_h = self.pc, self.cc, self.c_h
        tk = ctypes.c_double()  # the step's start time, passed by value: one object, reused
        y_vr, pu_vr, cx_vr = self.y_vr, self.pu_vr, self.cx_vr
        cu_vr, ci_vr, cb_vr = self.cu_vr, self.ci_vr, self.cb_vr
        ny, t0, h, isfinite = self.ny, self.t0, self.h, math.isfinite
        c_y, c_u, c_x, c_p, c_1 = (self.n[k] for k in ("y", "u", "x", "p", "1"))

        def read_plant(k):
            st = pget(pc, y_vr, c_y, byref(Yc, k * sy))
            if st > 1:
                raise FMICallException(function="fmi2GetReal", status=st)
            j = k * ny
            if not isfinite(Yc[j] + Yc[j + 1] + Yc[j + 2] + Yc[j + 3]) \
                    and not all(map(isfinite, Yc[j:j + 4])):
                raise FloatingPointError(f"plant output not finite at t = {t0 + k * h:.6g} s: "
                                         f"{Yc[j:j + 4]}")
            self.n_y = k + 1

        def feed_controller(k):
            st = cset(cc, cx_vr, c_x, byref(Yc, k * sy))
            if st > 1:
                raise FMICallException(function="fmi2SetReal", status=st)

        def read_controller(k):
            st = cget(cc, cu_vr, c_u, byref(Uc, k * su))
            if st > 1:
                raise FMICallException(function="fmi2GetReal", status=st)
            st = cgeti(cc, ci_vr, c_1, byref(PHc, k * sph))
            if st > 1:
                raise FMICallException(function="fmi2GetInteger", status=st)
            st = cgetb(cc, cb_vr, c_1, byref(CAc, k * sca))
            if st > 1:
                raise FMICallException(function="fmi2GetBoolean", status=st)

        def set_plant(j):
            st = pset(pc, pu_vr, c_p, byref(Uc, j * su))
            if st > 1:
                raise FMICallException(function="fmi2SetReal", status=st)

        def step_plant(t):
            tk.value = t
            st = pstep(pc, tk, c_h, 1)
            if st > 1:
                raise FMICallException(function="fmi2DoStep", status=st)

        def step_controller(t):
            tk.value = t
            st = cstep(cc, tk, c_h, 1)
            if st > 1:
                raise FMICallException(function="fmi2DoStep", status=st)

        self.read_plant, self.feed_controller, self.read_controller = \
            read_plant, feed_controller, read_controller
        self.set_plant, self.step_plant, self.step_controller = \
            set_plant, step_plant, step_controller

    def compiled(self, should_stop, progress):
        """The compiled loop over these tables: ``(run, ctx, address, raised)`` for
        :meth:`run_compiled`, or :class:`~native.master_loop.LoopUnavailable`.

        ``ctx`` is the C loop's context (the same function symbols, value-reference arrays
        and raw tables as the Python loop's calls); the hooks wrap ``should_stop`` and
        ``progress`` (each called exactly where the Python loop calls it) and put what
        they raise into ``raised``, for the master to raise again with its role."""
        lib = _loop.load()
        ctx = _loop.LoopContext()

        def address(obj):
            return ctypes.cast(obj, ctypes.c_void_p).value

        ctx.pc, ctx.cc = self.pc, self.cc
        for field_, fn in (("p_get", self.pget), ("p_set", self.pset), ("p_step", self.pstep),
                           ("c_set", self.cset), ("c_get", self.cget),
                           ("c_geti", self.cgeti), ("c_getb", self.cgetb),
                           ("c_step", self.cstep)):
            setattr(ctx, field_, address(fn))
        for field_, arr in (("y_vr", self.y_vr), ("pu_vr", self.pu_vr), ("cx_vr", self.cx_vr),
                            ("cu_vr", self.cu_vr), ("ci_vr", self.ci_vr),
                            ("cb_vr", self.cb_vr), ("Y", self.Yc), ("U", self.Uc),
                            ("PH", self.PHc), ("CA", self.CAc)):
            setattr(ctx, field_, ctypes.addressof(arr))
        ctx.ny, ctx.nu = self.ny, self.nu
        ctx.t0, ctx.h, ctx.n_steps, ctx.jacobi = self.t0, self.h, self.n_steps, int(self.jacobi)
        raised: list = []
        n_steps = self.n_steps
        if should_stop is not None:
            def stop_hook(k):
                try:
                    return 1 if should_stop() else 0
                except BaseException as exc:  # noqa: BLE001 - raised again by the master
                    raised.append(exc)
                    return -1
            ctx.stop = _loop.HOOK(stop_hook)
        if progress is not None:
            def progress_hook(k):
                try:
                    progress(k, n_steps)
                    return 0
                except BaseException as exc:  # noqa: BLE001 - raised again by the master
                    raised.append(exc)
                    return -1
            ctx.progress = _loop.HOOK(progress_hook)
        self.hooks = (ctx.stop, ctx.progress)  # alive until the run ends, whatever ctypes does
        return lib.golfrig_loop_run, ctx, ctypes.addressof(ctx), raised

    def run_compiled(self, compiled, state) -> None:
        """Run the compiled loop ``compiled`` (from :meth:`compiled`) chunk by chunk
        (signals between chunks), keeping ``state`` (:class:`rigs.cosim.algorithm.RunState`)
        where the Python loop keeps it: rows written, steps done, the role to blame; a
        failure is raised as the Python loop raises it, an interruption is recorded."""
        run, ctx, addr, raised = compiled
        end = self.n_steps + 1
        while True:
            rc = run(addr, min(ctx.k + C_CHUNK, end))
            state.written, state.done, self.n_y = ctx.written, ctx.done, ctx.n_y
            if rc == _loop.CHUNK:
                if ctx.k >= end:
                    return
                continue
            k = ctx.k
            t = self.t0 + k * self.h
            if rc == _loop.STATUS:
                state.role, function = _loop.CALLS[ctx.call]
                raise FMICallException(function=function, status=ctx.status)
            if rc == _loop.NOT_FINITE:
                state.role = "plant"
                j = k * self.ny
                raise FloatingPointError(f"plant output not finite at t = {t:.6g} s: "
                                         f"{self.Yc[j:j + 4]}")
            if rc == _loop.STOP:
                state.interrupt(t)
                return
            # a hook raised: the Python loop's role at that point
            state.role = "master" if rc == _loop.STOP_RAISED else "controller"
            raise raised.pop()

    def fill(self, data, written, pm, rows) -> None:
        """Rows ``[0, written)`` of the result table from the raw tables: the same values,
        bit for bit, as the per-row formulas of the general link's recorder
        (:class:`rigs.cosim.observers.Recorder`). ``rows``: the row of ``U`` whose command
        the plant applied in each row (:meth:`rigs.cosim.algorithm.GaussSeidel.plant_rows`).
        """
        if written <= 0:
            return
        w, Y, U, up = written, self.Y, self.U, self.u_pos
        k = np.arange(w, dtype=np.float64)
        data["time"][:w] = self.t0 + k * self.h
        for j, name in enumerate(("theta1", "theta2", "dtheta1", "dtheta2", "tau_st",
                                  "v_head", "v_head_x")):
            data[name][:w] = Y[:w, j]
        # the commands the plant received: u_k (Gauss-Seidel); u_{k-1}, u_0 twice (Jacobi)
        rx = rows
        data["tau1_cmd"][:w] = U[rx, up["tau1"]]
        data["tau2_cmd"][:w] = U[rx, up["tau2"]]
        for name in ("theta", "dtheta", "E", "E_star", "tau2_over"):
            data[name][:w] = U[:w, up[name]]
        data["phase"][:w] = self.PH[:w]
        data["comp_active"][:w] = self.CA[:w] != 0
        # applied torques: the plant's own, read with y_{k+1}; the clip of the command for
        # the rows after the last y read
        for col, cmd, lim, j in (("tau1", "tau1", pm.tau1_max, 7),
                                 ("tau2", "tau2", pm.tau2_max, 8)):
            a = np.minimum(np.maximum(U[rx, up[cmd]], -lim), lim)
            m = min(self.n_y - 1, w)
            if m > 0:
                a[:m] = Y[1:m + 1, j]
            data[col][:w] = a
        data["E_st"][:w] = _stop_energies(Y[:w, 1], pm)



def _stop_energies(th2, pm) -> np.ndarray:
    """:func:`fmu_src.model.stops.stop_energy` of every angle of ``th2``: in one call of the
    compiled core (:func:`rigs.cosim.core.compiled_core`: the same C as the FMUs' and the
    planner's; 6001 rows 0.1 against ~2 ms of Python calls), else, with
    ``GOLFRIG_CCORE=off`` or no core, the Python function (the same values bit for bit)."""
    from rigs.cosim.core import compiled_core

    core, _ = compiled_core()
    if core is not None:
        th2 = np.ascontiguousarray(th2, dtype=np.float64)
        out = np.empty_like(th2)
        try:
            core.stop_energies(th2, pm, out)
            return out
        except Exception:  # noqa: BLE001 - the Python function raises or reports it
            pass
    return np.array([stop_energy(v, pm) for v in th2.tolist()], dtype=np.float64)
