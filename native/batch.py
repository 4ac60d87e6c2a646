"""Build and load ``golfrig_batch.c``: many co-simulated swings per C call (issue 26 item 2).

The library is ``golfrig_gen.c`` (generated from ``fmu_src`` by :mod:`native.codegen`: the
same C as the native FMUs and the compiled core, the one copy of the equations) and
``native/golfrig_batch.c`` (the master's loop and the FMUs' step logic, no equation),
compiled with the native FMUs' flags (:data:`native.native_fmu.CFLAGS`: C99, no fused
multiply-add, warnings as errors) plus ``-pthread``. :func:`load` returns it (a
:class:`ctypes.CDLL` with ``golfrig_batch_run`` and ``golfrig_batch_abi`` declared),
compiled at first use into ``$GOLFRIG_CACHE_DIR/batch`` (else
``$XDG_CACHE_HOME/golfrig/batch`` or ``~/.cache/golfrig/batch``), one file per hash of
every ``fmu_src`` module, the generator, the C source, the compiler and the flags, written
under a temporary name and renamed (concurrent builds are safe); or it raises
:class:`BatchUnavailable` with the reason (no compiler, a compile error, not Linux/macOS),
remembered for the process. :class:`Swing` is the C struct of one swing.

``python -m native.batch`` builds it and prints its path. The Python API is
:mod:`rigs.cosim.batch`.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import sys
import tempfile
from pathlib import Path

from native import cache_build

NATIVE_DIR = Path(__file__).resolve().parent
ROOT = NATIVE_DIR.parent
BATCH_SOURCE = NATIVE_DIR / "golfrig_batch.c"
ROW_HEADER = NATIVE_DIR / "golfrig_row.h"
#: the generator's modules (a change of any, or of fmu_src, makes a new library)
GENERATOR = ("codegen.py", "c_types.py", "c_expressions.py", "c_statements.py",
             "c_runtime.py")
LINK = ("-fPIC", "-shared", "-fvisibility=hidden", "-pthread")

#: ``Swing.status`` (the C file's enum)
DONE, STOPPED, PLANT, CONTROLLER, SETUP = range(5)
STATUS_NAMES = ("done", "stopped", "plant", "controller", "setup")
ROW = 20
TEXT = 256

_D, _P = ctypes.c_double, ctypes.c_void_p


class BatchUnavailable(RuntimeError):
    """The batch library cannot be built or loaded here (the reason is the message)."""


class Swing(ctypes.Structure):
    """``gb_swing`` of ``golfrig_batch.c``, field for field (its size is checked against
    ``golfrig_batch_abi()`` at load): the inputs of one swing (parameter arrays, start
    state, macro step, substeps, steps, coupling, stop test, the row buffer) and what the
    run left (rows written, steps done, status, the exception's class and message)."""

    _fields_ = [("pp", _P), ("pm", _P), ("pc", _P), ("x0", _D * 4), ("h", _D),
                ("nsub", _D), ("n_steps", ctypes.c_int64), ("jacobi", ctypes.c_int32),
                ("stop", ctypes.c_int32), ("rows", _P), ("n_rows", ctypes.c_int64),
                ("n_done", ctypes.c_int64), ("status", ctypes.c_int32),
                ("reserved", ctypes.c_int32), ("type", ctypes.c_char * TEXT),
                ("msg", ctypes.c_char * TEXT)]


def cache_dir() -> Path:
    """Where the batch library is kept (see the module docstring)."""
    return cache_build.cache_dir("batch")


def _flags() -> tuple:
    from native.native_fmu import CFLAGS

    return (*CFLAGS, *LINK)


def library_path(cc: str) -> Path:
    """The cached library for compiler ``cc``: keyed by ``fmu_src``, the generator, the C
    source, the compiler and the flags."""
    key = hashlib.sha256()
    files = sorted((ROOT / "fmu_src").rglob("*.py")) + [NATIVE_DIR / f for f in GENERATOR]
    for f in files + [BATCH_SOURCE, ROW_HEADER]:
        key.update(f.relative_to(ROOT).as_posix().encode() + b"\0" + f.read_bytes())
    key.update(cc.encode() + b"\0" + " ".join(_flags()).encode())
    return cache_dir() / f"golfrig_batch-{key.hexdigest()[:16]}.so"


def build(cc: str | None = None) -> Path:
    """Compile the batch library into the cache (if not there yet) and return its path."""
    from native import codegen

    cc = cache_build.find_cc(cc, BatchUnavailable, "the batch library")
    out = library_path(cc)
    if out.exists():
        return out
    with cache_build.atomic_library(out, BatchUnavailable, "the batch library") as tmp, \
            tempfile.TemporaryDirectory(prefix="golfrig_batch_") as src:
        h, c = codegen.generate()
        Path(src, "golfrig_gen.h").write_text(h, encoding="utf-8")
        Path(src, "golfrig_gen.c").write_text(c, encoding="utf-8")
        cache_build.run_compiler([cc, *_flags(), f"-I{src}", str(Path(src, "golfrig_gen.c")),
                                  str(BATCH_SOURCE), "-o", tmp, "-lm"], BatchUnavailable, 300)
    return out


@functools.lru_cache(maxsize=None)
def _load_cached(env_cc: str | None):
    """(library, None) or (None, reason), once per ``$CC`` (a failure is not retried)."""
    return cache_build.load_or_reason(build, _declare, BatchUnavailable)


def _declare(lib: ctypes.CDLL, path: Path) -> None:
    """Declare the library's functions and check its ABI against this tree's."""
    lib.golfrig_batch_run.restype = ctypes.c_int
    lib.golfrig_batch_run.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_int]
    lib.golfrig_batch_abi.restype = ctypes.c_int
    n = [ctypes.c_int() for _ in range(4)]
    abi = lib.golfrig_batch_abi(*(ctypes.byref(i) for i in n))
    from fmu_src.model.params import CONTROLLER_TABLE, PLANT_TABLE

    want = (len(PLANT_TABLE), len(CONTROLLER_TABLE), ROW, ctypes.sizeof(Swing))
    if abi != 1 or tuple(i.value for i in n) != want:
        raise BatchUnavailable(f"{path}: ABI {abi}, sizes {[i.value for i in n]}; "
                               f"this tree needs ABI 1, {list(want)}")


def load() -> ctypes.CDLL:
    """The loaded batch library (built at first use, loaded once per process and
    compiler); :class:`BatchUnavailable` with the reason when it cannot be had."""
    return cache_build.loaded(_load_cached, BatchUnavailable)


def main(argv=None) -> int:
    return cache_build.build_main(__doc__, build, BatchUnavailable, argv)


if __name__ == "__main__":
    sys.exit(main())
