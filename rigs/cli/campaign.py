"""``golfrig campaign``: many cases from a TOML file (:mod:`rigs.campaign`): verdicts,
results CSV, JUnit, report."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys

from rigs.cli.console import console_of
from rigs.cosim.interrupts import StopRequest, Terminated


def cmd_campaign(args) -> int:
    from rigs.campaign.parquet import ParquetUnavailable
    from rigs.campaign.runner import (
        EXIT_FAILED,
        EXIT_OK,
        EXIT_USAGE,
        JUNIT,
        PARQUET,
        REPORT,
        REPORT_HTML,
        RESULTS,
        CampaignError,
        load_campaign,
        run_campaign,
    )
    from rigs.outputs.atomic import OutputBusy, OutputError, folder_lock, writable_dir

    try:
        if not isinstance(args.processes, int) or args.processes < 1:
            raise CampaignError(f"--processes {args.processes}: allowed an integer >= 1")
        if args.scheduler is not None and not re.fullmatch(r"[a-z+]+://\S+|\S+:\d+",
                                                           args.scheduler):
            raise CampaignError(f"--scheduler {args.scheduler!r}: a Dask scheduler address, "
                                "e.g. tcp://10.0.0.5:8786")
        camp = load_campaign(args.file)
        if args.isolate:
            from rigs.campaign.spec import isolate
            camp = isolate(camp)
        out = writable_dir(args.out, "--out")
        fmu_dir = writable_dir(args.fmu_dir, "--fmu-dir")
    except (CampaignError, OutputError) as e:
        print(f"golfrig campaign: {e}", file=sys.stderr)
        return EXIT_USAGE
    import build_fmus

    try:
        with StopRequest().installed() as stop, folder_lock(out, "--out"), \
                contextlib.ExitStack() as stack:
            # --quiet: no progress bar either (the runner draws its own, one line per case)
            bar = stack.enter_context(open(os.devnull, "w")) if args.quiet else None
            with console_of(args).step("building the FMUs"):
                fmus = build_fmus.build(out_dir=fmu_dir)
            where = (f"Dask scheduler {args.scheduler}" if args.scheduler else
                     f"{args.processes} local process(es)") + (
                         "; each case's plant FMU in a child process" if camp.isolate else "")
            print(f"golfrig campaign: {camp.name}: {len(camp.cases)} cases over "
                  f"{', '.join(camp.axes) or 'no axes'}; {where}; results in {out}",
                  flush=True)
            s = run_campaign(camp, out, args.processes, fmus=fmus, scheduler=args.scheduler,
                             figures=not args.no_figures, stream=bar, oracle=args.oracle,
                             should_stop=stop, parquet=args.parquet)
    except (KeyboardInterrupt, Terminated) as e:
        name = "SIGTERM" if isinstance(e, Terminated) else "SIGINT"
        print(f"golfrig campaign: interrupted ({name}); the finished cases are kept in "
              f"{out / RESULTS}: run the same command again to resume", file=sys.stderr)
        return 143 if name == "SIGTERM" else 130
    except (OutputBusy, CampaignError, ParquetUnavailable) as e:
        print(f"golfrig campaign: {e}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:  # e.g. no scheduler at that address
        print(f"golfrig campaign: {e}", file=sys.stderr)
        return EXIT_USAGE
    rate = s["ran"] / s["seconds"] if s["seconds"] > 0 and s["ran"] else math.nan
    print(f"golfrig campaign: {s['passed']}/{s['cases']} cases pass ({s['ran']} run, "
          f"{s['skipped']} skipped as already done; {rate:.3g} cases/s); "
          f"{out / RESULTS}, {out / JUNIT}, {out / REPORT}, {out / REPORT_HTML}"
          + (f", {out / PARQUET}" if args.parquet else ""))
    print(json.dumps({k: v for k, v in s.items() if k != "executions"}))
    return EXIT_OK if s["failed"] == 0 else EXIT_FAILED


def register_cli(sub) -> None:
    """Add ``campaign`` to a ``golfrig`` argparse ``subparsers``."""
    p = sub.add_parser(
        "campaign", help="run a test campaign (TOML file): many swings, verdicts, reports",
        description="Expand the campaign file's axes into cases, check every case and FMU "
        "(and a vendor plant's pre-check) before any runs, run them on this machine "
        "(--processes) or on a Dask scheduler (--scheduler) with a progress bar (cases "
        "done, failures so far, ETA) and write "
        "results.csv (one row per case: axis values, every requirement's verdict, value, "
        "limit and margin), junit.xml, report.md and report.html with figures to --out. "
        "A case that errors becomes an ERROR verdict; the campaign goes on. Re-running into "
        "the same --out skips the cases already in results.csv (keyed by their parameters) "
        "and says so. Format: docs/campaign.md.",
        epilog="Exit status: 0 every case passed; 2 a bad campaign file (the message names "
        "the key and the line), an unreadable FMU or mapping, a vendor plant that fails "
        "golfrig swing's pre-check (contract check and probe, run once before any case), a "
        "bad option/--out or no scheduler at --scheduler; 3 some case failed a "
        "requirement or errored; 130 SIGINT, 143 SIGTERM (finished cases are kept in "
        "results.csv; a case cut short runs again on the next run). A case whose worker "
        "process is killed runs again on a fresh worker. A full disk stops the campaign "
        "(exit 2) with every finished case kept whole in results.csv.")
    p.add_argument("file", help="campaign file (TOML, format_version = 1)")
    p.add_argument("--out", required=True, help="output folder (checked writable first)")
    p.add_argument("--processes", type=int, default=1, metavar="N",
                   help="local processes running cases, this one included (default 1: "
                   "this process alone; N: it and N - 1 spawned workers)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this Dask distributed scheduler (e.g. tcp://host:8786); the "
                   "FMUs are shipped to its workers, which need golfrig installed")
    p.add_argument("--isolate", action="store_true", help="run each case's plant FMU "
                   "(and a vendor plant's pre-check) in a child process, as the file's "
                   "[fmus] isolate = true: a crash in the FMU's native code (a segfault, "
                   "an abort) becomes that case's ERROR with the signal and the time, and "
                   "the campaign goes on (energy controller, golfrig or vendor plant)")
    p.add_argument("--fmu-dir", default="build/fmus", help="where the FMUs are built "
                   "(default build/fmus)")
    p.add_argument("--no-figures", action="store_true", help="no swing figure per failed "
                   "case (the report's margin plots are still drawn)")
    p.add_argument("--parquet", action="store_true", help="also write results.parquet: the "
                   "table with typed columns (floats, nulls for blanks) and each column's unit "
                   "in its metadata; needs pyarrow (pip install 'golfrig[parquet]')")
    p.add_argument("--oracle", action="store_true", help="ask the optimal-control oracle "
                   "('golfrig limits', 1-2 min per distinct robot) on every failed case: "
                   "infeasible for that robot, or a planner shortfall; an 'oracle' column "
                   "in results.csv and a section in report.md")
    p.set_defaults(func=cmd_campaign)
