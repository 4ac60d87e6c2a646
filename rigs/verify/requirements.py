"""Verdicts on a swing: one PASS/FAIL per requirement (issue 10, item 5).

:func:`evaluate` reads a :mod:`rigs.cosim.results` array (any rig: co-simulation, references,
hardware in the loop) with the controller parameters ``pc`` and the plant model ``pm``
and returns one :data:`Verdict` per requirement of :class:`SwingSpec`:

======================  ================================================================
name                    passes when
======================  ================================================================
``speed``               |v_x at impact / v_x requested - 1| <= ``speed_rel`` (0.5 %)
``finish``              settled (|theta - theta_f| < ``settle_theta``, both joint speeds
                        < ``settle_speed``) from a time <= ``settle_by - settle_margin``
                        (4 s - 0.5 s) and until the end
``torque_limits``       every applied |tau1| <= tau1_max, |tau2| <= tau2_max (pm's)
``slew``                every step's change of each applied torque <= tau*_rate_max * h
                        (on a HIL link per robot step between fresh samples: ``ticks``)
``shoulder_range``      theta1_min <= theta1 <= theta1_max every sample (pm's range)
``stop_peak``           the largest |joint-stop torque| <= ``stop_peak_factor`` times the
                        wrist's tau2_max (5 x 10 N.m), or ``stop_peak_max`` if given
``<funnel name>``       one per :class:`Funnel` of ``SwingSpec.funnels`` (none by default):
                        a signal stays inside the tolerance tube ("funnel") around a
                        reference trajectory, with a time and a value tolerance
======================  ================================================================

Issue 21 item 6, requirements a robotics engineer would sign: the stop torque is borne by
the wrist's drive train, so its limit scales with that drive (a gearbox's momentary peak
rating is typically 2-5 times its rated torque: 5 x tau2_max); the finish must be settled
half a second before its deadline, not at it by luck; tau1's smoothness is judged from the
top of the backswing through the follow-through to the settled finish (one full reversal
to accelerate and one to brake; 1200 N.m of variation: 800 for the downswing and 400 for
the braking), not only to impact.

``margin`` is positive when the requirement holds (limit minus value, or value minus
limit for a lower bound), in ``unit``. The family sweep (``benchmarks/family_sweep.py``)
decides success with exactly this function, and so do ``golfrig swing`` (through
:func:`rigs.plan.scenarios.run_swing`) and ``golfrig campaign``.

The funnel comparison is the one of the Modelica regression tools: pyfunnel (LBNL's
``funnel`` library, the comparison Buildings/BuildingsPy use) builds the tube around the
reference from an absolute time tolerance and absolute/relative value tolerances and
returns the test signal's distance outside it at each of its samples; :func:`funnel_verdict`
turns that into a Verdict (value: the largest distance outside the tube, limit 0; margin:
the smallest distance to the tube's boundary while inside, minus the largest excursion
when outside).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from rigs.verify.metrics import at_crossing, impact, settle_time, torque_smoothness

Verdict = namedtuple("Verdict", "name passed value limit margin unit text")
Verdict.__doc__ = """One requirement's outcome: ``passed`` (True, False, or None when the
run cannot judge it, e.g. a finish after the run's end), the measured ``value``
and the ``limit`` it is compared with, ``margin`` (> 0 when passed) in ``unit``, and a
one-line ``text`` saying what was measured."""

DEG = 180.0 / math.pi


@dataclass(frozen=True)
class SwingSpec:
    """Thresholds of the swing requirements (defaults: issue 10's acceptance)."""

    speed_rel: float = 5e-3        # 1, |v_x error| at impact (0.5 %)
    settle_theta: float = 0.05     # rad, |theta - theta_f| when settled
    settle_speed: float = 0.05     # rad/s, both joint speeds when settled
    settle_by: float = 4.0         # s, the finish's deadline: settled from then to the end
    settle_margin: float = 0.5     # s, settled at least this long before settle_by
    torque_tol: float = 1e-9       # N.m, round-off allowed on the torque limits
    slew_tol: float = 1e-9         # N.m per step, round-off allowed on the slew limits
    stop_peak_factor: float = 5.0  # 1, largest joint-stop torque in multiples of tau2_max
    stop_peak_max: float = 0.0     # N.m, an absolute stop-torque limit instead (0: factor)
    smooth_full_max: int = 2       # 1, full +-limit reversals of tau1, top to settled
    smooth_tv_max: float = 1200.0  # N.m, total variation of tau1, top to settled
    smooth_follow: bool = True     # judge tau1 through the follow-through (False: the
                                   # downswing only, top to impact, as issue 10 did)
    check_slew: bool = True        # False for literal mode (the paper's law has no slew
                                   # limits): then neither the slew nor the smoothness
    funnels: tuple = ()            # Funnel requirements (tolerance tubes), judged in order

    def stop_limit(self, pm) -> float:
        """The largest joint-stop torque allowed on the robot ``pm`` [N.m]:
        ``stop_peak_max`` if given, else ``stop_peak_factor`` times its wrist's tau2_max."""
        return self.stop_peak_max or self.stop_peak_factor * pm.tau2_max


@dataclass(frozen=True)
class Funnel:
    """A tolerance tube around a reference trajectory of one result column.

    ``time``/``values``: the reference (increasing times, s; values in the signal's unit);
    ``atol_t``: the time tolerance (s, the tube's half width along t); ``atol``: the value
    tolerance (signal unit); ``rtol``: a value tolerance relative to the reference's range
    (max - min), added as pyfunnel's ``rtoly``; ``t_start``/``t_stop``: judge only this
    window of the run (default: the overlap of the run and the reference)."""

    name: str
    signal: str
    time: tuple
    values: tuple
    atol_t: float = 0.0
    atol: float = 0.0
    rtol: float = 0.0
    t_start: float | None = None
    t_stop: float | None = None
    unit: str = ""

    def __post_init__(self):
        from rigs.cosim.results import NAMES

        if self.signal not in NAMES:
            raise ValueError(f"funnel {self.name!r}: signal = {self.signal!r} is not a result "
                             f"column; known: {list(NAMES)}")
        if len(self.time) != len(self.values) or len(self.time) < 2:
            raise ValueError(f"funnel {self.name!r}: the reference needs >= 2 (time, value) "
                             f"pairs of equal length; got {len(self.time)} times and "
                             f"{len(self.values)} values")
        t = np.asarray(self.time, dtype=float)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(self.values))):
            raise ValueError(f"funnel {self.name!r}: the reference holds a non-finite value")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError(f"funnel {self.name!r}: the reference times must increase")
        for k in ("atol_t", "atol", "rtol"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"funnel {self.name!r}: {k} = {v!r}; allowed a number >= 0")
        if self.atol == 0.0 and self.rtol == 0.0:
            raise ValueError(f"funnel {self.name!r}: atol = rtol = 0 is a tube of no width; "
                             f"give atol > 0 or rtol > 0")
        a, b = self.t_start, self.t_stop
        if a is not None and b is not None and b <= a:
            raise ValueError(f"funnel {self.name!r}: impossible window t_stop = {b!r} <= "
                             f"t_start = {a!r}")


#: The default thresholds (issue 10's acceptance, issue 21 item 6's requirements).
DEFAULT_SPEC = SwingSpec()

#: Issue 10's thresholds, before issue 21 item 6 (a finish at its deadline, a fixed
#: 300 N.m stop limit, tau1's smoothness in the downswing only), kept to compare with.
ISSUE10_SPEC = SwingSpec(settle_margin=0.0, stop_peak_max=300.0, smooth_full_max=1,
                         smooth_tv_max=800.0, smooth_follow=False)


def _speed(data, pc, spec):
    hit = impact(data)
    if hit is None:
        return Verdict("speed", False, math.nan, spec.speed_rel * 100.0, -math.inf, "%",
                       "no impact: theta never crossed 0 upward")
    vx = at_crossing(data, "v_head_x", *hit)
    err = 100.0 * (vx / pc.v_x - 1.0)
    lim = 100.0 * spec.speed_rel
    return Verdict("speed", abs(err) <= lim, err, lim, lim - abs(err), "%",
                   f"v_x at impact {vx:.3f} m/s for {pc.v_x:g} m/s requested "
                   f"({err:+.2f} %)")


def _finish(data, pc, spec):
    t_s = settle_time(data, pc.theta_f, spec.settle_theta, spec.settle_speed)
    t_end = float(data["time"][-1])
    if not math.isfinite(t_s) and t_end < spec.settle_by:
        return Verdict("finish", None, math.nan, spec.settle_by, math.nan, "s",
                       f"not judged: the run ends at {t_end:g} s, before settle_by = "
                       f"{spec.settle_by:g} s")
    if not math.isfinite(t_s):
        err = float(data["theta"][-1] - pc.theta_f)
        return Verdict("finish", False, math.nan, spec.settle_by, -math.inf, "s",
                       f"not settled at the end (t = {t_end:g} s): theta - theta_f = "
                       f"{err:+.3f} rad, speeds {data['dtheta1'][-1]:+.3f}, "
                       f"{data['dtheta2'][-1]:+.3f} rad/s")
    if t_end < spec.settle_by:  # too short to show it stays settled: not judged
        return Verdict("finish", None, t_s, spec.settle_by, math.nan, "s",
                       f"not judged: the run ends at {t_end:g} s, before settle_by = "
                       f"{spec.settle_by:g} s (settled from {t_s:.3f} s)")
    lim = spec.settle_by - spec.settle_margin
    return Verdict("finish", t_s <= lim, t_s, lim, lim - t_s, "s",
                   f"settled on theta_f from {t_s:.3f} s to the end (deadline "
                   f"{spec.settle_by:g} s with a {spec.settle_margin:g} s margin)")


def _torque(data, pm, spec):
    r1 = float(np.max(np.abs(data["tau1"]))) - pm.tau1_max
    r2 = float(np.max(np.abs(data["tau2"]))) - pm.tau2_max
    worst = max(r1, r2)
    return Verdict("torque_limits", worst <= spec.torque_tol, worst, 0.0, 0.0 - worst, "N.m",
                   f"peak |tau1| - tau1_max = {r1:+.3g}, peak |tau2| - tau2_max = {r2:+.3g}")


def _slew(data, pm, spec, ticks=None):
    h = float(np.median(np.diff(data["time"]))) if len(data) > 1 else math.nan
    if len(data) < 2:
        return Verdict("slew", True, 0.0, 0.0, 0.0, "N.m/s", "fewer than two samples")
    if ticks is None:  # one robot step per row
        d1 = float(np.max(np.abs(np.diff(data["tau1"]))))
        d2 = float(np.max(np.abs(np.diff(data["tau2"]))))
    else:  # per robot step between successive fresh samples (a repeated one is skipped)
        t = np.asarray(ticks, dtype=float)
        rows = np.concatenate(([0], np.flatnonzero(np.diff(t) > 0.0) + 1))  # fresh ones
        gap = np.diff(t[rows])
        if len(rows) < 2:
            return Verdict("slew", True, 0.0, 0.0, 0.0, "N.m/s", "fewer than two samples")
        d1 = float(np.max(np.abs(np.diff(data["tau1"][rows])) / gap))
        d2 = float(np.max(np.abs(np.diff(data["tau2"][rows])) / gap))
    ok = (d1 <= pm.tau1_rate_max * h + spec.slew_tol
          and d2 <= pm.tau2_rate_max * h + spec.slew_tol)
    # value, limit and margin of the joint nearer its limit, in N.m/s (a margin within the
    # round-off the check allows is 0)
    slew, lim = max(((d1 / h, pm.tau1_rate_max), (d2 / h, pm.tau2_rate_max)),
                    key=lambda s: s[0] / s[1])
    margin = lim - slew if abs(lim - slew) > spec.slew_tol / h else 0.0
    return Verdict("slew", ok, slew, lim, margin, "N.m/s",
                   f"peak slew {d1 / h:.4g} N.m/s (shoulder, limit {pm.tau1_rate_max:g}), "
                   f"{d2 / h:.4g} N.m/s (wrist, limit {pm.tau2_rate_max:g})")


def _range(data, pm):
    lo, hi = float(np.min(data["theta1"])), float(np.max(data["theta1"]))
    m = min(lo - pm.theta1_min, pm.theta1_max - hi) * DEG
    return Verdict("shoulder_range", m >= 0.0, (lo * DEG, hi * DEG),
                   (pm.theta1_min * DEG, pm.theta1_max * DEG), m, "deg",
                   f"shoulder used {lo * DEG:.1f} .. {hi * DEG:.1f} deg, allowed "
                   f"{pm.theta1_min * DEG:.0f} .. {pm.theta1_max * DEG:.0f}")


def _stop(data, pm, spec):
    peak = float(np.max(np.abs(data["tau_st"])))
    lim = spec.stop_limit(pm)
    how = ("" if spec.stop_peak_max else
           f" ({spec.stop_peak_factor:g} x the wrist's {pm.tau2_max:g} N.m)")
    touched = "" if peak > 0.0 else ": the stops were not touched"
    return Verdict("stop_peak", peak <= lim, peak, lim, lim - peak, "N.m",
                   f"largest joint-stop torque {peak:.1f} N.m, limit {lim:g} N.m{how}{touched}")


def _tube(x, y, xr, yr, f: Funnel):
    """pyfunnel's errors (distance outside the tube at each test sample) and the tube's
    lower and upper bounds interpolated at the test samples."""
    import tempfile

    import pyfunnel

    with tempfile.TemporaryDirectory(prefix="golfrig-funnel-") as d:
        status = pyfunnel.compareAndReport([float(v) for v in xr], [float(v) for v in yr],
                                           [float(v) for v in x], [float(v) for v in y],
                                           outputDirectory=d, atolx=f.atol_t, atoly=f.atol,
                                           rtoly=f.rtol)
        if status != 0:
            raise RuntimeError(f"pyfunnel status {status}")

        def load(name):
            a = np.loadtxt(f"{d}/{name}.csv", delimiter=",", skiprows=1, ndmin=2)
            return a[:, 0], a[:, 1]
        ex, err = load("errors")
        lx, ly = load("lowerBound")
        ux, uy = load("upperBound")
    return np.interp(x, ex, err), np.interp(x, lx, ly), np.interp(x, ux, uy)


def funnel_verdict(data, f: Funnel) -> Verdict:
    """The :class:`Funnel` requirement ``f`` on a result array (see the module docstring)."""
    t = np.asarray(data["time"], dtype=float)
    y = np.asarray(data[f.signal], dtype=float)
    tr = np.asarray(f.time, dtype=float)
    yr = np.asarray(f.values, dtype=float)
    lo = max(t[0], tr[0], -math.inf if f.t_start is None else f.t_start)
    hi = min(t[-1], tr[-1], math.inf if f.t_stop is None else f.t_stop)
    keep = (t >= lo - 1e-12) & (t <= hi + 1e-12)
    if keep.sum() < 2:
        return Verdict(f.name, None, math.nan, 0.0, math.nan, f.unit,
                       f"not judged: the run ({t[0]:g} .. {t[-1]:g} s) and the reference / "
                       f"window ({lo:g} .. {hi:g} s) share fewer than two samples")
    x, y = t[keep], y[keep]
    if not np.all(np.isfinite(y)):
        return Verdict(f.name, False, math.nan, 0.0, -math.inf, f.unit,
                       f"{f.signal} is not finite in the window")
    # the reference over the same span (pyfunnel compares equal x ranges): its own
    # samples inside, interpolated at the test's first and last time
    inner = (tr > x[0]) & (tr < x[-1])
    xr = np.concatenate(([x[0]], tr[inner], [x[-1]]))
    yrr = np.concatenate(([np.interp(x[0], tr, yr)], yr[inner], [np.interp(x[-1], tr, yr)]))
    err, low, up = _tube(x, y, xr, yrr, f)
    worst = float(np.max(err))
    k = int(np.argmax(err))
    if worst > 0.0:
        return Verdict(f.name, False, worst, 0.0, -worst, f.unit,
                       f"{f.signal} leaves the tube by {worst:.4g} {f.unit} at t = "
                       f"{x[k]:.4g} s (atol_t {f.atol_t:g} s, atol {f.atol:g}, rtol "
                       f"{f.rtol:g})".replace("  ", " "))
    room = np.minimum(up - y, y - low)
    j = int(np.argmin(room))
    m = float(room[j])
    return Verdict(f.name, True, 0.0, 0.0, m, f.unit,
                   f"{f.signal} inside the tube over {x[0]:g} .. {x[-1]:g} s, closest to its "
                   f"edge ({m:.4g} {f.unit}) at t = {x[j]:.4g} s")


def evaluate(data, pc, pm, spec: SwingSpec = DEFAULT_SPEC, ticks=None) -> list:
    """One :data:`Verdict` per requirement, in the order of the module's table.

    ``data``: a :mod:`rigs.cosim.results` array; ``pc``: ControllerParams (v_x, theta_f);
    ``pm``: PlantParams with the limits and the shoulder range; ``spec.funnels`` adds one
    tube verdict each, after the others. An empty array fails every requirement.
    ``ticks``: the robot step each row's sample was taken at (a HIL link's state sequence
    numbers; None: one step per row). The slew is then judged per robot step between
    fresh samples: a row that repeats a late state (a deadline overrun) is not a torque
    held for a step and then moved twice as far in the next.
    """
    if len(data) == 0:
        return [Verdict(n, False, math.nan, math.nan, -math.inf, "", "no samples")
                for n in ("speed", "finish", "torque_limits", "slew", "tau1_smoothness",
                          "shoulder_range", "stop_peak") + tuple(f.name for f in spec.funnels)]
    out = [_speed(data, pc, spec), _finish(data, pc, spec), _torque(data, pm, spec)]
    if spec.check_slew:
        out += [_slew(data, pm, spec, ticks), _smoothness(data, pc, pm, spec)]
    return (out + [_range(data, pm), _stop(data, pm, spec)]
            + [funnel_verdict(data, f) for f in spec.funnels])


def _smoothness(data, pc, pm, spec) -> Verdict:
    """Issue 10 item 2, through the follow-through (issue 21 item 6): from the top of the
    backswing to the settled finish (the run's end if it never settles), tau1 makes at most
    ``smooth_full_max`` full +-limit reversals and a total variation of at most
    ``smooth_tv_max`` (:func:`rigs.verify.metrics.torque_smoothness`). The margin [N.m] is the
    smaller of the variation left and the reversals left, each counted as the
    2 tau1_max of variation one full reversal makes."""
    k_end = None  # the downswing only
    if spec.smooth_follow:
        t_s = settle_time(data, pc.theta_f, spec.settle_theta, spec.settle_speed)
        k_end = (int(np.searchsorted(data["time"], t_s)) if math.isfinite(t_s)
                 else len(data) - 1)
    s = torque_smoothness(data, pm.tau1_max, "tau1", k_end=k_end)
    full, tv = s["full_reversals"], s["total_variation"]
    ok = full <= spec.smooth_full_max and tv <= spec.smooth_tv_max
    margin = min(spec.smooth_tv_max - tv, (spec.smooth_full_max - full) * 2.0 * pm.tau1_max)
    window = "from the top to the finish" if spec.smooth_follow else "in the downswing"
    return Verdict("tau1_smoothness", ok, tv, spec.smooth_tv_max, margin, "N.m",
                   f"tau1 {window}: {full} full reversal(s) (limit "
                   f"{spec.smooth_full_max}), total variation {tv:.0f} N.m (limit "
                   f"{spec.smooth_tv_max:.0f})")


def passed(verdicts) -> bool:
    """True when no verdict failed (a requirement not judged, ``passed is None``, does not
    fail: e.g. the finish of a run that ends before ``settle_by``)."""
    return all(v.passed is not False for v in verdicts)


def failures(verdicts) -> list:
    """The names of the failed requirements (not those left unjudged)."""
    return [v.name for v in verdicts if v.passed is False]


def _fmt(x, unit):
    if isinstance(x, tuple):
        return " .. ".join(_fmt(v, unit) for v in x)
    return "n/a" if not math.isfinite(x) else f"{x:.4g}"


def format_verdicts(verdicts) -> str:
    """One line per verdict: PASS/FAIL, name, value, limit, margin with units, and text."""
    rows = [({True: "PASS", False: "FAIL"}.get(v.passed, "N/A"), v.name, _fmt(v.value, v.unit),
             _fmt(v.limit, v.unit), _fmt(v.margin, v.unit), v.unit, v.text) for v in verdicts]
    w = [max(len(r[i]) for r in rows) for i in range(6)]
    return "\n".join(
        f"{r[0]:<4}  {r[1]:<{w[1]}}  value {r[2]:>{w[2]}}  limit {r[3]:>{w[3]}}  "
        f"margin {r[4]:>{w[4]}} {r[5]:<{w[5]}}  {r[6]}" for r in rows)
