"""``golfrig hw-emulator``: the real-time robot emulator of :mod:`rigs.hil.emulator` (its
options and its entry point are the emulator's own, shared with ``python -m
rigs.hil.emulator``)."""

from __future__ import annotations

from rigs.hil import emulator


def register_cli(subparsers) -> None:
    """Add ``hw-emulator`` to the ``golfrig`` CLI."""
    ap = subparsers.add_parser("hw-emulator", help="real-time robot emulator for HIL runs "
                               "(UDP, loopback by default)",
                               description=emulator.__doc__.split("\n\n")[0])
    emulator.add_arguments(ap)
    ap.set_defaults(func=emulator.run_cli)
