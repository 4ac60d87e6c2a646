"""HIL wire format (rigs/hil/wire.py) and the fault proxy (rigs/hil/faults.py).

Pure encode/decode/Receiver properties in-process; the proxy as a real process between two
real UDP sockets on 127.0.0.1 (every socket has a timeout, every loop a count).
"""

import math
import socket
import struct
import time
import zlib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigs.hil import wire
from rigs.hil.faults import FaultConfig, spawn_proxy
from rigs.hil.procs import stop_process

finite = st.floats(allow_nan=False, allow_infinity=False)
u32 = st.integers(0, 2**32 - 1)
u64 = st.integers(0, 2**64 - 1)
states = st.builds(wire.State, finite, finite, finite, finite, finite, finite, finite, finite,
                   finite, u64, u32, u32, u32)
PEER = ("127.0.0.1", 47000)


def sample_state(step=7):
    return wire.State(0.1, -0.2, 3.0, -4.5, 0.0, 12.5, -10.0, 1.25, -1.0, step, 5,
                      wire.ST_ARMED | wire.ST_SATURATED, 2)


def reframe(data: bytes, **changes) -> bytes:
    """Rebuild ``data`` with header fields or payload changed and a *valid* CRC, so that the
    check under test (not the CRC) is the one that fails."""
    body = bytearray(data[:-4])
    fields = list(wire.HEADER.unpack_from(body))
    names = ("magic", "version", "type", "flags", "seq", "t_send", "t_echo", "length")
    for k, v in changes.items():
        if k in names:
            fields[names.index(k)] = v
    payload = changes.get("payload", bytes(body[wire.HEADER.size:]))
    if "payload" in changes and "length" not in changes:
        fields[names.index("length")] = len(payload)
    out = wire.HEADER.pack(*fields) + payload
    return out + wire.CRC.pack(zlib.crc32(out))


# ------------------------------------------------------------------ round trips

@given(seq=u32, t_send=u64, t_echo=u64, tau1=finite, tau2=finite)
def test_command_round_trip_is_exact(seq, t_send, t_echo, tau1, tau2):
    f = wire.decode(wire.encode_command(seq, t_send, t_echo, tau1, tau2))
    # raw f64 on the wire: bit-exact (== also distinguishes nothing but -0.0; fine)
    assert f == wire.Frame(wire.COMMAND, 0, seq, t_send, t_echo, wire.Command(tau1, tau2))


@given(seq=u32, t_send=u64, t_echo=u64, state=states)
def test_state_round_trip_is_exact(seq, t_send, t_echo, state):
    f = wire.decode(wire.encode_state(seq, t_send, t_echo, state, wire.FLAG_EMULATED))
    # every field is packed raw (f64, u64, u32): the decoded state is identical
    assert f == wire.Frame(wire.STATE, wire.FLAG_EMULATED, seq, t_send, t_echo, state)


@pytest.mark.parametrize("arm", [True, False])
def test_arm_and_heartbeat_round_trip(arm):
    assert wire.decode(wire.encode_arm(3, 10, 9, arm)).payload == wire.Arm(arm)
    hb = wire.decode(wire.encode_heartbeat(4, 11, 10))
    assert (hb.type, hb.payload, hb.seq) == (wire.HEARTBEAT, None, 4)


def test_frame_layout_is_the_documented_one():
    data = wire.encode_command(0x01020304, 5, 6, 1.5, -2.5)
    # docs/hil-wire-format.md: 30-byte header, 16-byte command payload, 4-byte CRC
    assert len(data) == 30 + 16 + 4
    assert data[:4] == b"GRIG" and data[4] == 1 and data[5] == wire.COMMAND
    assert data[8:12] == bytes([4, 3, 2, 1])  # little-endian u32 sequence number
    assert struct.unpack_from("<2d", data, 30) == (1.5, -2.5)
    assert struct.unpack_from("<I", data, 46)[0] == zlib.crc32(data[:46])
    assert wire.MAX_FRAME == 30 + wire.STATE_PAYLOAD.size + 4


def test_the_documented_test_vector_is_what_the_encoder_writes():
    doc = (Path(__file__).resolve().parents[2] / "docs" / "hil-wire-format.md").read_text()
    block = doc.split("### Test vector")[1].split("```")[1]
    # docs/hil-wire-format.md must describe the bytes this code puts on the wire
    assert bytes.fromhex(block) == wire.encode_command(1, 1000, 0, 1.5, -2.0)


def test_non_finite_command_is_refused_at_encode():
    with pytest.raises(ValueError, match="tau1, tau2"):
        wire.encode_command(1, 0, 0, math.nan, 0.0)


# ------------------------------------------------------------------ malformed frames

GOOD = wire.encode_state(9, 100, 99, sample_state())


@pytest.mark.parametrize("data, error", [
    (GOOD[:10], wire.BadLength),                                        # truncated header
    (GOOD[:-1], wire.BadLength),                                        # truncated frame
    (GOOD + b"\0", wire.BadLength),                                     # trailing byte
    (b"XRIG" + GOOD[4:], wire.BadMagic),
    (reframe(GOOD, magic=b"GRIH"), wire.BadMagic),
    (reframe(GOOD, version=2), wire.BadVersion),
    (reframe(GOOD, length=wire.STATE_PAYLOAD.size - 1), wire.BadLength),  # length field lies
    (GOOD[:40] + bytes([GOOD[40] ^ 0x10]) + GOOD[41:], wire.BadCrc),    # payload bit flip
    (GOOD[:-4] + b"\0\0\0\0", wire.BadCrc),
    (reframe(GOOD, type=9), wire.BadType),
    (reframe(GOOD, type=wire.COMMAND), wire.BadLength),                 # state payload as cmd
    (reframe(GOOD, payload=struct.pack("<2d", math.nan, 0.0), type=wire.COMMAND),
     wire.BadValue),
    (reframe(GOOD, payload=struct.pack("<2d", 0.0, math.inf), type=wire.COMMAND),
     wire.BadValue),
    (reframe(GOOD, payload=struct.pack("<B3x", 2), type=wire.ARM), wire.BadValue),
])
def test_malformed_frame_raises_its_specific_error(data, error):
    with pytest.raises(error):
        wire.decode(data)
    assert issubclass(error, wire.FrameError)


def test_every_single_bit_flip_is_rejected():
    # CRC-32 detects all single-bit errors; header checks may catch some first
    for i in range(len(GOOD) * 8):
        b = bytearray(GOOD)
        b[i // 8] ^= 1 << (i % 8)
        with pytest.raises(wire.FrameError):
            wire.decode(bytes(b))


@settings(max_examples=300)
@given(st.binary(max_size=200))
def test_random_bytes_only_ever_raise_frame_errors(data):
    try:
        f = wire.decode(data)
    except wire.FrameError:
        return
    # a random datagram that decodes must at least carry the magic and a valid CRC
    assert data[:4] == wire.MAGIC and f.type in wire.TYPE_NAMES


# ------------------------------------------------------------------ Receiver

def cmd(seq):
    return wire.encode_command(seq, seq * 1000, 0, 1.0, 2.0)


def test_receiver_counts_each_rejection_reason():
    rx = wire.Receiver(peer=PEER)
    assert rx.accept(cmd(10), PEER).seq == 10
    cases = [
        (b"JUNK" + cmd(11)[4:], PEER, "bad_magic"),
        (reframe(cmd(11), version=0), PEER, "bad_version"),
        (cmd(11)[:-2], PEER, "bad_length"),
        (cmd(11)[:-4] + b"abcd", PEER, "bad_crc"),
        (reframe(cmd(11), type=0), PEER, "bad_type"),
        (reframe(cmd(11), payload=struct.pack("<2d", math.nan, 1.0)), PEER, "bad_value"),
        (cmd(9), PEER, "stale"),
        (cmd(10), PEER, "duplicate"),
        (cmd(11), ("127.0.0.1", 47999), "wrong_peer"),
        (cmd(11), ("127.0.0.2", 47000), "wrong_peer"),
    ]
    for data, addr, reason in cases:
        before = dict(rx.rejected)
        assert rx.accept(data, addr) is None, reason
        # exactly one counter moved, the one named for this case
        assert {k: rx.rejected[k] - before[k] for k in rx.rejected if rx.rejected[k] != before[k]} \
            == {reason: 1}
    assert rx.accept(cmd(13), PEER).seq == 13
    assert (rx.accepted, rx.lost, rx.rejected_total, rx.peer_t_send) == (2, 2, 10, 13000)


def test_receiver_sequence_wraps_around():
    rx = wire.Receiver()
    for s in (2**32 - 2, 2**32 - 1, 0, 1):
        assert rx.accept(cmd(s), PEER) is not None, s  # RFC 1982: 0 is newer than 2^32-1
    assert rx.accept(cmd(2**32 - 1), PEER) is None
    assert (rx.rejected["stale"], rx.lost) == (1, 0)


def test_arm_frames_resync_the_sequence_but_not_twice():
    rx = wire.Receiver(peer=PEER, resync_type=wire.ARM)
    for s in (500, 501):
        rx.accept(cmd(s), PEER)
    arm = wire.encode_arm(1, 0, 0)  # a restarted peer counts from 1 again
    assert rx.accept(arm, PEER).type == wire.ARM
    assert rx.accept(cmd(2), PEER).seq == 2
    assert rx.accept(arm, PEER) is None  # a late copy of the same arm must not reset a run
    assert rx.rejected["duplicate"] == 1 and rx.last_seq == 2


def test_endpoint_and_port_validation():
    assert wire.parse_endpoint("127.0.0.1:47000") == ("127.0.0.1", 47000)
    for bad in ("localhost:47000", "127.0.0.1", "127.0.0.1:0", "127.0.0.1:70000", ":1"):
        with pytest.raises(ValueError, match="endpoint"):
            wire.parse_endpoint(bad)
    with pytest.raises(ValueError, match="port = 70000"):
        wire.check_port(70000)


# ------------------------------------------------------------------ fault proxy

class Ends:
    """Client and server sockets with a proxy between them (process killed in finally)."""

    def __init__(self, *proxy_args):
        self.pc, self.ps, self.pl, self.pu = wire.free_udp_ports(4)
        self.client = self._sock(self.pc)
        self.server = self._sock(self.ps)
        self.proxy = spawn_proxy(self.pl, self.pc, self.pu, self.ps, *proxy_args, duration=20)

    @staticmethod
    def _sock(port):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", port))
        s.settimeout(0.2)
        return s

    @staticmethod
    def drain(sock, timeout=0.2, n_max=100000):
        """Everything that arrives until ``timeout`` [s] passes without a datagram."""
        out = []
        sock.settimeout(timeout)
        for _ in range(n_max):
            try:
                out.append(sock.recvfrom(4096))
            except socket.timeout:
                break
        return out

    def close(self):
        summary = stop_process(self.proxy)
        self.client.close()
        self.server.close()
        return summary


def test_proxy_loss_corruption_duplication_are_counted_and_seeded():
    runs = []
    for _ in range(2):  # same seed twice: same faults
        ends = Ends("--loss", 0.2, "--corrupt", 0.2, "--duplicate", 0.2, "--seed", 42,
                    "--direction", "to_server")
        try:
            n, got = 400, []
            for k in range(1, n + 1):
                ends.client.sendto(cmd(k), ("127.0.0.1", ends.pl))
                if k % 50 == 0:  # read as we go: no drops in the kernel's socket buffers
                    got += ends.drain(ends.server, timeout=0.005)
            got += ends.drain(ends.server)
        finally:
            summary = ends.close()
        c = summary["to_server"]
        rx = wire.Receiver(peer=("127.0.0.1", ends.pu))
        for data, addr in got:
            rx.accept(data, addr)
        assert c["received"] == n
        assert c["forwarded"] == len(got) == n - c["dropped"] + c["duplicated"]
        # every corrupted datagram that was forwarded is rejected by the decoder
        assert rx.rejected["bad_crc"] + rx.rejected["bad_magic"] + rx.rejected["bad_version"] \
            + rx.rejected["bad_length"] + rx.rejected["bad_type"] >= 1
        assert rx.accepted + rx.rejected_total == len(got)
        assert rx.rejected["duplicate"] >= 1 and rx.lost >= 1
        # 400 Bernoulli(0.2) draws: 80 +- 8 (1 sigma); 40..120 is a 5-sigma band
        assert 40 <= c["dropped"] <= 120 and 40 <= c["corrupted"] <= 120
        runs.append(c)
    assert runs[0] == runs[1]  # seeded RNG: identical fault pattern


def test_proxy_reorders_and_drops_foreign_senders():
    ends = Ends("--reorder", 0.3, "--reorder-delay", 0.01, "--seed", 7)
    stranger = Ends._sock(0)
    try:
        got = []
        for k in range(1, 201):
            ends.client.sendto(cmd(k), ("127.0.0.1", ends.pl))
            stranger.sendto(cmd(k), ("127.0.0.1", ends.pl))
            if k % 20 == 0:
                got += ends.drain(ends.server, timeout=0.002)
        got += ends.drain(ends.server)
    finally:
        summary = ends.close()
        stranger.close()
    rx = wire.Receiver()
    for data, addr in got:
        rx.accept(data, addr)
    assert summary["foreign"] == 200 and summary["to_server"]["received"] == 200
    assert len(got) == 200  # nothing lost, only reordered
    assert rx.rejected["stale"] >= 1  # overtaken frames arrive late and are stale


def test_proxy_delay_and_jitter_hold_every_datagram_back():
    delay, jitter = 0.02, 0.01
    ends = Ends("--delay", delay, "--jitter", jitter, "--seed", 3)
    try:
        sent = {}
        for k in range(1, 21):
            sent[k] = time.monotonic()
            ends.client.sendto(cmd(k), ("127.0.0.1", ends.pl))
        got = []
        ends.server.settimeout(1.0)
        for _ in range(20):
            data, _ = ends.server.recvfrom(4096)
            got.append((wire.decode(data).seq, time.monotonic()))
    finally:
        summary = ends.close()
    assert sorted(k for k, _ in got) == list(range(1, 21))
    # causality, not speed: nothing can arrive before its fixed delay has passed
    assert all(t - sent[k] >= delay for k, t in got)
    assert summary["to_server"]["forwarded"] == 20


def test_fault_config_validation():
    with pytest.raises(ValueError, match="loss = 1.5"):
        FaultConfig(loss=1.5)
    with pytest.raises(ValueError, match="direction"):
        FaultConfig(direction="sideways")
