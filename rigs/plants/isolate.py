"""A plant FMU in a child process (issue 27 item 2): a crash in its native code (a
segfault or an abort in ``fmi2DoStep``) ends that process, not the rig or the campaign.

:class:`IsolatedSlave` is a :class:`rigs.cosim.slave.Slave` as the master sees it (the same
methods and attributes: ``vars``, ``has``, ``vr``, ``set``, ``set_all``, ``getter``,
``setter``, ``initialize``, ``do_step``, ``failed``, ``close``), whose FMU instance lives
in a child process that runs a real :class:`~rigs.cosim.slave.Slave`. The master takes one
through ``cosimulate(plant_slave=IsolatedSlave)`` (``golfrig swing --isolate``, a
campaign's ``isolate = true``).

One round trip per macro step: a setter's call is not sent at once but queued, and sent
with the next message, normally the step's. The step's reply carries, besides the status,
the values of every reader (:meth:`IsolatedSlave.getter`) read right after the step in
the child, so the master's read of the plant's outputs that follows costs no message (a
reader called after a write that was not flushed yet, or twice, goes to the child). The
FMU's log lines travel back with each reply. A step's message and its reply are packed
bytes (``struct``: the write's values, t, h; the readers' values), every other message is
pickled (a pickled step costs about twice the round trip). So the order and the arguments
of the FMI calls are the in-process ones, and the result table is the same bit for bit;
only a failure of a queued write is reported by the call that flushed it (the step), with
the FMU's own status and message.

The child is forked from a fork server (``multiprocessing``'s ``forkserver`` context,
started once per process, which preloads this module and fmpy: a child and its C FMU
are ready in ~40 ms after the first, instead of ~1 s of imports for a spawned
interpreter; not forked from the rig
itself, whose pythonfmu FMUs' interpreter state and threads a fork would copy
mid-flight). It loads the FMU from the rig's own unzipped folder
(:mod:`rigs.cosim.fmu_cache`), read only. When the child dies in a call, the call raises
:class:`PlantCrashed`: "plant FMU crashed: signal 11 (SIGSEGV) in fmi2DoStep at t =
0.31 s (it ran in a child process)"; the master keeps the rows computed before and
reports it as the plant's failure. A child that does not answer a call within
:data:`CALL_TIMEOUT` (a deadlock or an endless loop in the FMU) is killed and the call
raises :class:`PlantHung` ("plant FMU hung: no answer from fmi2DoStep at t = 0.31 s
within 30 s"), the same failure.

What it costs per macro step (docs/safety.md, "What isolation costs"): a pipe round trip
with two small pickled messages, tens of microseconds, against ~1-10 us for golfrig's own
plant in process; a vendor FMU also loses the master's lean link (it never had it).

:func:`call_isolated` runs any picklable function in such a child (the pre-check of a
vendor plant, which loads and probes it), with the same crash report.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import pickle
import signal
import struct
import sys
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from rigs.cosim.fmu_cache import ExtractedFmu, default_cache
from rigs.cosim.slave import MasterError, Slave, VariableLookup
from rigs.plants.timeouts import CALL_TIMEOUT, PRECHECK_TIMEOUT

#: modules the fork server imports once, so that a child starts with them loaded
PRELOAD = ["rigs.plants.isolate"]
#: seconds a child is given to close its FMU and exit before it is killed
CLOSE_TIMEOUT = 5.0


class PlantCrashed(RuntimeError):
    """The plant FMU's child process died (a signal or an exit) during an FMI call."""


class PlantHung(PlantCrashed):
    """The plant FMU's child process did not answer an FMI call within its timeout (a
    deadlock or an endless loop in the FMU); the child was killed."""


def _context():
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)  # read when the server starts (once per process)
    return ctx


@contextlib.contextmanager
def _without_main_script():
    """While a child is started: the rig's main script out of sight of multiprocessing,
    whose child would otherwise import it again (as ``__mp_main__``: ~0.5 s of the rig's
    imports per child, and a script without a ``__main__`` guard would run again). The
    child runs this module's functions only; a ``python -m`` main is never re-imported."""
    main = sys.modules.get("__main__")
    hidden = getattr(main, "__spec__", None) is None and "__file__" in vars(main or ())
    path = vars(main).pop("__file__") if hidden else None
    try:
        yield
    finally:
        if hidden:
            main.__file__ = path


def _start(proc) -> None:
    with _without_main_script():
        proc.start()


def exit_reason(code) -> str:
    """A child's exit code in words: "signal 11 (SIGSEGV)", "exit status 3"."""
    if code is None:
        return "no exit status (still running)"
    if code < 0:
        try:
            name = f" ({signal.Signals(-code).name})"
        except ValueError:
            name = ""
        return f"signal {-code}{name}"
    return f"exit status {code}"


def _exc_info(exc) -> tuple:
    """What the parent needs to raise the child's exception again."""
    return (type(exc).__name__, str(exc), getattr(exc, "function", None),
            getattr(exc, "status", None))


def _raise_again(info):
    name, text, function, status = info
    if name == "FMICallException":
        raise FMICallException(function=function, status=status)
    if name == "FloatingPointError":
        raise FloatingPointError(text)
    if name == "MasterError":
        raise MasterError(text)
    raise RuntimeError(f"{name}: {text}" if text else name)


_STEP = struct.Struct("<iidd")  # a step message: setter id (-1: none), values, t, h
_COUNT, _ENTRY = struct.Struct("<i"), struct.Struct("<ii")  # a step reply: readers, (id, n)


def _put(conn, obj) -> None:
    """A message in the general form: ``P`` and the pickled object."""
    conn.send_bytes(b"P" + pickle.dumps(obj, pickle.HIGHEST_PROTOCOL))


def _step_message(pending, t, h):
    """The bytes of a macro step's message (the queued write of one setter and the
    ``doStep``), or None when the queue holds more than that (then the general form)."""
    if len(pending) > 1 or (pending and pending[0][0] != "set"):
        return None
    sid, values = (pending[0][1], pending[0][2]) if pending else (-1, ())
    return (b"S" + _STEP.pack(sid, len(values), t, h)
            + struct.pack(f"<{len(values)}d", *values))


def _step_ops(raw) -> list:
    sid, n, t, h = _STEP.unpack_from(raw, 1)
    ops = [("set", sid, list(struct.unpack_from(f"<{n}d", raw, 1 + _STEP.size)))] \
        if sid >= 0 else []
    return ops + [("step", t, h)]


def _fast_reply(fresh):
    """A successful step's reply as bytes (``F``, each reader's id and values), or None
    when a reader failed (then the general form carries its exception)."""
    parts = [b"F", _COUNT.pack(len(fresh))]
    for gid, (ok, values) in fresh.items():
        if not ok:
            return None
        parts += [_ENTRY.pack(gid, len(values)), struct.pack(f"<{len(values)}d", *values)]
    return b"".join(parts)


def _read_fast(raw) -> dict:
    (count,), at, fresh = _COUNT.unpack_from(raw, 1), 1 + _COUNT.size, {}
    for _ in range(count):
        gid, n = _ENTRY.unpack_from(raw, at)
        at += _ENTRY.size
        fresh[gid] = (True, list(struct.unpack_from(f"<{n}d", raw, at)))
        at += 8 * n
    return fresh


class _Folder:
    """The one-entry FMU cache of the child: the rig's own unzipped folder."""

    def __init__(self, path, folder):
        md = read_model_description(str(Path(folder) / "modelDescription.xml"))
        self.entry = ExtractedFmu(fmu=Path(path), dir=str(folder), md=md, sha256="")

    def get(self, _path):
        return self.entry


class _Server:
    """The child's side: one :class:`Slave` and the readers and writers made on it."""

    def __init__(self, conn, path, folder, role, logging_on):
        self.conn, self.log, self.sent = conn, [], 0
        self.getters, self.setters = [], []
        self.slave = Slave(path, role, self.log, logging_on, cache=_Folder(path, folder))

    def news(self) -> list:
        new = self.log[self.sent:]
        self.sent = len(self.log)
        return new

    def op(self, name, args):
        s = self.slave
        if name == "set":
            return self.setters[args[0]](args[1])
        if name == "get":
            return self.getters[args[0]]()
        if name == "step":
            return s.do_step(*args)
        if name == "getter":
            self.getters.append(s.getter(args[0]))
            return len(self.getters) - 1
        if name == "setter":
            self.setters.append(s.setter(args[0]))
            return len(self.setters) - 1
        if name == "set_all":
            return s.set_all(args[0])
        if name == "set1":
            return s.set(*args)
        if name == "init":
            return s.initialize(*args)
        if name == "failed":
            s.alive, s.terminate_ok = args
            return None
        raise ValueError(f"unknown operation {name!r}")

    def prefetch(self) -> dict:
        """Every reader's values right after a step (or the exception it raised)."""
        out = {}
        for i, get in enumerate(self.getters):
            try:
                out[i] = (True, get())
            except Exception as exc:  # noqa: BLE001 - raised again when the reader is called
                out[i] = (False, _exc_info(exc))
        return out

    def serve(self) -> None:
        while True:
            try:
                raw = self.conn.recv_bytes()
            except (EOFError, OSError):  # the rig is gone: free the FMU and leave
                self.slave.close()
                return
            fast = raw[:1] == b"S"
            ops = _step_ops(raw) if fast else pickle.loads(raw[1:])
            results, fresh = [], None
            try:
                for name, *args in ops:
                    if name == "close":
                        self.slave.close(*args)
                        _put(self.conn, ("ok", results, self.news(), None))
                        return
                    results.append(self.op(name, args))
                    if name == "step":
                        fresh = self.prefetch()
            except Exception as exc:  # noqa: BLE001 - the parent raises it again
                _put(self.conn, ("err", _exc_info(exc), self.news(), None))
                continue
            news = self.news()
            reply = _fast_reply(fresh) if fast and not news and fresh is not None else None
            if reply is not None:
                self.conn.send_bytes(reply)
            else:
                _put(self.conn, ("ok", results, news, fresh))


def _serve(conn, path, folder, role, logging_on) -> None:
    """The child process: open the FMU, say what it is, then answer messages."""
    try:
        server = _Server(conn, path, folder, role, logging_on)
    except Exception as exc:  # noqa: BLE001 - e.g. fmi2Instantiate failed: the parent says
        _put(conn, ("err", _exc_info(exc), [], None))
        return
    s = server.slave
    _put(conn, ("ok", [(s.fixed_step, s.fmi3, s.alive)], server.news(), None))
    server.serve()


class IsolatedSlave(VariableLookup):
    """A plant FMU instance in a child process, with :class:`rigs.cosim.slave.Slave`'s
    interface (the arguments of its constructor too: ``IsolatedSlave`` is a
    ``plant_slave`` for :func:`rigs.cosim.master.cosimulate`). The model description is
    read here (from the process's FMU cache); every FMI call is made in the child."""

    def __init__(self, path, role, log, logging_on=True, cache=None, timeout=CALL_TIMEOUT):
        if not (isinstance(timeout, (int, float)) and timeout > 0.0):
            raise ValueError(f"isolate timeout = {timeout!r} s: allowed a number > 0")
        self.path, self.role, self.log = Path(path), role, log
        self.timeout = float(timeout)
        self.alive, self.terminate_ok = False, True
        extracted = (cache if cache is not None else default_cache()).get(self.path)
        self.md, self.dir = extracted.md, extracted.dir
        if self.md.coSimulation is None:
            raise MasterError(f"{role} FMU {self.path.name} has no co-simulation interface")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.pending: list = []   # queued writes, sent with the next message
        self.fresh: dict = {}     # reader id -> (ok, values) read right after the last step
        self.last = ("open",)
        ctx = _context()
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, str(self.path), self.dir, role,
                                                     logging_on), daemon=True,
                                name=f"golfrig-{role}-fmu")
        _start(self.proc)
        child.close()  # the child's end lives in the child only: its death is our EOF
        self.pid = self.proc.pid
        try:
            (self.fixed_step, self.fmi3, self.alive), = self._recv()
        except BaseException:
            self._reap()
            raise

    # -- the messages -------------------------------------------------------------------
    def _send(self, ops) -> list:
        """Send the queued writes and ``ops`` as one message; the results of ``ops``."""
        ops = self.pending + ops
        self.pending, self.fresh = [], {}
        self.last = ops[-1]
        try:
            self.conn.send_bytes(b"P" + pickle.dumps(ops, pickle.HIGHEST_PROTOCOL))
        except OSError:
            raise self._crashed() from None
        return self._recv()

    def _recv(self) -> list:
        """The child's reply: its log lines appended, its exception raised again, the
        readers' values after a step kept; the results of the message's operations."""
        try:
            if not self.conn.poll(self.timeout):  # an answer, or the child's EOF
                raise self._hung()
            raw = self.conn.recv_bytes()
        except (EOFError, OSError):
            raise self._crashed() from None
        if raw[:1] == b"F":  # a step's reply in bytes: the readers' values
            self.fresh = _read_fast(raw)
            return []
        kind, payload, news, fresh = pickle.loads(raw[1:])
        self.log.extend(news)
        if kind == "err":
            _raise_again(payload)
        if fresh:
            self.fresh = fresh
        return payload

    def _where(self) -> str:
        """The FMI call the child was last sent, with its time for a step."""
        name, *args = self.last
        where = {"step": "fmi2DoStep", "set": "fmi2SetReal", "get": "fmi2GetReal",
                 "init": "the initialization", "open": "fmi2Instantiate",
                 "close": "fmi2Terminate/fmi2FreeInstance"}.get(name, name)
        return where + (f" at t = {args[0]:.6g} s" if name == "step" else "")

    def _crashed(self) -> PlantCrashed:
        self.alive = False
        self.proc.join(CLOSE_TIMEOUT)
        return PlantCrashed(f"{self.role} FMU crashed: {exit_reason(self.proc.exitcode)} in "
                            f"{self._where()} (it ran in a child process)")

    def _hung(self) -> PlantHung:
        """Kill the child that did not answer within :attr:`timeout`."""
        self.alive = False
        self.proc.kill()
        self.proc.join(CLOSE_TIMEOUT)
        return PlantHung(f"{self.role} FMU hung: no answer from {self._where()} within "
                         f"{self.timeout:g} s (it ran in a child process, now killed; "
                         f"--isolate-timeout sets the limit)")

    def _reap(self) -> None:
        self.conn.close()
        self.proc.join(CLOSE_TIMEOUT)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.proc.close()

    # -- Slave's interface ----------------------------------------------------------------
    def _raw(self, _fname):
        return None  # no library in this process: the master's lean link does not apply

    def set(self, name, value):
        self._send([("set1", name, value)])

    def set_all(self, values) -> None:
        self._send([("set_all", dict(values))])

    def getter(self, names):
        """A reader of ``names`` (a list of floats): the values the child read right after
        the last step when nothing was written since, else one round trip."""
        gid, = self._send([("getter", list(names))])
        send = self._send

        def get():
            if not self.pending and gid in self.fresh:
                ok, values = self.fresh[gid]
                if not ok:
                    self.fresh = {}
                    _raise_again(values)
                return values
            return send([("get", gid)])[-1]
        return get

    def setter(self, names):
        """A writer of Real ``names``: the call is queued and sent with the next message."""
        sid, = self._send([("setter", list(names))])

        def set_(values):
            self.pending.append(("set", sid, list(values)))
        return set_

    def initialize(self, t0, t_end):
        self._send([("init", t0, t_end)])

    def do_step(self, t, h):
        msg = _step_message(self.pending, t, h)
        if msg is None:
            self._send([("step", t, h)])
            return
        self.pending, self.fresh, self.last = [], {}, ("step", t, h)
        try:
            self.conn.send_bytes(msg)
        except OSError:
            raise self._crashed() from None
        self._recv()

    def failed(self, exc) -> None:
        """:meth:`rigs.cosim.slave.Slave.failed`, here and in the child."""
        if isinstance(exc, PlantCrashed):
            self.alive = False
            return
        status = getattr(exc, "status", None)
        if status == 3:
            self.terminate_ok = False
        elif status == 4 or (status is None and not isinstance(exc, FloatingPointError)):
            self.alive = False
        self.pending = []
        try:
            self._send([("failed", self.alive, self.terminate_ok)])
        except Exception:  # noqa: BLE001 - the first failure is the one reported
            self.alive = False

    def close(self, terminate=True):
        """Terminate and free the instance in the child (as :meth:`Slave.close` would),
        let the child exit and reap it; never raises."""
        try:
            if self.proc.exitcode is None:
                self.pending = []
                self._send([("close", terminate)])
        except Exception:  # noqa: BLE001 - a failing FMU must not hide the first error
            pass
        finally:
            self.alive = False
            try:
                self._reap()
            except ValueError:  # closed already
                pass


def _call(conn, fn, args, kwargs) -> None:
    try:
        conn.send((True, fn(*args, **kwargs)))
    except BaseException as exc:  # noqa: BLE001 - raised again in the parent
        try:
            conn.send((False, exc))  # the exception itself, when it pickles
        except Exception:  # noqa: BLE001 - else what it said
            conn.send((False, _exc_info(exc)))


def call_isolated(fn, *args, what="the plant FMU", **kwargs):
    """``fn(*args, **kwargs)`` in a child process of the fork server (``fn`` a
    module-level function, its arguments and result picklable); its exception raised
    again here (the exception itself when it pickles), :class:`PlantCrashed` if the child
    dies ("the plant FMU crashed in ... : signal 11 (SIGSEGV)")."""
    ctx = _context()
    conn, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_call, args=(child, fn, args, kwargs), daemon=True)
    _start(proc)
    child.close()
    try:
        if not conn.poll(PRECHECK_TIMEOUT):
            proc.kill()
            raise PlantHung(f"{what} hung in {getattr(fn, '__name__', fn)}: no answer "
                            f"within {PRECHECK_TIMEOUT:g} s (it ran in a child process, now "
                            f"killed)")
        ok, value = conn.recv()
    except (EOFError, OSError):
        proc.join(CLOSE_TIMEOUT)
        raise PlantCrashed(f"{what} crashed in {getattr(fn, '__name__', fn)}: "
                           f"{exit_reason(proc.exitcode)} (it ran in a child process)"
                           ) from None
    finally:
        conn.close()
        proc.join(CLOSE_TIMEOUT)
        if proc.is_alive():
            proc.kill()
            proc.join()
    if not ok:
        if isinstance(value, BaseException):
            raise value
        _raise_again(value)
    return value
