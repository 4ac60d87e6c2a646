"""The text of the ``golfrig stability`` report: the target dynamics (18), the closed-loop
equilibria and poles, and the sampled loop with its largest stable macro steps
(:mod:`rigs.cli.stability` prints them; the swing report's one line is
:func:`rigs.verify.stability.post_impact_verdict`).
"""

from __future__ import annotations

import math

import numpy as np

from rigs.verify.linear import H_RANGE, modal, pole_text, spectral_radius
from rigs.verify.stability import (
    COUPLINGS,
    ClosedLoopReport,
    sampled_matrix,
    stop_slope_jump,
)
from rigs.verify.target_dynamics import TargetReport


def _matrix_text(M, fmt="{:+.6g}") -> str:
    return "\n".join("    [" + ", ".join(fmt.format(v) for v in row) + "]" for row in M)


def format_target(rep: TargetReport) -> str:
    """The target-dynamics part of the CLI report."""
    err_nl = float(np.max(np.abs(rep.A - rep.A_analytic)))
    err_fd = float(np.max(np.abs(rep.A_fd - rep.A_analytic)))
    lines = [
        "Target dynamics (18), linearised at the finish",
        f"  theta_f                      {rep.theta_f:.10f} rad",
        f"  theta_eq                     {rep.theta_eq:.10f} rad",
        f"  theta_f - theta_eq           {rep.kink_distance:.4e} rad (kink of E_f*: "
        "linearisation valid inside this)",
        f"  E(theta_eq)                  {rep.E_eq:.6f} rad2/s2",
        f"  E_f*(theta_eq)               {rep.E_star_eq:.6f} rad2/s2",
        f"  E - E_f*                     {rep.energy_error:+.6f} rad2/s2",
        f"  dE_f*/dtheta                 {rep.dE_star_eq:+.6f} rad/s2",
        "  A (analytic) [[-, 1], [1/s2, 1/s]]:",
        _matrix_text(rep.A_analytic),
        f"  |A_nlsys - A_analytic|max    {err_nl:.2e}   |A_fd - A_analytic|max {err_fd:.2e}",
        f"  omega_eff                    {rep.omega_eff:.6f} rad/s",
        f"  damping term -K_ef(E-E_f*)   {rep.A_analytic[1, 1]:+.6f} 1/s",
        "  pole                 wn [rad/s]   zeta [1]     rate [1/s]",
    ]
    for m in rep.modes:
        if m["pole"].imag >= 0:
            lines.append(f"  {pole_text(m['pole'], '.5f'):<20} {m['wn']:<12.6f} {m['zeta']:<12.6f} "
                         f"{m['rate']:+.6f}")
    lines.append(f"  verdict: {rep.verdict}")
    return "\n".join(lines)


def format_closed_loop(cl: ClosedLoopReport, eqs, target: TargetReport, pm) -> str:
    """The closed-loop part of the CLI report."""
    deg = 180.0 / math.pi
    lines = ["Closed-loop rest equilibria at theta = theta_eq",
             "  th1 [deg]    th2 [deg]    wrist      tau1 [N.m]  tau2 [N.m]  limits"]
    for e in eqs:
        lim = "inactive" if e.limits_inactive else ", ".join(
            w for w, f in (("compensation", e.comp_active), ("tau1 clip", e.tau1_clipped),
                           ("tau2 limit", e.tau2_limited)) if f)
        lines.append(f"  {e.x[0] * deg:<12.4f} {e.x[1] * deg:<12.4f} {e.region:<10} "
                     f"{e.u[0]:<11.5f} {e.u[1]:<11.5f} {lim}")
    e = cl.eq
    if e.region.endswith("edge"):
        lines.append(f"  NOTE: the wrist rests on the {e.region} of its stop: the stop torque is "
                     "zero there and its slope jumps to "
                     f"{stop_slope_jump(e.region, pm):+.4g} N.m/rad inside; the central "
                     "differences below average the two sides")
    elif e.region != "free":
        lines.append("  NOTE: no equilibrium with the wrist in the free range; analysing the "
                     f"one in the {e.region}")
    lines += [
        f"Closed loop linearised at th1 = {e.x[0] * deg:.4f} deg, th2 = {e.x[1] * deg:.4f} deg",
        "  A (plant) [1/s, 1/s2]:", _matrix_text(cl.A),
        "  B (plant) [1/(kg.m2)]:", _matrix_text(cl.B),
        "  K = dtau/dx [N.m/rad, N.m.s/rad]:", _matrix_text(cl.K),
        f"  |A_nlsys - A|max = {np.max(np.abs(cl.A_nlsys - cl.A)):.2e}, "
        f"|B_nlsys - B|max = {np.max(np.abs(cl.B_nlsys - cl.B)):.2e}",
        "  pole                  wn [rad/s]   zeta [1]     rate [1/s]",
    ]
    for m in cl.modes:
        if m["pole"].imag >= -1e-12:
            lines.append(f"  {pole_text(m['pole'], '.5f'):<21} {m['wn']:<12.6f} {m['zeta']:<12.6f} "
                         f"{m['rate']:+.6f}")
    dist = max(min(abs(p - s) for p in cl.poles) for s in target.eigenvalues)
    lines.append(f"  target dynamics (18) with E_st(th2*) = {e.E_st:.4f} "
                 f"included: {pole_text(target.eigenvalues[0])} 1/s, among the closed-loop poles "
                 f"to {dist:.1e} 1/s")
    lines.append(f"  verdict (continuous): {cl.verdict}")
    return "\n".join(lines)


def format_sampled(cl: ClosedLoopReport, h: float, limits) -> str:
    """The sampled-loop part of the CLI report."""
    lines = [f"Sampled loop (ZOH), macro step h = {h * 1e3:g} ms"]
    for coupling in COUPLINGS:
        M = sampled_matrix(cl.A, cl.B, cl.K, h, coupling)
        zs = np.linalg.eigvals(M)
        lines.append(f"  {coupling}: spectral radius {spectral_radius(M):.9f}")
        lines.append("    z                          |z|           ln(z)/h [1/s]")
        for m in modal(zs, h):
            if m["pole"].imag >= -1e-12:
                lines.append(f"    {pole_text(m['pole'], '.8f'):<26} {m['mag']:<13.9f} "
                             f"{pole_text(m['s'], '.4f')}")
    lines.append(f"Largest stable macro step (search {H_RANGE[0] * 1e3:g} ms .. "
                 f"{H_RANGE[1] * 1e3:g} ms)")
    for lim in limits:
        if lim.h_limit is None:
            txt = "unstable at every step of the search"
        elif lim.beyond_range:
            txt = f">= {lim.h_limit * 1e3:g} ms (stable over the whole search)"
        else:
            txt = f"{lim.h_limit * 1e3:.4g} ms"
        win = ", ".join(f"{a * 1e3:.3g}-{b * 1e3:.3g} ms" for a, b in lim.windows) or "none"
        lines.append(f"  {lim.coupling:<13} h_max = {txt}; stable windows of the scan: {win}")
    return "\n".join(lines)
