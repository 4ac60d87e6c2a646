"""golfrig's HIL helper processes (emulator, fault proxy): both sides of their protocol.

Inside a helper, :func:`serve` prints a JSON ``ready`` line, runs the loop until it ends,
SIGTERM/SIGINT asks it to stop or its parent process is gone, and prints the JSON summary.
A helper never outlives the process that started it: :func:`spawn_module` passes its own
pid (``GOLFRIG_PARENT_PID``) and the helper's ``should_stop()`` turns true as soon as its
parent pid differs from it (the parent died, even by SIGKILL, and the helper was
re-parented); a helper started by hand watches the process that started it (its shell).
The check is one ``getppid`` per poll, so it works on any POSIX system and from any thread
(``prctl(PR_SET_PDEATHSIG)`` would be Linux-only and fires when the spawning *thread* ends).

For tests and benchmarks, :func:`spawn_module` starts ``python -m <module>`` with the
project on ``PYTHONPATH`` and waits (with a timeout) for that ready line;
:func:`stop_process` sends SIGTERM, kills if needed and returns the summary.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[2]


PARENT_ENV = "GOLFRIG_PARENT_PID"


def _python_env():
    env = dict(os.environ)
    env[PARENT_ENV] = str(os.getpid())
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PROJECT_ROOT),
                                                      env.get("PYTHONPATH")]))
    return env


def spawn_module(module: str, args, timeout: float = 20.0) -> subprocess.Popen:
    """Start ``python -m module args`` and wait (at most ``timeout`` [s]) for its JSON
    ``ready`` line on stdout. The caller must :func:`stop_process` it in a ``finally``."""
    proc = subprocess.Popen([sys.executable, "-m", module, *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=PROJECT_ROOT, env=_python_env())
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([proc.stdout], [], [], 0.1)
            if ready:
                line = proc.stdout.readline()
                if not line:
                    break
                if json.loads(line).get("event") == "ready":
                    return proc
            elif proc.poll() is not None:
                break
    except BaseException:
        stop_process(proc)
        raise
    err = stop_process(proc)
    raise RuntimeError(f"{module} did not become ready within {timeout} s: {err}")


def stop_process(proc: subprocess.Popen, timeout: float = 10.0):
    """SIGTERM ``proc``, wait, kill if needed; return its last JSON line as a dict (or its
    stderr text when there is none)."""
    if proc.poll() is None:
        proc.terminate()
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate(timeout=timeout)
    for line in reversed((out or "").splitlines()):
        try:
            return json.loads(line)
        except ValueError:
            continue
    return err


def serve(ready: dict, run, close) -> int:
    """Print ``ready`` as JSON, call ``run(should_stop) -> summary dict`` until it returns
    (``should_stop()`` turns true on SIGTERM or SIGINT, or when the parent process is gone),
    ``close()``, print the summary."""
    stop = {"flag": False}
    try:
        parent = int(os.environ.get(PARENT_ENV, ""))
    except ValueError:
        parent = os.getppid()

    def on_signal(signum, frame):
        stop["flag"] = True

    def should_stop():
        if not stop["flag"] and os.getppid() != parent:  # orphaned: stop like on SIGTERM
            stop["flag"] = True
        return stop["flag"]

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(json.dumps(dict(ready, event="ready")), flush=True)
        summary = run(should_stop)
    finally:
        close()
        for s, h in old.items():
            signal.signal(s, h)
    print(json.dumps(summary), flush=True)
    return 0
