"""How much loop delay the swing tolerates: the derivation of the HIL stub's ``max_rtt``.

A HIL loop at period ``h`` with a loop latency ``L`` (the stub's ``latency`` output: the
time from sending a command to returning a sample that reflects it) applies the torque
computed from ``x_k`` about ``n = max(1, ceil(L / h))`` periods late (the robot also holds
a command until its next tick: one period on a perfect link). Three analyses, all on the
rig's sampled loop (law on ``x_k``, zero-order hold, the equations of ``fmu_src``):

1. **Finish, linearised** (python-control): the closed loop at the finish rest point of
   :func:`rigs.verify.stability.preferred_equilibrium`, sampled with ``control.sample_system``
   (ZOH) and augmented by an ``n``-period delay line: :func:`finish_delay_margin` is the
   largest ``n`` with spectral radius < 1 for every delay up to it (``n = 0`` is the
   Gauss-Seidel loop of docs/stability.md, ``n = 1`` its Jacobi loop).
2. **Swing, frozen-time linearised**: the same margin for the loop linearised at points of
   the nominal sampled swing where that frozen loop, with the link's own one-period delay,
   is stable (:func:`frozen_delay_margins`; elsewhere the swing pumps energy by design and
   no margin exists). A frozen-time margin of a time-varying loop is indicative only.
3. **Swing, nonlinear** (:func:`swing_delay_edge`): the sampled swing simulated with an
   ``n``-period delay; the *edge* is the smallest ``n`` at which it leaves its spec (impact
   speed within :data:`SPEC_SPEED` of the undelayed swing, finish within
   :data:`SPEC_FINISH` rad of theta_f at ``t_end``).

The finish tolerates far more delay than the swing (72 against 13 periods for the planned
defaults of the robust planner): the finish margin says why a 121 ms loop never settles,
the swing phases decide the limit. :func:`derive_max_rtt` takes the largest delay inside
the spec, ``(edge - 1)`` periods, as ``max_rtt`` (the edge itself divided by the safety
factor edge/(edge-1); the frozen-time margins of (2) are of the same order and are printed
as a cross-check).
``max_late_steps`` (20) is checked the same way (:func:`burst_effect`): one burst of that
many steps at twice the limit (24 periods) keeps the swing in its spec wherever it starts
(worst +0.7 % at 0.600 s).
``python -m rigs.hil.latency`` prints the derivation; ``rigs.hil.link.DEFAULT_MAX_RTT``
holds its result and ``tests/hil/test_hil_latency.py`` recomputes it.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field

import numpy as np

from fmu_src.model.control import control_law, polynomial
from fmu_src.model.dynamics import saturate
from fmu_src.model.integrate import rk4, substeps
from rigs.cosim.results import to_array
from rigs.hil.link import DEFAULT_MAX_LATE_STEPS
from rigs.plan.reference import record, start_state
from rigs.verify import stability
from rigs.verify.metrics import swing_metrics

#: Spec of a delayed swing: impact speed within this fraction of the undelayed one [1].
SPEC_SPEED = 0.05
#: Spec of a delayed swing: |theta(t_end) - theta_f| below this [rad].
SPEC_FINISH = 0.01
#: Periods of delay the link adds on a perfect network (the robot's hold to its next tick).
LINK_PERIODS = 1


def delayed_loop_matrix(Phi, Gam, K, n: int) -> np.ndarray:
    """Transition matrix of ``x_{k+1} = Phi x_k + Gam u_{k-n}``, ``u_k = K x_k``.

    State ``(x_k, u_{k-1}, ..., u_{k-n})``; ``n = 0`` is ``Phi + Gam K``.
    """
    if not (isinstance(n, int) and n >= 0):
        raise ValueError(f"delay n = {n!r} periods must be an integer >= 0")
    if n == 0:
        return Phi + Gam @ K
    nx, m = Gam.shape
    N = nx + m * n
    M = np.zeros((N, N))
    M[:nx, :nx] = Phi
    M[:nx, nx + m * (n - 1):] = Gam           # the oldest held command acts
    M[nx:nx + m, :nx] = K                      # u_k enters the line
    for i in range(1, n):                      # and moves one slot per period
        M[nx + m * i:nx + m * (i + 1), nx + m * (i - 1):nx + m * i] = np.eye(m)
    return M


def delay_margin(A, B, K, h: float, n_max: int = 200) -> int:
    """Largest delay ``n`` [periods of ``h``] such that the sampled loop with every delay
    ``0..n`` is stable (spectral radius < 1); -1 if it is unstable without delay, ``n_max``
    if still stable there."""
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"h = {h!r} s must be a finite positive period")
    Phi, Gam = stability.zoh(A, B, h)
    for n in range(n_max + 1):
        if stability.spectral_radius(delayed_loop_matrix(Phi, Gam, K, n)) >= 1.0:
            return n - 1
    return n_max


def finish_delay_margin(pc, pm, h: float, n_max: int = 400) -> int:
    """:func:`delay_margin` of the closed loop linearised at the finish rest point."""
    cl = stability.analyse_closed_loop(pc, pm)
    return delay_margin(cl.A, cl.B, cl.K, h, n_max)


def _frozen(x, pc, pm, poly):
    x = np.asarray(x, dtype=float)
    u = np.array(stability.controller_torques(x, pc, pm, poly)[:2])
    xu = np.concatenate([x, u])
    J = stability.central_jacobian(
        lambda z: stability.plant_rhs(0.0, z[:4], z[4:], {"pm": pm}), xu,
        1e-6 * np.maximum(1.0, np.abs(xu)))
    K = stability.central_jacobian(
        lambda z: np.array(stability.controller_torques(z, pc, pm, poly)[:2]), x,
        1e-6 * np.maximum(1.0, np.abs(x)))
    return J[:, :4], J[:, 4:], K


def simulate_with_delay(pc, pm, setup, h: float, t_end: float, n: int,
                        burst=None) -> np.ndarray:
    """The sampled swing (law on ``x_k``, saturation, ZOH, ``fmu_src.model.integrate.rk4``) with the
    command computed from ``x_k`` applied over ``[t_{k+n}, t_{k+n+1})`` (the first command
    until then); rows as :func:`rigs.plan.reference.simulate_sampled`.

    ``burst = (k0, length, n_burst)``: the delay is ``n_burst`` periods on steps
    ``k0 <= k < k0 + length`` instead of ``n`` (a latency burst of the link).
    """
    k0, length, nb = burst if burst is not None else (0, 0, n)
    for v, what in ((n, "delay n"), (nb, "burst delay")):
        if not (isinstance(v, int) and v >= 0):
            raise ValueError(f"{what} = {v!r} periods must be an integer >= 0")
    keep = max(n, nb) + 1
    m, poly = substeps(h, setup.h_int_max), polynomial(pc, pm)
    x = start_state(setup)
    rows, line = [], []
    prev = None  # the controller's own state: its last command (fix 5's slew limits)
    for k in range(int(round(t_end / h)) + 1):
        out = control_law(*x, pc, pm, poly, prev)
        prev = (out.tau1, out.tau2, h)
        line.append(saturate(out.tau1, out.tau2, pm))
        d = nb if k0 <= k < k0 + length else n
        t1, t2, _ = line[max(0, len(line) - 1 - d)]
        if len(line) > keep:
            line.pop(0)
        rows.append(record(k * h, x, out, t1, t2, pm))
        x = rk4(x, t1, t2, pm, h, m)
    return to_array(rows)


def frozen_delay_margins(pc, pm, setup, h: float, t_end: float = 1.5, every: float = 5e-3,
                         n_max: int = 40) -> list[tuple[float, int]]:
    """``(t, margin)`` along the nominal swing (delay :data:`LINK_PERIODS`) at the points,
    every ``every`` [s], where the frozen loop with that delay is stable."""
    ref = simulate_with_delay(pc, pm, setup, h, t_end, LINK_PERIODS)
    poly = polynomial(pc, pm)
    stride = max(1, round(every / h))
    out = []
    for k in range(0, len(ref), stride):
        x = [ref[c][k] for c in ("theta1", "theta2", "dtheta1", "dtheta2")]
        A, B, K = _frozen(x, pc, pm, poly)
        Phi, Gam = stability.zoh(A, B, h)
        if stability.spectral_radius(delayed_loop_matrix(Phi, Gam, K, LINK_PERIODS)) >= 1.0:
            continue
        out.append((float(ref["time"][k]), delay_margin(A, B, K, h, n_max)))
    return out


def swing_delay_edge(pc, pm, setup, h: float, t_end: float, n_max: int = 30):
    """Smallest delay ``n`` [periods] at which the simulated swing leaves its spec, and the
    table ``[(n, v_impact, speed change [1], finish error [rad])]`` up to it."""
    table, v0 = [], None
    for n in range(n_max + 1):
        m = swing_metrics(simulate_with_delay(pc, pm, setup, h, t_end, n), pc.theta_f,
                          pm.tau1_max, pm.tau2_max)
        v0 = m.v_impact if v0 is None else v0
        dv = m.v_impact / v0 - 1.0
        table.append((n, m.v_impact, dv, abs(m.theta_err)))
        if not (abs(dv) <= SPEC_SPEED and abs(m.theta_err) <= SPEC_FINISH):
            return n, table
    return None, table


def burst_effect(pc, pm, setup, h: float, t_end: float, length: int, n_burst: int,
                 every: float = 0.025, t_max: float = 1.4):
    """Worst effect of one latency burst (``n_burst`` periods for ``length`` steps on top of
    the link's own :data:`LINK_PERIODS`) started every ``every`` [s] up to ``t_max``:
    ``(worst start [s], speed change [1], largest finish error [rad])``."""
    base = swing_metrics(simulate_with_delay(pc, pm, setup, h, t_end, LINK_PERIODS),
                         pc.theta_f, pm.tau1_max, pm.tau2_max).v_impact
    worst = (0.0, 0.0, 0.0)
    for k0 in range(0, round(t_max / h) + 1, max(1, round(every / h))):
        m = swing_metrics(simulate_with_delay(pc, pm, setup, h, t_end, LINK_PERIODS,
                                              (k0, length, n_burst)),
                          pc.theta_f, pm.tau1_max, pm.tau2_max)
        dv = m.v_impact / base - 1.0
        worst = ((k0 * h, dv, worst[2]) if abs(dv) > abs(worst[1]) else worst)
        worst = (worst[0], worst[1], max(worst[2], abs(m.theta_err)))
    return worst


@dataclass
class LatencyBudget:
    """The derivation of ``max_rtt`` (see the module docstring)."""

    h: float                    # period [s]
    finish_margin: int          # periods (linearised finish, python-control ZOH)
    frozen: list                # [(t [s], margin [periods])] along the swing
    edge: int | None            # periods (nonlinear sampled swing leaves its spec)
    table: list = field(default_factory=list)
    bursts: list = field(default_factory=list)  # [(length, n_burst, worst start, dv, err)]

    @property
    def max_rtt(self) -> float:
        """Largest loop latency [s] inside the spec: ``(edge - 1) * h``."""
        if self.edge is None or self.edge < 2:
            raise ValueError(f"no usable latency budget: the swing leaves its spec at a "
                             f"delay of {self.edge} periods")
        return (self.edge - 1) * self.h

    def lines(self) -> list[str]:
        fr = sorted(m for _, m in self.frozen)
        out = [f"period h = {self.h * 1e3:g} ms",
               f"finish (linearised, ZOH + delay line): stable up to {self.finish_margin} "
               f"periods = {self.finish_margin * self.h * 1e3:.0f} ms of loop delay"]
        if fr:
            out.append(f"swing, frozen-time linearisations ({len(fr)} points stable with the "
                       f"link's own {LINK_PERIODS}-period delay, t <= 1.5 s): margin min / "
                       f"median / max = {fr[0]} / {fr[len(fr) // 2]} / {fr[-1]} periods")
        for n, v, dv, e in self.table:
            out.append(f"  simulated swing, delay {n:2d} periods: v_impact {v:6.3f} m/s "
                       f"({100 * dv:+5.1f} %), finish error {e:.4f} rad")
        out.append(f"edge (speed off by > {100 * SPEC_SPEED:g} % or finish error > "
                   f"{SPEC_FINISH} rad): {self.edge} periods -> max_rtt = (edge - 1) h = "
                   f"{self.max_rtt * 1e3:g} ms")
        for length, nb, t0, dv, e in self.bursts:
            out.append(f"burst of {length} steps at {nb} periods (worst start t = {t0:.3f} s): "
                       f"speed {100 * dv:+.1f} %, finish error <= {e:.4f} rad -> "
                       f"{'inside' if abs(dv) <= SPEC_SPEED and e <= SPEC_FINISH else 'outside'}"
                       f" the spec")
        return out


def derive_max_rtt(sc=None, t_end: float | None = None, frozen: bool = True,
                   bursts=()) -> LatencyBudget:
    """The :class:`LatencyBudget` of scenario ``sc`` (default: the planned paper scenario,
    as ``golfrig swing`` runs it); ``bursts``: burst lengths [steps] to try at twice the
    derived limit (:func:`burst_effect`)."""
    from rigs.plan.scenarios import paper_scenario, plan

    if sc is None:
        sc = plan(paper_scenario("planned"), log=lambda s: None)
    T = sc.t_end if t_end is None else t_end
    edge, table = swing_delay_edge(sc.pc, sc.pm, sc.setup, sc.h, T)
    fr = frozen_delay_margins(sc.pc, sc.pm, sc.setup, sc.h) if frozen else []
    b = LatencyBudget(sc.h, finish_delay_margin(sc.pc, sc.pm, sc.h), fr, edge, table)
    nb = 2 * (edge - 1) if edge else 0
    for length in bursts:
        b.bursts.append((length, nb, *burst_effect(sc.pc, sc.pm, sc.setup, sc.h, T, length,
                                                   nb)))
    return b


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rigs.hil.latency",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--no-frozen", action="store_true",
                    help="skip the frozen-time margins along the swing (slow part)")
    ap.add_argument("--bursts", type=int, nargs="*", default=[DEFAULT_MAX_LATE_STEPS, 50],
                    metavar="STEPS", help="latency-burst lengths to try at twice max_rtt "
                    "(default: max_late_steps and 50)")
    args = ap.parse_args(argv)
    print("\n".join(derive_max_rtt(frozen=not args.no_frozen, bursts=args.bursts).lines()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
