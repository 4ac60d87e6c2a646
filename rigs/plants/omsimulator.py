"""OMSimulator (OpenModelica's FMI/SSP host) running golfrig's ``.ssp`` packages: a second
host that checks :mod:`rigs.plants.ssp_export` without golfrig's master.

* :func:`find_omsimulator`: the executable, if OMSimulator is installed (``$OMSIMULATOR``,
  an executable or an unpacked ``install`` folder; else ``~/.cache/oms/install``; else
  ``PATH``), or ``None``;
* :func:`run_ssp`: ``OMSimulator --stopTime=T --resultFile=res.mat PACKAGE`` in a folder of
  its own, and the result's columns (:func:`read_mat`);
* :func:`swing_rows`: the result as golfrig's table (``time``, ``theta``, ``v_head``, ...),
  one row per communication point, for :mod:`rigs.verify.metrics`.

What OMSimulator 3.0 does with a package (measured with golfrig's FMUs):

* it reads the system's ``org.openmodelica`` annotation (the fixed-step master ``oms-ma``
  and its ``stepSize``) and ``ssd:DefaultExperiment``; its command line sets the stop time
  anyway (``--stopTime``, default 1 s), so :func:`run_ssp` always passes it;
* its master steps every FMU over ``[t, t + h)``, writes a row, copies outputs to inputs
  in the order of the connections' dependency graph (a direct-feedthrough FMU's new
  outputs are read after its new inputs are set), and writes a second row at the same
  time. golfrig's controller has direct feedthrough and the plant has none, so the plant
  gets the command of the state it is in: golfrig's Gauss-Seidel order (no input delay),
  ``golfrig swing``'s default, not libcosim's Jacobi. The second row of each time is
  golfrig's row;
* its time is a running sum (``t += h``: 1e-13 s off after 2000 steps of 1 ms), and the
  last step is cut to end at the stop time (a step of ~1e-13 s: golfrig's FMUs take it;
  an FMU with ``canHandleVariableCommunicationStepSize="false"`` may refuse it);
* it ignores ``ssc:LinearTransformation`` on connections (OMSimulator issue 1560), so a
  vendor plant whose mapping needs factors or offsets does not run right in it.

The pythonfmu FMUs' shim needs a Python of the FMU's minor version with a shared libpython
(native/README.md, "How the shim finds Python"): :func:`run_ssp` names it with
``GOLFRIG_PYTHON`` (default: this interpreter). The native FMUs need nothing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

#: where the brief's README unpacks the tool
DEFAULT_INSTALL = Path.home() / ".cache" / "oms" / "install"


class OmsError(RuntimeError):
    """OMSimulator failed or wrote no result (the message holds its output); ``result``:
    the columns it wrote before it failed, or ``None``."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


def find_omsimulator():
    """The OMSimulator executable (a :class:`Path`) or ``None`` if it is not installed."""
    env = os.environ.get("OMSIMULATOR", "").strip()
    candidates = []
    if env:
        p = Path(env).expanduser()
        candidates += [p, p / "bin" / "OMSimulator", p / "install" / "bin" / "OMSimulator"]
    candidates.append(DEFAULT_INSTALL / "bin" / "OMSimulator")
    on_path = shutil.which("OMSimulator")
    if on_path:
        candidates.append(Path(on_path))
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    return None


def version(exe) -> str:
    """``OMSimulator --version``'s line, e.g. ``OMSimulator v3.0.0.post167-...``."""
    proc = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=60)
    return (proc.stdout.strip() or proc.stderr.strip()).splitlines()[0]


def read_mat(path) -> dict:
    """OpenModelica's MAT v4 result (``Aclass`` ``binTrans``): variable name -> values per
    row (parameters, stored once, repeated)."""
    from scipy.io import loadmat

    m = loadmat(str(path), chars_as_strings=False)
    names = ["".join(c).rstrip("\x00 ") for c in np.asarray(m["name"]).T]
    info = m["dataInfo"]
    n = m["data_2"].shape[1]
    out = {}
    for j, name in enumerate(names):
        matrix, col = int(info[0, j]), int(info[1, j])
        data = m[f"data_{matrix or 2}"]
        v = data[abs(col) - 1] * (1.0 if col > 0 else -1.0)
        out[name] = v if len(v) == n else np.full(n, v[0])
    return out


def run_ssp(ssp, t_end: float, workdir, *, exe=None, python=None, timeout=900) -> dict:
    """Run ``ssp`` in OMSimulator to ``t_end`` [s] in ``workdir``; the result's columns
    (:func:`read_mat`). Raises :class:`OmsError` when it fails or writes no result."""
    exe = exe or find_omsimulator()
    if exe is None:
        raise OmsError("OMSimulator is not installed (set OMSIMULATOR or unpack it under "
                       f"{DEFAULT_INSTALL})")
    work = Path(workdir)
    (work / "oms_tmp").mkdir(parents=True, exist_ok=True)
    res = work / "res.mat"
    res.unlink(missing_ok=True)
    env = dict(os.environ, GOLFRIG_PYTHON=str(python or sys.executable))
    env.pop("LD_PRELOAD", None)
    args = [str(exe), f"--stopTime={t_end!r}", "--resultFile=res.mat", "--tempDir=oms_tmp",
            str(Path(ssp).resolve())]
    proc = subprocess.run(args, cwd=work, env=env, capture_output=True, text=True,
                          timeout=timeout)
    log = (proc.stdout + proc.stderr).strip()
    if proc.returncode != 0 or "error:" in log or not res.is_file():
        raise OmsError(f"{' '.join(args)} (exit {proc.returncode}):\n{log}",
                       read_mat(res) if res.is_file() else None)
    return read_mat(res)


def swing_rows(cols: dict, h: float, plant_speed: str = "v_head") -> np.ndarray:
    """golfrig's table from OMSimulator's columns: the last row of each communication point
    (after the inputs were updated), ``time`` (OMSimulator's), the controller's ``theta``,
    ``dtheta``, ``E`` and joint state inputs, the plant's ``plant_speed`` as ``v_head``."""
    system = _system_prefix(cols)
    t = cols["time"]
    k = np.round(t / h).astype(np.int64)
    last = np.r_[k[1:] != k[:-1], True]
    fields = {"time": t, "theta": cols[system + "controller.theta"],
              "dtheta": cols[system + "controller.dtheta"],
              "E": cols[system + "controller.E"],
              "theta1": cols[system + "controller.theta1"],
              "theta2": cols[system + "controller.theta2"],
              "dtheta1": cols[system + "controller.dtheta1"],
              "dtheta2": cols[system + "controller.dtheta2"],
              "v_head": cols[system + "plant." + plant_speed]}
    out = np.zeros(int(last.sum()), dtype=[(f, "f8") for f in fields])
    for f, v in fields.items():
        out[f] = v[last]
    return out


def _system_prefix(cols: dict) -> str:
    """``<model>.<system>.``: the prefix OMSimulator gives every component's variables."""
    for name in cols:
        if name.endswith(".controller.theta"):
            return name[: -len("controller.theta")]
    raise OmsError("the result has no controller.theta")
