"""SIGINT and SIGTERM for a command-line run: a flag during the co-simulation, an exception
everywhere else.

Both FMUs run their Python code in the CLI's own interpreter, so a ``KeyboardInterrupt``
raised by Python's default SIGINT handler lands inside an FMU's ``doStep`` and the FMU
reports "Fatal py exception" (and locks) instead of the run stopping. :class:`StopRequest`
therefore only *records* the signal while the co-simulation runs (inside
:meth:`StopRequest.deferred`); the master polls the request (``cosimulate(...,
should_stop=request)``) and stops cleanly at the next macro step: instances freed, temp
folders removed, the rows so far written. Outside that window (planning, plotting) the
handler raises at once: ``KeyboardInterrupt`` for SIGINT, :class:`Terminated` (a
``SystemExit``) for SIGTERM, so ``finally`` blocks (the HIL emulator's stop, temporary
files) still run.

Exit status of an interrupted run: 128 + the signal number (130 SIGINT, 143 SIGTERM).
"""

from __future__ import annotations

import contextlib
import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Terminated(SystemExit):
    """SIGTERM outside the co-simulation; ``code`` is 128 + the signal number."""

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum = signum


def exit_code(signum: int) -> int:
    """The documented exit status for a run stopped by ``signum`` (128 + signum)."""
    return 128 + int(signum)


def signal_name(signum: int) -> str:
    return signal.Signals(signum).name


class StopRequest:
    """Callable ``() -> bool``: true once SIGINT or SIGTERM arrived (``signum`` says which).

    Use as ``with StopRequest().installed() as stop: ... with stop.deferred(): run``.
    """

    def __init__(self):
        self.signum: int | None = None
        self._deferring = 0

    def __call__(self) -> bool:
        return self.signum is not None

    def _handle(self, signum, frame):
        self.signum = signum
        if self._deferring:
            return  # the co-simulation polls the flag and stops at its next step
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise Terminated(signum)

    @contextlib.contextmanager
    def installed(self):
        """Install the handlers for SIGINT and SIGTERM; restore the old ones on exit.
        Outside the main thread (where Python cannot install handlers) nothing changes."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        old = {s: signal.signal(s, self._handle) for s in SIGNALS}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    @contextlib.contextmanager
    def deferred(self):
        """Inside: a signal only sets the flag (for a loop that polls ``self()``). A signal
        that arrived just before entering is honoured at the first poll."""
        self._deferring += 1
        try:
            yield self
        finally:
            self._deferring -= 1
