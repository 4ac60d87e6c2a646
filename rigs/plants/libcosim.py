"""golfrig's ``.ssp`` in libcosim (Open Simulation Platform, through libcosimpy): one run.

:func:`run_ssp` loads a package with libcosim's own SSP reader, steps it at ``h`` and
records, after each step k, the plant's head-speed output (of the state x_{k+1}) and the
controller's theta (of x_k: libcosim's fixed-step algorithm is Jacobi, the controller's
outputs lag one step). Used by ``tests/plants/test_ssp_export.py`` and
``scripts/interop_table.py``; libcosimpy is a test dependency, imported here when called.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LibcosimRun:
    """What :func:`run_ssp` recorded: ``time`` [s] of x_1 .. x_{N-1}, the controller's
    ``theta`` [rad] and the plant's head speed ``v`` [m/s] at those states, ``theta_end``
    [rad] of the last state x_N and the controller variables asked for (``values``)."""

    time: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    theta_end: float
    values: tuple


def run_ssp(ssp, t_end: float, h: float, *, v_name: str = "v_head",
            read: tuple = ()) -> LibcosimRun:
    """Run ``ssp`` in libcosim to ``t_end`` at the macro step ``h`` [s]; ``v_name``: the
    plant's head-speed variable (a vendor plant's own name); ``read``: controller variables
    whose final values to return. A failed step raises RuntimeError."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(h * 1e9)))
    idx = {r: ex.slave_index_from_instance_name(r) for r in ("plant", "controller")}
    vr = {r: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
          for r, i in idx.items()}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)

    def controller(*names):
        return obs.last_real_values(idx["controller"], [vr["controller"][n] for n in names])

    n = int(round(t_end / h))
    v_next, theta = [], []  # after step k: v_head(x_{k+1}), theta(x_k) (Jacobi)
    for _ in range(n):
        if not ex.step():
            raise RuntimeError("libcosim: a step failed")
        v_next.append(obs.last_real_values(idx["plant"], [vr["plant"][v_name]])[0])
        theta.append(controller("theta")[0])
    values = tuple(controller(*read)) if read else ()
    # theta of the last state x_N is the controller's output one step later: step once more
    ex.step()
    return LibcosimRun(np.arange(1, n) * h, np.asarray(theta[1:]), np.asarray(v_next[:-1]),
                       controller("theta")[0], values)
