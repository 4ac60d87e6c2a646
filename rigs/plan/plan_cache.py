"""The planner's result cached on disk (issue 26 item 4): a warm ``golfrig swing`` does not
plan again.

:func:`plan_cached` is :func:`rigs.plan.scenarios.plan` with a
:class:`rigs.outputs.store.ResultStore` in front of it. The entry's key
(:func:`plan_key`) is a hash of everything the plan depends on:

* the scenario: every field of :class:`rigs.plan.scenarios.Scenario` (the mode, the
  controller parameters with v_x, theta_f and the gains given, which names were given,
  the plant and the controller's model, the start state, h, t_end, the uncertainty set,
  the plan style, the timing, the corners the oracle proved infeasible) and the
  requirements it is judged by (:func:`rigs.plan.scenarios.swing_spec`); a new Scenario
  field joins the key by itself;
* the code that plans: a digest of the ``.py``/``.c``/``.h`` files of :data:`PLAN_SOURCES`
  (``rigs/plan`` and every room it may import, with ``native``, whose generated C the
  planner's compiled core and batch core run), so any change to them misses the cache;
* the numerical environment: the Python version, numpy's and scipy's versions (scipy's
  Nelder-Mead polishes the plan), ``$GOLFRIG_CCORE`` (the compiled core or the Python
  maths) and ``$CC``.

The value is the :class:`rigs.plan.plan.Plan` (every field, floats exact) and the lines the
planner logged. A hit sets ``sc.plan`` and ``sc.pc`` as :func:`~rigs.plan.scenarios.plan`
does, logs ``planner: cached plan <key prefix> (--no-cache to plan again)`` and replays the
planner's lines, so the output is the uncached run's plus that line. An entry that cannot
be read or does not make a valid Plan is reported and planned again (and overwritten).

Stateless: the folder is the caller's (``golfrig swing``: :func:`rigs.outputs.store.cache_root`
``/plans``); nothing is kept in memory between calls.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

from rigs.outputs.store import ResultStore, content_key, library_versions, tree_digest
from rigs.plan.plan import Plan

ROOT = Path(__file__).resolve().parents[2]

#: The source trees the plan is computed by (relative to the project root): the planner's
#: room, the rooms it may import (its ``__init__``) and ``native`` (the C it runs).
PLAN_SOURCES = ("rigs/plan", "rigs/verify", "rigs/robots", "rigs/cosim", "rigs/outputs",
                "fmu_src", "native")
SOURCE_SUFFIXES = (".py", ".c", ".h")

#: The subfolder of the cache root (:func:`rigs.outputs.store.cache_root`) for plans.
SUBFOLDER = "plans"

#: The environment variables that change the planner's numbers.
ENV_VARS = ("GOLFRIG_CCORE", "CC")


def plan_key(sc) -> str:
    """The cache key of planning ``sc`` (module docstring); ``TypeError`` if a field of
    ``sc`` cannot be hashed exactly."""
    from rigs.plan.scenarios import swing_spec

    inputs = {f.name: getattr(sc, f.name) for f in dataclasses.fields(sc) if f.name != "plan"}
    env = {"python": sys.version, **library_versions("numpy", "scipy"),
           **{v: os.environ.get(v, "") for v in ENV_VARS}}
    code = tree_digest(ROOT, PLAN_SOURCES, SOURCE_SUFFIXES)
    return content_key("plan", inputs, swing_spec(sc), code, env)


def plan_record(plan: Plan) -> dict:
    """Every field of ``plan`` by name (JSON data; :class:`Plan` ``(**record)`` is
    ``plan`` again, floats exact)."""
    return {f.name: getattr(plan, f.name) for f in dataclasses.fields(plan)}


def _decode(value) -> tuple:
    """``(Plan, the planner's lines)`` of a stored entry (TypeError, ValueError or KeyError
    for one that does not make them: :meth:`ResultStore.get` reports it)."""
    return Plan(**value["plan"]), [str(line) for line in value["log"]]


def plan_cached(sc, log=print, root=None, warn=None):
    """:func:`rigs.plan.scenarios.plan` of ``sc``, taken from the cache under the cache
    root ``root`` (its :data:`SUBFOLDER`) when the same scenario was planned by the same
    code before (module docstring), else planned and stored. ``root`` None: no cache
    (``--no-cache``). ``log`` receives the planner's
    lines, ``warn`` (default ``log``) a message about an entry that cannot be used or
    written. Returns ``sc``."""
    from rigs.plan.scenarios import apply_plan, plan

    warn = warn or log
    if root is None or sc.mode != "planned" or sc.plan is not None:
        return plan(sc, log)
    try:
        key = plan_key(sc)
    except (TypeError, OSError) as e:  # OSError: a source file unreadable while hashed
        warn(f"planner: the plan is not cached ({e})")
        return plan(sc, log)
    store = ResultStore(Path(root) / SUBFOLDER, "plan", warn)
    hit = store.get(key, _decode)  # ParameterError (a ValueError): a corrupt entry
    if hit is not None:
        p, lines = hit
        log(f"planner: cached plan {key[:12]} (--no-cache to plan again)")
        for line in lines:
            log(line)
        return apply_plan(sc, p)
    lines = []

    def tee(msg) -> None:
        lines.append(str(msg))
        log(msg)

    plan(sc, tee)
    store.put(key, {"plan": plan_record(sc.plan), "log": lines})
    return sc
