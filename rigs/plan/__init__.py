"""Planning a swing: the plan (:mod:`rigs.plan.plan`, one typed object), scenarios, the
planner, plan files and the monolithic references it plans on.

May import: :mod:`rigs.verify`, :mod:`rigs.robots`, :mod:`rigs.cosim`, :mod:`rigs.outputs`,
:mod:`fmu_src`."""
