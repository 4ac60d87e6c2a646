"""The command line's stderr: :mod:`logging` configured once per run, and one progress display.

:func:`configured_logging` (around the command :func:`rigs.cli.main.main` runs) sends the
records of golfrig's own loggers (one per module, ``logging.getLogger(__name__)``, under
:data:`PACKAGES`) to stderr: INFO and above in a plain format (the message alone) by
default, DEBUG too with ``--verbose`` (each record named by its level and logger),
warnings and errors only with ``--quiet``. Other libraries' loggers keep the root logger's
level (WARNING). The tables and verdicts a command prints stay on stdout.

:class:`Console` is stderr as the run shares it: log records, and on a terminal one status
line for the step under way (:meth:`Console.step`: building the FMUs, planning, the
co-simulation), drawn once the step has lasted :data:`DELAY` and redrawn in place
(elapsed time; the share done when the step reports it) until it ends, then cleared. A
record logged meanwhile clears the line, is written, and the line is drawn again. Piped,
nothing is drawn; at ``--verbose`` a step logs its duration and the co-simulation its
progress every 10 %, so a log file shows both.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import shutil
import sys
import threading
import time

log = logging.getLogger(__name__)

#: The top-level packages and modules whose loggers the command line configures.
PACKAGES = ("rigs", "fmu_src", "native", "build_fmus")

#: A step shorter than this [s] shows no status line.
DELAY = 0.5

#: Redraw period of the status line [s].
REDRAW = 0.1

#: Width of the status line's bar [characters].
BAR = 24


def add_options(parser: argparse.ArgumentParser) -> None:
    """``--quiet`` and ``--verbose`` on a command's parser; a command with a ``--quiet`` of its
    own (``swing``: no progress line; ``check-plant``: no info findings) keeps it, and it
    means warnings only as well."""
    with contextlib.suppress(argparse.ArgumentError):  # a command's own option stays
        parser.add_argument("--quiet", action="store_true",
                            help="only warnings and errors on stderr (no progress line)")
    with contextlib.suppress(argparse.ArgumentError):
        parser.add_argument("--verbose", action="store_true",
                            help="debug detail on stderr too (each long step's duration; "
                            "swing: the co-simulation's progress every 10 %%)")


def level_of(args) -> int:
    """The logging level the options ask for: DEBUG (``--verbose``), WARNING (``--quiet``)
    or INFO; ``--verbose`` wins over ``--quiet``."""
    if getattr(args, "verbose", False):
        return logging.DEBUG
    return logging.WARNING if getattr(args, "quiet", False) else logging.INFO


class ConsoleHandler(logging.Handler):
    """Writes records through a :class:`Console` (which keeps its status line intact)."""

    def __init__(self, console: Console):
        super().__init__()
        self.console = console

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.console.write(self.format(record) + "\n")
        except Exception:  # noqa: BLE001 - logging's own contract: report, do not raise
            self.handleError(record)


@contextlib.contextmanager
def configured_logging(level: int, console: Console):
    """Route golfrig's loggers (:data:`PACKAGES`) to ``console`` at ``level`` for one run:
    a handler on the root logger (so other libraries' warnings reach stderr too) and the
    packages' levels, both put back as they were when the run ends (a run in-process, from
    a test or a script, leaves logging as it found it). Yields the handler."""
    root = logging.getLogger()
    handler = ConsoleHandler(console)
    fmt = "%(levelname)s %(name)s: %(message)s" if level <= logging.DEBUG else "%(message)s"
    handler.setFormatter(logging.Formatter(fmt))
    saved = {name: logging.getLogger(name).level for name in PACKAGES}
    root.addHandler(handler)
    for name in PACKAGES:
        logging.getLogger(name).setLevel(level)
    try:
        yield handler
    finally:
        root.removeHandler(handler)
        for name, lv in saved.items():
            logging.getLogger(name).setLevel(lv)


class Console:
    """stderr shared by log records and one status line (drawn on a terminal only).

    ``stream``: where to write (default ``sys.stderr``, looked up at each write so that a
    redirection, or pytest's capture, is followed); ``status``: whether a status line may be
    drawn at all (``golfrig swing --quiet``: no), and only when the stream is a terminal."""

    def __init__(self, stream=None, *, status: bool = True, delay: float = DELAY):
        self._stream = stream
        self.delay = delay
        self.status = status and _isatty(self.stream)
        self._lock = threading.Lock()
        self._line = ""  # the status line on screen, "" when none

    @property
    def stream(self):
        return self._stream if self._stream is not None else sys.stderr

    def write(self, text: str) -> None:
        """Write ``text`` (a log record) under the status line, which is drawn again after."""
        with self._lock:
            s = self.stream
            if self._line:
                s.write("\r\033[K")
            s.write(text)
            if self._line:
                s.write(self._line)
            s.flush()

    def _draw(self, line: str) -> None:
        with self._lock:
            if line or self._line:
                self.stream.write("\r\033[K" + line)
                self.stream.flush()
            self._line = line

    @contextlib.contextmanager
    def step(self, label: str, then: str = ""):
        """A long step: ``with console.step("planning"):``. Yields its :class:`Step`, whose
        :meth:`Step.callback` is a ``progress(k, n)`` for a step that knows its share done;
        ``then`` names what the block does once the share reaches 100 %."""
        st = Step(label, self, log.isEnabledFor(logging.DEBUG), then)
        stop = threading.Event()
        painter = None
        if self.status:
            painter = threading.Thread(target=self._paint, args=(st, stop), daemon=True,
                                       name="golfrig-progress")
            painter.start()
        try:
            yield st
        finally:
            if painter is not None:
                stop.set()
                painter.join()
                self._draw("")
            log.debug("%s: %.2f s", label, time.perf_counter() - st.t0)

    def _paint(self, st: Step, stop: threading.Event) -> None:
        """The status line's thread: nothing for :attr:`delay`, then a redraw every
        :data:`REDRAW` until the step ends."""
        if stop.wait(self.delay):
            return
        while True:
            width = shutil.get_terminal_size((80, 24)).columns - 1
            self._draw(st.text()[:width])
            if stop.wait(REDRAW):
                return


class Step:
    """One step of a run as the display sees it: its label, start time and share done."""

    def __init__(self, label: str, console: Console, debug: bool, then: str = ""):
        self.label, self.console, self.debug, self.then = label, console, debug, then
        self.t0 = time.perf_counter()
        self.k = self.n = 0

    def text(self) -> str:
        el = time.perf_counter() - self.t0
        if not self.n:
            return f"  {self.label} ...  {el:.1f} s"
        f = min(self.k / self.n, 1.0)
        if f >= 1.0 and self.then:
            return f"  {self.label} done; {self.then} ...  {el:.1f} s"
        fill = int(BAR * f)
        return (f"  {self.label} |{'#' * fill}{'.' * (BAR - fill)}| {100 * f:5.1f} %  "
                f"{el:.1f} s")

    def callback(self, every: float = 0.1):
        """A ``progress(k, n)`` for :func:`rigs.cosim.master.cosimulate` (called after every
        row, so it only stores ``k`` unless a DEBUG line is due every ``every`` of the run),
        or None when nothing would show it (piped and not ``--verbose``): the master then
        makes no call per step."""
        if not (self.console.status or self.debug):
            return None
        nxt = [0.0]

        def progress(k, n):
            self.k, self.n = k, n
            if self.debug:
                f = k / n if n else 1.0
                if f + 1e-12 >= nxt[0]:
                    nxt[0] += every
                    log.debug("%s %5.1f %%  (%.1f s)", self.label, 100 * f,
                              time.perf_counter() - self.t0)
        return progress


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def console_of(args) -> Console:
    """The :class:`Console` :func:`rigs.cli.main.main` made for this run, or a new one (a
    command function called directly, e.g. from a test)."""
    c = getattr(args, "console", None)
    return c if c is not None else Console()
