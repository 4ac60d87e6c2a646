"""HIL stub FMU (plant_fmu/golfrig_hil_stub.py) built with pythonfmu and run through fmpy
against the real emulator process (and the fault proxy) on 127.0.0.1.

Every socket has a timeout, every loop a count, every process is stopped in a ``finally``.
Timing is never asserted; where the real-time link makes results depend on scheduling, the
test checks exact invariants (an output row is bit-identical to the emulator's log row with
the same sequence number) and bounds the rest with a stated reason.
"""

from __future__ import annotations

import csv
import math
import socket
import threading
import time
from contextlib import contextmanager

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

import build_fmus
from fmu_src.model.dynamics import saturate
from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.params import plant_params, plant_setup
from fmu_src.model.signals import PLANT_INPUTS, PLANT_OUTPUTS
from rigs.hil import wire
from rigs.hil.emulator import read_log, spawn_emulator
from rigs.hil.faults import spawn_proxy
from rigs.hil.link import HEALTH_OUTPUTS, STUB_PARAMETERS
from rigs.hil.procs import stop_process

H = 1e-3
STATE = ("theta1", "theta2", "dtheta1", "dtheta2")
REALS = [s.name for s in PLANT_OUTPUTS if s.type == "Real"] + ["sample_age", "rtt", "latency"]
INTS = ["seq", "frames_lost", "deadline_overruns", "frames_rejected", "latency_trips"]
BOOLS = ["saturated", "link_ok", "safe_state"]
PARAM_TYPES = {v.name: v.type for v in STUB_PARAMETERS}


@pytest.fixture(scope="module")
def stub_fmu(tmp_path_factory):
    """The stub built by :func:`build_fmus.build_stub` (plain pythonfmu)."""
    return build_fmus.build_stub(tmp_path_factory.mktemp("stub"))


class Hil:
    """A stub instance plus its emulator (and proxy) processes."""

    def __init__(self, slave, vr, log):
        self.slave, self.vr, self.log = slave, vr, log
        self.summaries = {}
        self.k = 0

    def step(self, tau1=3.0, tau2=0.3):
        """One doStep at t_k = k*h with inputs (tau1, tau2) [N.m]; returns the outputs."""
        s, vr = self.slave, self.vr
        s.setReal([vr["tau1"], vr["tau2"]], [tau1, tau2])
        s.doStep(self.k * H, H)
        self.k += 1
        return self.outputs()

    def outputs(self):
        s, vr = self.slave, self.vr
        out = dict(zip(REALS, s.getReal([vr[n] for n in REALS])))
        out.update(zip(INTS, s.getInteger([vr[n] for n in INTS])))
        out.update(zip(BOOLS, s.getBoolean([vr[n] for n in BOOLS])))
        return out

    def messages(self):
        return " | ".join(m for _, m in self.log)


def configure(slave, vr, params):
    for name, value in params.items():
        kind = PARAM_TYPES[name]
        if kind == "Integer":
            slave.setInteger([vr[name]], [value])
        elif kind == "Real":
            slave.setReal([vr[name]], [value])
        else:
            slave.setString([vr[name]], [str(value)])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()


@contextmanager
def hil(fmu_slave, stub_fmu, *emu_args, proxy=None, emu_log=None, **params):
    """Emulator (+ proxy) processes and an initialised stub talking to them."""
    pe, ps, pl, pu = wire.free_udp_ports(4)
    procs = {}
    try:
        extra = ("--log", emu_log) if emu_log else ()
        if proxy is None:
            procs["emulator"] = spawn_emulator(pe, ps, *extra, *emu_args, duration=30)
            endpoint = pe
        else:
            procs["emulator"] = spawn_emulator(pe, pu, *extra, *emu_args, duration=30)
            procs["proxy"] = spawn_proxy(pl, ps, pu, pe, *proxy, duration=30)
            endpoint = pl
        log = []
        slave, vr = fmu_slave(stub_fmu, log)
        configure(slave, vr, dict(endpoint_port=endpoint, local_port=ps, **params))
        h = Hil(slave, vr, log)
        h.procs = procs
        yield h
        try:
            slave.terminate()  # disarm before the processes go (their summaries count it)
        except FMICallException:
            pass  # an instance in the error state: FMI 2.0 allows no fmi2Terminate there
        time.sleep(0.01)
    finally:
        for name in ("proxy", "emulator"):
            if name in procs:
                h_sum = stop_process(procs[name])
                if "h" in locals():
                    h.summaries[name] = h_sum


def log_rows_by_seq(path):
    """The emulator log, and row index by frame sequence number."""
    c = read_log(path)
    return c, {int(s): i for i, s in enumerate(c["seq"])}


def driven(c):
    """Log row indices before the safe state (after the stub's disarm the brakes act)."""
    return [i for i, st in enumerate(c["status"]) if not int(st) & wire.ST_SAFE]


NAMES = STATE + ("tau_st", "v_head", "v_head_x", "tau1_applied", "tau2_applied")


def matches_log_row(out, c, i):
    """The stub's output equals emulator log row ``i`` bit for bit (raw f64 on the wire)."""
    return all(out[n] == c[n][i] for n in NAMES) and out["saturated"] == bool(c["saturated"][i])


def robot_step(out, c, row):
    """Robot step of an output: from the log, or 0 for a holding-phase frame."""
    return int(c["step"][row[out["seq"]]]) if out["seq"] in row else 0


def is_real_state(out, c, row, first):
    """``out`` is a state the robot sent: a logged row, or a frame of the holding phase
    before the run started (not in the run log; frozen at the start state ``first``)."""
    if out["seq"] not in row:
        return all(out[n] == first[n] for n in NAMES)
    return matches_log_row(out, c, row[out["seq"]])


# ------------------------------------------------------------------ interface

def test_interface_is_the_plants_plus_health(built_fmus, stub_fmu):
    plant = read_model_description(str(built_fmus["plant"]))
    stub = read_model_description(str(stub_fmu))

    def sig(md, causality):
        return [(v.name, v.type, v.description.split(" [")[0]) for v in md.modelVariables
                if v.causality == causality]

    # same names, types and descriptions, in the same order (swap without other changes)
    assert sig(stub, "input") == sig(plant, "input")
    assert [n for n, *_ in sig(stub, "input")] == [s.name for s in PLANT_INPUTS]
    health = [v.name for v in HEALTH_OUTPUTS]
    assert [x for x in sig(stub, "output") if x[0] not in health] == sig(plant, "output")
    assert [n for n, *_ in sig(stub, "output")] == [s.name for s in PLANT_OUTPUTS] + health
    cs = stub.coSimulation
    assert (cs.modelIdentifier, cs.canGetAndSetFMUstate,
            cs.canHandleVariableCommunicationStepSize,
            cs.canBeInstantiatedOnlyOncePerProcess) == ("GolfrigHilStub", False, False, True)


# ------------------------------------------------------------------ live link

def test_open_loop_matches_rk4_under_the_delayed_commands(fmu_slave, stub_fmu, tmp_path):
    log = tmp_path / "emu.csv"
    n = 400

    def torque(k):  # smooth, inside the limits: |dtau1/dt| <= 20*2*pi/0.4 = 314 N.m/s
        t = k * H
        return 20.0 * math.sin(2 * math.pi * t / 0.4), 2.0 * math.sin(2 * math.pi * t / 0.3)

    # max_rtt = 1 s: this test is about the states and torques, not the latency limit
    with hil(fmu_slave, stub_fmu, "--watchdog", "1.0", emu_log=log, max_rtt=1.0) as h:
        first = h.outputs()
        outs = [h.step(*torque(k)) for k in range(n)]
    setup, p = plant_setup(), plant_params()
    assert tuple(first[s] for s in STATE) == (setup.theta1_0, setup.theta2_0,
                                               setup.dtheta1_0, setup.dtheta2_0)
    c, row = log_rows_by_seq(log)
    # 1. every output is a state the emulator sent, bit for bit, at robot step >= k+1
    for k, out in enumerate(outs):
        assert is_real_state(out, c, row, first), k
        # on time <=> the robot reached step k+1 (a late emulator tick is a miss, not an error)
        assert (robot_step(out, c, row) >= k + 1) == out["link_ok"], k
    # 2. the torques the emulator applied are the stub's inputs, in order, saturated
    cmds = [saturate(*torque(k), p)[:2] for k in range(n)]
    run = driven(c)
    applied = [(c["tau1_applied"][i], c["tau2_applied"][i]) for i in run]
    idx = [cmds.index(a) for a in applied]
    assert idx == sorted(idx) and len(run) >= n
    # 3. the stub's outputs are rk4 under its own inputs with the delays that happened: the
    #    command in force at robot step m is input idx[m] (one period late when the loop
    #    keeps up, more when the machine is busy; the emulator logs which one)
    m = substeps(H, setup.h_int_max)
    x = {0: (setup.theta1_0, setup.theta2_0, setup.dtheta1_0, setup.dtheta2_0)}
    seen = [-1] + [robot_step(o, c, row) for o in outs]  # robot step known before input k
    for i, k in zip(run, idx):
        step = int(c["step"][i])
        x[step + 1] = rk4(x[step], *cmds[k], p, H, m)
        # causality: input k was sent after the stub saw robot step seen[k]; it can act
        # from the next tick on, never earlier
        assert step >= seen[k] + 1, (step, k)
    for out in outs:
        step = robot_step(out, c, row)
        # same function, same floats, same order: identical to the last bit
        assert tuple(out[s] for s in STATE) == x[step]


def test_emulator_log_replays_through_the_stub(fmu_slave, stub_fmu, tmp_path):
    log = tmp_path / "emu.csv"
    with hil(fmu_slave, stub_fmu, emu_log=log) as h:
        for k in range(120):
            h.step(10.0 * math.sin(k * 0.05), 1.0)
    c = read_log(log)
    slave, vr = fmu_slave(stub_fmu)
    configure(slave, vr, dict(replay_file=str(log)))
    rep = Hil(slave, vr, [])
    first = rep.outputs()
    assert all(first[s] == c[s][0] for s in STATE)  # the first recorded state, exactly
    for k in range(len(c["time"]) - 1):
        out = rep.step(99.0, 9.0)  # commands are ignored in replay
        for s in STATE + ("tau1_applied", "v_head"):
            # grid times k*h vs the file's repr'd k*h differ by round-off only
            assert out[s] == pytest.approx(c[s][k + 1], rel=1e-9, abs=1e-12), (k, s)
    with pytest.raises(FMICallException):  # past the end of the recording
        rep.step()


@pytest.mark.parametrize("policy", [0, 1, 2])
def test_packet_loss_is_counted_and_the_on_timeout_policy_applied(fmu_slave, stub_fmu,
                                                                   tmp_path, policy):
    log = tmp_path / "emu.csv"
    # 90 % loss on the robot -> stub direction only: every command arrives, so the log
    # shows exactly what the stub sent; frames arrive every ~10 ms on average, so a
    # recv_timeout of 1.5 ms makes misses certain whatever the machine's load
    proxy = ("--loss", 0.9, "--direction", "to_client", "--seed", 5)
    failed = None
    with hil(fmu_slave, stub_fmu, "--watchdog", "1.0", proxy=proxy, emu_log=log,
             on_timeout=policy, max_misses=2, recv_timeout=1.5e-3, max_sample_age=1.0,
             max_rtt=10.0) as h:  # 90 % loss is far beyond the latency limit: not tested here
        first = h.outputs()
        outs = []
        for _ in range(400):
            try:
                outs.append(h.step(3.0, 0.3))
            except FMICallException:
                failed = h.k
                break
        health = h.outputs()
    dropped = h.summaries["proxy"]["to_client"]["dropped"]
    c, row = log_rows_by_seq(log)
    # zero-torque *commands* (one may act over several ticks)
    zeros = len({c["cmd_seq"][i] for i in driven(c) if c["tau1_applied"][i] == 0.0})
    # the stub can only miss frames the proxy dropped (no other loss on loopback)
    assert health["frames_lost"] <= dropped and health["deadline_overruns"] >= 1
    assert all(is_real_state(o, c, row, first) for o in outs)  # held samples are real ones
    if policy == 0:  # hold: the controller's commands keep going out unchanged
        assert failed is None and zeros == 0 and health["frames_lost"] >= 1
        assert sum(not o["link_ok"] for o in outs) == health["deadline_overruns"]
    elif policy == 1:  # zero torque after each miss until the link is on time again
        assert failed is None and zeros >= 1
        assert zeros <= health["deadline_overruns"]
    else:  # error after max_misses = 2 consecutive misses, with the reason logged
        assert failed is not None and "max_misses = 2" in h.messages()
        assert health["deadline_overruns"] >= 2 and not health["link_ok"]


def test_faulty_link_still_yields_only_real_states(fmu_slave, stub_fmu, tmp_path):
    log = tmp_path / "emu.csv"
    proxy = ("--loss", 0.05, "--corrupt", 0.05, "--duplicate", 0.05, "--reorder", 0.05,
             "--seed", 11)
    # max_rtt = 1 s: this test is about frame validation, not the latency limit
    with hil(fmu_slave, stub_fmu, "--watchdog", "1.0", proxy=proxy, emu_log=log,
             max_rtt=1.0) as h:
        first = h.outputs()
        outs = [h.step(5.0 * math.sin(k * 0.01), 0.5) for k in range(300)]
    c, row = log_rows_by_seq(log)
    last = outs[-1]
    # corrupted, duplicated and overtaken frames are rejected, never returned
    assert last["frames_rejected"] >= 1 and last["frames_lost"] >= 1
    assert all(is_real_state(o, c, row, first) for o in outs)
    seqs = [o["seq"] for o in outs]
    assert seqs == sorted(seqs)  # never goes back in time
    emu = h.summaries["emulator"]
    assert emu["rejected"]["bad_crc"] + emu["rejected"]["bad_magic"] + \
        emu["rejected"]["bad_length"] + emu["rejected"]["bad_version"] + \
        emu["rejected"]["bad_type"] + emu["rejected"]["bad_value"] >= 1


def test_dead_link_fails_the_step_with_a_clear_reason(fmu_slave, stub_fmu):
    with hil(fmu_slave, stub_fmu, max_sample_age=0.02) as h:
        for _ in range(30):
            h.step()
        stop_process(h.procs["emulator"])
        failed = None
        for k in range(200):  # recv_timeout 3 ms per step: max_sample_age passes in ~7
            try:
                h.step()
            except FMICallException:
                failed = k
                break
    assert failed is not None and "exceeds max_sample_age = 0.02" in h.messages()


def test_watchdog_trip_surfaces_as_safe_state(fmu_slave, stub_fmu):
    with hil(fmu_slave, stub_fmu, "--watchdog", "0.02") as h:
        for _ in range(30):
            h.step()
        time.sleep(0.2)  # the controller stalls: 10x the robot's watchdog
        with pytest.raises(FMICallException):
            h.step()
        out = h.outputs()
    assert out["safe_state"] and "safe state (watchdog tripped" in h.messages()
    trips = [e for e in h.summaries["emulator"]["events"] if e["event"] == "watchdog"]
    assert len(trips) == 1


def test_no_robot_fails_initialisation_boundedly(fmu_slave, stub_fmu):
    (port,) = wire.free_udp_ports(1)
    log = []
    slave, vr = fmu_slave(stub_fmu, log)
    t0 = time.monotonic()
    configure(slave, vr, dict(endpoint_port=port, local_port=wire.free_udp_ports(1)[0],
                              arm_timeout=0.1))
    assert time.monotonic() - t0 < 5.0  # bounded by arm_timeout (0.1 s), not a hang
    with pytest.raises(FMICallException):
        slave.doStep(0.0, H)
    assert "no robot acknowledged the arm frame" in " ".join(m for _, m in log)


# ------------------------------------------------------------------ a hand-made robot

def test_malformed_and_foreign_frames_toward_the_stub_are_rejected(fmu_slave, stub_fmu):
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    robot.settimeout(0.2)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    (local,) = wire.free_udp_ports(1)
    stub = ("127.0.0.1", local)
    sent, errors = [], []
    bad_per_reply = 8
    finished = threading.Event()

    def serve():
        seq, arm_seq = 100, 0
        try:
            for _ in range(100):  # arm (maybe re-sent) + 5 commands, bounded
                try:
                    f = wire.decode(robot.recvfrom(4096)[0])
                except socket.timeout:
                    if finished.is_set():
                        return
                    continue
                if f.type == wire.ARM and f.payload.arm:
                    arm_seq = f.seq
                    status = wire.ST_ARMED | wire.ST_HOLDING
                elif f.type == wire.COMMAND:
                    status = wire.ST_ARMED
                else:
                    return
                step = len(sent)
                tau2 = f.payload.tau2 if f.type == wire.COMMAND else 0.0
                st = wire.State(0.1 * step, -0.2, 1.5, tau2,
                                0.0, 1.0, 2.0, 3.0, 4.0, step, arm_seq, status, 0)
                good = wire.encode_state(seq + 2, time.monotonic_ns(), f.t_send, st)
                flip = bytearray(good)
                flip[33] ^= 0x80
                robot.sendto(good, stub)
                for junk in (b"GRIG", b"XXXX" + good[4:], good[:4] + b"\x09" + good[5:],
                             bytes(flip), good[:-5], good,  # ..., duplicate
                             wire.encode_state(seq - 50, 0, 0, st)):  # stale
                    robot.sendto(junk, stub)
                stranger.sendto(good, stub)  # right bytes, wrong peer
                sent.append(st)
                seq += 2
        except Exception as exc:  # reported to the test thread
            errors.append(exc)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        log = []
        slave, vr = fmu_slave(stub_fmu, log)
        configure(slave, vr, dict(endpoint_port=robot.getsockname()[1], local_port=local,
                                  recv_timeout=0.5))
        h = Hil(slave, vr, log)
        try:
            outs = [h.step(0.0, 0.25 * k) for k in range(5)]
        except FMICallException:
            raise AssertionError(h.messages()) from None
    finally:
        finished.set()
        th.join(timeout=5.0)
        robot.close()
        stranger.close()
    assert not errors
    for k, out in enumerate(outs):
        st = sent[k + 1]
        assert out["theta1"] == st.theta1 and out["dtheta2"] == st.dtheta2 == 0.25 * k
        assert out["link_ok"]
    # 8 bad frames follow each of the 6 good ones; those after the last one may be unread
    assert bad_per_reply * 5 <= outs[-1]["frames_rejected"] <= bad_per_reply * 6


# ------------------------------------------------------------------ FMI-level guards

def replay_stub(fmu_slave, stub_fmu, tmp_path, rows=50, dt=2e-3):
    path = tmp_path / "rec.csv"
    p, setup = plant_params(), plant_setup()
    x = (setup.theta1_0, setup.theta2_0, 1.0, -2.0)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", *STATE, "saturated"])
        for k in range(rows):
            w.writerow([k * dt, *x, k % 2])
            x = rk4(x, 1.0, 0.1, p, dt, 8)
    log = []
    slave, vr = fmu_slave(stub_fmu, log)
    configure(slave, vr, dict(replay_file=str(path)))
    return Hil(slave, vr, log), path


def test_replay_interpolates_a_coarser_recording(fmu_slave, stub_fmu, tmp_path):
    h, path = replay_stub(fmu_slave, stub_fmu, tmp_path)
    with open(path, newline="") as fh:
        rec = [list(map(float, r)) for r in list(csv.reader(fh))[1:]]
    for k in range(1, 60):
        out = h.step()
        a, b = rec[(k - 1) // 2], rec[(k + 1) // 2]
        want = [0.5 * (u + v) for u, v in zip(a[1:5], b[1:5])] if k % 2 else rec[k // 2][1:5]
        # linear interpolation at the midpoint of the 2 ms rows; round-off of k*h only
        assert [out[s] for s in STATE] == pytest.approx(want, rel=1e-9, abs=1e-12), k
        assert out["saturated"] == bool(rec[(k - k % 2) // 2][5])  # a flag is held


def test_bad_inputs_and_step_sizes_are_refused(fmu_slave, stub_fmu, tmp_path):
    h, _ = replay_stub(fmu_slave, stub_fmu, tmp_path)
    h.step()
    with pytest.raises(FMICallException):
        h.step(math.nan, 0.0)
    assert "input tau1 = nan" in h.messages()
    with pytest.raises(FMICallException):
        h.slave.doStep(h.k * H, 2 * H)
    assert "must equal period = 0.001" in h.messages()
    h.step()  # valid inputs and step: the instance carries on


def test_fmu_state_rollback_is_refused(fmu_slave, stub_fmu, tmp_path):
    h, _ = replay_stub(fmu_slave, stub_fmu, tmp_path)
    h.step()
    state = h.slave.getFMUstate()
    h.step()
    h.slave.setFMUstate(state)
    with pytest.raises(FMICallException):
        h.step()
    assert "cannot roll back the robot" in h.messages()
