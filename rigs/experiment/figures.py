"""The paper's Figs. 12-15 of the experiment, from the run itself.

- Fig. 12 (:func:`block_diagram_figure`): the block diagram of the wiring the master made
  (:mod:`rigs.experiment.diagram`), drawn with matplotlib, and the same as Mermaid text
  (``fig12_block_diagram.mmd``);
- Figs. 13-15 (:func:`experiment_figures`): input torques, joint angles, joint speeds of
  the emulated robot, the reference dashed against the measured, with the run's own
  numbers printed beside them (hitting speed and its error to the plan, tracking errors,
  finish, the PD's saturation, the learning trials).
"""

from __future__ import annotations

import math
from pathlib import Path

from fmu_src.model.tracking import reference
from rigs.experiment.diagram import block_names, edges, mermaid
from rigs.outputs.atomic import atomic_path, atomic_write_text

#: where each block sits in Fig. 12 (axes fractions)
_PLACES = {"plan": (0.13, 0.72), "controller": (0.5, 0.72), "plant": (0.5, 0.2),
           "master": (0.87, 0.2)}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def numbers_text(m, trials=()) -> str:
    """The run's numbers as printed beside Figs. 13-15."""
    lines = [f"v_x at impact {m.vx_impact:.3f} m/s", f"  plan {m.vx_impact_plan:.3f} m/s",
             f"  error {100 * m.vx_error:+.2f} %",
             f"impact {m.t_impact:.4f} s (plan {m.t_impact_plan:.4f})",
             "downswing error RMS", f"  {m.rms_err1:.4f} / {m.rms_err2:.4f} rad",
             "downswing error peak", f"  {m.peak_err1:.4f} / {m.peak_err2:.4f} rad",
             f"finish {m.finish_err:+.4f} rad", f"settled: {m.settled}",
             "PD saturated (downswing)",
             f"  {100 * m.pd_sat_down1:.1f} / {100 * m.pd_sat_down2:.1f} %"]
    if trials:
        lines.append(f"trials: {len(trials)}")
        lines += [f"  {t.index}: {t.vx_impact:.3f} m/s" + (" (shown)" if t.reported else "")
                  for t in trials]
    return "\n".join(lines)


def experiment_figures(res, plan, out_dir, m, trials=(), plan_file=None) -> list[Path]:
    """Figs. 12-15 into ``out_dir``: the block diagram of ``res`` (a
    :class:`rigs.cosim.master.CosimResult`) and the torques, angles and speeds of its
    measured run against ``plan`` (the plan the tracking FMU read), ``m`` the
    :class:`rigs.experiment.run.ExperimentMetrics` printed beside them."""
    plt = _pyplot()
    data = res.data
    t = data["time"]
    refs = [reference(plan, float(tk)) for tk in t]
    deg = 180.0 / math.pi
    figs = [
        ("fig13_input_torques", "Input torques (Fig. 13)", "torque [N·m]",
         [("τ1", [r.tau1_ff for r in refs], data["tau1"]),
          ("τ2", [r.tau2_ff for r in refs], data["tau2"])], "plan (feedforward)", "applied"),
        ("fig14_joint_angles", "Joint angles (Fig. 14)", "angle [deg]",
         [("θ1", [r.th1 * deg for r in refs], data["theta1"] * deg),
          ("θ2", [r.th2 * deg for r in refs], data["theta2"] * deg)], "reference",
         "measured"),
        ("fig15_joint_speeds", "Angular velocities (Fig. 15)", "speed [rad/s]",
         [("dθ1/dt", [r.dth1 for r in refs], data["dtheta1"]),
          ("dθ2/dt", [r.dth2 for r in refs], data["dtheta2"])], "reference", "measured"),
    ]
    paths = [block_diagram_figure(res, Path(out_dir), plan_file)]
    text = numbers_text(m, trials)
    for name, title, ylabel, curves, ref_label, meas_label in figs:
        fig, ax = plt.subplots(figsize=(9, 4))
        for i, (sym, ref, meas) in enumerate(curves):
            ax.plot(t, ref, color=f"C{i}", ls="--", lw=1.0, label=f"{sym} {ref_label}")
            ax.plot(t, meas, color=f"C{i}", lw=1.2, alpha=0.8, label=f"{sym} {meas_label}")
        if math.isfinite(m.t_impact_plan):
            ax.axvline(m.t_impact_plan, color="k", ls=":", lw=0.8, label="planned impact")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout(rect=(0, 0, 0.74, 1))
        fig.text(0.76, 0.95, text, fontsize=7, family="monospace", va="top")
        p = Path(out_dir) / f"{name}.png"
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def block_diagram_figure(res, out_dir: Path, plan_file=None) -> Path:
    """Fig. 12: the blocks and the arrows of :func:`rigs.experiment.diagram.edges` for the
    run ``res``; also writes the Mermaid text beside it. Returns the PNG's path."""
    plt = _pyplot()
    names = block_names(res.meta, plan_file)
    arrows = edges(res.wiring, plan_file)
    atomic_write_text(out_dir / "fig12_block_diagram.mmd", mermaid(res.wiring, res.meta,
                                                                   plan_file))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.set_axis_off()
    used = {r for s, d, _ in arrows for r in (s, d)}
    for role in used:
        x, y = _PLACES[role]
        ax.text(x, y, names[role].replace("\\n", "\n"), ha="center", va="center",
                fontsize=8, bbox=dict(boxstyle="round,pad=0.5", fc="#eef", ec="k"))
    for s, d, labels in arrows:
        (x0, y0), (x1, y1) = _PLACES[s], _PLACES[d]
        loop = {s, d} == {"plant", "controller"}  # the feedback loop: two arcs, one each side
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                    arrowprops=dict(arrowstyle="->", lw=1.2, shrinkA=22 if loop else 60,
                                    shrinkB=22 if loop else 60,
                                    connectionstyle=f"arc3,rad={0.45 if loop else 0.0}"))
        side = (1.0 if s == "plant" else -1.0) if loop else 0.0
        ax.text(0.5 * (x0 + x1) + 0.11 * side, 0.5 * (y0 + y1) + (0.09 if y0 == y1 else 0.0),
                "\n".join(labels), ha="center", va="center", fontsize=6.5,
                family="monospace")
    ax.set_title("Experiment block diagram (Fig. 12), from the run's wiring", fontsize=10)
    p = out_dir / "fig12_block_diagram.png"
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return p
