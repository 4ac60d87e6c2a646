"""The optimum as a plan file (issue 22 item 5): the oracle's swing for the feedforward + PD.

``golfrig limits --plan-out FILE`` writes the optimal swing in the plan-file format of
:mod:`fmu_src.model.tracking` (what ``golfrig experiment --plan FILE`` and the tracking FMU
read): per macro step ``h`` (1 ms) the feedforward torques and the reference joint state.
The torques are the optimum's command profile held per step at its mid-step value, the
references the state those torques give on the model's own plant step, open loop
(:func:`rigs.limits.replay.replay`, the plant FMU's integration): like a planned plan, the
reference is the model's own run of the feedforward, so on a robot equal to the model the
PD has nothing to correct but the replay's round-off. The plan ends at the optimum's
settled finish (the tracking law then holds the final posture at rest).

Header keys: ``format_version``, ``generator``, ``scenario.mode = oracle``,
``scenario.h``, ``scenario.t_end``, ``oracle.v_max``, ``oracle.replay_v_x``,
``oracle.t_impact``, ``oracle.t_settled``, ``oracle.status`` and ``model.<name>`` (the
robot solved), each with its unit.
"""

from __future__ import annotations

from pathlib import Path

from fmu_src import __version__
from fmu_src.model.params import PLANT_TABLE
from fmu_src.model.tracking import PLAN_FORMAT_VERSION, Plan, format_plan
from rigs.limits.replay import replay
from rigs.outputs.atomic import atomic_write_text


def optimum_plan(opt, p, *, h: float = 1e-3, restart: bool = False) -> Plan:
    """The :class:`fmu_src.model.tracking.Plan` of ``opt`` (a converged
    :class:`rigs.limits.problem.Optimum` of robot ``p``) at the macro step ``h`` [s].
    ``restart``: the reference is the optimum's own swing, restarted from every node
    (:func:`rigs.limits.replay.replay`; the plan style ``optimal``), not the open-loop run."""
    table, vx = replay(opt, p, h=h, restart=restart)
    cols = [tuple(float(v) for v in table[:, i]) for i in (0, 5, 6, 1, 2, 3, 4)]
    units = {r.name: r.unit for r in PLANT_TABLE}
    head = [("format_version", str(PLAN_FORMAT_VERSION), ""),
            ("generator", f"golfrig {__version__} (rigs.limits.plan_out: golfrig limits "
                          f"--plan-out)", ""),
            ("scenario.mode", "oracle", ""), ("scenario.h", repr(h), "s"),
            ("scenario.t_end", repr(float(table[-1, 0])), "s"),
            ("oracle.v_max", repr(float(opt.v_max)), "m/s"),
            ("oracle.replay_v_x", repr(float(vx)), "m/s"),
            ("oracle.t_impact", repr(float(opt.t_impact)), "s"),
            ("oracle.t_settled", repr(float(opt.t_settled or opt.time[-1])), "s"),
            ("oracle.status", opt.status, ""),
            ("oracle.reference", "restarted at the nodes" if restart else "open loop", "")]
    head += [(f"model.{k}", repr(float(v)), units[k]) for k, v in p._asdict().items()]
    return Plan(*cols, tuple(head))


def write_optimum_plan(path, opt, p, *, h: float = 1e-3) -> Path:
    """Write :func:`optimum_plan` to ``path`` atomically; returns the path."""
    path = Path(path)
    atomic_write_text(path, format_plan(optimum_plan(opt, p, h=h)))
    return path
