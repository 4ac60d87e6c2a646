"""How long a plant FMU in a child process (:mod:`rigs.plants.isolate`) may take to answer,
in a module of its own so the command line reads the defaults without importing fmpy."""

#: seconds one FMI call in the child may take before the FMU counts as hung (its child is
#: killed): far beyond any macro step's doStep, the instantiation's load or a slow vendor
#: initialisation (``golfrig swing --isolate-timeout``)
CALL_TIMEOUT = 30.0
#: seconds :func:`rigs.plants.isolate.call_isolated`'s function (the pre-check and its
#: probe) may take
PRECHECK_TIMEOUT = 120.0
