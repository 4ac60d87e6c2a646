"""Verdicts on a swing: metrics, requirements, and linearised stability (target dynamics,
sampled loop, tracking loop).

May import: :mod:`rigs.cosim` (the result table), :mod:`rigs.robots`,
:mod:`rigs.outputs`, :mod:`fmu_src.model`, python-control (only in the stability
modules, which import it at their top: callers import those where they are used, so a
warm ``golfrig swing`` never loads it, rigs.verify.stability_cache)."""
