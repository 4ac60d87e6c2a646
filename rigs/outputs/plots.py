"""Figures matching the paper's Figs. 6–11, from a :mod:`rigs.cosim.results` array.

Fig. 6 input torques, Fig. 7 stop torque, Fig. 8 joint angles, Fig. 9 angular velocities,
Fig. 10 pseudo energy against its target, Fig. 11 stop elastic energy. Each is written as
its own PNG (Agg backend, no display needed) and all six as one overview sheet; each file
is written atomically (:func:`rigs.outputs.atomic.atomic_path`).

Every axis names its quantity and unit. E_st (Fig. 11) is the stops' stored energy per
unit of the normalised penetration th_s = (theta2 - theta_stlim) / sigma
(:mod:`fmu_src.model.stops`): joules per radian of sigma, J/rad (the physical energy is
sigma * E_st [J]). A stop figure whose curve is zero throughout (the wrist never left
±120°) says so on the plot: "no stop contact" (:data:`NO_CONTACT`), not a bare flat line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rigs.outputs.atomic import atomic_path

DEG = 180.0 / np.pi

#: The figures of the stops (Fig. 7 torque, Fig. 11 energy): zero without stop contact.
STOP_FIGURES = ("fig7_stop_torque", "fig11_stop_energy")

#: The note on a stop figure (Figs. 7 and 11) whose curve stays zero.
NO_CONTACT = "no stop contact: the wrist stayed inside its ±120° stops"


def _axes_defs(d, theta_f, limits):
    t1max, t2max, th1min, th1max = limits
    t = d["time"]
    return [
        ("fig6_torques", "Input torques (Fig. 6)", "torque [N·m]",
         [(t, d["tau1"], "τ1 shoulder"), (t, d["tau2"], "τ2 wrist")],
         [(t1max, "τ1 limit", "C0"), (-t1max, None, "C0"), (t2max, "τ2 limit", "C1"),
          (-t2max, None, "C1")]),
        ("fig7_stop_torque", "Passive torque of the joint stops (Fig. 7)",
         "stop torque τ_st [N·m]",
         [(t, d["tau_st"], "τ_st (>0: clockwise stop, <0: counter-clockwise)")], []),
        ("fig8_joint_angles", "Joint angles (Fig. 8)", "angle [°]",
         [(t, d["theta1"] * DEG, "θ1 shoulder"), (t, d["theta2"] * DEG, "θ2 wrist"),
          (t, d["theta"] * DEG, "θ pseudo link")],
         [(th1min * DEG, "shoulder range", "C0"), (th1max * DEG, None, "C0"),
          (120, "stops ±120°", "C1"), (-120, None, "C1"), (theta_f * DEG, "θ_f", "C2")]),
        ("fig9_velocities", "Angular velocities (Fig. 9)", "angular velocity [rad/s]",
         [(t, d["dtheta1"], "dθ1/dt"), (t, d["dtheta2"], "dθ2/dt")], []),
        ("fig10_energy", "Pseudo energy (Fig. 10)", "pseudo energy E [rad²/s²]",
         [(t, d["E"], "E (14)"), (t, d["E_star"], "target E*")], []),
        ("fig11_stop_energy", "Elastic energy of the joint stops (Fig. 11)",
         "E_st [J/rad] (stored energy / σ)", [(t, d["E_st"], "E_st (12)-(13)")], []),
    ]


def swing_figures(data: np.ndarray, out_dir, *, theta_f: float, tau1_max: float,
                  tau2_max: float, theta1_min: float, theta1_max: float,
                  t_impact: float | None = None, title: str = "") -> list[Path]:
    """Write the six figures and an overview to ``out_dir``; return the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    defs = _axes_defs(data, theta_f, (tau1_max, tau2_max, theta1_min, theta1_max))
    paths = []

    def draw(ax, name, ttl, ylabel, curves, hlines):
        for x, y, label in curves:
            ax.plot(x, y, label=label, lw=1.2)
        for yv, label, color in hlines:  # a limit drawn in its curve's colour
            ax.axhline(yv, color=color, ls="--", lw=0.8, alpha=0.7, label=label)
        if t_impact is not None and np.isfinite(t_impact):
            ax.axvline(t_impact, color="k", ls=":", lw=0.8, label="impact")
        if name in STOP_FIGURES and all(not np.any(y) for _, y, _ in curves):
            ax.text(0.5, 0.62, NO_CONTACT, transform=ax.transAxes, ha="center",
                    va="center", fontsize=9, color="0.25",
                    bbox=dict(boxstyle="round", fc="white", ec="0.6"))
        ax.set_title(ttl, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")

    for name, ttl, ylabel, curves, hlines in defs:
        fig, ax = plt.subplots(figsize=(7, 4))
        draw(ax, name, ttl, ylabel, curves, hlines)
        fig.tight_layout()
        p = out / f"{name}.png"
        with atomic_path(p) as tmp:  # a concurrent reader never sees half a PNG
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
        paths.append(p)
    fig, axes = plt.subplots(3, 2, figsize=(13, 11))
    for ax, (name, ttl, ylabel, curves, hlines) in zip(axes.flat, defs):
        draw(ax, name, ttl, ylabel, curves, hlines)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    p = out / "swing_overview.png"
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
    paths.append(p)
    return paths
