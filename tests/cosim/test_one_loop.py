"""One stepping loop for every plant kind and both couplings (issue 25, item 3).

* golfrig's plant, a vendor plant through a mapping and a hardware link (HIL stub) are
  stepped by the same loop (``rigs.cosim.execution.run_steps``) and the same algorithm: on
  stand-in slaves that log every call, the FMI calls of a row come in the same order for
  all three; they differ only in the names, the mapping's conversion, the tick pacing of
  the link's doStep and the health read the HIL observer adds;
* the couplings differ only in the command the plant gets: u_k (Gauss-Seidel) or u_{k-1},
  u_0 twice (Jacobi), also in the recorded ``tau1_cmd``;
* ``cosimulate`` runs golfrig's FMUs through that one loop on both links (lean, general)
  and a mapped plant on the general link.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmu_src.model.params import PlantParams, make_params
from fmu_src.model.signals import CONTROLLER_OUTPUTS
from rigs.cosim import execution, master
from rigs.cosim.algorithm import ALGORITHMS, RunState
from rigs.cosim.observers import HealthRecorder, Progress, Recorder
from rigs.cosim.ports import PlantNames, SlaveLink, TickPacedPlant
from rigs.cosim.results import DTYPE
from rigs.plants.mapping import Link, Mapping, identity_mapping

OUTS = ("theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head", "v_head_x",
        "tau1_applied", "tau2_applied")
VENDOR = dict(theta1="q1", theta2="q2", dtheta1="qd1", dtheta2="qd2", tau1="u1", tau2="u2")


class FakeSlave:
    """Variables ``names``; reads give ``value(name, steps taken)``; every call is logged."""

    def __init__(self, role, names, calls, value):
        self.role, self.vars, self.calls, self.value = role, set(names), calls, value
        self.steps = 0

    def has(self, name):
        return name in self.vars

    def vr(self, name):
        assert name in self.vars, name
        return 0

    def getter(self, names):
        def get():
            self.calls.append((self.role, "get", len(names)))
            return [float(self.value(n, self.steps)) for n in names]
        return get

    def setter(self, names):
        return lambda values: self.calls.append((self.role, "set", dict(zip(names, values))))

    def do_step(self, t, h):
        self.calls.append((self.role, "step", t))
        self.steps += 1


class FakePacer:
    def __init__(self, calls):
        self.calls = calls

    def mark(self, k):
        self.calls.append(("pacer", "mark", k))

    def start(self):
        self.calls.append(("pacer", "start", 0))


def _run(kind, coupling, n=4):
    calls, seen = [], []
    vendor = kind == "vendor"
    names = [VENDOR[n] for n in OUTS[:4] + ("tau1", "tau2")] if vendor else \
        list(OUTS) + ["tau1", "tau2"] + (["link_ok", "seq"] if kind == "hil" else [])
    plant = FakeSlave("plant", names, calls, lambda name, k: 0.1 * k + 0.01 * len(name))
    ctrl = FakeSlave("controller", [s.name for s in CONTROLLER_OUTPUTS] + list(OUTS[:4]),
                     calls, lambda name, k: 10.0 * k + (1.0 if name == "tau2" else 0.0))
    mapping = None
    if vendor:  # the vendor's angles count the other way round
        mapping = Mapping(inputs={c: Link(VENDOR[c], -1.0, 0.0) for c in ("tau1", "tau2")},
                          outputs={c: Link(VENDOR[c], -1.0, 0.0) for c in OUTS[:4]})
    state, t0, h = RunState(), 0.0, 1e-3
    pacer = FakePacer(calls) if kind == "hil" else None
    link = SlaveLink(plant, ctrl, PlantNames(plant, mapping), t0, h,
                     TickPacedPlant(plant, pacer).do_step if pacer else None)
    algorithm = ALGORITHMS[coupling](link, state, t0, h)
    data = np.zeros(n + 1, dtype=DTYPE)
    buf = data.view(np.float64).reshape(n + 1, len(DTYPE.names))
    observers = [Recorder(buf, link, algorithm, make_params(PlantParams), t0, h)]
    if kind == "hil":
        observers.append(HealthRecorder(plant, ["link_ok", "seq"], n + 1, t0, h))
    observers.append(Progress(lambda k, m: seen.append(k), n))
    execution.run_steps(algorithm, observers, state, n)
    assert state.written == n + 1 and state.done == n and seen == list(range(n + 1))
    return calls, data


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_every_plant_kind_makes_the_same_calls_in_the_same_loop(coupling):
    shape = {}
    for kind in ("golfrig", "vendor", "hil"):
        calls, data = _run(kind, coupling)
        shape[kind] = [(who, what) for who, what, _ in calls if who != "pacer"]
        sets = [c[2] for c in calls if c[:2] == ("plant", "set")]
        sign = -1.0 if kind == "vendor" else 1.0
        key = VENDOR["tau1"] if kind == "vendor" else "tau1"
        # the controller's tau1 of row j is 10 j: the plant gets row k (GS) or k-1 (Jacobi)
        rows = [0, 1, 2, 3] if coupling == "gauss-seidel" else [0, 0, 1, 2]
        assert [s[key] for s in sets] == [sign * 10.0 * j for j in rows], kind
        assert data["tau1_cmd"].tolist() == [10.0 * j for j in rows + [rows[-1] + 1]], kind
        if kind == "hil":  # the link's doStep paced by its ticks: start after the first
            assert [c[1:] for c in calls if c[0] == "pacer"] == \
                [("start", 0), ("mark", 1), ("mark", 2), ("mark", 3)]
    row = [("plant", "get"), ("controller", "set"), ("controller", "get")]
    step = [("plant", "set"), ("plant", "step"), ("controller", "step")]
    assert shape["golfrig"] == shape["vendor"] == (row + step) * 4 + row
    hil_row = row + [("plant", "get")]  # + the health outputs
    assert shape["hil"] == (hil_row + step) * 4 + hil_row


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_cosimulate_steps_every_link_through_the_one_loop(built_fmus, monkeypatch, coupling):
    seen = []

    def spy(algorithm, observers, state, n_steps):
        seen.append((type(algorithm).__name__, type(algorithm.link).__name__))
        return execution.run_steps(algorithm, observers, state, n_steps)

    monkeypatch.setattr(master, "run_steps", spy)
    runs = {}
    for loop, mapping in (("python", None), ("general", None), ("auto", identity_mapping())):
        runs[loop] = master.cosimulate(built_fmus["plant"], built_fmus["controller"],
                                       t_end=0.02, loop=loop, mapping=mapping,
                                       coupling=coupling)
        assert runs[loop].error is None and len(runs[loop].data) == 21
    algo = "GaussSeidel" if coupling == "gauss-seidel" else "Jacobi"
    assert seen == [(algo, "FastTables"), (algo, "SlaveLink"), (algo, "SlaveLink")]
    for loop in ("general", "auto"):
        assert runs[loop].data.tobytes() == runs["python"].data.tobytes(), loop
