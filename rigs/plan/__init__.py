"""Planning a swing: scenarios, the planner, plan files and the monolithic references it
plans on.

May import: :mod:`rigs.verify`, :mod:`rigs.robots`, :mod:`rigs.cosim`, :mod:`rigs.outputs`,
:mod:`fmu_src`."""
