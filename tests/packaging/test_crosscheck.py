"""The built FMUs against the committed cross-check reference set (tests/crosscheck/).

Each FMU runs through ``fmpy.simulate_fmu`` with its ``_in.csv`` and ``_ref.opt``; every
signal must satisfy ``|y - y_ref| <= abs + rel * |y_ref|`` at every sample, with the
tolerances below (not fmpy's +-10 % band). The references come from ``fmu_src`` directly,
so on one machine the FMUs agree bit for bit; the tolerances leave room for another
platform's libm (last-bit differences, amplified over 500 steps through the stiff stops).
Regenerate with ``python build_fmus.py --crosscheck tests/crosscheck``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.util import read_csv, read_ref_opt_file

import build_fmus

HERE = Path(__file__).resolve().parents[1] / "crosscheck"
REGEN = "regenerate with `python build_fmus.py --crosscheck tests/crosscheck`"

#: signal -> (abs, rel). Plant: a 1e-15 rad/s change of dtheta1_0 grows to 1e-10 rad/s in
#: dtheta2 over this run (measured), so last-bit differences stay far below 1e-8 rad and
#: 1e-7 rad/s; the stop torque multiplies angle errors by d(tau_st)/d(theta2) ~ 1e5
#: N.m/rad deep in a stop. Applied torques are clipped copies of the exactly-read inputs
#: and the flags must match exactly.
TOLERANCES = {
    "GolfrigPlant": {
        "theta1": (1e-8, 1e-9), "theta2": (1e-8, 1e-9),
        "dtheta1": (1e-7, 1e-9), "dtheta2": (1e-7, 1e-9),
        "tau_st": (1e-3, 1e-8),
        "v_head": (1e-7, 1e-9), "v_head_x": (1e-7, 1e-9),
        "tau1_applied": (1e-12, 0.0), "tau2_applied": (1e-12, 0.0),
        "saturated": (0.0, 0.0),
    },
    # The controller is one evaluation of the law per sample (no accumulation): only the
    # last bits may differ, through divisions by a2 and a1 of order 1e-2.
    "GolfrigController": {
        "tau1": (1e-9, 1e-10), "tau2": (1e-9, 1e-10),
        "theta": (1e-12, 1e-12), "dtheta": (1e-12, 1e-12),
        "E": (1e-10, 1e-12), "E_star": (1e-10, 1e-12),
        "phase": (0.0, 0.0), "comp_active": (0.0, 0.0), "tau2_over": (1e-9, 1e-10),
    },
}
NAMES = {"GolfrigPlant": "plant", "GolfrigController": "controller"}


def _files(model):
    folder = HERE / model
    return (read_csv(folder / f"{model}_in.csv"), read_csv(folder / f"{model}_ref.csv"),
            read_ref_opt_file(folder / f"{model}_ref.opt"))


@pytest.mark.parametrize("model", sorted(TOLERANCES))
def test_fmu_reproduces_reference(built_fmus, model):
    inputs, ref, opts = _files(model)
    names = list(ref.dtype.names[1:])
    assert set(names) == set(TOLERANCES[model]), f"reference columns changed; {REGEN}"
    res = simulate_fmu(str(built_fmus[NAMES[model]]), start_time=opts["StartTime"],
                       stop_time=opts["StopTime"], output_interval=opts["StepSize"],
                       input=inputs, output=names)
    assert np.array_equal(res["time"], ref["time"])  # same grid t_k = t0 + k h (exact)
    worst = {}
    for name in names:
        tol_abs, tol_rel = TOLERANCES[model][name]
        y, y_ref = res[name].astype(float), ref[name]
        excess = np.abs(y - y_ref) - (tol_abs + tol_rel * np.abs(y_ref))
        worst[name] = float(np.max(np.abs(y - y_ref)))
        bad = np.flatnonzero(excess > 0.0)
        assert bad.size == 0, (f"{model}.{name}: {bad.size} samples out of tolerance, first at "
                               f"t = {ref['time'][bad[0]]} s: {y[bad[0]]!r} vs {y_ref[bad[0]]!r}"
                               f" ({REGEN} if fmu_src changed on purpose)")
    print(model, "max |y - y_ref|:", worst)


def test_reference_set_exercises_the_hard_parts():
    _, plant, _ = _files("GolfrigPlant")
    assert 0.0 < plant["saturated"].mean() < 1.0          # the limits clip part of the time
    assert plant["tau_st"].min() < 0.0 < plant["tau_st"].max()  # both wrist stops hit
    _, ctrl, _ = _files("GolfrigController")
    assert set(ctrl["phase"]) == {0.0, 1.0}               # both laws, (15) and (20)
    assert set(ctrl["comp_active"]) == {0.0, 1.0}         # compensation (22) on and off
    # no sample sits on a switching surface, where a last-bit difference could flip a flag
    assert np.abs(ctrl["theta"]).min() > 1e-6
    assert np.abs(ctrl["tau2_over"][ctrl["comp_active"] > 0]).min() > 1e-6


@pytest.mark.parametrize("model", sorted(TOLERANCES))
def test_committed_reference_is_current(model):
    _, u, out_names, rows = build_fmus.crosscheck_reference(NAMES[model])
    inputs, ref, _ = _files(model)
    assert list(ref.dtype.names[1:]) == out_names, REGEN
    # written with repr: an up-to-date file round-trips exactly (0 tolerance)
    assert np.array_equal(np.array(rows), np.array([list(r)[1:] for r in ref])), REGEN
    assert np.array_equal(np.array(u), np.array([list(r)[1:] for r in inputs])), REGEN
