"""Iterative learning control of the feedforward: the PD's effort of one trial swing moved
into the next trial's feedforward (issue 23, item 3).

A swing is the same motion from the same start state every time, so what the PD had to add
on one trial (the model's error, the friction, the torque constants, what the latency
compensation misses) is, to first order, what it will have to add on the next. The update
(feedback-error learning, the PD as the learning operator) on the sent plan's torque
columns, per joint ``i`` and sample ``k``:

    tau_ff,i[k] <- clip(tau_ff,i[k] + GAIN * Q(tau_pd,i)[k + lead], +-tau_i_max)

- ``tau_pd`` is the PD part of the measured trial's commands, recomputed by the tracking
  law on the recorded measurements (:func:`pd_effort`, the FMU's own
  :func:`fmu_src.model.tracking.tracking_law`);
- the lead: the PD reacts to an error the feedforward should have prevented one loop
  latency earlier; the experiment passes the robot's (1 ms command delay + 2 ms lag + 1 ms
  sensor delay + 2.04 ms speed estimate: 6 ms), :data:`LEAD` (5 ms) is the default. With a
  2 ms lead the learning grew the PD's effort from trial to trial (heavy club on a 130 N.m
  shoulder: the wrist's RMS PD torque 2.7 -> 50 N.m in 8 trials); with 5 ms and ``Q``
  it stayed within 2.7-3.9 N.m over 6 trials;
- ``Q`` a zero-phase moving average over :data:`WINDOW` samples (21 ms): the noise of the
  encoders and the speed estimate does not repeat and is not learned;
- ``GAIN`` (:data:`GAIN`, 0.5): half of the effort per trial;
- learned only up to the plan's impact plus :data:`LEARN_AFTER_IMPACT`: the impact and the
  stops after it are not a motion the feedforward should copy.

:func:`rigs.experiment.run.learned_trials` runs the trials (:func:`learn_step` between
them) and :func:`trial_record` keeps each one's record (:class:`Trial`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fmu_src.model.tracking import Plan, tracking_law

#: the learning gain [1]: the share of one trial's PD effort moved into the feedforward
GAIN = 0.5
#: the lead [s] of the learning (the loop's latency, rounded to whole steps)
LEAD = 5e-3
#: the zero-phase filter's length [samples] (a moving average: 21 ms at 1 ms)
WINDOW = 21
#: learning stops this long [s] after the plan's impact
LEARN_AFTER_IMPACT = 0.01


@dataclass(frozen=True)
class Trial:
    """One trial swing of the learning: its hitting speed and the PD's effort."""

    index: int            # 1, 2, ... (1: the plan as sent)
    vx_impact: float      # m/s
    pd_rms1: float        # N.m, RMS PD torque of the shoulder up to the plan's impact
    pd_rms2: float        # N.m, same for the wrist
    note: str = ""        # what changed before this trial
    reported: bool = False  # the experiment reports this trial (the closest to the plan)

    def as_dict(self) -> dict:
        return dict(index=self.index, vx_impact=self.vx_impact, pd_rms1=self.pd_rms1,
                    pd_rms2=self.pd_rms2, note=self.note, reported=self.reported)


def pd_effort(data, plan: Plan, tp) -> tuple[np.ndarray, np.ndarray]:
    """The PD part ``(tau1_pd, tau2_pd)`` [N.m] of the tracking law at each row of the
    measured ``data`` (a :mod:`rigs.cosim.results` array) against ``plan``, before the limit."""
    rows = [tracking_law(float(t), float(a), float(b), float(c), float(d), plan, tp)
            for t, a, b, c, d in zip(data["time"], data["theta1"], data["theta2"],
                                     data["dtheta1"], data["dtheta2"])]
    return (np.array([r.tau1_pd for r in rows]), np.array([r.tau2_pd for r in rows]))


def smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Zero-phase moving average of ``x`` over ``window`` samples (odd; edges held)."""
    if window <= 1:
        return np.asarray(x, dtype=float)
    half = window // 2
    xp = np.pad(np.asarray(x, dtype=float), (half, half), mode="edge")
    return np.convolve(xp, np.ones(2 * half + 1) / (2 * half + 1), mode="valid")


def learn_step(plan: Plan, data, tp, t_learn: float, *, gain: float = GAIN,
               lead: float = LEAD, window: int = WINDOW) -> Plan:
    """The next trial's plan: ``plan``'s torque columns plus the learned part of trial
    ``data``'s PD effort (module docstring), up to ``t_learn`` [s]; the references and the
    time column unchanged, the header noting the trial as ``ilc.trials``."""
    t = np.asarray(plan.t)
    n = len(t)
    h = float(t[1] - t[0])
    shift = round(lead / h)
    pd = pd_effort(data, plan, tp)
    out = []
    for ff, e, lim in ((plan.tau1, pd[0], tp.tau1_max), (plan.tau2, pd[1], tp.tau2_max)):
        full = np.full(n, float(e[-1]) if len(e) else 0.0)
        full[:min(n, len(e))] = e[:n]
        led = np.concatenate([full[shift:], np.full(shift, full[-1])]) if shift else full
        corr = gain * smooth(led, window)
        corr[t > t_learn] = 0.0
        out.append(tuple(float(v) for v in np.clip(np.asarray(ff) + corr, -lim, lim)))
    head = [row for row in plan.header if row[0] != "ilc.trials"]
    done = next((int(v) for k, v, _ in plan.header if k == "ilc.trials"), 0)
    head.append(("ilc.trials", str(done + 1), ""))
    return Plan(plan.t, out[0], out[1], plan.th1, plan.th2, plan.dth1, plan.dth2, tuple(head))


def trial_record(index: int, data, plan: Plan, tp, t_impact_plan: float, vx: float,
                 note: str = "") -> Trial:
    """The :class:`Trial` of a measured swing ``data`` against the plan it ran with."""
    pd1, pd2 = pd_effort(data, plan, tp)
    pre = np.asarray(data["time"]) <= t_impact_plan
    if not pre.any():
        return Trial(index, vx, math.nan, math.nan, note)
    return Trial(index, vx, float(np.sqrt(np.mean(pd1[pre] ** 2))),
                 float(np.sqrt(np.mean(pd2[pre] ** 2))), note)
