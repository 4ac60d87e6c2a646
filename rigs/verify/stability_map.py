"""The stability map: a stability margin over a grid of two parameters, and its plot.

:func:`stability_map` evaluates, at every grid point, the largest real part of the
linearised target dynamics (18) (:func:`rigs.verify.target_dynamics.target_margin`) or the
spectral radius of the sampled loop (:mod:`rigs.verify.stability`);
:func:`plot_stability_map` writes it as a PNG (matplotlib, imported when plotting).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmu_src.model.params import (
    BY_NAME,
    ControllerParams,
    ParameterError,
    PlantParams,
    controller_params,
    plant_params,
)
from rigs.outputs.atomic import atomic_path
from rigs.verify.linear import spectral_radius
from rigs.verify.stability import analyse_closed_loop, sampled_matrix
from rigs.verify.target_dynamics import target_margin


@dataclass
class StabilityMap:
    """A margin over a grid of two parameters (controller or plant names)."""

    x_name: str
    y_name: str
    xs: np.ndarray
    ys: np.ndarray
    margin: np.ndarray         # (len(ys), len(xs))
    metric: str                # "target" [1/s] or "sampled" [1]
    point: tuple               # the base parameters' (x, y)
    h: float | None = None

    @property
    def boundary(self) -> float:
        """Margin value on the stability boundary (0 for real parts, 1 for radii)."""
        return 0.0 if self.metric == "target" else 1.0


def with_values(pc, pm, **values):
    """Validated copies of ``pc``/``pm`` with ``values`` set (names from either table)."""
    c_over = {k: v for k, v in values.items() if k in ControllerParams._fields}
    p_over = {k: v for k, v in values.items() if k in PlantParams._fields}
    unknown = set(values) - set(c_over) - set(p_over)
    if unknown:
        raise ValueError(f"unknown parameter name(s) {sorted(unknown)}: use names of the "
                         "controller or plant parameter table")
    pc2 = controller_params(**{**pc._asdict(), **c_over}) if c_over else pc
    pm2 = plant_params(**{**pm._asdict(), **p_over}) if p_over else pm
    return pc2, pm2


def stability_map(pc, pm, x_name="K_ef", x_range=(0.0, 2.0, 41), y_name="q",
                  y_range=(0.5, 5.0, 41), metric="target", h=1e-3,
                  coupling="gauss-seidel") -> StabilityMap:
    """Margin over a ``x_name`` x ``y_name`` grid.

    metric ``"target"``: largest real part [1/s] of the linearised (18) (< 0 stable);
    ``"sampled"``: spectral radius [1] of the sampled loop at ``h`` [s] about the
    preferred equilibrium (< 1 stable; NaN where there is none). Ranges are
    ``(lo, hi, n)``; values outside a parameter's allowed range give NaN.
    """
    if metric not in ("target", "sampled"):
        raise ValueError(f"metric = {metric!r} is not 'target' or 'sampled'")
    xs = np.linspace(float(x_range[0]), float(x_range[1]), int(x_range[2]))
    ys = np.linspace(float(y_range[0]), float(y_range[1]), int(y_range[2]))
    margin = np.full((ys.size, xs.size), np.nan)
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            try:
                pc2, pm2 = with_values(pc, pm, **{x_name: xv, y_name: yv})
                if metric == "target":
                    margin[j, i] = target_margin(pc2, pm2)
                else:
                    cl = analyse_closed_loop(pc2, pm2)
                    margin[j, i] = spectral_radius(sampled_matrix(cl.A, cl.B, cl.K, h,
                                                                  coupling))
            except (ParameterError, ValueError, ArithmeticError):
                continue
    base = {**pc._asdict(), **pm._asdict()}
    return StabilityMap(x_name, y_name, xs, ys, margin, metric,
                        (base[x_name], base[y_name]), h if metric == "sampled" else None)


def _label(name: str) -> str:
    p = BY_NAME.get(name)
    return f"{name} [{p.unit}]" if p is not None else name


def plot_stability_map(m: StabilityMap, path) -> Path:
    """Write a PNG of the map: colour = margin minus its boundary value on a symmetric-log
    scale (red unstable, blue stable), black contour = boundary, star = base point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import SymLogNorm

    path = Path(path)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    try:
        b = m.boundary
        rel = m.margin - b
        finite = rel[np.isfinite(rel)]
        span = float(np.max(np.abs(finite))) if finite.size else 1.0
        span = span if span > 0 else 1.0
        norm = SymLogNorm(linthresh=max(span * 1e-3, 1e-12), vmin=-span, vmax=span)
        mesh = ax.pcolormesh(m.xs, m.ys, rel, shading="auto", cmap="RdBu_r", norm=norm)
        if m.metric == "target":
            what = "largest real part of linearised (18) [1/s]"
        else:
            what = f"spectral radius - 1 of the sampled loop, h = {m.h * 1e3:g} ms [1]"
        fig.colorbar(mesh, ax=ax, label=what)
        if finite.size and finite.min() < 0.0 < finite.max():
            ax.contour(m.xs, m.ys, rel, levels=[0.0], colors="k", linewidths=1.2)
        names = (m.x_name, m.y_name)
        is_default = all(n in BY_NAME and abs(v - BY_NAME[n].default) < 1e-12
                         for n, v in zip(names, m.point))
        from_paper = all(n in BY_NAME and BY_NAME[n].source.startswith("paper") for n in names)
        label = (("paper's gains" if from_paper else "table defaults") if is_default
                 else "chosen gains")
        ax.plot(*m.point, marker="*", color="gold", markeredgecolor="k", markersize=14,
                linestyle="none", label=label)
        ax.set_xlabel(_label(m.x_name))
        ax.set_ylabel(_label(m.y_name))
        ax.set_title("post-impact stability map (black: boundary, grey: no equilibrium)")
        ax.set_facecolor("0.8")
        ax.legend(loc="best")
        fig.tight_layout()
        with atomic_path(path) as tmp:  # a reader never sees half a PNG
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)
    return path
