"""Client side of the HIL link: the logic behind the HIL stub FMU (plant_fmu/golfrig_hil_stub.py).

:class:`HilLink` talks to a robot (or :mod:`rigs.hil.emulator`) over UDP:

* :meth:`HilLink.open` binds the local port, sends an ARM frame (re-sent with the *same*
  sequence number every ``ARM_RESEND`` seconds so that a late copy is a duplicate, not a
  second arm) and waits up to ``arm_timeout`` for a state frame acknowledging it
  (``arm_seq`` equal, ``ST_ARMED | ST_HOLDING``). That state is the start state.
* :meth:`HilLink.exchange` (the ``j``-th, j = 1, 2, ...) sends one command frame and returns
  the newest state frame of the session once its robot ``step`` is >= ``j``: FMU time stays
  locked to robot time (``t_start + j*period`` <-> step ``j``). If the robot is already there
  it only drains the socket; otherwise it waits up to ``recv_timeout``. A state that has not
  reached step ``j`` by then is a *miss* (a deadline overrun): the newest sample is held and
  ``on_timeout`` decides (``HOLD``: keep sending the controller's commands; ``ZERO``: send
  zero torque until the link is on time again; ``ERROR``: fail after ``max_misses``
  consecutive misses). Whatever the policy, a sample older than ``max_sample_age`` or a
  robot that reports its safe state fails the step (:class:`LinkError`).
* Latency limit: the step's loop ``latency`` (now minus the echoed send time of the newest
  command the returned sample reflects = ``rtt + sample_age``; before a sample reflects the
  first command, the time since that command left) may exceed ``max_rtt`` on at
  most ``max_late_steps`` consecutive steps. The next one *trips* the link: the robot is
  disarmed at once (its safe state: brake torque, as after a watchdog trip), the step fails
  with a message naming the latency and the limit, ``latency_trips`` counts it and every
  later step fails too. The default ``max_rtt`` is derived from the delay margin of the
  sampled closed loop (:mod:`rigs.hil.latency`, docs/hil-wire-format.md "Latency limit").
* Shared key (``key_file``, :func:`rigs.hil.wire.load_key`): every frame both ways carries
  an HMAC-SHA256 tag, and the first hostile frame from the robot's address (forged,
  replayed, malformed, duplicated or out of order: :attr:`rigs.hil.wire.Receiver.hostile`),
  or a robot reporting ``ST_INTEGRITY`` (it received one), disarms the robot and fails the
  step, as the latency limit does. Without a key the link is unauthenticated (today's
  loopback link; :attr:`HilLink.auth` says so) and such frames are only counted.
* :meth:`HilLink.close` sends a disarm frame (the robot brakes) and closes the socket.

:class:`ReplayLink` has the same interface and plays back a CSV of recorded states (an
emulator ``--log`` file works as is) for runs without hardware.

Health (:class:`Health`): ``link_ok`` (the sample reached step ``j`` in time),
``sample_age`` [s] (time since the returned sample was received), ``seq`` (its frame sequence
number), ``frames_lost`` (sequence gaps since the arm), ``deadline_overruns`` (misses),
``rtt`` [s] (now minus the echoed timestamp of our last command the robot had accepted:
network round trip plus the robot's wait for its next tick, up to one period),
``frames_rejected``, ``safe_state``, ``latency`` [s] (see above), ``latency_trips``
(0, or 1 once the latency limit tripped).
"""

from __future__ import annotations

import csv
import math
import select
import time
from collections import namedtuple
from dataclasses import dataclass

from fmu_src.model.signals import PLANT_OUTPUTS
from rigs.hil import wire

HOLD, ZERO, ERROR = 0, 1, 2
ON_TIMEOUT_NAMES = {HOLD: "hold last sample", ZERO: "zero torque", ERROR: "error after N misses"}
#: Seconds between re-sends of the arm frame during :meth:`HilLink.open`.
ARM_RESEND = 0.02
#: Most datagrams read per wait (bounds one exchange under a flood).
MAX_DRAIN = 256
#: Default loop-latency limit [s]: the largest loop delay (13 periods of 1 ms, for the
#: default robust plan with planned mode's head-speed loop and its trim, fix 11) the sampled
#: swing tolerates within its spec; the finish alone would tolerate 64 (derivation and figures:
#: rigs/hil/latency.py, docs/hil-wire-format.md; tests/hil/test_hil_latency.py
#: recomputes it).
DEFAULT_MAX_RTT = 13e-3
#: Default number of consecutive steps over ``max_rtt`` tolerated before the link trips.
DEFAULT_MAX_LATE_STEPS = 20

StubVar = namedtuple("StubVar", "name type unit description default")

#: Parameters of the HIL stub FMU (its own, in addition to the plant interface).
STUB_PARAMETERS = (
    StubVar("endpoint_host", "String", "", "robot IPv4 address", "127.0.0.1"),
    StubVar("endpoint_port", "Integer", "", "robot UDP port", 47000),
    StubVar("local_host", "String", "", "local IPv4 address to bind", "127.0.0.1"),
    StubVar("local_port", "Integer", "", "local UDP port (the robot's configured peer)", 47001),
    StubVar("period", "Real", "s", "robot period = the only communication step accepted",
            1e-3),
    StubVar("recv_timeout", "Real", "s", "longest wait in doStep for the robot's next state",
            3e-3),
    StubVar("max_sample_age", "Real", "s", "oldest sample doStep may return before failing",
            0.1),
    StubVar("max_rtt", "Real", "s", "loop latency limit (rtt + sample_age); more than "
            "max_late_steps consecutive steps over it disarm the robot and fail the step",
            DEFAULT_MAX_RTT),
    StubVar("max_late_steps", "Integer", "", "consecutive steps over max_rtt tolerated",
            DEFAULT_MAX_LATE_STEPS),
    StubVar("on_timeout", "Integer", "", "after a miss: 0 hold last sample, 1 zero torque "
            "until on time, 2 error after max_misses", HOLD),
    StubVar("max_misses", "Integer", "", "consecutive misses tolerated with on_timeout = 2", 3),
    StubVar("arm_timeout", "Real", "s", "longest wait for the robot to acknowledge the arm",
            2.0),
    StubVar("replay_file", "String", "", "CSV of recorded states; empty = live link", ""),
    StubVar("key_file", "String", "", "shared link key file (HMAC-SHA256, the robot's --key); "
            "empty = unauthenticated link, loopback only", ""),
)

#: Health outputs of the HIL stub FMU.
HEALTH_OUTPUTS = (
    StubVar("link_ok", "Boolean", "", "the last step's state arrived within recv_timeout",
            False),
    StubVar("sample_age", "Real", "s", "time since the returned sample was received", 0.0),
    StubVar("seq", "Integer", "", "sequence number of the returned state frame", 0),
    StubVar("frames_lost", "Integer", "", "state frames never received (sequence gaps)", 0),
    StubVar("deadline_overruns", "Integer", "", "steps whose state did not arrive within "
            "recv_timeout", 0),
    StubVar("rtt", "Real", "s", "round trip: now - echoed command timestamp", 0.0),
    StubVar("frames_rejected", "Integer", "", "malformed, stale, duplicate or foreign frames",
            0),
    StubVar("safe_state", "Boolean", "", "the robot reports its safe state", False),
    StubVar("latency", "Real", "s", "loop latency: now - echoed send time of the newest "
            "command the sample reflects (rtt + sample_age)", 0.0),
    StubVar("latency_trips", "Integer", "", "1 once the latency limit tripped (robot "
            "disarmed), else 0", 0),
)


class LinkError(RuntimeError):
    """The link cannot deliver a valid sample; the message says why and what to check."""


@dataclass(frozen=True)
class LinkConfig:
    """Validated stub parameters (see :data:`STUB_PARAMETERS` for meanings and units)."""

    endpoint_host: str = "127.0.0.1"
    endpoint_port: int = 47000
    local_host: str = "127.0.0.1"
    local_port: int = 47001
    period: float = 1e-3
    recv_timeout: float = 3e-3
    max_sample_age: float = 0.1
    max_rtt: float = DEFAULT_MAX_RTT
    max_late_steps: int = DEFAULT_MAX_LATE_STEPS
    on_timeout: int = HOLD
    max_misses: int = 3
    arm_timeout: float = 2.0
    replay_file: str = ""
    key_file: str = ""

    def __post_init__(self):
        wire.parse_endpoint(f"{self.endpoint_host}:{self.endpoint_port}", "endpoint")
        wire.parse_endpoint(f"{self.local_host}:{max(1, self.local_port)}", "local address")
        wire.check_port(self.local_port, "local_port", allow_zero=True)
        for name, lo, hi in (("period", 1e-5, 1.0), ("recv_timeout", 0.0, 10.0),
                             ("max_sample_age", 1e-5, 60.0), ("max_rtt", 1e-4, 60.0),
                             ("arm_timeout", 1e-3, 60.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} s is outside the allowed range [{lo}, {hi}] s")
        if self.on_timeout not in ON_TIMEOUT_NAMES:
            raise ValueError(f"on_timeout = {self.on_timeout!r} is not one of "
                             f"{ON_TIMEOUT_NAMES}")
        if not (isinstance(self.max_misses, int) and 1 <= self.max_misses <= 10**6):
            raise ValueError(f"max_misses = {self.max_misses!r} is outside the allowed range "
                             f"[1, 1000000]")
        if not (isinstance(self.max_late_steps, int) and 0 <= self.max_late_steps <= 10**6):
            raise ValueError(f"max_late_steps = {self.max_late_steps!r} is outside the allowed "
                             f"range [0, 1000000]")


class Health:
    """Link health of the last step (see the module docstring for each field)."""

    __slots__ = ("link_ok", "sample_age", "seq", "frames_lost", "deadline_overruns", "rtt",
                 "frames_rejected", "safe_state", "misses", "latency", "latency_trips",
                 "late_steps")

    def __init__(self):
        self.link_ok, self.sample_age, self.seq, self.frames_lost = False, 0.0, 0, 0
        self.deadline_overruns, self.rtt, self.frames_rejected = 0, 0.0, 0
        self.safe_state, self.misses = False, 0
        self.latency, self.latency_trips, self.late_steps = 0.0, 0, 0


class HilLink:
    """UDP link to a robot speaking the golfrig HIL wire format (see module docstring)."""

    def __init__(self, cfg: LinkConfig):
        self.cfg = cfg
        self.health = Health()
        self.sock = None
        self.key = wire.load_key(cfg.key_file) if cfg.key_file else None  # KeyFileError
        #: How the link is authenticated: "hmac-sha256", or "none" (loopback only).
        self.auth = "hmac-sha256" if self.key else "none"
        self.rx = wire.Receiver(peer=(cfg.endpoint_host, cfg.endpoint_port), key=self.key)
        self.seq = 0
        self.arm_seq = 0
        self.state: wire.State | None = None
        self.t_recv = 0
        self.t_echo = 0  # echoed send time of the newest frame the sample reflects [ns]
        self.t_cmd0 = 0  # send time of the first command [ns]
        self.trip_reason = ""
        self.lost0 = 0
        self.n_exchanges = 0
        self.sample_seq = 0

    def _send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, (self.cfg.endpoint_host, self.cfg.endpoint_port))
        except OSError:  # ICMP "port unreachable" from an earlier datagram: the miss shows it
            pass

    def _next_seq(self) -> int:
        self.seq = (self.seq + 1) % wire.U32 or 1
        return self.seq

    def _receive(self, deadline_ns: int, want, done):
        """Read the socket until the newest state frame accepted with ``want(frame)`` makes
        ``done(frame)`` true, or until ``deadline_ns``; return ``(frame, t_recv_ns)`` of the
        newest such frame, or ``(None, 0)``."""
        best, t_best = None, 0
        for _ in range(MAX_DRAIN):
            if best is not None and done(best):
                timeout = 0.0  # only drain what is already queued
            else:
                timeout = max(0.0, (deadline_ns - time.monotonic_ns()) * 1e-9)
            ready, _, _ = select.select([self.sock], [], [], timeout)
            if not ready:
                break
            try:
                data, addr = self.sock.recvfrom(wire.MAX_AUTH_FRAME + 64)
            except OSError:  # nothing after all, or an ICMP error: read on
                continue
            f = self.rx.accept(data, addr)
            if f is not None and f.type == wire.STATE and want(f):
                best, t_best = f, time.monotonic_ns()
        return best, t_best

    def _this_session(self, f) -> bool:
        return f.payload.arm_seq == self.arm_seq

    def open(self) -> wire.State:
        """Bind, arm the robot and return its acknowledged start state."""
        cfg = self.cfg
        self.sock = wire.udp_socket(cfg.local_host, cfg.local_port)
        self.arm_seq = self._next_seq()
        t_end = time.monotonic_ns() + round(cfg.arm_timeout * 1e9)
        step_ns = round(ARM_RESEND * 1e9)

        def acked(f):
            return (f.payload.arm_seq == self.arm_seq
                    and f.payload.status & wire.ST_ARMED and f.payload.status & wire.ST_HOLDING)

        for _ in range(math.ceil(cfg.arm_timeout / ARM_RESEND) + 1):
            now = time.monotonic_ns()
            if now >= t_end:
                break
            self._send(wire.encode_arm(self.arm_seq, now, self.rx.peer_t_send, True,
                                       key=self.key))
            f, t = self._receive(min(t_end, now + step_ns), acked, acked)
            self._check_integrity()
            if f is not None:
                self._take(f, t)
                self.lost0 = self.rx.lost
                self._update_health(True, t)
                self.health.late_steps = 0  # the limit counts doSteps, not the arm
                return self.state
        raise LinkError(f"no robot acknowledged the arm frame at {cfg.endpoint_host}:"
                        f"{cfg.endpoint_port} within arm_timeout = {cfg.arm_timeout} s "
                        f"(is the emulator running with --peer {cfg.local_host}:"
                        f"{cfg.local_port}?)")

    def exchange(self, tau1: float, tau2: float, t_next: float = 0.0) -> wire.State:
        """Send the torque command ``tau1, tau2`` [N.m]; return the state of robot step ``j``
        (or newer; the newest held sample after a miss).

        ``t_next`` (the FMU time at the end of the step) is not needed by a live link.
        """
        cfg, hl = self.cfg, self.health
        if self.trip_reason:
            raise LinkError(f"the link tripped earlier and the robot was disarmed: "
                            f"{self.trip_reason}")
        if not (math.isfinite(tau1) and math.isfinite(tau2)):
            raise LinkError(f"torque command (tau1, tau2) = ({tau1!r}, {tau2!r}) N.m is not "
                            f"finite; nothing was sent")
        if cfg.on_timeout == ZERO and not hl.link_ok:
            tau1 = tau2 = 0.0
        now = time.monotonic_ns()
        self._send(wire.encode_command(self._next_seq(), now, self.rx.peer_t_send, tau1, tau2,
                                       key=self.key))
        self.n_exchanges += 1
        self.t_cmd0 = self.t_cmd0 or now
        target = self.n_exchanges  # robot step at the end of this communication step

        def done(f):
            return f.payload.step >= target

        ahead = self.state.step >= target  # the robot is ahead: take what is queued
        f, t = self._receive(now if ahead else now + round(cfg.recv_timeout * 1e9),
                             self._this_session, done)
        if f is not None:
            self._take(f, t)
        self._check_integrity()
        on_time = self.state.step >= target
        if not on_time:
            hl.deadline_overruns += 1
        self._update_health(on_time, time.monotonic_ns())
        if not on_time and cfg.on_timeout == ERROR and hl.misses >= cfg.max_misses:
            raise LinkError(f"{hl.misses} consecutive steps without a state frame within "
                            f"recv_timeout = {cfg.recv_timeout} s (max_misses = "
                            f"{cfg.max_misses}, on_timeout = 2)")
        if hl.late_steps > cfg.max_late_steps:
            self._trip()
        if hl.sample_age > cfg.max_sample_age:
            raise LinkError(f"sample_age = {hl.sample_age:.4g} s exceeds max_sample_age = "
                            f"{cfg.max_sample_age} s: the link to {cfg.endpoint_host}:"
                            f"{cfg.endpoint_port} is down")
        if hl.safe_state:
            why = "watchdog tripped" if self.state.status & wire.ST_WATCHDOG else "disarmed"
            raise LinkError(f"the robot reports its safe state ({why}, status = "
                            f"0x{self.state.status:02x}); it needs a new arm (re-initialise)")
        return self.state

    def _trip(self) -> None:
        """Latency limit exceeded: disarm the robot now (safe state), latch, fail the step."""
        cfg, hl = self.cfg, self.health
        hl.latency_trips += 1
        if self.t_echo >= self.t_cmd0:
            parts = f"rtt = {hl.rtt * 1e3:.1f} ms + sample_age = {hl.sample_age * 1e3:.1f} ms"
        else:
            parts = "no state reflects a command yet: the time since the first one left"
        self.trip_reason = (
            f"loop latency = {hl.latency * 1e3:.1f} ms ({parts}) exceeded the limit max_rtt = "
            f"{cfg.max_rtt * 1e3:g} ms on {hl.late_steps} consecutive steps (max_late_steps = "
            f"{cfg.max_late_steps}) at step {self.n_exchanges}")
        self._disarm()
        raise LinkError(self.trip_reason + "; the robot was disarmed (safe state, brakes)")

    def _disarm(self) -> None:
        """Three copies of one disarm frame (best effort: the robot's watchdog backs it)."""
        frame = wire.encode_arm(self._next_seq(), time.monotonic_ns(), self.rx.peer_t_send,
                                False, key=self.key)
        for _ in range(3):
            self._send(frame)

    def _check_integrity(self) -> None:
        """Keyed link: a hostile frame here, or a robot that saw one (``ST_INTEGRITY``),
        disarms the robot, latches and fails the step (every later step fails too)."""
        if self.key is None:
            return
        robot = self.state is not None and self.state.status & wire.ST_INTEGRITY
        if not (self.rx.hostile or robot):
            return
        seen = ", ".join(f"{k} {v}" for k, v in self.rx.rejected.items() if v and k not in (
            "wrong_peer",))
        where = (f"the stub rejected frames from {self.cfg.endpoint_host}:"
                 f"{self.cfg.endpoint_port} ({seen})" if self.rx.hostile else
                 "the robot rejected forged, replayed or malformed commands (ST_INTEGRITY)")
        self.trip_reason = (f"link integrity: {where}; an authenticated link stops on the "
                            f"first hostile frame")
        self._disarm()
        raise LinkError(self.trip_reason + "; the robot was disarmed (safe state, brakes)")

    def _take(self, f, t_recv: int) -> None:
        """Make frame ``f`` (received at ``t_recv`` [ns]) the current sample."""
        self.state, self.t_recv, self.sample_seq = f.payload, t_recv, f.seq
        if f.t_echo:
            self.t_echo = f.t_echo
            self.health.rtt = (t_recv - f.t_echo) * 1e-9

    def _update_health(self, on_time: bool, now_ns: int) -> None:
        hl, st = self.health, self.state
        hl.link_ok = on_time
        hl.misses = 0 if on_time else hl.misses + 1
        hl.sample_age = (now_ns - self.t_recv) * 1e-9
        # until a sample reflects the first command (it echoes the arm), the latency is the
        # time since that command left: a lower bound, not the wait since the arm
        hl.latency = (now_ns - max(self.t_echo or self.t_recv, self.t_cmd0)) * 1e-9
        hl.late_steps = hl.late_steps + 1 if hl.latency > self.cfg.max_rtt else 0
        hl.seq = self.sample_seq
        hl.frames_lost = self.rx.lost - self.lost0
        hl.frames_rejected = self.rx.rejected_total
        hl.safe_state = bool(st.status & wire.ST_SAFE)

    def close(self) -> None:
        """Disarm the robot (best effort, three copies of one frame) and close the socket."""
        if self.sock is None:
            return
        self._disarm()
        self.sock.close()
        self.sock = None


def _float(text: str, name: str, row: int) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise LinkError(f"replay file row {row}: {name} = {text!r} is not a finite number")
    return v


class ReplayLink:
    """Plays back recorded states from a CSV (columns ``time`` [s] and plant output names;
    missing outputs read as 0). Output at FMU time ``t`` is the linear interpolation at file
    time ``time[0] + (t - t_start)``; commands are ignored (the recording is open loop)."""

    REQUIRED = ("time", "theta1", "theta2", "dtheta1", "dtheta2")

    def __init__(self, cfg: LinkConfig, t_start: float = 0.0):
        self.cfg = cfg
        self.t_start = t_start
        self.health = Health()
        self.rows: list[tuple] = []
        self.names = [s.name for s in PLANT_OUTPUTS]
        self.i_sat = 1 + self.names.index("saturated")  # column in a row (time first)
        self.i = 0

    def open(self) -> wire.State:
        """Read and validate the file; return the first recorded state."""
        path = self.cfg.replay_file
        try:
            with open(path, newline="") as fh:
                r = csv.reader(fh)
                head = next(r, [])
                missing = [c for c in self.REQUIRED if c not in head]
                if missing:
                    raise LinkError(f"replay file {path!r} lacks column(s) {missing}; it "
                                    f"needs {list(self.REQUIRED)}")
                cols = ["time", *self.names]
                idx = [head.index(c) if c in head else None for c in cols]
                for n, row in enumerate(r, start=2):
                    self.rows.append(tuple(0.0 if j is None else _float(row[j], c, n)
                                           for c, j in zip(cols, idx)))
        except OSError as exc:
            raise LinkError(f"replay_file = {path!r} cannot be read: {exc}") from None
        except IndexError:
            raise LinkError(f"replay file {path!r}: a row has fewer columns than its header")\
                from None
        if len(self.rows) < 2:
            raise LinkError(f"replay file {path!r} has {len(self.rows)} rows; at least 2 needed")
        for n in range(1, len(self.rows)):
            if not self.rows[n][0] > self.rows[n - 1][0]:
                raise LinkError(f"replay file {path!r}: time must increase strictly; row "
                                f"{n + 2} has time = {self.rows[n][0]} after "
                                f"{self.rows[n - 1][0]}")
        self.health.link_ok = True
        return self._state(self.rows[0])

    def _state(self, row) -> wire.State:
        v = dict(zip(self.names, row[1:]))
        status = wire.ST_SATURATED if v["saturated"] else 0
        return wire.State(v["theta1"], v["theta2"], v["dtheta1"], v["dtheta2"], v["tau_st"],
                          v["tau1_applied"], v["tau2_applied"], v["v_head"], v["v_head_x"],
                          self.i, 0, status, 0)

    def exchange(self, tau1: float, tau2: float, t_next: float = 0.0) -> wire.State:
        """Recorded state at FMU time ``t_next`` [s] (interpolated); commands ignored."""
        rows = self.rows
        t = rows[0][0] + (t_next - self.t_start)
        if t > rows[-1][0] + 1e-9:
            raise LinkError(f"replay file {self.cfg.replay_file!r} ends at time = "
                            f"{rows[-1][0]} s; the step asks for {t} s")
        while self.i + 2 < len(rows) and rows[self.i + 1][0] <= t:
            self.i += 1
        a, b = rows[self.i], rows[self.i + 1]
        w = min(1.0, max(0.0, (t - a[0]) / (b[0] - a[0])))
        row = [x + w * (y - x) for x, y in zip(a, b)]
        row[self.i_sat] = a[self.i_sat]  # a flag: held, not interpolated
        self.health.seq = self.i
        return self._state(row)

    def close(self) -> None:
        """Nothing to release."""
