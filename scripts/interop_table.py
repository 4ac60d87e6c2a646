"""Regenerate the host table of docs/interop.md: golfrig's FMI 2.0 and 3.0 FMUs and its
``.ssp`` package run in each host that is present (fmpy, libcosim, OMSimulator), every run compared
with golfrig's own master on the same swing (finish angle theta_end and impact speed).

    PYTHONPATH=. python scripts/interop_table.py [--fmu-dir DIR] [--t-end 6] [--out FILE]
                                                 [--print]

* the FMUs: ``golfrig build --native --fmi-version 3``'s (``build_fmus.build(DIR,
  native=True, fmi_version=3)``, only the stale ones rebuilt; default build/fmus), and the
  vendor plant ZenithArm compiled from tests/fixtures (its mapping needs linear
  transformations);
* the reference: ``golfrig swing --ssp`` in both couplings (the package is the same; the
  Gauss-Seidel run is the default, the Jacobi run is the timing of hosts that step every
  FMU and then copy outputs);
* FMI 3.0: ``golfrig swing --fmi-version 3 --ssp`` against the Gauss-Seidel reference, and
  its package offered to libcosim and OMSimulator (a refusal gets the host's message);
* each host runs the package (or the FMUs) and the table gives the largest differences;
  a host that is not installed gets a row saying so. The table replaces the lines between
  the ``interop-table`` markers of ``--out`` (default docs/interop.md); ``--print`` only
  prints it.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import importlib.util
import io
import json
import re
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402
from rigs.cli.main import main as golfrig  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.cosim.results import read_csv  # noqa: E402
from rigs.plants import omsimulator  # noqa: E402
from rigs.plants.ssp_export import write_ssp  # noqa: E402
from rigs.verify.metrics import impact  # noqa: E402

H = 1e-3
BEGIN, END = "<!-- interop-table:begin -->", "<!-- interop-table:end -->"
ZENITH = ROOT / "tests" / "fixtures" / "vendor_plant" / "zenith_arm.ssd"
HEADER = ("| host | version | FMUs | what was checked | reference | Δ impact speed [m/s] "
          "| Δ θ_end [rad] |\n|---|---|---|---|---|---|---|")


def _impact_speed(t, theta, v) -> float:
    s = np.zeros(len(t), dtype=[("time", "f8"), ("theta", "f8")])
    s["time"], s["theta"] = t, theta
    k, w = impact(s)
    return float(v[k] + w * (v[k + 1] - v[k]))


def _fmt(x) -> str:
    return x if isinstance(x, str) else f"{x:.1e}"


def row(host, version, fmus, checked, reference, dv, dtheta) -> str:
    cells = (host, version, fmus, checked, reference, _fmt(dv), _fmt(dtheta))
    return "| " + " | ".join(cells) + " |"


class Swing:
    """One ``golfrig swing --ssp`` run: the package, metrics.json and the table."""

    def __init__(self, work: Path, fmu_dir: Path, t_end: float, coupling: str, *extra):
        self.ssp, out = work / f"{coupling}.ssp", work / f"out_{coupling}"
        argv = ["swing", "--t-end", t_end, "--ssp", self.ssp, "--out", out, "--fmu-dir",
                fmu_dir, "--quiet", "--no-plots", "--coupling", coupling, *extra]
        quiet = io.StringIO()
        with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
            rc = golfrig([str(a) for a in argv])
        if rc not in (0, 3):  # 3: a requirement failed (the heavy club), the run is whole
            raise SystemExit(f"golfrig {' '.join(map(str, argv))}: exit {rc}")
        self.metrics = json.loads((out / "metrics.json").read_text())["metrics"]
        self.table = read_csv(out / "swing.csv")
        self.t_end = t_end

    def parameters(self, comp: str) -> dict:
        from fmpy.ssp.ssd import read_ssv

        path = self.ssp.parent / f"{comp}.ssv"
        with zipfile.ZipFile(self.ssp) as z:
            path.write_bytes(z.read(f"resources/{comp}.ssv"))
        return {p.name: float(p.value) for p in read_ssv(str(path)).parameters}

    def diff(self, v_impact: float, theta_end: float):
        return abs(v_impact - self.metrics["v_impact"]), abs(theta_end - self.metrics["theta_end"])


def fmpy_rows(fmus, gs: Swing, jac: Swing) -> list[str]:
    import fmpy
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import ParameterSet, read_ssv
    from fmpy.validation import validate_fmu

    ver = f"fmpy {fmpy.__version__}"
    problems = sum(len(validate_fmu(str(fmus[k]))) for k in
                   ("plant", "controller", "plant_native", "controller_native"))
    rows = [row("fmpy", ver, "pythonfmu, native", "`fmpy.validation.validate_fmu` of the "
                f"four FMUs: {problems} problems", "-", "-", "-")]
    res = cosimulate(fmus["plant_native"], fmus["controller_native"], t_end=gs.t_end, h=H,
                     plant_params=gs.parameters("plant"),
                     controller_params=gs.parameters("controller"), logging_on=False)
    d = res.data
    rows.append(row("fmpy (golfrig's master)", ver, "native", "the package's parameters, "
                    "Gauss-Seidel", "`golfrig swing` (pythonfmu)",
                    *gs.diff(_impact_speed(d["time"], d["theta"], d["v_head"]),
                             d["theta"][-1])))
    params = []
    for comp in ("plant", "controller"):
        for p in read_ssv(str(gs.ssp.parent / f"{comp}.ssv")).parameters:
            p.name = f"{comp}.{p.name}"
            params.append(p)
    r = simulate_ssp(str(gs.ssp), stop_time=gs.t_end, step_size=H,
                     parameter_set=ParameterSet(parameters=params))
    # row j: the controller's theta of the x_j it saw, the plant after step j
    v = _impact_speed(r["time"][1:], r["controller.theta"][1:], r["plant.v_head"][:-1])
    rows.append(row("fmpy SSP runner", ver, "pythonfmu", "`simulate_ssp` of the package, "
                    "bindings passed by hand (it ignores them); connectors start at 0",
                    "`golfrig swing --coupling jacobi`", *jac.diff(v, np.nan)[:1], "-"))
    return rows


def _libcosim_run(ssp, t_end, v_name="v_head"):
    """(impact speed, theta of the plant's last state) of libcosim running ``ssp``."""
    from rigs.plants.libcosim import run_ssp

    r = run_ssp(ssp, t_end, H, v_name=v_name)
    return _impact_speed(r.time, r.theta, r.v), r.theta_end


def libcosim_rows(fmus, jac: Swing, vendor_jac) -> list[str]:
    try:
        ver = f"libcosimpy {importlib.metadata.version('libcosimpy')}"
        import libcosimpy  # noqa: F401
    except (ImportError, importlib.metadata.PackageNotFoundError):
        return [row("libcosim", "not installed", "-", "skipped", "-", "-", "-")]
    rows = [row("libcosim", ver, "pythonfmu", "`CosimExecution.from_ssp_file` of the "
                "package, unedited (bindings, step annotation)",
                "`golfrig swing --coupling jacobi`", *jac.diff(*_libcosim_run(jac.ssp,
                                                                          jac.t_end)))]
    native = write_ssp(jac.ssp.parent / "native_jacobi.ssp", fmus["plant_native"],
                       fmus["controller_native"], jac.parameters("plant"),
                       jac.parameters("controller"), h=H, t_end=jac.t_end)
    rows.append(row("libcosim", ver, "native", "the same package with the native FMUs",
                    "`golfrig swing --coupling jacobi`",
                    *jac.diff(*_libcosim_run(native, jac.t_end))))
    if vendor_jac is not None:
        rows.append(row("libcosim", ver, "vendor ZenithArm + controller", "the vendor "
                        "package (mapping as `ssc:LinearTransformation`)",
                        "`golfrig swing --plant ZenithArm.fmu --mapping ... --coupling "
                        "jacobi`", *vendor_jac.diff(*_libcosim_run(
                            vendor_jac.ssp, vendor_jac.t_end, "head.speed"))))
    return rows


def _oms(exe, ssp, t_end, work, plant_speed="v_head", **kw):
    cols = omsimulator.run_ssp(ssp, t_end, work, exe=exe, **kw)
    rows = omsimulator.swing_rows(cols, H, plant_speed)
    return _impact_speed(rows["time"], rows["theta"], rows["v_head"]), rows["theta"][-1]


def oms_rows(fmus, gs: Swing, vendor_gs, work: Path) -> list[str]:
    exe = omsimulator.find_omsimulator()
    if exe is None:
        return [row("OMSimulator", "not installed", "-", "skipped (set OMSIMULATOR or unpack "
                    "it under ~/.cache/oms)", "-", "-", "-")]
    ver = omsimulator.version(exe).replace("|", "/")
    cmd = f"`OMSimulator --stopTime={gs.t_end:g} --resultFile=res.mat run.ssp`"
    rows = [row("OMSimulator", ver, "pythonfmu (shim, `GOLFRIG_PYTHON`)", f"{cmd}, the "
                "package unedited", "`golfrig swing` (Gauss-Seidel)",
                *gs.diff(*_oms(exe, gs.ssp, gs.t_end, work / "oms_py")))]
    native = write_ssp(work / "native_gs.ssp", fmus["plant_native"], fmus["controller_native"],
                       gs.parameters("plant"), gs.parameters("controller"), h=H,
                       t_end=gs.t_end)
    rows.append(row("OMSimulator", ver, "native (no Python)", "the same package with the "
                    "native FMUs", "`golfrig swing` (Gauss-Seidel)",
                    *gs.diff(*_oms(exe, native, gs.t_end, work / "oms_native",
                                   python="/nonexistent/python3"))))
    if vendor_gs is not None:
        rows.append(_oms_vendor_row(exe, ver, vendor_gs, work))
    return rows


def _oms_vendor_row(exe, ver, vendor_gs: Swing, work: Path) -> str:
    """The vendor package in OMSimulator: what it computes before it stops, and why."""
    try:
        dv, dth = vendor_gs.diff(*_oms(exe, vendor_gs.ssp, vendor_gs.t_end,
                                       work / "oms_vendor", plant_speed="head.speed"))
        note = ""
    except TypeError:  # no impact in its result
        dv, dth, note = "no impact", "-", ""
    except omsimulator.OmsError as e:
        msgs = [re.sub(r"^.*\(logStatus\w+\): ", "", ln.split("error:", 1)[1].strip())
                for ln in str(e).splitlines() if "error:" in ln]
        note = f"; then it fails: {msgs[0]}" if msgs else "; then it fails"
        dv = dth = "no result"
        if e.result is not None:
            rows = omsimulator.swing_rows(e.result, H, "head.speed")
            table = vendor_gs.table
            n = min(len(rows), len(table))
            gap = {c: np.max(np.abs(rows[c][:n] - table[c][:n])) for c in ("v_head", "theta")}
            dv = f"{gap['v_head']:.1e} (v_head, whole run)"
            dth = f"{gap['theta']:.1e} (θ, whole run)"
    return row("OMSimulator", ver, "vendor ZenithArm + controller", "the vendor package: "
               "it ignores `ssc:LinearTransformation` (OMSimulator issue 1560)" + note,
               "`golfrig swing --plant ... --mapping ...`", dv, dth)


def _host_error(e: Exception) -> str:
    """The host's own words for a refusal: its error lines, else the exception's text."""
    lines = [ln.split("error:", 1)[1].strip() for ln in str(e).splitlines() if "error:" in ln]
    text = lines[0] if lines else str(e).strip().splitlines()[0]
    return text.replace("|", "/").replace("`", "'")


def fmi3_rows(fmus, gs: Swing, s3: Swing, work: Path) -> list[str]:
    """FMI 3.0 (issue 24 item 3): the native C core as FMI 3.0 FMUs in every host."""
    import fmpy
    from fmpy.validation import validate_fmu

    ver = f"fmpy {fmpy.__version__}"
    keys = [k for k in fmus if k.endswith(("_fmi3", "_pythonfmu3"))]
    problems = sum(len(validate_fmu(str(fmus[k]))) for k in keys)
    kinds = "native, pythonfmu3" if "plant_pythonfmu3" in fmus else "native"
    rows = [row("fmpy", ver, f"FMI 3.0 {kinds}", "`fmpy.validation.validate_fmu` of the "
                f"{len(keys)} FMI 3.0 FMUs: {problems} problems", "-", "-", "-"),
            row("fmpy `FMU3Slave` (golfrig's master)", ver, "FMI 3.0 native",
                "`golfrig swing --fmi-version 3`", "`golfrig swing` (pythonfmu, FMI 2.0)",
                *gs.diff(s3.metrics["v_impact"], s3.metrics["theta_end"]))]
    if "plant_pythonfmu3" in fmus:
        from native.fmi3_pythonfmu3 import available

        res = cosimulate(fmus["plant_pythonfmu3"], fmus["controller_pythonfmu3"],
                         t_end=gs.t_end, h=H, plant_params=gs.parameters("plant"),
                         controller_params=gs.parameters("controller"), logging_on=False)
        d = res.data
        rows.append(row("fmpy `FMU3Slave` (golfrig's master)", ver,
                        f"FMI 3.0 pythonfmu3 {available()}", "the package's parameters, "
                        "Gauss-Seidel", "`golfrig swing` (pythonfmu, FMI 2.0)",
                        *gs.diff(_impact_speed(d["time"], d["theta"], d["v_head"]),
                                 d["theta"][-1])))
    else:
        rows.append(row("fmpy `FMU3Slave` (golfrig's master)", ver, "FMI 3.0 pythonfmu3",
                        "skipped: pythonfmu3 is not installed (`pip install pythonfmu3`)",
                        "-", "-", "-"))
    try:
        ver = f"libcosimpy {importlib.metadata.version('libcosimpy')}"
        import libcosimpy  # noqa: F401
        try:
            got = s3.diff(*_libcosim_run(s3.ssp, s3.t_end))
            what = "the `--fmi-version 3` package, unedited"
        except Exception as e:  # noqa: BLE001 - a host refusing FMI 3.0 is the finding
            got = ("not loaded", "-")
            what = (f"the `--fmi-version 3` package: refused ({_host_error(e)}); libcosim "
                    "imports FMI 1.0/2.0 only (its FMI Library has no FMI 3.0 import)")
        rows.append(row("libcosim", ver, "FMI 3.0 native", what,
                        "`golfrig swing --fmi-version 3` (Jacobi: any Δ is the coupling)",
                        *got))
    except (ImportError, importlib.metadata.PackageNotFoundError):
        rows.append(row("libcosim", "not installed", "FMI 3.0 native", "skipped", "-", "-",
                        "-"))
    exe = omsimulator.find_omsimulator()
    if exe is None:
        rows.append(row("OMSimulator", "not installed", "FMI 3.0 native", "skipped", "-", "-",
                        "-"))
        return rows
    ver = omsimulator.version(exe).replace("|", "/")
    try:
        got = s3.diff(*_oms(exe, s3.ssp, s3.t_end, work / "oms_fmi3",
                            python="/nonexistent/python3"))
        what = "the `--fmi-version 3` package, unedited"
    except (omsimulator.OmsError, TypeError) as e:
        got = ("not loaded", "-")
        what = (f"the `--fmi-version 3` package: refused (`{_host_error(e)}`): its "
                "co-simulation component (`ComponentFMUCS::NewComponent`) accepts FMI 2.0 "
                "only, though its fmi4c library reads FMI 3.0")
    rows.append(row("OMSimulator", ver, "FMI 3.0 native", what,
                    "`golfrig swing --fmi-version 3`", *got))
    return rows


def _vendor(work: Path):
    """ZenithArm.fmu from tests/fixtures (a C compiler needed), or None."""
    path = ROOT / "tests" / "fixtures" / "build_vendor.py"
    spec = importlib.util.spec_from_file_location("golfrig_build_vendor", path)
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
        return mod.build_vendor(work / "vendor", "zenith")
    except Exception as e:  # noqa: BLE001 - the vendor rows are optional
        print(f"interop_table: no vendor plant ({e})", file=sys.stderr)
        return None


def table(fmu_dir: Path, t_end: float, work: Path) -> str:
    fmus = build_fmus.build(fmu_dir, native=True, fmi_version=3)
    gs = Swing(work, fmu_dir, t_end, "gauss-seidel")
    (work / "fmi3").mkdir()
    s3 = Swing(work / "fmi3", fmu_dir, t_end, "gauss-seidel", "--fmi-version", "3")
    jac = Swing(work, fmu_dir, t_end, "jacobi")
    zen = _vendor(work)
    vendor = {}
    if zen is not None:
        for coupling in ("gauss-seidel", "jacobi"):
            w = work / f"vendor_{coupling}"
            w.mkdir()
            vendor[coupling] = Swing(w, fmu_dir, t_end, coupling, "--plant", zen,
                                     "--mapping", ZENITH)
    lines = [HEADER, *fmpy_rows(fmus, gs, jac),
             *libcosim_rows(fmus, jac, vendor.get("jacobi")),
             *oms_rows(fmus, gs, vendor.get("gauss-seidel"), work),
             *fmi3_rows(fmus, gs, s3, work)]
    return "\n".join(lines) + (f"\n\nFMI 2.0 and 3.0 co-simulation, the {t_end:g} s planned "
                               f"swing at "
                               f"h = {H:g} s; Δ: largest absolute difference. Regenerate: "
                               "`PYTHONPATH=. python scripts/interop_table.py`.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", type=Path, default=build_fmus.DEFAULT_OUT)
    ap.add_argument("--t-end", type=float, default=6.0)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "interop.md")
    ap.add_argument("--print", action="store_true", help="print the table, write nothing")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="golfrig_interop_") as tmp:
        text = table(args.fmu_dir, args.t_end, Path(tmp))
    if args.print:
        print(text)
        return 0
    doc = args.out.read_text()
    if BEGIN not in doc or END not in doc:
        raise SystemExit(f"{args.out}: no {BEGIN} ... {END} markers")
    head, rest = doc.split(BEGIN, 1)
    args.out.write_text(f"{head}{BEGIN}\n{text}\n{END}{rest.split(END, 1)[1]}")
    print(f"interop_table: {args.out} updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
