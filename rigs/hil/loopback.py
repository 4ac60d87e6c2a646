"""A robot emulator on loopback for one run of a command (``--plant hil``).

:func:`start_emulator` spawns :mod:`rigs.hil.emulator` on two free UDP ports for the robot
the options name (``--variant``, ``--param``) and returns the HIL stub's parameters;
:func:`link_limits` reads the stub's loop-latency limit from the options. Used by
``golfrig swing`` and ``golfrig experiment``.
"""

from __future__ import annotations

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
