"""The timing a plan runs under (issue 21 item 4): the master's coupling and the loop delay.

The sampled reference (:func:`rigs.plan.reference.simulate_sampled`) has the timing of
golfrig's Gauss-Seidel master: the controller sees ``x_k`` and its command acts over step
``k``. Two loops a plan meets are slower by whole periods:

* a **Jacobi** master (libcosim, SSP runners; ``golfrig swing --coupling jacobi``) steps
  every FMU side by side: the plant gets the command of the step before, one period late;
* a **HIL link** (``golfrig swing --plant hil``): the robot applies a command from its
  next tick on (docs/hil-wire-format.md, "Timing model"), one period late on a perfect
  link, and a Jacobi master adds its own period on top.

:class:`Timing` says which (``periods``: the command delay in macro steps, 0 for the
Gauss-Seidel master). :func:`timed_setup` hands it to the planner inside the plant setup
(:class:`TimedSetup`): :func:`rigs.plan.reference.simulate_sampled` then runs
:func:`simulate_delayed`, the same sampled loop with the command computed from ``x_k``
applied over ``[t_{k+n}, t_{k+n+1})`` (the first command until then, as a Jacobi master
and the emulator's hold do), so every candidate the planner simulates (the energy margin's
impact runs, the ladders, the Fig. 10 preference, the robust search's corner robots) meets
the delay it will run under.

**Why a delay makes tau1 chatter** (measured, docs/model.md "Timing"): after impact the
energy term of (18), ``-K_ef (E - E_f*) dtheta``, is a velocity loop whose gain is
``K_ef dtheta^2`` (dE/d(dtheta) = dtheta). Sampled at ``h`` and delayed by ``n`` periods
the loop ``v_{k+1} = v_k - a v_{k-n}`` with ``a = h K_ef dtheta^2`` is stable only for
``a < 2 sin(pi / (2 (2n + 1)))`` (:func:`energy_gain_limit`: 2 without delay, 1 with one
period, 0.618 with two). The default plan's K_ef = 4 at the impact's 25.7 rad/s gives
a = 2.6: beyond even the Gauss-Seidel limit while dtheta is above 22.4 rad/s (~80 ms after
impact), and beyond the one-period limit until it falls below 15.8 rad/s (~0.15 s), in
which tau1 rings at a period of four steps between the slew limits.
:func:`energy_loop_gain` is that ``a``.

So :func:`plan_for_timing` plans a delayed loop first with the K_ef rungs whose ``a``
stays inside the limit (:func:`stable_kefs`), and with the whole ladder only when that
plan fails a requirement (a robot whose motors saturate after impact never has the
loop's linear gain: the heavy one keeps K_ef = 4 smooth under the delay and needs it for
the shoulder range); its candidates are judged with one full reversal of tau1 to spare
(:func:`timed_spec`), so a late command on a HIL link does not take the plan past its
limit. The nominal timing plans as before, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from fmu_src.model.control import control_law, polynomial
from fmu_src.model.dynamics import saturate
from fmu_src.model.integrate import rk4, substeps
from fmu_src.model.kinematics import club_head
from fmu_src.model.params import PlantSetup
from fmu_src.model.stops import stop_energy, stop_torque
from rigs.cosim.core import compiled_core
from rigs.cosim.results import step_count, to_array
from rigs.plan.reference import SimulationError

#: The master's coupling orders (:data:`rigs.cosim.master.COUPLINGS`'s names) and the
#: command delay [periods] each adds.
COUPLING_PERIODS = {"gauss-seidel": 0, "jacobi": 1}

#: The delay [periods] a HIL link adds on a perfect network: the robot holds a command
#: until its next tick (docs/hil-wire-format.md; :data:`rigs.hil.latency.LINK_PERIODS`).
HIL_PERIODS = 1


@dataclass(frozen=True)
class Timing:
    """The timing of the loop a plan runs in: the master's ``coupling`` and a declared loop
    ``delay`` [periods of the macro step] on top of it (a HIL link: :data:`HIL_PERIODS`)."""

    coupling: str = "gauss-seidel"
    delay: int = 0

    def __post_init__(self):
        if self.coupling not in COUPLING_PERIODS:
            raise ValueError(f"coupling = {self.coupling!r}: one of "
                             f"{', '.join(COUPLING_PERIODS)}")
        if not (isinstance(self.delay, int) and 0 <= self.delay <= 100):
            raise ValueError(f"loop delay = {self.delay!r} periods: an integer in 0 .. 100")

    @property
    def periods(self) -> int:
        """The command delay [macro steps] of the loop: the coupling's plus the declared."""
        return COUPLING_PERIODS[self.coupling] + self.delay

    @property
    def nominal(self) -> bool:
        """True for the sampled reference's own timing (Gauss-Seidel, no delay)."""
        return self.periods == 0

    def describe(self) -> str:
        extra = f" + {self.delay} period(s) of loop delay" if self.delay else ""
        return f"{self.coupling}{extra}: the command acts {self.periods} period(s) late"


#: The sampled reference's own timing.
NOMINAL = Timing()


def run_timing(coupling: str = "gauss-seidel", hil: bool = False) -> Timing:
    """The :class:`Timing` of a ``golfrig swing`` run: its ``coupling`` and, through the HIL
    link (``hil``), the link's :data:`HIL_PERIODS`."""
    return Timing(coupling, HIL_PERIODS if hil else 0)


class TimedSetup(PlantSetup):
    """A :class:`fmu_src.model.params.PlantSetup` whose loop applies each command
    ``timing.periods`` periods late (:func:`timed_setup`). The FMUs' parameters are the
    setup's fields, unchanged; :func:`rigs.plan.reference.simulate_sampled` asks
    ``delay`` and runs :meth:`simulate`."""

    timing: Timing = NOMINAL

    @property
    def delay(self) -> int:
        """Periods each command acts late (0: the sampled reference's timing)."""
        return self.timing.periods

    def simulate(self, pc, pm, **kw):
        """:func:`simulate_delayed` of this setup (``kw``: :func:`simulate_delayed`'s)."""
        return simulate_delayed(pc, pm, self, self.delay, **kw)


def timed_setup(setup, timing: Timing | None):
    """``setup`` for a loop of ``timing``: a :class:`TimedSetup` when it delays the
    command, else ``setup`` itself (None or the nominal timing: the planner's runs stay
    the compiled sampled reference's, bit for bit)."""
    if timing is None or timing.nominal:
        return setup
    s = TimedSetup(*setup)
    s.timing = timing
    return s


class _Stopped(Exception):
    pass


def simulate_delayed(pc, pm, setup, delay: int, *, h=1e-3, t_end=6.0, t0=0.0, x0=None,
                     plant=None, progress=None, stop=None, core="auto") -> np.ndarray:
    """The sampled reference (:func:`rigs.plan.reference.simulate_sampled`: law on ``x_k``,
    saturation on the true plant ``plant``, ideal motors, RK4 substeps, the same rows) with
    the command computed from ``x_k`` applied over ``[t_{k+delay}, t_{k+delay+1})``; the
    first command acts until then (a Jacobi master gives the plant ``u_0`` twice). A row's
    ``tau1_cmd``, ``tau2_cmd`` are the commands the plant is given on that step (as the
    master records them). The controller's own state (its previous command, fix 5's slew
    box) is its own last output, as in the controller FMU. ``delay = 1`` is the Jacobi
    master's loop (``golfrig swing --coupling jacobi`` equals it to the bit in every
    column) and a HIL link's on a perfect network.

    On the compiled core (``core="auto"``: :func:`rigs.cosim.core.compiled_core`) the law
    and the plant step are its C functions, one call each per step (~10 us a step, 6x the
    one-call loop of the undelayed reference); ``core=None`` the readable Python
    functions. ``stop(row)`` and ``progress(k, n)`` as :func:`simulate_sampled`'s. Raises
    :class:`rigs.plan.reference.SimulationError` (with the rows so far) when the state
    stops being finite."""
    if not (isinstance(delay, int) and delay >= 0):
        raise ValueError(f"delay = {delay!r} periods must be an integer >= 0")
    if isinstance(core, str):
        core = compiled_core()[0] if core == "auto" else None
    pp = pm if plant is None else plant
    p_step = pp if pp.motor_lag == 0.0 else pp._replace(motor_lag=0.0)
    n_steps, nsub = step_count(t0, t_end, h), substeps(h, setup.h_int_max)
    if core is not None:
        poly = core.polynomial(pc, pm)
        law, plant_step = core.control_values, core.plant_step

        def step(x, t1, t2):
            return plant_step(x, (0.0, 0.0), t1, t2, p_step, h, nsub)[0]
    else:
        poly = polynomial(pc, pm)

        def law(th1, th2, dth1, dth2, pc, pm, poly, prev):
            return tuple(control_law(th1, th2, dth1, dth2, pc, pm, poly, prev))

        def step(x, t1, t2):
            return rk4(x, t1, t2, p_step, h, nsub)
    x = (setup.theta1_0, setup.theta2_0, setup.dtheta1_0, setup.dtheta2_0) if x0 is None \
        else tuple(x0)
    rows, line, prev = [], [], None
    hypot, isfinite = math.hypot, math.isfinite
    try:
        for k in range(n_steps + 1):
            t = t0 + k * h
            th1, th2, dth1, dth2 = x
            tau1, tau2, theta, dtheta, E, E_star, phase, comp, over = law(
                th1, th2, dth1, dth2, pc, pm, poly, prev)[:9]
            prev = (tau1, tau2, h)
            line.append((tau1, tau2))
            c1, c2 = line[0]
            if len(line) > delay:
                line.pop(0)
            t1, t2, _ = saturate(c1, c2, pp)
            _, _, vx, vy = club_head(th1, th2, dth1, dth2, pp)
            row = (t, th1, th2, dth1, dth2, c1, c2, t1, t2, stop_torque(th2, dth2, pp),
                   theta, dtheta, E, E_star, stop_energy(th2, pp), phase, comp, over,
                   hypot(vx, vy), vx)
            rows.append(row)
            if k == n_steps or (stop is not None and stop(row)):
                raise _Stopped
            try:
                x = step(x, c1, c2)
            except (ValueError, OverflowError) as exc:
                raise SimulationError(f"state diverged in the step from t = {t:.6g} s: "
                                      f"{exc}", to_array(rows)) from exc
            if not all(map(isfinite, x)):
                raise SimulationError(f"state not finite at t = {t + h:.6g} s: {x}",
                                      to_array(rows))
            if progress is not None:
                progress(k + 1, n_steps)
    except _Stopped:
        pass
    return to_array(rows)


def energy_gain_limit(periods: int) -> float:
    """The largest ``a`` for which ``v_{k+1} = v_k - a v_{k-n}`` (a velocity loop of gain
    ``a / h`` sampled at ``h`` and delayed ``n = periods`` steps) is stable:
    ``2 sin(pi / (2 (2n + 1)))`` (2 for n = 0, 1 for n = 1, 0.618 for n = 2; the roots of
    ``z^(n+1) - z^n + a`` reach the unit circle at ``z = exp(+-j pi / (2n + 1))``)."""
    if not (isinstance(periods, int) and periods >= 0):
        raise ValueError(f"periods = {periods!r}: an integer >= 0")
    return 2.0 * math.sin(math.pi / (2.0 * (2 * periods + 1)))


def energy_loop_gain(pc, pm, h: float) -> float:
    """``a = h K_ef dtheta_i^2`` of the post-impact energy term right after impact, with
    ``dtheta_i = v_x / (l1 + l2)`` the pseudo link's speed the plan asks for: the loop of
    :func:`energy_gain_limit` (module docstring)."""
    return h * pc.K_ef * _impact_rate(pc, pm) ** 2


def _impact_rate(pc, pm) -> float:
    return pc.v_x / (pm.l1 + pm.l2)


#: The smoothness margin a plan for a delayed loop keeps [in full +-limit reversals of
#: tau1, 2 tau1_max of total variation each]: the planner judges its candidates against
#: ``smooth_tv_max`` less this (:func:`timed_spec`). A HIL link is one period late only
#: while every command arrives in time; a late command makes it two, and a plan at the
#: edge of the one-period loop is past it then (measured on the light robot: the plan
#: that passes one period with 8 N.m to spare, K_ef = 2, has 1,192 N.m of tau1 variation
#: under one period and 1,773 under two).
TV_MARGIN_REVERSALS = 1.0


def timed_spec(spec, timing: Timing | None, pm):
    """The requirements the planner judges its candidates by under ``timing``: ``spec``
    itself for the nominal timing, else with the smoothness limit lowered by
    :data:`TV_MARGIN_REVERSALS` full reversals of tau1 (``pm.tau1_max``)."""
    if timing is None or timing.nominal:
        return spec
    tv = spec.smooth_tv_max - TV_MARGIN_REVERSALS * 2.0 * pm.tau1_max
    return replace(spec, smooth_tv_max=max(tv, 0.0))


#: The share of :func:`energy_gain_limit` a plan for a delayed loop may use a priori: the
#: roots of ``z^2 - z + a`` (one period) have modulus sqrt(a), so 0.9 of the limit still
#: decays (|z| = 0.95 a step). The ladder's K_ef = 2 and 4 are 1.3 and 2.6 times the
#: one-period limit at 27 m/s on the named robots, the table's 0.7604 is 0.5 of it.
GAIN_SHARE = 0.9


def stable_kefs(kefs, pc, pm, h: float, timing: Timing | None) -> tuple:
    """The K_ef rungs of ``kefs`` whose post-impact energy loop (:func:`energy_loop_gain`
    at ``pc.v_x``) stays inside :data:`GAIN_SHARE` of :func:`energy_gain_limit` for
    ``timing``'s delay (all of them for the nominal timing)."""
    if timing is None or timing.nominal:
        return tuple(kefs)
    a_max = GAIN_SHARE * energy_gain_limit(timing.periods)
    w2 = _impact_rate(pc, pm) ** 2
    return tuple(k for k in kefs if h * k * w2 <= a_max)


def plan_for_timing(plan_swing, pc, pm, setup, *, timing: Timing | None, kefs, h=1e-3, **kw):
    """``plan_swing(pc, pm, setup, h=h, kefs=..., timing=timing, **kw)``
    (:func:`rigs.plan.planner.plan_swing`, handed in: the planner imports this module) for
    a loop of ``timing``. Under a delay, first with the K_ef rungs the delay keeps stable
    (:func:`stable_kefs`: the linear bound of the post-impact energy loop); only when that
    plan fails a requirement, again with the whole ladder ``kefs``, and the better of the
    two (fewer failed requirements, the first on a tie) is returned. Why both: on a robot
    whose follow-through the motors can carry (the light one) the stiff rungs ring under
    the delay (the plan that passes one period with K_ef = 2 fails two: 1,737 N.m of tau1
    variation, against 958 with K_ef = 0.7604); on one whose motors saturate after impact
    (the heavy one) the loop never has that gain, K_ef = 4 stays smooth under two periods
    (713 N.m) and it is what keeps the follow-through inside the shoulder range (332 deg
    at K_ef = 0.7604). The nominal timing plans once, with ``kefs``, as before."""
    stable = stable_kefs(kefs, pc, pm, h, timing)
    r = plan_swing(pc, pm, setup, h=h, kefs=stable, timing=timing, **kw)
    if r.plan.passed or stable == tuple(kefs):
        return r
    full = plan_swing(pc, pm, setup, h=h, kefs=tuple(kefs), timing=timing, **kw)
    return full if len(full.plan.failed) < len(r.plan.failed) else r


def timed(setup, spec, timing: Timing | None, pm) -> tuple:
    """``(setup, spec)`` for the planner under ``timing`` (:func:`rigs.plan.planner.plan_swing`'s
    ``timing``): every run with its coupling and delay (:func:`timed_setup`), every
    candidate judged with the smoothness margin (:func:`timed_spec`); both unchanged for
    the nominal timing."""
    return timed_setup(setup, timing), timed_spec(spec, timing, pm)


def robust_for_timing(plan_robust, pc, pm, setup, uncertainty, *, timing: Timing | None,
                      spec, given=(), h=1e-3, **kw):
    """``plan_robust(pc, pm, setup, uncertainty, h=h, spec=spec, given=given, **kw)``
    (:func:`rigs.plan.knob_search.plan_robust`, handed in) for a loop of ``timing``: every
    run delayed and the candidates judged with the smoothness margin (:func:`timed`).
    Under a delay and unless the user gave K_ef, the search first keeps ``pc.K_ef`` (the
    table's 0.7604: inside the delayed energy loop's limit, :func:`stable_kefs`) and
    searches K_ef too only when that plan fails a requirement, as :func:`plan_for_timing`
    does with the ladders' rungs; the better of the two is returned. The nominal timing
    searches once, as before."""
    setup, spec = timed(setup, spec, timing, pm)
    given = set(given)
    if (timing is None or timing.nominal or "K_ef" in given
            or not stable_kefs((pc.K_ef,), pc, pm, h, timing)):
        return plan_robust(pc, pm, setup, uncertainty, h=h, spec=spec, given=given, **kw)
    r = plan_robust(pc, pm, setup, uncertainty, h=h, spec=spec, given=given | {"K_ef"}, **kw)
    if r.plan.passed:
        return r
    full = plan_robust(pc, pm, setup, uncertainty, h=h, spec=spec, given=given, **kw)
    return full if len(full.plan.failed) < len(r.plan.failed) else r
