"""Test campaigns: many swings, one verdict per requirement per case (issue 14, first slice).

A campaign file (TOML, ``format_version = 1``; see ``docs/campaign.md``) names a base
scenario, the axes to vary and the requirement thresholds (:class:`rigs.requirements.SwingSpec`
overrides). :func:`load_campaign` checks the whole file and builds every case's
:class:`rigs.scenarios.Scenario` before any case runs; a bad file raises
:class:`CampaignError` naming the key and its line. :func:`run_campaign` runs the cases on
local worker processes (``spawn``), appends one row per finished case to ``results.csv``
(so an interrupted campaign resumes: a re-run skips the cases already in it, keyed by
their parameters), and writes ``junit.xml`` and ``report.md`` from the whole table.

The verdicts are :func:`rigs.requirements.evaluate`'s, the same mechanism as ``golfrig
swing``'s. Not in this slice: ``--scheduler`` (Dask), vendor/HIL plants, reference-tube
requirements, figures in the report.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import multiprocessing
import random
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

FORMAT_VERSION = 1
#: Requirement names in the order of :func:`rigs.requirements.evaluate`.
REQUIREMENTS = ("speed", "finish", "torque_limits", "slew", "shoulder_range", "stop_peak")
#: Exit status: every case passed / bad file or usage / some case failed or errored.
EXIT_OK, EXIT_USAGE, EXIT_FAILED = 0, 2, 3
RESULTS, JUNIT, REPORT = "results.csv", "junit.xml", "report.md"

_BASE_KEYS = {"mode", "v_x", "theta_f", "variant", "h", "t_end", "gains", "plant", "model"}
_SCALAR_AXES = {"mode", "v_x", "theta_f", "variant", "h", "t_end"}
_GROUPS = ("gains", "plant", "model")
_TOP_KEYS = {"format_version", "name", "base", "axes", "draws", "requirements"}


class CampaignError(ValueError):
    """A bad campaign file: the message names the file, the key and (when found) its line."""


@dataclasses.dataclass
class Case:
    key: str          # canonical "name=value;..." of the axis values: the resume key
    values: dict      # axis name -> value
    scenario: object  # rigs.scenarios.Scenario (unplanned)
    spec: object      # rigs.requirements.SwingSpec


@dataclasses.dataclass
class Campaign:
    path: Path
    name: str
    axes: tuple       # axis names, in column order
    cases: list       # Case


def _line_of(text: str, table: str | None, key: str) -> int | None:
    """The 1-based line of ``key =`` inside ``[table]`` (or the top level), else None."""
    lines = text.splitlines()
    start = 0
    if table:
        hdr = re.compile(r"^\s*\[\s*" + re.escape(table) + r"\s*\]")
        start = next((i + 1 for i, s in enumerate(lines) if hdr.match(s)), None)
        if start is None:
            return None
    pat = re.compile(r'^\s*(?:"' + re.escape(key) + r'"|' + re.escape(key) + r")\s*=")
    for i in range(start, len(lines)):
        if table and re.match(r"^\s*\[", lines[i]):
            break
        if pat.match(lines[i]):
            return i + 1
    return start if table else None


def _err(path, text, table, key, msg) -> CampaignError:
    line = _line_of(text, table, key.split(".")[-1] if table != "axes" and table != "draws"
                    else key)
    where = f"{path}:{line}" if line else str(path)
    name = f"{table}.{key}" if table else key
    return CampaignError(f"{where}: {name}: {msg}")


def _known_params():
    from fmu_src.params import CONTROLLER_TABLE, PLANT_TABLE

    gains = {p.name for p in CONTROLLER_TABLE} - {"mode", "v_x", "theta_f"}
    plant = {p.name for p in PLANT_TABLE}
    return {"gains": gains, "plant": plant, "model": plant}


def _check_axis_name(name, known):
    if name in _SCALAR_AXES:
        return None
    group, _, p = name.partition(".")
    if group in _GROUPS and p:
        if p not in known[group]:
            return f"unknown {group} parameter {p!r}; known: {sorted(known[group])}"
        return None
    return (f"unknown parameter {name!r}; allowed: {sorted(_SCALAR_AXES)} or "
            f"gains.NAME, plant.NAME, model.NAME")


def _number(v, what):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{what} = {v!r} is not a finite number")
    return float(v)


def _axis_values(spec) -> list:
    """The values of one grid axis: a non-empty list, or {start, stop, step} (stop included
    within 1e-9 of a step)."""
    if isinstance(spec, list):
        if not spec:
            raise ValueError("an empty list: give at least one value")
        return list(spec)
    if isinstance(spec, dict):
        extra = set(spec) - {"start", "stop", "step"}
        if extra or len(spec) != 3:
            raise ValueError(f"a range is {{start, stop, step}}; got keys {sorted(spec)}")
        a, b, s = (_number(spec[k], k) for k in ("start", "stop", "step"))
        if s <= 0:
            raise ValueError(f"step = {s!r}: allowed step > 0")
        if b < a:
            raise ValueError(f"impossible range: stop = {b!r} < start = {a!r}")
        n = int(math.floor((b - a) / s + 1e-9)) + 1
        if n > 100000:
            raise ValueError(f"{n} values: at most 100000 per axis")
        return [round(a + k * s, 12) for k in range(n)]
    raise ValueError(f"{spec!r}: an axis is a list of values or a table {{start, stop, step}}")


def _draws(d: dict) -> tuple[list, dict]:
    """``[draws]``: ``n``, ``seed`` and per parameter ``{dist = "uniform", low, high}`` or
    ``{dist = "normal", mean, sd}``: n cases of independent draws (zipped, not crossed)."""
    n, seed = d.get("n"), d.get("seed")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise CampaignError(("n", f"n = {n!r}: allowed an integer >= 1"))
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise CampaignError(("seed", f"seed = {seed!r}: an integer seed is required"))
    rng = random.Random(seed)
    names = [k for k in d if k not in ("n", "seed")]
    cols = {}
    for name in names:
        s = d[name]
        if not isinstance(s, dict) or "dist" not in s:
            raise CampaignError((name, "a draw is {dist = \"uniform\", low, high} or "
                                       "{dist = \"normal\", mean, sd}"))
        try:
            if s["dist"] == "uniform" and set(s) == {"dist", "low", "high"}:
                lo, hi = _number(s["low"], "low"), _number(s["high"], "high")
                if hi < lo:
                    raise ValueError(f"impossible range: high = {hi!r} < low = {lo!r}")
                cols[name] = ("uniform", lo, hi)
            elif s["dist"] == "normal" and set(s) == {"dist", "mean", "sd"}:
                mu, sd = _number(s["mean"], "mean"), _number(s["sd"], "sd")
                if sd < 0:
                    raise ValueError(f"sd = {sd!r}: allowed sd >= 0")
                cols[name] = ("normal", mu, sd)
            else:
                raise ValueError(f"dist = {s['dist']!r} with keys {sorted(s)}: allowed "
                                 "uniform {low, high} or normal {mean, sd}")
        except ValueError as e:
            raise CampaignError((name, str(e))) from None
    rows = []
    for _ in range(n):  # one draw per parameter per case, in file order: reproducible
        rows.append({k: (rng.uniform(a, b) if dist == "uniform" else rng.gauss(a, b))
                     for k, (dist, a, b) in cols.items()})
    return rows, cols


def _fmt_value(v) -> str:
    return repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _scenario(base: dict, values: dict):
    from .scenarios import paper_scenario

    kw = {k: v for k, v in base.items() if k not in _GROUPS}
    groups = {g: dict(base.get(g, {})) for g in _GROUPS}
    for name, v in values.items():
        if name in _SCALAR_AXES:
            kw[name] = v
        else:
            g, _, p = name.partition(".")
            groups[g][p] = v
    mode = kw.pop("mode", "planned")
    return paper_scenario(mode, gains=groups["gains"], plant=groups["plant"],
                          model=groups["model"], **kw)


def load_campaign(path) -> Campaign:
    """Read and check a campaign file and build every case (none runs). Raises
    :class:`CampaignError` naming the file, the key and its line."""
    from fmu_src.params import ParameterError

    from .requirements import SwingSpec
    from .scenarios import swing_spec

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise CampaignError(f"{path}: cannot read the campaign file: {e}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CampaignError(f"{path}: not valid TOML: {e}") from None  # names line, column
    for k in doc:
        if k not in _TOP_KEYS:
            raise _err(path, text, None, k, f"unknown key; allowed: {sorted(_TOP_KEYS)}")
    if doc.get("format_version") != FORMAT_VERSION:
        raise _err(path, text, None, "format_version",
                   f"{doc.get('format_version')!r}: this golfrig reads format_version = "
                   f"{FORMAT_VERSION}")
    known = _known_params()
    base = doc.get("base", {})
    for k, v in base.items():
        if k not in _BASE_KEYS:
            raise _err(path, text, "base", k, f"unknown key; allowed: {sorted(_BASE_KEYS)}")
        if k in _GROUPS:
            if not isinstance(v, dict):
                raise _err(path, text, "base", k, "must be a table of NAME = VALUE")
            for p in v:
                if p not in known[k]:
                    raise _err(path, text, f"base.{k}", p, f"unknown {k} parameter; known: "
                               f"{sorted(known[k])}")
    axes = doc.get("axes", {})
    grid = {}
    for name, s in axes.items():
        msg = _check_axis_name(name, known)
        if msg:
            raise _err(path, text, "axes", name, msg)
        try:
            grid[name] = _axis_values(s)
        except ValueError as e:
            raise _err(path, text, "axes", name, str(e)) from None
    draw_rows = [{}]
    if "draws" in doc:
        d = doc["draws"]
        for name in d:
            if name in ("n", "seed"):
                continue
            msg = _check_axis_name(name, known)
            if msg or name in grid:
                raise _err(path, text, "draws", name, msg or "also a grid axis in [axes]")
        try:
            draw_rows, _ = _draws(d)
        except CampaignError as e:
            key, msg = e.args[0]
            raise _err(path, text, "draws", key, msg) from None
    fields = {f.name for f in dataclasses.fields(SwingSpec)}
    req = doc.get("requirements", {})
    for k, v in req.items():
        if k not in fields:
            raise _err(path, text, "requirements", k,
                       f"unknown requirement setting; allowed: {sorted(fields)}")
        ok = isinstance(v, bool) if k == "check_slew" else (
            not isinstance(v, bool) and isinstance(v, (int, float)) and v >= 0)
        if not ok:
            raise _err(path, text, "requirements", k, f"{v!r}: allowed "
                       + ("true or false" if k == "check_slew" else "a number >= 0"))
    names = list(grid) + [k for k in draw_rows[0]]
    cases, seen = [], set()
    for combo in itertools.product(*grid.values()):
        for drawn in draw_rows:
            values = dict(zip(grid, combo), **drawn)
            key = ";".join(f"{k}={_fmt_value(values[k])}" for k in names)
            if key in seen:
                continue
            seen.add(key)
            try:
                sc = _scenario(base, values)
            except (ParameterError, ValueError, TypeError) as e:
                bad = next((k for k in names if k.split(".")[-1] in str(e)), None)
                table, k = ("axes" if bad in grid else "draws", bad) if bad else ("base", "")
                raise _err(path, text, table if bad else None, k or "base",
                           f"case {key or '(base)'}: {e}") from None
            spec = dataclasses.replace(swing_spec(sc), **req)
            cases.append(Case(key, values, sc, spec))
    return Campaign(path, str(doc.get("name", path.stem)), tuple(names), cases)


def run_case(case: Case, plant_fmu, controller_fmu) -> dict:
    """Plan and co-simulate one case, judge it; never raises: an error becomes the case's
    verdict. Returns ``key``, ``values``, ``error``, ``seconds`` and ``verdicts``
    (``Verdict._asdict()`` each)."""
    from .master import cosimulate
    from .requirements import evaluate
    from .scenarios import fmu_parameters, plan

    t0 = time.perf_counter()
    sc = case.scenario
    out = dict(key=case.key, values=case.values, error=None, verdicts=[])
    try:
        plan(sc, log=lambda *a, **k: None)
        pp, cp = fmu_parameters(sc)
        res = cosimulate(plant_fmu, controller_fmu, t_end=sc.t_end, h=sc.h, plant_params=pp,
                         controller_params=cp)
        if res.error:
            out["error"] = f"co-simulation: {res.error}"
        elif len(res.data) < 2:
            out["error"] = "co-simulation: stopped before its first step"
        else:
            out["verdicts"] = [v._asdict() for v in evaluate(res.data, sc.pc, sc.pm,
                                                             case.spec)]
    except Exception as e:  # noqa: BLE001 - one failed case must not end the campaign
        out["error"] = f"{type(e).__name__}: {e}"
    out["seconds"] = time.perf_counter() - t0
    return out


def _run_chunk(args):
    cases, plant, ctrl = args
    return [run_case(c, plant, ctrl) for c in cases]


def columns(axes) -> list:
    cols = ["case", *axes, "verdict", "error", "failed", "seconds"]
    for r in REQUIREMENTS:
        cols += [f"{r}.verdict", f"{r}.value", f"{r}.limit", f"{r}.margin"]
    return cols


def _num(v) -> str:
    if isinstance(v, (tuple, list)):
        return " .. ".join(_num(x) for x in v)
    return repr(float(v))


def result_row(r: dict) -> dict:
    """The CSV row of one :func:`run_case` result (floats as ``repr``: exact round trip)."""
    vs = r["verdicts"]
    bad = [v for v in vs if v["passed"] is False]
    row = dict(case=r["key"], **{k: _fmt_value(v) for k, v in r["values"].items()},
               verdict="ERROR" if r["error"] else ("FAIL" if bad else "PASS"),
               error=r["error"] or "", seconds=f"{r['seconds']:.3f}",
               failed=" | ".join(f"{v['name']}: {v['text']}" for v in bad))
    for v in vs:
        n = v["name"]
        row[f"{n}.verdict"] = {True: "PASS", False: "FAIL"}.get(v["passed"], "N/A")
        row[f"{n}.value"], row[f"{n}.limit"] = _num(v["value"]), _num(v["limit"])
        row[f"{n}.margin"] = _num(v["margin"])
    return row


def read_results(path: Path, cols) -> list:
    """The complete rows of an existing results file (a row cut short by an interruption,
    or a file of other columns, is not kept: its case runs again)."""
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as f:
        rd = csv.DictReader(f)
        if rd.fieldnames != cols:
            return None
        return [row for row in rd if row.get(cols[-1]) is not None]


def _write_csv(path: Path, cols, rows):
    import io

    from .atomic import atomic_write_text

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def write_junit(path: Path, name: str, rows) -> None:
    from .atomic import atomic_write_text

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
            out.append(f'    <failure message={quoteattr(r["failed"])}>'
                       f'{escape(r["failed"])}</failure>')
        elif r["verdict"] == "ERROR":
            out.append(f'    <error message={quoteattr(r["error"])}>{escape(r["error"])}'
                       '</error>')
        out.append("  </testcase>")
    out.append("</testsuite>")
    atomic_write_text(path, "\n".join(out) + "\n")


def write_report(path: Path, name: str, rows, worst: int = 5) -> None:
    """Markdown: counts, pass rate per requirement (judged cases), the worst cases by
    margin per requirement, and the errors."""
    from .atomic import atomic_write_text

    n = len(rows)
    ok = sum(r["verdict"] == "PASS" for r in rows)
    lines = [f"# Campaign {name}", "",
             f"{n} cases: {ok} pass, {sum(r['verdict'] == 'FAIL' for r in rows)} fail, "
             f"{sum(r['verdict'] == 'ERROR' for r in rows)} error.", "",
             "| requirement | judged | pass | pass rate | worst margin | worst case |",
             "|---|---|---|---|---|---|"]
    for q in REQUIREMENTS:
        judged = [r for r in rows if r.get(f"{q}.verdict") in ("PASS", "FAIL")]
        if not judged:
            continue
        p = sum(r[f"{q}.verdict"] == "PASS" for r in judged)
        w = min(judged, key=lambda r: float(r[f"{q}.margin"]))
        lines.append(f"| {q} | {len(judged)} | {p} | {100 * p / len(judged):.1f} % | "
                     f"{float(w[f'{q}.margin']):.4g} | `{w['case']}` |")
    bad = [r for r in rows if r["verdict"] != "PASS"]
    if bad:
        lines += ["", f"## Failed cases (first {worst * 4})", ""]
        lines += [f"- `{r['case']}`: {r['verdict']}: {r['failed'] or r['error']}"
                  for r in bad[:worst * 4]]
    atomic_write_text(path, "\n".join(lines) + "\n")


def run_campaign(camp: Campaign, out: Path, processes: int = 1, *, plant_fmu, controller_fmu,
                 log=print, stream=None) -> dict:
    """Run the cases not yet in ``out/results.csv``, append each as it finishes, then write
    ``junit.xml`` and ``report.md`` from the whole table. Returns counts and timings."""
    out = Path(out)
    stream = stream or sys.stderr  # looked up per call: the progress follows a redirection
    cols = columns(camp.axes)
    path = out / RESULTS
    done = read_results(path, cols)
    if done is None:
        raise CampaignError(f"{path}: its columns are not this campaign's; use another --out")
    by_key = {r["case"]: r for r in done}
    todo = [c for c in camp.cases if c.key not in by_key]
    if done:
        log(f"golfrig campaign: resuming: {len(camp.cases) - len(todo)} of {len(camp.cases)} "
            f"cases already in {path}, skipped; {len(todo)} to run")
    _write_csv(path, cols, [by_key[c.key] for c in camp.cases if c.key in by_key])
    t0, fails, k = time.perf_counter(), 0, 0
    plant_fmu, controller_fmu = str(plant_fmu), str(controller_fmu)
    with path.open("a", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols, lineterminator="\n")

        def record(r):
            nonlocal fails, k
            row = result_row(r)
            w.writerow(row)
            f.flush()
            by_key[row["case"]] = row
            k += 1
            fails += row["verdict"] != "PASS"
            el = time.perf_counter() - t0
            eta = el / k * (len(todo) - k)
            stream.write(f"  [{k}/{len(todo)}] cases done, {fails} failed so far, "
                         f"{el:.1f} s elapsed, ETA {eta:.1f} s\n")
            stream.flush()

        processes = max(1, min(processes, len(todo) or 1))
        if processes == 1:
            for c in todo:
                record(run_case(c, plant_fmu, controller_fmu))
        else:  # one case per task, spawned workers (see rigs.throughput on fork)
            ctx = multiprocessing.get_context("spawn")
            pool = ProcessPoolExecutor(max_workers=processes, mp_context=ctx)
            try:
                futs = [pool.submit(_run_chunk, ([c], plant_fmu, controller_fmu))
                        for c in todo]
                for fu in as_completed(futs):
                    for r in fu.result():
                        record(r)
            except BaseException:  # SIGINT: drop the queued cases, keep the rows written
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown()
    wall = time.perf_counter() - t0
    rows = [by_key[c.key] for c in camp.cases]  # file order, whatever the finishing order
    _write_csv(path, cols, rows)
    write_junit(out / JUNIT, camp.name, rows)
    write_report(out / REPORT, camp.name, rows)
    return dict(cases=len(rows), ran=len(todo), skipped=len(rows) - len(todo),
                passed=sum(r["verdict"] == "PASS" for r in rows),
                failed=sum(r["verdict"] != "PASS" for r in rows), seconds=wall)


def cmd_campaign(args) -> int:
    from .atomic import OutputBusy, OutputError, folder_lock, writable_dir

    try:
        if not isinstance(args.processes, int) or args.processes < 1:
            raise CampaignError(f"--processes {args.processes}: allowed an integer >= 1")
        camp = load_campaign(args.file)
        out = writable_dir(args.out, "--out")
        fmu_dir = writable_dir(args.fmu_dir, "--fmu-dir")
    except (CampaignError, OutputError) as e:
        print(f"golfrig campaign: {e}", file=sys.stderr)
        return EXIT_USAGE
    from .cli import ensure_fmus

    try:
        with folder_lock(out, "--out"):
            fmus = ensure_fmus(fmu_dir)
            print(f"golfrig campaign: {camp.name}: {len(camp.cases)} cases over "
                  f"{', '.join(camp.axes) or 'no axes'}; {args.processes} process(es); "
                  f"results in {out}", flush=True)
            s = run_campaign(camp, out, args.processes, plant_fmu=fmus["plant"],
                             controller_fmu=fmus["controller"])
    except KeyboardInterrupt:
        print(f"golfrig campaign: interrupted (SIGINT); the finished cases are kept in "
              f"{out / RESULTS}: run the same command again to resume", file=sys.stderr)
        return 130
    except OutputBusy as e:
        print(f"golfrig campaign: {e}", file=sys.stderr)
        return EXIT_USAGE
    except CampaignError as e:
        print(f"golfrig campaign: {e}", file=sys.stderr)
        return EXIT_USAGE
    rate = s["ran"] / s["seconds"] if s["seconds"] > 0 and s["ran"] else math.nan
    print(f"golfrig campaign: {s['passed']}/{s['cases']} cases pass ({s['ran']} run, "
          f"{s['skipped']} skipped as already done; {rate:.3g} cases/s); "
          f"{out / RESULTS}, {out / JUNIT}, {out / REPORT}")
    print(json.dumps(s))
    return EXIT_OK if s["failed"] == 0 else EXIT_FAILED


def register_cli(sub) -> None:
    p = sub.add_parser(
        "campaign", help="run a test campaign (TOML file): many swings, verdicts, reports",
        description="Expand the campaign file's axes into cases, check every case before "
        "any runs, run them on local processes (progress: cases done, failures so far, "
        "ETA) and write results.csv (one row per case: axis values, every requirement's "
        "verdict, value, limit and margin), junit.xml and report.md to --out. A case that "
        "errors becomes an ERROR verdict; the campaign goes on. Re-running into the same "
        "--out skips the cases already in results.csv (keyed by their parameters). "
        "Format: docs/campaign.md. Not yet: --scheduler (Dask).",
        epilog="Exit status: 0 every case passed; 2 a bad campaign file (the message names "
        "the key and the line) or a bad option/--out; 3 some case failed a requirement or "
        "errored; 130 SIGINT (finished cases are kept in results.csv).")
    p.add_argument("file", help="campaign file (TOML, format_version = 1)")
    p.add_argument("--out", required=True, help="output folder (checked writable first)")
    p.add_argument("--processes", type=int, default=1, metavar="N",
                   help="local worker processes (default 1: this process)")
    p.add_argument("--fmu-dir", default="build/fmus", help="where the FMUs are built "
                   "(default build/fmus)")
    p.set_defaults(func=cmd_campaign)
