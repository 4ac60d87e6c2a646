"""Build a C library at first use into golfrig's cache and load it (one copy of the pattern
:mod:`native.batch` and :mod:`native.master_loop` share).

The cache folder is ``$GOLFRIG_CACHE_DIR/<name>`` if set, else
``$XDG_CACHE_HOME/golfrig/<name>``, else ``~/.cache/golfrig/<name>``
(:func:`cache_dir`). A library is compiled on Linux/macOS only, with the shim's compiler
(:func:`find_cc`), into a temporary name in the cache folder that is renamed into place
(:func:`atomic_library`), so processes building at the same time never load a half-written
file. Every failure raises the caller's own error class (``error``) with the reason.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from native.build_native import NativeBuildError, find_compiler
from rigs.outputs.store import CACHE_ENV


def cache_dir(name: str) -> Path:
    """The cache folder ``name`` (see the module docstring)."""
    base = os.environ.get(CACHE_ENV)
    if base:
        return Path(base) / name
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "golfrig" / name


def find_cc(cc: str | None, error: type[Exception], what: str) -> str:
    """``cc``, else the shim's compiler; ``error`` when ``what`` (e.g. "the batch library")
    cannot be built on this platform or no compiler is found."""
    if not sys.platform.startswith(("linux", "darwin")):
        raise error(f"{what} is built on Linux/macOS only, not {sys.platform}")
    try:
        return cc or find_compiler()
    except NativeBuildError as exc:
        raise error(str(exc)) from None


@contextlib.contextmanager
def atomic_library(out: Path, error: type[Exception], what: str):
    """Yield a temporary file name next to ``out`` for the compiler to write; when the body
    succeeds it is made executable and renamed to ``out`` (atomic: a concurrent build
    renames an identical file); the temporary file never stays behind."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=out.stem + ".", suffix=".tmp", dir=out.parent)
        os.close(fd)
    except OSError as exc:
        raise error(f"cannot write {what} into {out.parent}: {exc}") from None
    try:
        yield tmp
        os.chmod(tmp, 0o755)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def run_compiler(args: list[str], error: type[Exception], timeout: float) -> None:
    """Run the compiler command ``args``; ``error`` with its command and stderr on failure."""
    try:
        proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.SubprocessError) as exc:
        raise error(f"C compiler failed to run: {' '.join(args)}: {exc}") from None
    if proc.returncode != 0:
        raise error(f"C compiler failed (exit {proc.returncode}): "
                    f"{' '.join(args)}\n{proc.stderr}")


def open_library(path: Path, error: type[Exception]) -> ctypes.CDLL:
    """``ctypes.CDLL(path)``; ``error`` when the file cannot be loaded."""
    try:
        return ctypes.CDLL(str(path))
    except OSError as exc:
        raise error(f"cannot load {path}: {exc}") from None


def build_main(doc: str, build, error: type[Exception], argv=None) -> int:
    """``python -m native.<module>``: no options; build the library and print its path
    (exit 0), or print the reason (exit 1)."""
    import argparse

    ap = argparse.ArgumentParser(description=doc,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.parse_args(argv)
    try:
        print(build())
    except error as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


def load_or_reason(build, declare, error: type[Exception]) -> tuple:
    """``(library, None)`` or ``(None, reason)``: ``build()`` the library, open it and
    ``declare(lib, path)`` its functions (which raises ``error`` on an ABI mismatch). The
    callers keep the answer once per ``$CC``, so a failure costs one attempt per process."""
    try:
        path = build()
        lib = open_library(path, error)
        declare(lib, path)
    except error as exc:
        return None, str(exc)
    return lib, None


def loaded(cached, error: type[Exception]) -> ctypes.CDLL:
    """The library ``cached(os.environ["CC"] or None)`` answered, or ``error`` with its
    reason."""
    lib, reason = cached(os.environ.get("CC") or None)
    if lib is None:
        raise error(reason)
    return lib
