"""The coupling algorithms: one macro step's FMI calls, in order, per coupling.

For k = 0, 1, ..., N with t_k = t0 + k*h, an algorithm makes the calls of row k
(``GaussSeidel.exchange``):

1. read the plant's outputs y_k (joint state at t_k; the plant's outputs depend on its
   state only, so no algebraic loop),
2. set them as the controller's inputs and read its commands u_k (direct feedthrough: the
   law of the sampled state),

and, for k < N, those of step k (``GaussSeidel.step``):

3. set a command as the plant's inputs, then ``doStep(t_k, h)`` on the plant and the
   controller, so the command is held over [t_k, t_k + h) (zero-order hold).

The couplings differ only in the command of step 3 (:meth:`GaussSeidel.plant_row`):
:class:`GaussSeidel` sets u_k (no extra delay); :class:`Jacobi` is the scheme of masters
that step all FMUs side by side and then exchange outputs (libcosim's fixed-step
algorithm, SSP runners): the plant applies u_{k-1} over step k (u_0 over steps 0 and 1),
one step of input delay.

The calls go through a link (:class:`rigs.cosim.ports.SlaveLink` for any plant,
:class:`rigs.cosim.fastloop.FastTables` for golfrig's own FMUs), and before each call the
algorithm names, in :class:`RunState`, the FMU it calls: the one blamed if the call fails.
``exchange(k)`` and ``step(k)`` are the algorithm's two calls per row.
"""

from __future__ import annotations

import numpy as np


class RunState:
    """What a run has done so far, kept where a failure or a stop leaves it."""

    def __init__(self):
        self.role = "plant"      # who is blamed (and stopped) if the current call fails
        self.written = 0         # rows of the result filled
        self.done = 0            # completed macro steps (both FMUs stepped)
        self.interrupted = False
        self.error = None

    def interrupt(self, t) -> None:
        """``should_stop`` said stop before the step at ``t``."""
        self.interrupted = True
        self.error = f"interrupted at t = {t:.6g} s"


class GaussSeidel:
    """Plant outputs to the controller, the controller's commands of the same row to the
    plant: no delay."""

    name = "gauss-seidel"
    delay = 0  # steps of input delay of the plant's command

    def __init__(self, link, state, t0, h):
        self.t0, self.h = t0, h
        self.link = link
        self.exchange = self._exchange(link, state)
        self.step = self._step(link, state, t0, h)

    @staticmethod
    def plant_row(k: int) -> int:
        """The row whose command the plant applies over step ``k``."""
        return k

    @staticmethod
    def plant_rows(w: int):
        """:meth:`plant_row` of rows ``0 .. w-1``, as an index into a table."""
        return slice(0, w)

    # exchange and step are closures over the link's calls: no attribute look-up per call
    # (the Python loop on golfrig's native FMUs is a few microseconds per step)
    @staticmethod
    def _exchange(link, state):
        read_plant, feed_controller = link.read_plant, link.feed_controller
        read_controller = link.read_controller

        def exchange(k: int) -> None:
            """Row k: y_k from the plant, into the controller, u_k out."""
            state.role = "plant"
            read_plant(k)
            state.role = "controller"
            feed_controller(k)
            read_controller(k)
        return exchange

    def _step(self, link, state, t0, h):
        set_plant, step_plant = link.set_plant, link.step_plant
        step_controller, plant_row = link.step_controller, self.plant_row

        def step(k: int) -> None:
            """Step k: the plant's command set, both FMUs stepped over [t_k, t_k + h)."""
            t = t0 + k * h
            state.role = "plant"
            set_plant(plant_row(k))
            step_plant(t)
            state.role = "controller"
            step_controller(t)
        return step


class Jacobi(GaussSeidel):
    """The plant gets the command computed one step earlier (u_0 over steps 0 and 1)."""

    name = "jacobi"
    delay = 1

    @staticmethod
    def plant_row(k: int) -> int:
        return k - 1 if k else 0

    @staticmethod
    def plant_rows(w: int):
        return np.concatenate(([0], np.arange(w - 1)))


#: ``cosimulate(coupling=...)``: the algorithm of each coupling
ALGORITHMS = {a.name: a for a in (GaussSeidel, Jacobi)}
COUPLINGS = tuple(ALGORITHMS)
