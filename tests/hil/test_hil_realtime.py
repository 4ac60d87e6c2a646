"""``golfrig swing --plant hil --hil-rt-priority N`` (rigs/hil/loopback.py): the run's
real-time scheduling, checked before any work and restored after the run."""

from __future__ import annotations

import os

import pytest
from conftest import run_main

from rigs.hil.loopback import RT_PRIORITY_MAX, enter_realtime, leave_realtime


@pytest.mark.parametrize("n", [-1, RT_PRIORITY_MAX + 1])
def test_a_priority_out_of_range_is_refused_before_any_work(capsys, tmp_path, n):
    rc, _, err = run_main(capsys, "swing", "--plant", "hil", "--hil-rt-priority", n,
                          "--out", tmp_path / "out", "--fmu-dir", tmp_path / "fmus")
    assert rc == 2 and "--hil-rt-priority" in err and str(RT_PRIORITY_MAX) in err
    assert not (tmp_path / "fmus").exists() or not any((tmp_path / "fmus").iterdir())


def test_off_changes_nothing_and_on_is_restored():
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    assert enter_realtime(0) is None
    leave_realtime(None)
    try:
        old = enter_realtime(1)
    except PermissionError:
        pytest.skip("this process may not use SCHED_FIFO (no CAP_SYS_NICE)")
    try:
        # the thread runs at SCHED_FIFO 1 now: what it starts inherits it
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
        assert os.sched_getparam(0).sched_priority == 1
    finally:
        leave_realtime(old)
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
