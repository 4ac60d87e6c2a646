"""Fault injection: a small UDP proxy between the HIL stub and the robot (or its emulator).

::

    stub (client) <-> [listen socket | proxy | upstream socket] <-> robot (server)

The stub's endpoint is the proxy's ``listen`` address; the robot's ``--peer`` is the proxy's
``upstream`` address. Datagrams are accepted only from the configured client and server
addresses (others are counted and dropped; the proxy is never an open relay). Each datagram
in a faulted direction, independently, with a seeded :class:`random.Random`:

1. is dropped with probability ``loss``;
2. has one random bit flipped with probability ``corrupt`` (the CRC-32 must catch it);
3. is released after ``delay + U(0, jitter)`` seconds, plus ``reorder_delay`` with
   probability ``reorder`` (so later datagrams overtake it);
4. is sent a second time, at the same release time, with probability ``duplicate``.

The queue holds at most ``max_queue`` datagrams (overflow is counted as dropped) and the
proxy stops after ``duration`` seconds or ``max_packets`` datagrams received. Run it as
``python -m rigs.hil.faults`` (or ``golfrig hw-faults``); it prints a JSON ``ready`` line and,
on exit (SIGTERM or limit), a JSON summary of its counters per direction.
"""

from __future__ import annotations

import argparse
import heapq
import math
import random
import select
import sys
import time
from dataclasses import dataclass

from rigs.hil import procs, wire

DIRECTIONS = ("both", "to_server", "to_client")


@dataclass(frozen=True)
class FaultConfig:
    """Fault rates (probabilities in [0, 1]) and times [s]; see the module docstring."""

    loss: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    reorder_delay: float = 2e-3
    seed: int = 1
    direction: str = "both"
    max_queue: int = 10_000

    def __post_init__(self):
        for name in ("loss", "corrupt", "duplicate", "reorder"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"{name} = {v!r} is outside the allowed range [0, 1]")
        for name in ("delay", "jitter", "reorder_delay"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 10.0):
                raise ValueError(f"{name} = {v!r} s is outside the allowed range [0, 10] s")
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction = {self.direction!r} is not one of {DIRECTIONS}")
        if not 1 <= self.max_queue <= 10**6:
            raise ValueError(f"max_queue = {self.max_queue!r} is outside [1, 1000000]")


def _counters():
    return dict(received=0, forwarded=0, dropped=0, corrupted=0, duplicated=0, reordered=0,
                overflow=0, send_errors=0)


class FaultProxy:
    """The proxy's sockets, queue and counters; :meth:`run` is its loop."""

    def __init__(self, cfg: FaultConfig, listen, client, upstream, server):
        self.cfg = cfg
        self.client, self.server = tuple(client), tuple(server)
        self.a = wire.udp_socket(*listen)      # faces the client (stub)
        self.b = wire.udp_socket(*upstream)    # faces the server (robot)
        self.rng = random.Random(cfg.seed)
        self.queue: list = []
        self.n = 0
        self.stats = {"to_server": _counters(), "to_client": _counters(), "foreign": 0}

    def close(self) -> None:
        self.a.close()
        self.b.close()

    def _faulted(self, direction: str) -> bool:
        return self.cfg.direction in ("both", direction)

    def _push(self, t_release: int, data: bytes, sock, dest, c) -> None:
        if len(self.queue) >= self.cfg.max_queue:
            c["overflow"] += 1
            return
        self.n += 1
        heapq.heappush(self.queue, (t_release, self.n, data, sock, dest, c))

    def _handle(self, data: bytes, direction: str, now: int) -> None:
        c = self.stats[direction]
        c["received"] += 1
        sock, dest = (self.b, self.server) if direction == "to_server" else (self.a, self.client)
        if not self._faulted(direction):
            self._push(now, data, sock, dest, c)
            return
        cfg, rng = self.cfg, self.rng
        if rng.random() < cfg.loss:
            c["dropped"] += 1
            return
        if rng.random() < cfg.corrupt and data:
            i = rng.randrange(len(data) * 8)
            b = bytearray(data)
            b[i // 8] ^= 1 << (i % 8)
            data = bytes(b)
            c["corrupted"] += 1
        hold = cfg.delay + rng.random() * cfg.jitter
        if rng.random() < cfg.reorder:
            hold += cfg.reorder_delay
            c["reordered"] += 1
        t = now + round(hold * 1e9)
        self._push(t, data, sock, dest, c)
        if rng.random() < cfg.duplicate:
            c["duplicated"] += 1
            self._push(t, data, sock, dest, c)

    def _release(self, now: int) -> None:
        q = self.queue
        while q and q[0][0] <= now:
            _, _, data, sock, dest, c = heapq.heappop(q)
            try:
                sock.sendto(data, dest)
                c["forwarded"] += 1
            except OSError:
                c["send_errors"] += 1

    def run(self, duration: float, max_packets: int = 10**8, should_stop=lambda: False):
        """Forward until ``duration`` [s], ``max_packets`` or ``should_stop()``; return stats."""
        t_end = time.monotonic_ns() + round(duration * 1e9)
        received = 0
        while received < max_packets and not should_stop():
            now = time.monotonic_ns()
            if now >= t_end:
                break
            self._release(now)
            wait = min(t_end - now, 50_000_000)
            if self.queue:
                wait = min(wait, max(0, self.queue[0][0] - now))
            ready, _, _ = select.select([self.a, self.b], [], [], wait * 1e-9)
            for sock in ready:
                for _ in range(256):  # bounded drain
                    try:
                        data, addr = sock.recvfrom(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        continue
                    received += 1
                    want = self.client if sock is self.a else self.server
                    if (addr[0], addr[1]) != want:
                        self.stats["foreign"] += 1
                        continue
                    self._handle(data, "to_server" if sock is self.a else "to_client",
                                 time.monotonic_ns())
        self._release(time.monotonic_ns())
        return dict(event="summary", pending=len(self.queue), **self.stats)


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The proxy's command-line options."""
    ap.add_argument("--listen", required=True, help="HOST:PORT the stub sends to")
    ap.add_argument("--client", required=True, help="HOST:PORT of the stub (local_port)")
    ap.add_argument("--upstream", required=True,
                    help="HOST:PORT the proxy sends from (the robot's --peer)")
    ap.add_argument("--server", required=True, help="HOST:PORT of the robot")
    for name, help_ in (("loss", "drop probability"), ("corrupt", "bit-flip probability"),
                        ("duplicate", "duplication probability"),
                        ("reorder", "probability of an extra --reorder-delay"),
                        ("delay", "fixed delay [s]"), ("jitter", "uniform extra delay [s]")):
        ap.add_argument(f"--{name}", type=float, default=0.0, help=help_)
    ap.add_argument("--reorder-delay", type=float, default=2e-3, help="reorder hold [s]")
    ap.add_argument("--seed", type=int, default=1, help="RNG seed")
    ap.add_argument("--direction", choices=DIRECTIONS, default="both",
                    help="which direction gets the faults")
    ap.add_argument("--duration", type=float, default=60.0, help="run limit [s]")
    ap.add_argument("--max-packets", type=int, default=10**8, help="datagram limit")


def run_cli(args) -> int:
    """Entry point of ``golfrig hw-faults``."""
    try:
        cfg = FaultConfig(loss=args.loss, corrupt=args.corrupt, duplicate=args.duplicate,
                          reorder=args.reorder, delay=args.delay, jitter=args.jitter,
                          reorder_delay=args.reorder_delay, seed=args.seed,
                          direction=args.direction)
        if not (math.isfinite(args.duration) and 0 < args.duration <= 86400):
            raise ValueError(f"--duration = {args.duration!r} s is outside (0, 86400] s")
        proxy = FaultProxy(cfg, wire.parse_endpoint(args.listen, "--listen"),
                           wire.parse_endpoint(args.client, "--client"),
                           wire.parse_endpoint(args.upstream, "--upstream"),
                           wire.parse_endpoint(args.server, "--server"))
    except (ValueError, OSError) as exc:
        print(f"hw-faults: {exc}", file=sys.stderr)
        return 2
    return procs.serve(dict(listen=args.listen, upstream=args.upstream),
                       lambda stop: proxy.run(args.duration, args.max_packets, stop),
                       proxy.close)


def spawn_proxy(listen_port: int, client_port: int, upstream_port: int, server_port: int,
                *args, duration: float = 30.0, timeout: float = 20.0):
    """Start a proxy on 127.0.0.1 (see :func:`rigs.hil.procs.spawn_module`)."""
    h = "127.0.0.1"
    return procs.spawn_module("rigs.hil.faults",
                              ["--listen", f"{h}:{listen_port}", "--client", f"{h}:{client_port}",
                               "--upstream", f"{h}:{upstream_port}", "--server",
                               f"{h}:{server_port}", "--duration", duration, *args], timeout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rigs.hil.faults",
                                 description=__doc__.split("\n\n")[0])
    add_arguments(ap)
    return run_cli(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
