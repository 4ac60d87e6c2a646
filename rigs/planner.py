"""Offline planning step of golfrig's planned mode (fix 1: the target energy margin).

Both motors saturate in the downswing, so the arm reaches a little less energy than the
target dynamics ask for and the impact speed falls a few percent short of v_x
(docs/model.md, "open problems"). The paper plans its trajectories offline; so does
golfrig: :func:`plan_energy_margin` iterates the factor ``E_margin`` on E_i* (secant
method on the simulated impact speed, sampled reference with the rig's macro step) until
the simulated horizontal club-head speed at impact equals the requested ``v_x``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fmu_src.params import BY_NAME

from .metrics import impact
from .reference import SimulationError, simulate_sampled


@dataclass
class PlanResult:
    """Outcome of :func:`plan_energy_margin`."""

    E_margin: float          # 1, the factor found
    vx_impact: float         # m/s, simulated horizontal head speed at impact with it
    iterations: int
    converged: bool
    history: list            # [(E_margin, vx_impact)], every simulation tried


def impact_speed(pc, pm, setup, h, t_end=2.5) -> float:
    """Horizontal club-head speed at impact [m/s] of the sampled reference (nan: none)."""
    try:
        d = simulate_sampled(pc, pm, setup, h=h, t_end=t_end)
    except SimulationError as e:
        d = e.partial
    hit = impact(d)
    if hit is None:
        return math.nan
    k, w = hit
    return float(d["v_head_x"][k] + w * (d["v_head_x"][k + 1] - d["v_head_x"][k]))


def plan_energy_margin(pc, pm, setup, *, h=1e-3, rel_tol=2e-3, max_iter=8) -> PlanResult:
    """Find ``E_margin`` so the simulated impact speed is ``pc.v_x`` within ``rel_tol``.

    Starts from the energy ratio (v_x / v_achieved)^2 of one run at ``E_margin = 1`` and
    refines by the secant method, clipped to the parameter's bounds. Returns the best
    margin seen when it does not converge (``converged=False``).
    """
    spec = BY_NAME["E_margin"]
    target = pc.v_x
    hist = []

    def f(m):
        v = impact_speed(pc._replace(mode=1.0, E_margin=m), pm, setup, h)
        hist.append((m, v))
        return v

    m0, v0 = 1.0, f(1.0)
    if not math.isfinite(v0):
        return PlanResult(1.0, v0, 1, False, hist)
    m1 = min(max((target / v0) ** 2, spec.min), spec.max)
    v1 = f(m1)
    for _ in range(max_iter):
        if math.isfinite(v1) and abs(v1 / target - 1.0) < rel_tol:
            return PlanResult(m1, v1, len(hist), True, hist)
        if not math.isfinite(v1) or v1 == v0:
            break
        m2 = m1 + (target - v1) * (m1 - m0) / (v1 - v0)
        m2 = min(max(m2, spec.min), spec.max)
        m0, v0, m1 = m1, v1, m2
        v1 = f(m1)
    finite = [(m, v) for m, v in hist if math.isfinite(v)]
    best = min(finite, key=lambda mv: abs(mv[1] - target)) if finite else (1.0, math.nan)
    ok = math.isfinite(best[1]) and abs(best[1] / target - 1.0) < rel_tol
    return PlanResult(best[0], best[1], len(hist), ok, hist)
