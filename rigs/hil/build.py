"""How the HIL stub FMU is built: script, class, bundled packages, capability flags.

``build_fmus.py`` (the project's FMU builder) should list the stub with these values; until
it does, :func:`build_stub` builds a plain pythonfmu FMU (no post-processing) for tests and
benchmarks. The stub imports :mod:`rigs.hil` at run time, so it bundles ``rigs`` next to
``fmu_src``, and its capability flags differ from the plant's: no FMU state, no variable
step size, one instance per process (its UDP port).
"""

from __future__ import annotations

import sys
from pathlib import Path

from rigs.hil.procs import PROJECT_ROOT

SCRIPT = PROJECT_ROOT / "plant_fmu" / "golfrig_hil_stub.py"
MODEL_CLASS = "GolfrigHilStub"
PROJECT_FILES = (PROJECT_ROOT / "fmu_src", PROJECT_ROOT / "rigs")
CAPABILITIES = dict(canGetAndSetFMUstate=False, canSerializeFMUstate=False,
                    canHandleVariableCommunicationStepSize=False,
                    canBeInstantiatedOnlyOncePerProcess=True, needsExecutionTool=True)


def build_stub(dest) -> Path:
    """Build ``GolfrigHilStub.fmu`` into the folder ``dest``; return its path."""
    from pythonfmu import FmuBuilder

    saved = list(sys.path)
    try:
        return Path(FmuBuilder.build_FMU(SCRIPT, dest=Path(dest), project_files=PROJECT_FILES,
                                         **CAPABILITIES))
    finally:
        # pythonfmu imported the script under its own name and prepended its folder: drop
        # both so that an in-process load of the FMU runs the bundled script
        sys.modules.pop(SCRIPT.stem, None)
        sys.path[:] = saved
