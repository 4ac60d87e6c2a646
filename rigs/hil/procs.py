"""golfrig's HIL helper processes (emulator, fault proxy): both sides of their protocol.

Inside a helper, :func:`serve` prints a JSON ``ready`` line, runs the loop until it ends or
SIGTERM/SIGINT asks it to stop, and prints the JSON summary. For tests and benchmarks,
:func:`spawn_module` starts ``python -m <module>`` with the project on ``PYTHONPATH`` and
waits (with a timeout) for that ready line; :func:`stop_process` sends SIGTERM, kills if
needed and returns the summary.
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


def _python_env():
    env = dict(os.environ)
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
    (``should_stop()`` turns true on SIGTERM or SIGINT), ``close()``, print the summary."""
    stop = {"flag": False}

    def on_signal(signum, frame):
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(json.dumps(dict(ready, event="ready")), flush=True)
        summary = run(lambda: stop["flag"])
    finally:
        close()
        for s, h in old.items():
            signal.signal(s, h)
    print(json.dumps(summary), flush=True)
    return 0
