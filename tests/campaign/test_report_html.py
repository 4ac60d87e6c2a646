"""report.html (rigs.campaign.report_html) of a real campaign through the real FMUs: one
self-contained file whose links all land, rendered by headless Chromium with no script
error, sorted by its address's fragment, with a screenshot kept; and the same campaign's
results.parquet (--parquet, rigs.campaign.parquet) against its results.csv."""

from __future__ import annotations

import math
import shutil
import subprocess
from html.parser import HTMLParser

import pytest

from rigs.campaign import runner as campaign
from rigs.campaign.report_html import REPORT_HTML
from rigs.cli.main import main

# Literal mode needs no planning (cheap); 2 s ends before the literal swing's impact, so the
# speed requirement fails on both clubs (failed sections with figures), while the torque
# limits pass: the table holds both verdicts.
CAMPAIGN = """\
format_version = 1
name = "html"

[base]
mode = "literal"
h = 0.001
t_end = 2.0

[axes]
v_x = [20.0]
variant = ["light", "heavy"]

[requirements]
speed_rel = 0.02
"""

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# the flags a sandboxed, offline, root-run headless Chromium needs (no background fetches)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars"]


class _Page(HTMLParser):
    """The page's ids, links, external references and verdict rows (``data-v`` per cell)."""

    def __init__(self):
        super().__init__()
        self.ids, self.links, self.external, self.rows = set(), [], [], []
        self.columns = []  # the verdict table's data-col, in order
        self.body = {}
        self._row = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        for key in ("href", "xlink:href", "src"):
            v = a.get(key) or ""
            if v.startswith("#"):
                self.links.append(v[1:])
            elif v and not v.startswith("data:"):
                self.external.append(v)
        if tag == "link":
            self.external.append(a.get("href", "<link>"))
        if tag == "th" and "data-col" in a:
            self.columns.append(a["data-col"])
        if tag == "body":
            self.body = a
        if tag == "tr" and (a.get("id") or "").startswith("case-"):
            self._row = []
            self.rows.append(self._row)
        elif tag == "td" and self._row is not None:
            self._row.append(a.get("data-v"))

    def handle_endtag(self, tag):
        if tag == "tr":
            self._row = None


def _parse(text):
    p = _Page()
    p.feed(text)
    return p


@pytest.fixture(scope="module")
def report(tmp_path_factory, built_fmus):
    tmp = tmp_path_factory.mktemp("report_html")
    src = tmp / "c.toml"
    src.write_text(CAMPAIGN)
    out = tmp / "out"
    rc = main(["campaign", str(src), "--out", str(out), "--parquet", "--fmu-dir",
               str(built_fmus["plant"].parent)])
    assert rc == campaign.EXIT_FAILED  # the speed requirement fails (see CAMPAIGN)
    return out


def test_report_is_one_self_contained_file_whose_links_land(report):
    page = _parse((report / REPORT_HTML).read_text(encoding="utf-8"))
    # attachable to a CI run or mailed: nothing outside the file is referenced
    assert page.external == []
    assert len(page.rows) == 2  # one row per case
    assert {"case-0", "case-1", "fail-0", "fail-1"} <= page.ids  # both cases failed
    # every in-page link (table -> failed case, robustness-map point -> row) has a target
    assert page.links and set(page.links) <= page.ids
    assert any(link.startswith("case-") for link in page.links)  # the maps' points link


def _chromium(*args, timeout=60):
    return subprocess.run([CHROMIUM, *FLAGS, *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH (Debian package chromium); "
                    ".ci/run installs it where apt-get can")
def test_chromium_renders_it_without_errors_sorted_and_keeps_a_screenshot(report, tmp_path):
    url = (report / REPORT_HTML).as_uri()
    col = "stop_peak.margin"  # light and heavy clubs differ here: the order is visible
    run = _chromium(f"--user-data-dir={tmp_path / 'u1'}", "--enable-logging=stderr", "--v=0",
                    "--dump-dom", f"{url}#sort={col}")
    assert run.returncode == 0, run.stderr[-2000:]
    page = _parse(run.stdout)
    # the page's script ran to its end and caught no error (window.onerror counts them)
    assert page.body.get("data-rendered") == "ok" and page.body.get("data-errors") == "0"
    assert "Uncaught" not in run.stderr  # nor did the console report one
    # sorted on load by the fragment, ascending: the column's data-v values in the DOM
    written = _parse((report / REPORT_HTML).read_text(encoding="utf-8"))
    index = page.columns.index(col)
    values = [float(r[index]) for r in page.rows]
    assert len(set(values)) == 2, values  # the two clubs' stop margins differ
    assert values == sorted(values)
    # the file is in case order and its order is not the sorted one (the heavy club, case 1,
    # has the smaller stop margin), so the order seen is the script's work; no row is lost
    assert [r[0] for r in written.rows] == ["0", "1"]
    assert [r[0] for r in page.rows] == ["1", "0"]
    shot = tmp_path / "report.png"  # kept in pytest's tmp folder (the last 3 runs)
    run = _chromium(f"--user-data-dir={tmp_path / 'u2'}", "--window-size=1300,1800",
                    f"--screenshot={shot}", url)
    assert run.returncode == 0, run.stderr[-2000:]
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000  # a real picture


def test_parquet_holds_the_csv_typed_with_units(report):
    import csv
    import json

    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow (the parquet extra) missing")
    table = pq.read_table(report / campaign.PARQUET)
    with (report / campaign.RESULTS).open(newline="") as f:
        rows = list(csv.DictReader(f))
    schema = json.loads((report / campaign.SCHEMA).read_text())
    # the same columns in the same order as results.csv and its sidecar schema
    assert table.column_names == list(rows[0]) == [f["name"] for f in schema["fields"]]
    got = table.to_pylist()
    for f in schema["fields"]:
        field = table.schema.field(f["name"])
        meta = {k.decode(): v.decode() for k, v in (field.metadata or {}).items()}
        assert meta.get("unit", "") == f.get("unit", ""), f["name"]  # units travel along
        for r, g in zip(rows, got):
            if f["type"] == "number":  # typed: the CSV's repr read back exactly; blank: null
                assert str(field.type) == "double"
                want = float(r[f["name"]]) if r[f["name"]] else None
                if want is not None and math.isnan(want):  # a swing with no samples: NaN
                    assert math.isnan(g[f["name"]]), f["name"]
                else:
                    assert g[f["name"]] == want, f["name"]
            elif f["type"] == "string":
                assert g[f["name"]] == (r[f["name"]] or None)
    assert table.schema.field("speed.margin").metadata[b"unit"] == b"%"
