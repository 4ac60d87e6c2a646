"""Real-time robot emulator: golfrig's plant dynamics behind the HIL wire format, at 1 kHz.

Run it as a separate process (``python -m rigs.hil.emulator`` or ``golfrig hw-emulator``).
Every period ``h`` (tick ``k``, deadline ``t0 + k*h`` paced by :class:`rigs.cosim.realtime.Pacer`):

1. drain the socket: decode every datagram (:class:`rigs.hil.wire.Receiver`; only the
   configured peer is accepted, everything else is counted and dropped) and act on it;
2. watchdog: running and no valid command for longer than ``watchdog`` -> SAFE STATE;
3. choose the motor torque held over ``[t_k, t_k + h)``:
   running: the latest command, saturated by :func:`fmu_src.model.dynamics.saturate` and
   slew-limited to ``tau*_rate_max * h`` around the torque of the tick before (the robot
   enforces its own limits whatever it receives; the first tick of a run starts from the
   command itself); safe: the brake torque ``saturate(-D1 dtheta1, -D2 dtheta2)``;
   holding: zero torque and the state frozen;
4. send one state frame to the peer: the state ``x_k``, the torque just chosen, status bits;
5. advance ``x_{k+1} = rk4(x_k, tau, h)`` (:func:`fmu_src.model.integrate.rk4`, ``substeps``).

So a command that arrives between ticks ``k-1`` and ``k`` acts from tick ``k`` on: a loop
closed through the emulator has one period of transport delay compared with
:func:`rigs.plan.reference.simulate_sampled` (a real robot cannot apply a torque retroactively).

Session life cycle (docs/hil-wire-format.md): the emulator starts DISARMED (safe state).
An arm frame resets the state to the start posture of :func:`fmu_src.model.params.plant_setup`
(address posture plus the ``dtheta1_0`` push), clears the safe state and HOLDS that state
(``ST_HOLDING``) until the first command, which starts the run (``step`` 0) and the watchdog.
The HIL stub FMU sends the arm frame during its initialisation. A watchdog trip latches the
safe state until the next arm frame; commands alone never leave it. A disarm frame, or no
first command within ``hold_timeout``, also enters the safe state.

With a shared key (``--key FILE``, :func:`rigs.hil.wire.load_key`) every frame is
authenticated (HMAC-SHA256) both ways, and the first hostile frame from the peer's address
(forged, replayed from an earlier session, malformed, duplicated or out of order:
:attr:`rigs.hil.wire.Receiver.hostile`) latches the safe state with ``ST_INTEGRITY`` until
the next arm. Without a key the link is unauthenticated (loopback only) and the emulator
says so on stderr.
"""

from __future__ import annotations

import argparse
import csv
import ipaddress
import math
import sys
import time
from dataclasses import dataclass, field

from fmu_src.model.dynamics import saturate
from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.kinematics import club_head
from fmu_src.model.params import PLANT_SETUP_TABLE, PLANT_TABLE, plant_params, plant_setup
from fmu_src.model.stops import stop_torque
from rigs.cosim.realtime import DEFAULT_SPIN, Pacer
from rigs.hil import procs, wire

DEFAULT_PORT = 47000
DEFAULT_PEER = ("127.0.0.1", 47001)
#: Most datagrams handled per tick (bounds the work of one tick under a flood).
MAX_DRAIN = 64
#: Most log rows kept in memory.
MAX_LOG_ROWS = 2_000_000

LOG_FIELDS = ("time", "step", "seq", "t_ns", "theta1", "theta2", "dtheta1", "dtheta2",
              "tau_st", "v_head", "v_head_x", "tau1_applied", "tau2_applied", "saturated",
              "status", "cmd_seq")


@dataclass(frozen=True)
class EmulatorConfig:
    """Emulator settings.

    bind, port : local address (default 127.0.0.1:47000); peer : (host, port) of the stub
    period : float [s] tick; watchdog : float [s] command timeout
    brake_damping : (D1, D2) [N.m.s/rad] of the safe-state brake torque -D dq
    hold_timeout : float [s] longest wait for the first command after an arm
    duration : float [s] run limit; spin : float [s] Pacer spin window
    plant, setup : PlantParams, PlantSetup of the emulated robot; log : CSV path or None
    key : bytes or None, the shared link key (None: unauthenticated, loopback only)
    """

    bind: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    peer: tuple = DEFAULT_PEER
    period: float = 1e-3
    watchdog: float = 0.05
    brake_damping: tuple = (20.0, 2.0)
    hold_timeout: float = 5.0
    duration: float = 60.0
    spin: float = DEFAULT_SPIN
    plant: object = field(default_factory=plant_params)
    setup: object = field(default_factory=plant_setup)
    log: str | None = None
    key: bytes | None = field(default=None, repr=False)

    def __post_init__(self):
        try:
            ipaddress.IPv4Address(self.bind)
        except ValueError:
            raise ValueError(f"bind = {self.bind!r} must be an IPv4 address, e.g. "
                             "127.0.0.1") from None
        wire.check_port(self.port, "port")
        wire.parse_endpoint(f"{self.peer[0]}:{self.peer[1]}", "peer")
        for name, lo, hi in (("period", 1e-5, 1.0), ("watchdog", 1e-4, 60.0),
                             ("hold_timeout", 1e-3, 3600.0), ("duration", 0.0, 86400.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} s is outside the allowed range [{lo}, {hi}] s")
        if not (isinstance(self.spin, (int, float)) and 0.0 <= self.spin <= self.period):
            raise ValueError(f"spin = {self.spin!r} s is outside the allowed range "
                             f"[0, period = {self.period}] s")
        if len(self.brake_damping) != 2 or not all(0.0 <= d <= 1e4 for d in self.brake_damping):
            raise ValueError(f"brake_damping = {self.brake_damping!r} N.m.s/rad must be two "
                             f"values in [0, 10000]")


def start_state(setup) -> tuple[float, float, float, float]:
    """The start state of a session [rad, rad, rad/s, rad/s] (address posture + push)."""
    return setup.theta1_0, setup.theta2_0, setup.dtheta1_0, setup.dtheta2_0


class Emulator:
    """One emulated robot bound to a UDP socket; :meth:`run` is the real-time loop.

    After :meth:`run`, :attr:`summary` holds the counters (also printed by ``main``).
    """

    def __init__(self, cfg: EmulatorConfig):
        self.cfg = cfg
        self.sock = wire.udp_socket(cfg.bind, cfg.port)
        self.summary: dict = {}

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def run(self, should_stop=lambda: False) -> dict:
        """Run until ``cfg.duration`` has elapsed or ``should_stop()`` is true; return the
        summary dict (rejections by reason, watchdog events, lateness statistics).

        Each tick is the module's five steps: :meth:`_drain` (acting on each frame with
        :meth:`_act`), :meth:`_watchdog`, :meth:`_torque`, :meth:`_send_state` (and the log
        row) and :meth:`_advance`."""
        cfg = self.cfg
        h = cfg.period
        n_sub = substeps(h, cfg.setup.h_int_max)
        rx = wire.Receiver(peer=cfg.peer, resync_type=wire.ARM, key=cfg.key)
        pacer = Pacer(h, spin=cfg.spin)
        log: list | None = [] if cfg.log else None
        r = _RunState(cfg)
        n_ticks = max(1, math.ceil(cfg.duration / h - 1e-9))

        t0 = pacer.start()
        for k in range(1, n_ticks + 1):
            if should_stop():
                break
            pacer.wait_until(k)
            now = time.monotonic_ns()
            self._drain(r, rx, now)
            self._watchdog(r, now)
            tau1, tau2, sat = self._torque(r)
            r.tau_prev = (tau1, tau2) if r.running_once and not (r.safe or r.holding) else None
            measured = self._send_state(r, rx, tau1, tau2, sat)
            if log is not None and r.running_once and len(log) < MAX_LOG_ROWS:
                log.append(((k * h), r.step, r.seq, now, *measured, r.cmd_seq))
            if not r.holding:
                self._advance(r, tau1, tau2, n_sub, now)

        for e in r.events:
            e["t_s"] = (e["t_ns"] - t0) * 1e-9
        self.summary = dict(event="summary", ticks=pacer.steps, frames_sent=r.seq,
                            accepted=rx.accepted, lost=rx.lost, rejected=dict(rx.rejected),
                            counts=r.counts, events=r.events, lateness=pacer.stats(),
                            log=cfg.log, auth="hmac-sha256" if cfg.key else "none",
                            hostile=rx.hostile)
        if log is not None:
            write_log(cfg.log, log)
        return self.summary

    def _drain(self, r: _RunState, rx: wire.Receiver, now: int) -> None:
        """1. Drain the socket: decode every datagram (at most :data:`MAX_DRAIN`) and act on
        each frame the receiver accepts."""
        sock = self.sock
        for _ in range(MAX_DRAIN):
            try:
                data, addr = sock.recvfrom(wire.MAX_AUTH_FRAME + 64)
            except BlockingIOError:
                break
            except OSError:  # e.g. ICMP port unreachable from an earlier send
                r.counts["recv_errors"] += 1
                continue
            f = rx.accept(data, addr)
            if f is not None:
                self._act(r, f, now)
            elif self.cfg.key is not None and rx.hostile > r.hostile:
                r.hostile = rx.hostile
                if not r.integrity:
                    r.events.append(dict(event="integrity", t_ns=now,
                                         rejected=dict(rx.rejected)))
                r.safe = r.integrity = True  # latched until the next arm

    def _act(self, r: _RunState, f, now: int) -> None:
        """Act on one accepted frame: a command (ignored unless armed and not safe; the
        first one of a session starts the run), an arm or disarm, a heartbeat."""
        counts = r.counts
        if f.type == wire.COMMAND:
            counts["commands"] += 1
            if r.safe or not r.armed:
                counts["ignored_commands"] += 1
                return
            r.cmd, r.cmd_seq, r.t_cmd = (f.payload.tau1, f.payload.tau2), f.seq, now
            if r.holding:
                r.holding, r.step = False, 0
                r.running_once = True
                r.events.append(dict(event="run", t_ns=now))
        elif f.type == wire.ARM and f.payload.arm:
            counts["arms"] += 1
            r.x = start_state(self.cfg.setup)
            r.armed, r.holding, r.safe, r.tripped, r.fault = True, True, False, False, False
            r.integrity = False
            r.running_once = False
            r.arm_seq, r.step, r.cmd, r.cmd_seq, r.t_arm = f.seq, 0, (0.0, 0.0), 0, now
            r.events.append(dict(event="arm", t_ns=now, arm_seq=f.seq))
        elif f.type == wire.ARM:
            counts["disarms"] += 1
            r.armed, r.holding, r.safe = False, False, True
            r.events.append(dict(event="disarm", t_ns=now))
        elif f.type == wire.HEARTBEAT:
            counts["heartbeats"] += 1
        else:
            counts["other"] += 1

    @staticmethod
    def _watchdog(r: _RunState, now: int) -> None:
        """2. Watchdog and hold timeout: armed and holding past ``hold_timeout`` -> safe
        (disarmed); running without a command for longer than ``watchdog`` -> safe
        (tripped, latched until the next arm)."""
        if r.armed and not r.safe:
            if r.holding and now - r.t_arm > r.hold_ns:
                r.armed, r.holding, r.safe = False, False, True
                r.events.append(dict(event="hold_timeout", t_ns=now))
            elif not r.holding and now - r.t_cmd > r.wd_ns:
                r.safe = r.tripped = True
                r.events.append(dict(event="watchdog", t_ns=now, t_last_cmd_ns=r.t_cmd,
                                     latency_s=(now - r.t_cmd) * 1e-9, step=r.step,
                                     last_cmd_seq=r.cmd_seq))

    def _torque(self, r: _RunState) -> tuple[float, float, bool]:
        """3. The torque held over the coming period: safe: the brake torque; holding:
        zero; running: the latest command; both saturated by the robot's own limits, the
        command also slew-limited around the torque of the tick before."""
        p = self.cfg.plant
        if r.safe:
            d1, d2 = self.cfg.brake_damping
            return saturate(-d1 * r.x[2], -d2 * r.x[3], p)
        if r.holding:
            return 0.0, 0.0, False
        t1, t2, sat = saturate(r.cmd[0], r.cmd[1], p)
        if r.tau_prev is not None:  # slew: |tau - tau_prev| <= rate_max * h (+ rounding)
            h = self.cfg.period * (1.0 + 1e-9)
            s1, s2 = slew_limit(t1, r.tau_prev[0], p.tau1_rate_max * h), slew_limit(
                t2, r.tau_prev[1], p.tau2_rate_max * h)
            sat = sat or s1 != t1 or s2 != t2
            t1, t2 = s1, s2
        return t1, t2, sat

    def _send_state(self, r: _RunState, rx: wire.Receiver, tau1: float, tau2: float,
                    sat: bool) -> tuple:
        """4. One state frame to the peer: the state ``x_k``, the torque just chosen,
        status bits. Returns the log row's columns from ``theta1`` to ``status``."""
        p = self.cfg.plant
        th1, th2, dth1, dth2 = r.x
        status = ((wire.ST_SAFE if r.safe else 0) | (wire.ST_SATURATED if sat else 0)
                  | (wire.ST_WATCHDOG if r.tripped else 0) | (wire.ST_ARMED if r.armed else 0)
                  | (wire.ST_HOLDING if r.holding else 0) | (wire.ST_FAULT if r.fault else 0)
                  | (wire.ST_INTEGRITY if r.integrity else 0))
        tau_st = stop_torque(th2, dth2, p)
        _, _, vx, vy = club_head(th1, th2, dth1, dth2, p)
        v_head = math.hypot(vx, vy)
        r.seq += 1
        state = wire.State(th1, th2, dth1, dth2, tau_st, tau1, tau2, v_head, vx, r.step,
                           r.arm_seq, status, rx.rejected_total)
        try:
            self.sock.sendto(wire.encode_state(r.seq, time.monotonic_ns(), rx.peer_t_send,
                                               state, wire.FLAG_EMULATED, self.cfg.key),
                             self.cfg.peer)
        except OSError:
            r.counts["send_errors"] += 1
        return th1, th2, dth1, dth2, tau_st, v_head, vx, tau1, tau2, int(sat), status

    def _advance(self, r: _RunState, tau1: float, tau2: float, n_sub: int, now: int) -> None:
        """5. Advance ``x_{k+1} = rk4(x_k, tau, h)``; a state that leaves the finite floats
        is a fault: the start state, safe."""
        try:
            r.x = rk4(r.x, tau1, tau2, self.cfg.plant, self.cfg.period, n_sub)
        except (ValueError, OverflowError):  # an RK4 stage left the finite floats
            r.x = (math.nan,) * 4
        r.step += 1
        if not all(math.isfinite(v) for v in r.x):
            r.counts["faults"] += 1
            r.x = start_state(self.cfg.setup)
            r.fault = r.safe = True
            r.events.append(dict(event="fault", t_ns=now))


class _RunState:
    """What :meth:`Emulator.run` carries from tick to tick: the robot's state ``x``, the
    session's flags (armed, holding, safe, tripped, fault), the latest command, the frame
    counters and the events; and the watchdog and hold timeouts in ns."""

    __slots__ = ("x", "armed", "holding", "tripped", "fault", "safe", "running_once",
                 "arm_seq", "step", "cmd", "cmd_seq", "t_cmd", "t_arm", "seq", "counts",
                 "events", "wd_ns", "hold_ns", "tau_prev", "hostile", "integrity")

    def __init__(self, cfg: EmulatorConfig):
        self.x = start_state(cfg.setup)
        self.armed = self.holding = self.tripped = self.fault = False
        self.safe = True
        self.running_once = False     # a run has started in this session (for the log)
        self.arm_seq = 0
        self.step = 0
        self.cmd = (0.0, 0.0)
        self.cmd_seq = 0
        self.t_cmd = self.t_arm = 0
        self.seq = 0
        self.counts = dict(commands=0, arms=0, disarms=0, heartbeats=0, other=0,
                           ignored_commands=0, send_errors=0, recv_errors=0, faults=0)
        self.events: list[dict] = []
        self.wd_ns, self.hold_ns = round(cfg.watchdog * 1e9), round(cfg.hold_timeout * 1e9)
        self.tau_prev = None          # torque applied on the tick before, while running
        self.hostile = 0              # hostile rejections seen (keyed links)
        self.integrity = False        # safe state latched by a hostile frame


def slew_limit(tau: float, prev: float, step: float) -> float:
    """``tau`` moved at most ``step`` [N.m] away from ``prev``: the drive's slew limit."""
    return min(max(tau, prev - step), prev + step)


def write_log(path, rows) -> None:
    """Write the per-tick log (:data:`LOG_FIELDS`) as CSV; it is also a stub replay file.
    Atomic (:func:`rigs.outputs.atomic.atomic_path`): a reader sees the old log or the whole
    new one."""
    from rigs.outputs.atomic import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(LOG_FIELDS)
        w.writerows(rows)


def read_log(path) -> dict[str, list]:
    """Read an emulator log back: column name -> list of float values."""
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        head = next(r)
        cols = {name: [] for name in head}
        for row in r:
            for name, v in zip(head, row):
                cols[name].append(float(v))
    return cols


# ---------------------------------------------------------------------------------- CLI

def _overrides(items, table, what):
    names = {p.name for p in table}
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or name not in names:
            raise ValueError(f"{what} override {item!r} must be NAME=VALUE with NAME one of "
                             f"{sorted(names)}")
        out[name] = value
    return out


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The emulator's command-line options."""
    ap.add_argument("--bind", default="127.0.0.1", help="local IPv4 address (default loopback)")
    ap.add_argument("--port", type=int, default=DEFAULT_PORT, help="local UDP port")
    ap.add_argument("--peer", default="%s:%d" % DEFAULT_PEER,
                    help="HOST:PORT of the only peer accepted (the HIL stub)")
    ap.add_argument("--period", type=float, default=1e-3, help="tick period [s]")
    ap.add_argument("--watchdog", type=float, default=0.05, help="command timeout [s]")
    ap.add_argument("--brake-damping", type=float, nargs=2, default=(20.0, 2.0),
                    metavar=("D1", "D2"), help="safe-state brake damping [N.m.s/rad]")
    ap.add_argument("--hold-timeout", type=float, default=5.0,
                    help="longest wait for the first command after an arm [s]")
    ap.add_argument("--duration", type=float, default=60.0, help="run limit [s]")
    ap.add_argument("--spin", type=float, default=DEFAULT_SPIN, help="pacer spin window [s]")
    ap.add_argument("--variant", choices=("light", "heavy"), default="light",
                    help="plant parameter set (docs/model.md)")
    ap.add_argument("--param", action="append", metavar="NAME=VALUE",
                    help="plant parameter override (repeatable), SI units")
    ap.add_argument("--setup", action="append", metavar="NAME=VALUE",
                    help="start state / integrator override (repeatable), SI units")
    ap.add_argument("--key", default=None, metavar="FILE",
                    help="shared link key file (HMAC-SHA256, docs/hil-wire-format.md); the "
                    "stub's key_file must name the same key. Without it the link is "
                    "unauthenticated: loopback only")
    ap.add_argument("--log", default=None,
                    help="write a per-tick CSV log (replayable) when the run ends; checked "
                    "writable at start (exit 2 if not)")


def config_from_args(args) -> EmulatorConfig:
    """Build a validated :class:`EmulatorConfig` from parsed arguments (``--log`` is checked
    writable here, before the run, not when it ends)."""
    if args.log:
        from rigs.outputs.atomic import writable_file
        writable_file(args.log, "--log")
    plant = plant_params(variant=args.variant, **_overrides(args.param, PLANT_TABLE, "--param"))
    setup = plant_setup(**_overrides(args.setup, PLANT_SETUP_TABLE, "--setup"))
    try:
        key = wire.load_key(args.key) if args.key else None
    except wire.KeyFileError as e:
        raise ValueError(f"--key: {e}") from None
    return EmulatorConfig(bind=args.bind, port=args.port,
                          peer=wire.parse_endpoint(args.peer, "--peer"), period=args.period,
                          watchdog=args.watchdog, brake_damping=tuple(args.brake_damping),
                          hold_timeout=args.hold_timeout, duration=args.duration,
                          spin=args.spin, plant=plant, setup=setup, log=args.log, key=key)


def run_cli(args) -> int:
    """Entry point of ``golfrig hw-emulator``: run, print JSON lines (ready, summary)."""
    try:
        cfg = config_from_args(args)
        emu = Emulator(cfg)
    except (ValueError, OSError) as exc:
        print(f"hw-emulator: {exc}", file=sys.stderr)
        return 2
    auth = "hmac-sha256" if cfg.key else "none"
    if cfg.key is None:
        print("hw-emulator: no --key: the link is unauthenticated (anyone who can reach "
              f"{cfg.bind}:{emu.sock.getsockname()[1]} from {cfg.peer[0]}:{cfg.peer[1]} "
              "commands the robot); fit for loopback only", file=sys.stderr)
    return procs.serve(dict(bind=cfg.bind, port=emu.sock.getsockname()[1],
                            peer=list(cfg.peer), period=cfg.period, auth=auth), emu.run,
                       emu.close)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rigs.hil.emulator",
                                 description=__doc__.split("\n\n")[0])
    add_arguments(ap)
    return run_cli(ap.parse_args(argv))


# ------------------------------------------------------------- subprocess helper

def spawn_emulator(port: int, peer_port: int, *args, timeout: float = 20.0,
                   duration: float = 30.0):
    """Start an emulator on 127.0.0.1:``port`` talking to 127.0.0.1:``peer_port``."""
    return procs.spawn_module("rigs.hil.emulator",
                              ["--port", port, "--peer", f"127.0.0.1:{peer_port}",
                               "--duration", duration, *args], timeout)


if __name__ == "__main__":
    sys.exit(main())
