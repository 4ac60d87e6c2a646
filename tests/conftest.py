"""Shared pytest fixtures: the built FMUs (once per session) and an fmpy slave factory.

``built_fmus``  -> {"plant": Path, "controller": Path}, built by ``build_fmus.build`` into a
                   session temp dir (with the native shim if ``native/`` provides one).
``plain_fmus``  -> the plant, controller and HIL stub without the shim (plain pythonfmu
                   binaries; no tracking FMU: no test runs a plain one, and its build
                   plans its default swing, ~4 s).
``run_main(capsys, *argv)`` -> ``(exit status, stdout, stderr)`` of the ``golfrig`` CLI
                   (argparse's own exits count too; a plain function, not a fixture).
``project_sys_path`` -> ``sys.path`` without the FMU resources folders, for the test's
                   spawned workers (see the fixture).
``fmu_slave``   -> factory ``fmu_slave(path, log=None) -> (FMU2Slave, {name: vr})``; the
                   slave is instantiated with ``loggingOn=True`` and a logger appending
                   ``(status, message)`` to ``log``; it is terminated and freed at teardown.

Hypothesis profiles (selected here, before any test module is imported):

``ci``      derandomized (each property test draws the same examples on every machine, so
            a fresh CI machine cannot fail by chance), 100 examples, no deadline (2 shared
            cores), no example database. Selected when ``CI`` is set (``.ci/run`` sets it).
``sweep``   random examples, no deadline, no example database: for
            ``scripts/hypothesis_seeds.py``, which passes ``--hypothesis-seed=N`` (a seed is
            ignored under ``derandomize``, and a database would replay old failures).
``default`` hypothesis' own defaults (local runs).

``HYPOTHESIS_PROFILE=<name>`` overrides the choice.
"""

from __future__ import annotations

import os
import shutil
import sys
from ctypes import byref
from pathlib import Path

import pytest
from hypothesis import settings

HYPOTHESIS_PROFILES = ("ci", "sweep", "default")
# Explicit parents: hypothesis itself loads a built-in "ci" profile when it detects CI, and
# a profile registered without a parent inherits whatever is loaded at that moment.
_BASE = settings.get_profile("default")
settings.register_profile("ci", parent=_BASE, derandomize=True, max_examples=100,
                          deadline=None, database=None, print_blob=True)
settings.register_profile("sweep", parent=_BASE, derandomize=False, deadline=None,
                          database=None, print_blob=True)


def hypothesis_profile(environ) -> str:
    """The profile for an environment: ``HYPOTHESIS_PROFILE`` if set, else ``ci`` if ``CI``
    is set to anything but ""/"0"/"false", else ``default``."""
    name = environ.get("HYPOTHESIS_PROFILE", "").strip()
    if name:
        if name not in HYPOTHESIS_PROFILES:
            raise pytest.UsageError(f"HYPOTHESIS_PROFILE = {name!r} is not a profile; "
                                    f"allowed: {', '.join(HYPOTHESIS_PROFILES)}")
        return name
    ci = environ.get("CI", "").strip().lower()
    return "ci" if ci not in ("", "0", "false", "no") else "default"


settings.load_profile(hypothesis_profile(os.environ))

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict[str, Path]:
    return build_fmus.build(tmp_path_factory.mktemp("fmus"), force=True)


PLAIN_FMUS = ("plant", "controller", "hil_stub")


@pytest.fixture(scope="session")
def plain_fmus(tmp_path_factory) -> dict[str, Path]:
    out, src_hash = tmp_path_factory.mktemp("fmus_plain"), build_fmus.source_hash()
    fmus = {name: build_fmus.build_one(name, out, src_hash, shim=False) for name in PLAIN_FMUS}
    build_fmus.check_hashes(fmus)
    return fmus


@pytest.fixture
def fmu_slave():
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (
        FMU2Slave,
        calloc,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        free,
    )
    from fmpy.logging import addLoggerProxy

    # fmpy's varargs logger proxy keeps one Python logger for the whole process, so one
    # callback struct serves every instance and dispatches on the instance name.
    opened, sinks = [], {}

    def logger(env, name, status, category, message):
        sinks.get(name.decode(), []).append((status, message.decode()))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))

    def open_slave(path: Path, log: list | None = None):
        md = read_model_description(str(path))
        name = f"{md.modelName}_{len(opened)}"
        sinks[name] = [] if log is None else log
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        slave.instantiate(callbacks=cb, loggingOn=True)
        opened.append(slave)
        return slave, {v.name: v.valueReference for v in md.modelVariables}

    yield open_slave
    for slave in opened:
        for call in (slave.terminate, slave.freeInstance):
            try:
                call()
            except Exception:  # an instance that already failed: keep tearing down
                pass
        shutil.rmtree(slave.unzipDirectory, ignore_errors=True)


@pytest.fixture
def project_sys_path(monkeypatch):
    """``sys.path`` without the FMU ``resources`` folders, for a test whose Dask worker
    processes do real work (golfrig's own pools clean the path they spawn with,
    :func:`rigs.campaign.pool.spawn_path`; a Dask ``LocalCluster`` does not). pythonfmu
    prepends an instance's resources folder to ``sys.path`` (and never takes it off); a
    spawned worker inherits ``sys.path`` and then imports project modules
    (``native.native_fmu``) from an earlier test's unzipped FMU, a partial copy that
    cannot build the compiled core: the Python maths, ~25x slower planning (measured in
    the whole suite: a worker's plan 26 s, in this process 1 s)."""
    monkeypatch.setattr(sys, "path", [p for p in sys.path if Path(p).name != "resources"])


def fixture_module(name: str):
    """tests/fixtures/<name>.py, imported by path (it is not a package module)."""
    import importlib.util

    path = Path(__file__).resolve().parent / "fixtures" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"golfrig_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _vendor_builder():
    return fixture_module("build_vendor")


@pytest.fixture(scope="session")
def vendor(tmp_path_factory):
    """The foreign C plant: {2: AcmeArm.fmu (FMI 2.0), 3: AcmeArm3.fmu (FMI 3.0)}, compiled
    once per session."""
    out = tmp_path_factory.getbasetemp() / "vendor_fmus"
    return {v: _vendor_builder().build_vendor(out, v) for v in (2, 3)}


@pytest.fixture(scope="session")
def crashing(tmp_path_factory):
    """AcmeArm whose doStep crashes at t = build_crashing.CRASH_AT (0.31 s):
    {"segv": .fmu, "abort": .fmu, "hang": .fmu} (tests/fixtures/build_crashing.py; "hang"
    never returns from that doStep: run it isolated only), compiled once per
    session."""
    mod = fixture_module("build_crashing")
    out = tmp_path_factory.mktemp("crashing")
    return {k: mod.build_crashing(out, mod.CRASH_AT, k) for k in mod.KINDS}


def run_main(capsys, *argv):
    """``rigs.cli.main.main(argv)`` -> (exit status, stdout, stderr); argparse's own exits (a bad
    option: 2) count too."""
    from rigs.cli.main import main

    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err
