"""The stepping loop: one coupling algorithm, the observers around each row.

:func:`run_steps` is the master's one Python loop, for every plant kind and both couplings:
the algorithm (:mod:`rigs.cosim.algorithm`) makes row k's and step k's FMI calls through
its link, the observers (:mod:`rigs.cosim.observers`) record, pace, ask to stop and report
progress. Golfrig's own FMUs may run the same algorithm's calls in C instead
(:meth:`rigs.cosim.fastloop.FastTables.run_compiled`), with the same stop and progress
calls at the same places.
"""

from __future__ import annotations

from rigs.cosim.observers import hooks


def run_steps(algorithm, observers, state, n_steps: int) -> None:
    """Rows 0..``n_steps`` (and steps 0..``n_steps``-1) of ``algorithm``, ``observers``
    called per row; ``state`` (:class:`rigs.cosim.algorithm.RunState`) counts rows written
    and steps done, names the FMU to blame when a call raises, and records a stop."""
    before, read, stops, done = (hooks(observers, name) for name in
                                 ("before_row", "row_read", "stop_asked", "row_done"))
    exchange, step = algorithm.exchange, algorithm.step
    t0, h = algorithm.t0, algorithm.h
    for k in range(n_steps + 1):
        for hook in before:
            hook(k)
        exchange(k)
        for hook in read:
            hook(k)
        state.written = k + 1
        if k < n_steps:
            if stops:
                state.role = "master"
                if any([ask() for ask in stops]):
                    state.interrupt(t0 + k * h)
                    return
            step(k)
            state.done += 1
        for hook in done:
            hook(k)
