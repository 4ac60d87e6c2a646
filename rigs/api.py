"""golfrig's Python API (issue 28 item 5): what the command line does, for scripts.

    swing(...)     plan and co-simulate one swing through the FMUs -> SwingReport
    plan(...)      planned mode's offline step on the controller's model -> Plan
    limits(...)    the optimal-control oracle (rigs.limits, CasADi + IPOPT) -> its Optimum
    campaign(...)  run a campaign file -> CampaignResult

``import golfrig`` re-exports these names (``golfrig.py``, a module with no logic of its
own). The functions take keyword arguments named like ``golfrig swing``'s options
(``variant``, ``v_x``, ``theta_f``, ``mode``, ``gains``/``plant``/``model`` parameter dicts,
``h``, ``t_end``, ``out``, ``plots``) and check them as the command line does: a bad value
raises :class:`fmu_src.model.params.ParameterError` naming the value and its range
(``TypeError`` an unknown parameter name, ``ValueError`` a bad mode or a run shorter than one
macro step, :class:`rigs.campaign.spec.CampaignError` a bad campaign file). They never
print: ``log``, a callable taking one string, receives the planner's and the campaign's
messages when given. The results are the project's own typed objects:
:class:`rigs.plan.scenarios.SwingReport` (with its :class:`rigs.plan.plan.Plan`, the
result table and the verdicts of :mod:`rigs.verify.requirements`), :class:`rigs.plan.plan.Plan`
and the frozen :class:`CampaignResult`. docs/api.md shows them; tests/test_api.py runs its
example.

The top layer (layer 10, beside :mod:`rigs.cli`): it may import every room below; the heavy
ones (fmpy, the planner, the campaign runner, CasADi) are imported inside the functions,
so ``import golfrig`` is cheap.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from pathlib import Path

from fmu_src.model.params import ParameterError

__all__ = ["swing", "plan", "limits", "campaign", "CampaignResult", "ParameterError",
           "DEFAULT_FMU_DIR"]

#: Where the FMUs are built unless ``fmu_dir`` is given (``golfrig swing --fmu-dir``'s default).
DEFAULT_FMU_DIR = Path("build/fmus")


def _quiet(*_args, **_kw) -> None:
    """The default ``log``: nothing is printed."""


def _scenario(*, mode, variant, v_x, theta_f, gains, plant, model, h, t_end):
    from rigs.plan.scenarios import paper_scenario

    return paper_scenario(mode, v_x=v_x, theta_f=theta_f, gains=dict(gains or {}),
                          variant=variant, h=h, t_end=t_end, plant=dict(plant or {}),
                          model=dict(model or {}))


def swing(*, variant: str = "light", v_x: float | None = None, theta_f: float | None = None,
          mode: str = "planned", gains: dict | None = None, plant: dict | None = None,
          model: dict | None = None, h: float = 1e-3, t_end: float = 6.0,
          coupling: str = "gauss-seidel", out=None, plots: bool = False,
          fmu_dir=DEFAULT_FMU_DIR, rebuild: bool = False, cache: bool = True,
          cache_dir=None, log=None):
    """One swing, as ``golfrig swing`` runs it on golfrig's own plant: build (or reuse) the
    FMUs in ``fmu_dir``, plan (``mode="planned"``), co-simulate, measure and judge.

    ``variant``: "light" or "heavy" club; ``v_x`` [m/s], ``theta_f`` [rad]: the requested
    hitting speed and finish angle (controller defaults if None); ``gains``: controller
    parameters by name (a given one is kept by the planner); ``plant``: plant parameters for
    the plant and the controller's model; ``model``: the controller's model only (a
    deliberate mismatch); ``h``, ``t_end`` [s]: macro step and stop time; ``coupling``:
    "gauss-seidel" or "jacobi". ``out``: a folder for swing.csv and (``plots=True``) the
    figures of Figs. 6-11, created and locked for the run (None: nothing is written).
    ``cache``: take the plan from ``golfrig swing``'s plan cache when it holds this
    scenario planned by this code, else plan and store it (:mod:`rigs.plan.plan_cache`;
    False: plan, read and write nothing, as ``--no-cache``); ``cache_dir``: its folder
    (``--cache-dir``; default ``$GOLFRIG_CACHE_DIR``, else ``fmu_dir``).

    Returns the :class:`rigs.plan.scenarios.SwingReport`: ``.scenario`` (with ``.plan``),
    ``.result.data`` (the result table), ``.metrics``, ``.verdicts`` (one
    :data:`rigs.verify.requirements.Verdict` per requirement), ``.figures``."""
    from rigs.cosim.algorithm import COUPLINGS

    if coupling not in COUPLINGS:
        raise ValueError(f"coupling = {coupling!r}; choose one of {COUPLINGS}")
    if plots and out is None:
        raise ValueError("plots=True draws the figures into a folder: give out=")
    sc = _scenario(mode=mode, variant=variant, v_x=v_x, theta_f=theta_f, gains=gains,
                   plant=plant, model=model, h=h, t_end=t_end)
    import build_fmus
    from rigs.outputs.atomic import folder_lock, writable_dir
    from rigs.outputs.store import cache_root
    from rigs.plan.plan_cache import plan_cached
    from rigs.plan.scenarios import run_swing

    log = log or _quiet
    fmu_dir = writable_dir(fmu_dir, "fmu_dir")
    fmus = build_fmus.build(out_dir=fmu_dir, force=rebuild)
    folder = writable_dir(out, "out") if out is not None else None
    lock = folder_lock(folder, "out") if folder is not None else contextlib.nullcontext()
    with lock:
        plan_cached(sc, log, cache_root(cache_dir, fmu_dir) if cache else None)
        return run_swing(sc, fmus["plant"], fmus["controller"], folder, plots=plots,
                         log=log, coupling=coupling)


def plan(*, variant: str = "light", v_x: float | None = None, theta_f: float | None = None,
         gains: dict | None = None, plant: dict | None = None, model: dict | None = None,
         h: float = 1e-3, t_end: float = 6.0, cache_dir=None, log=None):
    """Planned mode's offline step (``golfrig plan``'s search, no FMU): the knobs the
    planner chooses for the requested ``v_x`` on the controller's model (``plant`` then
    ``model`` on top of ``variant``), judged by the swing's requirements on the sampled
    reference. Arguments as :func:`swing`'s; ``cache_dir``: a cache root
    (:func:`swing`'s, ``golfrig swing --cache-dir``) to take the plan from and store it
    in (:mod:`rigs.plan.plan_cache`; None, the default: plan, write nothing). Returns the frozen
    :class:`rigs.plan.plan.Plan` (``.E_margin`` and every other knob, ``.vx_planned``,
    ``.passed``, ``.failed``, ``.runs``, ``.to_json()``). Raises
    :class:`fmu_src.model.control.ModelError` for a robot the law cannot run on."""
    from rigs.plan.plan_cache import plan_cached

    sc = _scenario(mode="planned", variant=variant, v_x=v_x, theta_f=theta_f, gains=gains,
                   plant=plant, model=model, h=h, t_end=t_end)
    return plan_cached(sc, log=log or _quiet, root=cache_dir).plan


def limits(*, variant: str = "light", theta_f: float | None = None, plant: dict | None = None,
           **options):
    """The optimal-control oracle (issue 22, ``golfrig limits``): the fastest swing the robot
    (``variant`` with the ``plant`` parameters) can do that also stops at ``theta_f`` [rad]
    (the controller's default if None) within the requirements. ``options`` go to
    :func:`rigs.limits.problem.solve_limits` (e.g. ``grid``, ``spec``). Returns its
    ``Optimum`` (``.v_max`` [m/s], ``.converged``, ``.binding``, ...).

    Needs the room :mod:`rigs.limits` and CasADi (the ``limits`` extra); without either,
    raises ``NotImplementedError`` naming the missing module."""
    from fmu_src.model.params import BY_NAME, plant_params

    pm = plant_params(variant=variant, **dict(plant or {}))
    theta_f = BY_NAME["theta_f"].check(BY_NAME["theta_f"].default if theta_f is None
                                       else theta_f)
    try:
        from rigs.limits.problem import solve_limits
    except ModuleNotFoundError as e:
        raise NotImplementedError(
            f"golfrig.limits needs the module {e.name!r} (the optimal-control oracle is "
            f"rigs.limits, on CasADi + IPOPT), which this installation does not have") from None
    return solve_limits(pm, theta_f=theta_f, **options)


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`campaign` ran and wrote. ``rows``: the table of results.csv, one dict
    of strings per case in the file's order (docs/campaign.md names the columns and
    ``results.schema.json`` gives each one's type and unit)."""

    name: str
    out: Path
    cases: int
    ran: int
    skipped: int
    passed: int
    failed: int
    seconds: float
    rows: tuple

    @property
    def ok(self) -> bool:
        """Every case passed."""
        return self.failed == 0

    @property
    def results(self) -> Path:
        return self.out / "results.csv"

    @property
    def junit(self) -> Path:
        return self.out / "junit.xml"

    @property
    def report(self) -> Path:
        return self.out / "report.md"


class _LogStream:
    """The campaign's progress stream as ``log`` lines (never a terminal)."""

    def __init__(self, log):
        self.log = log

    def write(self, text: str) -> None:
        for line in text.replace("\r", "\n").splitlines():
            if line.strip():
                self.log(line.strip())

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


def campaign(file, *, out, processes: int = 1, scheduler: str | None = None,
             figures: bool = True, fmu_dir=DEFAULT_FMU_DIR, log=None) -> CampaignResult:
    """Run the campaign ``file`` (TOML, docs/campaign.md) as ``golfrig campaign FILE --out
    OUT`` does: the cases not yet in ``out/results.csv`` run on ``processes`` local processes
    (or the Dask ``scheduler``), then results.csv, junit.xml and report.md are written.
    Raises :class:`rigs.campaign.spec.CampaignError` (a ``ValueError``) for a bad file, FMU
    or option, before any case runs."""
    from rigs.campaign.spec import CampaignError

    if not isinstance(processes, int) or isinstance(processes, bool) or processes < 1:
        raise CampaignError(f"processes = {processes!r}: allowed an integer >= 1")
    import build_fmus
    from rigs.campaign.runner import RESULTS, columns, load_campaign, read_results, run_campaign
    from rigs.outputs.atomic import folder_lock, writable_dir

    camp = load_campaign(file)
    folder = writable_dir(out, "out")
    fmus = build_fmus.build(out_dir=writable_dir(fmu_dir, "fmu_dir"))
    with folder_lock(folder, "out"), open(os.devnull, "w") as null:
        stream = _LogStream(log) if log is not None else null
        s = run_campaign(camp, folder, processes, fmus=fmus, scheduler=scheduler,
                         figures=figures, stream=stream, log=log or _quiet)
    rows = read_results(folder / RESULTS, columns(camp.axes, camp.requirements)) or []
    return CampaignResult(camp.name, folder, s["cases"], s["ran"], s["skipped"], s["passed"],
                          s["failed"], s["seconds"], tuple(rows))
