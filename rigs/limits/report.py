"""The oracle's answer as a user reads it: the JSON object, the text lines, the CSV, a figure.

:func:`answer` turns an :class:`rigs.limits.problem.Optimum` and the requested speed into
the object ``golfrig limits --json`` prints (docs/limits.md lists its keys);
:func:`write_outputs` writes ``limits.csv`` (the optimum at the grid's nodes, evaluated on
fmu_src.model's own functions), ``limits.json`` and ``limits.png`` into a folder, each file
atomically (:mod:`rigs.outputs.atomic`).
"""

from __future__ import annotations

import json
import math

import numpy as np

from fmu_src.model.kinematics import club_head, pseudo_link
from fmu_src.model.stops import stop_torque
from rigs.outputs.atomic import atomic_path, atomic_write_text
from rigs.verify.metrics import torque_smoothness

DEG = 180.0 / math.pi

#: [rad] node defect above which the text calls the grid too coarse (0.6 deg: the default
#: grid's is 3e-3 rad on the light club, 8e-6 on the heavy)
COARSE_DEFECT = 0.01

#: Columns of limits.csv with their units.
CSV_COLUMNS = (("time", "s"), ("phase", "1"), ("theta1", "rad"), ("theta2", "rad"),
               ("dtheta1", "rad/s"), ("dtheta2", "rad/s"), ("tau1", "N.m"), ("tau2", "N.m"),
               ("tau_st", "N.m"), ("theta", "rad"), ("dtheta", "rad/s"),
               ("v_head_x", "m/s"))


def feasible(opt, v_requested: float, speed_rel: float):
    """Whether ``v_requested`` [m/s] is reachable: True when the converged optimum reaches
    it within the speed requirement's tolerance (``v_max >= v_requested (1 - speed_rel)``),
    False when it is proven above the best swing, None when IPOPT did not converge."""
    if not opt.converged:
        return None
    return bool(opt.v_max >= v_requested * (1.0 - speed_rel))


def smoothness(opt, p, spec, h: float = 1e-3) -> dict:
    """The requirement ``tau1_smoothness`` measured on the optimum's shoulder command
    sampled at ``h`` [s], from the top of the backswing to the optimum's end (its settled
    finish: the requirement's window with the follow-through, ``SwingSpec.smooth_follow``;
    to the impact without the finish) (the oracle does not impose it, see docs/limits.md):
    ``full_reversals``, ``total_variation`` [N.m] and ``passed``."""
    t = np.arange(0.0, opt.time[-1] + 0.5 * h, h)
    theta = np.interp(t, opt.time, [pseudo_link(*x[:4], p)[0] for x in opt.x])
    data = np.zeros(len(t), dtype=[("time", float), ("theta", float), ("tau1", float)])
    data["time"], data["theta"], data["tau1"] = t, theta, np.interp(t, opt.time, opt.u[:, 0])
    k_end = len(t) - 1 if opt.finish and spec.smooth_follow else None
    s = torque_smoothness(data, p.tau1_max, "tau1", k_end=k_end)
    ok = (s["full_reversals"] <= spec.smooth_full_max
          and s["total_variation"] <= spec.smooth_tv_max)
    return {"full_reversals": s["full_reversals"],
            "total_variation": round(s["total_variation"], 3), "passed": bool(ok)}


def answer(opt, *, v_requested: float, speed_rel: float, replay_v_x: float, defect: dict,
           smooth: dict, grid, variant: str, params: dict) -> dict:
    """The JSON object of ``golfrig limits --json`` (keys in docs/limits.md)."""
    def num(v):
        return None if v is None or not math.isfinite(v) else float(v)

    return {
        "v_max": num(opt.v_max),
        "feasible": feasible(opt, v_requested, speed_rel),
        "v_requested": float(v_requested),
        "scope": "with finish" if opt.finish else "pre-impact only",
        "binding": list(opt.binding),
        "binding_where": dict(opt.details.get("binding_where", {})),
        "solver": {"status": opt.status, "converged": opt.converged,
                   "iterations": opt.iterations, "seconds": round(opt.seconds, 3),
                   "name": "ipopt (casadi multiple shooting)"},
        "t_impact": num(opt.t_impact),
        "t_settled": num(opt.t_settled),
        "replay_v_x": num(replay_v_x),
        "grid": {"n_pre": grid.n_pre, "n_post": grid.n_post, "substeps": grid.substeps,
                 "dt_at_impact": num(opt.t_impact * grid.shares()[0][-1])},
        "defect": {k: num(v) for k, v in defect.items()},
        "unenforced": {"tau1_smoothness": smooth},
        "variant": variant,
        "params": dict(params),
    }


def text_lines(ans: dict) -> list:
    """The human-readable summary of ``ans`` (:func:`answer`)."""
    v = ans["v_max"]
    sol = ans["solver"]
    lines = [f"v_max = {v:.3f} m/s ({ans['scope']}; impact at {ans['t_impact']:.3f} s)"
             if v is not None else "v_max: unknown (IPOPT did not converge)",
             f"solver: {sol['status']}, {sol['iterations']} iterations, {sol['seconds']:.2f} s"]
    if ans["binding_where"]:
        lines.append("binding: " + "; ".join(f"{k} ({', '.join(w)})"
                                             for k, w in ans["binding_where"].items()))
    if ans["replay_v_x"] is not None:
        lines.append(f"replayed on the plant at 1 ms: v_x at impact {ans['replay_v_x']:.3f} "
                     f"m/s (open loop)")
    d = ans["defect"]
    if d.get("angle") is not None:
        lines.append(f"transcription error (largest node defect against solve_ivp): "
                     f"{d['angle']:.2g} rad, {d['speed']:.2g} rad/s"
                     + (" -- the grid is too coarse for this swing: raise --substeps or "
                        "--n-pre" if d["angle"] > COARSE_DEFECT else ""))
    sm = ans["unenforced"]["tau1_smoothness"]
    lines.append(f"not imposed: the downswing's tau1 smoothness ({sm['full_reversals']} full "
                 f"reversals, total variation {sm['total_variation']:.0f} N.m: "
                 + ("within" if sm["passed"] else "outside") + " the planner's requirement)")
    f, req = ans["feasible"], ans["v_requested"]
    w = ans.get("witness")
    if w is not None:
        lines.append(f"witness at v_x = {req:g} m/s: " + (
            f"found ({w['iterations']} iterations, {w['seconds']:.2f} s, impact at "
            f"{w['t_impact']:.3f} s)" if w["found"] else f"not found ({w['status']})"))
    if f is None:
        lines.append(f"v_x = {req:g} m/s: not decided (no converged optimum)")
    elif f:
        lines.append(f"v_x = {req:g} m/s: feasible (v_max = {v:.3f} m/s)")
    else:
        lines.append(f"v_x = {req:g} m/s: infeasible: v_max = {v:.3f} m/s within "
                     + (", ".join(ans["binding"]) or "the limits"))
    return lines


def witness_summary(w, replay_v_x: float) -> dict:
    """The ``witness`` object of the answer: the swing at exactly the requested v_x."""
    return {"found": w.converged, "status": w.status, "iterations": w.iterations,
            "seconds": round(w.seconds, 3), "t_impact": float(w.t_impact),
            "replay_v_x": None if not math.isfinite(replay_v_x) else float(replay_v_x)}


def node_table(opt, p) -> np.ndarray:
    """The optimum at its nodes as rows of :data:`CSV_COLUMNS` (fmu_src.model's functions)."""
    rows = []
    for k, (t, x, u) in enumerate(zip(opt.time, opt.x, opt.u)):
        th1, th2, w1, w2 = (float(v) for v in x[:4])
        theta, dtheta = pseudo_link(th1, th2, w1, w2, p)
        rows.append((t, 0 if k <= opt.k_impact else 1, th1, th2, w1, w2, u[0], u[1],
                     stop_torque(th2, w2, p), theta, dtheta, club_head(th1, th2, w1, w2, p)[2]))
    return np.array(rows, dtype=float)


def write_csv(path, table: np.ndarray) -> None:
    head = ",".join(f"{n} [{u}]" for n, u in CSV_COLUMNS)
    body = "\n".join(",".join(f"{v:.10g}" for v in row) for row in table)
    atomic_write_text(path, head + "\n" + body + "\n")


def write_figure(path, table: np.ndarray, p, ans: dict, stop_peak_max: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = table[:, 0]
    fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    ax[0].plot(t, table[:, 6], label="τ1 shoulder")
    ax[0].plot(t, table[:, 7] * 10.0, label="τ2 wrist ×10")
    ax[0].axhline(p.tau1_max, color="grey", lw=0.5)
    ax[0].axhline(-p.tau1_max, color="grey", lw=0.5)
    ax[0].set_ylabel("torque [N·m]")
    ax[1].plot(t, table[:, 2] * DEG, label="θ1")
    ax[1].plot(t, table[:, 3] * DEG, label="θ2")
    ax[1].plot(t, table[:, 9] * DEG, label="θ pseudo link")
    for lim in (p.theta1_min, p.theta1_max):
        ax[1].axhline(lim * DEG, color="grey", lw=0.5)
    ax[1].set_ylabel("angle [deg]")
    ax[2].plot(t, table[:, 8], label="τ_st")
    ax[2].axhline(stop_peak_max, color="grey", lw=0.5)
    ax[2].axhline(-stop_peak_max, color="grey", lw=0.5)
    ax[2].set_ylabel("stop torque [N·m]")
    ax[3].plot(t, table[:, 11], label="v_x head")
    ax[3].set_ylabel("v_x [m/s]")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.axvline(ans["t_impact"], color="k", lw=0.5, ls="--")
        a.legend(loc="best", fontsize=8)
        a.grid(alpha=0.3)
    v = ans["v_max"]
    ax[0].set_title(f"golfrig limits: optimal swing, v_max = {v:.2f} m/s ({ans['scope']})"
                    if v is not None else "golfrig limits: IPOPT did not converge")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def write_outputs(out, opt, p, ans: dict, stop_peak_max: float, *, plots: bool = True,
                  witness=None):
    """``limits.csv``, ``limits.json``, (``plots``) ``limits.png`` and (a ``witness``
    solve) ``witness.csv`` in folder ``out``."""
    table = node_table(opt, p)
    write_csv(out / "limits.csv", table)
    if witness is not None and witness.converged:
        write_csv(out / "witness.csv", node_table(witness, p))
    atomic_write_text(out / "limits.json", json.dumps(ans, indent=2) + "\n")
    if plots:
        write_figure(out / "limits.png", table, p, ans, stop_peak_max)
