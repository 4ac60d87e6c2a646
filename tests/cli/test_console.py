"""stderr as a ``golfrig`` run uses it (issue 28 item 1): logging configured once per run
(``--quiet``: warnings, default: INFO, ``--verbose``: DEBUG) and one progress display, drawn
on a terminal only and only for a step that lasts (:mod:`rigs.cli.console`)."""

from __future__ import annotations

import io
import logging
import re
import threading

from conftest import run_main

from rigs.cli import console
from rigs.cli.main import build_parser


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _level(*argv) -> int:
    return console.level_of(build_parser().parse_args(list(argv)))


def test_levels_of_the_options():
    assert _level("build") == logging.INFO
    assert _level("build", "--quiet") == logging.WARNING
    assert _level("build", "--verbose") == logging.DEBUG
    assert _level("swing", "--quiet") == logging.WARNING  # swing's own --quiet, same meaning
    assert _level("check-plant", "x.fmu", "--quiet", "--verbose") == logging.DEBUG


def test_logging_is_configured_for_the_run_and_put_back():
    out = io.StringIO()
    mine, other = logging.getLogger("rigs.plan.test"), logging.getLogger("some.library")
    before = logging.getLogger("rigs").level
    for level, shown in ((logging.INFO, ["info", "warning"]), (logging.WARNING, ["warning"]),
                         (logging.DEBUG, ["debug", "info", "warning"])):
        out.seek(0)
        out.truncate()
        with console.configured_logging(level, console.Console(out)):
            for lv in ("debug", "info", "warning"):
                getattr(mine, lv)(f"golfrig {lv}")
            other.info("library info")  # another library's INFO stays out
        text = out.getvalue()
        assert [lv for lv in ("debug", "info", "warning") if f"golfrig {lv}" in text] == shown
        assert "library info" not in text
        # plain by default; at --verbose each record names its level and logger
        first = text.splitlines()[0]
        assert first == (f"DEBUG {mine.name}: golfrig debug" if level == logging.DEBUG
                         else f"golfrig {shown[0]}")
    # after the run: no handler of ours left, the level as it was
    assert not [h for h in logging.getLogger().handlers
                if isinstance(h, console.ConsoleHandler)]
    assert logging.getLogger("rigs").level == before


def test_piped_nothing_is_drawn():
    out = io.StringIO()
    c = console.Console(out, delay=0.0)
    assert not c.status
    with c.step("co-simulation") as st:
        assert st.callback() is None  # no call per step when nothing would show it
    assert out.getvalue() == ""


def test_on_a_terminal_a_long_step_gets_one_line_redrawn_then_cleared():
    tty = _Terminal()
    c = console.Console(tty, delay=0.0)
    seen = threading.Event()
    with c.step("co-simulation", then="measuring") as st:
        progress = st.callback()
        progress(5, 10)
        for _ in range(200):  # the painter thread draws within a REDRAW period
            if "50.0 %" in tty.getvalue():
                break
            seen.wait(0.02)
        c.write("a log record\n")  # clears the line, writes, draws it again
        progress(10, 10)
        for _ in range(200):
            if "done; measuring" in tty.getvalue():
                break
            seen.wait(0.02)
    text = tty.getvalue()
    assert re.search(r"\r\x1b\[K  co-simulation \|#{12}\.{12}\|  50\.0 %  \d+\.\d s", text)
    assert "\r\x1b[Ka log record\n  co-simulation |" in text
    assert "co-simulation done; measuring ..." in text
    assert text.endswith("\r\x1b[K")  # cleared when the step ends: the next output is clean


def test_on_a_terminal_a_short_step_shows_nothing():
    tty = _Terminal()
    with console.Console(tty, delay=60.0).step("planning"):
        pass
    assert tty.getvalue() == ""


def test_quiet_draws_no_line_even_on_a_terminal():
    tty = _Terminal()
    with console.Console(tty, status=False, delay=0.0).step("planning") as st:
        assert st.callback() is None
    assert tty.getvalue() == ""


def test_swing_progress_and_chatter_on_stderr(built_fmus, capsys, tmp_path):
    # --uncertainty none: the ladders' plan (its log line is the robust one's), ~10x cheaper
    common = ["--t-end", "0.5", "--no-plots", "--fmu-dir", built_fmus["plant"].parent,
              "--uncertainty", "none"]
    rc, out, err = run_main(capsys, "swing", *common, "--out", tmp_path / "a")
    assert rc in (0, 3), err
    # piped: the table and verdicts on stdout as before, the planner's line on stderr, and
    # no progress lines (the co-simulation of 0.5 s printed eleven before)
    assert "co-simulation wall time" in out and "requirements (rigs.verify" in out
    assert "planner: E_margin = " in err and "planner:" not in out
    assert "co-simulation" not in err
    rc, out, err = run_main(capsys, "swing", *common, "--out", tmp_path / "b", "--verbose")
    # --verbose: each step's time and the co-simulation every 10 %, as DEBUG records
    assert len(re.findall(r"DEBUG rigs\.cli\.console: co-simulation +\d+\.0 %", err)) == 11
    assert re.search(r"DEBUG rigs\.cli\.console: planning: \d+\.\d\d s", err)
    rc, out, err = run_main(capsys, "swing", *common, "--out", tmp_path / "c", "--quiet")
    assert "planner:" not in err and "co-simulation wall time" in out  # warnings only


def test_campaign_quiet_draws_no_bar(built_fmus, capsys, tmp_path):
    src = tmp_path / "c.toml"
    src.write_text('format_version = 1\nname = "one"\n\n[base]\nmode = "planned"\n'
                   't_end = 1.5\nuncertainty = ["none"]  # a cheap plan: the bar is asked about\n'
                   '\n[axes]\nv_x = [25.0]\n')
    common = ["campaign", src, "--fmu-dir", built_fmus["plant"].parent, "--no-figures"]
    rc, out, err = run_main(capsys, *common, "--out", tmp_path / "a", "--quiet")
    # the summary on stdout as always; the runner's bar (one line per case when piped) not
    assert rc in (0, 3) and "golfrig campaign: " in out and "cases pass" in out, err
    assert "cases done" not in err
    rc, out, err = run_main(capsys, *common, "--out", tmp_path / "b")
    assert "[1/1] cases done" in err  # without --quiet it is there
