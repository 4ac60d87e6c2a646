"""Offline planning of golfrig's planned mode, for the plant model it is given.

Both motors saturate in the downswing, so the arm reaches a little less energy than the
target dynamics ask for and the impact speed falls a few percent short of v_x
(docs/model.md). The paper plans its trajectories offline; so does
golfrig, on the sampled reference (the co-simulation's exact maths and timing, pure
Python):

* :func:`plan_energy_margin` searches the factor ``E_margin`` on E_i* (a scan to the
  first bracket, then Brent's method) until the simulated horizontal club-head speed at
  impact equals the requested ``v_x``;
* :func:`plan_swing` wraps it in three stages. Stage 1, the paper's backswing: for the
  paper's ``omega`` and then, while the backswing leaves the shoulder range below, each
  faster one of :data:`OMEGA_LADDER` (a shorter backswing for the same hitting speed), it
  plans ``E_margin`` once and tries the finish settings (``dE_finish`` of
  :data:`FINISH_LADDER`, then ``K_ef`` of :data:`KEF_LADDER`). Stage 2, only if stage 1
  finds no plan: the controlled backswing of fixes 7 and 8 (``pre_posture_first = 1``,
  the backswing top ``theta_back`` and ``omega`` from :data:`BACKSWING_LADDER`, ``K_e``
  the table's or :func:`pump_gain`), stiff finish first. Stage 3, only if stage 2 finds
  no plan either: the controlled release and follow-through (fixes 10 and 9: the wrist's
  posture first in the downswing and after impact, :data:`RELEASE`), the backswings of
  :data:`FOLLOW_LADDER` (capped tops, then uncapped ones for the energy), stiff finishes
  with ``dE_finish`` matched (:func:`matched_finish`); then, while item 1 still fails,
  the same with the free release. Every candidate is judged by :func:`judge`
  (:func:`rigs.verify.requirements.evaluate`, the downswing smoothness of tau1 included); it
  returns the first plan that meets everything, the shoulder range included, else the
  best by :func:`_rank` (item 1 first, then the smoothness, then the shoulder range),
  with its verdicts. A plan meeting everything whose Fig. 10 tracking (issue 10 item 7)
  is above :data:`FIG10_MAX` goes through :func:`prefer_fig10`, which may swap it for
  another plan meeting everything that tracks E_f* better;
* the default path of ``golfrig swing`` no longer runs these ladders: with an uncertainty
  set, :func:`rigs.plan.scenarios.plan` calls the robust planner
  :func:`rigs.plan.knob_search.plan_robust` (one constrained search over the plan's
  knobs); :func:`plan_swing` plans on the model alone (``--uncertainty none``), and its
  ``uncertainty`` argument keeps the older selection below for callers that pass one;
* :func:`robust_search` (issue 21 item 1), on top of the ladders: the ladders' plan and
  the plans of a search over the continuous knobs :data:`ROBUST_KNOBS` (omega and the
  head-speed loop's K_v; a grid, then scipy's bounded Nelder-Mead, E_margin solved inside)
  are judged on the corner robots of the uncertainty set
  (:func:`rigs.plan.robust.corner_robots`, :func:`rigs.plan.robust.judge_corners`), and
  :func:`plan_swing` returns the best worst case among those meeting every requirement
  on the model, with ``Plan.robust`` and ``Plan.corner_failures``;
* ``plan_swing(..., style="stops")`` (issue 21 item 8, :func:`_styled`): the plan style
  through the magnetic stops (:mod:`rigs.plan.stop_style`, docs/stop-style.md);
* :func:`speed_frontier` scans and bisects v_x for the highest speed whose plan meets
  every requirement, shoulder range included (issue 10 item 3).
"""

from __future__ import annotations

import functools
import inspect
import math
import time
from dataclasses import dataclass

from fmu_src.model.params import BY_NAME
from rigs.plan.candidates import polish, sampled, solved_run
from rigs.plan.plan import Plan
from rigs.plan.reference import CrossingStop, impact_speed
from rigs.plan.robust import Robustness, corner_robots, judge_corners
from rigs.plan.stop_style import describe, plan_stops, stop_plan_of
from rigs.plan.timing import timed
from rigs.robots.uncertainty import DEFAULT_UNCERTAINTY
from rigs.verify.metrics import energy_tracking, impact
from rigs.verify.requirements import DEFAULT_SPEC, SwingSpec, evaluate, failures


@dataclass
class PlanResult:
    """Outcome of :func:`plan_energy_margin`."""

    E_margin: float          # 1, the factor found
    vx_impact: float         # m/s, simulated horizontal head speed at impact with it
    iterations: int
    converged: bool
    history: list            # [(E_margin, vx_impact)], every simulation tried


def _stop_at_impact():
    """A ``simulate_sampled(stop=...)`` hook that ends the run on the row where theta
    crosses 0 upward after the start (the row :func:`rigs.verify.metrics.impact` interpolates
    to): the rows kept are the full run's, so the impact speed is the same bit for bit,
    and the run does not go on to ``t_end`` for nothing. A :class:`CrossingStop`, so the
    compiled run tests it inside its C loop (no row goes to Python until the run ends)."""
    return CrossingStop("theta", 0.0, 0.0)


def plan_energy_margin(pc, pm, setup, *, h=1e-3, rel_tol=2e-3, scan_step=0.05,
                       max_iter=30, start=1.0) -> PlanResult:
    """Find ``E_margin`` so the simulated impact speed is ``pc.v_x`` within ``rel_tol``.

    The impact speed is not monotonic in the margin (more energy can mean a different
    backswing, measured: at 20 m/s it rises through v_x near 1.33, falls back to 10 m/s at
    1.65 and rises again). So the planner scans from ``E_margin = 1`` in steps of
    ``scan_step`` (upward if the speed is short, downward if it is over, within the
    parameter's bounds) to the first bracket of v_x, the one needing the least change of
    the paper's target level, and refines it with Brent's method. Without a bracket it
    returns the closest margin seen with ``converged=False``.
    """
    from scipy.optimize import brentq

    spec = BY_NAME["E_margin"]
    target = pc.v_x
    hist = []
    seen = {}  # Brent's method starts on the scan's bracket ends: simulate each margin once

    def f(m):
        if m not in seen:
            seen[m] = impact_speed(pc._replace(mode=1.0, E_margin=m), pm, setup, h)
            hist.append((m, seen[m]))
        return seen[m]

    def done(m, v):
        return PlanResult(m, v, len(hist), True, hist)

    m0, v0 = start, f(start)
    if math.isfinite(v0) and abs(v0 / target - 1.0) < rel_tol:
        return done(m0, v0)
    sign = 1.0 if not math.isfinite(v0) or v0 < target else -1.0
    bracket = None
    k = 1
    while True:
        m1 = start + sign * k * scan_step
        if not spec.min <= m1 <= spec.max:
            break
        v1 = f(m1)
        if math.isfinite(v1) and abs(v1 / target - 1.0) < rel_tol:
            return done(m1, v1)
        if math.isfinite(v0) and math.isfinite(v1) and (v0 - target) * (v1 - target) < 0:
            bracket = (m0, m1)
            break
        m0, v0, k = m1, v1, k + 1
    if bracket is not None:
        class _Close(Exception):
            pass

        def g(m):
            v = f(m)
            if math.isfinite(v) and abs(v / target - 1.0) < rel_tol:
                raise _Close  # close enough: stop Brent's method here
            return (v if math.isfinite(v) else 0.0) - target
        try:  # every evaluation lands in hist; the closest one is returned below
            brentq(g, *bracket, xtol=1e-6, maxiter=max_iter)
        except (_Close, ValueError, RuntimeError):
            pass
    finite = [(m, v) for m, v in hist if math.isfinite(v)]
    best = min(finite, key=lambda mv: abs(mv[1] - target)) if finite else (start, math.nan)
    ok = math.isfinite(best[1]) and abs(best[1] / target - 1.0) < rel_tol
    return PlanResult(best[0], best[1], len(hist), ok, hist)


#: Finish levels [rad2/s2] :func:`plan_swing` tries, in order (the table default first).
FINISH_LADDER = (10.0, 15.0, 5.0, 20.0)

#: Post-impact energy gains K_ef [s/rad2] tried after the finish levels (at the first
#: level): a stiffer energy term brakes a heavy follow-through inside the shoulder's upper
#: limit (measured on the heavy club at 27 m/s: the shoulder's highest angle 362 deg at the
#: paper's 0.7604, 180 deg at 4), at the price of a coarser Fig. 10 tracking.
KEF_LADDER = (2.0, 4.0)

#: Issue 10 item 7 (the paper's Fig. 10): the mean |E - E_f*| / E_f* over the first 0.5 s
#: after impact (:func:`rigs.verify.metrics.energy_tracking`) a planned swing should keep.
FIG10_MAX = 0.05

#: Rounds of :func:`fit_finish_polynomial` :func:`prefer_fig10` makes at most: each round
#: fits ``a`` and ``c`` of (17) to the last passing run's follow-through and reruns. The
#: law does not change the follow-through much with E_f*'s shape there (the heavy club at
#: 27 m/s: one round 8.2 -> 3.2 %, the next within 0.01 %; 20 m/s: 1.4, 1.05, 0.94 %).
FIT_ROUNDS = 3


@dataclass(frozen=True)
class SwingPlan:
    """Outcome of :func:`plan_swing`: the one :class:`rigs.plan.plan.Plan` and the evidence
    it was chosen on (its knobs, runs, failed requirements and Fig. 10 tracking are the
    Plan's fields, not repeated here)."""

    plan: Plan             # the plan found (planned knobs in Plan.planned)
    verdicts: list         # rigs.verify.requirements.Verdict of the planned swing (sampled ref.)
    tried: list            # [(params, failed names)] per candidate, in order
    robustness: Robustness | None = None  # rigs.plan.robust: the plan on the corner robots
    note: str = ""         # the plan style's one line (stops: rigs.plan.stop_style.describe)


def _short_below(verdicts, pm) -> bool:
    """True when the shoulder passed below its lower limit (the backswing side)."""
    v = next(x for x in verdicts if x.name == "shoulder_range")
    return isinstance(v.value, tuple) and v.value[0] < v.limit[0]


#: Target-dynamics frequencies omega [rad/s] :func:`plan_swing` tries after the given one
#: when the backswing leaves the shoulder range: the backswing's amplitude is about
#: dtheta_impact / omega, so a faster oscillator reaches the same hitting speed from a
#: shorter backswing (measured on the light club at 27 m/s: the shoulder's lowest angle
#: -224 deg at the paper's 5.18, -235 at 6, -219 at 7, -117 at 8, where every requirement
#: holds). The order is the smallest change of the paper's gain first.
OMEGA_LADDER = (6.0, 7.0, 8.0, 9.0, 10.0)

#: The controlled backswing (fixes 7 and 8) :func:`plan_swing` tries when the paper's
#: backswing fails: ``(omega [rad/s], theta_back [rad])`` pairs, in order. With
#: ``pre_posture_first = 1`` the wrist follows its backswing posture target before the
#: target acceleration (the club cannot whip into the clockwise stop at the top) and
#: ``theta_back`` caps the backswing's energy target (its top, so the shoulder's range);
#: the downswing and the follow-through stay the paper's law. Measured on the heavy club at
#: 27 m/s: (8, 3.6) with K_ef = 4 meets every requirement (stop peak 0, shoulder
#: -162..185 deg), where the paper's backswing slams the stop at 420-1,270 N.m. The lower
#: tops last (tried only when the others fail): on the family they turn 3 of 160 swings
#: into passes (81.9 -> 83.8 %; a lower top leaves less energy for the speed).
BACKSWING_LADDER = ((8.0, 3.6), (7.0, 3.4), (6.0, 3.4), (9.0, 3.6),
                    (8.0, 3.2), (7.0, 3.0), (9.0, 3.2))

#: The energy-margin scan step of the controlled backswing (stage 2 of :func:`plan_swing`;
#: stage 1 keeps :func:`plan_energy_margin`'s 0.05): coarser, so a plan that finds no
#: bracket up to E_margin = 2.5 costs 15 runs instead of 30.
STAGE2_SCAN = 0.1

#: The paper's pumping ratio K_e E_i* / omega at its 27 m/s swing (0.04 * 330.6 / 5.18).
#: Below about 2 (K_e E* < 2 omega) the backswing's target dynamics (6) oscillate instead
#: of growing monotonically, and theta crosses 0 after the first half-cycle at a small
#: amplitude (a weak "impact"); so a faster omega or a lower speed needs a larger K_e. The
#: controlled backswing tries the table's K_e first, then K_e = ratio * omega / E_i*
#: (measured: a heavy-club robot with l2/l1 = 1.15 at 20 m/s and omega = 8 misses v_x by
#: 71 % at K_e = 0.04 and meets every requirement at 0.113).
PUMP_RATIO = 2.55


#: The controlled follow-through (fix 9, stage 3 of :func:`plan_swing`): ``(omega
#: [rad/s], theta_back [rad])`` pairs tried with ``pre_posture_first = 1`` and
#: ``post_posture_first = 1``, after stage 2 found nothing. ``omega = 0`` stands for the
#: given (the paper's) omega, ``theta_back = 0`` for no backswing top. First the
#: stage-2 tops (inside the shoulder range), then the uncapped backswings at the slower
#: oscillators, whose longer backswing gives the energy a heavy, long club needs where
#: the capped ones fall short of the speed (the shoulder range then fails: item 3 ranks
#: below item 1, :func:`_rank`).
FOLLOW_LADDER = ((8.0, 3.6), (7.0, 3.4), (0.0, 0.0), (6.0, 0.0), (7.0, 0.0))

#: The controlled release (fix 10) of stage 3: the wrist's PD to theta2 = 0 in the
#: downswing, met before the target acceleration (``pre_posture_first = 1`` covers the
#: whole of (6)). The gains are the finish posture's (K_post, D_post): a well-damped
#: wrist (zeta = 1 at 10 rad/s). Free, a light short club (l2/l1 = 0.76-0.84) swung from
#: the cock at -133 deg through the counter-clockwise stop (915 N.m) before impact.
RELEASE = {"K_rel": 100.0, "D_rel": 20.0}

#: The finish damping K_ef * dE_finish [1/s] of the table (0.7604 * 10): the linear
#: damping of the energy term at rest (docs/stability.md). Stage 3 raises K_ef to brake
#: the follow-through and lowers dE_finish so this product stays: with K_ef = 4 at
#: dE_finish = 10 an arm past theta_f returns overdamped (40 1/s against omega^2 = 27
#: 1/s2: ~1.5 s per e-fold) and does not settle by 4 s.
FINISH_DAMPING = 7.604


#: The continuous knobs :func:`robust_search` searches (issue 21 item 1): the target
#: oscillator's omega (the finish's stiffness: a club the model weighs wrong rests off
#: theta_f by about dg / omega^2) and the head-speed loop's downswing gain K_v (fix 11:
#: how hard the downswing closes on the impact speed). Measured on the light robot's
#: corners at 27 m/s: K_ef (with K_ef dE_finish kept) moved no corner margin, and
#: theta_top away from 2.4 rad lost speed on the club corners (docs/model.md).
ROBUST_KNOBS = ("omega", "K_v")

#: Bounds of the searched knobs [their units] (inside the table's ranges).
KNOB_BOUNDS = {"omega": (5.0, 10.0), "K_v": (0.02, 0.5)}

#: The coarse grid :func:`robust_search` evaluates before its Nelder-Mead polish (the
#: ladders' own values are added), and the polish's first simplex steps.
KNOB_GRID = {"omega": (6.0, 7.0, 8.0, 9.0), "K_v": (0.1, 0.2, 0.3)}
KNOB_STEP = {"omega": 0.5, "K_v": 0.05}

#: Evaluations of the Nelder-Mead polish at most (each: E_margin solved, one nominal run,
#: one run per corner robot; ~0.05 s on the compiled core for the light robot).
ROBUST_MAXFEV = 40

#: The score of a candidate failing a requirement on the model (minus one per failure):
#: below any worst-case corner margin, so the search leaves it.
NOMINAL_FAIL = -100.0


def matched_finish(K_ef: float) -> tuple[float, float]:
    """``(dE_finish, K_ef)`` with K_ef * dE_finish = :data:`FINISH_DAMPING`."""
    return FINISH_DAMPING / K_ef, K_ef


def pump_gain(pc, pm) -> float:
    """K_e [s/rad2] with the paper's pumping ratio :data:`PUMP_RATIO` at ``pc.omega`` and
    ``pc.v_x`` (E_i* of (10) for model ``pm``)."""
    L = pm.l1 + pm.l2
    return PUMP_RATIO * pc.omega / (0.5 * pc.v_x * pc.v_x / (L * L))


def _pre_impact_failures(data, pc, pm, spec) -> list:
    """Requirements failed by the swing up to impact (no finish setting can change them:
    the post-impact law does not act before impact): the speed, the shoulder range and the
    stop peak up to the impact sample, and no impact at all."""
    hit = impact(data)
    if hit is None:
        return ["speed"]
    pre = data[: hit[0] + 2]
    return [v.name for v in evaluate(pre, pc, pm, spec)
            if v.passed is False and v.name in ("speed", "shoulder_range", "stop_peak",
                                                "torque_limits", "slew")]


def judge(data, pc, pm, spec=DEFAULT_SPEC) -> list:
    """The planner's verdicts on a swing: :func:`rigs.verify.requirements.evaluate` (which judges
    the downswing smoothness of tau1 too, ``tau1_smoothness``, wherever it judges slew)."""
    return evaluate(data, pc, pm, spec)


#: The requirements of issue 10's item 1 with the slew limits of item 2: a plan that
#: fails one of them is not a usable swing, so :func:`_rank` puts them first.
ITEM1 = ("speed", "finish", "torque_limits", "slew", "stop_peak")


def _rank(bad):
    """Order of the candidates when none meets every requirement (smaller is better):
    first the number of failed item-1 requirements (speed, finish, torque limits, slew,
    stop peak), then the downswing smoothness of tau1, then the shoulder range (item 3),
    then any other (e.g. a funnel). So a swing that meets item 1 but leaves the shoulder
    range beats one inside the range that misses the speed."""
    return (sum(b in ITEM1 for b in bad), "tau1_smoothness" in bad,
            "shoulder_range" in bad, len(bad))


def _plan_backswing(pc, pm, setup, h, spec, finishes, t_end, scan_step=0.05):
    """One backswing (the pre-impact gains of ``pc``): plan ``E_margin`` once (the
    post-impact settings do not act before impact), then try each ``(dE_finish, K_ef)``
    of ``finishes`` in turn until one passes or a failure lies before impact. Returns
    ``(best, runs, tried)`` with ``best = (rank, params, verdicts, failed, data)``."""
    c0 = pc._replace(mode=1.0, dE_finish=finishes[0][0], K_ef=finishes[0][1])
    r = plan_energy_margin(c0, pm, setup, h=h, scan_step=scan_step)
    runs, tried, best = r.iterations, [], None
    keys = ("omega", "K_e", "theta_back", "pre_posture_first", "post_posture_first",
            "K_rel", "D_rel")
    for dE, kef in finishes:
        c = c0._replace(E_margin=r.E_margin, dE_finish=dE, K_ef=kef)
        d = sampled(c, pm, setup, h, t_end)
        runs += 1
        v = judge(d, c, pm, spec)
        bad = failures(v)
        params = dict(E_margin=r.E_margin, dE_finish=dE, K_ef=kef,
                      **{k: getattr(c, k) for k in keys})
        tried.append((params, bad))
        if best is None or _rank(bad) < best[0]:
            best = (_rank(bad), params, v, bad, d)
        if not bad:
            break
        pre = set(_pre_impact_failures(d, c, pm, spec))
        if pre - {"shoulder_range"} or set(bad) <= pre:
            break  # an item-1 failure before impact, or nothing after impact to mend: no
            #        finish setting changes the verdicts (the shoulder range alone does
            #        not stop the search: item 1's finish may still be met)
    return best, runs, tried


def _styled(free_plan):
    """The ``style`` argument of :func:`plan_swing` (issue 21 item 8, docs/stop-style.md):
    ``"free"`` (default) is the plan of the function itself; ``"stops"`` is that free plan,
    then :func:`rigs.plan.stop_style.plan_stops` from its knobs (``E_margin`` by
    :func:`plan_energy_margin`), judged on the corners of ``uncertainty`` like the free
    plan (:func:`_make_robust`, no search); ``SwingPlan.note`` says how it uses the stops."""
    @functools.wraps(free_plan)
    def plan(pc, pm, setup, *, style="free", **kw):
        if style == "free":
            return free_plan(pc, pm, setup, **kw)
        if style != "stops":
            raise ValueError(f"plan style {style!r}: choose 'free' or 'stops'")
        t0 = time.perf_counter()
        a = inspect.signature(free_plan).bind(pc, pm, setup, **kw)
        a.apply_defaults()
        k = {n: a.arguments[n] for n in ("h", "spec", "t_end")}
        free = free_plan(pc, pm, setup, **kw)
        s = plan_stops(free.plan.overrides(), pc, pm, setup, solve_margin=plan_energy_margin,
                       **k)
        r = _make_robust(s.params, pc, pm, setup, s.data, a.arguments["uncertainty"], **k,
                         search=())
        rob, n = (None, 0) if r is None else (r.robustness, r.runs)
        found = stop_plan_of(s, pc, runs=free.plan.runs + s.runs + n,
                             seconds=time.perf_counter() - t0, **_robust_outcome(rob))
        return SwingPlan(found, s.verdicts, free.tried + s.tried, rob, describe(s))
    return plan


@_styled
def plan_swing(pc, pm, setup, *, h=1e-3, spec: SwingSpec = DEFAULT_SPEC,
               ladder=FINISH_LADDER, omegas=OMEGA_LADDER, kefs=KEF_LADDER,
               backswings=BACKSWING_LADDER, follows=FOLLOW_LADDER, pump=True,
               t_end=None, fig10=FIG10_MAX, fit_polynomial=True,
               uncertainty=DEFAULT_UNCERTAINTY, search=ROBUST_KNOBS, timing=None) -> SwingPlan:
    """Plan the swing's parameters for plant model ``pm``: ``E_margin``, the finish
    (``dE_finish``, ``K_ef``) and the backswing (``omega``; if that fails, the controlled
    backswing ``pre_posture_first = 1`` with its top ``theta_back`` and the pumping gain
    ``K_e``).

    Stage 1, the paper's backswing: at ``pc.omega`` and then (while the backswing leaves
    the shoulder range below) at each ``omega`` of ``omegas`` above it
    (:data:`OMEGA_LADDER`; ``()``: keep the given omega; the ladder stops where the
    backswing already slams a stop before impact), plan ``E_margin``
    (:func:`plan_energy_margin`) and try the finish settings: each ``dE_finish`` of
    ``ladder`` at ``pc.K_ef``, then each ``K_ef`` of ``kefs`` at the first level. Stage 2,
    if no candidate passed: the same for each ``(omega, theta_back)`` of ``backswings``
    (:data:`BACKSWING_LADDER`; ``()``: no stage 2) with ``pre_posture_first = 1``, first
    at ``pc.K_e``, then (``pump``) at :func:`pump_gain` (the paper's pumping ratio at that
    omega and speed) when it differs from ``pc.K_e`` by more than 20 %. Stage 3, if still
    none passed: each ``(omega, theta_back)`` of ``follows`` (:data:`FOLLOW_LADDER`;
    omega 0: ``pc.omega``; ``()``: no stage 3) with ``pre_posture_first = 1``,
    ``post_posture_first = 1`` and the controlled release :data:`RELEASE`, the finishes
    :func:`matched_finish` of ``kefs`` (stiffest first) and then the table's; while the
    best candidate still fails an item-1 requirement, the same without the release.
    Every candidate runs on the sampled reference to ``t_end`` (default ``spec.settle_by``
    + 0.5 s, so "staying settled" is seen) and is judged by :func:`judge`
    (:func:`rigs.verify.requirements.evaluate` plus the downswing smoothness of tau1). Returns the
    first candidate meeting every requirement, the shoulder range included; else the best
    by :func:`_rank` (fewest item-1 failures, then the smoothness of tau1, then the
    shoulder range; earliest first). A plan meeting every requirement with a Fig. 10
    tracking above ``fig10`` (:data:`FIG10_MAX`; None: keep it) goes through
    :func:`prefer_fig10` (the wrist's posture first after impact only if ``kefs``,
    ``ladder`` and ``follows`` may change; the fitted finish polynomial ``a``, ``c`` only
    if ``fit_polynomial``).
    Then, unless ``uncertainty`` is empty, :func:`_make_robust` (issue 21 item 1).
    Returns a :class:`SwingPlan`: the :class:`rigs.plan.plan.Plan` (``pc`` with the planned
    knobs; its ``fig10`` is the plan's tracking, ``vx_planned`` the simulated speed at
    impact) and the verdicts. ``pc`` gives every other parameter, ``timing`` the loop's.
    """
    t0, (setup, spec) = time.perf_counter(), timed(setup, spec, timing, pm)  # issue 21 item 4
    t_end = spec.settle_by + 0.5 if t_end is None else t_end
    finishes = [(dE, pc.K_ef) for dE in ladder] + [(ladder[0], k) for k in kefs
                                                    if k != pc.K_ef]
    tried, runs, best = [], 0, None

    def attempt(c, fin, scan_step=0.05):
        nonlocal runs, best
        cand, n, t = _plan_backswing(c, pm, setup, h, spec, fin, t_end, scan_step)
        runs += n
        tried.extend(t)
        if best is None or cand[0] < best[0]:
            best = cand
        return cand

    seen = set()

    def stage(pairs, fin, extra):
        """The controlled stages: each ``(omega, theta_back)`` of ``pairs`` with
        ``pre_posture_first = 1`` and ``extra``, at the table's K_e, then the pumping
        gain, until a candidate passes."""
        for w, tb in pairs:
            w = w if omegas and w > 0.0 else pc.omega
            c = pc._replace(omega=w, theta_back=tb, pre_posture_first=1.0, **extra)
            for ke in (pc.K_e, pump_gain(c, pm)) if pump else (pc.K_e,):
                key = (c.omega, tb, round(ke, 6), tuple(sorted(extra.items())))
                if key in seen or (ke != pc.K_e and abs(ke - pc.K_e) < 0.2 * pc.K_e):
                    continue
                seen.add(key)
                cand = attempt(c._replace(K_e=ke), fin, STAGE2_SCAN)
                if not cand[3]:
                    return

    for w in (pc.omega, *[w for w in omegas if w > pc.omega]):
        c = pc._replace(omega=w)
        _, _, v, bad, d = attempt(c, finishes)
        if not bad or "shoulder_range" not in bad or not _short_below(v, pm):
            break
        if "stop_peak" in _pre_impact_failures(d, c, pm, spec):
            break  # the paper's backswing whips the club into a stop: a faster omega whips
            #        harder (heavy club at 27 m/s: 421 N.m at omega = 6, 1,092 at 9)
    if best[3] and backswings:
        # the controlled backswing: the stiffest finish first (the heavy robots it is for
        # need it: the named heavy club's follow-through stays inside 210 deg only at
        # K_ef = 4), down to the paper's gain, then the other finish levels
        fin2 = [(ladder[0], k) for k in (*kefs[::-1], pc.K_ef)] + finishes[1:len(ladder)]
        stage(backswings, fin2, {})
    if best[3] and follows:
        # the controlled follow-through: the wrist's posture first after impact too, the
        # stiff finishes with their dE_finish matched (K_ef dE_finish kept), then the table's
        fin3 = ([matched_finish(k) for k in kefs[::-1]] + [(ladder[0], pc.K_ef)]
                if len(ladder) > 1 else [(ladder[0], k) for k in (*kefs[::-1], pc.K_ef)])
        stage(follows, fin3, {"post_posture_first": 1.0, **RELEASE})
        if best[3] and set(best[3]) & set(ITEM1):
            # without the controlled release: the wrist free in the downswing, as in the
            # paper (tried only while item 1 still fails)
            stage(follows, fin3, {"post_posture_first": 1.0})
    _, params, v, bad, d = best
    fig = energy_tracking(d)
    if not bad and fig10 is not None:
        # issue 10 item 7: among the plans meeting every requirement, one that tracks E_f*
        p2, v2, fig, n = prefer_fig10(
            params, pc, pm, setup, d, h=h, spec=spec, t_end=t_end,
            finishes=bool(kefs) and len(ladder) > 1 and bool(follows),
            limit=fig10, fit=fit_polynomial)
        runs += n
        if v2 is not None:
            params, v = p2, v2
            tried.append((params, []))
    r = _make_robust(params, pc, pm, setup, d, uncertainty, h, spec, t_end, search)
    rob, runs = (None, runs) if r is None else (r.robustness, runs + r.runs)
    if r is not None and r.params is not params:
        params, v, bad, fig = r.params, r.verdicts, failures(r.verdicts), r.fig10
        tried.append((params, bad))
    speed = next(x for x in v if x.name == "speed")
    vx = pc.v_x * (1.0 + speed.value / 100.0) if speed.value == speed.value else speed.value
    found = Plan.of(pc._replace(**params), planned=tuple(params), vx_planned=vx, runs=runs,
                    converged=bool(speed.passed), failed=tuple(bad), fig10=fig,
                    seconds=time.perf_counter() - t0, **_robust_outcome(rob))
    return SwingPlan(found, v, tried, rob)


@dataclass(frozen=True)
class RobustResult:
    """Outcome of :func:`robust_search`: the chosen ``params`` (the ladders' dict itself
    when it stays), its nominal ``verdicts`` and sampled ``data``, its ``robustness`` on
    the corners, the sampled ``runs`` used and the candidates ``evaluated``."""

    params: dict
    verdicts: list
    data: object
    robustness: Robustness
    runs: int
    evaluated: int

    @property
    def fig10(self) -> float:
        """The chosen plan's Fig. 10 tracking (:func:`rigs.verify.metrics.energy_tracking`)."""
        return energy_tracking(self.data)


def robust_search(params, pc, pm, setup, corners, data, *, h=1e-3, spec=DEFAULT_SPEC,
                  t_end=None, knobs=ROBUST_KNOBS, maxfev=ROBUST_MAXFEV) -> RobustResult:
    """The plan with the best worst-case corner margin (issue 21 item 1), starting from
    the ladders' plan ``params`` (its sampled run ``data`` on the model ``pm``).

    A candidate is ``params`` with the continuous ``knobs`` (:data:`ROBUST_KNOBS`, within
    :data:`KNOB_BOUNDS`) moved and ``E_margin`` solved again for them
    (:func:`plan_energy_margin`). Its score is :attr:`rigs.plan.robust.Robustness.score`
    (a robust plan's smallest normalised margin over ``corners`` and
    :data:`rigs.plan.robust.ROBUST_MARGINS`, else minus its total shortfall) when it meets
    every requirement on the model (:func:`judge`), else
    :data:`NOMINAL_FAIL` minus its failures (no corner runs). The search: the ladders'
    plan, then the grid :data:`KNOB_GRID` (with the ladders' values), then a bounded
    Nelder-Mead (scipy.optimize.minimize, at most ``maxfev`` evaluations) from the best so
    far, maximising the score. Every evaluation is memoised on the knobs rounded to 1e-4,
    so the search is deterministic; the best score wins, the earliest on a tie (the
    ladders' plan first). ``knobs = ()`` judges the ladders' plan only; ``K_v`` is not
    searched with the head-speed loop off (``speed_loop = 0``)."""
    from itertools import product

    import numpy as np

    t_end = spec.settle_by + 0.5 if t_end is None else t_end
    base = pc._replace(mode=1.0, **params)
    knobs = tuple(k for k in knobs if not (k == "K_v" and base.speed_loop < 0.5))
    v0 = judge(data, base, pm, spec)
    rob0 = judge_corners(base, pm, setup, corners, h=h, spec=spec, t_end=t_end)
    bad0 = failures(v0)
    runs = rob0.runs
    best = [NOMINAL_FAIL - len(bad0) if bad0 else max(rob0.score, NOMINAL_FAIL + 1.0),
            params, v0, data, rob0]
    if not knobs:
        return RobustResult(params, v0, data, rob0, runs, 1)
    lo = np.array([KNOB_BOUNDS[k][0] for k in knobs])
    hi = np.array([KNOB_BOUNDS[k][1] for k in knobs])
    seen = {}

    def cost(x):
        nonlocal runs
        x = np.clip(np.asarray(x, dtype=float), lo, hi)
        key = tuple(round(float(v), 4) for v in x)
        if key in seen:
            return seen[key]
        vals = dict(zip(knobs, key))
        c, d, n = solved_run(base._replace(**vals), pm, setup, plan_energy_margin, h, t_end)
        runs += n
        v = judge(d, c, pm, spec)
        bad = failures(v)
        rob = None
        if bad:
            score = NOMINAL_FAIL - len(bad)
        else:
            rob = judge_corners(c, pm, setup, corners, h=h, spec=spec, t_end=t_end)
            runs += rob.runs
            score = max(rob.score, NOMINAL_FAIL + 1.0)  # finite: no impact is -inf
        if rob is not None and score > best[0] + 1e-9:
            best[:] = [score, {**params, **vals, "E_margin": c.E_margin}, v, d, rob]
        seen[key] = -score
        return -score

    grid = [sorted({getattr(base, k), *KNOB_GRID[k]}) for k in knobs]
    start = np.array([getattr(base, k) for k in knobs])
    cost(start)
    for x in product(*grid):
        cost(x)
    x0 = np.clip(np.array([best[1].get(k, getattr(base, k)) for k in knobs]), lo, hi)
    polish(cost, x0, lo, hi, [KNOB_STEP[k] for k in knobs], maxfev=maxfev, tol=1e-3)
    _, p, v, d, rob = best
    return RobustResult(p, v, d, rob, runs, len(seen) + 1)


def _make_robust(params, pc, pm, setup, data, uncertainty, h, spec, t_end, search):
    """The robust selection of :func:`plan_swing` (None without an uncertainty set): the
    ladders' plan ``params`` (its run ``data``) and the plans of :func:`robust_search` over
    the knobs ``search`` (:data:`ROBUST_KNOBS`; ``()``: the ladders' plan only judged) on
    the corner robots of ``uncertainty`` (:func:`rigs.plan.robust.corner_robots`); the
    best worst case among those meeting every requirement on the model wins."""
    if not uncertainty:
        return None
    return robust_search(params, pc, pm, setup, corner_robots(pm, uncertainty), data, h=h,
                         spec=spec, t_end=t_end, knobs=search)


def _robust_outcome(rob) -> dict:
    """The :class:`rigs.plan.plan.Plan` outcome fields of a :class:`Robustness` (None: the
    plan was not judged on corners, the fields keep their defaults)."""
    return {} if rob is None else dict(robust=rob.robust, corner_failures=rob.failures,
                                       robust_margin=rob.worst)


def fit_finish_polynomial(data, c, pm, window=0.5):
    """``(a, c)`` of the finish polynomial (17) fitted to the follow-through of ``data``
    (a run with controller parameters ``c``, planned mode), or None without enough samples
    or outside the parameters' ranges.

    With E_post and the finish level E_fin of :func:`fmu_src.model.control.polynomial` kept and
    b derived from them (:func:`fmu_src.model.control.derive_b`: E_f*(theta_f) = E_fin), E_f*
    of :func:`fmu_src.model.control.target_energy_post` is affine in (a, c) below theta_f, so
    its values at (a, c) = (0, 0), (1, 0) and (0, 1) give the columns of a linear least
    squares problem (no second copy of (17) here): the relative error |E - E_f*| / E over
    the samples of the first ``window`` [s] after impact with 0 <= theta < theta_f (where
    the polynomial acts; the metric of :func:`rigs.verify.metrics.energy_tracking`) is
    minimised. The polynomial is the paper's smoothing of the target between the impact
    energy and the finish; the paper chose a = 0, c = 1.7611 for its robot, and a robot
    whose follow-through the saturated motors shape (the released wrist, the braking that
    keeps the shoulder in range) is given the shape it can follow.
    """
    import numpy as np

    from fmu_src.model.control import polynomial, target_energy_post

    hit = impact(data)
    if hit is None:
        return None
    k, w = hit
    t = data["time"]
    t_i = t[k] + w * (t[k + 1] - t[k])
    th, E = data["theta"], data["E"]
    sel = (t >= t_i) & (t <= t_i + window) & (th >= 0.0) & (th < c.theta_f) & (E > 0.0)
    if np.count_nonzero(sel) < 3:
        return None
    th, E = th[sel], E[sel]

    def e_star(a, cc):
        poly = polynomial(c._replace(a=a, c=cc, abc_given=0.0), pm)
        return np.array([target_energy_post(float(x), poly, c.theta_f)[0] for x in th])

    e0 = e_star(0.0, 0.0)
    A = np.stack((e_star(1.0, 0.0) - e0, e_star(0.0, 1.0) - e0), axis=1) / E[:, None]
    (a, cc), *_ = np.linalg.lstsq(A, (E - e0) / E, rcond=None)
    a, cc = float(a), float(cc)
    ok = all(math.isfinite(v) and BY_NAME[n].min <= v <= BY_NAME[n].max
             for n, v in (("a", a), ("c", cc)))
    return (a, cc) if ok else None


def prefer_fig10(plan_params, pc, pm, setup, data, *, h=1e-3, spec=DEFAULT_SPEC,
                 t_end=None, finishes=True, limit=FIG10_MAX, fit=True):
    """Among plans that meet every requirement, one whose Fig. 10 tracking (issue 10
    item 7, :func:`rigs.verify.metrics.energy_tracking`) is at most ``limit``.

    ``plan_params`` met every requirement with the sampled run ``data``. If its tracking
    is above ``limit``: first, on the same backswing (no re-plan of E_margin), the wrist's
    posture first after impact (fix 9) with the finishes :func:`matched_finish` of
    K_ef = 4 and 2 (``finishes``); then, while still above (``fit``), the finish
    polynomial's ``a`` and ``c`` fitted to the best passing run's follow-through
    (:func:`fit_finish_polynomial`, b derived; up to :data:`FIT_ROUNDS` rounds, each fitted
    to the run before). A candidate counts only
    if it meets every requirement; the first at or below ``limit`` ends the search, else
    the lowest tracking wins. Returns ``(params, verdicts, fig10, runs)``; ``verdicts`` is
    None when the given plan stays (the caller has them).

    Why it works (measured, docs/model.md): right after impact the saturated motors cannot
    take the arm's kinetic energy out while the wrist ends its release, so E rises above
    E_f*, then the braking that keeps the follow-through in the shoulder range takes it
    below; holding the wrist posture first shortens that, and the fitted polynomial gives
    E_f* the shape of the follow-through the motors can make (the heavy club at 27 m/s,
    against the posture-first plan: mean |E - E_f*| 36 -> 12.4 rad2/s2, 8.2 -> 3.2 %).
    (A faster omega was tried too: at omega = 12 the heavy club gave 4.5 %, but by
    raising E_f*'s finish level omega^2 theta_f^2 / 2 while the absolute error stayed
    about the same, with the shoulder at 206.5 deg of 210; the fit gives 3.2 % at the
    plan's omega with 29 deg to spare.)
    """
    t_end = spec.settle_by + 0.5 if t_end is None else t_end
    best = (energy_tracking(data), dict(plan_params), None, data)
    runs = 0
    if not best[0] > limit:
        return best[1], None, best[0], 0
    base = pc._replace(mode=1.0, **plan_params)

    def consider(c, params, d):
        nonlocal best
        v = judge(d, c, pm, spec)
        if failures(v):
            return False
        f = energy_tracking(d)
        if f < best[0]:
            best = (f, params, v, d)
        return best[0] <= limit

    if finishes and base.post_posture_first < 0.5:
        for dE, kef in (matched_finish(4.0), matched_finish(2.0)):
            c = base._replace(post_posture_first=1.0, dE_finish=dE, K_ef=kef)
            runs += 1
            p = {**plan_params, "post_posture_first": 1.0, "dE_finish": dE, "K_ef": kef}
            if consider(c, p, sampled(c, pm, setup, h, t_end)):
                return best[1], best[2], best[0], runs
    if fit and base.abc_given < 0.5:
        last = best[3]
        for _ in range(FIT_ROUNDS):
            p0 = best[1]
            c = base._replace(**p0)
            ac = fit_finish_polynomial(last, c, pm)
            if ac is None:
                break
            p = {**p0, "a": ac[0], "c": ac[1]}
            c = c._replace(a=ac[0], c=ac[1])
            runs += 1
            last = sampled(c, pm, setup, h, t_end)
            if consider(c, p, last):
                return best[1], best[2], best[0], runs
            if best[1] is not p:  # no better passing plan: the next fit would repeat it
                break
    return best[1], best[2], best[0], runs


def speed_frontier(pc, pm, setup, *, h=1e-3, spec: SwingSpec = DEFAULT_SPEC, lo=15.0,
                   hi=30.0, scan=1.0, tol=0.25, ladder=FINISH_LADDER):
    """Highest v_x [m/s] in [lo, hi] whose :func:`plan_swing` meets every requirement,
    shoulder range included (issue 10 item 3).

    Scans v_x from ``lo`` to ``hi`` in steps of ``scan`` (feasibility need not be
    monotonic: a speed that fails may lie between two that pass), then bisects between
    the highest passing speed and the next scanned one to ``tol``. Returns
    ``(v_x, plan, scanned)`` with ``scanned = [(v_x, SwingPlan)]`` sorted by v_x (the
    failed names are ``SwingPlan.plan.failed``); ``v_x`` is nan (and ``plan`` the one at
    ``lo``) when no scanned speed passes.
    """
    def run(v):
        return plan_swing(pc._replace(v_x=v), pm, setup, h=h, spec=spec, ladder=ladder)

    n = int(math.floor((hi - lo) / scan + 1e-9))
    speeds = [lo + k * scan for k in range(n + 1)]
    scanned, best, k_best, first = [], None, None, None
    for k, v in enumerate(speeds):
        p = run(v)
        first = first or p
        scanned.append((v, p))
        if p.plan.passed:
            best, k_best = p, k
    if best is None:
        return math.nan, first, scanned
    if k_best == len(speeds) - 1:
        return speeds[-1], best, scanned  # already in order
    a, b = speeds[k_best], speeds[k_best + 1]
    while b - a > tol:
        m = 0.5 * (a + b)
        p = run(m)
        scanned.append((m, p))
        if p.plan.passed:
            a, best = m, p
        else:
            b = m
    return a, best, sorted(scanned, key=lambda vp: vp[0])
