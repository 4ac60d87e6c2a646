"""Run-to-run learning of the plan's knobs from measured swings (issue 21 item 3).

The controller's model stays as wrong as it is; what changes from swing to swing are the
plan's knobs (:data:`KNOBS`: ``E_margin``, ``omega``, the finish ``dE_finish`` and
``K_ef``, the backswing's style) handed to the same law. :func:`learn` is a pure
function of a planned :class:`Scenario` and a *swing runner* (``swing(sc) -> results
array or None``, any rig: the FMUs, a vendor plant, the HIL link, or the sampled
reference in the tests):

1. swing the plant with the current knobs (the first swing: the plan made on the model);
2. identify the plant's dynamics from the measured swings only (:func:`identify`: eq. (1)
   is linear in seven base parameters, fitted by least squares to the recorded joint
   angles, speeds and applied torques, every swing so far pooled);
3. if the *surrogate* (the sampled reference: the controller with its unchanged, wrong
   model driving the identified plant) reproduces the last swing's measured v_x within
   :data:`TRUST_REL`, search the knobs on it (:func:`search_knobs`: an ``E_margin`` scan
   and Brent's method to the requested v_x at the plan's ``omega`` first, then other
   finish settings, frequencies and the free backswing, judged by every requirement),
   aiming at the requested v_x minus the surrogate's miss on the last swing (a secant
   correction for what the identification misses); else (a plant the identification
   cannot explain, e.g. a HIL link's delay and jitter) take a Newton step on E_margin
   from the measured v_x (:func:`newton_step`: the slope of the last two measured swings,
   or the model's);
4. swing again, until a swing meets every requirement, or meets the target (speed within
   0.5 %, finish within 0.05 rad) with no better knobs on the surrogate, or
   ``iterations`` swings ran.

The speed's sensitivity to ``E_margin`` is steep and not monotonic on a mismatched plant
(m2 x1.3: 2.6-27.4 m/s over E_margin 1.05-1.25), so a secant on the measured v_x alone
does not converge in five swings; the identified surrogate does, and the correction by
its miss keeps the last word with the measurement. Every step is deterministic (no
random numbers, fixed scans). The arm's geometry (l1, l2), the arm's mass and centre of
mass (m1, lc1), the stops and the dry friction are taken from the model; the club's mass,
centre of mass and inertia, the arm's inertia and both viscous frictions are identified.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from fmu_src.model.params import BY_NAME, ParameterError, make_params
from rigs.plan.plan import Plan
from rigs.plan.reference import CrossingStop, SimulationError, simulate_sampled
from rigs.verify.metrics import impact, settle_time
from rigs.verify.requirements import evaluate, failures

#: The knobs the learning changes, in the order learning.csv lists them: the energy
#: margin, the target frequency, the finish, and the backswing's style (the controlled
#: backswing's top and posture switches, the controlled release; :mod:`rigs.plan.planner`).
KNOBS = ("E_margin", "omega", "dE_finish", "K_ef", "theta_back", "pre_posture_first",
         "post_posture_first", "K_rel", "D_rel")

#: The paper's free backswing and release (the planner's stage 1), tried by the surrogate
#: search when the plan uses the controlled ones and they cannot reach the speed.
FREE_BACKSWING = dict(theta_back=0.0, pre_posture_first=0.0, post_posture_first=0.0,
                      K_rel=0.0, D_rel=0.0)

#: Target frequencies [rad/s] the surrogate search tries after the plan's own (closest
#: first): the planner's ladder and the paper's 5.18.
OMEGAS = (5.18, 6.0, 7.0, 8.0, 9.0, 10.0)

#: Finish settings ``(dE_finish [rad2/s2], K_ef [s/rad2])`` tried after the plan's when the
#: surrogate's finish fails (the planner's finish ladder and its stiffer gains).
FINISHES = ((15.0, None), (5.0, None), (20.0, None), (None, 2.0), (None, 4.0))

#: The E_margin scan of the surrogate search: step and range (the parameter's bounds).
SCAN_STEP = 0.02

#: Speed tolerance [1] the surrogate search refines to (well inside the 0.5 % requirement).
REFINE_REL = 5e-4

#: The surrogate is trusted when it reproduces the last swing's measured v_x within this
#: share of the requested v_x; else the learning takes a Newton step on the measurement.
TRUST_REL = 0.02

#: Largest change of E_margin [1] one Newton step on the measured v_x makes.
NEWTON_MAX_STEP = 0.05


@dataclass(frozen=True)
class Iteration:
    """One swing of the learning: the knobs it ran with and what was measured."""

    index: int             # 1, 2, ... (the first swing runs the plan made on the model)
    knobs: dict            # KNOBS -> value
    vx: float              # m/s, measured horizontal head speed at impact (nan: none)
    speed_err: float       # %, vx / v_x requested - 1
    finish_err: float      # rad, theta at the end - theta_f
    t_settled: float       # s, settled on the finish from (nan: never)
    verdicts: tuple        # rigs.verify.requirements.Verdict of the swing
    predicted_vx: float = math.nan  # m/s, the surrogate's v_x for these knobs (nan: plan)
    identified: dict = field(default_factory=dict)  # plant parameters identified before it

    @property
    def failed(self) -> list:
        return failures(self.verdicts)

    @property
    def passed(self) -> bool:
        return not self.failed

    @property
    def margins(self) -> dict:
        """Every requirement's margin, in its own unit (``verdict.unit``)."""
        return {v.name: v.margin for v in self.verdicts}

    def target_met(self, speed_rel: float = 5e-3, finish_tol: float = 0.05) -> bool:
        """Issue 21's learning target: |speed error| <= 0.5 % and the finish within
        ``finish_tol`` rad at the end."""
        return (math.isfinite(self.speed_err) and abs(self.speed_err) <= 100 * speed_rel
                and abs(self.finish_err) <= finish_tol)


# -- identification ----------------------------------------------------------------------
#: The base parameters of eq. (1) :func:`identify` fits (names for its log line).
BASE = ("J1", "m2l1lc2", "J2", "g1", "m2lc2", "d1", "d2")


def eq1_regressors(data, h_default):
    """The least-squares rows of eq. (1) over each step [t_k, t_k+1] of one swing: the
    torque the plant held over the step, the mean acceleration (the speed change over h)
    and the state at the step's middle; steps with a joint-stop torque left out (the stop
    law is the model's, not fitted). Returns ``(A1, b1, A2, b2)``."""
    t = data["time"]
    dt = np.diff(t)
    th1 = 0.5 * (data["theta1"][1:] + data["theta1"][:-1])
    th2 = 0.5 * (data["theta2"][1:] + data["theta2"][:-1])
    w1 = 0.5 * (data["dtheta1"][1:] + data["dtheta1"][:-1])
    w2 = 0.5 * (data["dtheta2"][1:] + data["dtheta2"][:-1])
    ok = (dt > 0.5 * h_default) & (data["tau_st"][1:] == 0.0) & (data["tau_st"][:-1] == 0.0)
    dt = np.where(ok, dt, 1.0)
    a1 = np.diff(data["dtheta1"]) / dt
    a2 = np.diff(data["dtheta2"]) / dt
    c2, s2, g = np.cos(th2), np.sin(th2), 9.81
    z = np.zeros_like(a1)
    A1 = np.column_stack([a1, 2 * c2 * a1 + c2 * a2 - s2 * (2 * w1 * w2 + w2 * w2), a2,
                          g * np.sin(th1), g * np.sin(th1 + th2), w1, z])
    A2 = np.column_stack([z, c2 * a1 + s2 * w1 * w1, a1 + a2, z, g * np.sin(th1 + th2), z,
                          w2])
    sel = ok & np.all(np.isfinite(A1), axis=1) & np.all(np.isfinite(A2), axis=1)
    return A1[sel], data["tau1"][:-1][sel], A2[sel], data["tau2"][:-1][sel]


def identify(swings, model, h=1e-3):
    """The plant parameters (a :class:`fmu_src.model.params.PlantParams`) identified from the
    measured ``swings`` (results arrays) by least squares on eq. (1), linear in the base
    parameters :data:`BASE`; ``model`` gives everything not identified (the geometry, the
    arm's mass and centre of mass, the stops, the limits) and the fallback of a parameter
    whose estimate leaves its range. Rows are scaled by the motors' limits."""
    rows = [eq1_regressors(d, h) for d in swings if len(d) > 10]
    if not rows:
        return model
    s1, s2 = max(model.tau1_max, 1e-9), max(model.tau2_max, 1e-9)
    A = np.vstack([r[0] / s1 for r in rows] + [r[2] / s2 for r in rows])
    b = np.concatenate([r[1] / s1 for r in rows] + [r[3] / s2 for r in rows])
    if len(b) < 2 * len(BASE):
        return model
    theta, *_ = np.linalg.lstsq(A, b, rcond=None)
    j1, m2l1lc2, j2, g1, m2lc2, d1, d2 = (float(x) for x in theta)
    p = model
    m2 = (g1 - p.m1 * p.lc1) / p.l1
    lc2 = 0.5 * (m2l1lc2 / p.l1 + m2lc2) / m2 if m2 > 0 else math.nan
    I2 = j2 - m2 * lc2 * lc2
    I1 = j1 - p.m1 * p.lc1 * p.lc1 - j2 - m2 * (p.l1 * p.l1)
    est = dict(m2=m2, lc2=lc2, I2=I2, I1=I1, d1=d1, d2=d2)
    kept = {}
    for name, v in est.items():
        row = BY_NAME[name] if name in BY_NAME else None
        try:
            kept[name] = row.check(v) if row is not None else v
        except ParameterError:
            kept[name] = getattr(model, name)  # out of range: keep the model's
    try:
        return make_params(type(model), **{**model._asdict(), **kept})
    except ParameterError:
        return model


# -- the surrogate and its search ----------------------------------------------------------
def _run(pc, sc, plant, t_end=None, stop=None):
    try:
        return simulate_sampled(pc, sc.model, sc.setup, h=sc.h,
                                t_end=sc.t_end if t_end is None else t_end, plant=plant,
                                stop=stop)
    except SimulationError as e:
        return e.partial


def impact_vx(data) -> float:
    """Horizontal club-head speed at impact [m/s] of a results array (nan: no impact)."""
    hit = impact(data)
    if hit is None:
        return math.nan
    k, w = hit
    v = data["v_head_x"]
    return float(v[k] + w * (v[k + 1] - v[k]))


def _vx(pc, sc, plant) -> float:
    return impact_vx(_run(pc, sc, plant, t_end=min(sc.t_end, 3.0),
                          stop=CrossingStop("theta", 0.0, 0.0)))


def _brackets(pc, sc, plant, target):
    """The E_margin scan at ``pc``'s other knobs: every bracket ``(lo, hi, slope)`` of the
    surrogate's v_x crossing ``target`` (slope: |dv/dE_margin| [m/s]); without one, the
    scan's closest margin as a bracket of no width and infinite slope (ranked last)."""
    row = BY_NAME["E_margin"]
    grid = np.arange(row.min, row.max + 1e-9, SCAN_STEP)
    vs = [_vx(pc._replace(E_margin=float(m)), sc, plant) for m in grid]
    out = []
    for (m0, v0), (m1, v1) in zip(zip(grid, vs), zip(grid[1:], vs[1:])):
        if math.isfinite(v0) and math.isfinite(v1) and (v0 - target) * (v1 - target) <= 0:
            if v0 != v1:
                out.append((float(m0), float(m1), abs(v1 - v0) / SCAN_STEP))
    finite = [(abs(v - target), float(m)) for m, v in zip(grid, vs) if math.isfinite(v)]
    if not out and finite:
        m = min(finite)[1]
        out.append((m, m, math.inf))
    return out


def _refine(pc, sc, plant, target, lo, hi) -> float:
    """E_margin in ``[lo, hi]`` where the surrogate's v_x meets ``target`` (Brent)."""
    from scipy.optimize import brentq

    def f(m):
        v = _vx(pc._replace(E_margin=m), sc, plant)
        return (v if math.isfinite(v) else 0.0) - target
    try:
        return float(brentq(f, lo, hi, xtol=1e-6, rtol=REFINE_REL * 1e-2, maxiter=40))
    except (ValueError, RuntimeError):
        return 0.5 * (lo + hi)


def _rank(verdicts):
    """Smaller is better: the learning target (speed, finish) first, then every failure."""
    bad = failures(verdicts)
    return (("speed" in bad) + ("finish" in bad), len(bad))


def _candidates(sc):
    """Knob settings to scan, in order: the plan's, its finish ladder, the other target
    frequencies, the free backswing (for a plan with the controlled one), then every other
    frequency with every finish of the ladder."""
    pc = sc.pc
    omegas = () if "omega" in sc.given else sorted(
        (w for w in OMEGAS if w != pc.omega), key=lambda w: abs(w - pc.omega))
    yield pc
    fins = () if {"dE_finish", "K_ef"} & set(sc.given) else FINISHES
    for dE, kef in fins:
        yield pc._replace(dE_finish=pc.dE_finish if dE is None else dE,
                          K_ef=pc.K_ef if kef is None else kef)
    for w in omegas:
        yield pc._replace(omega=w)
    styles = {"theta_back", "pre_posture_first", "post_posture_first", "K_rel", "D_rel"}
    if any(getattr(pc, k) != v for k, v in FREE_BACKSWING.items()) and not (
            styles & set(sc.given)):
        free = pc._replace(**FREE_BACKSWING)
        for w in (pc.omega, *omegas):
            yield free._replace(omega=w)
    for w in omegas:  # last, every frequency with every finish (a heavy club's follow-through)
        for dE, kef in fins:
            yield pc._replace(omega=w, dE_finish=pc.dE_finish if dE is None else dE,
                              K_ef=pc.K_ef if kef is None else kef)


def search_knobs(sc, plant, target, log=None):
    """The knobs (a ControllerParams) whose surrogate swing (the controller with model
    ``sc.model`` on the identified ``plant``) best meets the requirements with v_x at
    ``target``, and the surrogate's v_x and verdicts. Per candidate of :func:`_candidates`
    every E_margin bracket is refined, the gentlest slope first (the least sensitive to
    what the identification misses); the first candidate meeting every requirement ends
    the search, else the best by :func:`_rank`."""
    from rigs.plan.scenarios import swing_spec

    spec = swing_spec(sc)
    best = None
    for c in _candidates(sc):
        for lo, hi, slope in sorted(_brackets(c, sc, plant, target), key=lambda b: b[2]):
            m = lo if lo == hi else _refine(c, sc, plant, target, lo, hi)
            pc = c._replace(E_margin=m)
            d = _run(pc, sc, plant)
            v = evaluate(d, sc.pc._replace(**{k: getattr(pc, k) for k in KNOBS}), plant,
                         spec)
            vx = impact_vx(d)
            key = (_rank(v), slope, abs(vx - target) if math.isfinite(vx) else math.inf)
            if best is None or key < best[0]:
                best = (key, pc, vx, v)
            if not failures(v):
                break
        if best is not None and not failures(best[3]):
            break
    if best is None:
        return None
    if log is not None:
        log(f"learn: surrogate: E_margin = {best[1].E_margin:.5f}, omega = "
            f"{best[1].omega:g}, dE_finish = {best[1].dE_finish:g}, K_ef = {best[1].K_ef:g}:"
            f" v_x {best[2]:.3f} m/s for target {target:.3f}, "
            + (f"fails {', '.join(failures(best[3]))}" if failures(best[3])
               else "meets every requirement"))
    return best[1], best[2], best[3]


# -- the learning loop ---------------------------------------------------------------------
def measure(index, sc, data, spec, predicted=math.nan, identified=None) -> Iteration:
    """The :class:`Iteration` record of one measured swing of ``sc`` (requirements judged
    with ``sc.pc``, the requested v_x and theta_f unchanged by the learning)."""
    vx = impact_vx(data)
    v = evaluate(data, sc.pc, sc.pm, spec)
    return Iteration(index, {k: float(getattr(sc.pc, k)) for k in KNOBS}, vx,
                     100.0 * (vx / sc.pc.v_x - 1.0) if math.isfinite(vx) else math.nan,
                     float(data["theta"][-1] - sc.pc.theta_f),
                     settle_time(data, sc.pc.theta_f, spec.settle_theta, spec.settle_speed),
                     tuple(v), predicted, dict(identified or {}))


def with_knobs(sc, pc):
    """``sc`` with the controller's knobs of ``pc`` (and a plan naming them), so
    :func:`rigs.plan.scenarios.run_swing` runs it as it is (no new planning)."""
    plan = sc.plan if sc.plan is not None else Plan.of(sc.pc)
    changed = tuple(dict.fromkeys(tuple(plan.planned) + KNOBS))
    new = replace(plan, **{k: getattr(pc, k) for k in KNOBS}, planned=changed)
    return replace(sc, pc=sc.pc._replace(**{k: getattr(pc, k) for k in KNOBS}), plan=new)


def _slope(rec, records, cur) -> float:
    """dv_x/dE_margin [m/s] at the last swing: the secant of the last two measured swings
    with the same other knobs, else the central difference on the controller's model (the
    plan's own world: the identified plant is what the learning does not trust here)."""
    same = [r for r in records[:-1] if all(r.knobs[k] == rec.knobs[k] for k in KNOBS[1:])
            and r.knobs["E_margin"] != rec.knobs["E_margin"] and math.isfinite(r.vx)]
    if same:
        r = same[-1]
        return (rec.vx - r.vx) / (rec.knobs["E_margin"] - r.knobs["E_margin"])
    e, d = cur.pc.E_margin, 0.5 * SCAN_STEP
    return (_vx(cur.pc._replace(E_margin=e + d), cur, cur.model)
            - _vx(cur.pc._replace(E_margin=e - d), cur, cur.model)) / (2 * d)


def newton_step(rec, records, cur, target):
    """E_margin after a Newton step on the measured v_x of the last swing ``rec`` toward
    ``target`` (:func:`_slope`), at most :data:`NEWTON_MAX_STEP`, inside the parameter's
    bounds; None without a usable slope."""
    slope = _slope(rec, records, cur)
    if not (math.isfinite(slope) and abs(slope) > 1e-6 and math.isfinite(rec.vx)):
        return None
    step = max(-NEWTON_MAX_STEP, min(NEWTON_MAX_STEP, (target - rec.vx) / slope))
    row = BY_NAME["E_margin"]
    return min(max(cur.pc.E_margin + step, row.min), row.max)


def next_knobs(rec, records, cur, plant, log=None):
    """The knobs of the next swing after ``rec`` (the last of ``records``, swung with
    ``cur``) and the surrogate's v_x for them, or None to stop. When the surrogate on the
    identified ``plant`` reproduces the measured v_x of the last swing within
    :data:`TRUST_REL`, the surrogate search (:func:`search_knobs`, its target corrected by
    that miss); else a Newton step on E_margin from the measured swings
    (:func:`newton_step`): the surrogate does not explain the plant (e.g. a HIL link's
    delay), so only the measurement and the direction of the speed's change are used."""
    target = cur.pc.v_x
    p_last = _vx(cur.pc, cur, plant)
    miss = rec.vx - p_last
    if not (math.isfinite(miss) and abs(miss) <= TRUST_REL * target):
        if rec.target_met():  # only the measurement to go by, and it meets the target
            if log is not None:
                log(f"learn: converged after {rec.index} swing(s): the target is met (the "
                    f"surrogate misses the swing by {miss:+.3f} m/s: no knob search)")
            return None
        m = newton_step(rec, records, cur, target)
        if log is not None:
            log(f"learn: the surrogate misses the measured swing (predicts {p_last:.3f} m/s);"
                + (f" Newton step on the measured v_x: E_margin = {m:.5f}" if m is not None
                   else " no usable slope; stopping"))
        return None if m is None else (cur.pc._replace(E_margin=m), math.nan)
    if log is not None:
        log(f"learn: the surrogate reproduces the last swing within {miss:+.3f} m/s")
    found = search_knobs(cur, plant, target - miss, log)
    if found is None:
        if log is not None:
            log("learn: the surrogate finds no impact for any knob; stopping")
        return None
    if rec.target_met() and len(failures(found[2])) >= len(rec.failed):
        if log is not None:  # the surrogate sees no better knobs: a repeat would be it
            log(f"learn: converged after {rec.index} swing(s): the target is met and the "
                f"surrogate finds no knobs meeting more requirements")
        return None
    if all(getattr(found[0], k) == getattr(cur.pc, k) for k in KNOBS[1:]) and abs(
            found[0].E_margin - cur.pc.E_margin) <= 1e-4 * cur.pc.E_margin:
        if log is not None:  # the same swing again would measure the same
            log(f"learn: stopping after {rec.index} swing(s): the surrogate proposes the "
                f"knobs of the last swing again")
        return None
    return found[0], found[1]


def learn(sc, swing, iterations=5, log=None) -> list:
    """Learn the knobs of planned scenario ``sc`` (``sc.plan`` set, its knobs in ``sc.pc``)
    over at most ``iterations`` swings of ``swing(sc_k) -> results array`` (None: the swing
    failed, the learning stops there). Returns the :class:`Iteration` of every swing that
    ran; stops early once a swing meets every requirement, or meets the learning target
    (:meth:`Iteration.target_met`) when the surrogate finds no knobs meeting more.
    ``sc.pm`` is used only to judge the torque limits and the shoulder range (the plant's,
    as ``golfrig swing`` judges); the controller's model ``sc.model`` is never changed."""
    from rigs.plan.scenarios import swing_spec

    if iterations < 1:
        raise ValueError(f"iterations = {iterations!r}; allowed an integer >= 1")
    spec = swing_spec(sc)
    out, measured = [], []
    cur, predicted, identified = sc, math.nan, {}
    for k in range(1, iterations + 1):
        data = swing(cur)
        if data is None or len(data) < 2:
            if log is not None:
                log(f"learn: swing {k} failed; stopping with {len(out)} swing(s)")
            break
        rec = measure(k, cur, data, spec, predicted, identified)
        out.append(rec)
        measured.append(data)
        if log is not None:
            log(f"learn: swing {k}: v_x {rec.vx:.3f} m/s ({rec.speed_err:+.2f} %), finish "
                f"error {rec.finish_err:+.4f} rad, "
                + (f"fails {', '.join(rec.failed)}" if rec.failed else
                   "meets every requirement"))
        if rec.passed or k == iterations:
            break
        est = identify(measured, sc.model, sc.h)
        identified = {n: float(getattr(est, n)) for n in ("m2", "lc2", "I2", "I1", "d1",
                                                          "d2")}
        if log is not None:
            log("learn: identified " + ", ".join(f"{n} = {v:.4g}" for n, v in
                                                 identified.items()))
        step = next_knobs(rec, out, cur, est, log)
        if step is None:
            break
        cur, predicted = with_knobs(cur, step[0]), step[1]
    return out
