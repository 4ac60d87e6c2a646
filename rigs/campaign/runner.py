"""Test campaigns: many swings, one verdict per requirement per case (issue 14): running,
resuming and writing a campaign that :func:`rigs.campaign.spec.load_campaign` read.

Before any case runs, every FMU the cases need is checked readable (:func:`check_fmus`)
and a vendor plant is checked against the plant contract with its probe (``golfrig
swing``'s pre-check, :func:`rigs.plants.check_plant.swing_precheck`) once
(:func:`precheck_vendor`).

:func:`run_campaign` runs the cases (:mod:`rigs.campaign.executors`: this process, it and local
worker processes, or a Dask scheduler), appends one row per finished case to ``results.csv``
(so an interrupted campaign resumes: a re-run skips the cases already in it, keyed by
their axis values, and says so), writes its columns' types and units to
``results.schema.json`` and ``junit.xml``, ``report.md`` and ``report.html`` with its
figures from the whole table (:mod:`rigs.campaign.report`,
:mod:`rigs.campaign.report_html`). The verdicts are
:func:`rigs.verify.requirements.evaluate`'s: the same mechanism as ``golfrig swing``'s.

The campaign's names (the file's schema of :mod:`rigs.campaign.spec`, the table of
:mod:`rigs.campaign.report`) are importable from here too, as ``golfrig campaign``
(:mod:`rigs.cli.campaign`), the tests and the benchmark use them.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import os
import sys
import time
from pathlib import Path

from rigs.campaign.oracle import finish as finish_oracle
from rigs.campaign.oracle import oracle_columns, read_done
from rigs.campaign.parquet import PARQUET, require_parquet, write_parquet
from rigs.campaign.report import (
    FIGURES,
    JUNIT,
    REPORT,
    RESULTS,
    SCHEMA,
    UNITS,
    clean_margin,
    columns,
    failure_figure,
    fmt_value,
    num,
    read_results,
    requirement_columns,
    result_row,
    verdict_cells,
    write_csv,
    write_junit,
    write_report,
    write_schema,
)
from rigs.campaign.report_html import REPORT_HTML, write_report_html
from rigs.campaign.spec import (
    FORMAT_VERSION,
    REQUIREMENTS,
    Campaign,
    CampaignError,
    Case,
    fmu_problem,
    load_campaign,
)

__all__ = ["FORMAT_VERSION", "REQUIREMENTS", "RESULTS", "SCHEMA", "JUNIT", "REPORT",
           "REPORT_HTML", "PARQUET", "FIGURES",
           "CampaignError", "Case", "Campaign", "load_campaign", "run_campaign", "columns",
           "read_results", "result_row", "num", "fmt_value", "requirement_columns",
           "verdict_cells", "clean_margin"]

#: Exit status: every case passed / bad file or usage / some case failed or errored.
EXIT_OK, EXIT_USAGE, EXIT_FAILED = 0, 2, 3
_num = num  # the name the first slice's tests and benchmark use


def check_fmus(fmus: dict) -> None:
    """Every FMU the campaign runs is readable (fmpy reads its model description), checked
    before any case runs; raises :class:`CampaignError` naming the FMU and the reason."""
    for name, p in fmus.items():
        msg = fmu_problem(p)
        if msg:
            raise CampaignError(f"the {name} FMU: {msg}")


def campaign_fmus(camp: Campaign, fmus, plant_fmu=None, controller_fmu=None) -> dict:
    """name -> Path of the FMUs ``camp`` runs: ``fmus``, the first slice's shorthands,
    the file's own (they take precedence), the native ones with ``[fmus] native``;
    :class:`CampaignError` when one it needs is missing."""
    fmus = dict(fmus or {})
    if plant_fmu is not None:
        fmus["plant"] = plant_fmu
    if controller_fmu is not None:
        fmus["controller"] = controller_fmu
    fmus.update(camp.fmus)
    missing = [n for n in camp.needs if n not in fmus]
    if missing:
        raise CampaignError(f"no {', '.join(missing)} FMU given for this campaign")
    fmus = {n: Path(fmus[n]) for n in camp.needs}
    return native_fmus(fmus) if camp.native else fmus


def native_fmus(fmus: dict) -> dict:
    """``fmus`` with the plant and controller replaced by their native FMUs
    (``[fmus] native = true``): ``build_fmus.build_native_fmus`` next to the pythonfmu ones
    (built or rebuilt when missing or stale)."""
    import build_fmus

    try:
        built = build_fmus.build_native_fmus(Path(fmus["plant"]).parent, fmus)
    except build_fmus.BuildError as e:
        raise CampaignError(f"[fmus] native = true: {e}") from None
    return {**fmus, "plant": built["plant_native"], "controller": built["controller_native"]}


def precheck_vendor(camp: Campaign, plant, log=print) -> int:
    """``golfrig swing --plant FILE --mapping SSD``'s pre-check of a vendor plant (the
    contract check and the open-loop probe, :func:`rigs.plants.check_plant.swing_precheck`), run
    before any case: once per distinct (golfrig plant parameters, macro step) the cases
    compare the plant with, usually once. Raises :class:`CampaignError` with the checker's
    findings when the plant fails it. Returns the number of checks run."""
    from rigs.plants.check_plant import PlantFileError, swing_precheck
    from rigs.plants.isolate import PlantCrashed, call_isolated

    mapping = camp.mapping
    seen = {}
    for c in camp.cases:
        seen.setdefault((tuple(c.scenario.pm), c.scenario.h), c)
    for c in seen.values():
        sc = c.scenario
        ref = ("the mapping's golfrig parameters" if mapping is not None and mapping.model
               else f"variant = {c.run['variant']}")
        try:  # isolated: the pre-check loads and probes the plant in a child process
            check = (call_isolated(swing_precheck, plant, mapping, sc, ref) if camp.isolate
                     else swing_precheck(plant, mapping, sc, ref))
        except (PlantFileError, ValueError) as e:  # MappingError is a ValueError
            raise CampaignError(f"the vendor plant {plant}: {e}") from None
        except PlantCrashed as e:
            raise CampaignError(f"{e}; no case was run") from None
        if not check.ok:
            raise CampaignError(
                f"the vendor plant {plant} fails golfrig swing's contract check (for case "
                f"{c.key or '(base)'}: h = {sc.h:g} s, {ref}); no case was run. Fix the "
                f"mapping (golfrig check-plant --write-mapping drafts one):\n"
                + check.format(show_info=False))
        log(f"golfrig campaign: the vendor plant {Path(plant).name} passes the contract "
            f"check and its probe (h = {sc.h:g} s, {ref}; "
            f"{len(check.of('warning'))} warning(s))")
    return len(seen)


def drop_partial_row(path: Path) -> int:
    """Cut ``path`` back to its last complete line (a row ends in a newline; one cut short
    by a full disk or a power cut does not) and return the bytes dropped (0: none)."""
    try:
        with open(path, "rb+") as f:
            size = f.seek(0, os.SEEK_END)
            if size == 0:
                return 0
            f.seek(size - 1)
            if f.read(1) == b"\n":
                return 0
            keep = 0
            for back in range(size, 0, -65536):  # the last newline, from the end
                start = max(0, back - 65536)
                f.seek(start)
                k = f.read(back - start).rfind(b"\n")
                if k >= 0:
                    keep = start + k + 1
                    break
            f.truncate(keep)
            return size - keep
    except FileNotFoundError:
        return 0


class RowAppender:
    """``results.csv`` open for appending, one finished case's row at a time: each row is
    one ``write`` of the whole line, and a write that fails or falls short (a full disk)
    cuts the file back to its last complete row before it raises :class:`OSError` (so
    the file never ends in half a row, and a resumed campaign re-runs just the cases not
    in it). Rows reach the kernel at once (an unbuffered descriptor): a ``kill -9`` of
    the campaign loses no finished case."""

    def __init__(self, path: Path, cols):
        self.path, self.cols = Path(path), cols
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        os.close(self.fd)

    def append(self, row: dict, kept: int) -> None:
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=self.cols, lineterminator="\n").writerow(row)
        data = buf.getvalue().encode("utf-8")
        size = os.fstat(self.fd).st_size
        try:
            view = memoryview(data)
            while view:  # a short write (the disk filled mid-row): the next one says why
                n = os.write(self.fd, view)
                if n <= 0:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                view = view[n:]
        except OSError as e:
            os.ftruncate(self.fd, size)
            raise OSError(e.errno, f"cannot append to {self.path}: {e.strerror}; the {kept} "
                          f"cases finished before are kept there: free space and run the "
                          f"same command again to resume") from None


def requirement_units(camp: Campaign) -> dict:
    """Each requirement's unit: the built-in ones' (:data:`rigs.campaign.report.UNITS`) and
    the funnels' (their signal's unit)."""
    units = dict(UNITS)
    for c in camp.cases[:1]:
        units.update({f.name: f.unit for f in c.spec.funnels})
    return units


class Progress:
    """The progress line: a bar, cases done, failures so far, elapsed time, ETA. A terminal
    gets one updating line; a log file one line per finished case."""

    def __init__(self, total: int, stream, width: int = 24):
        self.total, self.stream, self.width = total, stream, width
        self.done = self.failed = 0
        self.t0 = time.perf_counter()
        self.tty = hasattr(stream, "isatty") and stream.isatty()

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += bool(failed)
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done)
        fill = int(round(self.width * self.done / max(self.total, 1)))
        bar = "#" * fill + "." * (self.width - fill)
        line = (f"  [{self.done}/{self.total}] cases done |{bar}| {self.failed} failed so "
                f"far, {el:.1f} s elapsed, ETA {eta:.1f} s")
        end = "\n" if not self.tty or self.done == self.total else ""
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()


def run_campaign(camp: Campaign, out: Path, processes: int = 1, *, plant_fmu=None,
                 controller_fmu=None, fmus: dict | None = None, scheduler: str | None = None,
                 log=print, stream=None, figures: bool = True, oracle: bool = False,
                 should_stop=None, parquet: bool = False) -> dict:
    """Run the cases not yet in ``out/results.csv``, append each as it finishes, then write
    ``junit.xml``, ``report.md``, ``report.html`` and the figures from the whole table.

    Nothing is lost: each finished case's row is appended whole (:class:`RowAppender`),
    once; a file that ends in a row cut short is cut back to its last complete row first
    (:func:`drop_partial_row`), so a re-run after a ``kill -9``, a SIGTERM or a full disk
    runs exactly the cases missing, and the final table (rewritten atomically in the
    file's case order) is an uninterrupted run's. A write that fails raises ``OSError``
    saying what is kept and how to resume.

    ``fmus``: name -> FMU path (``plant``, ``controller``, ``tracking``, ``hil_stub``; the
    campaign file's own FMU files, e.g. ``vendor``, take precedence);
    ``plant_fmu``/``controller_fmu`` are the first slice's shorthand. ``scheduler``: a
    Dask scheduler address (then ``processes`` is not used). Every needed FMU is checked
    readable, and a vendor plant passes :func:`precheck_vendor`, before any case runs.
    ``oracle``: the oracle's verdict on each failed case (:mod:`rigs.campaign.oracle`).
    A campaign with ``[planning] warm = true`` runs in the two phases of
    :func:`rigs.campaign.warm.run_warm` (local processes only; results.csv gets
    ``plan_path`` and ``plan_runs``); with ``[fmus] native = true`` the native FMUs judge
    (:func:`campaign_fmus`).
    ``parquet``: also ``results.parquet``, the table typed (:mod:`rigs.campaign.parquet`;
    pyarrow is checked before any case runs).
    ``should_stop``: the CLI's :class:`rigs.cosim.interrupts.StopRequest` (SIGINT, SIGTERM
    stop this process's case at its next macro step and end the campaign; the case runs
    again on the next run). Returns counts and timings (and, with a scheduler,
    ``workers`` and ``executions``)."""
    from rigs.campaign.executors import run_dask, run_local
    from rigs.campaign.warm import plan_fields, run_warm, with_plan_columns

    out = Path(out)
    stream = stream or sys.stderr  # looked up per call: the progress follows a redirection
    fmus = campaign_fmus(camp, fmus, plant_fmu, controller_fmu)
    if camp.planning and scheduler:
        raise CampaignError("[planning] warm = true runs on local processes (--processes), "
                            "not on a Dask scheduler")
    check_fmus(fmus)
    if parquet:
        require_parquet()
    if "vendor" in fmus:
        precheck_vendor(camp, fmus["vendor"], log=log)
    cols = oracle_columns(with_plan_columns(columns(camp.axes, camp.requirements),
                                            camp.planning is not None), oracle)
    path = out / RESULTS
    cut = drop_partial_row(path)
    if cut:
        log(f"golfrig campaign: {path} ended in a row cut short ({cut} bytes, e.g. by a full "
            f"disk): dropped, its case runs again")
    done = read_done(path, cols)
    if done is None:
        raise CampaignError(f"{path}: its columns are not this campaign's; use another --out")
    by_key = {r["case"]: r for r in done}
    todo = [c for c in camp.cases if c.key not in by_key]
    if done:
        skipped = [c.key for c in camp.cases if c.key in by_key]
        shown = ", ".join(skipped[:3]) + (", ..." if len(skipped) > 3 else "")
        log(f"golfrig campaign: resuming: {len(skipped)} of {len(camp.cases)} cases already "
            f"in {path}, skipped (not recomputed: {shown}); {len(todo)} to run")
    write_csv(path, cols, [by_key[c.key] for c in camp.cases if c.key in by_key])
    units = requirement_units(camp)
    write_schema(out / SCHEMA, camp.axes, camp.requirements, units,
                 extra=plan_fields() if camp.planning else ())
    by_index = {c.index: c for c in camp.cases}
    bar = Progress(len(todo), stream)
    t0 = time.perf_counter()
    info = {}
    with RowAppender(path, cols) as appender:

        def record(r):
            if r["key"] in by_key:
                return  # once per case, whatever reported it twice
            data = r.pop("data", None)
            fig = ""
            if figures and data is not None:
                try:
                    fig = failure_figure(out, r["index"], data, by_index[r["index"]].scenario)
                except Exception as e:  # noqa: BLE001 - a figure must not lose the row
                    log(f"golfrig campaign: no figure for {r['key']}: {e}")
            row = result_row(r, fig)
            appender.append(row, len(by_key))
            by_key[row["case"]] = row
            bar.update(row["verdict"] != "PASS")

        if todo and camp.planning:
            info = run_warm(camp, todo, fmus, processes, record, mapping=camp.mapping,
                            log=log, should_stop=should_stop)
        elif todo and scheduler:
            info = run_dask(todo, fmus, scheduler, record, log=log, mapping=camp.mapping)
        elif todo:
            run_local(todo, fmus, max(1, min(processes, len(todo))), record,
                      mapping=camp.mapping, log=log, should_stop=should_stop)
    wall = time.perf_counter() - t0
    rows = [by_key[c.key] for c in camp.cases]  # file order, whatever the finishing order
    try:  # each atomically: a failed write leaves the appended rows as they are
        write_csv(path, cols, rows)
        write_junit(out / JUNIT, camp.name, rows, camp.axes, units)
        write_report(out, camp.name, camp.axes, camp.requirements, rows, units=units)
        if oracle:  # issue 22 item 3: impossible, or the planner short?
            finish_oracle(camp, out, rows, cols, log)
        # after the oracle: its verdicts (the rows' "oracle" cells) go into the page too
        write_report_html(out, camp.name, camp.axes, camp.requirements, rows, units=units)
        if parquet:  # typed by the schema as written (the oracle's column included)
            write_parquet(out / PARQUET, rows, json.loads((out / SCHEMA).read_text()))
    except OSError as e:
        raise OSError(e.errno, f"cannot write the campaign's reports to {out}: {e.strerror}; "
                      f"all {len(rows)} cases are in {path}: free space and run the same "
                      f"command again (nothing is re-run)") from None
    return dict(cases=len(rows), ran=len(todo), skipped=len(rows) - len(todo),
                passed=sum(r["verdict"] == "PASS" for r in rows),
                failed=sum(r["verdict"] != "PASS" for r in rows), seconds=wall, **info)
