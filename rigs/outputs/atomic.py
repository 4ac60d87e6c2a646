"""Safe output files: atomic writes, an up-front writability check, one run per folder.

* :func:`atomic_write_bytes` / :func:`atomic_write_text` and the context manager
  :func:`atomic_path` write to a temporary name in the destination's own folder, ``fsync``
  it and ``os.replace`` it onto the destination: a reader (or a second run) sees the old
  file or the new one, never a mixture or a truncated file; a failure or an interrupt
  leaves the old file and no temporary behind.
* :func:`writable_dir` creates an output folder and creates and removes a probe file in
  it, so a bad ``--out`` is reported (:class:`OutputError`, naming the option and the
  path) before any planning or co-simulation.
* :func:`folder_lock` holds an advisory ``fcntl.flock`` on ``<folder>/.golfrig.lock`` for
  the life of a run. golfrig refuses a second concurrent run into the same folder at once
  (:class:`OutputBusy`) rather than letting two runs race: two complete, atomic but
  interleaved result sets (swing.csv of one run, figures of the other) would be as
  misleading as a corrupt file. The lock is released when the run ends or its process
  dies (the kernel drops it), so there are no stale locks to clean up. Advisory: only
  golfrig's own writers honour it.

Stateless: nothing here keeps module-level state.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path

LOCK_NAME = ".golfrig.lock"


class OutputError(ValueError):
    """An output path that cannot be written; the message names the option and the path."""


class OutputBusy(OutputError):
    """Another golfrig run holds the output folder's lock."""


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot sync a directory; the rename still holds
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path next to ``path``; on a normal exit it replaces ``path``.

    The temporary name keeps ``path``'s suffix (or ``suffix``), so writers that choose a
    format by extension (matplotlib's ``savefig``) still do. On an exception (including
    KeyboardInterrupt) the temporary is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix or path.suffix or ".tmp",
                               dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:  # the data on disk before the name points at it
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would make results private to the user
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file + fsync + os.replace)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (temp file + fsync + os.replace)."""
    return atomic_write_bytes(path, text.encode(encoding))


def writable_dir(path, option: str) -> Path:
    """Create folder ``path`` if needed and prove it writable (a probe file is created and
    removed). Raises :class:`OutputError` naming ``option`` and the path."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".golfrig-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        reason = e.strerror or str(e)
        if isinstance(e, FileExistsError) or e.errno == errno.ENOTDIR:
            reason = "a part of the path is a file, not a folder"
        raise OutputError(f"{option} {path}: cannot write there ({reason})") from None
    return path


def writable_file(path, option: str) -> Path:
    """Check that file ``path`` can be written (its folder is created and probed, the file
    itself must not be a folder or read-only). Raises :class:`OutputError`."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a folder, not a file")
    writable_dir(path.parent, option)
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"{option} {path}: the file is not writable")
    return path


@contextlib.contextmanager
def folder_lock(path, option: str, wait: bool = False, name: str = LOCK_NAME):
    """Hold an exclusive advisory lock on ``<path>/<name>`` (default ``.golfrig.lock``; the
    folder must exist).

    ``wait=False``: raise :class:`OutputBusy` at once if another process holds it (the
    message names the option, the folder and the holder's pid); ``wait=True``: block
    until it is free (builders queue up). Locks of different ``name`` are independent (a
    run's output lock and the FMU build lock may share a folder).
    """
    import fcntl

    path = Path(path)
    fd = os.open(path / name, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            raise OutputBusy(f"{option} {path}: another golfrig run (pid {holder}) is writing "
                             "to this folder; wait for it or choose another folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # closing the descriptor releases the lock
