"""The HIL link's latency limit (issue 9 item 6): its derivation (rigs/hil/latency.py), the
stub's trip under a delayed or jittery link (real emulator and fault-proxy processes, UDP on
127.0.0.1), the robot's safe state after it, and the run's verdict (rigs/hil/verdict.py).

Timing is never asserted. A trip is checked against the stub's own recorded latencies (the
rule, not a clock), and the injected delays are far beyond the limit: 60 ms each way gives a
loop latency of >= 120 ms against 5 ms.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from test_hil_stub import hil

from fmu_src.model.dynamics import saturate
from fmu_src.model.params import plant_params
from rigs.hil import latency, wire
from rigs.hil.emulator import read_log, spawn_emulator
from rigs.hil.faults import spawn_proxy
from rigs.hil.link import DEFAULT_MAX_LATE_STEPS, DEFAULT_MAX_RTT, LinkConfig
from rigs.hil.procs import stop_process
from rigs.hil.verdict import link_verdict
from rigs.plan.reference import simulate_sampled
from rigs.verify import stability

H = 1e-3


@pytest.fixture(scope="module")
def stub_fmu(plain_fmus):
    """The plain pythonfmu stub: the tests read the Python layer's messages."""
    return plain_fmus["hil_stub"]


# ------------------------------------------------------------------ derivation

def test_delay_line_matrix_is_the_gauss_seidel_and_jacobi_loop_at_0_and_1_periods():
    from rigs.plan.scenarios import paper_scenario

    sc = paper_scenario("planned")
    cl = stability.analyse_closed_loop(sc.pc, sc.pm)
    Phi, Gam = stability.zoh(cl.A, cl.B, H)
    for n, coupling in ((0, "gauss-seidel"), (1, "jacobi")):
        got = stability.spectral_radius(latency.delayed_loop_matrix(Phi, Gam, cl.K, n))
        want = stability.spectral_radius(stability.sampled_matrix(cl.A, cl.B, cl.K, H,
                                                                  coupling))
        assert got == pytest.approx(want, abs=1e-12)  # same matrix up to state order
    with pytest.raises(ValueError, match="delay n = -1"):
        latency.delayed_loop_matrix(Phi, Gam, cl.K, -1)


def test_undelayed_swing_is_the_sampled_reference():
    from rigs.plan.scenarios import paper_scenario

    sc = paper_scenario("literal", t_end=0.5)
    a = latency.simulate_with_delay(sc.pc, sc.pm, sc.setup, H, 0.5, 0)
    b = simulate_sampled(sc.pc, sc.pm, sc.setup, h=H, t_end=0.5)
    # one copy of the equations: the same floats in the same order, to the last bit
    assert all(np.array_equal(a[c], b[c]) for c in ("theta1", "theta2", "dtheta1", "tau1"))


def test_default_limit_is_the_derived_latency_budget():
    budget = latency.derive_max_rtt(frozen=False)
    # the documented default is this derivation's result (a model change must update both)
    assert budget.max_rtt == pytest.approx(DEFAULT_MAX_RTT, rel=1e-12)
    assert LinkConfig().max_rtt == DEFAULT_MAX_RTT
    # the finish tolerates more delay than the swing: the limit comes from the swing
    assert budget.finish_margin > budget.edge
    # the 121 ms loop is beyond even the finish margin: it cannot settle
    assert budget.finish_margin * H < 0.121
    # every delay below the edge keeps the swing in its spec, the edge leaves it
    *inside, last = budget.table
    assert all(abs(dv) <= latency.SPEC_SPEED and e <= latency.SPEC_FINISH
               for _, _, dv, e in inside)
    assert abs(last[2]) > latency.SPEC_SPEED or last[3] > latency.SPEC_FINISH


def test_a_burst_of_max_late_steps_at_twice_the_limit_keeps_the_swing_in_spec():
    from rigs.plan.scenarios import paper_scenario, plan
    from rigs.verify.metrics import swing_metrics

    sc = plan(paper_scenario("planned"), log=lambda s: None)
    n_burst = round(2 * DEFAULT_MAX_RTT / H)

    def v_impact(n, burst=None):
        r = latency.simulate_with_delay(sc.pc, sc.pm, sc.setup, H, 2.0, n, burst)
        return swing_metrics(r, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max).v_impact

    v0 = v_impact(1)
    t_hit = swing_metrics(latency.simulate_with_delay(sc.pc, sc.pm, sc.setup, H, 2.0, 1),
                          sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max).t_impact
    # the tolerated burst (max_late_steps at twice the limit), started anywhere in the
    # swing before impact (every 25 ms), keeps the hitting speed inside the 5 % spec
    worst = max(abs(v_impact(1, (k0, DEFAULT_MAX_LATE_STEPS, n_burst)) / v0 - 1.0)
                for k0 in range(200, round(t_hit / H), 25))
    assert worst <= latency.SPEC_SPEED
    # the same delay held for the whole swing leaves it: the trip is what protects it
    assert abs(v_impact(n_burst) / v0 - 1.0) > latency.SPEC_SPEED


# ------------------------------------------------------------------ the stub's trip

def brake(c, i):
    """The emulator's safe-state torque at log row ``i`` (default brake damping 20, 2)."""
    return saturate(-20.0 * c["dtheta1"][i], -2.0 * c["dtheta2"][i], plant_params())[:2]


def assert_disarmed_by_the_trip(summary, c, t_terminate_ns):
    """The robot entered its safe state from the stub's trip (a disarm before the stub's
    terminate, no watchdog) and then applied the brake torque."""
    events = summary["events"]
    disarms = [e for e in events if e["event"] == "disarm"]
    assert disarms and disarms[0]["t_ns"] < t_terminate_ns  # CLOCK_MONOTONIC is system-wide
    assert not [e for e in events if e["event"] == "watchdog"]
    safe = [i for i, st in enumerate(c["status"]) if int(st) & wire.ST_SAFE]
    assert safe and safe[-1] == len(c["status"]) - 1  # it stays safe to the end
    for i in safe:  # brake torque, exactly the emulator's formula
        assert (c["tau1_applied"][i], c["tau2_applied"][i]) == brake(c, i)


def rule_trip(latencies, limit=DEFAULT_MAX_RTT, n=DEFAULT_MAX_LATE_STEPS):
    """Index of the first step on which the stub's rule trips: the (n+1)-th consecutive
    latency over ``limit``; None if it never does."""
    run = 0
    for k, v in enumerate(latencies):
        run = run + 1 if v > limit else 0
        if run > n:
            return k
    return None


def test_a_60_ms_delay_trips_the_limit_and_disarms_the_robot(fmu_slave, stub_fmu, tmp_path):
    log = tmp_path / "emu.csv"
    # --watchdog 1.0: only the stub's trip can make the robot safe within this test
    with hil(fmu_slave, stub_fmu, "--watchdog", "1.0", proxy=("--delay", 0.06),
             emu_log=log) as h:
        outs, failed = [], None
        for k in range(200):
            try:
                outs.append(h.step(2.0, 0.2))
            except FMICallException:
                failed = k
                break
        tripped = h.outputs()
        with pytest.raises(FMICallException):  # latched: no step after a trip
            h.step()
        time.sleep(0.4)  # the disarm crosses the 60 ms proxy; the brakes act
        t_terminate = time.monotonic_ns()
    msg = h.messages()
    lats = [o["latency"] for o in outs] + [tripped["latency"]]
    # the trip comes exactly where the rule says, from the latencies the stub reported
    assert failed is not None and rule_trip(lats) == failed
    # two 60 ms legs: for 120 ms no sample reflects a command, so the latency is the time
    # since the first command left, and each step waits one recv_timeout (3 ms) for the
    # robot: only the first max_rtt / recv_timeout steps can be under the limit (later,
    # rtt >= 120 ms)
    n_under = math.ceil(DEFAULT_MAX_RTT / LinkConfig().recv_timeout)
    assert all(v > DEFAULT_MAX_RTT for v in lats[n_under + 1:])
    assert failed <= DEFAULT_MAX_LATE_STEPS + 1 + n_under
    assert f"exceeded the limit max_rtt = {DEFAULT_MAX_RTT * 1e3:g} ms" in msg
    assert "loop latency = " in msg and "the robot was disarmed" in msg
    assert "tripped earlier" in msg
    assert tripped["latency_trips"] == 1 and tripped["latency"] > DEFAULT_MAX_RTT
    assert_disarmed_by_the_trip(h.summaries["emulator"], read_log(log), t_terminate)


def test_jitter_of_twice_the_limit_trips_it(fmu_slave, stub_fmu, tmp_path):
    log = tmp_path / "emu.csv"
    jitter = 2.0 * DEFAULT_MAX_RTT
    with hil(fmu_slave, stub_fmu, "--watchdog", "1.0", proxy=("--jitter", jitter, "--seed", 4),
             emu_log=log) as h:
        outs, failed = [], None
        for k in range(3000):
            try:
                outs.append(h.step(2.0 * math.sin(k * 0.01), 0.2))
            except FMICallException:
                failed = k
                break
        tripped = h.outputs()
        time.sleep(0.2)
        t_terminate = time.monotonic_ns()
    # U(0, 2 max_rtt) on each leg: the loop latency is 2 max_rtt on average, twice the
    # limit, so 21 consecutive steps over it come within the first seconds of the run
    assert failed is not None, "no trip in 3000 steps"
    # the trip comes exactly where the rule says, from the latencies the stub reported
    assert rule_trip([o["latency"] for o in outs] + [tripped["latency"]]) == failed
    assert tripped["latency_trips"] == 1 and "exceeded the limit max_rtt" in h.messages()
    assert_disarmed_by_the_trip(h.summaries["emulator"], read_log(log), t_terminate)


def clean_run(fmu_slave, stub_fmu, n):
    """``n`` steps on plain loopback: (outputs, failure message or None, longest stall [s]).

    The stall is the longest gap between two step returns in this process, or the
    emulator's largest tick lateness: how long one side was not scheduled.
    """
    with hil(fmu_slave, stub_fmu, "--watchdog", "1.0") as h:
        outs, failed, gap = [], None, 0
        t_prev = time.monotonic_ns()
        for k in range(n):
            try:
                outs.append(h.step(5.0 * math.sin(k * 0.01), 0.5))
            except FMICallException:
                failed = h.messages()
                break
            t = time.monotonic_ns()
            gap, t_prev = max(gap, t - t_prev), t
    return outs, failed, max(gap * 1e-9, h.summaries["emulator"]["lateness"]["max"])


def test_clean_loopback_does_not_trip(fmu_slave, stub_fmu):
    # loopback latency is about one period (the robot's hold) against a 5 ms limit on 21
    # consecutive steps. On a shared machine a process can be descheduled for 100 ms (seen
    # here): then the link *is* late and the trip is right. So: every trip must come with
    # such a stall (longer than the limit), and one of three runs must pass untripped.
    clean = None
    for _ in range(3):
        outs, failed, stall = clean_run(fmu_slave, stub_fmu, 300)
        if failed is None:
            clean = outs
            break
        assert "exceeded the limit max_rtt" in failed and stall > DEFAULT_MAX_RTT, failed
    assert clean is not None, "three loopback runs in a row tripped the latency limit"
    assert clean[-1]["latency_trips"] == 0
    for o in clean:
        # latency <= rtt + sample_age of the same sample (one clock, ns ints): equal once the
        # sample reflects a command, smaller while it still echoes the arm
        assert 0.0 < o["latency"] <= o["rtt"] + o["sample_age"] + 1e-8
    last = clean[-1]  # a steady link: the sample reflects a recent command
    assert last["latency"] == pytest.approx(last["rtt"] + last["sample_age"], abs=1e-8)


def test_a_bad_limit_is_named():
    with pytest.raises(ValueError, match=r"max_rtt = 0.0 s is outside the allowed range"):
        LinkConfig(max_rtt=0.0)
    with pytest.raises(ValueError, match=r"max_late_steps = -1 is outside"):
        LinkConfig(max_late_steps=-1)


# ------------------------------------------------------------------ verdict

def extra_rows(latencies, t0=0.0):
    """A plant_extra array as the master records it (time, rtt, sample_age)."""
    rows = [(t0 + k * H, v, 0.0) for k, v in enumerate([0.0, *latencies])]
    return np.array(rows, dtype=[("time", "f8"), ("rtt", "f8"), ("sample_age", "f8")])


def test_verdict_fails_beyond_max_late_steps_consecutive_steps_over_the_limit():
    # the stub's own rule: up to max_late_steps consecutive late steps are tolerated, the
    # next one trips the link (rigs/hil/link.py), so the verdict fails exactly there too
    lim = dict(max_rtt=5e-3, max_late_steps=3)
    ok, lines = link_verdict(extra_rows([1e-3, 6e-3, 6e-3, 6e-3, 1e-3, 6e-3]), lim)
    assert ok and lines[0] == "HIL link verdict: PASS"  # runs of 3 and 1: tolerated
    ok, lines = link_verdict(extra_rows([1e-3, 6e-3, 6e-3, 6e-3, 6e-3, 1e-3]), lim)
    assert not ok and lines[0].startswith("HIL link verdict: FAIL")  # a run of 4 > 3
    assert any("from t = 0.005 s" in x for x in lines)  # where the 4th late step was
    ok, _ = link_verdict(extra_rows([1e-3]), lim, error="... exceeded the limit max_rtt = 5 ms")
    assert not ok  # the stub's trip (its step is never recorded) fails the run too
    ok, lines = link_verdict(extra_rows([1e-3]), lim, error="LinkError: sample_age = 0.2 s "
                             "exceeds max_sample_age = 0.1 s")
    assert not ok and lines[0] == "HIL link verdict: FAIL (the link failed)"  # a dead link
    ok, _ = link_verdict(extra_rows([1e-3]), lim, error="[controller] ERROR ...")
    assert ok  # a controller failure is not the link's
    with pytest.raises(ValueError, match=r"max_rtt = 0.0 s must be a finite positive"):
        link_verdict(extra_rows([1e-3]), dict(max_rtt=0.0))


def test_master_run_through_a_delay_fails_its_verdict(built_fmus):
    from rigs.cosim.master import cosimulate
    from rigs.plan.scenarios import fmu_parameters, paper_scenario

    sc = paper_scenario("literal", t_end=0.5)
    pe, ps, pl, pu = wire.free_udp_ports(4)
    procs = {}
    try:
        procs["emulator"] = spawn_emulator(pe, pu, "--watchdog", "1.0", duration=30)
        procs["proxy"] = spawn_proxy(pl, ps, pu, pe, "--delay", 0.06, duration=30)
        # the shipped stub (C shim): the trip is an fmi2Error and the master keeps the rows
        res = cosimulate(built_fmus["hil_stub"], built_fmus["controller"], t_end=sc.t_end,
                         h=sc.h, realtime=True,
                         plant_params=dict(endpoint_port=pl, local_port=ps),
                         controller_params=fmu_parameters(sc)[1])
    finally:
        for name in ("proxy", "emulator"):
            if name in procs:
                stop_process(procs[name])
    assert res.failed == "plant" and "exceeded the limit max_rtt" in res.error
    assert "status 3" in res.error  # fmi2Error (0 OK, 1 Warning, 2 Discard, 3 Error)
    # rows up to the trip: the arm state plus the max_late_steps steps over the limit, and
    # the first steps while they were under it (each waits one recv_timeout, 3 ms, for the
    # robot's tick, so the latency grows by about 3 ms a step until it passes max_rtt)
    n_under = math.ceil(DEFAULT_MAX_RTT / LinkConfig().recv_timeout)
    assert DEFAULT_MAX_LATE_STEPS + 1 <= len(res.data) <= DEFAULT_MAX_LATE_STEPS + 2 + n_under
    assert len(res.data) == len(res.plant_extra)
    ok, lines = link_verdict(res.plant_extra, error=res.error)
    assert not ok and "tripped the latency limit" in " ".join(lines)

