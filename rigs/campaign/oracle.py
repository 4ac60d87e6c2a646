"""The oracle's verdict on a campaign's failed cases (issue 22 item 3): impossible or short?

``golfrig campaign --oracle`` (``run_campaign(..., oracle=True)``) adds the column
:data:`ORACLE` to ``results.csv``: for each case that FAILed, on golfrig's own robot (its
plant or the HIL emulator of it) under the energy controller in planned mode, the text of
:func:`rigs.limits.verdict.judge` -- ``infeasible: v_max = 24.1 m/s within the shoulder
range`` (no swing of that robot meets the request: the planner is not to blame) or
``feasible up to 29.3 m/s: planner shortfall`` -- or ``n/a: ...`` naming why the oracle
does not speak to the case (a vendor plant, a real robot, the tracking controller, literal
mode, a run shorter than the finish's deadline); empty for a passing case. Each distinct
(robot, theta_f) is solved once per run (:class:`rigs.limits.verdict.OracleCache`: v_max
does not depend on the requested speed);
a solve takes 1-2 min, which is why the campaign asks only on ``--oracle``, while ``golfrig
swing`` asks by default when it fails. ``report.md`` gets a section listing the verdicts.

The column is absent without ``--oracle``; a results file of either layout resumes
(:func:`read_done`), the cells of the other layout kept or left empty.
"""

from __future__ import annotations

import json
from pathlib import Path

from rigs.campaign.report import read_results, write_csv
from rigs.outputs.atomic import atomic_write_text

ORACLE = "oracle"


def oracle_columns(cols: list, on: bool) -> list:
    """``results.csv``'s columns with (``on``) the oracle's last."""
    return [*cols, ORACLE] if on else list(cols)


def read_done(path: Path, cols: list):
    """:func:`rigs.campaign.report.read_results` of ``cols``, also accepting the file with
    the oracle column added or dropped (a resume with or without ``--oracle``); None when
    the file has other columns still."""
    rows = read_results(path, cols)
    if rows is not None:
        return rows
    other = cols[:-1] if cols and cols[-1] == ORACLE else [*cols, ORACLE]
    rows = read_results(path, other)
    if rows is None:
        return None
    return [{c: r.get(c, "") for c in cols} for r in rows]


def applies(case) -> str:
    """"" when the oracle can judge ``case``, else the reason it cannot."""
    run = case.run
    if run.get("controller", "energy") != "energy":
        return f"n/a: the {run['controller']} controller's robot is not its model"
    if run.get("plant", "golfrig") not in ("golfrig", "hil"):
        return "n/a: a vendor plant (the oracle knows golfrig's robot only)"
    if case.scenario.mode != "planned":
        return "n/a: literal mode (the paper's law as it is, not planned)"
    if case.scenario.t_end < case.spec.settle_by:
        return (f"n/a: the run ends at {case.scenario.t_end:g} s, before the finish's "
                f"deadline: it fails by its length")
    return ""


def annotate(camp, rows: list, cache, log=print) -> int:
    """Fill the oracle cell of every FAILed row of ``rows`` that has none, from ``cache``
    (a :class:`rigs.limits.verdict.OracleCache`); returns the number of cells filled."""
    by_key = {c.key: c for c in camp.cases}
    filled = 0
    for r in rows:
        if r.get("verdict") != "FAIL" or r.get(ORACLE):
            continue
        case = by_key[r["case"]]
        why = applies(case)
        if not why:
            sc = case.scenario
            failed = [q for q in camp.requirements if r.get(f"{q}.verdict") == "FAIL"]
            log(f"golfrig campaign: oracle for {r['case'] or '(base)'} ...")
            why = cache.verdict(sc.pm, sc.pc.v_x, sc.pc.theta_f, failed,
                                spec=case.spec)["text"]
        r[ORACLE] = why
        filled += 1
    return filled


def finish(camp, out: Path, rows: list, cols: list, log=print) -> None:
    """After the run: the oracle's cells (:func:`annotate`), ``results.csv`` rewritten with
    them, its schema given the column, and a section in ``report.md``."""
    from rigs.campaign.report import REPORT, RESULTS, SCHEMA
    from rigs.limits.verdict import OracleCache

    annotate(camp, rows, OracleCache(), log)
    write_csv(out / RESULTS, cols, rows)
    schema_path = out / SCHEMA
    if schema_path.is_file():
        schema = json.loads(schema_path.read_text())
        if ORACLE not in [f["name"] for f in schema["fields"]]:
            schema["fields"].append({"name": ORACLE, "type": "string", "description":
                                     "the optimal-control oracle on a failed case: "
                                     "infeasible (v_max below the request) or planner "
                                     "shortfall (rigs.campaign.oracle)"})
            atomic_write_text(schema_path, json.dumps(schema, indent=2) + "\n")
    judged = [r for r in rows if r.get(ORACLE)]
    lines = ["", "## The oracle on the failed cases", "",
             "`golfrig limits` (optimal control) on each failed case's robot: is the request "
             "impossible, or did the planner fall short? (rigs.campaign.oracle)", ""]
    lines += ["| case | oracle |", "|---|---|"] + [
        f"| `{r['case'] or '(base)'}` | {r[ORACLE]} |" for r in judged] if judged else [
        "No case failed."]
    report = out / REPORT
    if report.is_file():
        atomic_write_text(report, report.read_text().rstrip("\n") + "\n" + "\n".join(lines)
                          + "\n")
