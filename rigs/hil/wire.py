"""golfrig's hardware-in-the-loop wire format, version 1 (specification: docs/hil-wire-format.md).

Every UDP datagram is one frame, little-endian, built with :mod:`struct` only (nothing from
the network is unpickled or evaluated)::

    offset size field
    0      4    magic       b"GRIG"
    4      1    version     1
    5      1    type        1 command, 2 state, 3 arm, 4 heartbeat
    6      2    flags       bit 0: FLAG_EMULATED (state produced by the emulator)
    8      4    seq         sender's sequence number (u32, +1 per frame sent)
    12     8    t_send      sender's time.monotonic_ns() at send [ns]
    20     8    t_echo      t_send of the last frame the sender accepted from its peer [ns]
    28     2    length      payload length [bytes]
    30     n    payload     see COMMAND / STATE / ARM, empty for HEARTBEAT
    30+n   4    crc         zlib.crc32 of bytes [0, 30+n)
    34+n   32   tag         only with FLAG_AUTH: HMAC-SHA256(key, bytes [0, 34+n))

:func:`decode` returns a :class:`Frame` or raises one :class:`FrameError` subclass per failure;
:class:`Receiver` adds the link checks (peer address, sequence order, with a key also the
session's send times: replays of an earlier session) and counts every rejection by reason.
The shared key comes from a file given to both ends (:func:`load_key`); without one the link
is unauthenticated, as before: fit for loopback only (docs/hil-wire-format.md, docs/safety.md).
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import math
import socket
import struct
import zlib
from collections import namedtuple

MAGIC = b"GRIG"
VERSION = 1

COMMAND, STATE, ARM, HEARTBEAT = 1, 2, 3, 4
TYPE_NAMES = {COMMAND: "command", STATE: "state", ARM: "arm", HEARTBEAT: "heartbeat"}

#: Flag bit: the state frame comes from the emulator, not real hardware.
FLAG_EMULATED = 0x0001
#: Flag bit: the frame ends in an HMAC-SHA256 tag of the shared key (after the CRC).
FLAG_AUTH = 0x0002
#: Length of the HMAC-SHA256 tag [bytes].
TAG_SIZE = 32
#: Shortest shared key accepted [bytes].
MIN_KEY = 16

HEADER = struct.Struct("<4sBBHIQQH")
CRC = struct.Struct("<I")
#: Command payload: tau1, tau2 [N.m].
COMMAND_PAYLOAD = struct.Struct("<2d")
#: State payload: 9 f64 (see :data:`State`), step u64, arm_seq u32, status u32, rejected u32.
STATE_PAYLOAD = struct.Struct("<9dQIII")
#: Arm payload: action u8 (1 arm, 0 disarm), 3 reserved zero bytes.
ARM_PAYLOAD = struct.Struct("<B3x")

PAYLOAD_SIZE = {COMMAND: COMMAND_PAYLOAD.size, STATE: STATE_PAYLOAD.size,
                ARM: ARM_PAYLOAD.size, HEARTBEAT: 0}
MIN_FRAME = HEADER.size + CRC.size
MAX_FRAME = HEADER.size + max(PAYLOAD_SIZE.values()) + CRC.size
#: Longest authenticated frame (:data:`MAX_FRAME` plus the tag).
MAX_AUTH_FRAME = MAX_FRAME + TAG_SIZE
U32 = 1 << 32

# Status bits of a state frame.
ST_SAFE = 0x01        #: safe state: motor torque = brake torque, commands ignored
ST_SATURATED = 0x02   #: an actuator clipped the applied torque this period
ST_WATCHDOG = 0x04    #: the safe state was entered because the command watchdog tripped
ST_ARMED = 0x08       #: an arm frame was accepted and not revoked
ST_HOLDING = 0x10     #: armed, start posture held until the first command arrives
ST_FAULT = 0x20       #: the emulated state went non-finite and was reset
ST_INTEGRITY = 0x40   #: keyed link: a forged, replayed or malformed frame came from the peer

Frame = namedtuple("Frame", "type flags seq t_send t_echo payload")
Frame.__doc__ = """A decoded frame; ``payload`` is a Command, State, Arm or None (heartbeat)."""
Command = namedtuple("Command", "tau1 tau2")
Command.__doc__ = "Motor torque command ``tau1, tau2`` [N.m]."
State = namedtuple("State", "theta1 theta2 dtheta1 dtheta2 tau_st tau1_applied tau2_applied "
                            "v_head v_head_x step arm_seq status rejected")
State.__doc__ = """Measured robot state.

theta1, theta2 [rad], dtheta1, dtheta2 [rad/s]: joint state at the tick
tau_st [N.m]: passive joint-stop torque; tau1_applied, tau2_applied [N.m]: motor torques
applied from this tick on (after saturation or braking); v_head, v_head_x [m/s]: club head
step: periods since the run started (first command after arm); arm_seq: seq of the arm frame
of this session (0 when never armed); status: ST_* bits; rejected: frames the robot rejected
"""
Arm = namedtuple("Arm", "arm")
Arm.__doc__ = "Arm (``arm=True``: reset to the start state and accept commands) or disarm."


class FrameError(ValueError):
    """A datagram that is not a valid frame; ``reason`` names the Receiver counter."""

    reason = "invalid"


class BadMagic(FrameError):
    """The first four bytes are not :data:`MAGIC`."""

    reason = "bad_magic"


class BadVersion(FrameError):
    """The version byte is not :data:`VERSION`."""

    reason = "bad_version"


class BadLength(FrameError):
    """Datagram size, declared length and the type's payload size disagree."""

    reason = "bad_length"


class BadCrc(FrameError):
    """The CRC-32 does not match the bytes before it."""

    reason = "bad_crc"


class BadType(FrameError):
    """Unknown frame type."""

    reason = "bad_type"


class BadValue(FrameError):
    """A payload value is out of range (non-finite torque or state, bad arm action)."""

    reason = "bad_value"


class BadAuth(FrameError):
    """The HMAC-SHA256 tag is missing, unexpected (no key here) or wrong (forged frame, or
    another key)."""

    reason = "bad_auth"


class KeyFileError(ValueError):
    """The shared key file cannot be used (missing, unreadable, too short)."""


def load_key(path) -> bytes:
    """The shared link key: the bytes of file ``path`` without surrounding whitespace, at
    least :data:`MIN_KEY` bytes (e.g. ``head -c 32 /dev/urandom | base64 > link.key``).
    Raises :class:`KeyFileError`, one line naming the file and the problem."""
    try:
        with open(path, "rb") as fh:
            key = fh.read(65537).strip()
    except OSError as e:
        raise KeyFileError(f"key file {path}: cannot be read ({e.strerror or e})") from None
    if len(key) < MIN_KEY:
        raise KeyFileError(f"key file {path}: {len(key)} bytes; a shared key needs at least "
                           f"{MIN_KEY} (e.g. head -c 32 /dev/urandom | base64 > FILE)")
    if len(key) > 65536:
        raise KeyFileError(f"key file {path}: longer than 65536 bytes; not a key file")
    return key


def _tag(key: bytes, body) -> bytes:
    return hmac.new(key, body, hashlib.sha256).digest()


def _frame(ftype: int, seq: int, t_send: int, t_echo: int, payload: bytes, flags: int,
           key: bytes | None = None) -> bytes:
    flags = (flags | FLAG_AUTH) if key else (flags & ~FLAG_AUTH)
    head = HEADER.pack(MAGIC, VERSION, ftype, flags, seq % U32, t_send, t_echo, len(payload))
    body = head + payload
    body += CRC.pack(zlib.crc32(body))
    return body + _tag(key, body) if key else body


def encode_command(seq: int, t_send: int, t_echo: int, tau1: float, tau2: float,
                   flags: int = 0, key: bytes | None = None) -> bytes:
    """Command frame with torques ``tau1, tau2`` [N.m] (must be finite); with ``key``
    authenticated (every encoder: FLAG_AUTH and the HMAC-SHA256 tag)."""
    if not (math.isfinite(tau1) and math.isfinite(tau2)):
        raise ValueError(f"torque command (tau1, tau2) = ({tau1!r}, {tau2!r}) N.m must be finite")
    return _frame(COMMAND, seq, t_send, t_echo, COMMAND_PAYLOAD.pack(tau1, tau2), flags, key)


def encode_state(seq: int, t_send: int, t_echo: int, state: State, flags: int = 0,
                 key: bytes | None = None) -> bytes:
    """State frame carrying ``state`` (a :data:`State`)."""
    return _frame(STATE, seq, t_send, t_echo, STATE_PAYLOAD.pack(*state), flags, key)


def encode_arm(seq: int, t_send: int, t_echo: int, arm: bool = True, flags: int = 0,
               key: bytes | None = None) -> bytes:
    """Arm (``arm=True``) or disarm frame."""
    return _frame(ARM, seq, t_send, t_echo, ARM_PAYLOAD.pack(1 if arm else 0), flags, key)


def encode_heartbeat(seq: int, t_send: int, t_echo: int, flags: int = 0,
                     key: bytes | None = None) -> bytes:
    """Heartbeat frame (no payload; it does not feed the robot's command watchdog)."""
    return _frame(HEARTBEAT, seq, t_send, t_echo, b"", flags, key)


def decode(data: bytes, key: bytes | None = None) -> Frame:
    """Parse one datagram; with ``key`` only an authenticated frame of that key passes,
    without one only an unauthenticated frame.

    Raises
    ------
    BadLength, BadMagic, BadVersion, BadCrc, BadAuth, BadType, BadValue
        (all :class:`FrameError`) for the first check that fails, in that order of checks:
        minimum size, magic, version, declared length, CRC, authentication, type, payload
        size, values.
    """
    n = len(data)
    if n < MIN_FRAME or n > MAX_AUTH_FRAME:
        raise BadLength(f"datagram of {n} bytes is outside the frame size range "
                        f"[{MIN_FRAME}, {MAX_AUTH_FRAME}] bytes")
    magic, version, ftype, flags, seq, t_send, t_echo, length = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise BadMagic(f"magic = {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise BadVersion(f"version = {version}, this receiver speaks version {VERSION}")
    tail = TAG_SIZE if flags & FLAG_AUTH else 0
    if HEADER.size + length + CRC.size + tail != n:
        raise BadLength(f"declared payload length = {length} bytes does not match the "
                        f"{n}-byte datagram (expected {n - MIN_FRAME - tail})")
    end = n - tail
    (crc,) = CRC.unpack_from(data, end - CRC.size)
    if zlib.crc32(memoryview(data)[: end - CRC.size]) != crc:
        raise BadCrc(f"CRC-32 mismatch in frame seq = {seq}")
    if key is None and tail:
        raise BadAuth(f"frame seq = {seq} is authenticated (FLAG_AUTH) but this end has no "
                      f"key")
    if key is not None and not tail:
        raise BadAuth(f"frame seq = {seq} is not authenticated; this link requires the "
                      f"shared key (HMAC-SHA256)")
    if tail and not hmac.compare_digest(_tag(key, memoryview(data)[:end]), data[end:]):
        raise BadAuth(f"frame seq = {seq}: HMAC-SHA256 tag mismatch (forged, or another key)")
    if ftype not in PAYLOAD_SIZE:
        raise BadType(f"frame type = {ftype} is not one of {sorted(TYPE_NAMES)}")
    if length != PAYLOAD_SIZE[ftype]:
        raise BadLength(f"{TYPE_NAMES[ftype]} payload length = {length} bytes, "
                        f"expected {PAYLOAD_SIZE[ftype]}")
    off = HEADER.size
    if ftype == COMMAND:
        payload = Command(*COMMAND_PAYLOAD.unpack_from(data, off))
        if not (math.isfinite(payload.tau1) and math.isfinite(payload.tau2)):
            raise BadValue(f"command (tau1, tau2) = ({payload.tau1!r}, {payload.tau2!r}) N.m "
                           f"is not finite")
    elif ftype == STATE:
        payload = State(*STATE_PAYLOAD.unpack_from(data, off))
        if not all(math.isfinite(v) for v in payload[:9]):
            raise BadValue(f"state frame seq = {seq} carries a non-finite value")
    elif ftype == ARM:
        (action,) = ARM_PAYLOAD.unpack_from(data, off)
        if action not in (0, 1):
            raise BadValue(f"arm action = {action}, expected 0 (disarm) or 1 (arm)")
        payload = Arm(action == 1)
    else:
        payload = None
    return Frame(ftype, flags, seq, t_send, t_echo, payload)


def seq_newer(seq: int, ref: int) -> int:
    """Serial-number distance (RFC 1982) from ``ref`` to ``seq``: > 0 newer, 0 same, < 0 older."""
    d = (seq - ref) % U32
    return d - U32 if d >= U32 // 2 else d


class Receiver:
    """Validates incoming datagrams of one link and counts every rejection by reason.

    Parameters
    ----------
    peer : (host, port) or None
        Only datagrams from this address are accepted (others count as ``wrong_peer``).
    resync_type : int or None
        Frames of this type (the robot uses :data:`ARM`) start a new session: they are
        accepted whatever their sequence number, unless equal to the last such frame's
        (a duplicated arm), and reset the sequence baseline. A restarted peer counts from 1.
    key : bytes or None
        The shared key (:func:`load_key`): only frames authenticated with it pass
        (others count as ``bad_auth``). With a key the session is bound to the sender's
        clock too, so that an authentic frame recorded earlier cannot be replayed: a resync
        frame must be sent later (``t_send``) than the last accepted one, and any other
        frame no earlier than its session's resync frame; else ``replay``. (Without a key
        nothing is authentic anyway, and these rules stay off: today's loopback link.)

    Attributes
    ----------
    rejected : dict[str, int]
        Counters per reason (:data:`REASONS`).
    accepted : int
        Frames accepted.
    hostile : int
        Rejections a healthy keyed link never produces: every rejected frame from the peer's
        address except a re-sent resync frame (its protocol's own duplicate). A keyed end
        stops on the first (the robot brakes, the stub fails the step).
    lost : int
        Sequence numbers skipped between accepted frames (lost or rejected on the way).
    last_seq : int or None
        Sequence number of the newest accepted frame.
    peer_t_send : int
        ``t_send`` of the newest accepted frame [ns], to echo back (0 before the first).
    """

    REASONS = ("bad_magic", "bad_version", "bad_length", "bad_crc", "bad_type", "bad_value",
               "stale", "duplicate", "wrong_peer", "bad_auth", "replay")

    def __init__(self, peer=None, resync_type: int | None = None, key: bytes | None = None):
        self.peer = None if peer is None else (peer[0], int(peer[1]))
        self.resync_type = resync_type
        self.key = key or None
        self.session_t = -1  # t_send of the session's resync frame (keyed links) [ns]
        self.rejected = dict.fromkeys(self.REASONS, 0)
        self.accepted = 0
        self.hostile = 0
        self.lost = 0
        self.last_seq: int | None = None
        self.resync_seq: int | None = None
        self.peer_t_send = 0

    @property
    def rejected_total(self) -> int:
        """All rejections [count]."""
        return sum(self.rejected.values())

    def accept(self, data: bytes, addr) -> Frame | None:
        """Return the decoded frame, or None after counting why it was rejected."""
        if self.peer is not None and (addr[0], addr[1]) != self.peer:
            self.rejected["wrong_peer"] += 1
            return None
        try:
            frame = decode(data, self.key)
        except FrameError as exc:
            return self._reject(exc.reason)
        if self.key is not None and (frame.t_send <= self.session_t if frame.type ==
                                     self.resync_type else frame.t_send < self.session_t):
            if frame.type == self.resync_type and frame.seq == self.resync_seq:
                return self._reject("duplicate", hostile=False)  # a re-sent arm
            return self._reject("replay")  # authentic, but from before this session
        if frame.type == self.resync_type:
            if frame.seq == self.resync_seq:
                return self._reject("duplicate", hostile=False)
            self.resync_seq = frame.seq
            if self.key is not None:
                self.session_t = frame.t_send
        elif self.last_seq is not None:
            d = seq_newer(frame.seq, self.last_seq)
            if d <= 0:
                return self._reject("duplicate" if d == 0 else "stale")
            self.lost += d - 1
        self.last_seq = frame.seq
        self.accepted += 1
        self.peer_t_send = frame.t_send
        return frame


    def _reject(self, reason: str, hostile: bool = True) -> None:
        self.rejected[reason] += 1
        self.hostile += hostile
        return None


def parse_endpoint(text: str, what: str = "endpoint") -> tuple[str, int]:
    """``"HOST:PORT"`` -> ``(host, port)``; HOST must be an IPv4 address (no name lookup)."""
    host, sep, port = text.rpartition(":")
    try:
        ipaddress.IPv4Address(host)
        p = int(port)
    except ValueError:
        raise ValueError(f"{what} = {text!r} must be IPV4:PORT, e.g. 127.0.0.1:47000") from None
    if not sep or not 0 < p < 65536:
        raise ValueError(f"{what} port = {port!r} is outside the allowed range [1, 65535]")
    return host, p


def check_port(port, what: str = "port", allow_zero: bool = False) -> int:
    """Validate a UDP port number [1, 65535] (0 allowed when ``allow_zero``)."""
    lo = 0 if allow_zero else 1
    try:
        p = int(port)
    except (TypeError, ValueError):
        p = -1
    if not lo <= p <= 65535 or p != port:
        raise ValueError(f"{what} = {port!r} is outside the allowed range [{lo}, 65535]")
    return p


def udp_socket(host: str, port: int) -> socket.socket:
    """A non-blocking UDP socket bound to ``(host, port)``."""
    ipaddress.IPv4Address(host)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    return sock


def free_udp_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """``n`` distinct UDP ports that were free on ``host`` a moment ago (for tests)."""
    socks = [udp_socket(host, 0) for _ in range(n)]
    try:
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()
