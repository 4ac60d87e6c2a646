"""FMUs that work on the next machine: the shim finds a matching Python at run time.

The "next machine" is simulated on this one, in a plain C host (``native/c_host.c``, no
Python in the process):

* a copy of the built plant FMU whose build-time record
  (``resources/golfrig_python.txt``) names paths that do not exist (another machine's
  venv, standard library and libpython), and
* an environment with nothing but ``PATH``, holding only a system Python of the FMU's
  minor version (not the build venv; the FMU imports only the standard library and what it
  bundles, so a bare interpreter is all it needs).

The shim must find that interpreter on ``PATH`` (or through ``GOLFRIG_PYTHON``) and run the
FMU to the same numbers as with the build's own Python; when nothing matches, the error
names everything it tried. The platform floor written in native/README.md is checked
against the binaries.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from native.build_native import compile_c_host

ROOT = Path(__file__).resolve().parents[2]
HOST_TIMEOUT = 120  # s, bound on one c_host run (a few hundred ms expected)
VERSION = f"{sys.version_info.major}.{sys.version_info.minor}"
ROWS = [(1.0, 0.0)] * 20 + [(0.0, 0.5)] * 20  # torque pulses [N.m], 40 steps of 1 ms


def _answers(exe) -> bool:
    """Is ``exe`` a Python of this minor version with a shared libpython?"""
    code = ("import sys, sysconfig; print('%d.%d' % sys.version_info[:2], "
            "sysconfig.get_config_var('Py_ENABLE_SHARED'))")
    try:
        out = subprocess.run([str(exe), "-I", "-c", code], capture_output=True, text=True,
                             timeout=60).stdout.split()
    except OSError:
        return False
    return out == [VERSION, "1"]


@pytest.fixture(scope="module")
def system_python() -> Path:
    """A Python of the build's minor version that is not the build venv: the system's
    python3, else the interpreter the venv was made from."""
    for cand in (Path("/usr/bin/python3"), Path("/usr/local/bin/python3"),
                 Path(os.path.realpath(sys._base_executable))):
        if cand.is_file() and _answers(cand) and not str(cand).startswith(sys.prefix):
            return cand
    raise AssertionError(f"no Python {VERSION} with a shared libpython outside the venv")


@pytest.fixture(scope="module")
def machine(built_fmus, tmp_path_factory):
    """(c_host, the copied FMU folder, its variables) with the record pointing nowhere."""
    base = tmp_path_factory.mktemp("next_machine")
    host = compile_c_host(base / "c_host")
    fmu = base / "plant"
    with zipfile.ZipFile(built_fmus["plant"]) as z:
        z.extractall(fmu)
    for so in (fmu / "binaries" / "linux64").iterdir():
        so.chmod(0o755)
    record = fmu / "resources" / "golfrig_python.txt"
    text = record.read_text()
    assert f"version={VERSION}" in text  # the FMU says which Python it needs
    text = re.sub(r"^(executable|libpython|stdlib|path)=/", r"\1=/nonexistent/", text,
                  flags=re.M)
    text = re.sub(r"^soname=.*$", "soname=libpython-elsewhere.so.1.0", text, flags=re.M)
    record.write_text(text)
    md = read_model_description(str(fmu))
    return host, fmu, md


def _run(machine, env):
    host, fmu, md = machine
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lib = fmu / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    args = [str(host), str(fmu), str(lib), md.guid, "0.001", str(len(ROWS)),
            f"{vr['tau1']},{vr['tau2']}", f"{vr['theta1']},{vr['dtheta2']}"]
    stdin = "".join(f"{a!r},{b!r}\n" for a, b in ROWS)
    proc = subprocess.run(args, input=stdin, capture_output=True, text=True, env=env,
                          timeout=HOST_TIMEOUT)
    rows = [[float(x) for x in ln.split(",")] for ln in proc.stdout.strip().splitlines()[1:]]
    return proc, rows


def test_fmu_runs_with_the_system_python_on_path(machine, system_python, tmp_path):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "python3").symlink_to(system_python)
    proc, rows = _run(machine, {"PATH": str(bindir)})  # no venv, no GOLFRIG_*, no HOME
    assert proc.returncode == 0, proc.stderr
    assert len(rows) == len(ROWS)
    # the build's environment (this test's: the venv's Python first on PATH) as reference
    ref_proc, ref = _run(machine, dict(os.environ))
    assert ref_proc.returncode == 0, ref_proc.stderr
    # the same FMU code on another build of the same Python minor: the same libm, the
    # same floats; 1e-12 rad (rad/s) leaves room for a different libm
    for row, r in zip(rows, ref):
        assert all(abs(x - y) < 1e-12 for x, y in zip(row, r)), (row, r)


def test_golfrig_python_alone_is_enough(machine, system_python):
    proc, rows = _run(machine, {"GOLFRIG_PYTHON": str(system_python)})  # no PATH at all
    assert proc.returncode == 0, proc.stderr
    assert len(rows) == len(ROWS)


def test_nothing_matching_names_everything_tried(machine, tmp_path):
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "python3").write_text("#!/bin/sh\necho version=3.99\n")  # another minor version
    (fake / "python3").chmod(0o755)
    proc, _ = _run(machine, {"PATH": str(fake)})
    assert proc.returncode == 4, proc.stderr  # fmi2Instantiate returned NULL: no abort
    err = proc.stderr
    assert "$GOLFRIG_PYTHON: not set" in err
    assert f"PATH {fake}/python3: Python 3.99, the FMU needs {VERSION}" in err
    assert "the build-time record: /nonexistent/" in err
    assert f"Set GOLFRIG_PYTHON to a python{VERSION} interpreter" in err
    proc, _ = _run(machine, {"GOLFRIG_PYTHON": str(fake / "python3"), "PATH": "/usr/bin"})
    assert proc.returncode == 4  # an explicit choice: no fallback to PATH behind its back
    assert "tried $GOLFRIG_PYTHON" in proc.stderr and "Python 3.99" in proc.stderr


def test_platform_floor_in_the_readme_is_the_binaries(machine):
    """The highest GLIBC_/GLIBCXX_ symbol version the linux64 binaries need (their version
    strings in .dynstr) is what native/README.md states."""
    _, fmu, md = machine
    need = {}
    for so in (fmu / "binaries" / "linux64").glob("*.so"):
        data = so.read_bytes()
        for tag in (b"GLIBC", b"GLIBCXX"):
            found = [tuple(int(x) for x in m.split(b".")) for m in
                     re.findall(tag + rb"_(\d+(?:\.\d+)+)\x00", data)]
            if found:
                need[tag.decode()] = max(need.get(tag.decode(), (0,)), max(found))
    readme = (ROOT / "native" / "README.md").read_text()
    glibc = ".".join(map(str, need["GLIBC"]))
    glibcxx = ".".join(map(str, need["GLIBCXX"]))
    assert f"glibc >= {glibc}" in readme, need
    assert f"GLIBCXX_{glibcxx}" in readme, need
    assert f"Python {VERSION}" in readme
