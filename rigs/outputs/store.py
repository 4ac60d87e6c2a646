"""A content-addressed store of JSON results on disk: a warm run does not compute again.

Used for the planner's result (:mod:`rigs.plan.plan_cache`) and the post-impact
stability line (:mod:`rigs.verify.stability_cache`) of ``golfrig swing`` (issue 26 item
4): each is a pure function of its inputs and of the source code that computes it, so an
entry is keyed by a hash of both and is never invalidated, only superseded.

* :func:`content_key` hashes the inputs: any mix of None, bool, int, float, str, lists,
  tuples, dicts, namedtuples, dataclasses (and array-likes with ``tolist``), written as
  canonical JSON (sorted keys, floats by ``repr``: exact, so 0.1 and 0.1 + 1e-17 differ).
  A type it does not know raises ``TypeError``: the caller then computes without the
  cache rather than hash an incomplete key.
* :func:`tree_digest` hashes source files: sha256 over ``(relative path, size, bytes)``
  sorted by path (the FMU build's ``fmu_src`` hash, :func:`build_fmus.source_hash`, is
  the same digest).
* :class:`ResultStore` is one folder of ``<key>.json`` files: :meth:`~ResultStore.get`
  returns an entry's value or None (a missing entry silently; an unreadable, corrupt or
  foreign one with a message, so it is computed again and overwritten);
  :meth:`~ResultStore.put` writes atomically (:func:`rigs.outputs.atomic.atomic_write_text`:
  temp file + ``os.replace``), so two runs writing one key at once leave one whole entry;
  a folder that cannot be written costs a message, never the run.

Stateless: a store is a folder name and a message sink; nothing is kept in memory.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import math
import os
from pathlib import Path

from rigs.outputs.atomic import atomic_write_text

#: Version of the entry layout; an entry of another version is ignored (and rewritten).
FORMAT = 1


def canonical(obj):
    """``obj`` as plain JSON data (see the module docstring); ``TypeError`` names a type
    it cannot represent exactly."""
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else {"__float__": repr(obj)}  # no JSON literal
    if hasattr(obj, "_asdict"):  # a namedtuple: its type and fields
        return {"__type__": type(obj).__name__, **{k: canonical(v)
                                                   for k, v in obj._asdict().items()}}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"__type__": type(obj).__name__, **{f.name: canonical(getattr(obj, f.name))
                                                   for f in dataclasses.fields(obj)}}
    if isinstance(obj, (list, tuple)):
        return [canonical(v) for v in obj]
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError(f"content_key: dict keys must be str, got {sorted(map(repr, obj))}")
        return {k: canonical(v) for k, v in obj.items()}
    if hasattr(obj, "tolist") and hasattr(obj, "dtype"):  # a numpy array or scalar
        return {"__type__": f"array[{obj.dtype}]", "v": canonical(obj.tolist())}
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"content_key: cannot hash a {type(obj).__name__} exactly: {obj!r}")


def content_key(*parts) -> str:
    """The sha256 (hex) of ``parts`` as canonical JSON."""
    text = json.dumps(canonical(list(parts)), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def file_digest(files) -> str:
    """sha256 over ``(relative posix path, bytes)`` pairs, sorted by path (each pair as
    ``path NUL size NUL bytes``)."""
    h = hashlib.sha256()
    for rel, data in sorted(files):
        h.update(rel.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    return h.hexdigest()


def tree_digest(root: Path, paths, suffixes=(".py",)) -> str:
    """:func:`file_digest` of every file under each of ``paths`` (folders, searched
    recursively, or single files; relative to ``root``) whose suffix is in ``suffixes``,
    ``__pycache__`` left out. A path that does not exist counts as empty."""
    root = Path(root)
    files = []
    for p in paths:
        p = root / p
        found = [p] if p.is_file() else sorted(p.rglob("*")) if p.is_dir() else []
        files += [(f.relative_to(root).as_posix(), f.read_bytes()) for f in found
                  if f.suffix in suffixes and f.is_file() and "__pycache__" not in f.parts]
    return file_digest(files)


class ResultStore:
    """A folder of JSON entries, one per key (module docstring).

    Parameters
    ----------
    folder : path-like
        Where the entries live (created on the first :meth:`put`).
    kind : str
        What the entries hold (e.g. "plan"); an entry of another kind is ignored.
    log : callable
        Receives one string per problem (an unreadable entry, a failed write).
    """

    def __init__(self, folder, kind: str, log=print):
        self.folder = Path(folder)
        self.kind = kind
        self.log = log

    def path(self, key: str) -> Path:
        """The file of entry ``key``."""
        return self.folder / f"{key}.json"

    def get(self, key: str, decode=None):
        """The value stored under ``key`` (``decode(value)`` if given), or None (no entry,
        or one that cannot be used, including one ``decode`` rejects with ValueError,
        KeyError or TypeError: then a message says which file and why)."""
        path = self.path(key)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as e:
            self.log(f"cache: ignoring unreadable {self.kind} entry {path} ({e})")
            return None
        try:
            entry = json.loads(text)
            if not isinstance(entry, dict):
                raise ValueError(f"not an object but {type(entry).__name__}")
            found = (entry.get("format"), entry.get("kind"), entry.get("key"))
            if found != (FORMAT, self.kind, key):
                raise ValueError(f"(format, kind, key) = {found}, expected "
                                 f"({FORMAT}, {self.kind!r}, {key[:12]}...)")
            return entry["value"] if decode is None else decode(entry["value"])
        except (ValueError, KeyError, TypeError) as e:  # JSONDecodeError is a ValueError
            self.log(f"cache: ignoring corrupt {self.kind} entry {path} ({e})")
            return None

    def put(self, key: str, value) -> Path | None:
        """Store ``value`` (JSON data) under ``key`` atomically; the entry's path, or None
        when it cannot be written (a message says why; the run goes on)."""
        text = json.dumps({"format": FORMAT, "kind": self.kind, "key": key, "value": value},
                          indent=1)
        try:
            return atomic_write_text(self.path(key), text)
        except OSError as e:
            self.log(f"cache: cannot write the {self.kind} entry into {self.folder} ({e})")
            return None


#: The environment variable of golfrig's cache root (also :func:`native.cache_build.cache_dir`'s).
CACHE_ENV = "GOLFRIG_CACHE_DIR"


def cache_root(cache_dir, fmu_dir, environ=None) -> Path:
    """The folder a run's result caches live in: ``cache_dir`` if not None, else
    ``$GOLFRIG_CACHE_DIR`` if set, else the FMU build folder ``fmu_dir`` (``golfrig swing
    --fmu-dir``): each cache is a subfolder of it (``plans/``, ``stability/``), next to
    the FMUs it was computed for."""
    if cache_dir is not None:
        return Path(cache_dir)
    env = (os.environ if environ is None else environ).get(CACHE_ENV, "").strip()
    if env:
        return Path(env)
    return Path(fmu_dir)


def library_versions(*names: str) -> dict:
    """``{name: "<name>-<version>.dist-info" folder names}`` of installed packages, found
    beside each package without importing it (or ``importlib.metadata``, ~0.1 s); ``[]``
    for one that is not installed or has no dist-info folder."""
    out = {}
    for name in names:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            out[name] = []
            continue
        site = Path(spec.origin).parent.parent
        out[name] = sorted(p.name for p in site.glob(f"{name}-*.dist-info"))
    return out
