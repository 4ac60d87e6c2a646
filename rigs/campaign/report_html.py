"""report.html: a campaign's report as one self-contained page (issue 28 item 2).

Written next to report.md by :func:`rigs.campaign.runner.run_campaign`, from the same rows
(results.csv's, as dicts of strings). One file, nothing fetched: the styles and the script
are inline, the figures embedded (the margin maps as inline SVG, the failed cases' swing
figures as PNG data URIs), so the page can be mailed or attached to a CI run.

What it holds:

- the counts and the pass rate per requirement (as report.md);
- the verdict table, one row per case (id ``case-N``, N its index in the file): the axis
  values and each requirement's margin, with units in the headers; sortable by a click on a
  header (numbers as numbers, blanks last), or on load by the address's fragment
  ``#sort=COLUMN`` (``#sort=-COLUMN`` descending), so a link can share a view;
- a robustness map per requirement: its margin against each swept numeric axis, each club
  (``variant``) in its colour (:func:`rigs.campaign.report.margin_plot`, the SVG that
  :func:`rigs.campaign.report.write_report` saved beside its PNG, so each map is drawn
  once); every point is a link to its case's row;
- each failed case (the first ``failures``), its failed requirements and its swing figure;
  its row's case cell links there;
- the optimal-control oracle's verdict where results.csv has it (an ``oracle`` column).

The page records what went wrong while it rendered (``window.onerror``) in its body's
``data-errors`` attribute and sets ``data-rendered="ok"`` when its script has run: the
headless-Chromium test reads both from the DOM.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from rigs.campaign.report import FIGURES, UNITS, axis_unit
from rigs.outputs.atomic import atomic_write_text

REPORT_HTML = "report.html"

#: Columns of results.csv shown in the verdict table besides the axes and the margins, when
#: present (``oracle``: the oracle's verdict on a failing case, issue 22).
EXTRA_COLUMNS = ("oracle", "seconds")

_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;font-size:13px;margin:0.5em 0 1.5em}
th,td{border:1px solid #ccc;padding:3px 6px;text-align:right}
td.t,th.t{text-align:left}
th{background:#f2f2f2;cursor:pointer;user-select:none;position:sticky;top:0}
th.asc::after{content:" \\25B2"} th.desc::after{content:" \\25BC"}
tr.FAIL td.v{background:#fbd5d5} tr.PASS td.v{background:#d7f2d7}
tr.ERROR td.v{background:#f7e3b5} tr:target td{outline:2px solid #36c}
.fig svg,.fig img{max-width:100%;height:auto} .fail{margin-bottom:2em}
.note{color:#555;font-size:13px}
.map{display:inline-block;width:49%;min-width:420px;vertical-align:top}
"""

# Sorting: numbers as numbers, text as text, blanks last either way; a header click flips
# the order; #sort=COL (or #sort=-COL) sorts on load. Errors land in body[data-errors].
_SCRIPT = """
(function(){
var errs=[];window.addEventListener('error',function(e){errs.push(String(e.message));
document.body.setAttribute('data-errors',String(errs.length));});
function key(td){var s=td?td.getAttribute('data-v'):'';if(s===null||s==='')return null;
var x=Number(s);return isNaN(x)?s:x;}
function sortBy(table,col,desc){var tb=table.tBodies[0];var rows=Array.from(tb.rows);
rows.sort(function(a,b){var x=key(a.cells[col]),y=key(b.cells[col]);
if(x===null&&y===null)return 0;if(x===null)return 1;if(y===null)return -1;
var c=(typeof x===typeof y)?(x<y?-1:x>y?1:0):(typeof x==='number'?-1:1);
return desc?-c:c;});rows.forEach(function(r){tb.appendChild(r);});
Array.from(table.tHead.rows[0].cells).forEach(function(th,i){th.classList.remove('asc','desc');
if(i===col)th.classList.add(desc?'desc':'asc');});}
var table=document.getElementById('verdicts');
if(table){Array.from(table.tHead.rows[0].cells).forEach(function(th,i){
th.addEventListener('click',function(){sortBy(table,i,th.classList.contains('asc'));});});
var m=/sort=(-?)([^&]+)/.exec(decodeURIComponent(location.hash));
if(m){Array.from(table.tHead.rows[0].cells).forEach(function(th,i){
if(th.getAttribute('data-col')===m[2])sortBy(table,i,m[1]==='-');});}}
document.body.setAttribute('data-errors',String(errs.length));
document.body.setAttribute('data-rendered','ok');
})();
"""


def _esc(text) -> str:
    return html.escape(str(text), quote=True)


def _num(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _head(col: str, label: str, text: bool = False) -> str:
    cls = ' class="t"' if text else ""
    return f'<th data-col="{_esc(col)}"{cls}>{_esc(label)}</th>'


def _cell(value: str, text: bool = False, extra: str = "", shown: str | None = None) -> str:
    cls = ' class="t"' if text else ""
    value = "" if value is None else str(value)
    if not text and value:
        x = _num(value)
        shown = shown if shown is not None else (f"{x:.4g}" if math.isfinite(x) else value)
    shown = shown if shown is not None else _esc(value)
    return f'<td{cls}{extra} data-v="{_esc(value)}">{shown}</td>'


def _labelled(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit and unit != "1" else name


def verdict_table(axes, requirements, rows, units: dict, failed_ids: set) -> str:
    """The sortable table: one row per case, ``id="case-N"``; a failed case's cell links to
    its section ``#fail-N`` when it has one (``failed_ids``)."""
    extras = [c for c in EXTRA_COLUMNS if rows and c in rows[0]]
    head = [_head("#", "#"), _head("case", "case", True)]
    head += [_head(a, _labelled(a, axis_unit(a)), not axis_unit(a)) for a in axes]
    head.append(_head("verdict", "verdict", True))
    head += [_head(f"{q}.margin", _labelled(f"{q} margin", units.get(q, ""))) for q in
             requirements]
    head += [_head(c, "time [s]" if c == "seconds" else c, c != "seconds") for c in extras]
    head.append(_head("failed", "failed requirements", True))
    body = []
    for i, r in enumerate(rows):
        case = _esc(r["case"])
        link = f'<a href="#fail-{i}">{case}</a>' if i in failed_ids else case
        cells = [_cell(str(i)), _cell(r["case"], True, shown=link)]
        cells += [_cell(r.get(a, ""), not axis_unit(a)) for a in axes]
        cells.append(_cell(r["verdict"], True, ' class="t v"'))
        for q in requirements:
            verdict = r.get(f"{q}.verdict", "")
            title = f' title="{_esc(verdict)}"' if verdict else ""
            cells.append(_cell(r.get(f"{q}.margin", "") if verdict != "N/A" else "",
                               extra=title))
        cells += [_cell(r.get(c, ""), c != "seconds") for c in extras]
        cells.append(_cell(r.get("failed") or r.get("error") or "", True))
        body.append(f'<tr id="case-{i}" class="{_esc(r["verdict"])}">{"".join(cells)}</tr>')
    return (f'<table id="verdicts"><thead><tr>{"".join(head)}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table>')


def pass_rates(requirements, rows, units: dict) -> str:
    """The pass rate per requirement over the cases that judged it (as report.md)."""
    out = ['<table><thead><tr><th class="t">requirement</th><th class="t">unit</th>'
           "<th>judged</th><th>pass</th><th>pass rate</th><th>worst margin</th></tr></thead>"
           "<tbody>"]
    for q in requirements:
        judged = [r for r in rows if r.get(f"{q}.verdict") in ("PASS", "FAIL")]
        ok = sum(r[f"{q}.verdict"] == "PASS" for r in judged)
        worst = min((_num(r[f"{q}.margin"]) for r in judged), default=math.nan)
        rate = f"{100 * ok / len(judged):.1f} %" if judged else "n/a"
        out.append(f'<tr><td class="t">{_esc(q)}</td><td class="t">{_esc(units.get(q, ""))}'
                   f"</td><td>{len(judged)}</td><td>{ok}</td><td>{rate}</td>"
                   f"<td>{'n/a' if math.isnan(worst) else f'{worst + 0.0:.4g}'}</td></tr>")
    out.append("</tbody></table>")
    return "".join(out)


def margin_svg(out: Path, req: str) -> str | None:
    """``req``'s robustness map as inline SVG: the SVG :func:`rigs.campaign.report.
    margin_figure` wrote beside report.md's PNG (its points linked to their rows); None
    when there is none (no case judged ``req``)."""
    path = out / FIGURES / f"margin_{req}.svg"
    if not path.is_file():
        return None
    text = path.read_text(encoding="utf-8")
    return text[text.index("<svg"):]  # inline: no XML declaration or doctype


def _png_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def failed_sections(out: Path, rows, failures: int) -> tuple[str, set]:
    """The first ``failures`` failed or errored cases, each with its failed requirements and
    its swing figure embedded; returns the HTML and the row indices that have a section."""
    bad = [(i, r) for i, r in enumerate(rows) if r["verdict"] != "PASS"][:failures]
    parts, ids = [], set()
    for i, r in bad:
        ids.add(i)
        parts.append(f'<div class="fail" id="fail-{i}"><h3><a href="#case-{i}">'
                     f'{_esc(r["case"])}</a>: {_esc(r["verdict"])}</h3>'
                     f'<p>{_esc(r.get("failed") or r.get("error") or "")}</p>')
        if r.get("oracle"):
            parts.append(f'<p class="note">oracle: {_esc(r["oracle"])}</p>')
        fig = out / r["figure"] if r.get("figure") else None
        if fig is not None and fig.is_file():
            parts.append(f'<div class="fig"><img alt="swing of {_esc(r["case"])}" '
                         f'src="{_png_uri(fig)}"></div>')
        elif r.get("figure"):
            parts.append(f'<p class="note">figure {_esc(r["figure"])} is missing</p>')
        parts.append("</div>")
    return "".join(parts), ids


def write_report_html(out: Path, name: str, axes, requirements, rows, failures: int = 50,
                      units: dict | None = None) -> Path:
    """Write ``out/report.html`` (see the module's docstring) and return its path.
    ``units``: requirement -> unit (default :data:`rigs.campaign.report.UNITS`)."""
    out = Path(out)
    units = UNITS if units is None else units
    n = len(rows)
    counts = {k: sum(r["verdict"] == k for r in rows) for k in ("PASS", "FAIL", "ERROR")}
    fails, ids = failed_sections(out, rows, failures)
    maps = []
    for q in requirements:
        svg = margin_svg(out, q)
        if svg is not None:
            maps.append(f'<div class="map"><h3>{_esc(q)}</h3><div class="fig">{svg}</div></div>')
    shown = len(ids)
    total_bad = counts["FAIL"] + counts["ERROR"]
    page = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Campaign {_esc(name)}</title><style>{_STYLE}</style></head>",
        '<body data-errors="0">', f"<h1>Campaign {_esc(name)}</h1>",
        f"<p>{n} cases: {counts['PASS']} pass, {counts['FAIL']} fail, {counts['ERROR']} error."
        "</p>",
        "<h2>Pass rate per requirement</h2>", pass_rates(requirements, rows, units),
        "<h2>Verdicts</h2>",
        '<p class="note">Click a header to sort (again to reverse); a margin ≥ 0 passes, '
        "in the requirement's unit; a blank margin was not judged. A failed case's name "
        "links to its swing.</p>",
        verdict_table(axes, requirements, rows, units, ids),
        "<h2>Robustness maps</h2>",
        '<p class="note">Each requirement\'s margin against the swept axes; a point links to '
        "its case's row.</p>", *maps,
    ]
    if total_bad:
        page += [f"<h2>Failed cases ({total_bad}; the first {shown})</h2>", fails]
    page += [f"<script>{_SCRIPT}</script>", "</body></html>"]
    path = out / REPORT_HTML
    atomic_write_text(path, "\n".join(page) + "\n")
    return path
