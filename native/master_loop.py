"""Build and load ``golfrig_master_loop.c``, the master's compiled loop (``rigs.cosim.fastloop``).

:func:`load` returns the loaded library (a :class:`ctypes.CDLL` with ``golfrig_loop_run``
and ``golfrig_loop_abi`` declared), compiling it at first use, or raises
:class:`LoopUnavailable` with the reason (no compiler, a compiler error, an unwritable
cache, not Linux/macOS); :func:`cosimulate <rigs.cosim.master.cosimulate>` then runs its
Python loop instead.

The library is compiled once per source, compiler and flags into a cache folder:
``$GOLFRIG_CACHE_DIR/master_loop`` if set, else ``$XDG_CACHE_HOME/golfrig/master_loop``,
else ``~/.cache/golfrig/master_loop``; the file name carries a hash of the C source, the
header, the compiler path and the flags, so an edited source is rebuilt and an old build is
never loaded. The compiler writes to a temporary name that is renamed into place, so
processes building at the same time never load a half-written file. Compiler: the shim's
(:func:`native.build_native.find_compiler`: ``$CC``, cc, gcc or clang).

``python -m native.master_loop`` builds it and prints its path.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import sys
from pathlib import Path

from native import cache_build

NATIVE_DIR = Path(__file__).resolve().parent
LOOP_SOURCE = NATIVE_DIR / "golfrig_master_loop.c"
HEADER = NATIVE_DIR / "golfrig_fmi2.h"
#: C99, no fused multiply-add (t0 + k * h must be Python's double), exported symbols only.
FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-fPIC",
         "-shared", "-fvisibility=hidden")


class LoopUnavailable(RuntimeError):
    """The compiled loop cannot be built or loaded here (the reason is the message)."""


def cache_dir() -> Path:
    """Where the compiled loop is kept (see the module docstring)."""
    return cache_build.cache_dir("master_loop")


def library_path(cc: str) -> Path:
    """The cached library's path for compiler ``cc`` (keyed by sources, compiler, flags)."""
    key = hashlib.sha256()
    for part in (LOOP_SOURCE.read_bytes(), HEADER.read_bytes(), cc.encode(),
                 " ".join(FLAGS).encode()):
        key.update(part)
        key.update(b"\0")
    return cache_dir() / f"golfrig_master_loop-{key.hexdigest()[:16]}.so"


def build(cc: str | None = None) -> Path:
    """Compile the loop library into the cache (if not there yet) and return its path."""
    cc = cache_build.find_cc(cc, LoopUnavailable, "the compiled master loop")
    out = library_path(cc)
    if out.exists():
        return out
    with cache_build.atomic_library(out, LoopUnavailable, "the loop library") as tmp:
        cache_build.run_compiler([cc, *FLAGS, f"-I{NATIVE_DIR}", str(LOOP_SOURCE), "-o", tmp],
                                 LoopUnavailable, 120)
    return out


#: ``golfrig_loop_run``'s return codes (the C file's enum)
CHUNK, STATUS, NOT_FINITE, STOP, STOP_RAISED, PROGRESS_RAISED = range(6)
#: ``LoopContext.call`` after STATUS: (role, FMI function) of the failed call
CALLS = (("plant", "fmi2GetReal"), ("controller", "fmi2SetReal"),
         ("controller", "fmi2GetReal"), ("controller", "fmi2GetInteger"),
         ("controller", "fmi2GetBoolean"), ("plant", "fmi2SetReal"),
         ("plant", "fmi2DoStep"), ("controller", "fmi2DoStep"))
#: the hooks' C type: ``int hook(long k)``
HOOK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_long)

_P = ctypes.c_void_p


class LoopContext(ctypes.Structure):
    """``golfrig_loop_ctx`` of ``golfrig_master_loop.c``, field for field (checked against
    the library's ``golfrig_loop_abi()`` when it is loaded)."""

    _fields_ = [("pc", _P), ("cc", _P),
                ("p_get", _P), ("p_set", _P), ("p_step", _P),
                ("c_set", _P), ("c_get", _P), ("c_geti", _P), ("c_getb", _P), ("c_step", _P),
                ("y_vr", _P), ("pu_vr", _P), ("cx_vr", _P), ("cu_vr", _P), ("ci_vr", _P),
                ("cb_vr", _P),
                ("ny", ctypes.c_size_t), ("nu", ctypes.c_size_t),
                ("Y", _P), ("U", _P), ("PH", _P), ("CA", _P),
                ("t0", ctypes.c_double), ("h", ctypes.c_double),
                ("n_steps", ctypes.c_long), ("jacobi", ctypes.c_int),
                ("stop", HOOK), ("progress", HOOK),
                ("k", ctypes.c_long), ("n_y", ctypes.c_long), ("written", ctypes.c_long),
                ("done", ctypes.c_long), ("call", ctypes.c_int), ("status", ctypes.c_int),
                ("skip", ctypes.c_uint)]


@functools.lru_cache(maxsize=None)
def _load_cached(env_cc: str | None):
    """(library, None) or (None, reason), once per ``$CC``: a failure is remembered for the
    process, so a missing compiler costs one attempt, not one per co-simulation."""
    return cache_build.load_or_reason(build, _declare, LoopUnavailable)


def _declare(lib: ctypes.CDLL, path: Path) -> None:
    """Declare the library's functions and check its ABI against this tree's."""
    lib.golfrig_loop_run.restype = ctypes.c_int
    lib.golfrig_loop_run.argtypes = [ctypes.c_void_p, ctypes.c_long]
    lib.golfrig_loop_abi.restype = ctypes.c_int
    lib.golfrig_loop_abi.argtypes = []
    if lib.golfrig_loop_abi() != ctypes.sizeof(LoopContext):
        raise LoopUnavailable(f"{path}: its context has {lib.golfrig_loop_abi()} bytes, "
                              f"LoopContext {ctypes.sizeof(LoopContext)}")


def load() -> ctypes.CDLL:
    """The loaded loop library (built at first use, loaded once per process and compiler).

    Raises :class:`LoopUnavailable` with the reason when it cannot be had (remembered for
    the process: the build is not retried)."""
    return cache_build.loaded(_load_cached, LoopUnavailable)


def main(argv=None) -> int:
    return cache_build.build_main(__doc__, build, LoopUnavailable, argv)


if __name__ == "__main__":
    sys.exit(main())
