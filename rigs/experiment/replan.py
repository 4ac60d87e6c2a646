"""The plan's final push re-planned for the robot, and the robot identified from a trial.

Why (issue 23, the heavy club): the plan is the model's run, and its last push before
impact holds the shoulder at its reduced limit ``(1 - r1) tau1_max`` (a bang). On a robot
whose club is heavier than the model's, following that reference needs more than the
motor has: along the heavy club's 27 m/s plan the robot's inverse dynamics ask up to
118 N.m of the shoulder (103 N.m available, 100 N.m times its +3 % torque constant) over the
last 57 ms before impact, so no feedback can follow it, and the PD, clipped, lets the swing
fall 2 % short. A bang is the planner's "as much as you can": the robot's own version of it
is its model driven at the full limit.

:func:`final_push` replaces the plan from a start time ``t_s`` inside that last bang up to
impact by the run of a robot model (the identified one, :func:`identify_robot`) from the
plan's state at ``t_s`` under the full shoulder limit and the plan's wrist torque, and
shifts the plan's follow-through to the new impact. ``t_s`` is the latest sample from which
that run still reaches the plan's hitting speed (bisection on the samples: the earlier the
push starts, the faster the hit). The result is again a :class:`fmu_src.model.tracking.Plan`
(the robot model's run: reference and torque agree); its header records
``plan.final_push_from`` [s] and ``plan.final_push_vx`` [m/s].

:func:`identify_robot` fits the robot's dynamics to one measured trial as a controls
engineer can: the encoder angles (the sensor delay undone), speeds and accelerations from
a zero-phase Savitzky-Golay fit (offline), the *commanded* torques (the command delay
and the motor lag undone; the torque constants' errors are unknown and end up in the fitted
inertias), then :func:`rigs.plan.learn.identify` (eq. (1) linear in its base parameters,
least squares).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import savgol_filter

from fmu_src.model.integrate import plant_step, substeps
from fmu_src.model.kinematics import club_head, pseudo_link
from fmu_src.model.stops import stop_torque
from fmu_src.model.tracking import Plan
from rigs.plan.learn import eq1_regressors, identify

#: samples of the zero-phase Savitzky-Golay fit (cubic) the measured angles are
#: differentiated through: a 2^16-count encoder's step over 1 ms is 0.1 rad/s of speed and
#: 96 rad/s2 of acceleration, noise in the regressors that biases every fitted inertia
SMOOTH_SAMPLES = 21
#: steps the final push may run before it must hit (0.4 s at 1 ms)
PUSH_STEPS_MAX = 400
#: the longest dip below the bang level that still counts as one bang [steps]: the
#: head-speed loop (fix 11) trims the shoulder for a step or a few inside the last push
#: (e.g. 67 N.m for 10 ms in the heavy club's 90 N.m bang), which is still the planner's
#: "as much as you can" (20 ms at 1 ms)
BANG_DIP_STEPS = 20


def _impact_index(plan: Plan, pm) -> int | None:
    """Index k of the plan's impact: theta[k] < 0 <= theta[k + 1] (None: no impact)."""
    prev = None
    for k, (a, b) in enumerate(zip(plan.th1, plan.th2)):
        th = pseudo_link(a, b, 0.0, 0.0, pm)[0]
        if prev is not None and prev < 0.0 <= th and plan.t[k] > 0.0:
            return k - 1
        prev = th
    return None


def _push(plan: Plan, k_s: int, p, tau1_full: float, h: float, h_int_max: float = 1e-3):
    """The robot model ``p`` from the plan's state at sample ``k_s`` under ``tau1_full`` and
    the plan's wrist torque: ``(rows, vx)`` with one ``(th1, th2, dth1, dth2, tau1, tau2)``
    per step up to the sample after impact (vx interpolated there); ``(rows, nan)`` if it
    does not hit within :data:`PUSH_STEPS_MAX` steps."""
    x = (plan.th1[k_s], plan.th2[k_s], plan.dth1[k_s], plan.dth2[k_s])
    lag = (plan.tau1[k_s], plan.tau2[k_s])
    n = substeps(h, h_int_max)  # the plant FMU's own RK4 substeps (PlantSetup.h_int_max)
    rows = []
    th_prev = pseudo_link(x[0], x[1], 0.0, 0.0, p)[0]
    vx_prev = club_head(*x, p)[2]
    for j in range(PUSH_STEPS_MAX):
        k = min(k_s + j, len(plan.t) - 1)
        u1, u2 = tau1_full, plan.tau2[k]
        rows.append((*x, u1, u2))
        x, lag, _ = plant_step(x, lag, u1, u2, p, h, n)
        th = pseudo_link(x[0], x[1], 0.0, 0.0, p)[0]
        vx = club_head(*x, p)[2]
        if th_prev < 0.0 <= th:
            rows.append((*x, u1, u2))
            w = -th_prev / (th - th_prev) if th > th_prev else 1.0
            return rows, vx_prev + w * (vx - vx_prev)
        th_prev, vx_prev = th, vx
    return rows, math.nan


def final_push(plan: Plan, p_robot, pm_model, reserve1: float, v_target: float,
               h: float) -> Plan:
    """``plan`` with its last shoulder bang before impact re-planned on ``p_robot`` (module
    docstring); ``plan`` itself when it has no such bang or the robot cannot reach
    ``v_target`` [m/s] from any sample of it. ``pm_model``: the model the plan was made on
    (its impact); ``reserve1``: the plan's shoulder reserve (its bang level is ``(1 -
    reserve1) pm_model.tau1_max``; the push commands the full ``pm_model.tau1_max``)."""
    k_imp = _impact_index(plan, pm_model)
    if k_imp is None:
        return plan
    level = (1.0 - reserve1) * pm_model.tau1_max - 1e-9
    k_b, k, dip = k_imp, k_imp, 0
    while k > 0 and dip <= BANG_DIP_STEPS:  # back over the bang, across short dips
        k -= 1
        at = abs(plan.tau1[k]) >= level and (k_b == k_imp or
                                              plan.tau1[k] * plan.tau1[k_b] > 0.0)
        dip = 0 if at else dip + 1
        if at:
            k_b = k
    k_b = max(k_b, k_imp - PUSH_STEPS_MAX + 2)  # a push must hit within PUSH_STEPS_MAX
    if k_b >= k_imp - 1:
        return plan  # no bang up to the impact: the plan keeps its own push
    full = math.copysign(pm_model.tau1_max, plan.tau1[k_b])  # the command's own limit
    p = p_robot._replace(motor_lag=0.0)

    def speed(k):
        return _push(plan, k, p, full, h)[1]

    if not speed(k_b) >= v_target:
        return plan  # even the whole bang at the full limit does not reach the speed
    lo, hi = k_b, k_imp  # speed(lo) >= v_target; the latest such sample is wanted
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if speed(mid) >= v_target:
            lo = mid
        else:
            hi = mid
    rows, vx = _push(plan, lo, p, full, h)
    return _spliced(plan, lo, k_imp, rows, vx)


def _spliced(plan: Plan, k_s: int, k_imp: int, rows, vx: float) -> Plan:
    """The plan's samples before ``k_s``, the push's ``rows`` from ``k_s``, then the plan's
    follow-through from its own impact on, shifted to follow the push's last row."""
    n = len(plan.t)
    cols = [list(c) for c in (plan.th1, plan.th2, plan.dth1, plan.dth2, plan.tau1, plan.tau2)]
    out = [c[:k_s] for c in cols]
    for r in rows:
        for c, v in zip(out, r):
            c.append(float(v))
    k_after = k_imp + 2  # the plan's sample after the one after its impact
    for c, src in zip(out, cols):
        c.extend(src[k_after:])
    for c, src in zip(out, cols):
        del c[n:]
        while len(c) < n:
            c.append(src[-1])
    th1, th2, w1, w2, t1, t2 = (tuple(c) for c in out)
    head = tuple(plan.header) + (("plan.final_push_from", repr(plan.t[k_s]), "s"),
                                 ("plan.final_push_vx", repr(float(vx)), "m/s"))
    return Plan(plan.t, t1, t2, th1, th2, w1, w2, head)


def aligned_trial(data, model, n_sensor: int, n_command: int, motor_lag: float):
    """A results-like array of one measured trial as the identification needs it: per row
    the encoder angles of that instant (the rows ``n_sensor`` later), speeds from a
    zero-phase Savitzky-Golay fit (:data:`SMOOTH_SAMPLES`), the commanded torques acting
    then (``n_command`` rows earlier,
    through the first-order ``motor_lag`` [s]) and the model's stop torque."""
    t = np.asarray(data["time"], dtype=float)
    h = float(t[1] - t[0])
    q1 = np.asarray(data["theta1"], dtype=float)[n_sensor:]
    q2 = np.asarray(data["theta2"], dtype=float)[n_sensor:]
    m = len(q1)
    w1, w2 = (savgol_filter(q, SMOOTH_SAMPLES, 3, deriv=1, delta=h) for q in (q1, q2))
    c1 = np.asarray(data["tau1_cmd"], dtype=float)
    c2 = np.asarray(data["tau2_cmd"], dtype=float)
    c1 = np.concatenate([np.zeros(n_command), c1])[:m]
    c2 = np.concatenate([np.zeros(n_command), c2])[:m]
    if motor_lag > 0.0:  # the step's mean of the lagged torque (the plant's own law)
        a = 1.0 - math.exp(-h / motor_lag)
        for c in (c1, c2):
            lagged, mean = 0.0, np.empty_like(c)
            for k, v in enumerate(c):
                nxt = v + (lagged - v) * (1.0 - a)
                mean[k] = v + (lagged - v) * (motor_lag / h) * a
                lagged = nxt
            c[:] = mean
    out = np.zeros(m, dtype=[(n, float) for n in ("time", "theta1", "theta2", "dtheta1",
                                                  "dtheta2", "tau1", "tau2", "tau_st")])
    out["time"], out["theta1"], out["theta2"] = t[:m], q1, q2
    out["dtheta1"], out["dtheta2"], out["tau1"], out["tau2"] = w1, w2, c1, c2
    out["tau_st"] = [stop_torque(float(a), float(b), model) for a, b in zip(q2, w2)]
    return out


def coulomb_levels(trial, model, h: float) -> tuple[float, float]:
    """The Coulomb friction levels ``(c1, c2)`` [N.m] of the joints, fitted with eq. (1)'s
    base parameters (the rows of :func:`rigs.plan.learn.eq1_regressors`, as
    :func:`rigs.plan.learn.identify` fits them, plus ``tanh(dtheta_i / w_stick)`` per
    joint): a dry friction the regression does not know would otherwise bend
    every inertia it fits."""
    A1, b1, A2, b2 = eq1_regressors(trial, h)
    t = trial["time"]
    ok = ((np.diff(t) > 0.5 * h) & (trial["tau_st"][1:] == 0.0)
          & (trial["tau_st"][:-1] == 0.0))
    w1 = 0.5 * (trial["dtheta1"][1:] + trial["dtheta1"][:-1])[ok]
    w2 = 0.5 * (trial["dtheta2"][1:] + trial["dtheta2"][:-1])[ok]
    if len(w1) != len(b1) or len(w2) != len(b2) or len(b1) < 20:
        return 0.0, 0.0
    f1, f2 = np.tanh(w1 / model.w_stick), np.tanh(w2 / model.w_stick)
    s1, s2 = max(model.tau1_max, 1e-9), max(model.tau2_max, 1e-9)
    z1, z2 = np.zeros_like(f1), np.zeros_like(f2)
    A = np.vstack([np.column_stack([A1, f1, z1]) / s1, np.column_stack([A2, z2, f2]) / s2])
    b = np.concatenate([b1 / s1, b2 / s2])
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return max(float(sol[-2]), 0.0), max(float(sol[-1]), 0.0)


def identify_robot(data, model, n_sensor: int, n_command: int, motor_lag: float,
                   t_until: float | None = None):
    """The robot's plant parameters identified from one measured trial ``data`` (a
    :mod:`rigs.cosim.results` array) up to ``t_until`` [s] (default: all of it):
    the Coulomb friction first (:func:`coulomb_levels`, taken out of the torques), then
    :func:`rigs.plan.learn.identify`; ``model`` gives everything not identified. Returns
    ``(params, (c1, c2))``."""
    trial = aligned_trial(data, model, n_sensor, n_command, motor_lag)
    if t_until is not None:
        trial = trial[trial["time"] <= t_until]
    h = float(trial["time"][1] - trial["time"][0])
    c1, c2 = coulomb_levels(trial, model, h)
    trial["tau1"] -= c1 * np.tanh(trial["dtheta1"] / model.w_stick)
    trial["tau2"] -= c2 * np.tanh(trial["dtheta2"] / model.w_stick)
    return identify([trial], model, h=h), (c1, c2)
