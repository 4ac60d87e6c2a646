"""A HIL link under attack (issue 27 item 4), with real UDP sockets on 127.0.0.1.

The robot is ``rigs.hil.emulator`` (a real process, ``--key``), the stub's side is
:class:`rigs.hil.link.HilLink` (``key_file``), and between them a man in the middle (a relay
thread of this test: ``stub <-> [a | relay | b] <-> robot``) forwards every datagram and, per
test, forges, garbles, truncates, replays, reorders or delays frames, or goes silent. Each
short swing (a few hundred steps of a small PD command) ends in a verdict: PASS when every
step returned a state, else FAIL with the LinkError's message. Only the clean link passes.
Timing limits are generous (the machine is shared) except where the test is about time.
"""

from __future__ import annotations

import select
import threading
import time

import pytest

from rigs.hil import wire
from rigs.hil.emulator import read_log, spawn_emulator
from rigs.hil.link import HilLink, LinkConfig, LinkError
from rigs.hil.procs import stop_process

KEY = b"golfrig-test-key-0123456789abcdef"
OTHER_KEY = b"an-attacker-guess-0123456789abcd"
STEPS = 300


class Relay:
    """The man in the middle: ``a`` faces the stub, ``b`` the robot. ``hook(direction,
    data, n)`` returns the datagrams to send on (default: ``[data]``); ``n`` counts the
    datagrams seen in that direction. ``silent`` stops all forwarding."""

    def __init__(self, stub_port: int, robot_port: int):
        self.a = wire.udp_socket("127.0.0.1", 0)
        self.b = wire.udp_socket("127.0.0.1", 0)
        self.stub = ("127.0.0.1", stub_port)
        self.robot = ("127.0.0.1", robot_port)
        self.hook = None
        self.silent = False
        self.seen = {"to_robot": [], "to_stub": []}
        self.later: list = []  # (release time ns, socket, address, data)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    @property
    def a_port(self):
        return self.a.getsockname()[1]

    @property
    def b_port(self):
        return self.b.getsockname()[1]

    def inject(self, direction: str, data: bytes, delay: float = 0.0):
        sock, dest = (self.b, self.robot) if direction == "to_robot" else (self.a, self.stub)
        self.later.append((time.monotonic_ns() + round(delay * 1e9), sock, dest, data))

    def _run(self):
        while not self.stop.is_set():
            now = time.monotonic_ns()
            for item in [x for x in self.later if x[0] <= now]:
                self.later.remove(item)
                try:
                    item[1].sendto(item[3], item[2])
                except OSError:
                    pass
            ready, _, _ = select.select([self.a, self.b], [], [], 2e-4)
            for sock in ready:
                try:
                    data, _ = sock.recvfrom(4096)
                except OSError:
                    continue
                direction = "to_robot" if sock is self.a else "to_stub"
                self.seen[direction].append(data)
                if self.silent:
                    continue
                out = [data] if self.hook is None else self.hook(
                    direction, data, len(self.seen[direction]))
                for d in out:
                    self.inject(direction, d)

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.a.close()
        self.b.close()


@pytest.fixture
def rig(tmp_path):
    """(relay, robot process, make_link(**cfg)); the key file is shared by both ends."""
    key_file = tmp_path / "link.key"
    key_file.write_bytes(KEY + b"\n")
    robot_port, stub_port = wire.free_udp_ports(2)
    relay = Relay(stub_port, robot_port)
    procs = []

    def start_robot(*args):
        procs.append(spawn_emulator(robot_port, relay.b_port, "--key", key_file,
                                    "--watchdog", 0.5, *args, duration=30))

    def make_link(**kw):
        cfg = dict(endpoint_port=relay.a_port, local_port=stub_port, key_file=str(key_file),
                   max_rtt=1.0, max_sample_age=1.0, recv_timeout=0.05, arm_timeout=5.0)
        cfg.update(kw)
        return HilLink(LinkConfig(**cfg))

    relay.thread.start()
    try:
        yield relay, start_robot, make_link, procs
    finally:
        relay.close()
        for p in procs:
            stop_process(p)


def swing(link: HilLink, steps: int = STEPS, during=None) -> tuple[str, str]:
    """A short swing through ``link``: PASS, or FAIL with the link's reason."""
    try:
        st = link.open()
        for j in range(1, steps + 1):
            if during is not None:
                during(j)
            st = link.exchange(-2.0 * st.dtheta1, -0.2 * st.dtheta2)
        return "PASS", ""
    except LinkError as e:
        return "FAIL", str(e)
    finally:
        link.close()


def _command(seq, key, tau=(1.0, 0.1)):
    return wire.encode_command(seq, time.monotonic_ns(), 0, *tau, key=key)


def test_clean_keyed_link_passes_and_frames_are_authenticated(rig):
    relay, start_robot, make_link, procs = rig
    start_robot()
    link = make_link()
    verdict, why = swing(link)
    assert verdict == "PASS", why
    assert link.auth == "hmac-sha256" and link.rx.hostile == 0
    data = relay.seen["to_stub"][-1]
    assert len(data) == wire.HEADER.size + wire.STATE_PAYLOAD.size + 4 + wire.TAG_SIZE
    wire.decode(data, KEY)  # authentic under the shared key ...
    with pytest.raises(wire.BadAuth):
        wire.decode(data)   # ... and refused by an end without it
    summary = stop_process(procs.pop())
    assert summary["auth"] == "hmac-sha256" and summary["hostile"] == 0


@pytest.mark.parametrize("attack", ["forged_command", "garbage", "truncated", "unkeyed",
                                    "replayed", "reordered"])
def test_hostile_frames_to_the_robot_fail_the_swing(rig, attack):
    relay, start_robot, make_link, procs = rig
    start_robot()
    held = {}

    def hook(direction, data, n):
        if direction != "to_robot" or n != 60:  # the 60th datagram (a command, mid-swing)
            return [data]
        if attack == "forged_command":
            return [data, _command(10**6, OTHER_KEY, (100.0, 10.0))]
        if attack == "garbage":
            return [data, b"\x00GRIG garbage" * 3]
        if attack == "truncated":
            return [data[:-7]]
        if attack == "unkeyed":
            return [data, _command(10**6, None, (100.0, 10.0))]
        if attack == "replayed":
            return [data, relay.seen["to_robot"][40]]  # an authentic command, 20 frames old
        held["frame"] = data  # reordered: overtaken by the next command
        relay.inject("to_robot", data, delay=0.01)
        return []

    relay.hook = hook
    verdict, why = swing(make_link())
    assert verdict == "FAIL"
    assert "link integrity" in why and "ST_INTEGRITY" in why, why
    summary = stop_process(procs.pop())
    reason = {"forged_command": "bad_auth", "garbage": "bad_magic", "truncated": "bad_length",
              "unkeyed": "bad_auth", "replayed": "stale", "reordered": "stale"}[attack]
    assert summary["rejected"][reason] >= 1 and summary["hostile"] >= 1
    assert [e["event"] for e in summary["events"]].count("integrity") == 1


@pytest.mark.parametrize("attack", ["forged_state", "replayed_state", "garbage"])
def test_hostile_frames_to_the_stub_fail_the_swing(rig, attack):
    relay, start_robot, make_link, procs = rig
    start_robot()

    def hook(direction, data, n):
        if direction != "to_stub" or n != 80:
            return [data]
        if attack == "forged_state":
            f = wire.decode(data, KEY)
            fake = f.payload._replace(v_head=99.0)
            return [wire.encode_state(f.seq + 1, f.t_send, f.t_echo, fake, key=OTHER_KEY)]
        if attack == "replayed_state":
            return [data, relay.seen["to_stub"][50]]
        return [data, bytes(range(40))]

    relay.hook = hook
    link = make_link()
    verdict, why = swing(link)
    assert verdict == "FAIL" and "link integrity: the stub rejected frames" in why, why
    assert link.rx.hostile >= 1


def test_a_robot_without_the_stubs_key_never_arms(rig, tmp_path):
    relay, start_robot, make_link, procs = rig
    start_robot()
    other = tmp_path / "other.key"
    other.write_bytes(OTHER_KEY)
    verdict, why = swing(make_link(key_file=str(other), arm_timeout=0.5))
    assert verdict == "FAIL" and "link integrity" in why, why


def test_delayed_frames_trip_the_latency_limit(rig):
    relay, start_robot, make_link, procs = rig
    start_robot()

    def hook(direction, data, n):
        relay.inject(direction, data, delay=0.03)  # 60 ms round trip
        return []

    relay.hook = hook
    verdict, why = swing(make_link(max_rtt=0.015, recv_timeout=0.003))
    assert verdict == "FAIL" and "loop latency" in why and "max_rtt" in why, why


def test_a_peer_that_disappears_mid_swing_brakes_the_robot_and_fails(rig, tmp_path):
    relay, start_robot, make_link, procs = rig
    log = tmp_path / "robot.csv"
    start_robot("--watchdog", 0.05, "--brake-damping", 0, 0, "--log", log)

    def during(j):
        if j == 100:
            relay.silent = True  # both directions, from now on

    verdict, why = swing(make_link(max_sample_age=0.1), during=during)
    assert verdict == "FAIL" and "max_sample_age" in why, why
    summary = stop_process(procs.pop())
    wd = [e for e in summary["events"] if e["event"] == "watchdog"]
    assert len(wd) == 1
    # within the watchdog: tripped between 0.05 s and one period (+ a shared machine) later
    assert 0.05 <= wd[0]["latency_s"] < 0.05 + 0.25
    rows = read_log(log)
    after = [k for k, st in enumerate(rows["status"]) if int(st) & wire.ST_WATCHDOG]
    before = [k for k, st in enumerate(rows["status"]) if not int(st) & wire.ST_SAFE]
    assert after and before and max(before) < min(after)
    # the commanded torque is gone: with no brake damping the motors apply exactly zero
    assert all(rows["tau1_applied"][k] == 0.0 == rows["tau2_applied"][k] for k in after)
    assert any(rows["tau1_applied"][k] != 0.0 for k in before)


def test_the_robot_clamps_torque_and_slew_whatever_it_receives(rig, tmp_path):
    relay, start_robot, make_link, procs = rig
    start_robot("--param", "tau1_rate_max=10000", "--param", "tau2_rate_max=1000")
    link = make_link()
    link.open()
    applied = []
    try:
        for j in range(1, 41):
            tau = (1e6, -1e6) if (j // 10) % 2 == 0 else (-1e6, 1e6)  # reversals, absurd
            st = link.exchange(*tau)
            applied.append((st.step, st.tau1_applied, st.tau2_applied))
    finally:
        link.close()
    steps = {s: (t1, t2) for s, t1, t2 in applied}
    assert all(abs(t1) <= 100.0 and abs(t2) <= 10.0 for t1, t2 in steps.values())
    ks = sorted(steps)
    for a, b in zip(ks, ks[1:]):
        if b == a + 1 and a > 0:  # consecutive ticks of the run
            assert abs(steps[b][0] - steps[a][0]) <= 10000 * 1e-3 * (1 + 1e-6)
            assert abs(steps[b][1] - steps[a][1]) <= 1000 * 1e-3 * (1 + 1e-6)
    assert any(abs(t1) == 100.0 for t1, _ in steps.values())


def test_replays_of_an_earlier_session_are_refused():
    """An authentic frame recorded in an earlier session cannot be played into a new one:
    a keyed receiver binds the session to the sender's clock."""
    rx = wire.Receiver(peer=("127.0.0.1", 1), resync_type=wire.ARM, key=KEY)
    peer = ("127.0.0.1", 1)
    old_arm = wire.encode_arm(1, 1000, 0, True, key=KEY)
    old_cmd = wire.encode_command(2, 1500, 0, 50.0, 5.0, key=KEY)
    assert rx.accept(old_arm, peer) and rx.accept(old_cmd, peer)
    assert rx.accept(wire.encode_arm(1, 2000, 0, True, key=KEY), peer) is None  # re-sent arm
    assert rx.hostile == 0 and rx.rejected["duplicate"] == 1
    assert rx.accept(wire.encode_arm(7, 3000, 0, True, key=KEY), peer)  # a new session
    assert rx.accept(old_cmd, peer) is None and rx.accept(old_arm, peer) is None
    assert rx.rejected["replay"] == 2 and rx.hostile == 2
    # unauthenticated receivers keep today's rules: a new arm restarts the count
    plain = wire.Receiver(peer=peer, resync_type=wire.ARM)
    assert plain.accept(wire.encode_arm(1, 1000, 0), peer)
    assert plain.accept(wire.encode_command(2, 5, 0, 1.0, 1.0), peer)  # no clock rule
    assert plain.accept(wire.encode_command(3, 6, 0, 1.0, 1.0, key=KEY), peer) is None
    assert plain.rejected["bad_auth"] == 1


def test_key_files_are_checked(tmp_path):
    short = tmp_path / "short.key"
    short.write_bytes(b"abc\n")
    with pytest.raises(wire.KeyFileError, match="short.key: 3 bytes"):
        wire.load_key(short)
    with pytest.raises(wire.KeyFileError, match="missing.key: cannot be read"):
        wire.load_key(tmp_path / "missing.key")
    with pytest.raises(wire.KeyFileError):
        LinkConfig(key_file=str(short)) and HilLink(LinkConfig(key_file=str(short)))



def test_the_tag_is_the_documented_hmac_of_the_frame():
    import hashlib
    import hmac

    plain = wire.encode_command(5, 123, 45, 1.5, -0.5)
    keyed = wire.encode_command(5, 123, 45, 1.5, -0.5, key=KEY)
    body = keyed[:-wire.TAG_SIZE]
    flags = int.from_bytes(body[6:8], "little")
    assert flags == wire.FLAG_AUTH and body[8:] == plain[8:-4] + body[-4:]
    assert keyed[-wire.TAG_SIZE:] == hmac.new(KEY, body, hashlib.sha256).digest()
    assert wire.decode(keyed, KEY) == wire.decode(plain)._replace(flags=wire.FLAG_AUTH)
    for i in range(len(keyed)):  # every byte flip of an authenticated frame is refused
        bad = bytearray(keyed)
        bad[i] ^= 0x01
        with pytest.raises(wire.FrameError):
            wire.decode(bytes(bad), KEY)
