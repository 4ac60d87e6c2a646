"""Plans for the timing they run under (issue 21 item 4, rigs/plan/timing.py): the delayed
sampled loop, the energy loop's stability limit, and a plan made for one period of delay
that keeps tau1 smooth under it where the Gauss-Seidel plan does not."""

from __future__ import annotations

import numpy as np
import pytest

from rigs.hil.latency import simulate_with_delay
from rigs.plan import timing
from rigs.plan.planner import KEF_LADDER, plan_swing
from rigs.plan.reference import impact_speed, simulate_sampled
from rigs.plan.scenarios import paper_scenario, swing_spec
from rigs.verify.requirements import evaluate

H = 1e-3


def test_timing_periods_and_checks():
    assert timing.NOMINAL.periods == 0 and timing.NOMINAL.nominal
    assert timing.Timing("jacobi").periods == 1
    assert timing.run_timing("gauss-seidel", hil=True).periods == timing.HIL_PERIODS == 1
    assert timing.Timing("jacobi", 2).periods == 3
    with pytest.raises(ValueError, match="coupling"):
        timing.Timing("parallel")
    with pytest.raises(ValueError, match="loop delay"):
        timing.Timing("jacobi", -1)


def test_delayed_loop_is_the_reference_and_the_latency_loop():
    sc = paper_scenario("planned", gains={"E_margin": 1.0})
    pc, pm, setup = sc.pc, sc.pm, sc.setup
    # no delay: the compiled sampled reference's rows to the last bit (one loop, one maths)
    a = timing.simulate_delayed(pc, pm, setup, 0, h=H, t_end=0.8)
    b = simulate_sampled(pc, pm, setup, h=H, t_end=0.8)
    assert all(np.array_equal(a[c], b[c]) for c in a.dtype.names)
    # one period: the HIL derivation's delayed loop (readable Python functions), bit for bit
    d = timing.simulate_delayed(pc, pm, setup, 1, h=H, t_end=0.8)
    e = simulate_with_delay(pc, pm, setup, H, 0.8, 1)
    assert all(np.array_equal(d[c], e[c]) for c in ("theta1", "dtheta2", "tau1", "E_star"))
    # the plant is given the command of the step before (u_0 twice, as a Jacobi master)
    assert d["tau1_cmd"][0] == d["tau1_cmd"][1] == e["tau1_cmd"][0]
    assert np.array_equal(d["tau1_cmd"][1:], e["tau1_cmd"][:-1])
    assert np.array_equal(d["tau1"], np.clip(d["tau1_cmd"], -pm.tau1_max, pm.tau1_max))
    # the planner's runs take the delay from the setup it is handed
    ts = timing.timed_setup(setup, timing.Timing("jacobi"))
    assert tuple(ts) == tuple(setup) and ts.delay == 1
    assert timing.timed_setup(setup, timing.NOMINAL) is setup
    f = simulate_sampled(pc, pm, ts, h=H, t_end=0.8)
    assert all(np.array_equal(d[c], f[c]) for c in d.dtype.names)
    assert impact_speed(pc, pm, ts, H) != impact_speed(pc, pm, setup, H)


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_energy_gain_limit_is_where_the_delayed_velocity_loop_turns_unstable(n):
    a = timing.energy_gain_limit(n)

    def radius(gain):  # roots of z^(n+1) - z^n + a: v_{k+1} = v_k - a v_{k-n}
        return max(abs(np.roots([1.0, -1.0] + [0.0] * (n - 1) + [gain] if n else
                                [1.0, gain - 1.0])))
    # stable just below the limit, unstable just above (the limit is the unit circle)
    assert radius(0.99 * a) < 1.0 < radius(1.01 * a)


def test_a_plan_for_one_period_of_delay_keeps_tau1_smooth_under_it():
    """The default swing (light robot, 27 m/s) planned on the model alone (no robust
    search: the timing is what is tested), once for the Gauss-Seidel master and once for
    one period of delay (as golfrig swing --plant hil), each then swung with one period of
    delay; the plan for the delay also with two (a late command on the link)."""
    sc = paper_scenario("planned")
    spec = swing_spec(sc)
    one = timing.run_timing("gauss-seidel", hil=True)

    def planned(t):
        return timing.plan_for_timing(plan_swing, sc.pc, sc.pm, sc.setup, h=H, spec=spec,
                                      kefs=KEF_LADDER, uncertainty=(), timing=t
                                      ).plan.apply(sc.pc)

    def verdicts(pc, n):
        d = timing.simulate_delayed(pc, sc.pm, sc.setup, n, h=H, t_end=4.5)
        return {v.name: v for v in evaluate(d, pc, sc.pm, spec)}

    pc0, pc1 = planned(None), planned(one)
    v0, v1 = verdicts(pc0, 1), verdicts(pc1, 1)
    # the Gauss-Seidel plan's post-impact energy loop is beyond the one-period limit, and
    # tau1 rings under the delay (the failure the timing is for: this test can fail)
    assert timing.energy_loop_gain(pc0, sc.pm, H) > timing.energy_gain_limit(1)
    assert not v0["tau1_smoothness"].passed
    # the plan for the delay meets every requirement under it, with the planner's margin
    # on the smoothness (one full reversal of tau1 below the limit)
    assert all(v.passed for v in v1.values()), [v.text for v in v1.values() if not v.passed]
    assert v1["tau1_smoothness"].value <= (spec.smooth_tv_max - 2.0 * sc.pm.tau1_max
                                           * timing.TV_MARGIN_REVERSALS)
    # the stiff rungs the delay drops a priori (K_ef = 2 and 4 ring under it on this robot)
    assert timing.energy_loop_gain(pc1, sc.pm, H) < timing.energy_gain_limit(1)
    # and with one period more (a command late on the link) tau1 stays smooth
    v2 = verdicts(pc1, 2)
    assert v2["tau1_smoothness"].passed, v2["tau1_smoothness"].text
