"""rigs.verify.requirements on constructed result arrays: each requirement passes on a swing that
meets it and fails, by its own name, on one that does not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src.model.params import DEG, controller_params, plant_params
from rigs.cosim.results import DTYPE
from rigs.verify.requirements import SwingSpec, evaluate, failures, format_verdicts, passed

H = 1e-3


def good_swing(pc, pm, n=5001):
    """A constructed swing: impact at 1 s at exactly v_x, settled on theta_f from 2 s."""
    d = np.zeros(n, dtype=DTYPE)
    t = np.arange(n) * H
    d["time"] = t
    d["theta"] = np.where(t < 2.0, 4.0 * (t - 1.0), pc.theta_f)
    d["theta"][t >= 2.0] = pc.theta_f
    d["v_head_x"] = pc.v_x
    d["dtheta1"] = np.where(t < 2.0, 1.0, 0.0)
    d["theta1"] = np.clip(d["theta"], -3.0, 3.0)
    d["tau1"] = 50.0 * np.sin(2.0 * math.pi * t)  # peak slew 314 N.m/s, far below 2e4
    d["tau2"] = 5.0
    d["tau_st"] = 0.0
    return d


@pytest.fixture
def setup():
    return controller_params(), plant_params()


def test_constructed_good_swing_passes_everything(setup):
    pc, pm = setup
    v = evaluate(good_swing(pc, pm), pc, pm)
    assert passed(v), format_verdicts(v)  # every requirement holds by construction
    assert [x.name for x in v] == ["speed", "finish", "torque_limits", "slew",
                                   "tau1_smoothness", "shoulder_range", "stop_peak"]
    assert all(x.margin > 0 for x in v)  # a pass has a positive margin


@pytest.mark.parametrize("name, spoil", [
    ("speed", lambda d, pc, pm: d["v_head_x"].__imul__(1.006)),           # +0.6 % > 0.5 %
    ("finish", lambda d, pc, pm: d["theta"].__setitem__(slice(-1, None), 1.0)),
    ("torque_limits", lambda d, pc, pm: d["tau2"].__setitem__(slice(None), 10.5)),
    ("slew", lambda d, pc, pm: d["tau1"].__setitem__(3000, d["tau1"][3000] + 25.0)),
    # six full +-100 N.m reversals in the downswing (top at 0 s, impact at 1 s), slew
    # 1,885 N.m/s inside the drive's limit: only the smoothness fails
    ("tau1_smoothness", lambda d, pc, pm: d["tau1"].__setitem__(
        slice(None), pm.tau1_max * np.cos(6.0 * math.pi * d["time"]))),
    ("shoulder_range", lambda d, pc, pm: d["theta1"].__setitem__(50, -195.0 * DEG)),
    ("stop_peak", lambda d, pc, pm: d["tau_st"].__setitem__(700, -301.0)),
])
def test_each_violation_fails_by_its_name(setup, name, spoil):
    pc, pm = setup
    d = good_swing(pc, pm)
    spoil(d, pc, pm)
    v = evaluate(d, pc, pm)
    assert failures(v) == [name]  # exactly the spoiled requirement fails
    bad = next(x for x in v if x.name == name)
    assert bad.margin < 0 or not math.isfinite(bad.margin)  # a fail has no positive margin
    line = next(ln for ln in format_verdicts(v).splitlines() if name in ln)
    assert line.startswith("FAIL")  # the report names it


def test_late_settling_and_no_impact_fail(setup):
    pc, pm = setup
    d = good_swing(pc, pm)
    d["dtheta2"][d["time"] < 4.2] = 1.0  # still moving at 4.2 s: settled after 4 s
    v = {x.name: x for x in evaluate(d, pc, pm)}
    assert not v["finish"].passed and abs(v["finish"].value - 4.2) < 1.5 * H
    d = good_swing(pc, pm)
    d["theta"] = -1.0  # never crosses 0 upward
    v = {x.name: x for x in evaluate(d, pc, pm)}
    assert not v["speed"].passed and "no impact" in v["speed"].text
    # literal mode is not held to the slew limits (the paper's law has none)
    names = [x.name for x in evaluate(d, pc, pm, SwingSpec(check_slew=False))]
    assert "slew" not in names and "tau1_smoothness" not in names


def _tube(d, **kw):
    from rigs.verify.requirements import Funnel

    t = d["time"][::10]
    return Funnel("tube_theta", "theta", tuple(t), tuple(d["theta"][::10]), unit="rad", **kw)


def test_funnel_inside_and_outside_its_tube(setup):
    pc, pm = setup
    d = good_swing(pc, pm)
    spec = SwingSpec(funnels=(_tube(d, atol_t=0.01, atol=0.02),))
    v = evaluate(d, pc, pm, spec)
    assert [x.name for x in v][-2:] == ["stop_peak", "tube_theta"]  # after the others
    tube = v[-1]
    # its own reference: inside; the closest approach to the edge is the value tolerance
    # where theta is flat (the time tolerance only widens the tube where theta moves)
    assert tube.passed and tube.value == 0.0 and abs(tube.margin - 0.02) < 1e-9
    d["theta"][(d["time"] > 2.5) & (d["time"] < 2.6)] += 0.05  # a 0.05 rad bump, flat part
    tube = evaluate(d, pc, pm, spec)[-1]
    # outside by the bump less the tube's half width (flat there: no time widening)
    assert tube.passed is False and abs(tube.value - 0.03) < 1e-9 and tube.margin < 0
    assert "leaves the tube" in tube.text
    assert failures(evaluate(d, pc, pm, spec)) == ["tube_theta"]


def test_funnel_time_tolerance_absorbs_a_small_delay(setup):
    pc, pm = setup
    d = good_swing(pc, pm)
    ref = _tube(d, atol_t=0.012, atol=1e-3, t_stop=1.9)  # the ramp, before the finish step
    late = d.copy()
    late["theta"] = np.interp(d["time"] - 0.01, d["time"], d["theta"])  # 10 ms late
    # a 10 ms delay of the 4 rad/s ramp is 0.04 rad: inside a 12 ms time tolerance, far
    # outside the 1 mrad value tolerance alone
    assert evaluate(late, pc, pm, SwingSpec(funnels=(ref,)))[-1].passed
    tight = _tube(d, atol_t=0.0, atol=1e-3, t_stop=1.9)
    assert evaluate(late, pc, pm, SwingSpec(funnels=(tight,)))[-1].passed is False


@pytest.mark.parametrize("kw, words", [
    (dict(signal="thetta"), "signal = 'thetta' is not a result column"),
    (dict(atol=-1.0), "atol = -1.0"),
    (dict(atol=0.0, rtol=0.0), "no width"),
    (dict(t_start=2.0, t_stop=1.0), "impossible window"),
    (dict(time=(0.0, 0.0), values=(1.0, 1.0)), "times must increase"),
])
def test_funnel_bad_settings_name_the_setting(kw, words):
    from rigs.verify.requirements import Funnel

    base = dict(name="tube", signal="theta", time=(0.0, 1.0), values=(0.0, 1.0), atol=0.1)
    with pytest.raises(ValueError, match=words):
        Funnel(**{**base, **kw})


def test_slew_on_a_hil_link_is_judged_per_robot_step_between_fresh_samples(setup):
    """A late state repeats the previous sample (a deadline overrun); the robot moved its
    torque at its slew limit on each of its own steps, so the jump to the next fresh
    sample spans two steps and is no violation, while a real two-step jump between
    consecutive robot steps still is."""
    pc, pm = setup
    d = good_swing(pc, pm)
    step = pm.tau1_rate_max * H  # the most one robot step may move tau1 [N.m]
    # a ramp at the limit through row 100, flat at +-tau1_max before and after
    d["tau1"] = np.clip((np.arange(len(d)) - 100.0) * step, -pm.tau1_max, pm.tau1_max)
    ticks = np.arange(len(d))
    d["tau1"][100] = d["tau1"][99]  # row 100 repeats the state of row 99
    ticks[100] = ticks[99]
    by_row = {v.name: v for v in evaluate(d, pc, pm)}["slew"]
    by_tick = {v.name: v for v in evaluate(d, pc, pm, ticks=ticks)}["slew"]
    assert not by_row.passed and by_row.value == pytest.approx(2 * step / H)
    assert by_tick.passed and by_tick.value == pytest.approx(step / H)
    d["tau1"][300:] -= 2 * step  # a fresh sample one robot step on, two steps' worth away
    worse = {v.name: v for v in evaluate(d, pc, pm, ticks=ticks)}["slew"]
    assert not worse.passed and worse.value == pytest.approx(2 * step / H)
