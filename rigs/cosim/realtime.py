"""Real-time pacing against the monotonic clock: :class:`Pacer`.

A loop that must run at a fixed rate (the robot emulator at 1 kHz, the master in real-time
mode with a hardware-in-the-loop stub) calls ``pacer.wait_until(k)`` before step ``k``.
Deadlines are counted, never accumulated::

    deadline_k = t0 + k * period        (integer nanoseconds of time.monotonic_ns)

The wait is hybrid: ``time.sleep`` until ``spin`` seconds before the deadline (the kernel
wakes a sleeping thread up to ~100 us late on a loaded machine), then a busy loop on the
clock for the last ``spin`` seconds (default 200 us), so the wake-up lands within a few
microseconds of the deadline when the machine lets it.

Per step the pacer records the *lateness* ``wake - deadline_k`` [s] (>= 0) and whether the
deadline had already passed when ``wait_until`` was called (a *missed deadline*: the work of
the previous step overran its slot). A late loop is not slowed down further: the next
deadlines stay on the ``t0 + k*period`` grid, so a loop that fell behind catches up.
"""

from __future__ import annotations

import math
import time
from array import array

#: Default spin window before each deadline [s].
DEFAULT_SPIN = 2e-4


class Pacer:
    """Fixed-rate pacing with lateness statistics.

    Parameters
    ----------
    period : float [s]
        Step period, > 0 and finite.
    spin : float [s]
        Busy-wait window before each deadline, 0 <= spin <= period.
    max_records : int
        Most lateness samples kept for :meth:`stats` (counters keep counting beyond it).
    """

    def __init__(self, period: float, *, spin: float = DEFAULT_SPIN,
                 max_records: int = 10_000_000):
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0.0):
            raise ValueError(f"period = {period!r} s must be a finite number > 0")
        if not (isinstance(spin, (int, float)) and 0.0 <= spin <= period):
            raise ValueError(f"spin = {spin!r} s is outside the allowed range [0, {period}] s")
        self.period = float(period)
        self.period_ns = round(period * 1e9)
        self.spin_ns = round(spin * 1e9)
        self.max_records = int(max_records)
        self.t0_ns: int | None = None
        self._late_ns = array("q")
        self.steps = 0
        self.missed = 0
        self.max_late_ns = 0

    def start(self, t0_ns: int | None = None) -> int:
        """Set the time origin ``t0`` [ns of ``time.monotonic_ns``] (default: now)."""
        self.t0_ns = time.monotonic_ns() if t0_ns is None else int(t0_ns)
        return self.t0_ns

    def deadline_ns(self, k: int) -> int:
        """Deadline of step ``k``: ``t0 + k*period`` [ns]."""
        if self.t0_ns is None:
            self.start()
        return self.t0_ns + k * self.period_ns

    def wait_until(self, k: int) -> float:
        """Block until the deadline of step ``k``; return its lateness [s].

        Sleeps until ``spin`` before the deadline, then spins on the monotonic clock.
        """
        deadline = self.deadline_ns(k)
        now = time.monotonic_ns()
        if now >= deadline:
            self.missed += 1
        else:
            coarse = deadline - self.spin_ns - now
            if coarse > 0:
                time.sleep(coarse * 1e-9)
            now = time.monotonic_ns()
            while now < deadline:  # spin for the last ~spin seconds
                now = time.monotonic_ns()
        return self._record(now - deadline)

    def _record(self, late: int) -> float:
        self.steps += 1
        if late > self.max_late_ns:
            self.max_late_ns = late
        if len(self._late_ns) < self.max_records:
            self._late_ns.append(late)
        return late * 1e-9

    def mark(self, k: int) -> float:
        """Record step ``k`` against its deadline without waiting; return the lateness [s].

        For a loop clocked by hardware (the HIL stub's ``doStep`` returns at the robot's
        tick): ``deadline_k`` is the tick the step's command is meant for, an on-time step
        has lateness 0 (its slack is not recorded) and a late one counts as missed.
        """
        late = time.monotonic_ns() - self.deadline_ns(k)
        if late > 0:
            self.missed += 1
        return self._record(max(late, 0))

    def stats(self) -> dict:
        """Lateness statistics of the steps so far.

        Returns
        -------
        dict
            ``steps``, ``missed`` (deadline already passed on entry), ``median``, ``p99``,
            ``max`` lateness [s] (``nan`` before the first step).
        """
        data = sorted(self._late_ns)
        n = len(data)
        if n == 0:
            return dict(steps=0, missed=0, median=math.nan, p99=math.nan, max=math.nan)
        median = 0.5 * (data[(n - 1) // 2] + data[n // 2]) * 1e-9
        p99 = data[min(n - 1, math.ceil(0.99 * n) - 1)] * 1e-9
        return dict(steps=self.steps, missed=self.missed, median=median, p99=p99,
                    max=self.max_late_ns * 1e-9)
