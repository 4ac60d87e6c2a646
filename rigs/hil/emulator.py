"""Real-time robot emulator: golfrig's plant dynamics behind the HIL wire format, at 1 kHz.

Run it as a separate process (``python -m rigs.hil.emulator`` or ``golfrig hw-emulator``).
Every period ``h`` (tick ``k``, deadline ``t0 + k*h`` paced by :class:`rigs.cosim.realtime.Pacer`):

1. drain the socket: decode every datagram (:class:`rigs.hil.wire.Receiver`; only the
   configured peer is accepted, everything else is counted and dropped) and act on it;
2. watchdog: running and no valid command for longer than ``watchdog`` -> SAFE STATE;
3. choose the motor torque held over ``[t_k, t_k + h)``:
   running: the latest command, saturated by :func:`fmu_src.model.dynamics.saturate` (the robot
   enforces its own limits); safe: the brake torque ``saturate(-D1 dtheta1, -D2 dtheta2)``;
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
        summary dict (rejections by reason, watchdog events, lateness statistics)."""
        cfg, p, sock = self.cfg, self.cfg.plant, self.sock
        h = cfg.period
        n_sub = substeps(h, cfg.setup.h_int_max)
        d1, d2 = cfg.brake_damping
        wd_ns, hold_ns = round(cfg.watchdog * 1e9), round(cfg.hold_timeout * 1e9)
        rx = wire.Receiver(peer=cfg.peer, resync_type=wire.ARM)
        pacer = Pacer(h, spin=cfg.spin)
        log: list | None = [] if cfg.log else None
        events: list[dict] = []
        counts = dict(commands=0, arms=0, disarms=0, heartbeats=0, other=0,
                      ignored_commands=0, send_errors=0, recv_errors=0, faults=0)

        x = start_state(cfg.setup)
        armed = holding = tripped = fault = False
        safe = True
        running_once = False          # a run has started in this session (for the log)
        arm_seq = 0
        step = 0
        cmd = (0.0, 0.0)
        cmd_seq = 0
        t_cmd = t_arm = 0
        seq = 0
        n_ticks = max(1, math.ceil(cfg.duration / h - 1e-9))

        t0 = pacer.start()
        for k in range(1, n_ticks + 1):
            if should_stop():
                break
            pacer.wait_until(k)
            now = time.monotonic_ns()
            for _ in range(MAX_DRAIN):  # 1. drain
                try:
                    data, addr = sock.recvfrom(wire.MAX_FRAME + 64)
                except BlockingIOError:
                    break
                except OSError:  # e.g. ICMP port unreachable from an earlier send
                    counts["recv_errors"] += 1
                    continue
                f = rx.accept(data, addr)
                if f is None:
                    continue
                if f.type == wire.COMMAND:
                    counts["commands"] += 1
                    if safe or not armed:
                        counts["ignored_commands"] += 1
                        continue
                    cmd, cmd_seq, t_cmd = (f.payload.tau1, f.payload.tau2), f.seq, now
                    if holding:
                        holding, step = False, 0
                        running_once = True
                        events.append(dict(event="run", t_ns=now))
                elif f.type == wire.ARM and f.payload.arm:
                    counts["arms"] += 1
                    x = start_state(cfg.setup)
                    armed, holding, safe, tripped, fault = True, True, False, False, False
                    running_once = False
                    arm_seq, step, cmd, cmd_seq, t_arm = f.seq, 0, (0.0, 0.0), 0, now
                    events.append(dict(event="arm", t_ns=now, arm_seq=f.seq))
                elif f.type == wire.ARM:
                    counts["disarms"] += 1
                    armed, holding, safe = False, False, True
                    events.append(dict(event="disarm", t_ns=now))
                elif f.type == wire.HEARTBEAT:
                    counts["heartbeats"] += 1
                else:
                    counts["other"] += 1
            # 2. watchdog and hold timeout
            if armed and not safe:
                if holding and now - t_arm > hold_ns:
                    armed, holding, safe = False, False, True
                    events.append(dict(event="hold_timeout", t_ns=now))
                elif not holding and now - t_cmd > wd_ns:
                    safe = tripped = True
                    events.append(dict(event="watchdog", t_ns=now, t_last_cmd_ns=t_cmd,
                                       latency_s=(now - t_cmd) * 1e-9, step=step,
                                       last_cmd_seq=cmd_seq))
            # 3. torque held over the coming period
            th1, th2, dth1, dth2 = x
            if safe:
                tau1, tau2, sat = saturate(-d1 * dth1, -d2 * dth2, p)
            elif holding:
                tau1, tau2, sat = 0.0, 0.0, False
            else:
                tau1, tau2, sat = saturate(cmd[0], cmd[1], p)
            status = ((wire.ST_SAFE if safe else 0) | (wire.ST_SATURATED if sat else 0)
                      | (wire.ST_WATCHDOG if tripped else 0) | (wire.ST_ARMED if armed else 0)
                      | (wire.ST_HOLDING if holding else 0) | (wire.ST_FAULT if fault else 0))
            # 4. state frame
            tau_st = stop_torque(th2, dth2, p)
            _, _, vx, vy = club_head(th1, th2, dth1, dth2, p)
            v_head = math.hypot(vx, vy)
            seq += 1
            state = wire.State(th1, th2, dth1, dth2, tau_st, tau1, tau2, v_head, vx, step,
                               arm_seq, status, rx.rejected_total)
            try:
                sock.sendto(wire.encode_state(seq, time.monotonic_ns(), rx.peer_t_send, state,
                                              wire.FLAG_EMULATED), cfg.peer)
            except OSError:
                counts["send_errors"] += 1
            if log is not None and running_once and len(log) < MAX_LOG_ROWS:
                log.append(((k * h), step, seq, now, th1, th2, dth1, dth2, tau_st, v_head, vx,
                            tau1, tau2, int(sat), status, cmd_seq))
            # 5. advance
            if not holding:
                try:
                    x = rk4(x, tau1, tau2, p, h, n_sub)
                except (ValueError, OverflowError):  # an RK4 stage left the finite floats
                    x = (math.nan,) * 4
                step += 1
                if not all(math.isfinite(v) for v in x):
                    counts["faults"] += 1
                    x = start_state(cfg.setup)
                    fault = safe = True
                    events.append(dict(event="fault", t_ns=now))

        for e in events:
            e["t_s"] = (e["t_ns"] - t0) * 1e-9
        self.summary = dict(event="summary", ticks=pacer.steps, frames_sent=seq,
                            accepted=rx.accepted, lost=rx.lost, rejected=dict(rx.rejected),
                            counts=counts, events=events, lateness=pacer.stats(),
                            log=cfg.log)
        if log is not None:
            write_log(cfg.log, log)
        return self.summary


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
    return EmulatorConfig(bind=args.bind, port=args.port,
                          peer=wire.parse_endpoint(args.peer, "--peer"), period=args.period,
                          watchdog=args.watchdog, brake_damping=tuple(args.brake_damping),
                          hold_timeout=args.hold_timeout, duration=args.duration,
                          spin=args.spin, plant=plant, setup=setup, log=args.log)


def run_cli(args) -> int:
    """Entry point of ``golfrig hw-emulator``: run, print JSON lines (ready, summary)."""
    try:
        cfg = config_from_args(args)
        emu = Emulator(cfg)
    except (ValueError, OSError) as exc:
        print(f"hw-emulator: {exc}", file=sys.stderr)
        return 2
    return procs.serve(dict(bind=cfg.bind, port=emu.sock.getsockname()[1],
                            peer=list(cfg.peer), period=cfg.period), emu.run, emu.close)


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
