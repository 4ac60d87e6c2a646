"""The co-simulation engine: the master that steps two FMUs (``master``: set up, run, tear
down), its slaves (``slave``), the plant as the algorithm sees it (``ports``), the coupling
algorithms (``algorithm``), the one stepping loop (``execution``) and its observers
(``observers``), the lean link and compiled loop for golfrig's own FMUs (``fastloop``), its
result table, real-time pacing, interrupts, the FMU cache and the compiled core's loader.

May import: :mod:`fmu_src`, :mod:`native`, :mod:`rigs.outputs`, fmpy."""
