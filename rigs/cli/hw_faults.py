"""``golfrig hw-faults``: the UDP fault proxy of :mod:`rigs.hil.faults` (its options and its
entry point are the proxy's own, shared with ``python -m rigs.hil.faults``)."""

from __future__ import annotations

from rigs.hil import faults


def register_cli(subparsers) -> None:
    """Add ``hw-faults`` to the ``golfrig`` CLI."""
    ap = subparsers.add_parser("hw-faults", help="UDP fault-injection proxy for HIL runs",
                               description=faults.__doc__.split("\n\n")[0])
    faults.add_arguments(ap)
    ap.set_defaults(func=faults.run_cli)
