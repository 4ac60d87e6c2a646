"""The partial evaluator behind :mod:`fmu_src.runtime.pyfast`: flat Python generated from
``fmu_src.model``'s own source, specialised per parameter set.

* :mod:`~fmu_src.runtime.pygen.source`: the source of the inlined modules, read and
  parsed once at import (:class:`~fmu_src.runtime.pygen.source.Sources`), and
  :class:`~fmu_src.runtime.pygen.source.GenError`;
* :mod:`~fmu_src.runtime.pygen.values`: values known at generation time or at run time
  only, and the exact Python source of constants;
* :mod:`~fmu_src.runtime.pygen.emitter`: the lines being generated, fresh locals, pure
  expressions computed once per path, values joined from several paths;
* :mod:`~fmu_src.runtime.pygen.expressions`: expressions evaluated or specialised
  (constant folding, ``min``/``max``, calls of fmu_src functions);
* :mod:`~fmu_src.runtime.pygen.statements`: statements generated (branches folded or
  joined, loops unrolled or kept, functions inlined) and the root function
  (:class:`~fmu_src.runtime.pygen.statements.Build`).

The public side (roots, :class:`fmu_src.runtime.pyfast.Maths`) is :mod:`fmu_src.runtime.pyfast`.
"""
