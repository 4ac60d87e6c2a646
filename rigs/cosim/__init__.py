"""The co-simulation engine: the master that steps two FMUs, its result table, real-time
pacing, interrupts, the FMU cache and the compiled core's loader.

May import: :mod:`fmu_src`, :mod:`native`, :mod:`rigs.outputs`, fmpy."""
