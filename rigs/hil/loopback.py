"""A robot emulator on loopback for one run of a command (``--plant hil``).

:func:`start_emulator` spawns :mod:`rigs.hil.emulator` on two free UDP ports for the robot
the options name (``--variant``, ``--param``) and returns the HIL stub's parameters;
:func:`link_limits` reads the stub's loop-latency limit from the options;
:func:`enter_realtime` / :func:`leave_realtime` put the emulator's start and the
real-time co-simulation at a real-time scheduling priority. Used by ``golfrig swing`` and
``golfrig experiment``.
"""

from __future__ import annotations

import os
import sys


def start_emulator(args, sc):
    """A robot emulator on loopback for this run only, emulating the plant set (--variant,
    --param). Returns ``(process, stub parameters)``; ``(None, None)`` if it did not start."""
    from rigs.hil import wire
    from rigs.hil.emulator import spawn_emulator

    port, local = wire.free_udp_ports(2)
    given = [a for name, v in (args.param or []) for a in ("--param", f"{name}={v!r}")]
    try:
        emulator = spawn_emulator(port, local, "--variant", args.variant,
                                  "--watchdog", args.hil_watchdog, *given,
                                  duration=sc.t_end + 60)
    except RuntimeError as e:
        print(f"golfrig swing: the robot emulator did not start: {e}", file=sys.stderr)
        return None, None
    print(f"golfrig swing: robot emulator (pid {emulator.pid}) on 127.0.0.1:{port} "
          f"(stub on {local})", flush=True)
    return emulator, dict(endpoint_port=port, local_port=local, **link_limits(args))


def link_limits(args) -> dict:
    """The HIL stub's loop-latency limit (``max_rtt``, ``max_late_steps``) from the options."""
    return dict(max_rtt=args.hil_max_rtt, max_late_steps=args.hil_max_late_steps)


#: The highest ``--hil-rt-priority`` (SCHED_FIFO's range on Linux is 1 .. 99).
RT_PRIORITY_MAX = 99


def enter_realtime(priority: int):
    """Put this thread at SCHED_FIFO ``priority`` (1 .. 99; 0: unchanged) and return what
    :func:`leave_realtime` restores. What it starts then inherits the policy: the robot
    emulator's process and the master's threads, so the 1 kHz loop and the robot's ticks
    are not queued behind the host's other work (measured on the shared 2-core development
    machine at a load of 8-15: at normal priority the master missed 56 % of its deadlines
    and the loop latency reached 17 ms; at priority 10 it missed 0-30 of 5,999, p99
    1-2 ms). Raises ``PermissionError`` where the process may not (CAP_SYS_NICE or an
    RLIMIT_RTPRIO is needed) and ``OSError`` where the platform has no SCHED_FIFO."""
    if not priority:
        return None
    if not hasattr(os, "sched_setscheduler"):
        raise OSError("this platform has no SCHED_FIFO (os.sched_setscheduler)")
    if not 1 <= priority <= RT_PRIORITY_MAX:
        raise ValueError(f"priority {priority}: 0 (off) or 1 .. {RT_PRIORITY_MAX}")
    old = os.sched_getscheduler(0), os.sched_getparam(0)
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    return old


def leave_realtime(old) -> None:
    """Restore the scheduling :func:`enter_realtime` returned (None: nothing to do)."""
    if old is not None:
        os.sched_setscheduler(0, old[0], old[1])
