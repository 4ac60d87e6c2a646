"""Local worker processes that lose no case (issue 27 item 3): :func:`run_pool`.

Like :func:`rigs.campaign.throughput.share` (this process and ``processes - 1`` spawned
workers, each taking the next item left from a shared counter, so none idles while items
are left), but this process knows which items each worker holds, so a worker that dies
(``kill -9``, the OOM killer, a segfault in an FMU loaded in it) loses nothing: its item
goes to a fresh worker started in its place, and an item whose worker died ``retries + 1``
times (it kills any process that runs it) becomes ``on_lost(item, reason)``'s result
("died: signal 11 (SIGSEGV)") instead of being run once more here. Each item's result is
handed to ``on_result`` exactly once, whatever died when.

How: every worker has its own pipe. It says "took i" before it runs an item it took from
the counter (shared memory without a lock: no lock a killed worker could leave held) and
"done i" with the result after; when the counter is exhausted it says
"idle" and waits on its pipe for items to run again (those of dead workers). A worker's
death shows on its process sentinel; what it sent before it died is read first, and the
item it had said "took" for is lost. An item taken by a worker that died before it could
say so is found once every live worker is idle: taken, not done, held by nobody.
"""

from __future__ import annotations

import collections
import contextlib
import multiprocessing
import os
import sys
from multiprocessing.connection import wait
from pathlib import Path

from rigs.plants.isolate import exit_reason

#: seconds the workers are given to leave after the last item before they are terminated
JOIN_TIMEOUT = 5.0


def _fmu_resources(entry: str) -> bool:
    """Whether the ``sys.path`` entry is an unzipped FMU's ``resources`` folder."""
    p = Path(entry)
    return p.name == "resources" and (p.parent / "modelDescription.xml").is_file()


@contextlib.contextmanager
def spawn_path():
    """``sys.path`` without unzipped FMUs' ``resources`` folders while a ``spawn`` worker
    starts (it inherits ``sys.path``, read when ``Process.start`` runs), then the caller's
    own list back. pythonfmu prepends each instance's resources folder to ``sys.path`` and
    never takes it off; a worker started after an FMU ran in this process then imported
    ``fmu_src`` and ``native`` from that FMU's copy first: no compiled core could be built
    from it and the worker planned on the Python maths, ~25x slower, silently (found in
    the test suite: a worker's plan 26 s against 1 s here), and an FMU built from other
    sources would have given it other maths."""
    saved = sys.path
    sys.path = [p for p in saved if not _fmu_resources(p)]
    try:
        yield
    finally:
        sys.path = saved


def _take(counter, n: int):
    """The next item numbers left on the shared ``counter`` (a ``Value`` without a lock:
    a worker killed while it held a lock would leave it held, and every other process
    waiting on it for ever). Two processes reading the same number run that item twice,
    which costs time only (its first result is kept); no number is skipped, since each
    write is a number read plus one."""
    while True:
        i = counter.value
        counter.value = i + 1
        if i >= n:
            return
        yield i


def _run(conn, fn, items, i) -> bool:
    conn.send(("took", i, None, None))
    try:
        r = fn(items[i])
    except BaseException as exc:  # noqa: BLE001 - reported, then this worker stops
        conn.send(("done", i, None, f"{type(exc).__name__}: {exc}"))
        return False
    conn.send(("done", i, r, None))
    return True


def _worker(conn, fn, items, counter, warm) -> None:
    """A spawned worker: ``warm()`` (its failure only costs time), the items it takes
    from ``counter`` while its parent lives, then "idle" and the item numbers it is sent;
    ``None`` or a closed pipe ends it."""
    if warm is not None:
        try:
            warm()
        except Exception:  # noqa: BLE001, S110 - a cold start only costs time
            pass
    parent = os.getppid()
    for i in _take(counter, len(items)):
        if os.getppid() != parent or not _run(conn, fn, items, i):
            return  # the campaign's process is gone (kill -9): take nothing more
    while True:
        conn.send(("idle", None, None, None))
        try:
            i = conn.recv()
        except (EOFError, OSError):
            return
        if i is None or not _run(conn, fn, items, i):
            return


class _Worker:
    def __init__(self, ctx, fn, items, counter, warm):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(child, fn, items, counter, warm),
                                daemon=True)
        with spawn_path():
            self.proc.start()
        child.close()
        self.held = None   # the item it said "took" for and has not answered
        self.idle = False


class _Pool:
    """The bookkeeping of :func:`run_pool`: which items are taken, held, done, lost."""

    def __init__(self, fn, items, processes, on_result, warm, on_lost, retries, log):
        self.fn, self.items, self.warm, self.log = fn, items, warm, log
        self.on_result, self.on_lost, self.retries = on_result, on_lost, retries
        n = len(items)
        self.out, self.done, self.deaths = [None] * n, [False] * n, [0] * n
        self.again = collections.deque()  # their worker died: run by a worker again
        self.last_death = "died"
        self.ctx = multiprocessing.get_context("spawn")
        self.counter = self.ctx.Value("q", 0, lock=False)
        self.workers = []
        for _ in range(min(processes, n) - 1):
            self.spawn()

    def spawn(self) -> None:
        self.workers.append(_Worker(self.ctx, self.fn, self.items, self.counter, self.warm))

    def finish(self, i, r) -> None:
        if self.done[i]:
            return  # answered twice: once only
        self.out[i], self.done[i] = r, True
        if self.on_result is not None:
            self.on_result(r)

    def receive(self, w) -> bool:
        """Read what ``w`` sent; False when its pipe is closed (it died or left)."""
        try:
            while w.conn.poll():
                kind, i, r, err = w.conn.recv()
                w.idle = kind == "idle"
                if kind == "took":
                    w.held = i
                elif kind == "done":
                    w.held = None
                    if err is not None:
                        self.lost(i, f"raised {err}")
                        return False
                    self.finish(i, r)
        except (EOFError, OSError):
            return False
        return True

    def lost(self, i, reason) -> None:
        if self.done[i] or i in self.again:
            return
        self.deaths[i] += 1
        if self.deaths[i] <= self.retries:
            self.again.append(i)
            return
        r = self.on_lost(self.items[i], reason) if self.on_lost is not None else None
        if r is None:
            raise RuntimeError(f"item {i}: its worker process {reason}")
        self.finish(i, r)

    def bury(self, w) -> None:
        """``w`` died: what it sent is kept, the item it held is lost (run again or
        reported); a fresh worker takes its place while items are left."""
        self.receive(w)
        w.proc.join(JOIN_TIMEOUT)
        self.last_death = why = f"died: {exit_reason(w.proc.exitcode)}"
        self.workers.remove(w)
        w.conn.close()
        if w.held is not None:
            self.lost(w.held, why)
        if self.log is not None:
            self.log(f"a worker process (pid {w.proc.pid}) {why}"
                     + (f"; its item runs again on a fresh worker (at most {self.retries} "
                        f"time(s))" if w.held is not None else ""))
        if not all(self.done):
            self.spawn()

    def orphans(self) -> None:
        """Items taken from the counter by a worker that died before it said so."""
        if self.counter.value < len(self.items) or not all(w.idle for w in self.workers):
            return
        held = {w.held for w in self.workers} | set(self.again)
        for i in range(len(self.items)):
            if not self.done[i] and i not in held:
                self.lost(i, self.last_death)

    def dispatch(self) -> None:
        for w in self.workers:
            if w.idle and self.again:
                i = self.again.popleft()
                try:
                    w.conn.send(i)
                except OSError:  # died meanwhile: its sentinel says so next
                    self.again.appendleft(i)
                    continue
                w.idle, w.held = False, i

    def pump(self, timeout) -> None:
        """Results and deaths of the workers (waiting up to ``timeout`` s for one)."""
        if not self.workers:
            return
        by = {w.conn: w for w in self.workers}
        by.update({w.proc.sentinel: w for w in self.workers})
        for ready in wait(list(by), timeout):
            w = by[ready]
            if w in self.workers and (not self.receive(w) or not w.proc.is_alive()):
                self.bury(w)
        self.orphans()
        self.dispatch()

    def close(self, ok) -> None:
        self.counter.value = len(self.items)  # a worker still starting takes nothing
        for w in self.workers:
            try:
                w.conn.send(None)
            except OSError:
                pass
        for w in self.workers:
            if ok:
                w.proc.join(JOIN_TIMEOUT)
            if w.proc.is_alive():
                w.proc.terminate()
            w.proc.join()
            w.conn.close()


def run_pool(fn, items, processes: int, on_result=None, warm=None, on_lost=None,
             retries: int = 1, log=None, here=None) -> list:
    """``[fn(item) for item in items]`` on ``processes`` processes, this one included
    (``fn`` module-level, ``items`` picklable), ``on_result(result)`` in this process as
    each arrives, exactly once per item; ``warm`` a picklable callable each worker runs
    first. An item whose worker died is run again by a fresh worker, up to ``retries``
    times; then ``on_lost(item, reason)`` is its result (``on_lost`` None, or returning
    None: :class:`RuntimeError`). Lost items are never run in this process (an item that
    kills its process would kill this one). ``log(line)``: told of each worker's death.
    ``here``: what this process runs an item with (default ``fn``; e.g. ``fn`` with this
    process's own stop request, which does not travel to the workers).
    On an exception here (SIGINT, SIGTERM) the workers are terminated at once."""
    items = list(items)
    here = here or fn
    if processes <= 1 or len(items) <= 1:
        out = []
        for it in items:
            out.append(here(it))
            if on_result is not None:
                on_result(out[-1])
        return out
    pool = _Pool(fn, items, processes, on_result, warm, on_lost, retries, log)
    ok = False
    try:
        for i in _take(pool.counter, len(items)):
            pool.finish(i, here(items[i]))
            pool.pump(0.0)
        while not all(pool.done):
            pool.pump(0.2)
        ok = True
    finally:
        pool.close(ok)
    return pool.out
