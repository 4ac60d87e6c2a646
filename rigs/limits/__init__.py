"""The optimal-control oracle: the best swing a robot can do (issue 22, ``golfrig limits``).

    plant     the plant of fmu_src.model on CasADi symbols (one copy, tested to 1e-12)
    problem   the swing as a multiple-shooting NLP (IPOPT): v_max and the optimal swing
    guess     IPOPT's first guess, a crude swing rolled out on fmu_src's plant
    binding   which constraints bind at the optimum, by the requirements' names
    replay    the optimum's commands replayed on fmu_src's plant step at 1 ms
    report    the answer as JSON, text, CSV and a figure
    verdict   a failed swing's verdict: infeasible for the robot, or a planner shortfall
    plan_out  the optimum as a plan file for the feedforward + PD (golfrig experiment)
    optimal_style  the plan style 'optimal': the oracle with headroom for the PD, capped at
              the request, as a plan (golfrig swing --plan-style optimal, rigs.cli.optimal_style)

May import fmu_src.model, rigs.outputs and rigs.verify (the requirements' thresholds), and
CasADi (the optional ``limits`` extra); nothing above (plan, plants, campaign, cli).
docs/limits.md has the formulation and the numbers.
"""
