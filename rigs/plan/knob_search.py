"""The robust planner (issue 21 item 1): one constrained search over the plan's knobs
against the corner robots of an uncertainty set, in place of the ladders.

:func:`plan_robust` chooses the plan's knobs to maximise the worst-case margin over the
corner robots of the uncertainty set (:func:`rigs.plan.robust.corner_robots`), subject to
every requirement on the controller's model:

* the **discrete structure** is one of :data:`STRUCTURES`: the backswing free, its top
  set by the head-speed loop's ``theta_top``; the controlled backswing of fixes 7 and 8,
  its top ``theta_back``; and, only when neither meets every requirement on the model,
  the controlled backswing with the controlled release (fix 10). All keep the wrist's
  posture first after impact (fix 9);
* the **continuous knobs**: ``omega``, the head-speed loop's ``K_v``, the structure's top,
  the loop's trim window ``theta_m`` (fix 11) and ``K_ef`` (with ``dE_finish`` matched,
  :func:`rigs.plan.planner.matched_finish`), within :data:`BOUNDS`; ``E_margin`` is not
  a knob but the equality constraint "v_x at impact on the model = the asked speed",
  solved once per backswing (:func:`rigs.plan.planner.plan_energy_margin`, warm-started
  from the best plan's);
* the **objective** is :attr:`rigs.plan.robust.Robustness.score` (a robust plan's smallest
  normalised margin plus its smallest speed margin, else minus its total shortfall over
  the corners and a penalty per failing corner; a corner the oracle proves infeasible,
  :mod:`rigs.plan.proofs` or ``proven``, does not count); a candidate
  that fails a requirement on the model scores below any corner score (``_nominal_penalty``:
  :data:`rigs.plan.planner.NOMINAL_FAIL` minus its failures and their normalised
  shortfalls) and is not judged on corners (the constraint, as a penalty);
* the **search**: a coarse grid over structure x knobs (:data:`GRID`, 12 points per
  structure, the trim window ``theta_m`` at 2 rad), a bounded Nelder-Mead polish
  (``scipy.optimize.minimize``, at most :data:`MAXFEV` evaluations) of the pre-impact
  knobs from the best grid point, in its structure, then the trim stage
  (:data:`TRIM_STAGE`: ``theta_m`` on the polished backswing, E_margin solved for each)
  and the finish stage (:data:`FINISH_STAGE`: ``K_ef`` on that backswing). Each
  candidate's corners are judged with the best score so far as a bound
  (:func:`rigs.plan.robust.judge_corners`: the judging stops once the candidate cannot
  win; the club's joint corners first). Every evaluation is memoised on the knobs rounded
  to 1e-4 and ties go to the earliest, so the search is deterministic.

A knob the user gives (``--gain``) is kept, not searched; a structural one
(``pre_posture_first`` or ``theta_back``) fixes the structure. Runs on the sampled
reference, on the compiled core (:func:`rigs.plan.reference.simulate_sampled`).
``rigs.plan.scenarios.plan`` calls it whenever the scenario has an uncertainty set (the
default); with none (``--uncertainty none``) the ladders of
:func:`rigs.plan.planner.plan_swing` plan on the model alone, as before issue 21.
"""

from __future__ import annotations

import math
import time
from itertools import product

from rigs.plan.candidates import polish, sampled
from rigs.plan.plan import Plan
from rigs.plan.planner import (
    NOMINAL_FAIL,
    RELEASE,
    SwingPlan,
    judge,
    matched_finish,
    plan_energy_margin,
)
from rigs.plan.robust import judge_corners, search_corners
from rigs.verify.metrics import energy_tracking
from rigs.verify.requirements import DEFAULT_SPEC, failures

#: The discrete structures, in the order the grid visits them: ``(name, switches, top
#: knob, fallback)``. All keep the wrist's posture first after impact (fix 9). A
#: fallback structure is searched only when no candidate of the others meets every
#: requirement on the model: the controlled release (fix 10, the ladders' stage 3) that a
#: light, short club needs (its free release swings through the counter-clockwise stop).
STRUCTURES = (
    ("free backswing", {"pre_posture_first": 0.0, "theta_back": 0.0}, "theta_top", False),
    ("controlled backswing", {"pre_posture_first": 1.0}, "theta_back", False),
    ("controlled backswing and release", {"pre_posture_first": 1.0, **RELEASE},
     "theta_back", True),
)

#: The finish switch both structures use: the wrist's posture first after impact.
FINISH = {"post_posture_first": 1.0}

#: Bounds of the continuous knobs [rad/s, s/rad2, rad, rad, s/rad2]. ``K_ef`` moves with
#: ``dE_finish`` matched (:func:`rigs.plan.planner.matched_finish`: K_ef dE_finish kept at
#: the table's 7.604 1/s, so the linearised finish stays).
BOUNDS = {"omega": (5.0, 10.0), "K_v": (0.02, 0.5), "theta_top": (2.0, 3.4),
          "theta_back": (3.0, 4.2), "K_ef": (0.7604, 8.0), "theta_m": (0.0, 3.5)}

#: The coarse grid per structure (the top's values by its knob): 3 x 2 x 1 x 1 x 2 = 12.
GRID = {"omega": (5.5, 7.0, 8.5), "K_v": (0.15, 0.4), "theta_top": (2.4,),
        "theta_back": (3.4,), "K_ef": (2.0, 4.0), "theta_m": (2.0,)}

#: The pre-impact knobs the Nelder-Mead polish moves, and its first simplex steps.
POLISH = ("omega", "K_v", "theta_top", "theta_back")
STEP = {"omega": 0.5, "K_v": 0.08, "theta_top": 0.2, "theta_back": 0.2}

#: The finish stage after the polish: these K_ef (dE_finish matched) on the polished
#: backswing (the post-impact law does not act before impact, so no E_margin solve).
FINISH_STAGE = (1.0, 2.0, 4.0)

#: The knobs that act after impact only: candidates differing in them alone share one
#: E_margin solve (the law before impact is the same).
POST_IMPACT = ("K_ef", "dE_finish", "post_posture_first")

#: The E_margin scan step inside the search (Brent's method refines the bracket): a
#: candidate whose speed has no bracket up to E_margin = 2.5 costs half the runs of the
#: ladders' 0.05.
SCAN = 0.1

#: The trim stage after the polish: these windows ``theta_m`` [rad] of the head-speed
#: loop's trim (fix 11, docs/model.md) on the polished backswing, each with its E_margin
#: solved (the trim acts before impact). 0 is the margined target to impact (no trim).
TRIM_STAGE = (0.0, 1.0, 3.0)

#: Evaluations of the Nelder-Mead polish at most.
MAXFEV = 20


def _candidates(pc, given):
    """``[(switches, knob names, fallback)]`` the search may use, in :data:`STRUCTURES` order: a
    structural knob the user gave (``pre_posture_first``, ``theta_back``) fixes the
    structure; a knob the user gave is not searched."""
    out = []
    for _, sw, top, fallback in STRUCTURES:
        if fallback and given & set(RELEASE):
            continue
        if "pre_posture_first" in given and sw["pre_posture_first"] != pc.pre_posture_first:
            continue
        if "theta_back" in given and (pc.theta_back > 0.0) != (top == "theta_back"):
            continue
        names = tuple(k for k in ("omega", "K_v", top, "theta_m", "K_ef") if k not in given
                      and not (k in ("K_v", "theta_m") and pc.speed_loop < 0.5)
                      and not (k == "K_ef" and "dE_finish" in given))
        out.append(({k: v for k, v in {**FINISH, **sw}.items() if k not in given}, names,
                    fallback))
    return out


#: Scales of the model's requirements in a failing candidate's penalty
#: (:func:`_nominal_penalty`), in each verdict's unit: the corner margins' scales.
NOMINAL_SCALE = {"speed": 1.0, "finish": 0.5, "shoulder_range": 10.0,
                 "tau1_smoothness": 200.0, "stop_peak": 50.0, "torque_limits": 1.0,
                 "slew": 2000.0}

#: The most one failed requirement counts in :func:`_nominal_penalty` (normalised).
NOMINAL_CAP = 20.0


def _nominal_penalty(verdicts) -> float:
    """The score of a candidate failing requirements on the model: below any corner score
    (:data:`rigs.plan.planner.NOMINAL_FAIL`), minus 1 per failed requirement and minus
    each failed verdict's shortfall over its scale (:data:`NOMINAL_SCALE`, at most
    :data:`NOMINAL_CAP`): among plans that fail, the one nearest to meeting them (a
    swing 0.7 % short that leaves the shoulder range by 2 deg beats one inside the range
    that is 46 % short)."""
    pen = 0.0
    for v in verdicts:
        if v.passed is False:
            m = v.margin if isinstance(v.margin, (int, float)) and v.margin == v.margin \
                else -math.inf
            pen += 1.0 + min(-m / NOMINAL_SCALE.get(v.name, 1.0), NOMINAL_CAP)
    return NOMINAL_FAIL - pen


def _values(names, x) -> dict:
    """The knobs ``names`` at ``x`` (rounded to 1e-4), with dE_finish matched to K_ef."""
    vals = {k: round(float(v), 4) for k, v in zip(names, x)}
    if "K_ef" in vals:
        vals["dE_finish"], vals["K_ef"] = matched_finish(vals["K_ef"])
    return vals


def plan_robust(pc, pm, setup, uncertainty, *, h=1e-3, spec=DEFAULT_SPEC, t_end=None,
                given=(), maxfev=MAXFEV, proven=None) -> SwingPlan:
    """The robust plan for the controller ``pc`` on the model ``pm`` (module docstring):
    a :class:`rigs.plan.planner.SwingPlan` whose plan records ``robust`` and the failing
    corners; ``given`` names the knobs kept as ``pc`` has them. ``proven``: ``{corner
    name: v_max [m/s]}`` from the oracle, on top of the proofs of
    :data:`rigs.plan.proofs.PROOFS`; the corners proven infeasible are left out of the
    objective and the robust verdict (:func:`rigs.plan.robust.judge_corners`)."""
    import numpy as np

    t0 = time.perf_counter()
    t_end = spec.settle_by + 0.5 if t_end is None else t_end
    corners, proven = search_corners(pm, uncertainty, pc.theta_f, spec, proven)
    given = set(given)
    runs = 0
    seen = {}
    margins = {}  # (switches, pre-impact knobs) -> (E_margin, v_x at impact)
    best = [-math.inf, None, None, None, None, None, None, (), ()]  # score, params,
    #      verdicts, data, robustness, v_x at impact, switches, knob names, knob values
    tried = []

    def evaluate(sw, names, x):
        """The score of the structure ``sw`` with the knobs ``names`` at ``x``."""
        nonlocal runs
        vals = _values(names, x)
        key = (tuple(sorted(sw.items())), tuple(sorted(vals.items())))
        if key in seen:
            return seen[key]
        params = {**sw, **vals}
        c = pc._replace(mode=1.0, **params)
        pre = (key[0], tuple(kv for kv in key[1] if kv[0] not in POST_IMPACT))
        if pre not in margins:  # solved once per backswing, from the best plan's margin
            r = plan_energy_margin(c, pm, setup, h=h, scan_step=SCAN,
                                   start=best[1]["E_margin"] if best[1] else 1.0)
            margins[pre] = (r.E_margin, r.vx_impact)
            runs += r.iterations
        margin, vx = margins[pre]
        c = c._replace(E_margin=margin)
        params["E_margin"] = margin
        d = sampled(c, pm, setup, h, t_end)
        runs += 1
        v = judge(d, c, pm, spec)
        bad = failures(v)
        rob = None
        if bad:
            score = _nominal_penalty(v)
        else:
            rob = judge_corners(c, pm, setup, corners, h=h, spec=spec, t_end=t_end,
                               bound=best[0], proven=proven)
            runs += rob.runs
            score = max(rob.score, NOMINAL_FAIL + 1.0)
        tried.append((params, bad))
        if score > best[0] + 1e-9:
            best[:] = [score, params, v, d, rob, vx, sw, names, x]
        seen[key] = score
        return score

    for sw, names, fallback in _candidates(pc, given):
        if fallback and best[0] > NOMINAL_FAIL:
            continue  # a structure before it met every requirement on the model
        for x in product(*[GRID[k] for k in names]):
            evaluate(sw, names, x)
    sw, names, x_best = best[6], best[7], np.array(best[8], dtype=float)
    poll = [j for j, k in enumerate(names) if k in POLISH]
    if poll:  # Nelder-Mead on the pre-impact knobs of the best grid point's structure
        lo = np.array([BOUNDS[names[j]][0] for j in poll])
        hi = np.array([BOUNDS[names[j]][1] for j in poll])
        x0 = x_best[poll]

        def full(y):
            x = x_best.copy()
            x[poll] = np.clip(y, lo, hi)
            return x

        polish(lambda y: -evaluate(sw, names, full(y)), x0, lo, hi,
               [STEP[names[j]] for j in poll], maxfev=maxfev, tol=1e-3)
    for knob, stage in (("theta_m", TRIM_STAGE), ("K_ef", FINISH_STAGE)):
        if knob in best[7]:  # the trim, then the finish stage on the best backswing
            sw, names, x_best = best[6], best[7], np.array(best[8])
            for value in stage:
                x = x_best.copy()
                x[names.index(knob)] = value
                evaluate(sw, names, x)
    params, v, d, rob, vx = best[1:6]
    bad = failures(v)
    if rob is None:  # no candidate met every requirement on the model: judged all the same
        rob = judge_corners(pc._replace(mode=1.0, **params), pm, setup, corners, h=h,
                            spec=spec, t_end=t_end, proven=proven)
        runs += rob.runs
    keys = tuple(params)
    found = Plan.of(pc._replace(**params), planned=keys, vx_planned=vx, runs=runs,
                    converged="speed" not in bad, failed=tuple(bad),
                    fig10=energy_tracking(d), seconds=time.perf_counter() - t0,
                    **({} if rob is None else dict(robust=rob.robust,
                                                   corner_failures=rob.failures,
                                                   robust_margin=rob.worst)))
    return SwingPlan(found, v, tried, rob)
