"""What the experiment learns over trial swings (issue 23 items 3-4): the feedforward learned
from the PD's effort (rigs.experiment.ilc), the plan's final push re-planned on a robot
model (rigs.experiment.replan), and Fig. 12 from the master's real wiring.

The learning tests run a short swing on fmu_src.model's own plant step and tracking law
(the equations the FMUs carry), a robot heavier than the model; the wiring test runs the
real FMUs through the master.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fmu_src.model.integrate import plant_step
from fmu_src.model.kinematics import club_head
from fmu_src.model.params import plant_params, tracking_params
from fmu_src.model.signals import CONTROLLER_INPUTS
from fmu_src.model.tracking import Plan, tracking_law
from rigs.cosim.master import cosimulate
from rigs.experiment.diagram import edges, mermaid
from rigs.experiment.ilc import learn_step
from rigs.experiment.replan import _impact_index, final_push

ROOT = Path(__file__).resolve().parents[2]
H = 1e-3
MODEL = plant_params(variant="heavy")
ROBOT = MODEL._replace(m2=MODEL.m2 * 1.2, I2=MODEL.I2 * 1.2)  # the club 20 % heavier


def _model_run(n, tau, x0):
    """A plan: the model's own run under the torques ``tau(k)`` from ``x0``."""
    x, lag, rows = x0, (0.0, 0.0), []
    for k in range(n):
        u1, u2 = tau(k)
        rows.append((k * H, u1, u2, *x))
        x, lag, _ = plant_step(x, lag, u1, u2, MODEL, H, 1)
    return Plan(*(tuple(float(v) for v in c) for c in zip(*rows)), ())


def _trial(plan, tp, p):
    """One swing of the robot ``p`` under feedforward + PD on ``plan``: a results-like
    array of the measured joint state per step."""
    x, lag = (plan.th1[0], plan.th2[0], plan.dth1[0], plan.dth2[0]), (0.0, 0.0)
    out = np.zeros(len(plan.t), dtype=[(n, float) for n in ("time", "theta1", "theta2",
                                                            "dtheta1", "dtheta2")])
    for k, t in enumerate(plan.t):
        out[k] = (t, *x)
        u = tracking_law(t, *x, plan, tp)
        x, lag, _ = plant_step(x, lag, u.tau1, u.tau2, p, H, 1)
    return out


def test_learned_feedforward_reduces_the_tracking_error():
    # a 0.4 s swing of the shoulder and wrist; the robot's club is 20 % heavier than the
    # plan's model, so FF + PD lags it; three trials of learning take out most of the error
    plan = _model_run(400, lambda k: (30.0 * np.sin(k * H * 8.0), 3.0 * np.sin(k * H * 11.0)),
                      (0.0, 0.0, 0.0, 0.0))
    tp = tracking_params(Kp1=200.0, Kd1=10.0, Kp2=20.0, Kd2=1.0)
    errs, sent = [], plan
    for _ in range(4):
        d = _trial(sent, tp, ROBOT)
        errs.append(float(np.sqrt(np.mean((d["theta1"] - plan.th1) ** 2
                                          + (d["theta2"] - plan.th2) ** 2))))
        sent = learn_step(sent, d, tp, t_learn=1.0)
    # ILC: each trial's error below the last, the fourth well under the first (measured
    # 1.74e-2, 1.24e-2, 9.2e-3, 7.7e-3 rad); the references are never touched, the torques
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.6 * errs[0], errs
    assert sent.th1 == plan.th1 and sent.dth2 == plan.dth2
    assert ("ilc.trials", "4", "") in sent.header


def test_final_push_reaches_the_plan_speed_on_the_robot_model():
    # a plan whose push is a shoulder bang at (1 - 0.2) tau1_max up to impact
    plan = _model_run(600, lambda k: (80.0, 5.0), (-2.5, -1.0, 0.0, 0.0))
    k_imp = _impact_index(plan, MODEL)
    v_plan = club_head(plan.th1[k_imp], plan.th2[k_imp], plan.dth1[k_imp], plan.dth2[k_imp],
                       MODEL)[2]
    robot = MODEL._replace(m2=MODEL.m2 * 1.1, I2=MODEL.I2 * 1.1)
    new = final_push(plan, robot, MODEL, 0.2, v_plan, H)
    head = {k: float(v) for k, v, _ in new.header}
    k_s = round(head["plan.final_push_from"] / H)
    # it starts inside the bang, commands the full limit from there, and the robot model's
    # run of it hits at the plan's speed (bisection on whole samples: within 0.5 %)
    assert 0 < k_s < k_imp and new.tau1[k_s] == MODEL.tau1_max and plan.tau1[k_s] == 80.0
    assert new.th1[:k_s] == plan.th1[:k_s]
    assert abs(head["plan.final_push_vx"] / v_plan - 1.0) < 5e-3
    # the rows are the robot model's own run: replaying its torques reproduces them
    x, lag = (new.th1[k_s], new.th2[k_s], new.dth1[k_s], new.dth2[k_s]), (0.0, 0.0)
    for k in range(k_s, k_s + 20):
        x, lag, _ = plant_step(x, lag, new.tau1[k], new.tau2[k], robot, H, 1)
        assert abs(x[0] - new.th1[k + 1]) < 1e-12 and abs(x[1] - new.th2[k + 1]) < 1e-12
    # a robot that equals the model needs no push: the latest start is the bang's end
    same = final_push(plan, MODEL, MODEL, 0.2, v_plan, H)
    assert round(float(dict((k, v) for k, v, _ in same.header)["plan.final_push_from"])
                 / H) >= k_imp - 1


def test_block_diagram_lists_every_real_connection(built_fmus, vendor):
    from rigs.plants.mapping import load_mapping

    ssd = ROOT / "tests" / "fixtures" / "vendor_plant" / "acme_arm.ssd"
    mapping = load_mapping(ssd)
    for plant, mp in ((built_fmus["plant"], None), (vendor[2], mapping)):
        res = cosimulate(plant, built_fmus["tracking"], t_end=0.005, h=H, mapping=mp)
        assert res.error is None, res.error
        w = set(res.wiring)
        # every controller input is fed by the plant output the mapping names (golfrig's
        # own name without one), both torques go back, nothing else is fed to a slave
        for s in CONTROLLER_INPUTS:
            src = mp.outputs[s.name].name if mp is not None else s.name
            assert ("plant", src, "controller", s.name) in w
        for s in ("tau1", "tau2"):
            dst = mp.inputs[s].name if mp is not None else s
            assert ("controller", s, "plant", dst) in w
        fed = [c for c in w if c[2] != "master"]
        assert len(fed) == len(CONTROLLER_INPUTS) + 2
        text = mermaid(res.wiring, res.meta, "plan_sent.csv")
        for src, dst, labels in edges(res.wiring, "plan_sent.csv"):
            assert f"{src} -- " in text and f"--> {dst}" in text
            assert all(lb in text for lb in labels)
