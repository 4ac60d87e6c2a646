"""Sharing a campaign's items between this process and spawned workers
(:func:`rigs.campaign.throughput.share`, behind ``golfrig campaign --processes N`` and
:func:`rigs.campaign.throughput.run_many`): every item once, results in order, a worker's failure
reported, never a hang.

Cheap items (a sleep), so these take seconds: this module imports nothing heavy, so a
worker (which imports it to find the item function) starts in a fraction of a second.
"""

from __future__ import annotations

import os
import time

import pytest

from rigs.campaign.throughput import share

SLOW = 0.04  # s per item: 40 items keep this process busy long enough for a worker to join


def _where(item):
    """``(x * x, the pid that ran it)``; in a worker (not ``parent``), ``mode`` "raise"
    raises and "die" ends the process without a word."""
    x, parent, mode = item
    time.sleep(SLOW)
    if os.getpid() != parent:
        if mode == "raise":
            raise ValueError(f"no {x} here")
        if mode == "die":
            os._exit(7)
    return x * x, os.getpid()


def test_every_item_once_in_order_on_both_processes():
    items = [(x, os.getpid(), "") for x in range(40)]
    seen = []
    out = share(_where, items, 2, on_result=seen.append)
    assert [r[0] for r in out] == [x * x for x in range(40)]  # in the items' order
    assert sorted(seen) == sorted(out)  # on_result once per item
    pids = {pid for _, pid in out}
    # this process and the worker both ran items (the worker joins after its start-up)
    assert os.getpid() in pids and len(pids) == 2, pids


@pytest.mark.parametrize("mode,message", [("raise", "raised in a worker process: ValueError"),
                                          ("die", "ended \\(exit codes \\[7\\]\\)")])
def test_a_failing_worker_is_reported_not_waited_for(mode, message):
    # the worker fails on its first item: this process says which, instead of hanging
    items = [(x, os.getpid(), mode) for x in range(40)]
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError, match=message):
        share(_where, items, 2)
    assert time.perf_counter() - t0 < 30.0  # reported, not a hang


def test_one_process_runs_here():
    out = share(_where, [(3, os.getpid(), "die")], 2)  # one item: no worker at all
    assert out == [(9, os.getpid())]


def _slow_warm():
    time.sleep(5.0)


def test_a_worker_still_starting_is_not_waited_for():
    # three quick items are done here before the worker's start-up ends: it holds none,
    # so share returns at once instead of waiting for it (it waited 5 s before issue 26)
    items = [(x, os.getpid(), "") for x in range(3)]
    t0 = time.perf_counter()
    out = share(_where, items, 2, warm=_slow_warm)
    assert [r for r, _ in out] == [0, 1, 4]
    assert time.perf_counter() - t0 < 2.5  # 3 x 0.04 s of items and a spawn, not 5 s
