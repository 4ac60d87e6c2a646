"""Warm-started planning in a campaign (issue 26 item 1, ``[planning] warm = true``).

A campaign of many robots plans each from scratch: the full planner costs hundreds of
sampled runs a case (docs/throughput.md). With ``warm = true`` it runs in two phases:

1. **Anchors, planned in full.** The cases the warm path covers (an energy controller on
   golfrig's plant, planned, :func:`rigs.plan.warm.not_warmable` None) are grouped by
   everything a plan depends on but the robot (:func:`group_key`: the controller's
   parameters, hence the speed and the given gains, the style, the timing and coupling,
   the uncertainty set, the oracle's proofs, the start, the run length and the
   requirements). In each group :func:`choose_anchors` picks ``anchors`` cases in the
   robots' normalised parameters: farthest-point seeds moved to their clusters' medoids
   (ties to the earlier case), so the anchors spread over the family and each sits among
   the robots it serves. They, and every case the warm path does not cover, run as usual (full plan,
   judged through the FMUs), spread over the processes.
2. **Every other case warm-started** from its nearest anchors (:func:`anchor_plans`: the
   ``tries`` nearest whose full plan met every requirement on the model and, with an
   uncertainty set, is robust), :func:`rigs.plan.warm.plan_warm`: E_margin re-solved on
   the batch core, one full check with every requirement (and every corner); a check that
   fails falls back to the full planner. Then judged through the FMUs as every case is.

Why anchors chosen from the campaign's own cases, in a phase of their own, and not a plan
store filled as cases finish: which plan a case starts from must not depend on which
worker finished first, so the same file gives the same ``results.csv`` on 1 and on N
processes (``seconds`` aside) and on a resume (the anchors are chosen from all the
campaign's cases; an anchor already in ``results.csv`` is planned again for its plan,
its row kept). A plan map shipped with the package would cost no anchor at run time but
covers only the robots and speeds it was made for; the anchors cover whatever family the
file draws. Each row says how it was planned: ``plan_path`` (warm | full; "" where the
planner does not run) and ``plan_runs`` (the swings the planning ran, the warm starts
tried included). The plans live in this run's own dict, not in module state.
"""

from __future__ import annotations

import math

from rigs.campaign.executors import run_local

#: Lloyd rounds that move the farthest-point anchors to their clusters' medoids.
MEDOID_ROUNDS = 5

#: results.csv's columns of a warm-planned campaign (after ``figure``).
PLAN_COLUMNS = ("plan_path", "plan_runs")


def with_plan_columns(cols: list, on: bool) -> list:
    """``results.csv``'s columns with (``on``) :data:`PLAN_COLUMNS` after ``figure``."""
    if not on:
        return list(cols)
    i = cols.index("figure") + 1
    return [*cols[:i], *PLAN_COLUMNS, *cols[i:]]


def plan_fields() -> list:
    """The schema's fields of :data:`PLAN_COLUMNS` (``results.schema.json``)."""
    return [{"name": "plan_path", "type": "string", "description":
             "how the case was planned: warm (from its nearest anchor's plan) or full "
             "(the full planner); empty where the planner does not run"},
            {"name": "plan_runs", "type": "integer", "description":
             "the swings the planning ran (the warm starts tried included)"}]


def warmable(case) -> bool:
    """Whether the warm path covers ``case`` (module docstring)."""
    from rigs.plan.warm import not_warmable  # the planner's modules: only when used

    return ((case.run["controller"], case.run["plant"]) == ("energy", "golfrig")
            and not_warmable(case.scenario) is None)


def group_key(case) -> str:
    """Everything the case's plan depends on but its robot (the controller's model)."""
    sc = case.scenario
    return repr((sc.pc, sc.h, sc.t_end, sc.timing, tuple(sc.uncertainty), sc.style,
                 tuple(sorted(sc.given)), sorted((sc.proven or {}).items()), sc.setup,
                 case.spec))


def _vectors(cases) -> list[list[float]]:
    """Each case's model parameters scaled by the group's range of each (constant ones
    left out): the distance the anchors are chosen and found by."""
    rows = [[float(v) for v in c.scenario.model] for c in cases]
    cols = [j for j in range(len(rows[0])) if max(r[j] for r in rows) > min(r[j] for r in rows)]
    span = {j: max(r[j] for r in rows) - min(r[j] for r in rows) for j in cols}
    return [[r[j] / span[j] for j in cols] for r in rows]


def _dist(a, b) -> float:
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def _seeds(vec, k: int) -> list[int]:
    """Farthest-point sampling: the robot nearest the mean, then each time the one
    farthest from those chosen (ties to the earlier); at most ``k``."""
    mean = [sum(col) / len(vec) for col in zip(*vec)]
    chosen = [min(range(len(vec)), key=lambda i: (_dist(vec[i], mean), i))]
    near = [_dist(v, vec[chosen[0]]) for v in vec]
    while len(chosen) < min(k, len(vec)):
        nxt = max(range(len(vec)), key=lambda i: (near[i], -i))
        if near[nxt] <= 0.0:
            break  # every robot left is an anchor's twin
        chosen.append(nxt)
        near = [min(d, _dist(v, vec[nxt])) for d, v in zip(near, vec)]
    return chosen


def _medoids(vec, seeds, rounds: int = MEDOID_ROUNDS) -> list[int]:
    """Lloyd rounds from ``seeds``: each robot to its nearest anchor, each anchor moved to
    the robot nearest its cluster's mean (a central robot, not the family's edge, which
    the farthest-point seeds are and where the planner fails most). Deterministic."""
    chosen = list(seeds)
    for _ in range(rounds):
        cluster = {a: [] for a in chosen}
        for i, v in enumerate(vec):
            cluster[min(chosen, key=lambda a: (_dist(v, vec[a]), a))].append(i)
        moved = []
        for a in chosen:
            mean = [sum(vec[i][j] for i in cluster[a]) / len(cluster[a])
                    for j in range(len(vec[a]))]
            m = min(cluster[a], key=lambda i: (_dist(vec[i], mean), i))
            moved.append(m if m not in moved else a)
        if moved == chosen:
            break
        chosen = moved
    return chosen


def choose_anchors(cases, per_group: int) -> dict:
    """``{case index: (anchor indices, nearest first)}`` for every warm-path case of
    ``cases`` (an anchor maps to ``()``), by group (:func:`group_key`): ``per_group``
    medoids of the group's robots (:func:`_seeds`, then :func:`_medoids`). Deterministic:
    depends on the cases alone."""
    groups = {}
    for c in cases:
        if warmable(c):
            groups.setdefault(group_key(c), []).append(c)
    out = {}
    for members in groups.values():
        vec = _vectors(members)
        chosen = _medoids(vec, _seeds(vec, per_group))
        for i, c in enumerate(members):
            if i in chosen:
                out[c.index] = ()
            else:
                order = sorted(chosen, key=lambda a: (_dist(vec[i], vec[a]), a))
                out[c.index] = tuple(members[a].index for a in order)
    return out


def usable(plan) -> bool:
    """An anchor's plan a warm start may begin from: it met every requirement on the model
    and is robust where it was judged on corners."""
    return plan is not None and plan.passed and plan.robust is not False


def anchor_plans(order, plans: dict, tries: int) -> tuple:
    """The ``tries`` nearest usable plans of the anchors ``order`` (nearest first)."""
    return tuple(p for p in (plans.get(a) for a in order) if usable(p))[:tries]


def run_warm(camp, todo, fmus: dict, processes: int, record, *, mapping=None, log=None,
             should_stop=None) -> dict:
    """Run the cases ``todo`` of ``camp`` in the two phases (module docstring), calling
    ``record(result)`` once per case; returns ``{"phase1": n, "phase2": n, "anchors": n,
    "usable": n}``: the cases run in each phase (phase 1: the anchors, those the warm
    path does not cover, anchors already done planned again for their plans), the
    anchors, and those a warm start may begin from."""
    cfg = camp.planning
    order = choose_anchors(camp.cases, cfg["anchors"])
    todo_ix = {c.index for c in todo}
    need = {a for c in todo for a in order.get(c.index, ())}  # anchors a case starts from
    first = [c for c in camp.cases if (c.index in todo_ix and order.get(c.index) in ((), None))
             or (c.index in need and c.index not in todo_ix)]
    plans = {}

    def keep(r):
        plans[r["index"]] = r.pop("plan", None)
        if r["index"] in todo_ix:
            record(r)

    run_local(first, fmus, max(1, min(processes, len(first))), keep, mapping=mapping,
              log=log, should_stop=should_stop, warm={c.index: () for c in first},
              batch=True)
    anchors = [i for i, o in order.items() if o == ()]
    ok = sum(usable(plans.get(i)) for i in anchors)
    if log is not None:
        log(f"golfrig campaign: warm starts: {len(anchors)} anchor(s) planned in full, {ok} "
            f"usable (every requirement met, robust where judged on corners)")
    second = [c for c in todo if order.get(c.index)]
    warm = {c.index: anchor_plans(order[c.index], plans, cfg["tries"]) for c in second}
    if second:
        run_local(second, fmus, max(1, min(processes, len(second))),
                  lambda r: (r.pop("plan", None), record(r)), mapping=mapping, log=log,
                  should_stop=should_stop, warm=warm, batch=True)
    return {"phase1": len(first), "phase2": len(second), "anchors": len(anchors),
            "usable": ok}
