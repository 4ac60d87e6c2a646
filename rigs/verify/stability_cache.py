"""The swing report's post-impact stability line, cached on disk (issue 26 item 4): a warm
``golfrig swing`` neither imports python-control nor linearises again.

:func:`post_impact_line` is :func:`rigs.verify.stability.post_impact_verdict` ``(pc, pm,
h)`` with a :class:`rigs.outputs.store.ResultStore` in front of it. The line is a pure
function of the controller and plant parameters, ``h`` and the code that computes it, so
the key hashes those: the parameters, a digest of :data:`STABILITY_SOURCES` (the module,
the two it imports from this room, and ``fmu_src``, whose law and dynamics it
linearises) and the versions of python-control, scipy and numpy and of Python. This module
imports neither python-control nor scipy; a miss imports :mod:`rigs.verify.stability`.

Stateless: the folder is the caller's (``golfrig swing``:
:func:`rigs.outputs.store.cache_root` ``/stability``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from rigs.outputs.store import ResultStore, content_key, library_versions, tree_digest

ROOT = Path(__file__).resolve().parents[2]

#: The files the line is computed by (relative to the project root).
STABILITY_SOURCES = ("rigs/verify/stability.py", "rigs/verify/target_dynamics.py",
                     "rigs/verify/linear.py", "fmu_src")

#: The subfolder of the cache root (:func:`rigs.outputs.store.cache_root`) for these lines.
SUBFOLDER = "stability"


def stability_key(pc, pm, h=None) -> str:
    """The cache key of ``post_impact_verdict(pc, pm, h)`` (module docstring)."""
    env = {"python": sys.version, **library_versions("control", "scipy", "numpy")}
    return content_key("post_impact_verdict", pc, pm, h,
                       tree_digest(ROOT, STABILITY_SOURCES), env)


def _line(value) -> str:
    """A stored entry's line (ValueError if it is not one: :meth:`ResultStore.get`
    reports it)."""
    if not isinstance(value, str):
        raise ValueError("not a line")
    return value


def post_impact_line(pc, pm, h=None, root=None, log=print) -> str:
    """The post-impact stability line of the swing report, from the cache under the cache
    root ``root`` (its :data:`SUBFOLDER`) when it was computed for the same inputs by the
    same code, else computed and stored. ``root`` None: no cache (``--no-cache``).
    ``log`` receives a message about an entry that cannot be used (it is computed
    again)."""
    store = None
    if root is not None:
        try:
            key = stability_key(pc, pm, h)
        except (TypeError, OSError) as e:  # as the plan's key: computed, not cached
            log(f"cache: the stability line is not cached ({e})")
        else:
            store = ResultStore(Path(root) / SUBFOLDER, "stability", log)
            hit = store.get(key, _line)
            if hit is not None:
                return hit
    from rigs.verify.stability import post_impact_verdict

    line = post_impact_verdict(pc, pm, h)
    if store is not None:
        store.put(key, line)
    return line
