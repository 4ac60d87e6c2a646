"""How the hitting speed answers a robot that is not the model (issue 21 item 5).

:func:`speed_sensitivity` runs the swing's controller (its planned parameters and its
model) on the sampled reference (:func:`rigs.plan.reference.simulate_sampled`, equal to the
co-simulation to round-off and ~100x cheaper) against robots that differ from the plant
in one uncertain parameter at a time (:mod:`rigs.robots.uncertainty`), and returns per
parameter:

* ``dvx_dp``: the derivative of the horizontal head speed at impact with respect to the
  robot's value of the parameter [m/s per unit of the parameter], by central differences
  of ``rel_step`` (forward differences of ``abs_step`` where the plant's value is 0);
* ``elasticity``: (dv_x / v_x) / (dp / p), the relative sensitivity [1] (nan where p = 0);
* ``vx_low``, ``vx_high``: v_x at impact with the parameter at the low and the high end of
  its uncertainty range, the others at the plant's values: the one-at-a-time corners,
  what a plan that is not robust fails first.

It simulates up to impact only (the run stops there): the default set's table costs 24
short runs, about 0.1 s on the compiled core. The sampled reference steps ideal motors and
applies each command on its own step (its docstring), so the drive's parameters
(:data:`rigs.plan.drive_corners.DRIVE`: the motor lag, the command delay) run on the batch
core as the planner's drive corners do (:func:`rigs.plan.drive_corners.drive_impact_vx`);
the command delay is whole macro steps, so its ``dvx_dp`` is the secant over its range
(v_x at the high end minus v_x without delay, over the range). A parameter of
:data:`NOT_IN_REFERENCE` that neither models (the encoders) gets no row:
:func:`format_sensitivity` says so.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from rigs.plan.drive_corners import DRIVE, drive_impact_vx
from rigs.plan.reference import impact_speed
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY, robot_at

#: Plant parameters the sampled reference does not model (it steps ideal motors and exact
#: angles): their effect needs the co-simulation.
NOT_IN_REFERENCE = ("motor_lag", "encoder_counts", "command_delay")


@dataclass(frozen=True)
class Sensitivity:
    """One uncertain parameter's effect on v_x at impact (module docstring)."""

    name: str
    unit: str            # of the parameter
    value: float         # the plant's value [unit]
    dvx_dp: float        # m/s per unit
    elasticity: float    # 1, (dv/v)/(dp/p); nan where value = 0
    low: float           # the uncertainty range's low end [unit]
    high: float          # and its high end [unit]
    vx_low: float        # m/s, v_x at impact with the parameter at ``low``
    vx_high: float       # m/s, and at ``high``

    def as_dict(self) -> dict:
        return asdict(self)


def impact_vx(pc, model, robot, setup, h: float, t_end: float = 2.5) -> float:
    """Horizontal head speed at impact [m/s] of the controller ``pc`` with model ``model``
    on the robot ``robot`` (:func:`rigs.plan.reference.impact_speed`; a robot with a
    motor lag or a command delay: :func:`rigs.plan.drive_corners.drive_impact_vx`; nan when
    theta never crosses 0 upward)."""
    if robot.motor_lag > 0.0 or robot.command_delay > 0.0:
        return drive_impact_vx(pc, model, setup, robot._replace(command_delay=0.0),
                               robot.command_delay, h, t_end)
    return impact_speed(pc, model, setup, h, t_end, plant=robot)


def speed_sensitivity(pc, model, plant, setup, *, h: float = 1e-3,
                      uncertainty=DEFAULT_UNCERTAINTY, rel_step: float = 0.01,
                      abs_step: float = 1e-4, t_end: float = 2.5) -> list[Sensitivity]:
    """One :class:`Sensitivity` per parameter of ``uncertainty`` for the controller ``pc``
    (planned parameters applied) with model ``model`` around the robot ``plant`` (both
    PlantParams), at the macro step ``h`` [s]; the parameters of :data:`NOT_IN_REFERENCE`
    but not of :data:`rigs.plan.drive_corners.DRIVE` are left out."""
    v0 = impact_vx(pc, model, plant, setup, h, t_end)
    out = []
    for u in uncertainty:
        if u.name in NOT_IN_REFERENCE and u.name not in DRIVE:
            continue
        p = getattr(plant, u.name)
        if u.name == "command_delay":  # whole steps: the secant over the range
            b_lo, b_hi = u.bounds(plant)
            v_lo, v_hi = (impact_vx(pc, model, robot_at(plant, {u.name: b}), setup, h, t_end)
                          for b in (b_lo, b_hi))
            d = (v_hi - v_lo) / (b_hi - b_lo) if b_hi > b_lo else math.nan
            out.append(Sensitivity(u.name, u.unit, p, d, math.nan, b_lo, b_hi, v_lo, v_hi))
            continue
        if p != 0.0:
            lo, hi = p * (1.0 - rel_step), p * (1.0 + rel_step)
            v_lo = impact_vx(pc, model, robot_at(plant, {u.name: lo}), setup, h, t_end)
            v_hi = impact_vx(pc, model, robot_at(plant, {u.name: hi}), setup, h, t_end)
            d = (v_hi - v_lo) / (hi - lo)
            el = d * p / v0 if v0 else math.nan
        else:
            v_hi = impact_vx(pc, model, robot_at(plant, {u.name: abs_step}), setup, h, t_end)
            d, el = (v_hi - v0) / abs_step, math.nan
        b_lo, b_hi = u.bounds(plant)
        out.append(Sensitivity(
            u.name, u.unit, p, d, el, b_lo, b_hi,
            impact_vx(pc, model, robot_at(plant, {u.name: b_lo}), setup, h, t_end),
            impact_vx(pc, model, robot_at(plant, {u.name: b_hi}), setup, h, t_end)))
    return out


def format_sensitivity(rows, v_x: float, uncertainty=DEFAULT_UNCERTAINTY) -> str:
    """The table ``golfrig swing`` prints: per parameter dv_x/dp, the elasticity and v_x at
    each end of the uncertainty range (with its error to the requested ``v_x`` [m/s])."""
    lines = ["speed sensitivity (sampled reference, the drive's parameters on the batch "
             "core; the controller's model as it is, the robot's parameter moved):"]
    skipped = [u.name for u in uncertainty if u.name in NOT_IN_REFERENCE
               and u.name not in DRIVE]
    for s in rows:
        el = "n/a" if not math.isfinite(s.elasticity) else f"{s.elasticity:+.3f}"
        lines.append(
            f"  {s.name:<10} dv_x/dp {s.dvx_dp:+.4g} m/s per {s.unit} (elasticity {el}); "
            f"v_x {s.vx_low:.3f} m/s at {s.low:.4g} ({100 * (s.vx_low / v_x - 1):+.2f} %), "
            f"{s.vx_high:.3f} m/s at {s.high:.4g} {s.unit} "
            f"({100 * (s.vx_high / v_x - 1):+.2f} %)")
    if skipped:
        lines.append(f"  {', '.join(skipped)}: not in the sampled reference nor the batch "
                     f"core; their effect needs a co-simulation")
    return "\n".join(lines)
