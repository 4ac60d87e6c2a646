"""The outputs of a campaign (:mod:`rigs.campaign.runner`): results.csv with its schema,
junit.xml, report.md and its figures (each requirement's margin against the main axes,
each failed case's swing).

Every writer takes the table's rows (dicts of strings, as in ``results.csv``) so a
resumed campaign's outputs come from the whole table, not only the cases run this time.

Typed data (issue 28 item 3): every number of results.csv is a plain float (``repr``: it
reads back exactly); a range requirement (:data:`RANGES`) has two numeric columns for its
value and two for its limit, not an ``"a .. b"`` string; a margin within round-off of zero
is written 0.0 (:func:`clean_margin`: no ``-0.0`` or ``4e-16``). The units are in a
sidecar, ``results.schema.json`` (a Frictionless Table Schema: each column's name, type,
unit and meaning; :func:`table_schema`), not in the header, so the column names stay
those the campaign's resume, the tests and scripts read (``speed.margin``, not ``speed.margin
[%]``). junit.xml has a ``<testsuites>`` root, the suite's timestamp and each case's axis
values and requirement numbers (with units) as ``<properties>``.
"""

from __future__ import annotations

import csv
import datetime
import io
import json
import math
import socket
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from rigs.outputs.atomic import atomic_path, atomic_write_text

RESULTS, JUNIT, REPORT, FIGURES = "results.csv", "junit.xml", "report.md", "figures"
SCHEMA = "results.schema.json"

#: Requirements whose value and limit are ranges ``(lo, hi)``: columns ``NAME.value_min``,
#: ``NAME.value_max``, ``NAME.limit_min``, ``NAME.limit_max`` instead of value and limit.
RANGES = frozenset({"shoulder_range"})

#: The unit of each built-in requirement's value, limit and margin (the Verdict's ``unit``
#: of :mod:`rigs.verify.requirements`; tests/campaign checks they agree); a funnel's is its
#: signal's (:data:`rigs.cosim.results.UNITS`).
UNITS = {"speed": "%", "finish": "s", "torque_limits": "N.m", "slew": "N.m/s",
         "tau1_smoothness": "N.m", "shoulder_range": "deg", "stop_peak": "N.m",
         "hil_link": "steps"}

#: Units of the axes outside the parameter tables (``hil.NAME``: the fault proxy's rates and
#: times, the link limits).
_AXIS_UNITS = {"h": "s", "t_end": "s", "hil.loss": "1", "hil.corrupt": "1",
               "hil.duplicate": "1", "hil.reorder": "1", "hil.delay": "s", "hil.jitter": "s",
               "hil.max_rtt": "s", "hil.max_late_steps": "steps", "mismatch.tau_c1": "N.m",
               "mismatch.tau_c2": "N.m"}

#: A margin this close to zero, relative to the larger of 1 and its value and limit, is
#: round-off and written 0.0.
ROUNDOFF = 1e-12


def fmt_value(v) -> str:
    """An axis value as written in the case key and the table (floats as ``repr``)."""
    return repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def num(v) -> str:
    """A verdict's number as written in the table (``repr``: exact; ``-0.0`` as ``0.0``).
    A range (a tuple) is written ``lo .. hi``: the text of a verdict line, not of a
    results.csv cell (:func:`verdict_cells` gives a range two columns)."""
    if isinstance(v, (tuple, list)):
        return " .. ".join(num(x) for x in v)
    return repr(float(v) + 0.0)


def clean_margin(margin, value=(), limit=()) -> float:
    """``margin`` with round-off shown as what it is: 0.0 when within :data:`ROUNDOFF` of
    zero relative to the larger of 1 and the verdict's finite value and limit (a range's
    ends count), ``-0.0`` as 0.0; an infinite or NaN margin is kept."""
    m = float(margin)
    if not math.isfinite(m):
        return m
    ends = [abs(float(x)) for part in (value, limit)
            for x in (part if isinstance(part, (tuple, list)) else (part,))]
    scale = max([1.0] + [x for x in ends if math.isfinite(x)])
    return 0.0 if abs(m) <= ROUNDOFF * scale else m + 0.0


def requirement_columns(req: str) -> list:
    """``req``'s columns in results.csv: its verdict, value, limit and margin, a range
    requirement's value and limit as two columns each (:data:`RANGES`)."""
    if req in RANGES:
        return [f"{req}.verdict", f"{req}.value_min", f"{req}.value_max",
                f"{req}.limit_min", f"{req}.limit_max", f"{req}.margin"]
    return [f"{req}.verdict", f"{req}.value", f"{req}.limit", f"{req}.margin"]


def columns(axes, requirements) -> list:
    """The columns of ``results.csv``: the case, its axis values, its verdict, then each
    requirement's (:func:`requirement_columns`)."""
    cols = ["case", *axes, "verdict", "error", "failed", "seconds", "figure"]
    for r in requirements:
        cols += requirement_columns(r)
    return cols


def _pair(v, name: str) -> tuple:
    if isinstance(v, (tuple, list)) and len(v) == 2:
        return v
    if isinstance(v, (int, float)) and not math.isfinite(v):  # a case with no samples
        return (v, v)
    raise ValueError(f"{name}: a range requirement's value and limit are (lo, hi), got {v!r}")


def verdict_cells(v) -> dict:
    """One verdict's cells of results.csv (a :data:`rigs.verify.requirements.Verdict` or its
    dict), by column name (:func:`requirement_columns`)."""
    d = v if isinstance(v, dict) else v._asdict()
    n = d["name"]
    cells = {f"{n}.verdict": {True: "PASS", False: "FAIL"}.get(d["passed"], "N/A")}
    if n in RANGES:
        for part in ("value", "limit"):
            lo, hi = _pair(d[part], f"{n}.{part}")
            cells[f"{n}.{part}_min"], cells[f"{n}.{part}_max"] = num(lo), num(hi)
    else:
        cells[f"{n}.value"], cells[f"{n}.limit"] = num(d["value"]), num(d["limit"])
    cells[f"{n}.margin"] = num(clean_margin(d["margin"], d["value"], d["limit"]))
    return cells


def result_row(r: dict, figure: str = "") -> dict:
    """The CSV row of one :func:`rigs.campaign.executors.run_case` result."""
    vs = r["verdicts"]
    bad = [v for v in vs if v["passed"] is False]
    verdict = "FAIL" if bad else ("ERROR" if r["error"] else "PASS")
    row = dict(case=r["key"], **{k: fmt_value(v) for k, v in r["values"].items()},
               verdict=verdict, error=r["error"] or "", seconds=f"{r['seconds']:.3f}",
               figure=figure,
               failed=" | ".join(f"{v['name']}: {v['text']}" for v in bad))
    if "plan_path" in r:  # a warm-planned campaign (rigs.campaign.warm)
        row.update(plan_path=r["plan_path"], plan_runs=str(r["plan_runs"]))
    for v in vs:
        row.update(verdict_cells(v))
    return row


def axis_unit(axis: str) -> str:
    """The unit of a campaign axis (``v_x``, ``gains.K_ef``, ``plant.m2``, ``mismatch.NAME``,
    ``hil.NAME``, ...) from the parameter tables; "" for a word (variant, mode, coupling)
    or an index (member)."""
    from fmu_src.model.params import BY_NAME
    from rigs.robots.mismatch import MISMATCH

    if axis in _AXIS_UNITS:
        return _AXIS_UNITS[axis]
    group, _, name = axis.rpartition(".")
    table = MISMATCH if group == "mismatch" else BY_NAME if group in ("", "gains", "plant",
                                                                       "model") else {}
    row = table.get(name)
    return row.unit if row is not None and axis not in ("mode",) else ""


def table_schema(axes, requirements, units: dict, extra=()) -> dict:
    """results.csv's sidecar schema (a Frictionless Table Schema, ``results.schema.json``):
    each column's name, type (string, number) and, where it has one, unit. ``units``:
    requirement name -> unit (:data:`UNITS` plus the funnels'); ``extra``: fields after
    ``figure`` (a warm-planned campaign's, :func:`rigs.campaign.warm.plan_fields`)."""
    def field(name, kind, description, unit=""):
        f = {"name": name, "type": kind, "description": description}
        if unit:
            f["unit"] = unit
        return f

    fields = [field("case", "string", "the case key: the axis values, the resume key")]
    for a in axes:
        u = axis_unit(a)
        kind = "integer" if a == "member" else "number" if u else "string"
        fields.append(field(a, kind, f"axis {a}", u))
    fields += [field("verdict", "string", "PASS, FAIL or ERROR (the case could not run)"),
               field("error", "string", "the planner's or the co-simulation's message"),
               field("failed", "string", "the failed requirements' texts"),
               field("seconds", "number", "the case's plan + co-simulation time", "s"),
               field("figure", "string", "a failed case's swing figure (relative path)"),
               *extra]
    for r in requirements:
        u = units.get(r, "")
        for col in requirement_columns(r):
            part = col.rpartition(".")[2]
            if part == "verdict":
                fields.append(field(col, "string", f"{r}: PASS, FAIL or N/A (not judged)"))
            else:
                what = {"margin": "margin (>= 0 passes; round-off written 0)"}.get(
                    part, part.replace("_", " "))
                fields.append(field(col, "number", f"{r}: {what}", u))
    return {"fields": fields, "primaryKey": "case", "missingValues": [""]}


def write_schema(path: Path, axes, requirements, units: dict, extra=()) -> None:
    atomic_write_text(path, json.dumps(table_schema(axes, requirements, units, extra),
                                       indent=2) + "\n")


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


def _property(name: str, value: str, indent: str) -> str:
    return f"{indent}<property name={quoteattr(name)} value={quoteattr(value)}/>"


def write_junit(path: Path, name: str, rows, axes=(), units: dict | None = None,
                timestamp: datetime.datetime | None = None) -> None:
    """junit.xml: a ``<testsuites>`` root holding one ``<testsuite>`` (the campaign: its
    counts, total time, ``timestamp`` (default now, UTC, ISO 8601) and host), one
    ``<testcase>`` per campaign case with ``<properties>``: its axis values and every
    requirement's verdict, value, limit and margin (the results.csv cells; ``unit`` given,
    a number's property name carries its unit, e.g. ``speed.margin [%]``). A failed case
    carries a ``<failure>`` with the failed requirements' texts, an errored one an
    ``<error>``."""
    units = units or {}
    fails = sum(r["verdict"] == "FAIL" for r in rows)
    errs = sum(r["verdict"] == "ERROR" for r in rows)
    total = math.fsum(t for t in (_float(r.get("seconds")) for r in rows) if math.isfinite(t))
    stamp = (timestamp or datetime.datetime.now(datetime.timezone.utc)).isoformat(
        timespec="seconds")
    counts = f'tests="{len(rows)}" failures="{fails}" errors="{errs}" time="{total:.3f}"'
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<testsuites name={quoteattr(name)} {counts} timestamp="{stamp}">',
           f'  <testsuite name={quoteattr(name)} {counts} skipped="0" timestamp="{stamp}" '
           f'hostname={quoteattr(socket.gethostname())}>']
    for r in rows:
        t = r.get("seconds") or "0"
        out.append(f'    <testcase classname={quoteattr(name)} name={quoteattr(r["case"])} '
                   f'time="{t}">')
        out.append("      <properties>")
        for a in axes:
            u = axis_unit(a)
            out.append(_property(f"{a} [{u}]" if u else a, r.get(a, ""), " " * 8))
        for col, value in r.items():
            req, dot, part = col.rpartition(".")
            if not dot or col in axes or value in ("", None):
                continue
            u = units.get(req, "")
            label = f"{col} [{u}]" if u and part != "verdict" else col
            out.append(_property(label, value, " " * 8))
        out.append("      </properties>")
        if r["verdict"] == "FAIL":
            msg = r["failed"] + (f" (error: {r['error']})" if r["error"] else "")
            out.append(f'      <failure message={quoteattr(msg)}>{escape(msg)}</failure>')
        elif r["verdict"] == "ERROR":
            out.append(f'      <error message={quoteattr(r["error"])}>{escape(r["error"])}'
                       '</error>')
        out.append("    </testcase>")
    out += ["  </testsuite>", "</testsuites>"]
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


#: Colours of the clubs in the margin figures (a case without a variant axis: the first).
VARIANT_COLOURS = {"light": "C0", "heavy": "C1"}


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit and unit != "1" else name


def margin_plot(req: str, axes, rows, unit: str = ""):
    """The figure of ``req``'s margin [``unit``] (judged cases) against each main axis (in
    its unit), each club (``variant``) in its colour, passes as dots and failures as
    crosses, the zero line dashed: a margin >= 0 passes, a passing case may sit at 0 (at its
    limit). Each point links to its case's table row, ``#case-N`` with N the row's index in
    ``rows`` (an SVG keeps the links, :mod:`rigs.campaign.report_html`; a PNG drops them).
    None when no case judged it; the caller saves and closes the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    judged = [(i, r) for i, r in enumerate(rows)
              if r.get(f"{req}.verdict") in ("PASS", "FAIL")]
    if not judged:
        return None
    xs = numeric_axes(axes, [r for _, r in judged]) or ["case index"]
    fig, axs = plt.subplots(1, len(xs), figsize=(max(5.5, 4.2 * len(xs)), 3.8),
                            squeeze=False)
    unit_less = [r for _, r in judged if not math.isfinite(_float(r[f"{req}.margin"]))]
    variants = sorted({r.get("variant", "") for _, r in judged},
                      key=lambda v: (v not in VARIANT_COLOURS, v))
    for ax, a in zip(axs.flat, xs):
        for k, variant in enumerate(variants):
            colour = VARIANT_COLOURS.get(variant, f"C{2 + k}")
            for verdict, marker in (("PASS", "o"), ("FAIL", "x")):
                pts = [(n if a == "case index" else _float(r[a]), _float(r[f"{req}.margin"]),
                        i) for n, (i, r) in enumerate(judged) if r[f"{req}.verdict"] == verdict
                       and r.get("variant", "") == variant]
                pts = [p for p in pts if math.isfinite(p[1])]
                if pts:
                    label = f"{variant} club, {verdict}" if variant else verdict
                    dots = ax.scatter([p[0] for p in pts], [p[1] for p in pts],
                                      s=18 if marker == "o" else 28, color=colour,
                                      marker=marker, label=label, alpha=0.8)
                    dots.set_urls([f"#case-{p[2]}" for p in pts])
        ax.axhline(0.0, color="k", ls="--", lw=0.8)
        ax.set_xlabel("case (index in the file)" if a == "case index"
                      else _label(a, axis_unit(a)))
        ax.set_ylabel(_label(f"{req} margin", unit))
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    title = f"{req}: margin{f' [{unit}]' if unit else ''} (≥ 0 passes; 0: at the limit)"
    if unit_less:
        title += f"\n{len(unit_less)} case(s) with an infinite margin not drawn"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def margin_figure(path: Path, req: str, axes, rows, unit: str = "") -> Path | None:
    """:func:`margin_plot` drawn once and saved twice: the PNG ``path`` (report.md) and
    the SVG beside it (``path`` with ``.svg``: report.html inlines it, its points linked);
    returns the PNG's path, None when no case judged ``req``."""
    import matplotlib.pyplot as plt

    fig = margin_plot(req, axes, rows, unit)
    if fig is None:
        return None
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    with atomic_path(path.with_suffix(".svg")) as tmp:
        fig.savefig(tmp, format="svg")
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
                 failures: int = 50, units: dict | None = None) -> Path:
    """report.md: counts, the pass rate per requirement over the cases that judged it, the
    ``worst`` cases per requirement by margin (in the requirement's unit, ``units``;
    default :data:`UNITS`), a margin figure per requirement against the main axes, and the
    failed cases (first ``failures``) with their swing figures."""
    units = UNITS if units is None else units
    n = len(rows)
    ok = sum(r["verdict"] == "PASS" for r in rows)
    lines = [f"# Campaign {name}", "",
             f"{n} cases: {ok} pass, {sum(r['verdict'] == 'FAIL' for r in rows)} fail, "
             f"{sum(r['verdict'] == 'ERROR' for r in rows)} error.", "",
             "## Pass rate per requirement", "",
             "| requirement | unit | judged | pass | pass rate | worst margin | worst case |",
             "|---|---|---|---|---|---|---|"]
    worst_lines, figs = [], []
    for q in requirements:
        judged = [r for r in rows if r.get(f"{q}.verdict") in ("PASS", "FAIL")]
        u = units.get(q, "")
        if not judged:
            lines.append(f"| {q} | {u} | 0 | 0 | n/a | n/a | |")
            continue
        p = sum(r[f"{q}.verdict"] == "PASS" for r in judged)
        ranked = sorted(judged, key=lambda r: _float(r[f"{q}.margin"]))
        w = ranked[0]
        lines.append(f"| {q} | {u} | {len(judged)} | {p} | {100 * p / len(judged):.1f} % | "
                     f"{_float(w[f'{q}.margin']) + 0.0:.4g} | `{w['case']}` |")
        worst_lines += [f"| {q} | {_float(r[f'{q}.margin']) + 0.0:.4g} {u} | "
                        f"{r[f'{q}.verdict']} | `{r['case']}` |" for r in ranked[:worst]]
        fig = margin_figure(out / FIGURES / f"margin_{q}.png", q, axes, rows, u)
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
