"""Fig. 12, the experiment's block diagram, from the run's real wiring.

The paper draws the experiment by hand: the offline plan feeds the feedforward torque and
the reference to a PD around the robot. Here the diagram is generated from the
connections the master made in the run (:attr:`rigs.cosim.master.CosimResult.wiring`:
``(from, variable, to, variable)`` for each plant output fed to the controller, each
controller torque fed to the plant and each plant output the master records) and from
the plan file the tracking FMU read. :func:`edges` groups them into the diagram's arrows;
:func:`mermaid` writes them as Mermaid text (``fig12_block_diagram.mmd``, renderable in
GitHub's Markdown); :func:`rigs.experiment.figures.block_diagram_figure` draws them.
"""

from __future__ import annotations

from pathlib import Path

#: the diagram's blocks: role -> label prefix
BLOCKS = {"plan": "offline plan", "controller": "tracking FMU: feedforward + PD",
          "plant": "robot", "master": "master: recorder"}


def edges(wiring, plan_file=None) -> list[tuple[str, str, list[str]]]:
    """The diagram's arrows ``(from, to, [labels])``: one per pair of blocks, each label
    ``"variable"`` or ``"source -> destination"`` when the names differ (a vendor's
    mapping); the plan file's arrow (feedforward torques and references) first when given."""
    out: dict[tuple[str, str], list[str]] = {}
    if plan_file is not None:
        out[("plan", "controller")] = ["tau_ff", "theta_ref", "dtheta_ref"]
    for src, a, dst, b in wiring:
        out.setdefault((src, dst), []).append(a if a == b else f"{a} -> {b}")
    return [(s, d, labels) for (s, d), labels in out.items()]


def block_names(meta: dict, plan_file=None) -> dict:
    """The blocks' labels with the run's FMU and plan file names (``meta`` of
    :class:`rigs.cosim.master.CosimResult`)."""
    names = dict(BLOCKS)
    if meta.get("controller"):
        names["controller"] += f"\\n{Path(meta['controller']).name}"
    if meta.get("plant"):
        names["plant"] += f"\\n{Path(meta['plant']).name}"
    if plan_file is not None:
        names["plan"] += f"\\n{Path(plan_file).name}"
    return names


def mermaid(wiring, meta: dict, plan_file=None) -> str:
    """The block diagram as Mermaid ``flowchart LR`` text."""
    names = block_names(meta, plan_file)
    used = {r for s, d, _ in edges(wiring, plan_file) for r in (s, d)}
    lines = ["flowchart LR"]
    for role in BLOCKS:
        if role in used:
            lines.append(f'    {role}["{names[role].replace(chr(92) + "n", "<br/>")}"]')
    for s, d, labels in edges(wiring, plan_file):
        lines.append(f'    {s} -- "{", ".join(labels)}" --> {d}')
    return "\n".join(lines) + "\n"
