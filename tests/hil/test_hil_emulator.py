"""Robot emulator (rigs/hil/emulator.py) as a real process, driven by a raw UDP test peer on
127.0.0.1; and the real-time Pacer (rigs/cosim/realtime.py).

Timing is never asserted as a speed; where the watchdog needs a time it is a lower bound that
follows from causality plus a generous upper bound (the machine is shared), and the tests
check the ORDER of events and the status bits first.
"""

import argparse
import math
import socket
import time

import pytest

from fmu_src.model.dynamics import saturate
from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.params import plant_params, plant_setup
from rigs.cli.hw_emulator import register_cli
from rigs.cosim.realtime import Pacer
from rigs.hil import wire
from rigs.hil.emulator import EmulatorConfig, read_log, spawn_emulator
from rigs.hil.procs import stop_process

MAX_FRAMES = 20000  # bound on every receive loop (20 s of state frames)


class Peer:
    """The test's side of the link: a raw socket bound to the emulator's configured peer."""

    def __init__(self, port, emu_port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(1.0)
        self.emu = ("127.0.0.1", emu_port)
        self.seq = 0

    def send(self, data):
        self.sock.sendto(data, self.emu)

    def next_seq(self):
        self.seq += 1
        return self.seq

    def command(self, tau1, tau2):
        self.send(wire.encode_command(self.next_seq(), time.monotonic_ns(), 0, tau1, tau2))
        return self.seq

    def arm(self, arm=True):
        self.send(wire.encode_arm(self.next_seq(), time.monotonic_ns(), 0, arm))
        return self.seq

    def state(self):
        """Next state frame (decoded), or raise socket.timeout after 1 s."""
        data, _ = self.sock.recvfrom(4096)
        return wire.decode(data)

    def until(self, cond, n=MAX_FRAMES):
        """Frames up to and including the first whose state satisfies ``cond``."""
        seen = []
        for _ in range(n):
            f = self.state()
            seen.append(f)
            if cond(f.payload):
                return seen
        raise AssertionError(f"condition not met within {n} frames")

    def flush(self):
        self.sock.settimeout(0.0)
        try:
            for _ in range(MAX_FRAMES):
                self.sock.recvfrom(4096)
        except BlockingIOError:
            pass
        finally:
            self.sock.settimeout(1.0)

    def close(self):
        self.sock.close()


@pytest.fixture
def link(request, tmp_path):
    """(emulator process, Peer, log path); extra emulator args via indirect parametrize."""
    args = getattr(request, "param", ())
    pe, pp = wire.free_udp_ports(2)
    log = tmp_path / "emu.csv"
    proc = spawn_emulator(pe, pp, "--log", log, *args, duration=30)
    peer = Peer(pp, pe)
    try:
        yield proc, peer, log
    finally:
        peer.close()
        stop_process(proc)


def running(st):
    return st.status & wire.ST_ARMED and not st.status & (wire.ST_HOLDING | wire.ST_SAFE)


def test_starts_disarmed_then_arm_holds_the_start_state(link):
    proc, peer, _ = link
    st = peer.state().payload
    assert st.status & wire.ST_SAFE and not st.status & wire.ST_ARMED  # starts disarmed
    peer.command(50.0, 5.0)  # commands while disarmed are ignored
    arm_seq = peer.arm()
    frames = peer.until(lambda s: s.arm_seq == arm_seq)
    assert all(f.flags & wire.FLAG_EMULATED for f in frames)
    setup = plant_setup()
    held = [peer.state().payload for _ in range(20)]
    for s in held:  # holding: frozen at the address posture with the dtheta1_0 push, no torque
        assert s.status & wire.ST_HOLDING and s.status & wire.ST_ARMED
        assert (s.theta1, s.theta2, s.dtheta1, s.dtheta2) == (
            setup.theta1_0, setup.theta2_0, setup.dtheta1_0, setup.dtheta2_0)
        assert (s.step, s.tau1_applied, s.tau2_applied) == (0, 0.0, 0.0)
    assert proc.poll() is None


def test_first_command_starts_the_run_and_limits_are_enforced(link):
    _, peer, _ = link
    arm_seq = peer.arm()
    peer.until(lambda s: s.arm_seq == arm_seq)
    peer.command(500.0, -50.0)
    frames = peer.until(running)
    s = frames[-1].payload
    p = plant_params()
    # the emulator saturates with the plant's own limits, exactly
    assert (s.tau1_applied, s.tau2_applied) == (p.tau1_max, -p.tau2_max)
    assert s.status & wire.ST_SATURATED and s.step == 0


def test_watchdog_engages_latches_and_rearm_resets(link):
    proc, peer, _ = link
    watchdog = 0.05  # the emulator's default --watchdog [s]
    arm_seq = peer.arm()
    peer.until(lambda s: s.arm_seq == arm_seq)
    pacer = Pacer(1e-3)
    pacer.start()
    for k in range(1, 101):  # 0.1 s of commands at 1 kHz
        pacer.wait_until(k)
        peer.command(2.0, 0.5)
    t_last = time.monotonic()
    frames = peer.until(lambda s: s.status & wire.ST_SAFE)
    t_safe = time.monotonic()
    trip = frames[-1].payload
    # order of events: running frames, then the first safe frame, flagged as a watchdog trip
    assert all(not f.payload.status & wire.ST_SAFE for f in frames[:-1])
    assert trip.status & wire.ST_WATCHDOG and not trip.status & wire.ST_HOLDING
    # causality: the emulator cannot trip earlier than `watchdog` after our last send.
    # Upper bound 10x + 0.1 s: shared 2-core machine (scheduling delays), not a spec value
    assert watchdog <= t_safe - t_last <= 10 * watchdog + 0.1
    p = plant_params()
    d1, d2 = 20.0, 2.0  # the emulator's default --brake-damping [N.m.s/rad]
    for _ in range(30):
        peer.command(50.0, 5.0)  # commands do not leave the safe state
    for _ in range(60):
        s = peer.state().payload
        assert s.status & wire.ST_SAFE and s.status & wire.ST_WATCHDOG  # latched
        # brakes: motor torque = saturate(-D dq) of the same tick, bit for bit
        assert (s.tau1_applied, s.tau2_applied) == saturate(-d1 * s.dtheta1, -d2 * s.dtheta2,
                                                            p)[:2]
    arm2 = peer.arm()
    s = peer.until(lambda s: s.arm_seq == arm2)[-1].payload
    setup = plant_setup()
    assert not s.status & (wire.ST_SAFE | wire.ST_WATCHDOG) and s.status & wire.ST_HOLDING
    assert (s.theta1, s.dtheta1, s.step) == (setup.theta1_0, setup.dtheta1_0, 0)
    summary = stop_process(proc)
    trips = [e for e in summary["events"] if e["event"] == "watchdog"]
    assert len(trips) == 1
    # the emulator's own measurement: over the timeout, by less than the generous bound
    assert watchdog < trips[0]["latency_s"] <= 10 * watchdog + 0.1


@pytest.mark.parametrize("link", [("--watchdog", "2.0")], indirect=True)
def test_malformed_frames_are_counted_and_dropped_and_the_link_survives(link):
    proc, peer, _ = link
    arm_seq = peer.arm()
    peer.until(lambda s: s.arm_seq == arm_seq)
    peer.command(1.0, 0.0)
    good = wire.encode_command(peer.next_seq(), 1, 0, 3.0, 0.25)
    stale = wire.encode_command(peer.seq - 5, 1, 0, 9.0, 9.0)
    flip = bytearray(good)
    flip[35] ^= 0x01
    bad = {
        "bad_magic": b"XXXX" + good[4:],
        "bad_version": good[:4] + b"\x07" + good[5:],
        "bad_length": good[:-3],
        "bad_crc": bytes(flip),
        "stale": stale,
    }
    for data in bad.values():
        peer.send(data)
    peer.send(good)
    peer.send(good)  # duplicate
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        stranger.bind(("127.0.0.1", 0))
        stranger.sendto(wire.encode_command(peer.seq + 1, 1, 0, 99.0, 9.0), peer.emu)
    finally:
        stranger.close()
    s = peer.until(lambda s: s.rejected >= len(bad) + 2)[-1].payload
    assert proc.poll() is None  # still running
    assert (s.tau1_applied, s.tau2_applied) == (3.0, 0.25)  # only the good command acted
    after = peer.command(-2.0, 0.5)  # and the link still accepts new commands
    s = peer.until(lambda s: s.tau1_applied == -2.0)[-1].payload
    assert running(s) and after == peer.seq
    summary = stop_process(proc)
    expected = dict.fromkeys(wire.Receiver.REASONS, 0)
    expected.update(dict.fromkeys(bad, 1), duplicate=1, wrong_peer=1)
    assert summary["rejected"] == expected


@pytest.mark.parametrize("link", [("--watchdog", "2.0")], indirect=True)
def test_log_is_rk4_under_the_applied_torques(link):
    proc, peer, log = link
    arm_seq = peer.arm()
    peer.until(lambda s: s.arm_seq == arm_seq)
    pacer = Pacer(1e-3)
    pacer.start()
    sent = {}
    for k in range(1, 301):
        pacer.wait_until(k)
        t = k * 1e-3
        tau = (80.0 * math.sin(6.0 * t), 12.0 * math.cos(9.0 * t))  # clips both limits
        sent[peer.command(*tau)] = tau
    stop_process(proc)
    c = read_log(log)
    p, setup = plant_params(), plant_setup()
    n = substeps(1e-3, setup.h_int_max)
    rows = len(c["step"])
    assert rows >= 250  # one row per tick of the 0.3 s run (generous: missed ticks catch up)
    assert (c["theta1"][0], c["dtheta1"][0]) == (setup.theta1_0, setup.dtheta1_0)
    for i in range(rows - 1):
        x = tuple(c[k][i] for k in ("theta1", "theta2", "dtheta1", "dtheta2"))
        tau1, tau2 = c["tau1_applied"][i], c["tau2_applied"][i]
        assert not int(c["status"][i]) & wire.ST_SAFE  # 2 s watchdog margin: no trip
        # the applied torque is the saturated command the row names, exactly
        assert (tau1, tau2) == saturate(*sent[int(c["cmd_seq"][i])], p)[:2]
        nxt = rk4(x, tau1, tau2, p, 1e-3, n)
        # same function, same floats, CSV written with repr: bit-identical
        assert nxt == tuple(c[k][i + 1] for k in ("theta1", "theta2", "dtheta1", "dtheta2"))
        assert c["step"][i + 1] == c["step"][i] + 1
    # commands are applied in the order sent (each row's command is the newest received)
    seqs = [int(s) for s in c["cmd_seq"]]
    assert seqs == sorted(seqs)


def test_emulator_config_and_cli_validation():
    with pytest.raises(ValueError, match="watchdog = 0.0"):
        EmulatorConfig(watchdog=0.0)
    with pytest.raises(ValueError, match="port = 0"):
        EmulatorConfig(port=0)
    ap = argparse.ArgumentParser()
    register_cli(ap.add_subparsers())
    args = ap.parse_args(["hw-emulator", "--port", "47010", "--peer", "127.0.0.1:47011",
                          "--brake-damping", "5", "1", "--param", "m2=0.5"])
    assert args.func.__name__ == "run_cli" and args.brake_damping == [5.0, 1.0]
    assert args.bind == "127.0.0.1"  # loopback unless told otherwise
    assert args.func(ap.parse_args(["hw-emulator", "--param", "nope=1"])) == 2


# ------------------------------------------------------------------ Pacer

def test_pacer_deadlines_are_counted_on_the_grid():
    pacer = Pacer(1e-3)
    pacer.start(t0_ns=1000)
    # t_k = t0 + k*h in integer ns: no accumulation, exact for any k
    assert [pacer.deadline_ns(k) for k in (0, 1, 7, 10**6)] == [1000, 1001000, 7001000,
                                                                10**12 + 1000]


def test_pacer_never_returns_before_the_deadline_and_counts_misses():
    pacer = Pacer(2e-3, spin=2e-4)
    t0 = pacer.start()
    for k in range(1, 21):
        late = pacer.wait_until(k)
        # the wait ends on or after the deadline (monotonic clock), lateness >= 0
        assert time.monotonic_ns() >= t0 + k * 2_000_000 and late >= 0.0
    missed = pacer.missed  # a shared machine may preempt us: whatever it was, it is counted
    time.sleep(0.01)  # overrun: the next 4 deadlines have passed already
    for k in range(21, 25):
        pacer.wait_until(k)
    assert pacer.missed == missed + 4
    s = pacer.stats()
    assert s["steps"] == 24 and s["missed"] == missed + 4
    assert 0.0 <= s["median"] <= s["p99"] <= s["max"]
    # the overrun steps were 2..8 ms late: the max lateness shows it
    assert s["max"] >= 0.002


def test_pacer_rejects_bad_periods():
    for bad in (0.0, -1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match="period"):
            Pacer(bad)
    with pytest.raises(ValueError, match="spin"):
        Pacer(1e-3, spin=2e-3)
