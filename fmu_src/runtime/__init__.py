"""The FMU runtime: pythonfmu glue, the generated pure-Python maths and the compiled core.

Everything here knows it runs inside an FMU (or makes the maths fast there) and nothing
here holds an equation: it calls :mod:`fmu_src.model`. May import: :mod:`fmu_src.model`,
pythonfmu, the standard library."""
