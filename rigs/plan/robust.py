"""Robust plan selection (issue 21 item 1): a plan judged on corner robots of the
uncertainty set, not only on the controller's model.

:func:`corner_robots` makes a small designed set of robots from an uncertainty set
(:mod:`rigs.robots.uncertainty`, default :data:`rigs.robots.uncertainty.DEFAULT_UNCERTAINTY`):
each parameter the sampled reference models at the low and at the high end of its range,
the others at the model's values (one at a time); for the club parameters :data:`CLUB`
also the midpoints between the model and each end (``midpoints``: the club's response is
not monotonic, measured: a plan smooth on lc2 x1.2 reversed tau1 three times on lc2
x1.1); and the club's all-low and all-high corners of m2, lc2 and I2 together (the mass,
centre of mass and inertia an identification gets wrong together), then the drive's
corners (:mod:`rigs.plan.drive_corners`: the motor lag at each end of its range and the
command delay, which the sampled reference does not model, swung on the batch core). The
default set gives 20 robots (14 without the midpoints): 18 of the club and friction, a 4 ms
motor lag and one macro step of command delay.

:func:`judge_corners` swings one plan (the controller with its model) on each corner robot
(:func:`rigs.plan.reference.simulate_sampled` with ``plant=robot``, 3-30 ms a run on the
compiled core) and measures the margins that a mismatch moves (:data:`ROBUST_MARGINS`):

==================  ===============================================  ==================
margin              value                                            normalised by
==================  ===============================================  ==================
``speed``           ``corner_speed`` (1 %) - |v_x error| at impact   1 %
``finish``          ``corner_finish`` (0.05 rad) - |theta - theta_f|  0.05 rad
                    at the run's end
``settle``          the finish verdict's margin (settled 0.5 s       ``settle_margin``
                    before the 4 s deadline)                          (0.5 s)
``shoulder_range``  the shoulder range verdict's margin [deg]        10 deg
``smoothness``      the tau1 smoothness verdict's margin [N.m]       200 N.m (one full
                    (variation and full reversals left, top to       reversal)
                    the settled finish)
``stop_peak``       the stop peak verdict's margin [N.m] (its limit  50 N.m
                    minus the largest joint-stop torque)
==================  ===============================================  ==================

Each margin is divided by its scale, so 0 is the limit and 1 is "one scale to spare";
:attr:`Robustness.worst` is the smallest over the corners and the margins, and a plan is
robust when it is >= 0. The robust planner (:func:`rigs.plan.knob_search.plan_robust`)
maximises :attr:`Robustness.score`: for a robust plan its worst margin plus
:data:`SPEED_BONUS` times its smallest speed margin (the speed is the requirement the
mismatch moves most, and held with room inside the set it holds a little outside it,
measured on the light robot's m2 x1.3); else the sum of the margins
below 0 (each capped at :data:`SHORTFALL_CAP`) minus :data:`CORNER_PENALTY` per failing
corner, so the corners held count first and the depth of each failure second (measured,
heavy robot at 27 m/s: without the penalty the search traded m2 x0.8's speed and shoulder
range, +1.8 % and -1 deg, for a few tenths of a per cent on corners it cannot hold
anyway). A plain max-min would let one corner no plan can hold decide alone, and every
other corner fail with it. ``corner_failures`` names each corner and margin below 0
(e.g. ``"m2 x1.2: finish"``). The corner tolerances are the issue's first-swing criterion
(1 % and 0.05 rad), looser than the nominal requirements (0.5 %, settled within 0.05 rad),
which the plan must still meet on the model.

**Infeasible corners** (``proven``): a corner robot that no swing can take to the asked
speed with every requirement is no plan's failure. :func:`judge_corners` takes
``proven = {corner name: v_max}``, the highest impact speed [m/s] of that robot meeting
every requirement as the optimal-control oracle proves it (:func:`rigs.limits.verdict.
solve_summary`, ``golfrig limits --param ...``; :func:`infeasible_corners` keeps those
below the corner's speed tolerance). Such a corner is not swung; it is listed in
:attr:`Robustness.infeasible` and counts neither in the margins nor in the robust
verdict, so the search maximises the margin on the corners a plan can hold. No cheaper
bound is used: on the heavy robot at 27 m/s the oracle finds every row of issue 21's table
feasible (v_max 28.8-30.9 m/s, docs/model.md), so no cheap bound could excuse them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rigs.plan.drive_corners import drive_corners, run_drive_corner
from rigs.plan.proofs import proven_for
from rigs.plan.reference import SimulationError, simulate_sampled
from rigs.plan.sensitivity import NOT_IN_REFERENCE
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY, robot_at
from rigs.verify.metrics import at_crossing, impact, settle_time, torque_smoothness
from rigs.verify.requirements import DEFAULT_SPEC

#: The club parameters whose all-low and all-high corner :func:`corner_robots` adds.
CLUB = ("m2", "lc2", "I2")

#: The margins judged on each corner (module docstring), in the order reported.
ROBUST_MARGINS = ("speed", "finish", "settle", "shoulder_range", "smoothness", "stop_peak")

#: Corner tolerances: the issue's first-swing criterion.
CORNER_SPEED = 0.01    # 1, |v_x error| at impact on a corner robot
CORNER_FINISH = 0.05   # rad, |theta - theta_f| at the run's end on a corner robot
RANGE_SCALE = 10.0     # deg, the shoulder range margin's scale
SHORTFALL_CAP = 50.0   # 1, the most one corner's margin counts in Robustness.shortfall
CORNER_PENALTY = 5.0   # 1, what each failing corner costs in Robustness.shortfall
SMOOTH_SCALE = 200.0   # N.m, the smoothness margin's scale: the variation of one full
#                        +-100 N.m reversal of tau1
SPEED_BONUS = 1.0     # 1, weight of the smallest speed margin in a robust plan's score
STOP_SCALE = 50.0      # N.m, the stop peak margin's scale (the default limit, 5 x 10 N.m)


@dataclass(frozen=True)
class Corner:
    """One robot of the designed set: a name (``"m2 x0.8"``, ``"club low"``), its
    PlantParams and a command delay [s] on top of the plan's timing (a drive corner,
    :mod:`rigs.plan.drive_corners`)."""

    name: str
    robot: object
    delay: float = 0.0


@dataclass(frozen=True)
class Robustness:
    """A plan's margins on the corners: ``margins[corner name][margin name]`` normalised
    (>= 0 holds), ``worst`` the smallest, ``worst_at`` where (``"corner: margin"``),
    ``failures`` every ``"corner: margin"`` below 0, ``vx`` the impact speed per corner
    [m/s] and ``runs`` the runs it took."""

    margins: dict
    worst: float
    worst_at: str
    failures: tuple
    vx: dict
    runs: int
    complete: bool = True  # False: judge_corners stopped early (its ``bound``)
    infeasible: tuple = ()  # "corner (v_max = ... m/s)": proven infeasible, not judged

    @property
    def robust(self) -> bool:
        return self.worst >= 0.0

    @property
    def shortfall(self) -> float:
        """The sum over the corners and margins of each margin below 0 (each at most
        :data:`SHORTFALL_CAP` counted), minus :data:`CORNER_PENALTY` per corner with a
        margin below 0: 0 for a robust plan."""
        return sum(_corner_shortfall(ms) for ms in self.margins.values())

    @property
    def score(self) -> float:
        """What the robust search maximises: :attr:`worst` plus :data:`SPEED_BONUS` times
        the smallest speed margin for a robust plan (the margin it keeps), else
        :attr:`shortfall` (<= 0: how far it is from robust in all, so a plan
        failing one corner beats one failing five by as much)."""
        if not self.robust:
            return self.shortfall
        speed = min((m["speed"] for m in self.margins.values()), default=0.0)
        return self.worst + SPEED_BONUS * speed


def _corner_shortfall(ms: dict) -> float:
    """One corner's part of :attr:`Robustness.shortfall` (its margins ``ms``)."""
    short = sum(max(min(m, 0.0), -SHORTFALL_CAP) for m in ms.values())
    return short - CORNER_PENALTY if short < 0.0 else 0.0


def _label(u, end: str, model) -> str:
    lo, hi = u.bounds(model)
    v = lo if end == "low" else hi
    if u.absolute or getattr(model, u.name) == 0.0:
        return f"{u.name} {v:g} {u.unit}"
    return f"{u.name} x{v / getattr(model, u.name):.3g}"


def _mid_label(u, v, model) -> str:
    p = getattr(model, u.name)
    return f"{u.name} {v:g} {u.unit}" if p == 0.0 else f"{u.name} x{v / p:.3g}"


def corner_robots(model, uncertainty=DEFAULT_UNCERTAINTY, midpoints=True) -> tuple:
    """The designed set of corner robots around the model ``model`` (PlantParams): each
    parameter of ``uncertainty`` the sampled reference models at its low and its high
    bound (one at a time), then the all-low and all-high corners of the club parameters
    :data:`CLUB` it holds (when it holds two or more). Deterministic, in that order."""
    out = []
    club = []
    for u in uncertainty:
        if u.name in NOT_IN_REFERENCE:
            continue
        lo, hi = u.bounds(model)
        for end, v in (("low", lo), ("high", hi)):
            if v != getattr(model, u.name):
                out.append(Corner(_label(u, end, model), robot_at(model, {u.name: v})))
        if u.name in CLUB:
            club.append(u)
            if midpoints:
                p = getattr(model, u.name)
                for v in (0.5 * (p + lo), 0.5 * (p + hi)):
                    if v != p:
                        out.append(Corner(_mid_label(u, v, model),
                                          robot_at(model, {u.name: v})))
    if len(club) >= 2:
        for end, k in (("low", 0), ("high", 1)):
            vals = {u.name: u.bounds(model)[k] for u in club}
            out.append(Corner(f"club {end} ({', '.join(u.name for u in club)})",
                              robot_at(model, vals)))
    out += [Corner(*c) for c in drive_corners(model, uncertainty)]
    return tuple(out)


def _run(pc, model, setup, robot, h, t_end, delay=0.0):
    if delay > 0.0 or robot.motor_lag > 0.0:  # the drive's corners: the batch core
        return run_drive_corner(pc, model, setup, robot, delay, h, t_end)
    try:
        return simulate_sampled(pc, model, setup, h=h, t_end=t_end, plant=robot)
    except SimulationError as e:
        return e.partial


def corner_margins(data, pc, robot, spec=DEFAULT_SPEC) -> tuple[dict, float]:
    """``(margins, v_x)`` of one corner run ``data`` (normalised, module docstring)."""
    hit = impact(data) if len(data) > 1 else None
    if hit is None:
        return {n: -math.inf for n in ROBUST_MARGINS}, math.nan
    vx = at_crossing(data, "v_head_x", *hit)
    m = {"speed": (CORNER_SPEED - abs(vx / pc.v_x - 1.0)) / CORNER_SPEED}
    err = abs(float(data["theta"][-1]) - pc.theta_f)
    m["finish"] = (CORNER_FINISH - err) / CORNER_FINISH if math.isfinite(err) else -math.inf
    t_s = settle_time(data, pc.theta_f, spec.settle_theta, spec.settle_speed)
    lim = spec.settle_by - spec.settle_margin
    t_s = t_s if math.isfinite(t_s) else float(data["time"][-1]) + err / spec.settle_theta
    m["settle"] = (lim - t_s) / max(spec.settle_margin, 1e-3)
    lo, hi = float(data["theta1"].min()), float(data["theta1"].max())
    rng = min(lo - robot.theta1_min, robot.theta1_max - hi) * 180.0 / math.pi
    m["shoulder_range"] = rng / RANGE_SCALE if math.isfinite(rng) else -math.inf
    k_end = (int(np.searchsorted(data["time"], t_s)) if t_s <= float(data["time"][-1])
             else len(data) - 1)
    s = torque_smoothness(data, robot.tau1_max, "tau1", k_end=k_end)
    sm = min(spec.smooth_tv_max - s["total_variation"],
             (spec.smooth_full_max - s["full_reversals"]) * 2.0 * robot.tau1_max)
    m["smoothness"] = sm / SMOOTH_SCALE
    peak = float(np.max(np.abs(data["tau_st"])))
    m["stop_peak"] = (spec.stop_limit(robot) - peak) / STOP_SCALE
    return m, vx


def infeasible_corners(proven, v_x: float) -> dict:
    """The corners of ``proven`` (``{corner name: v_max [m/s]}``) no swing can hold:
    v_max below the corner speed tolerance under ``v_x`` (v_x (1 - :data:`CORNER_SPEED`))."""
    return {n: v for n, v in (proven or {}).items() if v < v_x * (1.0 - CORNER_SPEED)}


def search_corners(model, uncertainty, theta_f: float, spec, proven=None) -> tuple:
    """``(corners, proven)``: the corner robots of ``uncertainty`` around ``model``
    (:func:`corner_robots`) in the order a robust search judges them, the club's joint
    corners first (they fail most, so a judging stopped at the best score so far,
    :func:`judge_corners`' ``bound``, stops soonest), and ``{corner name: v_max}`` of
    the oracle's proofs (:func:`rigs.plan.proofs.proven_for`) with the caller's
    ``proven`` on top."""
    corners = corner_robots(model, uncertainty)
    corners = (tuple(c for c in corners if c.name.startswith("club"))
               + tuple(c for c in corners if not c.name.startswith("club")))
    return corners, {**proven_for(corners, theta_f, spec), **(proven or {})}


def feasible_corners(corners, proven, v_x: float) -> tuple:
    """``(corners to judge, names of those left out)``: the corners
    :func:`infeasible_corners` keeps are left out, each named with its v_max."""
    out = infeasible_corners(proven, v_x)
    skipped = tuple(f"{c.name} (v_max = {out[c.name]:.2f} m/s)" for c in corners
                    if c.name in out)
    return tuple(c for c in corners if c.name not in out), skipped


def robustness_of(margins: dict, vx: dict, runs: int, *, complete=True,
                  infeasible=()) -> Robustness:
    """The :class:`Robustness` of the corners' ``margins`` (``{corner: {margin: value}}``,
    in judging order) and impact speeds ``vx``: the worst margin (the first of equals)
    and every margin below 0."""
    fails, worst, worst_at = [], math.inf, ""
    for name, ms in margins.items():
        for n, m in ms.items():
            if m < 0.0:
                fails.append(f"{name}: {n}")
            if m < worst:
                worst, worst_at = m, f"{name}: {n}"
    return Robustness(margins, worst, worst_at, tuple(fails), vx, runs, complete,
                      infeasible)


def judge_corners(pc, model, setup, corners, *, h=1e-3, spec=DEFAULT_SPEC,
                  t_end=None, bound=-math.inf, proven=None) -> Robustness:
    """The :class:`Robustness` of controller ``pc`` (its plan applied) with model
    ``model`` on each :class:`Corner` of ``corners``, on the sampled reference to
    ``t_end`` (default ``spec.settle_by + 0.5``).

    ``bound``: a score the caller already has (the best so far of a search). The corners
    are swung in the order given and the judging stops as soon as the score is known to
    stay below ``bound`` (a margin below 0 when ``bound >= 0``; the shortfall so far below
    ``bound`` otherwise: each further corner can only lower it), so a search pays full
    price only for candidates that may win. A stopped judging has ``complete = False``
    and the margins of the corners swung so far.

    ``proven``: ``{corner name: v_max [m/s]}`` (module docstring); the corners
    :func:`infeasible_corners` keeps are not swung and are listed in ``infeasible``."""
    t_end = spec.settle_by + 0.5 if t_end is None else t_end
    corners, skipped = feasible_corners(corners, proven, pc.v_x)
    margins, vx = {}, {}
    failed, short = False, 0.0
    complete = True
    for i, c in enumerate(corners):
        m, v = corner_margins(_run(pc, model, setup, c.robot, h, t_end, c.delay), pc,
                              c.robot, spec)
        margins[c.name], vx[c.name] = m, v
        short += _corner_shortfall(m)
        failed = failed or any(x < 0.0 for x in m.values())
        if i + 1 < len(corners) and ((bound >= 0.0 and failed)
                                     or (bound < 0.0 and short < bound)):
            complete = False
            break
    return robustness_of(margins, vx, len(margins), complete=complete, infeasible=skipped)


def format_robustness(r: Robustness) -> str:
    """One line: robust or not, the worst margin and where, the failing corners and the
    corners proven infeasible."""
    out = (f"; infeasible corner(s), not judged: {', '.join(r.infeasible)}"
           if r.infeasible else "")
    if r.robust:
        return (f"robust on {len(r.margins)} corner robots (worst margin {r.worst:+.2f} "
                f"at {r.worst_at}){out}")
    return (f"NOT robust: {len(r.failures)} corner failure(s), worst {r.worst:+.2f} at "
            f"{r.worst_at}; fails {', '.join(r.failures)}{out}")
