"""The plan style that uses the magnetic stops (issue 21 item 8): the paper's swing.

The paper's subject (its Figs. 7 and 11) is a swing that stores energy in the wrist's
clockwise magnetic stop at the top of the backswing, releases it into the downswing, and
brakes the follow-through in the counter-clockwise stop. golfrig's free plans keep out
of both stops; this style drives the wrist into them, with the planned law's own knobs
(no new equation, no new controller parameter):

* **the backswing cock** (fix 2's backswing posture): the wrist steers to ``theta2_pre``,
  a few degrees beyond the clockwise stop's -120 deg, as soon as the shoulder would pass
  ``theta1_min + theta1_margin`` (a large margin: the wrist cocks early in the
  backswing), with the stiffness ``K_pre = w_pre^2`` and the damping ``D_pre = 2 w_pre``
  (critically damped, the table's ratio: 1600 and 80). At the top the stop holds the
  energy ``sigma E_st`` (:func:`fmu_src.model.stops.stop_energy_phys`) and pushes the club
  forward into the downswing (the paper's R4);
* **the brake** (fix 2's follow-through posture): the wrist steers to ``theta2_post``,
  which the search may put beyond the counter-clockwise stop's +120 deg, with
  ``K_post = w_post^2``, ``D_post = 2 w_post``; in the stop the club is braked by the
  stop's torque and the wrist's motor together.

:func:`plan_stops` searches these postures' five continuous knobs and the backswing's
omega and top (:data:`STOP_KNOBS`, bounds from the robot's own stop law,
:func:`knob_bounds`) from a free plan's parameters: the free plan first, then a small
designed grid (:data:`GRID`), then scipy's bounded Nelder-Mead, ``E_margin`` solved for
every candidate by the planner's own solver (the ``solve_margin`` argument:
:func:`rigs.plan.planner.plan_energy_margin`, passed in so this module does not import
the planner that calls it). Every candidate runs on the sampled reference and is judged
by :func:`rigs.verify.requirements.evaluate` with the planner's spec: the SAME
requirements as any plan, the stop peak of ``SwingSpec.stop_limit`` (5 x tau2_max)
included. The score it maximises (:func:`stop_score`) is the smallest normalised margin
over the requirements and the stops' use (the energy at the top and in the brake, each
against :func:`reference_energy`, the energy the stop holds where its torque equals the
wrist motor's), each capped at 1; a candidate failing a requirement scores its most negative
margin. The free plan itself is the first candidate, so where no plan through the stops
meets every requirement the style returns the free plan (:func:`describe` says so).
Deterministic: knobs rounded to 1e-4 and memoised, the earliest best wins.

What it buys and what it does not: docs/stop-style.md (measured through the FMUs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np

from fmu_src.model.stops import stop_energy_phys, stop_torque_elastic
from rigs.plan.candidates import polish, solved_run
from rigs.plan.plan import Plan
from rigs.verify.metrics import energy_tracking, impact
from rigs.verify.requirements import DEFAULT_SPEC, evaluate, failures

DEG = math.pi / 180.0

#: The knobs the stop style searches, in the search vector's order: the cock angle
#: [rad], the shoulder margin that starts it [rad], the cock's natural frequency
#: [rad/s], the follow-through posture [rad] and its natural frequency [rad/s], the target
#: oscillator's omega [rad/s] and the backswing's top theta_top [rad] (fix 11): how far
#: and how fast the arm swings back decides how hard the club presses into the stop.
STOP_KNOBS = ("theta2_pre", "theta1_margin", "w_pre", "theta2_post", "w_post", "omega",
              "theta_top")

#: The grid :func:`plan_stops` evaluates before the polish, per knob as fractions of its
#: bounds (0: the lower bound, 1: the upper; see :func:`knob_bounds`).
GRID = {"theta2_pre": (0.35, 0.7), "theta1_margin": (0.5, 1.0), "w_pre": (0.3, 0.8),
        "theta2_post": (0.3, 0.7), "w_post": (0.25, 0.75), "omega": (0.1, 0.6),
        "theta_top": (0.3, 0.7)}

#: The polish's first simplex step per knob, as a fraction of its bounds' width.
STEP = 0.15

#: Evaluations of the Nelder-Mead polish at most (each: E_margin solved, one full run).
MAXFEV = 60

#: Normalisation of each requirement's margin in :func:`stop_score` [the margin's unit]:
#: the speed's 0.5 % (its whole tolerance), the finish's 0.5 s (its margin before the
#: deadline), 200 N.m of tau1 variation, 10 deg of shoulder range; the stop peak by its
#: limit. The torque and slew limits are met with zero margin by construction (the
#: allocation saturates on them): pass or fail only.
SCALES = {"speed": 0.5, "finish": 0.5, "tau1_smoothness": 200.0, "shoulder_range": 10.0}

#: The score of a run whose margin is not finite (no impact, never settled).
FAILED = -100.0


@dataclass(frozen=True)
class StopUse:
    """How a swing used the stops: at the top of the backswing (the clockwise stop,
    before impact) the largest stored energy ``top_energy`` [J], the largest stop torque
    ``top_torque`` [N.m] and its time ``t_top`` [s]; after impact (the brake, the
    counter-clockwise stop) the largest |stop torque| ``brake_torque`` [N.m] and the
    largest stored energy ``brake_energy`` [J]."""

    top_energy: float
    top_torque: float
    t_top: float
    brake_torque: float
    brake_energy: float

    @property
    def touched(self) -> bool:
        """The clockwise stop was entered before impact (it held energy at the top)."""
        return self.top_torque > 0.0


def stop_use(data, pm) -> StopUse:
    """The :class:`StopUse` of a result array ``data`` of the robot ``pm`` (columns
    ``tau_st``, ``theta2``; the energy from ``theta2`` by the stop law itself)."""
    hit = impact(data)
    k = len(data) if hit is None else hit[0] + 1
    th2, st = data["theta2"], data["tau_st"]
    e = np.array([stop_energy_phys(float(x), pm) for x in th2])
    pre_cw = th2[:k] < pm.cw_theta_lim
    top_e = float(np.max(e[:k][pre_cw])) if np.any(pre_cw) else 0.0
    top_t = float(np.max(st[:k])) if k > 0 else 0.0
    t_top = float(data["time"][int(np.argmax(st[:k]))]) if k > 0 else math.nan
    post = slice(k, len(data))
    brake_t = float(np.max(np.abs(st[post]))) if k < len(data) else 0.0
    post_ccw = th2[post] > pm.ccw_theta_lim
    brake_e = float(np.max(e[post][post_ccw])) if np.any(post_ccw) else 0.0
    return StopUse(top_e, max(top_t, 0.0), t_top, brake_t, brake_e)


def penetration(pm, torque: float, side: str = "cw") -> float:
    """How far beyond the stop's limit [rad, > 0] its elastic torque (eq. 2,
    :func:`fmu_src.model.stops.stop_torque_elastic`) reaches ``torque`` [N.m] in
    magnitude, for the clockwise (``"cw"``) or counter-clockwise (``"ccw"``) stop; found
    by Brent's method on the stop law itself (one copy of eq. 2)."""
    from scipy.optimize import brentq

    lim, sign = ((pm.cw_theta_lim, -1.0) if side == "cw" else (pm.ccw_theta_lim, 1.0))

    def f(p):
        return abs(stop_torque_elastic(lim + sign * p, pm)) - torque
    hi = pm.sigma
    while f(hi) < 0.0 and hi < math.pi:
        hi *= 2.0
    return brentq(f, 0.0, min(hi, math.pi), xtol=1e-9)


def reference_energy(pm, side: str = "cw") -> float:
    """The energy [J] the clockwise (``"cw"``) or counter-clockwise (``"ccw"``) stop holds
    where its torque equals the wrist motor's limit ``tau2_max``: the scale of the stops'
    use in :func:`stop_score` (clockwise: light robot 0.26 J, heavy 0.55 J)."""
    lim, sign = (pm.cw_theta_lim, -1.0) if side == "cw" else (pm.ccw_theta_lim, 1.0)
    return stop_energy_phys(lim + sign * penetration(pm, pm.tau2_max, side), pm)


def knob_bounds(pm, spec=DEFAULT_SPEC) -> dict:
    """Bounds of :data:`STOP_KNOBS` for the robot ``pm``: the cock from 1 deg beyond the
    clockwise stop's limit to where its static torque would reach the stop limit
    (``spec.stop_limit(pm)``, so no held cock breaks it), the shoulder margin 60..180 deg,
    the cock's frequency 10..50 rad/s (K_pre 100..2500 1/s2), the follow-through posture
    from 110 deg to where the counter-clockwise stop's static torque reaches the wrist
    motor's tau2_max (the motor can still hold the finish against it), its frequency
    8..30 rad/s (K_post 64..900 1/s2)."""
    lim = spec.stop_limit(pm)
    cw = penetration(pm, lim, "cw")
    ccw = penetration(pm, pm.tau2_max, "ccw")
    return {"theta2_pre": (pm.cw_theta_lim - cw, pm.cw_theta_lim - 1.0 * DEG),
            "theta1_margin": (60.0 * DEG, 180.0 * DEG),
            "w_pre": (10.0, 50.0),
            "theta2_post": (110.0 * DEG, pm.ccw_theta_lim + ccw),
            "w_post": (8.0, 30.0),
            "omega": (5.0, 10.0),
            "theta_top": (2.0, 3.6)}


def stop_params(x, back: bool = False) -> dict:
    """Controller parameters of a knob vector ``x`` (in :data:`STOP_KNOBS` order): the
    postures' stiffness ``K = w^2`` and damping ``D = 2 w`` (critical damping). With
    ``back`` (a plan with fix 7's backswing top ``theta_back`` set, which overrides
    ``theta_top``) the top knob sets ``theta_back``."""
    th2_pre, th1_m, w_pre, th2_post, w_post, omega, top = (float(v) for v in x)
    return {"theta2_pre": th2_pre, "theta1_margin": th1_m, "K_pre": w_pre * w_pre,
            "D_pre": 2.0 * w_pre, "theta2_post": th2_post, "K_post": w_post * w_post,
            "D_post": 2.0 * w_post, "omega": omega, ("theta_back" if back else "theta_top"): top}


def knob_vector(pc, back: bool = False) -> tuple:
    """The :data:`STOP_KNOBS` vector of controller parameters ``pc`` (inverse of
    :func:`stop_params`)."""
    return (pc.theta2_pre, pc.theta1_margin, math.sqrt(pc.K_pre), pc.theta2_post,
            math.sqrt(pc.K_post), pc.omega, pc.theta_back if back else pc.theta_top)


def stop_score(verdicts, use: StopUse, pm, spec=DEFAULT_SPEC, brake=True) -> float:
    """The score :func:`plan_stops` maximises: the smallest of the normalised margins
    (:data:`SCALES`; the stop peak by ``spec.stop_limit(pm)``) and the stops' use
    ``use.top_energy / reference_energy(pm)`` (and, with ``brake``, ``use.brake_energy /
    reference_energy(pm, "ccw")``), each capped at 1. A failed requirement
    scores its normalised margin (< 0; :data:`FAILED` when not finite), the worst first."""
    vals = []
    for v in verdicts:
        if v.name in ("torque_limits", "slew"):
            if v.passed is False:
                vals.append(FAILED / 2.0)
            continue
        scale = spec.stop_limit(pm) if v.name == "stop_peak" else SCALES.get(v.name, 1.0)
        m = v.margin / scale if isinstance(v.margin, float) and math.isfinite(v.margin) \
            else (FAILED if v.passed is False else 0.0)
        vals.append(min(m, 1.0))
    vals.append(min(use.top_energy / reference_energy(pm), 1.0))
    if brake:
        vals.append(min(use.brake_energy / reference_energy(pm, "ccw"), 1.0))
    return max(min(vals), FAILED)


@dataclass(frozen=True)
class StopPlan:
    """Outcome of :func:`plan_stops`: the chosen controller ``params`` (the stop knobs
    and ``E_margin`` on top of the base), their ``verdicts`` and sampled ``data`` on the
    model, the :class:`StopUse`, the ``score``, the sampled ``runs`` used, the candidates
    ``evaluated`` and ``tried`` (``[(params, failed names)]`` in order); ``touching``:
    ``(score, failed names, StopUse)`` of the best candidate that entered the clockwise
    stop before impact (None: none did), what a robot whose chosen plan stays out of the
    stop was offered."""

    params: dict
    verdicts: list
    data: object
    use: StopUse
    score: float
    runs: int
    evaluated: int
    tried: list
    touching: tuple | None = None

    @property
    def passed(self) -> bool:
        return not failures(self.verdicts)


def plan_stops(base: dict, pc, pm, setup, *, solve_margin, h=1e-3, spec=DEFAULT_SPEC,
               t_end=None, grid=GRID, maxfev=MAXFEV, brake=True) -> StopPlan:
    """The stop-style plan for the model ``pm``: ``pc`` with the free plan's parameters
    ``base`` (e.g. ``SwingPlan.plan.overrides()``), the five :data:`STOP_KNOBS` searched
    (see the module docstring) and ``E_margin`` solved for each candidate by
    ``solve_margin(c, pm, setup, h=h)`` (:func:`rigs.plan.planner.plan_energy_margin`:
    returns ``.E_margin``, ``.iterations``). Each candidate runs to ``t_end`` (default
    ``spec.settle_by + 0.5``), is judged by :func:`rigs.verify.requirements.evaluate` and
    scored by :func:`stop_score` (``brake``: the brake's use counts too). First the free
    plan itself (its score is at most 0: it does not use the stops, so any passing plan
    that does beats it, and no failing one does: the style never returns a plan failing
    where the free plan passes), then the ``grid`` (:data:`GRID`: every combination of
    its fractions), then a bounded Nelder-Mead from the best (at most ``maxfev``
    evaluations); the best score wins, the earliest on a tie."""
    t_end = spec.settle_by + 0.5 if t_end is None else t_end
    c0 = pc._replace(mode=1.0, **base)
    back = c0.theta_back > 0.0
    bounds = knob_bounds(pm, spec)
    lo = np.array([bounds[k][0] for k in STOP_KNOBS])
    hi = np.array([bounds[k][1] for k in STOP_KNOBS])
    seen, tried = {}, []
    runs = 0
    best = touching = None  # (score, params, verdicts, data, use); (score, failed, use)

    def judge(knobs):
        nonlocal runs, best, touching
        c, d, n = solved_run(c0._replace(**knobs), pm, setup, solve_margin, h, t_end)
        runs += n
        v = evaluate(d, c, pm, spec)
        use = stop_use(d, pm)
        score = stop_score(v, use, pm, spec, brake)
        params = {**base, **knobs, "E_margin": c.E_margin}
        tried.append((params, failures(v)))
        if best is None or score > best[0] + 1e-9:
            best = (score, params, v, d, use)
        if use.touched and (touching is None or score > touching[0] + 1e-9):
            touching = (score, failures(v), use)
        return score

    def cost(x):
        x = np.clip(np.asarray(x, dtype=float), lo, hi)
        key = tuple(round(float(v), 4) for v in x)
        if key not in seen:
            seen[key] = -judge(stop_params(key, back))
        return seen[key]

    judge({})  # the free plan itself first: the style never fails more than it does
    for f in product(*(grid[k] for k in STOP_KNOBS)):
        cost(lo + np.array(f) * (hi - lo))
    x0 = np.clip(np.array(knob_vector(c0._replace(**best[1]), back)), lo, hi)
    polish(cost, x0, lo, hi, [STEP * (hi[i] - lo[i]) for i in range(len(STOP_KNOBS))],
           maxfev=maxfev, tol=1e-4)
    score, params, v, d, use = best
    return StopPlan(params, v, d, use, score, runs, len(seen) + 1, tried, touching)


def stop_plan_of(s: StopPlan, pc, *, runs: int, seconds: float, **outcome) -> Plan:
    """The :class:`rigs.plan.plan.Plan` of a :class:`StopPlan` for the scenario's ``pc``:
    its params as the planned knobs, the simulated impact speed, ``runs`` (the free plan's
    and the stop search's), the failed requirements and the Fig. 10 tracking; ``outcome``
    adds the robustness fields."""
    speed = next(x for x in s.verdicts if x.name == "speed")
    vx = pc.v_x * (1.0 + speed.value / 100.0) if math.isfinite(speed.value) else math.nan
    return Plan.of(pc._replace(**s.params), planned=tuple(s.params), vx_planned=vx,
                   runs=runs, converged=bool(speed.passed), failed=tuple(failures(s.verdicts)),
                   fig10=energy_tracking(s.data), seconds=seconds, **outcome)


def describe(s: StopPlan) -> str:
    """One line on how the chosen plan uses the stops, or why it does not."""
    u = s.use
    if u.touched:
        return (f"stops: the clockwise stop holds {u.top_energy:.3f} J ({u.top_torque:.1f} "
                f"N.m) at the top at {u.t_top:.3f} s; the brake {u.brake_torque:.1f} N.m, "
                f"{u.brake_energy:.3f} J after impact")
    if s.touching is None:
        return "stops: no candidate entered the clockwise stop; the plan stays out of it"
    fails = ", ".join(s.touching[1]) or "nothing"
    return (f"stops: no plan through the clockwise stop beat the free plan (the best one, "
            f"{s.touching[2].top_torque:.2f} N.m at the top, fails {fails}); the plan "
            f"stays out of it")
