"""The two FMU classes in-process, without building: interface, outputs, checks, state.

The classes are imported under private module names so that the built FMUs, when a later
test loads them into this interpreter, run their own bundled scripts.
"""

from __future__ import annotations

import importlib.util
import json
import math
import random
import zlib
from pathlib import Path

import pytest
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability

from fmu_src.model.control import control_law, polynomial
from fmu_src.model.dynamics import saturate
from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.kinematics import club_head, head_speed
from fmu_src.model.params import (
    CONTROLLER_TABLE,
    PLANT_SETUP_TABLE,
    PLANT_TABLE,
    controller_params,
    plant_params,
    plant_setup,
)
from fmu_src.model.signals import (
    CONTROLLER_INPUTS,
    CONTROLLER_OUTPUTS,
    MODEL_PREFIX,
    PLANT_INPUTS,
    PLANT_OUTPUTS,
)
from fmu_src.model.stops import stop_torque

ROOT = Path(__file__).resolve().parents[2]
STATE = ("theta1", "theta2", "dtheta1", "dtheta2")


def _load(path: Path, cls: str):
    spec = importlib.util.spec_from_file_location(f"_inprocess_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, cls)


GolfrigPlant = _load(ROOT / "plant_fmu" / "golfrig_plant.py", "GolfrigPlant")
GolfrigController = _load(ROOT / "controller_fmu" / "golfrig_controller.py", "GolfrigController")


class Handle:
    """Name-based access to an in-process slave (value references looked up by name)."""

    def __init__(self, cls, name="inst", init=True, **params):
        self.s = cls(instance_name=name)
        self.vr = {v.name: r for r, v in self.s.vars.items()}
        self.s.setup_experiment(0.0)
        self.s.enter_initialization_mode()
        self.set(**params)
        if init:
            self.s.exit_initialization_mode()

    def set(self, **values):
        if values:
            self.s.set_real([self.vr[n] for n in values], list(values.values()))

    def get(self, *names):
        return self.s.get_real([self.vr[n] for n in names])

    def last_log(self):
        return self.s.log_queue[-1] if self.s.log_queue else None


def _model_kwargs(**plant):
    return {MODEL_PREFIX + k: v for k, v in plant.items()}


# ----------------------------------------------------------------------------- interface
@pytest.mark.parametrize("cls, params, inputs, outputs", [
    (GolfrigPlant, [("", PLANT_TABLE), ("", PLANT_SETUP_TABLE)], PLANT_INPUTS, PLANT_OUTPUTS),
    (GolfrigController, [("", CONTROLLER_TABLE), (MODEL_PREFIX, PLANT_TABLE)],
     CONTROLLER_INPUTS, CONTROLLER_OUTPUTS),
])
def test_every_table_row_and_signal_is_registered(cls, params, inputs, outputs):
    s = cls(instance_name="x")
    by_name = {v.name: v for v in s.vars.values()}
    expected = [(prefix + r.name, r) for prefix, table in params for r in table]
    # exactly the table rows and signals, nothing else, in registration order
    assert list(by_name) == ([n for n, _ in expected] + [i.name for i in inputs]
                             + [o.name for o in outputs])
    for name, row in expected:
        var = by_name[name]
        assert var.causality == Fmi2Causality.parameter
        # defaults are stored exactly (0 tolerance: no arithmetic between table and FMU)
        assert s.get_real([var.value_reference]) == [row.default]
        assert var.description == f"{row.description} [{row.unit}]"
    for sig in inputs:
        assert by_name[sig.name].causality == Fmi2Causality.input
        assert by_name[sig.name].description == f"{sig.description} [{sig.unit}]"
    for sig in outputs:
        assert by_name[sig.name].causality == Fmi2Causality.output
        assert by_name[sig.name].description.startswith(sig.description)


def test_physical_parameters_tunable_start_state_fixed():
    s = GolfrigPlant(instance_name="x")
    var = {v.name: v.variability for v in s.vars.values()}
    assert all(var[r.name] == Fmi2Variability.tunable for r in PLANT_TABLE)
    assert [n for n in var if var[n] == Fmi2Variability.fixed] == [
        "theta1_0", "theta2_0", "dtheta1_0", "dtheta2_0"]


# ----------------------------------------------------------------------------- plant outputs
def test_plant_step_equals_fmu_src_functions():
    h = 1e-3
    plant = Handle(GolfrigPlant, theta2_0=0.3, dtheta1_0=1.2, tau1_max=80.0)
    plant.set(tau1=120.0, tau2=-4.0)  # shoulder command beyond its 80 N.m limit
    p, s = plant_params(tau1_max=80.0), plant_setup(theta2_0=0.3, dtheta1_0=1.2)
    x = (s.theta1_0, s.theta2_0, s.dtheta1_0, s.dtheta2_0)
    for k in range(5):
        t1, t2, sat = saturate(120.0, -4.0, p)
        x = rk4(x, t1, t2, p, h, substeps(h, s.h_int_max))
        assert plant.s.do_step(k * h, h)
    got = dict(zip([o.name for o in PLANT_OUTPUTS],
                   plant.get(*[o.name for o in PLANT_OUTPUTS[:-1]]) + [None]))
    want = dict(zip(STATE, x), tau_st=stop_torque(x[1], x[3], p), v_head=head_speed(*x, p),
                v_head_x=club_head(*x, p)[2], tau1_applied=t1, tau2_applied=t2)
    for name, value in want.items():
        # same functions on the same floats; 1e-15 allows for nothing but the last bit
        assert got[name] == pytest.approx(value, rel=1e-15, abs=1e-15), name
    assert plant.s.get_boolean([plant.vr["saturated"]]) == [True]  # 120 > 80 N.m


def test_plant_outputs_do_not_depend_on_inputs():
    plant = Handle(GolfrigPlant, dtheta1_0=0.5)
    before = plant.get(*[o.name for o in PLANT_OUTPUTS[:-1]])
    plant.set(tau1=50.0, tau2=5.0)
    # no direct feedthrough: exactly the same values until the next doStep (0 tolerance)
    assert plant.get(*[o.name for o in PLANT_OUTPUTS[:-1]]) == before
    assert plant.s.do_step(0.0, 1e-3)
    assert plant.get("dtheta1") != before[2]


def test_plant_outputs_before_initialization_follow_start_parameters():
    plant = Handle(GolfrigPlant, init=False, theta1_0=0.7, theta2_0=-0.2)
    # InitialUnknowns: theta1 is calculated from theta1_0 (exact copy, 0 tolerance)
    assert plant.get("theta1", "theta2") == [0.7, -0.2]


# ----------------------------------------------------------------------------- controller
def _controller_expected(u, pc, pm):
    law = control_law(*u, pc, pm, polynomial(pc, pm))
    return [float(getattr(law, o.name)) for o in CONTROLLER_OUTPUTS]


def test_controller_outputs_equal_control_law_of_current_inputs():
    ctrl = Handle(GolfrigController, K_post=2.0, D_post=0.5, **_model_kwargs(m2=0.4))
    pc, pm = controller_params(K_post=2.0, D_post=0.5), plant_params(m2=0.4)
    names = [o.name for o in CONTROLLER_OUTPUTS]
    reals = [o.name for o in CONTROLLER_OUTPUTS if o.type == "Real"]
    for u in [(-1.0, -0.4, -3.0, 1.5), (0.3, 1.0, 6.0, -2.0), (-2.0, -2.2, 0.5, 8.0)]:
        ctrl.set(**dict(zip(STATE, u)))  # read right after setting: direct feedthrough
        want = dict(zip(names, _controller_expected(u, pc, pm)))
        for name, value in zip(reals, ctrl.get(*reals)):
            # the FMU calls the same control_law; 1e-15 allows only the last bit
            assert value == pytest.approx(want[name], rel=1e-15, abs=1e-15), name
        assert ctrl.s.get_integer([ctrl.vr["phase"]]) == [want["phase"]]
        assert ctrl.s.get_boolean([ctrl.vr["comp_active"]]) == [want["comp_active"] > 0.5]


def test_controller_polynomial_once_per_parameter_change():
    ctrl = Handle(GolfrigController)
    ctrl.get("tau1")
    first = ctrl.s._cache["polynomial"]
    for k in range(20):
        ctrl.set(theta1=-1.0 + 0.01 * k)
        ctrl.get("tau1")
        assert ctrl.s.do_step(k * 1e-3, 1e-3)
    assert ctrl.s._cache["polynomial"] is first  # the same object: never recomputed
    ctrl.set(v_x=20.0)
    ctrl.get("tau1")
    # recomputed for the new v_x (0 tolerance: the same function on the same inputs)
    assert ctrl.s._cache["polynomial"] == polynomial(controller_params(v_x=20.0), plant_params())
    assert ctrl.s._cache["polynomial"] != first


# ----------------------------------------------------------------------------- bad inputs
BAD_SETS = [
    ("l1", -1.0, ["l1", "-1.0", "[0.05, 5.0]"]),
    ("sigma", math.nan, ["sigma", "nan", "rad"]),
    ("tau1", math.nan, ["tau1", "nan", "(-inf, inf)"]),
    ("tau2", -math.inf, ["tau2", "-inf", "(-inf, inf)"]),
    ("theta1", 3.0, ["theta1", "output", "3.0"]),
    ("theta1_0", 1.0, ["theta1_0", "fixed", "1.0"]),
]


@pytest.mark.parametrize("name, value, words", BAD_SETS)
def test_bad_set_rejected_with_message_and_state_kept(name, value, words):
    plant = Handle(GolfrigPlant, dtheta1_0=0.5)
    plant.set(tau1=3.0, tau2=1.0)
    assert plant.s.do_step(0.0, 1e-3)
    state, kept = plant.get(*STATE), plant.s._get_fmu_state()
    plant.set(**{name: value})
    msg = plant.last_log()
    assert msg.status == Fmi2Status.error
    for w in words:  # the message names the variable, the value and the allowed range
        assert w in msg.msg, msg.msg
    # nothing changed but the pending rejection: parameters, inputs, state (exact)
    assert {**plant.s._get_fmu_state(), "rejected": {}} == kept
    assert plant.get(*STATE) == state
    assert not plant.s.do_step(1e-3, 1e-3)   # the next step is refused once ...
    assert name in plant.last_log().msg
    assert plant.get(*STATE) == state
    assert plant.s.do_step(1e-3, 1e-3)       # ... then the old values are used


def test_unknown_value_reference_rejected():
    plant = Handle(GolfrigPlant)
    plant.s.set_real([9999], [1.0])
    assert "9999" in plant.last_log().msg and "allowed references" in plant.last_log().msg
    assert math.isnan(plant.s.get_real([9999])[0])  # NaN, with an error logged
    assert "getReal" in plant.last_log().msg
    assert not plant.s.do_step(0.0, 1e-3)


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_size_rejected(h):
    plant = Handle(GolfrigPlant, dtheta1_0=0.5)
    kept = plant.s._get_fmu_state()
    assert not plant.s.do_step(0.0, h)
    msg = plant.last_log()
    assert msg.status == Fmi2Status.error
    assert f"h = {h!r} s" in msg.msg and "(0, inf)" in msg.msg
    assert plant.s._get_fmu_state() == kept  # state and time unchanged (exact)


EXTREME_STOP = dict(ccw_b0=10.0, ccw_b1=-100.0, sigma=0.05 * math.pi / 180)  # 0.05 deg scale


def test_step_beyond_physical_bounds_fails_cleanly():
    # an extreme CCW stop entered at 100 rad/s from 2 deg outside it: one 1 ms step goes
    # 3.7 deg deep, where eq. (2) gives ~1e87 N.m and the speeds explode
    plant = Handle(GolfrigPlant, theta2_0=2.0, dtheta2_0=100.0, **EXTREME_STOP)
    kept = plant.s._get_fmu_state()
    assert not plant.s.do_step(0.0, 1e-3)
    msg = plant.last_log().msg
    assert "state unchanged" in msg and "beyond the physical bound |dtheta| <= 10000.0" in msg
    assert plant.last_log().status == Fmi2Status.error  # logged as an error, not info
    assert plant.s._get_fmu_state() == kept  # nothing committed
    assert plant.get("theta2", "dtheta2") == [2.0, 100.0]  # the outputs stay the start state


def test_start_deep_in_a_stop_is_refused():
    # 6 deg inside the extreme stop: the start's stop torque alone is ~1e87 N.m
    plant = Handle(GolfrigPlant, theta2_0=2.2, **EXTREME_STOP)
    msg = plant.last_log().msg
    assert "exitInitializationMode failed" in msg and "theta2_0 = 2.2 rad" in msg
    assert "|tau_st| <= 100000.0" in msg  # names the bound it broke
    assert not plant.s.do_step(0.0, 1e-3)  # never initialised: every step refused
    assert "before a successful exitInitializationMode" in plant.last_log().msg


def test_singular_start_posture_is_refused():
    # l1 = l2 and theta2_0 = pi: the head on the shoulder (issue 9: it used to start with
    # tau_st = -9.8e15 N.m and step to theta2 = 6.8e78 rad with status OK)
    plant = Handle(GolfrigPlant, l1=1.0, l2=1.0, theta2_0=math.pi)
    msg = plant.last_log().msg
    assert "l1 = 1.0 m, l2 = 1.0 m, theta2_0 = 3.141592653589793 rad" in msg  # names all three
    assert "pseudo-link length l = 0.0 m" in msg  # and the cause
    assert not plant.s.do_step(0.0, 1e-3)
    assert all(math.isfinite(v) for v in plant.get(*STATE))  # outputs stay finite


def test_controller_names_the_singular_posture():
    # the controller's law at l = 0 divided by zero ("float division by zero"); now the
    # failure names l1, l2 and theta2, and the outputs read NaN rather than garbage
    ctrl = Handle(GolfrigController, **_model_kwargs(l1=1.0, l2=1.0))
    ctrl.s.set_real([ctrl.vr[n] for n in STATE], [0.0, math.pi, -0.01, 0.0])
    out = ctrl.get("tau1", "tau2")
    msg = ctrl.last_log().msg
    assert "SingularPostureError" in msg and "l1 = 1.0 m, l2 = 1.0 m" in msg
    assert "theta2 = 3.141592653589793 rad" in msg
    assert all(math.isnan(v) for v in out)  # documented: failed outputs read NaN
    assert not ctrl.s.do_step(0.0, 1e-3) and "SingularPostureError" in ctrl.last_log().msg
    ctrl.s.set_real([ctrl.vr["theta2"]], [0.0])  # a regular posture: the instance recovers
    assert ctrl.s.do_step(0.0, 1e-3)
    assert all(math.isfinite(v) for v in ctrl.get("tau1", "tau2"))  # a regular law again


def test_exception_in_control_law_is_logged_and_fails_the_step():
    # club mass far from the wrist, no wrist inertia: a1 < 0, the compensation (22) fails
    # (literal mode; planned mode allocates without dividing by a1, fix 5)
    ctrl = Handle(GolfrigController, mode=0.0, **_model_kwargs(I2=1e-6, lc2=0.4, m2=2.0))
    ctrl.set(theta1=-1.0, dtheta2=30.0)
    tau = ctrl.get("tau1", "tau2")
    assert all(math.isnan(v) for v in tau)  # not a silent value: NaN and an error message
    assert "ModelError" in ctrl.last_log().msg and "a1 = " in ctrl.last_log().msg
    assert not ctrl.s.do_step(0.0, 1e-3)
    ctrl.set(**_model_kwargs(I2=0.0203, lc2=0.31, m2=0.329))  # back to a valid model
    assert all(math.isfinite(v) for v in ctrl.get("tau1", "tau2"))
    assert ctrl.s.do_step(0.0, 1e-3)


# ----------------------------------------------------------------------------- independence
def _run(plant, n, h=1e-3, k0=0):
    out = []
    for k in range(k0, k0 + n):
        plant.set(tau1=20.0 * math.sin(7.0 * k * h), tau2=2.0)
        assert plant.s.do_step(k * h, h)
        out.append(plant.get(*STATE))
    return out


def test_two_instances_are_independent():
    solo = _run(Handle(GolfrigPlant, dtheta1_0=0.3), 50)
    a = Handle(GolfrigPlant, "a", dtheta1_0=0.3)
    b = Handle(GolfrigPlant, "b", dtheta1_0=-2.0, m2=0.8, l1=0.7)
    ctrl_a = Handle(GolfrigController, "ca")
    ctrl_b = Handle(GolfrigController, "cb", v_x=10.0, **_model_kwargs(l1=0.7))
    inter = []
    for k in range(50):  # interleaved with a differently parametrised twin
        inter += _run(a, 1, k0=k)
        _run(b, 1, k0=k)
        ctrl_b.set(theta1=-0.5 - 0.01 * k)
        ctrl_b.get("tau1")
    assert inter == solo  # bit-identical: nothing shared between instances
    ctrl_a.set(theta1=-0.5)
    ctrl_b.set(theta1=-0.5)
    assert ctrl_a.get("E_star") != ctrl_b.get("E_star")  # different v_x and model


# ----------------------------------------------------------------------------- FMU state
def _closed_loop(plant, ctrl, k0, n, h=1e-3):
    rows = []
    for k in range(k0, k0 + n):
        y = plant.get(*STATE)
        ctrl.set(**dict(zip(STATE, y)))
        u = ctrl.get("tau1", "tau2")
        plant.set(tau1=u[0], tau2=u[1])
        assert plant.s.do_step(k * h, h) and ctrl.s.do_step(k * h, h)
        rows.append(y + u + plant.get("tau_st", "v_head"))
    return rows


@pytest.mark.parametrize("serialize", [False, True])
def test_state_save_restore_replays_bit_identically(serialize):
    plant, ctrl = Handle(GolfrigPlant), Handle(GolfrigController)
    _closed_loop(plant, ctrl, 0, 700)  # mid-swing: the downswing is under way
    saved = [s.s._get_fmu_state() for s in (plant, ctrl)]
    if serialize:  # what fmi2SerializeFMUstate / fmi2DeSerializeFMUstate do
        saved = [GolfrigPlant._fmu_state_from_bytes(GolfrigPlant._fmu_state_to_bytes(st))
                 for st in saved]
        json.dumps(saved)  # plain JSON, no custom objects
    first = _closed_loop(plant, ctrl, 700, 300)
    plant.set(m2=0.9, tau1=55.0)   # disturb parameters and inputs after the save ...
    ctrl.set(v_x=10.0, **_model_kwargs(l1=0.6))
    for s, st in zip((plant, ctrl), saved):
        s.s._set_fmu_state(st)     # ... the restore must undo all of it
    replay = _closed_loop(plant, ctrl, 700, 300)
    diff = max(abs(a - b) for ra, rb in zip(first, replay) for a, b in zip(ra, rb))
    assert diff == 0.0  # bit-identical replay: the whole state was saved
    assert max(r[-1] for r in first) > 5.0  # the window really is mid-swing [m/s]


def test_restoring_a_foreign_state_is_refused():
    plant, ctrl = Handle(GolfrigPlant), Handle(GolfrigController)
    kept = plant.s._get_fmu_state()
    plant.s._set_fmu_state(ctrl.s._get_fmu_state())
    assert "GolfrigController" in plant.last_log().msg
    assert plant.s._get_fmu_state() == kept


def _blob(payload: bytes, **header) -> bytes:
    """A serialized state with ``payload`` and a header that is valid unless overridden."""
    from fmu_src.runtime import fmu_state as g
    fields = dict(magic=g.STATE_MAGIC, version=g.STATE_VERSION, reserved=0,
                  length=len(payload), crc=zlib.crc32(payload))
    fields.update(header)
    return g.STATE_HEADER.pack(*fields.values()) + payload


def _garbage_states(valid: bytes) -> dict[str, tuple[bytes, str]]:
    """Name -> (bytes, words of the reason) for each way a state can be wrong."""
    payload = valid[20:]
    evil = payload.replace(b'"model":"GolfrigPlant"', b'"model":"%s%n%s%n"')
    return {
        "random": (bytes(random.Random(9).getrandbits(8) for _ in range(300)), "magic"),
        "empty": (b"", "shorter than the 20-byte header"),
        "truncated": (valid[: len(valid) // 2], "truncated or padded"),
        "padded": (valid + b"\0", "truncated or padded"),
        "corrupted payload": (valid[:-3] + b"XYZ", "CRC-32"),
        "percent, bad CRC": (valid[:20] + (b"%s%n" * len(payload))[: len(payload)], "CRC-32"),
        "other version": (_blob(payload, version=7), "format version 7"),
        "percent, valid CRC": (_blob(evil), "the state belongs to '%s%n%s%n'"),
        "nested JSON": (_blob(b"[" * 100_000), "RecursionError"),
        "not UTF-8": (_blob(b"\xff%s%n"), "UnicodeDecodeError"),
        "JSON list": (_blob(b"[1, 2]"), "JSON list"),
        "bad value": (_blob(payload.replace(b'"l1":0.55', b'"l1":"x"')), "values['l1']"),
        "out of range": (_blob(payload.replace(b'"l1":0.55', b'"l1":-7.0')),
                         "l1 = -7.0 m is outside the allowed range"),
        "bad _x": (_blob(payload.replace(b'"_x":[', b'"_x":[[1],')), "_x = "),
    }


def test_garbage_state_bytes_are_refused_and_the_instance_stays_usable():
    from fmu_src.runtime.fmu_state import InvalidState
    plant = Handle(GolfrigPlant)
    assert plant.s.do_step(0.0, 1e-3)
    valid = GolfrigPlant._fmu_state_to_bytes(plant.s._get_fmu_state())
    assert b'"model":"GolfrigPlant"' in valid and b'"l1":0.55' in valid  # the cases' anchors
    kept = plant.s._get_fmu_state()
    for name, (data, words) in _garbage_states(valid).items():
        state = GolfrigPlant._fmu_state_from_bytes(data)  # must not raise (pythonfmu: fatal)
        plant.s.log_queue.clear()
        plant.s._set_fmu_state(state)
        assert isinstance(state, InvalidState) or name in ("percent, valid CRC", "bad value",
                                                           "out of range", "bad _x"), name
        msg = plant.last_log().msg
        assert plant.last_log().status == Fmi2Status.error, name  # an error, not info
        assert "instance left unchanged" in msg and words.replace("%", "%%") in msg, (name, msg)
        assert plant.s._get_fmu_state() == kept, name  # nothing restored
    assert plant.s.do_step(1e-3, 1e-3)  # still usable
    restored = GolfrigPlant._fmu_state_from_bytes(valid)
    plant.s._set_fmu_state(restored)  # and a valid state still restores
    assert plant.s._get_fmu_state()["n_steps"] == 1 and not isinstance(restored, InvalidState)


# ----------------------------------------------------------- review findings (session 2)
def test_a_repeated_measurement_set_again_keeps_the_slew_ramp():
    # a plant that reports the same state twice (a held HIL sample, a robot at rest) is a
    # new sample each time it is set: the law runs again with its previous command, so the
    # slew-limited command keeps ramping exactly as the sampled reference's does (fix 5)
    ctrl = Handle(GolfrigController, **_model_kwargs(tau1_rate_max=100.0, tau2_rate_max=100.0))
    pc = controller_params()
    pm = plant_params(tau1_rate_max=100.0, tau2_rate_max=100.0)
    poly = polynomial(pc, pm)
    xa, xb = (-0.5, -0.3, -2.0, 1.0), (-0.6, -0.2, -2.5, 1.5)
    prev, h = None, 1e-3
    for k, x in enumerate([xa, xb, xb, xb]):
        ctrl.set(**dict(zip(STATE, x)))
        got = ctrl.get("tau1", "tau2")
        law = control_law(*x, pc, pm, poly, prev)
        assert got == [law.tau1, law.tau2], k  # the same function, the same state: exact
        assert ctrl.s.do_step(k * h, h)
        prev = (law.tau1, law.tau2, h)
    # read again after the step without setting anything: the committed command
    assert ctrl.get("tau1", "tau2") == [prev[0], prev[1]]


def test_stop_torque_output_follows_a_stop_parameter_set_between_steps():
    plant = Handle(GolfrigPlant, theta2_0=2.2, dtheta2_0=1.0)  # inside the CCW stop
    assert plant.s.do_step(0.0, 1e-3)
    plant.set(c_stop=5.0, ccw_b0=0.005)  # tunable: the output must use the new values
    x = plant.get(*STATE)
    want = stop_torque(x[1], x[3], plant_params(c_stop=5.0, ccw_b0=0.005))
    assert plant.get("tau_st") == [want]  # the same function of the same state: exact


def test_a_restored_controller_state_with_a_bad_previous_command_is_refused():
    ctrl = Handle(GolfrigController)
    ctrl.set(**dict(zip(STATE, (-0.5, -0.3, -2.0, 1.0))))
    assert ctrl.s.do_step(0.0, 1e-3)
    good = ctrl.s._get_fmu_state()
    bad = json.loads(json.dumps(good))
    bad["attrs"]["_prev"] = ["not", "a", "command"]
    ctrl.s._set_fmu_state(bad)
    assert "_prev" in ctrl.last_log().msg  # refused, naming the attribute
    assert ctrl.s._get_fmu_state() == good  # and the instance left unchanged


@pytest.mark.parametrize("cls", [GolfrigPlant, GolfrigController])
def test_the_log_queue_pythonfmu_asks_for_is_the_one_logged_to(cls):
    # pythonfmu's C++ side fetches the queue by calling _get_log_queue after every call it
    # forwards and empties it in place: the shortcut (no Python frame) must hand it the
    # very list log() appends to, also after an in-place clear
    h = Handle(cls)
    q = h.s._get_log_queue()
    assert q is h.s.log_queue
    h.s.log("one", Fmi2Status.warning)
    del q[:]
    h.s.log("two", Fmi2Status.warning)
    assert [m.msg for m in h.s._get_log_queue()] == ["two"]


def test_the_cores_per_call_functions_hold_the_gil():
    import ctypes

    from rigs.cosim.core import compiled_core

    core, why = compiled_core()
    # golfrig needs a C compiler (README), so the core builds wherever the suite runs: a
    # missing core is a failure to report, not a reason to skip
    assert core is not None, why
    fn = core.function("golfrig_ccore_plant_step_direct")
    # a PyDLL function: no GIL release and re-take around a sub-microsecond C call
    assert fn._flags_ & ctypes._FUNCFLAG_PYTHONAPI
    assert core.function("no_such_function") is None
