"""The compiled core's loader: the library built from this tree's sources, once per version.

:func:`compiled_core` gives a new :class:`fmu_src.runtime.ccore.CCore` (its own buffers) on
the library ``$GOLFRIG_CCORE`` names, or on the one built from this tree's ``fmu_src`` and
``native`` sources into ``build/ccore/<key>/`` (``off``: None, the Python functions). The
master (its compiled loop's E_st column) and the references (:mod:`rigs.plan.reference`)
run on it.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import sys
from pathlib import Path

from fmu_src.runtime import ccore as _ccore
from rigs.outputs.atomic import atomic_path

#: the sources the compiled core is made from (a change of any makes a new library)
_ROOT = Path(__file__).resolve().parents[2]
_CORE_SOURCES = ("native/codegen.py", "native/c_types.py", "native/c_expressions.py",
                 "native/c_statements.py", "native/c_runtime.py", "native/golfrig_ccore.c",
                 "native/golfrig_row.h", "native/native_fmu.py", "native/build_native.py")


def _core_key() -> str:
    """SHA-256 over the compiled core's sources: every ``fmu_src`` module and the
    generator, its C API and its compiler flags."""
    digest = hashlib.sha256()
    files = sorted((_ROOT / "fmu_src").rglob("*.py")) + [_ROOT / f for f in _CORE_SOURCES]
    for f in files:
        digest.update(f.relative_to(_ROOT).as_posix().encode() + b"\0" + f.read_bytes())
    return digest.hexdigest()


def core_library() -> tuple[str | None, str]:
    """``(library path or None, why)``: the compiled core :func:`compiled_core` loads."""
    return _core_library(os.environ.get(_ccore.ENV, ""))


@functools.lru_cache(maxsize=4)
def _core_library(env: str) -> tuple[str | None, str]:
    """``(library path or None, why)`` for ``$GOLFRIG_CCORE`` = ``env`` (cached per
    process: a path string, nothing mutable). Unset: the library built from this tree's
    sources into ``build/ccore/<key>/`` of the project by ``native/`` (once per source
    version, written atomically: processes may race), when a C compiler is there. Not in
    the temp dir: a run leaves no ``golfrig_*`` folder there."""
    if env.strip().lower() == _ccore.OFF:
        return None, f"the Python maths ({_ccore.ENV}={_ccore.OFF})"
    if env.strip():
        return env.strip(), f"the compiled core {env.strip()} (${_ccore.ENV})"
    if not sys.platform.startswith("linux"):
        return None, f"the Python maths (no compiled core built on {sys.platform})"
    try:
        lib = _ROOT / "build" / "ccore" / _core_key()[:20] / _ccore.library_name()
        if not lib.is_file():
            from native.native_fmu import build_ccore
            with atomic_path(lib) as tmp:
                build_ccore(tmp)
        return str(lib), f"the compiled core {lib}"
    except Exception as exc:  # noqa: BLE001 - no compiler, no native/: the Python maths
        return None, f"the Python maths (no compiled core: {type(exc).__name__}: {exc})"


def compiled_core():
    """``(CCore or None, what was chosen and why)``: a new :class:`fmu_src.runtime.ccore.CCore`
    (its own buffers: one per run, so runs in threads share nothing) on the library of
    ``$GOLFRIG_CCORE`` (``off``: None, the Python functions) or, unset, the one built from
    this tree's sources (see :func:`_core_library`); None when none loads."""
    path, why = core_library()
    if path is None:
        return None, why
    try:  # the library loaded once per process, a new CCore (its own buffers) per call
        return _ccore.CCore(_loaded(path)), why
    except Exception:  # noqa: BLE001 - open_core says why (and never raises)
        core, note = _ccore.open_core(path)
        return core, (why if core is not None else note)


@functools.lru_cache(maxsize=4)
def _loaded(path: str) -> ctypes.CDLL:
    """The library at ``path``, loaded once per process (the planner asks for a core per
    run: a fresh ``ctypes.CDLL`` each time cost ~0.25 ms of a ~3 ms run). A handle whose
    functions every :class:`fmu_src.runtime.ccore.CCore` on it sets up alike: nothing mutable."""
    return ctypes.CDLL(path)
