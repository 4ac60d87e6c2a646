"""The batch core (issue 26 item 2): many swings per C call give the FMU path's tables.

``rigs.cosim.batch.run_batch`` sequences the generated C of ``fmu_src`` in the master's and
the FMUs' order; the pythonfmu FMUs through ``rigs.cosim.master.cosimulate`` are the judge.
Every column of every row must agree to 1e-12 (same macro step, same coupling), on the
model robot and on a mismatched one with everything the plant models beside the ideal
arm (friction, motor lag, encoder counts, torque-constant errors), and a swing the plant
refuses mid-way must end at the same row. Short runs (1.6 s, impact near 1 s) keep it
cheap.
"""

from __future__ import annotations

import numpy as np
import pytest

from rigs.cosim.batch import BatchSwing, run_batch
from rigs.cosim.master import cosimulate
from rigs.plan.scenarios import fmu_parameters, paper_scenario
from rigs.verify.metrics import impact

T_END = 1.6
TOL = 1e-12  # the same double operations in the same order: round-off at most


@pytest.fixture(scope="module")
def scenario():
    return paper_scenario("planned", v_x=27.0, t_end=T_END, gains={"E_margin": 1.05})


def _mismatched(pm):
    return pm._replace(m2=pm.m2 * 1.2, d1=pm.d1 * 1.5, tau_c1=0.3, tau_s1=0.4, tau_c2=0.05,
                       motor_lag=0.004, encoder_counts=4096.0, motor_constant_error1=0.03,
                       motor_constant_error2=-0.04)


def _fmu_run(fmus, sc, robot, coupling):
    pp, cp = fmu_parameters(sc)
    pp = dict(robot._asdict())
    return cosimulate(fmus["plant"], fmus["controller"], t_end=sc.t_end, h=sc.h,
                      plant_params=pp, controller_params=cp, coupling=coupling,
                      logging_on=False)


def _worst(a, b) -> float:
    assert len(a) == len(b), f"{len(a)} rows against {len(b)}"
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in a.dtype.names)


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_batch_equals_the_fmu_path(built_fmus, scenario, coupling):
    robots = (scenario.pm, _mismatched(scenario.pm))
    got = run_batch([BatchSwing.of(scenario, plant=r) for r in robots], coupling=coupling)
    for robot, b in zip(robots, got):
        ref = _fmu_run(built_fmus, scenario, robot, coupling)
        assert ref.error is None and b.status == "done" and b.error is None, (ref.error,
                                                                              b.error)
        # every column of every row, as the master's result table has them
        assert _worst(ref.data, b.data) <= TOL


def test_threads_and_chunks_change_nothing(scenario):
    swings = [BatchSwing.of(scenario, plant=scenario.pm._replace(m2=scenario.pm.m2 * f))
              for f in (0.9, 1.0, 1.1)]
    one = run_batch(swings)
    many = run_batch(swings, threads=2, chunk=2)
    for a, b in zip(one, many):
        # each swing is computed alone whatever thread or call runs it: bit for bit
        assert np.array_equal(a.data.view(np.float64), b.data.view(np.float64))


def test_stop_at_impact_keeps_the_full_runs_rows(scenario):
    full, short = (run_batch([BatchSwing.of(scenario)], stop_at_impact=s)[0]
                   for s in (False, True))
    k, _ = impact(full.data)
    # the impact's crossing is the last row pair kept: an impact search needs no more
    assert short.status == "stopped" and len(short.data) == k + 2
    assert np.array_equal(short.data.view(np.float64),
                          full.data[:k + 2].view(np.float64))


def test_a_refused_step_ends_where_the_fmus_stop(built_fmus, scenario):
    # a feather-light arm under the nominal model's torques: the speed bound breaks early
    robot = scenario.pm._replace(m1=0.01, I1=1e-4, lc1=0.01, m2=0.001, I2=1e-6, lc2=0.0,
                                 d1=0.0, d2=0.0)
    ref = _fmu_run(built_fmus, scenario, robot, "gauss-seidel")
    b = run_batch([BatchSwing.of(scenario, plant=robot)],
                  summarise=lambda d, s: len(d))[0]
    assert ref.failed == "plant" and b.status == "plant"
    assert b.steps == ref.meta["steps_done"] and b.summary == len(ref.data)
    assert "physical bound" in b.error and _worst(ref.data, b.data) <= TOL


def test_refuses_what_it_does_not_model(scenario):
    with pytest.raises(ValueError, match="sensing"):
        run_batch([BatchSwing.of(scenario, plant=scenario.pm._replace(sensor_delay=0.002))])
    with pytest.raises(ValueError, match="coupling"):
        run_batch([BatchSwing.of(scenario)], coupling="newton")


def test_head_speed_is_pythons_hypot():
    import ctypes
    import math

    from native import batch as native_batch

    rng = np.random.default_rng(26)
    x = np.concatenate((rng.normal(0.0, 30.0, 20000), rng.normal(0.0, 1e-3, 2000),
                        [0.0, -0.0, 3.0, 1e-310, 1e300, math.inf, math.nan, 5e-324]))
    y = np.concatenate((rng.normal(0.0, 30.0, 20000), rng.normal(0.0, 1e3, 2000),
                        [0.0, 4.0, -4.0, 1e-310, 1e300, 1.0, 1.0, 5e-324]))
    out = np.empty_like(x)
    P = ctypes.POINTER(ctypes.c_double)
    native_batch.load().golfrig_batch_hypot(x.ctypes.data_as(P), y.ctypes.data_as(P),
                                            out.ctypes.data_as(P), ctypes.c_long(len(x)))
    want = np.array([math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist())])
    # v_head is the plant FMU's math.hypot(v_x, v_y) bit for bit, not libm's hypot
    assert np.array_equal(out, want, equal_nan=True)
