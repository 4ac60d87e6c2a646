"""The foreign plant: the C vendor arm AcmeArm through real importers and golfrig's master.

* the FMU itself (FMI 2.0 and 3.0): valid, its defaults are golfrig's parameter facts, its
  equations agree with fmu_src, it enforces its fixed step, rejects bad input, discards on
  request and reports a Boolean and an Integer output;
* the swing: golfrig's controller FMU on the vendor plant through ``rigs.cosim.master.cosimulate``
  and the SSP mapping, against golfrig's own plant (``rigs.plan.reference.simulate_sampled``);
* what the master must do for a foreign plant (docs/plant-contract.md): step a fixed-step
  plant at its step, refuse a macro step that is not a multiple, keep the results and
  report the FMU's message on a discard.
"""

from __future__ import annotations

import dataclasses
import math
from ctypes import byref
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import fmi2Boolean, fmi2Real
from fmpy.validation import validate_fmu

from fmu_src.model.integrate import rk4
from fmu_src.model.params import plant_params
from rigs.cosim.master import MasterError, Slave, cosimulate
from rigs.plan.reference import simulate_sampled
from rigs.plan.scenarios import fmu_parameters, paper_scenario
from rigs.plants.mapping import load_mapping
from rigs.verify.metrics import swing_metrics

HERE = Path(__file__).resolve().parents[1]
ACME = HERE / "fixtures" / "vendor_plant" / "acme_arm.ssd"
DEG = math.pi / 180.0
STATE = ("theta1", "theta2", "dtheta1", "dtheta2")

#: vendor parameter -> (golfrig parameter, vendor value per golfrig value), from arm_model.h
VENDOR_PARAMS = {
    "arm.length": ("l1", 1.0), "club.length": ("l2", 1.0), "arm.mass": ("m1", 1.0),
    "arm.com": ("lc1", 1.0), "arm.inertia": ("I1", 1.0), "club.mass": ("m2", 1.0),
    "club.com": ("lc2", 1.0), "club.inertia": ("I2", 1.0), "shoulder.damping": ("d1", 1.0),
    "wrist.damping": ("d2", 1.0), "env.gravity": ("g", 1.0),
    "stop.sigma_deg": ("sigma", 1.0 / DEG), "stop.cw_start": ("cw_theta_lim", 1.0),
    "stop.cw_b0": ("cw_b0", 1.0), "stop.cw_b1": ("cw_b1", 1.0),
    "stop.ccw_start": ("ccw_theta_lim", 1.0), "stop.ccw_b0": ("ccw_b0", 1.0),
    "stop.ccw_b1": ("ccw_b1", 1.0), "stop.damping": ("c_stop", 1.0),
    "drive.shoulder_limit_Nm": ("tau1_max", 1.0), "drive.wrist_limit_Nm": ("tau2_max", 1.0),
}


@pytest.fixture(scope="module")
def scenario():
    sc = paper_scenario("planned")
    return sc, fmu_parameters(sc)[1]


class Arm:
    """The vendor FMU on rigs.cosim.master.Slave (the master's own wrapper), vendor names."""

    def __init__(self, path, log=None, **params):
        self.log = [] if log is None else log
        self.s = Slave(path, "plant", self.log)
        for k, v in params.items():
            self.s.set(k, v)
        self.get = self.s.getter(["shoulder.angle_deg", "wrist.angle_deg",
                                  "shoulder.rate_degps", "wrist.rate_degps"])
        self.flags = self.s.getter(["drive.saturated", "wrist.stop_zone"])
        self.put = self.s.setter(["drive.shoulder_torque_kNm", "drive.wrist_torque_Nm"])

    def state(self):
        a, b, c, d = self.get()
        return ((a - 180.0) * DEG, -b * DEG, c * DEG, -d * DEG)  # golfrig's convention

    def close(self):
        self.s.close()


# ----------------------------------------------------------------------- the FMU itself

@pytest.mark.parametrize("version", [2, 3])
def test_vendor_fmu_is_valid(vendor, version):
    assert validate_fmu(str(vendor[version])) == []
    md = read_model_description(str(vendor[version]))
    assert md.fmiVersion == f"{version}.0"
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    assert float(md.defaultExperiment.stepSize) == 1e-3


@pytest.mark.parametrize("version", [2, 3])
def test_vendor_defaults_are_golfrigs_facts(vendor, version):
    """The model description, the C code and fmu_src.model.params agree on every default."""
    md = read_model_description(str(vendor[version]))
    arm = Arm(vendor[version])
    try:
        golf = plant_params()
        for v in md.modelVariables:
            if v.causality != "parameter":
                continue
            got = arm.s.getter([v.name])()[0]
            assert got == float(v.start), v.name  # the C default is the declared start
            if v.name in VENDOR_PARAMS:
                name, k = VENDOR_PARAMS[v.name]
                # one rounding of the degree conversion
                assert got == pytest.approx(k * getattr(golf, name), rel=1e-15), v.name
    finally:
        arm.close()
    assert {v.name for v in md.modelVariables} >= set(VENDOR_PARAMS)


@pytest.mark.parametrize("version", [2, 3])
def test_vendor_equations_are_fmu_src(vendor, version):
    """Open loop through the wrist's stop and past the shoulder's limit: same state as
    fmu_src's rk4 with the vendor's four 0.25 ms substeps per 1 ms step."""
    arm = Arm(vendor[version], **{"init.shoulder_angle_deg": 200.0,
                                  "init.wrist_angle_deg": -100.0,   # clockwise positive
                                  "init.wrist_rate_degps": -300.0})
    p = plant_params()
    x = (20 * DEG, 100 * DEG, 0.0, 300 * DEG)
    zones, sat = set(), []
    try:
        arm.s.initialize(0.0, 1.0)
        worst = max(abs(a - b) for a, b in zip(arm.state(), x))
        for k in range(600):
            tau1 = 150.0 * math.sin(7.0 * k * 1e-3)           # beyond the 100 N.m limit
            tau2 = 10.0 if k < 300 else -10.0                 # into the CCW stop and out
            arm.put([tau1 / 1000.0, -tau2])
            arm.s.do_step(k * 1e-3, 1e-3)
            t1 = min(max(tau1, -p.tau1_max), p.tau1_max)
            x = rk4(x, t1, tau2, p, 1e-3, 4)
            worst = max(worst, max(abs(a - b) for a, b in zip(arm.state(), x)))
            s, z = arm.flags()
            zones.add(int(z))
            sat.append((s == 1.0) == (abs(tau1) > p.tau1_max))
    finally:
        arm.close()
    # identical arithmetic; the degree outputs (shoulder offset by 180 deg) round to
    # ~3e-14 deg and the stop's exponential amplifies nothing at this level
    assert worst < 1e-11
    assert {0, 2} <= zones  # the Integer output saw the wrist enter the CCW stop
    assert all(sat)  # the Boolean output tells exactly when the shoulder clipped


def test_vendor_enforces_its_fixed_step(vendor):
    arm = Arm(vendor[2])
    try:
        arm.s.initialize(0.0, 1.0)
        arm.s.fmu.doStep(0.0, 1e-3)
        with pytest.raises(Exception, match="status 3"):
            arm.s.fmu.doStep(1e-3, 2e-3)  # a different step size
        assert "cannot handle a variable communication step size" in arm.log[-1]
    finally:
        arm.s.alive = False
        arm.close()
    arm = Arm(vendor[2])
    try:
        arm.s.initialize(0.0, 1.0)
        with pytest.raises(Exception, match="status 3"):
            arm.s.fmu.doStep(0.0, 1.1e-4)
        assert "not a whole number of fixed steps" in arm.log[-1]
    finally:
        arm.s.alive = False
        arm.close()


def test_vendor_rejects_bad_parameters_and_inputs(vendor):
    arm = Arm(vendor[2], **{"arm.mass": -1.0})
    try:
        with pytest.raises(Exception, match="status 3"):
            arm.s.initialize(0.0, 1.0)
        assert any("arm.mass = -1 is outside the allowed range [0.001, 100]" in ln
                   for ln in arm.log)
    finally:
        arm.s.alive = False
        arm.close()
    arm = Arm(vendor[3])
    try:
        arm.s.initialize(0.0, 1.0)
        with pytest.raises(Exception, match="status 3"):
            arm.put([math.nan, 0.0])
        assert "drive.shoulder_torque_kNm = nan is not a finite number" in arm.log[-1]
    finally:
        arm.s.alive = False
        arm.close()


def test_vendor_discards_at_the_requested_time(vendor):
    arm = Arm(vendor[2], **{"fault.discard_time": 0.0105})
    try:
        arm.s.initialize(0.0, 1.0)
        for k in range(10):
            arm.s.do_step(k * 1e-3, 1e-3)
        with pytest.raises(Exception, match="status 2"):
            arm.s.do_step(10e-3, 1e-3)  # [0.010, 0.011] passes 0.0105
        t, done = fmi2Real(), fmi2Boolean()
        arm.s.fmu.fmi2GetRealStatus(arm.s.fmu.component, 2, byref(t))      # LastSuccessfulTime
        arm.s.fmu.fmi2GetBooleanStatus(arm.s.fmu.component, 3, byref(done))  # Terminated
        assert t.value == pytest.approx(0.010, abs=1e-15)  # 40 substeps of 0.25 ms, counted
        assert done.value
        assert "the step [0.01, 0.011] s is discarded" in arm.log[-1]
    finally:
        arm.close()


# ----------------------------------------------------------------------- the swing

def _metrics(data, sc):
    return swing_metrics(data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max)


@pytest.fixture(scope="module")
def references(scenario):
    """golfrig's own plant, sampled reference: default integrator and the vendor's step."""
    sc, _ = scenario
    own = simulate_sampled(sc.pc, sc.pm, sc.setup, h=sc.h, t_end=sc.t_end)
    fine = simulate_sampled(sc.pc, sc.pm, sc.setup._replace(h_int_max=2.5e-4), h=sc.h,
                            t_end=sc.t_end)
    return own, fine


@pytest.mark.parametrize("version", [2, 3])
def test_swing_on_the_vendor_plant(vendor, built_fmus, scenario, references, version):
    sc, cp = scenario
    own, fine = references
    res = cosimulate(vendor[version], built_fmus["controller"], t_end=sc.t_end, h=sc.h,
                     controller_params=cp, mapping=load_mapping(ACME))
    assert res.error is None, res.error
    assert len(res.data) == len(fine)
    # with golfrig's plant integrated at the vendor's 0.25 ms step the swings are the same
    # arithmetic; the degree interface rounds each reading to ~5e-16 rad
    for name in STATE:
        assert np.max(np.abs(res.data[name] - fine[name])) < 1e-9, name
    mv, mo = _metrics(res.data, sc), _metrics(own, sc)
    assert mv.t_impact == pytest.approx(mo.t_impact, abs=1e-4)  # RK4 at 1 ms vs 0.25 ms
    # golfrig's default plant takes one RK4 step per 1 ms, the vendor four of 0.25 ms: the
    # gap is golfrig's own 4th-order integration error (~1e-6 m/s, ~1e-9 rad here); the
    # tolerances leave two orders of magnitude
    assert mv.v_impact == pytest.approx(mo.v_impact, abs=1e-4)
    assert abs(mv.theta_err - mo.theta_err) < 1e-6
    assert abs(mv.v_impact - mo.v_impact) > 0.0  # the two integrators really differ


def test_swing_with_golfrigs_internal_step_matches_golfrigs_plant(vendor, built_fmus,
                                                                 scenario, references):
    """Bind the vendor's solver.step to golfrig's h_int_max: then only the interface
    rounding separates the two plants."""
    sc, cp = scenario
    own, _ = references
    m = load_mapping(ACME)
    m = dataclasses.replace(m, parameters={**m.parameters, "solver.step": sc.setup.h_int_max})
    res = cosimulate(vendor[2], built_fmus["controller"], t_end=sc.t_end, h=sc.h,
                     controller_params=cp, mapping=m)
    assert res.error is None, res.error
    for name in STATE:
        assert np.max(np.abs(res.data[name] - own[name])) < 1e-9, name  # interface rounding
    mv, mo = _metrics(res.data, sc), _metrics(own, sc)
    assert mv.v_impact == pytest.approx(mo.v_impact, abs=1e-8)  # 1e-9 rad states -> 1e-8 m/s
    assert abs(mv.theta_err - mo.theta_err) < 1e-9


# ----------------------------------------------------------------------- what the master does

def test_master_steps_a_fixed_step_plant_at_its_step(vendor, built_fmus, scenario):
    sc, cp = scenario
    h = 2e-3  # two vendor doSteps of 1 ms per macro step
    res = cosimulate(vendor[2], built_fmus["controller"], t_end=1.0, h=h,
                     controller_params=cp, mapping=load_mapping(ACME))
    assert res.error is None, res.error
    ref = simulate_sampled(sc.pc, sc.pm, sc.setup._replace(h_int_max=2.5e-4), h=h, t_end=1.0)
    for name in STATE:
        assert np.max(np.abs(res.data[name] - ref[name])) < 1e-9, name  # interface rounding
    with pytest.raises(MasterError, match=r"multiples of its fixed step 0.001 s"):
        cosimulate(vendor[2], built_fmus["controller"], t_end=0.1, h=1.5e-3,
                   controller_params=cp, mapping=load_mapping(ACME))


@pytest.mark.parametrize("version", [2, 3])
def test_master_keeps_the_results_of_a_discarded_step(vendor, built_fmus, scenario, tmp_path,
                                                      version):
    sc, cp = scenario
    m = load_mapping(ACME)
    m = dataclasses.replace(m, parameters={**m.parameters, "fault.discard_time": 0.5})
    res = cosimulate(vendor[version], built_fmus["controller"], t_end=1.0, h=1e-3,
                     controller_params=cp, mapping=m, out_csv=tmp_path / "swing.csv")
    assert res.failed == "plant"
    assert "discard" in res.error.lower()
    # rows up to and including the last successful communication point, t = 0.5 s
    assert res.data["time"][-1] == pytest.approx(0.5, abs=1e-12)
    assert len(res.data) == 501
    assert res.csv is not None and res.csv.is_file()
    assert any("fault.discard_time = 0.5 s" in ln for ln in res.log)  # the FMU's own words
    ref = simulate_sampled(sc.pc, sc.pm, sc.setup._replace(h_int_max=2.5e-4), h=1e-3,
                           t_end=0.5)
    for name in STATE:
        assert np.max(np.abs(res.data[name] - ref[name])) < 1e-9, name  # the kept rows are valid
