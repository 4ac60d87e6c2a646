"""How the HIL stub FMU is built: by ``build_fmus.py``, the project's one FMU builder.

``build_fmus.FMUS["hil_stub"]`` names the script and class, ``build_fmus.capabilities``
gives its honest flags (no FMU state, no variable step size, one instance per process: its
UDP port) and it bundles ``rigs`` next to ``fmu_src`` (the stub imports :mod:`rigs.hil`).
:func:`build_stub` is kept for the tests and benchmarks that want only the stub.
"""

from __future__ import annotations

from pathlib import Path


def build_stub(dest, shim: bool = False) -> Path:
    """Build (post-processed, validated) ``GolfrigHilStub.fmu`` into ``dest``.

    ``shim=False`` (default) keeps pythonfmu's own binary, so tests see the Python layer's
    statuses and messages; ``build_fmus.build()`` ships the stub with the C shim.
    """
    import build_fmus

    return build_fmus.build_one("hil_stub", Path(dest), build_fmus.source_hash(), shim=shim)
