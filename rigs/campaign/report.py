"""The outputs of a campaign (:mod:`rigs.campaign.runner`): results.csv, junit.xml, report.md and
its figures (each requirement's margin against the main axes, each failed case's swing).

Every writer takes the table's rows (dicts of strings, as in ``results.csv``) so a
resumed campaign's outputs come from the whole table, not only the cases run this time.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from rigs.outputs.atomic import atomic_path, atomic_write_text

RESULTS, JUNIT, REPORT, FIGURES = "results.csv", "junit.xml", "report.md", "figures"


def fmt_value(v) -> str:
    """An axis value as written in the case key and the table (floats as ``repr``)."""
    return repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def num(v) -> str:
    """A verdict's value, limit or margin as written in the table (``repr``: exact)."""
    if isinstance(v, (tuple, list)):
        return " .. ".join(num(x) for x in v)
    return repr(float(v))


def columns(axes, requirements) -> list:
    """The columns of ``results.csv``: the case, its axis values, its verdict, then four
    columns per requirement."""
    cols = ["case", *axes, "verdict", "error", "failed", "seconds", "figure"]
    for r in requirements:
        cols += [f"{r}.verdict", f"{r}.value", f"{r}.limit", f"{r}.margin"]
    return cols


def result_row(r: dict, figure: str = "") -> dict:
    """The CSV row of one :func:`rigs.campaign.executors.run_case` result."""
    vs = r["verdicts"]
    bad = [v for v in vs if v["passed"] is False]
    verdict = "FAIL" if bad else ("ERROR" if r["error"] else "PASS")
    row = dict(case=r["key"], **{k: fmt_value(v) for k, v in r["values"].items()},
               verdict=verdict, error=r["error"] or "", seconds=f"{r['seconds']:.3f}",
               figure=figure,
               failed=" | ".join(f"{v['name']}: {v['text']}" for v in bad))
    for v in vs:
        n = v["name"]
        row[f"{n}.verdict"] = {True: "PASS", False: "FAIL"}.get(v["passed"], "N/A")
        row[f"{n}.value"], row[f"{n}.limit"] = num(v["value"]), num(v["limit"])
        row[f"{n}.margin"] = num(v["margin"])
    return row


def read_results(path: Path, cols):
    """The complete rows of an existing results file (a row cut short by an interruption is
    dropped: its case runs again); ``None`` if the file has other columns."""
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as f:
        rd = csv.DictReader(f)
        if rd.fieldnames != cols:
            return None
        return [row for row in rd if row.get(cols[-1]) is not None]


def write_csv(path: Path, cols, rows) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def write_junit(path: Path, name: str, rows) -> None:
    """One ``<testcase>`` per campaign case; a failed case carries a ``<failure>`` with the
    failed requirements' texts, an errored one an ``<error>``."""
    fails = sum(r["verdict"] == "FAIL" for r in rows)
    errs = sum(r["verdict"] == "ERROR" for r in rows)
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<testsuite name={quoteattr(name)} tests="{len(rows)}" failures="{fails}" '
           f'errors="{errs}">']
    for r in rows:
        t = r.get("seconds") or "0"
        out.append(f'  <testcase classname={quoteattr(name)} name={quoteattr(r["case"])} '
                   f'time="{t}">')
        if r["verdict"] == "FAIL":
            msg = r["failed"] + (f" (error: {r['error']})" if r["error"] else "")
            out.append(f'    <failure message={quoteattr(msg)}>{escape(msg)}</failure>')
        elif r["verdict"] == "ERROR":
            out.append(f'    <error message={quoteattr(r["error"])}>{escape(r["error"])}'
                       '</error>')
        out.append("  </testcase>")
    out.append("</testsuite>")
    atomic_write_text(path, "\n".join(out) + "\n")


def _float(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def numeric_axes(axes, rows, at_most: int = 4) -> list:
    """The main axes of the margin plots: the first ``at_most`` axes whose values are all
    numbers and that take more than one value."""
    out = []
    for a in axes:
        vals = [_float(r[a]) for r in rows]
        if all(math.isfinite(v) for v in vals) and len(set(vals)) > 1:
            out.append(a)
    return out[:at_most]


def margin_figure(path: Path, req: str, axes, rows) -> Path | None:
    """One PNG: ``req``'s margin (judged cases) against each main axis, passes and fails
    in two colours, the zero line dashed. None when no case judged it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    judged = [r for r in rows if r.get(f"{req}.verdict") in ("PASS", "FAIL")]
    if not judged:
        return None
    xs = numeric_axes(axes, judged) or ["case index"]
    fig, axs = plt.subplots(1, len(xs), figsize=(max(5.5, 4.2 * len(xs)), 3.6),
                            squeeze=False)
    unit_less = [r for r in judged if not math.isfinite(_float(r[f"{req}.margin"]))]
    for ax, a in zip(axs.flat, xs):
        for verdict, colour in (("PASS", "C2"), ("FAIL", "C3")):
            pts = [(i if a == "case index" else _float(r[a]), _float(r[f"{req}.margin"]))
                   for i, r in enumerate(judged) if r[f"{req}.verdict"] == verdict]
            pts = [(x, y) for x, y in pts if math.isfinite(y)]
            if pts:
                ax.scatter(*zip(*pts), s=12, color=colour, label=verdict, alpha=0.8)
        ax.axhline(0.0, color="k", ls="--", lw=0.8)
        ax.set_xlabel(a)
        ax.set_ylabel(f"{req} margin")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    title = f"{req}: margin (> 0 passes)"
    if unit_less:
        title += f"\n{len(unit_less)} case(s) with an infinite margin not drawn"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return path


def failure_figure(out: Path, index: int, data, scenario) -> str:
    """The failed case's swing figures (:func:`rigs.outputs.plots.swing_figures`, the figures
    ``golfrig swing`` draws) in ``figures/caseNNNN/``; returns the overview's path
    relative to ``out``."""
    from rigs.outputs.plots import swing_figures
    from rigs.verify.metrics import swing_metrics

    sc = scenario
    folder = out / FIGURES / f"case{index:04d}"
    try:
        t_imp = swing_metrics(data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max).t_impact
    except Exception:  # noqa: BLE001 - a swing too short to measure still gets its figure
        t_imp = None
    paths = swing_figures(data, folder, theta_f=sc.pc.theta_f, tau1_max=sc.pm.tau1_max,
                          tau2_max=sc.pm.tau2_max, theta1_min=sc.pm.theta1_min,
                          theta1_max=sc.pm.theta1_max, t_impact=t_imp,
                          title=f"case {index}: v_x = {sc.pc.v_x:g} m/s")
    return str(paths[-1].relative_to(out))


def write_report(out: Path, name: str, axes, requirements, rows, worst: int = 3,
                 failures: int = 50) -> Path:
    """report.md: counts, the pass rate per requirement over the cases that judged it, the
    ``worst`` cases per requirement by margin, a margin figure per requirement against
    the main axes, and the failed cases (first ``failures``) with their swing figures."""
    n = len(rows)
    ok = sum(r["verdict"] == "PASS" for r in rows)
    lines = [f"# Campaign {name}", "",
             f"{n} cases: {ok} pass, {sum(r['verdict'] == 'FAIL' for r in rows)} fail, "
             f"{sum(r['verdict'] == 'ERROR' for r in rows)} error.", "",
             "## Pass rate per requirement", "",
             "| requirement | judged | pass | pass rate | worst margin | worst case |",
             "|---|---|---|---|---|---|"]
    worst_lines, figs = [], []
    for q in requirements:
        judged = [r for r in rows if r.get(f"{q}.verdict") in ("PASS", "FAIL")]
        if not judged:
            lines.append(f"| {q} | 0 | 0 | n/a | n/a | |")
            continue
        p = sum(r[f"{q}.verdict"] == "PASS" for r in judged)
        ranked = sorted(judged, key=lambda r: _float(r[f"{q}.margin"]))
        w = ranked[0]
        lines.append(f"| {q} | {len(judged)} | {p} | {100 * p / len(judged):.1f} % | "
                     f"{_float(w[f'{q}.margin']):.4g} | `{w['case']}` |")
        worst_lines += [f"| {q} | {_float(r[f'{q}.margin']):.4g} | {r[f'{q}.verdict']} | "
                        f"`{r['case']}` |" for r in ranked[:worst]]
        fig = margin_figure(out / FIGURES / f"margin_{q}.png", q, axes, rows)
        if fig is not None:
            figs.append((q, fig.relative_to(out)))
    lines += ["", f"## Worst cases (the {worst} smallest margins per requirement)", "",
              "| requirement | margin | verdict | case |", "|---|---|---|---|", *worst_lines]
    if figs:
        lines += ["", "## Margins against the main axes", ""]
        lines += [f"![{q} margin]({p})" for q, p in figs]
    bad = [r for r in rows if r["verdict"] != "PASS"]
    if bad:
        lines += ["", f"## Failed cases ({len(bad)}; the first {min(failures, len(bad))})", ""]
        for r in bad[:failures]:
            lines.append(f"- `{r['case']}`: {r['verdict']}: {r['failed'] or r['error']}")
            if r.get("figure"):
                lines.append(f"  ![swing of {r['case']}]({r['figure']})")
    path = out / REPORT
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
