"""The result table every rig produces: a numpy structured array with ``time`` first.

Row k describes the communication point t_k = t0 + k*h: the plant state x_k, the
controller's commands u_k computed from x_k, and the torques the plant applied over
[t_k, t_k + h) (its saturated copy of u_k). The master, both references and the HIL rig
write the same columns, so metrics, plots and CSV writing serve them all.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
from pathlib import Path

import numpy as np

#: (column, unit, description). The order is the CSV column order.
COLUMNS = (
    ("time", "s", "communication point t_k"),
    ("theta1", "rad", "shoulder angle"),
    ("theta2", "rad", "wrist angle"),
    ("dtheta1", "rad/s", "shoulder speed"),
    ("dtheta2", "rad/s", "wrist speed"),
    ("tau1_cmd", "N.m", "shoulder torque command from the controller"),
    ("tau2_cmd", "N.m", "wrist torque command from the controller"),
    ("tau1", "N.m", "shoulder torque applied by the plant (saturated)"),
    ("tau2", "N.m", "wrist torque applied by the plant (saturated)"),
    ("tau_st", "N.m", "joint-stop torque"),
    ("theta", "rad", "pseudo-link angle"),
    ("dtheta", "rad/s", "pseudo-link speed"),
    ("E", "rad2/s2", "pseudo energy (14)"),
    ("E_star", "rad2/s2", "target pseudo energy"),
    ("E_st", "N.m", "stop elastic energy, normalised units (12)-(13)"),
    ("phase", "1", "0 pre-impact, 1 post-impact"),
    ("comp_active", "1", "torque compensation (22) active"),
    ("tau2_over", "N.m", "wrist torque moved to the shoulder"),
    ("v_head", "m/s", "club-head speed"),
    ("v_head_x", "m/s", "horizontal club-head velocity"),
)
NAMES = tuple(c[0] for c in COLUMNS)
UNITS = {c[0]: c[1] for c in COLUMNS}
DTYPE = np.dtype([(n, "f8") for n in NAMES])


def step_count(t0: float, t_end: float, h: float) -> int:
    """Number of macro steps of length ``h`` [s] from ``t0`` that end at or before ``t_end``.

    Rounded down (to 1e-9 of a step, for round-off): the last step never passes the stop
    time an FMU was told in setupExperiment.
    """
    return int(math.floor((t_end - t0) / h + 1e-9))


def to_array(rows) -> np.ndarray:
    """Structured array from a list of row tuples in :data:`NAMES` order. Every column is
    float64, so a full list converts in one go to a float array viewed as the table (the
    same values bit for bit as a record-by-record conversion: a Python int or float
    becomes the same float64 either way); rows of another width go the record way, which
    names the mismatch."""
    if not rows:
        return np.zeros(0, dtype=DTYPE)
    if len(rows[0]) == len(DTYPE.names):
        return np.array(rows, dtype=np.float64).view(DTYPE).reshape(len(rows))
    return np.rec.fromrecords(rows, dtype=DTYPE).view(np.ndarray)


def _umask() -> int:
    """The process's file-creation mask, read without changing it (Linux), else 0o022."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


def write_csv(path, data: np.ndarray, meta: dict | None = None) -> Path:
    """Write ``data`` as CSV with a header row ``name [unit]``; ``meta`` as ``# k = v``
    comment lines first. Returns the path.

    Atomic: the file is written to a temp file in the same folder, flushed to disk and
    renamed over ``path`` (``os.replace``), so a reader (or a second run writing the same
    path at the same time) sees either the old file or one complete new one, never a mix or
    a truncated file; the last writer wins. A failed write leaves ``path`` untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # as open() would have made it, not mkstemp's 0600
        with os.fdopen(fd, "w", newline="") as f:
            for k, v in (meta or {}).items():
                f.write(f"# {k} = {v}\n")
            w = csv.writer(f)
            names = data.dtype.names
            w.writerow([f"{n} [{UNITS.get(n, '')}]" for n in names])
            for row in data.tolist():  # rows of Python numbers
                w.writerow([repr(float(v)) if math.isfinite(v) else str(float(v))
                            for v in row])
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    try:  # make the rename itself durable (best effort: not every filesystem allows it)
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass
    return path


def read_csv(path) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` back into a structured array."""
    with Path(path).open() as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    header = next(csv.reader([lines[0]]))
    names = [h.split(" [")[0] for h in header]
    rows = [tuple(float(v) for v in r) for r in csv.reader(lines[1:]) if r]
    return np.array(rows, dtype=np.dtype([(n, "f8") for n in names]))
