"""What the stepping loop calls around each row: recorders, pacing, the stop flag, progress.

An :class:`Observer` overrides any of four hooks, which the loop
(:func:`rigs.cosim.execution.run_steps`) calls for row k in this order:

* ``before_row(k)``: before row k's FMI calls (:class:`RealTimePacing`: wait for t_k);
* ``row_read(k)``: after them, before step k (:class:`Recorder`: row k of the result
  table; :class:`HealthRecorder`: the hardware link's health outputs);
* ``stop_asked()``: before step k (k < N); True ends the run, no FMU blamed
  (:class:`StopFlag`: ``cosimulate(should_stop=...)``);
* ``row_done(k)``: after step k (or the last row) (:class:`Progress`).

Which observers are plugged is what distinguishes a real-time run, a HIL run and a plain
one; the loop is the same.
"""

from __future__ import annotations

import math

import numpy as np

from fmu_src.model.kinematics import club_head
from fmu_src.model.signals import CONTROLLER_OUTPUTS
from fmu_src.model.stops import stop_energy, stop_torque

#: Health outputs of a hardware link (the HIL stub's), recorded when the plant has them.
HEALTH_NAMES = ("link_ok", "sample_age", "seq", "frames_lost", "deadline_overruns", "rtt",
                "frames_rejected", "safe_state", "latency", "latency_trips")


class Observer:
    """No-op hooks; an observer overrides the ones it needs (the loop calls only those)."""

    def before_row(self, k: int) -> None:
        pass

    def row_read(self, k: int) -> None:
        pass

    def stop_asked(self) -> bool:
        return False

    def row_done(self, k: int) -> None:
        pass


def hooks(observers, name: str) -> list:
    """The bound ``name`` hooks of the ``observers`` that override it."""
    base = getattr(Observer, name)
    return [getattr(o, name) for o in observers if getattr(type(o), name) is not base]


class Recorder(Observer):
    """Row k of the result table (:mod:`rigs.cosim.results`) from the general link's
    values: y_k, the command the plant applies over step k, the torques the plant applied
    (its own outputs, read with y_{k+1}; until then, and for a plant without them, the clip
    of the command), and the diagnostics derived from the controller's model ``pm`` of
    the plant where the plant does not give them (club head speed, stop torque)."""

    def __init__(self, buf, link, algorithm, pm, t0, h):
        self.buf, self.link, self.pm, self.t0, self.h = buf, link, pm, t0, h
        self.plant_row = algorithm.plant_row
        names = link.names
        self.j_st, self.j_vh, self.j_vhx = names.opt("tau_st"), names.opt("v_head"), \
            names.opt("v_head_x")
        self.j_a1, self.j_a2 = names.opt("tau1_applied"), names.opt("tau2_applied")
        self.head_from_plant = self.j_vh is not None and self.j_vhx is not None
        self.has_applied = self.j_a1 is not None and self.j_a2 is not None
        ctrl_out = [s.name for s in CONTROLLER_OUTPUTS]
        self.u_cols = [ctrl_out.index(n) for n in ("theta", "dtheta", "E", "E_star")]
        self.u_tail = [ctrl_out.index(n) for n in ("phase", "comp_active", "tau2_over")]

    def row_read(self, k: int) -> None:
        link, pm, buf = self.link, self.pm, self.buf
        th1, th2, w1, w2 = link.y
        ex, u = link.ex, link.u
        if self.has_applied and k:  # row k-1's applied torques arrive with y_k
            buf[k - 1, 7] = ex[self.j_a1]
            buf[k - 1, 8] = ex[self.j_a2]
        tau1c, tau2c = link.command(self.plant_row(k))
        tau1a = min(max(tau1c, -pm.tau1_max), pm.tau1_max)
        tau2a = min(max(tau2c, -pm.tau2_max), pm.tau2_max)
        if self.head_from_plant:
            vh, vhx = ex[self.j_vh], ex[self.j_vhx]
        else:  # derived from the controller's model
            _, _, vx, vy = club_head(th1, th2, w1, w2, pm)
            vh, vhx = math.hypot(vx, vy), vx
        tst = ex[self.j_st] if self.j_st is not None else stop_torque(th2, w2, pm)
        i_th, i_dth, i_E, i_Es = self.u_cols
        i_ph, i_comp, i_over = self.u_tail
        buf[k] = (self.t0 + k * self.h, th1, th2, w1, w2, tau1c, tau2c, tau1a, tau2a, tst,
                  u[i_th], u[i_dth], u[i_E], u[i_Es], stop_energy(th2, pm),
                  u[i_ph], u[i_comp], u[i_over], vh, vhx)


class HealthRecorder(Observer):
    """The hardware link's health outputs (those of :data:`HEALTH_NAMES` it has) per row,
    into ``table`` (``CosimResult.plant_extra``: time first)."""

    def __init__(self, plant, names, n_rows, t0, h):
        self.get = plant.getter(names)
        self.t0, self.h = t0, h
        self.table = np.zeros(n_rows, dtype=[("time", "f8")] + [(n, "f8") for n in names])
        self.buf = self.table.view(np.float64).reshape(n_rows, 1 + len(names))

    def row_read(self, k: int) -> None:
        self.buf[k, 0] = self.t0 + k * self.h
        self.buf[k, 1:] = self.get()

    def rows(self, written: int) -> np.ndarray:
        """The rows written, without the unused part of the preallocated table."""
        return self.table if written == len(self.table) else self.table[:written].copy()


class RealTimePacing(Observer):
    """Each row starts at its wall-clock time t0 + k*h (:meth:`rigs.cosim.realtime.Pacer
    .wait_until`); for a plant clocked by hardware see :class:`rigs.cosim.ports
    .TickPacedPlant` instead."""

    def __init__(self, pacer):
        self.pacer = pacer

    def before_row(self, k: int) -> None:
        self.pacer.wait_until(k)


class StopFlag(Observer):
    """``should_stop()`` asked before each step (e.g. a flag a SIGINT handler sets)."""

    def __init__(self, should_stop):
        self.should_stop = should_stop

    def stop_asked(self) -> bool:
        return self.should_stop()


class Progress(Observer):
    """``progress(k, n_steps)`` after each row."""

    def __init__(self, progress, n_steps):
        self.progress, self.n_steps = progress, n_steps

    def row_done(self, k: int) -> None:
        self.progress(k, self.n_steps)
