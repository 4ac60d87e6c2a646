"""OMSimulator 3.0 (OpenModelica's SSP host) runs ``golfrig swing --ssp``'s package, unedited,
to golfrig's own numbers (issue 24 item 1): the finish angle theta and the impact speed to
1e-9, for the pythonfmu FMUs (through the shim, ``GOLFRIG_PYTHON`` naming the Python) and
for the native source-code FMUs (no Python at all).

OMSimulator's fixed-step master copies outputs to inputs along the dependency graph after
each step (the controller's new commands after its new inputs), which is golfrig's
Gauss-Seidel order: ``golfrig swing``'s default run is the reference, no Jacobi run needed
(rigs/plants/omsimulator.py). Skipped, with the reason, where OMSimulator is not installed
(``$OMSIMULATOR`` or ``~/.cache/oms/install``): CI does not depend on it.
"""

from __future__ import annotations

import json
import sysconfig
import zipfile

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssv

from fmu_src.model.params import controller_params
from rigs.cli.main import EXIT_REQUIREMENTS, main
from rigs.cosim.results import read_csv
from rigs.plants.omsimulator import find_omsimulator, run_ssp, swing_rows
from rigs.plants.ssp_export import write_ssp
from rigs.verify.metrics import impact

OMS = find_omsimulator()
pytestmark = pytest.mark.skipif(
    OMS is None, reason="OMSimulator is not installed: unpack "
    "/work/shared/tools/oms-install.tgz under ~/.cache/oms or set OMSIMULATOR to it")

T_END, H = 6.0, 1e-3  # the default swing [s], its macro step [s]
TOL = 1e-9  # issue 24: theta [rad] and impact speed [m/s]


@pytest.fixture(scope="module")
def swing(built_fmus, tmp_path_factory):
    """``golfrig swing --ssp``'s package, its metrics.json and its table."""
    tmp = tmp_path_factory.mktemp("oms_swing")
    ssp, out = tmp / "run.ssp", tmp / "out"
    rc = main([str(a) for a in ("swing", "--t-end", T_END, "--ssp", ssp, "--out", out,
                                "--fmu-dir", built_fmus["plant"].parent, "--quiet",
                                "--no-plots")])
    assert rc in (0, EXIT_REQUIREMENTS)
    return ssp, json.loads((out / "metrics.json").read_text()), read_csv(out / "swing.csv")


def _impact_speed(rows) -> float:
    """golfrig's v_impact (rigs.verify.metrics.swing_metrics) of a table."""
    k, w = impact(rows)
    return float(rows["v_head"][k] + w * (rows["v_head"][k + 1] - rows["v_head"][k]))


def _check(cols, meta, table):
    rows = swing_rows(cols, H)
    n = int(round(T_END / H))
    assert len(rows) == n + 1
    # OMSimulator's time is a running sum: 1e-13 s off after thousands of steps
    assert np.max(np.abs(rows["time"] - np.arange(n + 1) * H)) < 1e-12
    m = meta["metrics"]
    assert abs(rows["theta"][-1] - m["theta_end"]) < TOL
    assert abs(_impact_speed(rows) - m["v_impact"]) < TOL
    # and the whole swing, row by row, relative to each signal's range: the closed loop
    # carries OMSimulator's ~1e-12 input differences (its running-sum time) through 6000
    # steps (measured with the robust plan: 2e-8 rad/s in dtheta1 of a 20 rad/s range,
    # 1e-9 of it; the 1e-9 is on theta at the end and the impact speed, above)
    for name in ("theta", "theta1", "theta2", "dtheta1", "dtheta2", "v_head"):
        span = float(np.ptp(table[name]))
        err = float(np.max(np.abs(rows[name] - table[name])))
        assert err < 1e-8 * (1.0 + span), (name, err, span)


@pytest.mark.skipif(not sysconfig.get_config_var("Py_ENABLE_SHARED"),
                    reason="this Python has no shared libpython for the FMUs' shim to load "
                    "in OMSimulator (native/README.md, platform floor)")
def test_omsimulator_runs_the_swing_package_to_golfrigs_numbers(swing, tmp_path):
    ssp, meta, table = swing
    cols = run_ssp(ssp, T_END, tmp_path, exe=OMS)
    system = next(c for c in cols if c.endswith(".controller.E_margin"))[:-len("E_margin")]
    # the package's parameter sets were applied: the planned E_margin and omega, exact
    # (the planned omega is not the FMU's default; E_margin may be: the trim's plans
    # often solve to its start value 1.0)
    assert cols[system + "E_margin"][0] == meta["plan"]["E_margin"]
    assert cols[system + "omega"][0] == meta["plan"]["omega"] != controller_params().omega
    _check(cols, meta, table)


@pytest.fixture(scope="module")
def native_fmus(built_fmus, tmp_path_factory):
    from native.native_fmu import build_native

    return build_native(tmp_path_factory.mktemp("oms_native"), built_fmus, win64=False)


def _parameters(ssp, comp, tmp) -> dict:
    path = tmp / f"{comp}.ssv"
    with zipfile.ZipFile(ssp) as z:
        path.write_bytes(z.read(f"resources/{comp}.ssv"))
    return {p.name: float(p.value) for p in read_ssv(str(path)).parameters}


def test_omsimulator_runs_the_native_fmus_package_without_python(swing, native_fmus,
                                                                   tmp_path):
    ssp, meta, table = swing
    native = write_ssp(tmp_path / "native.ssp", native_fmus["plant"],
                       native_fmus["controller"], _parameters(ssp, "plant", tmp_path),
                       _parameters(ssp, "controller", tmp_path), h=H, t_end=T_END)
    # no Python to be found: the shim is not in these FMUs, nothing looks for one
    cols = run_ssp(native, T_END, tmp_path / "run", exe=OMS, python="/nonexistent/python3")
    _check(cols, meta, table)


def test_omsimulator_reads_the_step_from_the_package(swing, native_fmus, tmp_path):
    """The macro step travels in the package: the same swing at h = 2 ms runs at 2 ms."""
    ssp, _, _ = swing
    two = write_ssp(tmp_path / "h2.ssp", native_fmus["plant"], native_fmus["controller"],
                    _parameters(ssp, "plant", tmp_path),
                    _parameters(ssp, "controller", tmp_path), h=2e-3, t_end=0.1)
    cols = run_ssp(two, 0.1, tmp_path / "run", exe=OMS)
    times = np.unique(np.round(cols["time"], 9))
    assert np.allclose(np.diff(times), 2e-3) and len(times) == 51
