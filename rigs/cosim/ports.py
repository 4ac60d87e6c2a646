"""The plant and the controller as the coupling algorithm sees them (the general link).

The algorithm (:mod:`rigs.cosim.algorithm`) speaks golfrig's contract: the plant's outputs
theta1, theta2, dtheta1, dtheta2 (and, when it has them, tau_st, v_head, v_head_x,
tau1_applied, tau2_applied), its inputs tau1, tau2, the controller's
:data:`~fmu_src.model.signals.CONTROLLER_INPUTS` and
:data:`~fmu_src.model.signals.CONTROLLER_OUTPUTS`. The plant kinds differ only in how
their slave is wrapped here:

* golfrig's own plant: :class:`PlantNames` without a mapping (the contract's own names,
  no conversion);
* a vendor plant: :class:`PlantNames` through its mapping (:mod:`rigs.plants.mapping`):
  the vendor's variable, scale and offset of each contract signal;
* a hardware link (the HIL stub): its ``doStep`` wrapped by :class:`TickPacedPlant` in
  real-time mode (the robot's tick is the loop's clock).

:class:`SlaveLink` makes the algorithm's calls through :class:`~rigs.cosim.slave.Slave`'s
readers and writers for any of them; golfrig's own FMUs have a leaner link,
:class:`rigs.cosim.fastloop.FastTables`, with the same calls.
"""

from __future__ import annotations

import math
from collections import namedtuple

from fmu_src.model.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS

_Identity = namedtuple("_Identity", "name scale offset")  # same fields as rigs.plants.mapping.Link
#: the plant outputs the master records when the plant has them (else derives them)
OPTIONAL_OUTPUTS = ("tau_st", "v_head", "v_head_x", "tau1_applied", "tau2_applied")


class PlantNames:
    """Which plant variable carries each contract signal, with its scale and offset.

    ``mapping`` None: golfrig's own names, unscaled. Checks, before any step, that the
    plant has every input and joint-state output (``MasterError`` naming its variables)."""

    def __init__(self, plant, mapping):
        def link(side, name):  # the vendor's variable for a contract signal, or our own
            found = getattr(mapping, side).get(name) if mapping is not None else None
            return found or _Identity(name, 1.0, 0.0)

        self.ins = [link("inputs", name) for name in ("tau1", "tau2")]
        outs = [link("outputs", s.name) for s in CONTROLLER_INPUTS]
        self.optional = {name: link("outputs", name) for name in OPTIONAL_OUTPUTS
                         if plant.has(link("outputs", name).name)}
        for lk in outs + self.ins:
            plant.vr(lk.name)  # fail early, with the FMU's variable list, on a bad name
        self.out_names = [lk.name for lk in outs]
        self.out_lin = [(lk.scale, lk.offset) for lk in outs]
        self.opt_names = list(self.optional)
        self.opt_lin = [(lk.scale, lk.offset) for lk in self.optional.values()]
        self.identity_y = all(lin == (1.0, 0.0) for lin in self.out_lin + self.opt_lin)

    def opt(self, name):
        """The position of optional output ``name`` among the plant's extras, or None."""
        return self.opt_names.index(name) if name in self.opt_names else None


class TickPacedPlant:
    """A hardware link's slave whose ``doStep`` returns at the robot's tick, in real time:
    the pacer is anchored at the first step's return, and each later step's command is
    marked against the tick it is meant for (:meth:`rigs.cosim.realtime.Pacer.mark`)."""

    def __init__(self, slave, pacer):
        self.slave, self.pacer, self.k = slave, pacer, 0

    def do_step(self, t, h):
        k = self.k
        if k >= 1:
            self.pacer.mark(k)  # command k against the robot tick it is meant for
        self.slave.do_step(t, h)
        if k == 0:
            self.pacer.start()  # the robot's first tick is the time origin
        self.k = k + 1


class SlaveLink:
    """The algorithm's calls through :class:`~rigs.cosim.slave.Slave`: any plant kind.

    After :meth:`read_plant` ``y`` holds the joint state in contract units and ``ex`` the
    optional outputs (positions :meth:`PlantNames.opt`); after :meth:`read_controller`
    ``u`` holds the controller's outputs (``CONTROLLER_OUTPUTS`` order) and
    :meth:`command` the torques of the last two rows. ``plant_step``: the plant's
    ``do_step`` (wrapped for a paced hardware link)."""

    def __init__(self, plant, controller, names, t0, h, plant_step=None):
        self.names, self.t0, self.h = names, t0, h
        self.identity_y, self.out_lin, self.opt_lin = \
            names.identity_y, names.out_lin, names.opt_lin
        self.get_y = plant.getter(names.out_names + [names.optional[n].name
                                                     for n in names.opt_names])
        self.set_c = controller.setter([s.name for s in CONTROLLER_INPUTS])
        ctrl_out = [s.name for s in CONTROLLER_OUTPUTS]
        self.get_u = controller.getter(ctrl_out)
        self.set_p = plant.setter([lk.name for lk in names.ins])
        (self.in_s1, self.in_o1), (self.in_s2, self.in_o2) = \
            ((lk.scale, lk.offset) for lk in names.ins)
        self.i_tau1, self.i_tau2 = ctrl_out.index("tau1"), ctrl_out.index("tau2")
        self.plant_step = plant_step or plant.do_step
        self.controller_step = controller.do_step
        self.y = self.ex = self.u = None
        self.cmds = [None, None]  # (tau1, tau2) of rows k (slot k & 1) and k - 1

    def read_plant(self, k):
        """y_k (and the torques the plant applied over the last step), in contract units;
        a non-finite joint state raises ``FloatingPointError``."""
        raw = self.get_y()
        if self.identity_y:  # golfrig's own plant: no unit or sign conversion
            y, ex = raw[:4], raw[4:]
        else:
            y = [s * v + o for v, (s, o) in zip(raw[:4], self.out_lin)]
            ex = [s * v + o for v, (s, o) in zip(raw[4:], self.opt_lin)]
        th1, th2, w1, w2 = y
        isfinite = math.isfinite
        if not (isfinite(th1) and isfinite(th2) and isfinite(w1) and isfinite(w2)):
            raise FloatingPointError(f"plant output not finite at t = {self.t0 + k * self.h:.6g}"
                                     f" s: {y}")
        self.y, self.ex = y, ex

    def feed_controller(self, k):
        self.set_c(self.y)

    def read_controller(self, k):
        self.u = u = self.get_u()
        self.cmds[k & 1] = (u[self.i_tau1], u[self.i_tau2])

    def command(self, j):
        """(tau1, tau2) the controller gave in row ``j`` (one of the last two rows)."""
        return self.cmds[j & 1]

    def set_plant(self, j):
        tau1c, tau2c = self.cmds[j & 1]
        self.set_p([self.in_s1 * tau1c + self.in_o1, self.in_s2 * tau2c + self.in_o2])

    def step_plant(self, t):
        self.plant_step(t, self.h)

    def step_controller(self, t):
        self.controller_step(t, self.h)
