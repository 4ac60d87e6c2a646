"""Cross-checks of the linear stability analysis against nonlinear simulation.

The nonlinear runs (the target dynamics (18) with ``solve_ivp``, and the sampled closed loop
with the co-simulation's timing and :func:`fmu_src.model.integrate.rk4`), the fits that
read a decay rate and a frequency off a run, and the checks that compare them with the
predictions of :mod:`rigs.verify.target_dynamics` and :mod:`rigs.verify.stability`:
:func:`crosscheck_target`, :func:`crosscheck_sampled` and :func:`step_limit_demo` (just
below and just above the largest stable macro step).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from fmu_src.model.control import polynomial
from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.kinematics import pseudo_link
from fmu_src.model.params import plant_setup
from rigs.verify.linear import spectral_radius
from rigs.verify.stability import (
    ClosedLoopReport,
    StepLimit,
    controller_torques,
    sampled_matrix,
)
from rigs.verify.target_dynamics import analyse_target, target_rhs


def simulate_target(pc, pm, x0, t_end: float, *, n_out: int = 20001, rtol=1e-12,
                    atol=1e-13):
    """Nonlinear run of (18) with ``solve_ivp`` (DOP853) from ``x0`` [rad, rad/s].

    Stops early (terminal event) if theta falls back below 0, where the real controller
    would switch to the pre-impact law (15). Returns ``(t [s], x (n, 2), fell_back)``.
    """
    params = {"pc": pc, "pm": pm, "theta2": 0.0}

    def f(t, x):
        return target_rhs(t, x, None, params)

    def back(t, x):
        return x[0]

    back.terminal, back.direction = True, -1.0
    t_eval = np.linspace(0.0, t_end, n_out)
    sol = solve_ivp(f, (0.0, t_end), list(x0), method="DOP853", rtol=rtol, atol=atol,
                    t_eval=t_eval, events=back, max_step=0.05)
    return sol.t, sol.y.T, bool(sol.t_events[0].size)


def fit_damped_oscillation(t, y, floor: float = 0.0):
    """Decay rate [1/s] and angular frequency [rad/s] of an oscillation ``y(t)`` about 0.

    Method (independent of any prediction): the zero crossings of ``y`` (linear
    interpolation) are spaced by half a damped period, so the frequency is ``pi`` over the
    least-squares slope of crossing time against crossing index; between two crossings
    the largest ``|y|`` (refined with a parabola through three samples) is one point of
    the envelope, and the rate is the least-squares slope of ``ln(envelope)`` against
    time. One extremum per half period makes the fit immune to small fast ripple. Half
    periods whose extremum is below ``floor`` are ignored (noise).
    Returns ``(rate, freq, n_half_periods)``.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    sgn = np.signbit(y)
    idx = np.nonzero(sgn[1:] != sgn[:-1])[0]
    tz = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    te, ye, tzk = [], [], []
    for k in range(idx.size - 1):
        i0, i1 = idx[k] + 1, idx[k + 1] + 1
        seg = np.abs(y[i0:i1])
        if seg.size == 0 or seg.max() <= floor:
            continue
        j = i0 + int(np.argmax(seg))
        peak, tp = abs(y[j]), t[j]
        if i0 < j < i1 - 1:
            y0, y1, y2 = abs(y[j - 1]), abs(y[j]), abs(y[j + 1])
            den = y0 - 2.0 * y1 + y2
            if den != 0.0:
                d = 0.5 * (y0 - y2) / den
                peak, tp = y1 - 0.25 * (y0 - y2) * d, t[j] + d * (t[j + 1] - t[j])
        te.append(tp)
        ye.append(peak)
        tzk.append((k, tz[k]))
    if len(te) < 3:
        raise ValueError(f"fit_damped_oscillation: only {len(te)} half periods above "
                         f"{floor}; need >= 3 (longer run or larger perturbation)")
    rate = float(np.polyfit(te, np.log(ye), 1)[0])
    ks, ts = zip(*tzk)
    half = float(np.polyfit(ks, ts, 1)[0])
    return rate, math.pi / half, len(te)


def simulate_loop(pc, pm, x0, h: float, n_steps: int, *, coupling: str = "gauss-seidel",
                  h_int_max: float | None = None, stop_dev: float | None = None,
                  x_ref=None):
    """Nonlinear sampled closed loop, the co-simulation's timing, with a fixed step count.

    At t_k = k h the law is evaluated on x_k (Gauss-Seidel) or on x_{k-1} (Jacobi; at k = 0
    on x_0), the limited torques are held and :func:`fmu_src.model.integrate.rk4` advances the
    plant with ``substeps(h, h_int_max)`` substeps. Stops early when the state is not
    finite or, if ``stop_dev`` is given, when ``max|x_k - x_ref|`` exceeds it.
    Returns ``(t [s], x (n+1, 4))`` (truncated on an early stop).
    """
    if h_int_max is None:
        h_int_max = plant_setup().h_int_max
    nsub = substeps(h, h_int_max)
    poly = polynomial(pc, pm)
    x = tuple(float(v) for v in x0)
    u = controller_torques(x, pc, pm, poly)[:2]
    xs = [x]
    for _ in range(n_steps):
        if coupling == "gauss-seidel":
            u = controller_torques(x, pc, pm, poly)[:2]
        x_new = rk4(x, u[0], u[1], pm, h, nsub)
        if coupling == "jacobi":
            u = controller_torques(x, pc, pm, poly)[:2]  # seen by the plant next step
        x = x_new
        if not all(math.isfinite(v) for v in x):
            break
        xs.append(x)
        if stop_dev is not None and max(abs(a - b) for a, b in zip(x, x_ref)) > stop_dev:
            break
    xs = np.array(xs)
    return h * np.arange(xs.shape[0]), xs


def growth_rate(t, dev) -> float:
    """Least-squares slope [1/s] of ln(running peak of |dev|) over the second half of the
    record: > 0 grows, < 0 decays."""
    a = np.abs(np.asarray(dev, dtype=float))
    n = a.size
    w = max(n // 20, 2)
    tt, mm = [], []
    for i in range(n // 2, n - w + 1, w):
        seg = a[i:i + w]
        if seg.max() > 0:
            tt.append(t[i + int(np.argmax(seg))])
            mm.append(math.log(seg.max()))
    if len(tt) < 2:
        return float("nan")
    return float(np.polyfit(tt, mm, 1)[0])


def crosscheck_target(pc, pm, perturbation: float | None = None, t_end: float = 30.0):
    """Simulated vs predicted decay rate [1/s] and frequency [rad/s] of (18).

    Starts at rest, ``perturbation`` [rad] above theta_eq (default: a tenth of the kink
    distance, so the run stays on one branch of E_f*). Returns a dict.
    """
    rep = analyse_target(pc, pm)
    d = perturbation if perturbation is not None else 0.1 * rep.kink_distance
    t, x, fell = simulate_target(pc, pm, (rep.theta_eq + d, 0.0), t_end)
    rate, freq, n = fit_damped_oscillation(t, x[:, 0] - rep.theta_eq, floor=1e-6 * d)
    dom = max(rep.eigenvalues, key=lambda s: s.real)
    return {"perturbation": d, "rate_sim": rate, "freq_sim": freq, "n_peaks": n,
            "rate_lin": float(dom.real), "freq_lin": float(abs(dom.imag)),
            "max_dev": float(np.max(np.abs(x[:, 0] - rep.theta_eq))), "fell_back": fell}


def crosscheck_sampled(pc, pm, cl: ClosedLoopReport, h: float = 1e-3, t_end: float = 5.0,
                       perturbation: float = 1e-6, coupling: str = "gauss-seidel"):
    """Nonlinear sampled loop vs its linear prediction at macro step ``h`` [s].

    The run starts on the target mode: the state is displaced along the real part of the
    eigenvector of the sampled matrix whose pole ``ln(z)/h`` is nearest the target
    eigenvalue (E_st of the equilibrium included), scaled so the largest angle deviation
    is ``perturbation`` [rad]. The fitted decay rate and frequency of theta - theta_eq are
    compared with that pole, and the whole state deviation with the linear recursion
    ``x_{k+1} = M x_k``. Returns a dict.
    """
    M = sampled_matrix(cl.A, cl.B, cl.K, h, coupling)
    zs, vs = np.linalg.eig(M)
    target = max(analyse_target(pc, pm, theta2=cl.eq.x[1]).eigenvalues, key=lambda s: s.imag)
    with np.errstate(divide="ignore"):
        s_all = np.log(zs.astype(complex)) / h
    i = int(np.argmin(np.abs(s_all - target)))
    v = np.real(vs[:4, i])
    dx0 = perturbation * v / np.max(np.abs(v[:2]))
    x0 = cl.eq.x + dx0
    n = int(round(t_end / h))
    t, xs = simulate_loop(pc, pm, x0, h, n, coupling=coupling,
                          stop_dev=1e3 * perturbation, x_ref=cl.eq.x)
    th = np.array([pseudo_link(*row, pm)[0] for row in xs]) - cl.eq.theta
    z0 = dx0 if coupling == "gauss-seidel" else np.concatenate([dx0, cl.K @ dx0])
    lin = [z0]
    for _ in range(xs.shape[0] - 1):
        lin.append(M @ lin[-1])
    lin = np.array(lin)[:, :4]
    dev = xs - cl.eq.x
    scale = np.max(np.abs(lin), axis=0)
    lin_err = float(np.max(np.abs(dev - lin) / np.where(scale > 0, scale, 1.0)))
    s_t = complex(s_all[i])
    out = {"h": h, "steps": xs.shape[0] - 1, "lin_rel_err": lin_err,
           "rate_lin": s_t.real, "freq_lin": abs(s_t.imag), "z": complex(zs[i]),
           "growth_sim": growth_rate(t, np.linalg.norm(dev, axis=1)),
           "growth_lin": math.log(spectral_radius(M)) / h}
    try:
        rate, freq, npk = fit_damped_oscillation(t, th, floor=1e-6 * perturbation)
        out.update(rate_sim=rate, freq_sim=freq, n_peaks=npk)
    except ValueError:
        out.update(rate_sim=float("nan"), freq_sim=float("nan"), n_peaks=0)
    return out


def step_limit_demo(pc, pm, cl: ClosedLoopReport, limit: StepLimit, factor: float = 1.25,
                    perturbation: float = 1e-7, n_steps: int | None = None):
    """Simulate the nonlinear sampled loop at ``h_limit/factor`` and ``h_limit*factor``.

    Returns a list of dicts (h [s], predicted rho, measured growth [1/s], predicted
    growth ln(rho)/h [1/s]). Empty if there is no finite limit in the searched range.
    """
    if limit.h_limit is None or limit.beyond_range:
        return []
    rows = []
    for h in (limit.h_limit / factor, limit.h_limit * factor):
        M = sampled_matrix(cl.A, cl.B, cl.K, h, limit.coupling)
        rho = spectral_radius(M)
        g_pred = math.log(rho) / h
        # about 6 e-folds: long enough to see the trend, short of the round-off floor
        steps = n_steps or int(min(4000, max(20, math.ceil(6.0 / abs(math.log(rho))))))
        x0 = cl.eq.x + np.array([perturbation, perturbation, 0.0, 0.0])
        t, xs = simulate_loop(pc, pm, x0, h, steps, coupling=limit.coupling,
                              stop_dev=1e4 * perturbation, x_ref=cl.eq.x)
        g = growth_rate(t, np.linalg.norm(xs - cl.eq.x, axis=1))
        rows.append({"h": h, "rho": rho, "growth_pred": g_pred, "growth_sim": g,
                     "steps": xs.shape[0] - 1})
    return rows
