"""Verdicts on a swing: metrics, requirements, and linearised stability (target dynamics,
sampled loop, tracking loop).

May import: :mod:`rigs.cosim` (the result table), :mod:`rigs.robots`,
:mod:`rigs.outputs`, :mod:`fmu_src.model`, python-control (lazily)."""
