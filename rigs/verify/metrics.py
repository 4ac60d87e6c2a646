"""Swing metrics computed from a :mod:`rigs.cosim.results` array (any rig).

Impact is the first upward zero crossing of the pseudo-link angle theta after the start
(docs/model.md "Conventions"); values at impact are linearly interpolated between the two
communication points around the crossing. The downswing runs from the top of the last
backswing (the most negative theta before impact) to impact.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

DEG = 180.0 / math.pi


@dataclass
class SwingMetrics:
    """The swing report's figures (units in the field comments)."""

    t_impact: float          # s, first upward crossing of theta = 0 (nan: none)
    v_impact: float          # m/s, club-head speed |v| at impact
    vx_impact: float         # m/s, horizontal club-head velocity at impact
    theta2_impact: float     # rad, wrist angle at impact
    theta_end: float         # rad, pseudo-link angle at the end
    theta_err: float         # rad, theta_end - theta_f
    dtheta1_end: float       # rad/s
    dtheta2_end: float       # rad/s
    t_settled: float         # s, from when |theta - theta_f| < tol_theta and both speeds < tol_w
    tau1_peak: float         # N.m, max |tau1| applied
    tau2_peak: float         # N.m, max |tau2| applied
    sat1_share: float        # 1, share of the downswing with |tau1| at its limit
    sat2_share: float        # 1, share of the downswing with |tau2| at its limit
    stop_cw_peak: float      # N.m, max positive stop torque (clockwise stop pushing back)
    t_stop_cw_peak: float    # s
    stop_ccw_peak: float     # N.m, most negative stop torque (counter-clockwise stop)
    t_stop_ccw_peak: float   # s
    theta1_min: float        # rad
    theta1_max: float        # rad
    theta2_min: float        # rad
    theta2_max: float        # rad
    t_downswing: float       # s, start of the downswing (top of the backswing)

    def as_dict(self) -> dict:
        return asdict(self)


def impact(data: np.ndarray):
    """Index k and interpolation weight w of the impact crossing, or ``None``: the first
    row pair with theta[k] < 0 <= theta[k + 1] and time[k + 1] > 0 (found with one array
    comparison: the planner asks this of every inner run)."""
    th, t = data["theta"], data["time"]
    hits = np.flatnonzero((th[:-1] < 0.0) & (th[1:] >= 0.0) & (t[1:] > 0.0))
    if len(hits) == 0:
        return None
    k = int(hits[0])
    d = th[k + 1] - th[k]
    return k, (0.0 - th[k]) / d if d > 0 else 1.0


def at_crossing(data, name: str, k: int, w: float) -> float:
    """Column ``name`` interpolated at the crossing ``(k, w)`` of :func:`impact`."""
    return float(data[name][k] + w * (data[name][k + 1] - data[name][k]))


def impact_vx(data) -> float:
    """Horizontal head speed at impact [m/s], interpolated at :func:`impact`'s crossing;
    nan without one (or with fewer than two rows)."""
    hit = impact(data) if len(data) > 1 else None
    return math.nan if hit is None else at_crossing(data, "v_head_x", *hit)


def settle_time(data, theta_f, tol_theta=0.05, tol_w=0.05) -> float:
    """First time from which |theta - theta_f| < tol_theta [rad] and both joint speeds
    < tol_w [rad/s] hold until the end; ``nan`` if never."""
    ok = ((np.abs(data["theta"] - theta_f) < tol_theta)
          & (np.abs(data["dtheta1"]) < tol_w) & (np.abs(data["dtheta2"]) < tol_w))
    if len(ok) == 0 or not ok[-1]:
        return math.nan
    bad = np.nonzero(~ok)[0]
    k = 0 if len(bad) == 0 else bad[-1] + 1
    return float(data["time"][k])


def energy_tracking(data: np.ndarray, window: float = 0.5) -> float:
    """Mean |E - E*| / E* over the first ``window`` [s] after impact (paper Fig. 10: "E
    tracks E_f* accurately" in the first half of the follow-through); ``nan`` without an
    impact. Samples from the first one at or after the crossing to ``t_impact + window``.
    """
    hit = impact(data)
    if hit is None:
        return math.nan
    k, w = hit
    t_i = at_crossing(data, "time", k, w)
    t = data["time"]
    sel = (t >= t_i) & (t <= t_i + window)
    if not np.any(sel):
        return math.nan
    E, Es = data["E"][sel], data["E_star"][sel]
    return float(np.mean(np.abs(E - Es) / np.abs(Es)))


def torque_smoothness(data: np.ndarray, tau_max: float, column: str = "tau1",
                      k_end: int | None = None) -> dict:
    """Smoothness of an applied torque (issue 10): from the top of the backswing to impact
    (or to row ``k_end``, e.g. the settle time's: issue 21 item 6 judges the follow-through
    too), ``reversals`` (sign changes), ``full_reversals`` (swings from within 1 % of one
    limit to within 1 % of the other), ``total_variation`` [N.m] and ``peak_slew`` [N.m/s]
    (largest change between two samples over their time step)."""
    hit = impact(data)
    k_imp = len(data) - 1 if hit is None else hit[0] + 1
    k_top = int(np.argmin(data["theta"][:k_imp + 1])) if k_imp > 0 else 0
    k_last = k_imp if k_end is None else max(min(int(k_end), len(data) - 1), k_top)
    tau = data[column][k_top:k_last + 1]
    t = data["time"][k_top:k_last + 1]
    nz = np.sign(tau)
    nz = nz[nz != 0]
    full, last = 0, 0
    for v in tau:
        side = 1 if v >= 0.99 * tau_max else (-1 if v <= -0.99 * tau_max else 0)
        if side:
            full += int(last == -side)
            last = side
    dt = np.diff(t)
    slew = np.abs(np.diff(tau)) / np.where(dt > 0, dt, np.inf)
    return dict(reversals=int(np.sum(nz[1:] != nz[:-1])), full_reversals=full,
                total_variation=float(np.sum(np.abs(np.diff(tau)))),
                peak_slew=float(np.max(slew)) if len(slew) else 0.0)


def swing_metrics(data: np.ndarray, theta_f: float, tau1_max: float, tau2_max: float,
                  tol_theta=0.05, tol_w=0.05) -> SwingMetrics:
    """Compute :class:`SwingMetrics`; ``tau*_max`` [N.m] define saturation (within 1e-9)."""
    nan = math.nan
    hit = impact(data)
    if hit is None:
        t_i = v_i = vx_i = th2_i = nan
        k_imp = len(data) - 1
    else:
        k, w = hit
        t_i, v_i, vx_i, th2_i = (at_crossing(data, n, k, w)
                                 for n in ("time", "v_head", "v_head_x", "theta2"))
        k_imp = k + 1
    k_top = int(np.argmin(data["theta"][:k_imp + 1])) if k_imp > 0 else 0
    down = slice(k_top, k_imp)
    n_down = max(k_imp - k_top, 1)
    sat1 = float(np.sum(np.abs(data["tau1"][down]) >= tau1_max - 1e-9)) / n_down
    sat2 = float(np.sum(np.abs(data["tau2"][down]) >= tau2_max - 1e-9)) / n_down
    st = data["tau_st"]
    k_cw, k_ccw = int(np.argmax(st)), int(np.argmin(st))
    last = data[-1]
    return SwingMetrics(
        t_impact=t_i, v_impact=v_i, vx_impact=vx_i, theta2_impact=th2_i,
        theta_end=float(last["theta"]), theta_err=float(last["theta"] - theta_f),
        dtheta1_end=float(last["dtheta1"]), dtheta2_end=float(last["dtheta2"]),
        t_settled=settle_time(data, theta_f, tol_theta, tol_w),
        tau1_peak=float(np.max(np.abs(data["tau1"]))),
        tau2_peak=float(np.max(np.abs(data["tau2"]))),
        sat1_share=sat1, sat2_share=sat2,
        stop_cw_peak=max(float(st[k_cw]), 0.0), t_stop_cw_peak=float(data["time"][k_cw]),
        stop_ccw_peak=min(float(st[k_ccw]), 0.0), t_stop_ccw_peak=float(data["time"][k_ccw]),
        theta1_min=float(np.min(data["theta1"])), theta1_max=float(np.max(data["theta1"])),
        theta2_min=float(np.min(data["theta2"])), theta2_max=float(np.max(data["theta2"])),
        t_downswing=float(data["time"][k_top]),
    )


def format_table(m: SwingMetrics, theta_f: float, v_x: float, theta1_range) -> str:
    """The swing report as an aligned text table with units."""
    lo, hi = theta1_range
    if not math.isfinite(m.t_impact):
        rows = [("time of impact", "no impact (theta never crossed 0 upward)", "")]
    else:
        rows = [
            ("time of impact", f"{m.t_impact:.4f}", "s"),
            ("club-head speed at impact |v|", f"{m.v_impact:.3f}", "m/s"),
            ("horizontal speed at impact v_x", f"{m.vx_impact:.3f}", "m/s"),
            ("  error to requested v_x", f"{100 * (m.vx_impact / v_x - 1):+.2f}", "%"),
            ("wrist angle at impact", f"{m.theta2_impact * DEG:.2f}", "deg"),
        ]
    rows += [
        ("theta at the end", f"{m.theta_end:.4f}", "rad"),
        ("  error to theta_f", f"{m.theta_err:+.4f}", "rad"),
        ("residual speeds dtheta1, dtheta2", f"{m.dtheta1_end:+.4f}, {m.dtheta2_end:+.4f}",
         "rad/s"),
        ("settled (|theta-theta_f|<0.05, speeds<0.05) from",
         f"{m.t_settled:.3f}" if math.isfinite(m.t_settled) else "not within the run", "s"),
        ("peak |tau1|, |tau2|", f"{m.tau1_peak:.2f}, {m.tau2_peak:.2f}", "N.m"),
        ("downswing share saturated: shoulder, wrist",
         f"{100 * m.sat1_share:.1f}, {100 * m.sat2_share:.1f}", "%"),
        ("peak CW stop torque (pushes club CCW), at",
         f"{m.stop_cw_peak:.2f} at {m.t_stop_cw_peak:.3f}" if m.stop_cw_peak > 0
         else "no contact", "N.m, s"),
        ("peak CCW stop torque (brakes), at",
         f"{m.stop_ccw_peak:.2f} at {m.t_stop_ccw_peak:.3f}" if m.stop_ccw_peak < 0
         else "no contact", "N.m, s"),
        ("shoulder range used", f"{m.theta1_min * DEG:.1f} .. {m.theta1_max * DEG:.1f}",
         f"deg (allowed {lo * DEG:.0f} .. {hi * DEG:.0f})"),
        ("wrist range used", f"{m.theta2_min * DEG:.1f} .. {m.theta2_max * DEG:.1f}", "deg"),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    return "\n".join(f"{a:<{w0}}  {b:>{w1}}  {c}" for a, b, c in rows)
