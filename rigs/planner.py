"""Offline planning step of golfrig's planned mode (fix 1: the target energy margin).

Both motors saturate in the downswing, so the arm reaches a little less energy than the
target dynamics ask for and the impact speed falls a few percent short of v_x
(docs/model.md, "open problems"). The paper plans its trajectories offline; so does
golfrig: :func:`plan_energy_margin` searches the factor ``E_margin`` on E_i* (a scan to
the first bracket, then Brent's method, on the sampled reference with the rig's macro
step) until the simulated horizontal club-head speed at impact equals the requested
``v_x``.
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


def plan_energy_margin(pc, pm, setup, *, h=1e-3, rel_tol=2e-3, scan_step=0.05,
                       max_iter=30) -> PlanResult:
    """Find ``E_margin`` so the simulated impact speed is ``pc.v_x`` within ``rel_tol``.

    The impact speed is not monotonic in the margin (more energy can mean a different
    backswing, measured: at 20 m/s it rises through v_x near 1.33, falls back to 10 m/s at
    1.65 and rises again). So the planner scans from ``E_margin = 1`` in steps of
    ``scan_step`` (upward if the speed is short, downward if it is over, within the
    parameter's bounds) to the first bracket of v_x, the one needing the least change of
    the paper's target level, and refines it with Brent's method. Without a bracket it
    returns the closest margin seen with ``converged=False``.
    """
    from scipy.optimize import brentq

    spec = BY_NAME["E_margin"]
    target = pc.v_x
    hist = []

    def f(m):
        v = impact_speed(pc._replace(mode=1.0, E_margin=m), pm, setup, h)
        hist.append((m, v))
        return v

    def done(m, v):
        return PlanResult(m, v, len(hist), True, hist)

    m0, v0 = 1.0, f(1.0)
    if math.isfinite(v0) and abs(v0 / target - 1.0) < rel_tol:
        return done(m0, v0)
    sign = 1.0 if not math.isfinite(v0) or v0 < target else -1.0
    bracket = None
    k = 1
    while True:
        m1 = 1.0 + sign * k * scan_step
        if not spec.min <= m1 <= spec.max:
            break
        v1 = f(m1)
        if math.isfinite(v1) and abs(v1 / target - 1.0) < rel_tol:
            return done(m1, v1)
        if math.isfinite(v0) and math.isfinite(v1) and (v0 - target) * (v1 - target) < 0:
            bracket = (m0, m1)
            break
        m0, v0, k = m1, v1, k + 1
    if bracket is not None:
        class _Close(Exception):
            pass

        def g(m):
            v = f(m)
            if math.isfinite(v) and abs(v / target - 1.0) < rel_tol:
                raise _Close  # close enough: stop Brent's method here
            return (v if math.isfinite(v) else 0.0) - target
        try:  # every evaluation lands in hist; the closest one is returned below
            brentq(g, *bracket, xtol=1e-6, maxiter=max_iter)
        except (_Close, ValueError, RuntimeError):
            pass
    finite = [(m, v) for m, v in hist if math.isfinite(v)]
    best = min(finite, key=lambda mv: abs(mv[1] - target)) if finite else (1.0, math.nan)
    ok = math.isfinite(best[1]) and abs(best[1] / target - 1.0) < rel_tol
    return PlanResult(best[0], best[1], len(hist), ok, hist)
