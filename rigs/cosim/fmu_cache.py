"""Extracted FMUs, unzipped once per process: :class:`FmuCache`.

Why: an FMU's binary is loaded from the folder it was unzipped into. Unzipping a swing's
FMUs into a new temp folder per run loads a new copy of each binary, and a binary that
pins itself (golfrig's native shim, pythonfmu's library, Python's extension modules) stays
mapped after its folder is deleted: about 1 MB of RSS and 26 memory maps per co-simulation,
until the process hits the kernel's map limit (``vm.max_map_count``) after ~2,500 swings
and aborts. Unzipping each FMU once and loading it from the same folder every time makes
the dynamic loader hand back the library it already has (no new maps), and lets the shim
reuse its parked instances (``native/golfrig_shim.c``, "Leak reduction").

An entry is keyed by the FMU file's identity: its real path and ``(st_dev, st_ino, st_size,
st_mtime_ns)``. When that changes (the FMU was rebuilt) the file's SHA-256 is taken; a file
whose bytes were already extracted (a copy, or a ``touch``) maps to the same folder,
anything else is extracted anew into a fresh folder. Superseded folders are kept until the
cache is closed: an instance made from them may still be running, and its binary stays
loaded anyway.

State: an :class:`FmuCache` is an explicit object a caller may own (``with FmuCache() as
c: cosimulate(..., fmu_cache=c)``); :func:`default_cache` is the one the master uses when
none is given. That default is module-level state, deliberately: it holds only *immutable*
extracted folders and parsed model descriptions, never simulation data (nothing of a run
carries over to the next through it), and the binaries it keeps loaded are process-global
by nature. It is created on first use, guarded by a lock, and removed at interpreter exit
(only by the process that created it, not by a forked child). The folders must be treated
as read-only by everything that uses them.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

#: Prefix of the cache's root folder in the temp dir.
ROOT_PREFIX = "golfrig_fmus_"


@dataclass(frozen=True)
class ExtractedFmu:
    """One FMU file unzipped by an :class:`FmuCache` (read-only)."""

    fmu: Path        # the .fmu file as given
    dir: str         # the folder it was unzipped into
    md: object       # fmpy ModelDescription (treat as read-only)
    sha256: str      # of the .fmu file's bytes


def _stat_key(path: Path) -> tuple:
    st = path.stat()
    return (str(path.resolve()), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class FmuCache:
    """Unzips each FMU file once and hands out the folder (thread-safe).

    Parameters
    ----------
    root : path-like, optional
        Folder to unzip into (created; removed by :meth:`close`). Default: a new
        ``golfrig_fmus_*`` folder in the temp dir, made on first use.
    """

    def __init__(self, root=None):
        self._root_arg = None if root is None else Path(root)
        self._made_root = False  # close() removes the caller-given root only if it made it
        self._root: Path | None = None
        self._lock = threading.Lock()
        self._by_stat: dict[tuple, ExtractedFmu] = {}
        self._by_hash: dict[str, ExtractedFmu] = {}
        self._pid = os.getpid()
        self.extractions = 0  # how many times a file was actually unzipped

    @property
    def root(self) -> Path | None:
        """The folder the FMUs are unzipped into (None before the first :meth:`get`)."""
        return self._root

    def get(self, fmu) -> ExtractedFmu:
        """The extracted folder and model description of ``fmu`` (a path to a .fmu file),
        unzipping it only if this file (by identity, then by content) was not seen yet."""
        from fmpy import extract, read_model_description

        path = Path(fmu)
        key = _stat_key(path)  # FileNotFoundError for a missing FMU, as fmpy would raise
        with self._lock:
            hit = self._by_stat.get(key)
            if hit is not None:
                return hit
            digest = _sha256(path)
            hit = self._by_hash.get(digest)
            if hit is None:
                if self._root is None:
                    if self._root_arg is None:
                        self._root = Path(tempfile.mkdtemp(prefix=ROOT_PREFIX))
                    else:  # the caller's folder: close() removes only what it made
                        self._made_root = not self._root_arg.exists()
                        self._root_arg.mkdir(parents=True, exist_ok=True)
                        self._root = self._root_arg
                folder = tempfile.mkdtemp(prefix=f"{path.stem}_", dir=self._root)
                try:
                    md = read_model_description(str(path), validate=False)
                    unzipped = extract(str(path), unzipdir=folder)
                except Exception:
                    shutil.rmtree(folder, ignore_errors=True)
                    raise
                self.extractions += 1
                hit = ExtractedFmu(fmu=path, dir=unzipped, md=md, sha256=digest)
                self._by_hash[digest] = hit
            self._by_stat[key] = hit
            return hit

    def __len__(self) -> int:
        return len(self._by_hash)

    def close(self) -> None:
        """Remove every extracted folder (and the root). Call it when no instance made from
        this cache is alive any more; the cache may be used again afterwards."""
        with self._lock:
            if os.getpid() != self._pid:
                return  # a forked child: the folders belong to the parent
            root, self._root = self._root, None
            made = [Path(e.dir) for e in self._by_hash.values()]
            self._by_stat.clear()
            self._by_hash.clear()
        if root is None:
            return
        if self._root_arg is None:  # a temp folder of its own: all of it
            shutil.rmtree(root, ignore_errors=True)
            return
        for d in made:  # a caller's folder: only the extraction folders made in it
            folder = d if d.parent == root else next(
                (p for p in d.parents if p.parent == root), d)
            shutil.rmtree(folder, ignore_errors=True)
        if self._made_root:
            with contextlib.suppress(OSError):  # left in place if anything else is there
                root.rmdir()

    def _after_fork(self) -> None:
        self._lock = threading.Lock()  # the parent's lock may have been held at fork time

    def __enter__(self) -> FmuCache:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_DEFAULT: list = []  # the process's default FmuCache (see the module docstring)
_DEFAULT_LOCK = threading.Lock()


def default_cache() -> FmuCache:
    """The process's default :class:`FmuCache`, created on first use, removed at exit."""
    with _DEFAULT_LOCK:
        if not _DEFAULT:
            cache = FmuCache()
            atexit.register(cache.close)
            os.register_at_fork(after_in_child=cache._after_fork)
            _DEFAULT.append(cache)
        return _DEFAULT[0]
