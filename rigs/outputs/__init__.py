"""Output files: atomic writes, one run per folder, swing figures, process figures.

The lowest room of ``rigs``: every other room writes through it. May import:
:mod:`fmu_src.model`, numpy, matplotlib (lazily), the standard library."""
