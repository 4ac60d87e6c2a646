#!/usr/bin/env python3
"""Run golfrig's property tests for many consecutive hypothesis seeds and report failures.

CI runs the property tests derandomised (the ``ci`` profile of ``tests/conftest.py``), so it
sees one fixed set of examples. This script checks that the tests pass for *other* draws
too: it runs ``python -m pytest --hypothesis-seed=N`` once per seed, one after the other,
with the ``sweep`` profile (random draws from the seed, no deadline, no example database,
so one seed cannot replay another's failure).

Usage::

    python scripts/hypothesis_seeds.py                 # seeds 0..99, the property tests
    python scripts/hypothesis_seeds.py --start 100 --count 20 tests/model/test_maths.py

Prints one line per failing seed (the failing test ids) and a summary line
``N/M seeds passed``; exit status 0 if every seed passed, 1 otherwise, 2 for a usage error.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Every test that uses ``@given`` (the files of property tests, and the single property
#: tests of files whose other tests build FMUs, which a seed does not change).
PROPERTY_TESTS = (
    "tests/model/test_maths.py",
    "tests/hil/test_hil_wire.py",
    "tests/plants/test_contract.py::test_conversion_is_invertible",
    "tests/plants/test_mapping.py::test_round_trip_property",
    "tests/plan/test_plan_backswing.py::test_posture_first_meets_the_wrist_target_whenever_the_box_allows",
    "tests/plan/test_plan_backswing.py::"
    "test_follow_through_posture_first_meets_the_wrist_target_whenever_the_box_allows",
    "tests/plan/test_plan_backswing.py::"
    "test_controlled_release_meets_the_wrist_target_in_the_downswing",
    "tests/plan/test_plan_backswing.py::"
    "test_backswing_cap_lowers_the_target_and_keeps_ddtheta_continuous",
    "tests/plan/test_plan_file.py::test_round_trip_any_floats",
    "tests/plan/test_planner.py::test_allocation_keeps_ddtheta_on_target_when_the_box_allows",
    "tests/plan/test_planner.py::test_allocation_stays_in_its_box_and_is_best_inside_it",
    "tests/experiment/test_tracking.py::test_hermite_is_exact_for_a_cubic",
    "tests/experiment/test_tracking.py::test_feedforward_is_held_and_speeds_linear",
    "tests/experiment/test_tracking.py::test_pd_sign_and_saturation",
    # the bad-file tests run the CLI on mutated files (a vertical tab in a plan's unit
    # made a two-line error: found by a random draw, not by CI's fixed examples)
    "tests/cli/test_bad_files.py::test_bad_plan_file_one_line",
    "tests/cli/test_bad_files.py::test_bad_plant_fmu_one_line",
    "tests/cli/test_bad_files.py::test_bad_mapping_one_line",
    "tests/cli/test_bad_files.py::test_bad_campaign_file_one_line",
    "tests/cli/test_bad_files.py::test_bad_hil_endpoint_one_line",
)


def run_seed(seed: int, targets, python: str = sys.executable) -> tuple[bool, list[str], str]:
    """Run ``targets`` once with ``--hypothesis-seed=seed``.

    Returns ``(passed, failing test ids, last output lines)``.
    """
    env = dict(os.environ, HYPOTHESIS_PROFILE="sweep")
    env.pop("CI", None)
    cmd = [python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rf",
           f"--hypothesis-seed={seed}", *targets]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    out = proc.stdout + proc.stderr
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", out, flags=re.M)
    tail = "\n".join(out.strip().splitlines()[-3:])
    return proc.returncode == 0, failed, tail


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("targets", nargs="*", default=list(PROPERTY_TESTS),
                    help="pytest files or node ids (default: every property test: "
                         + ", ".join(PROPERTY_TESTS) + ")")
    ap.add_argument("--start", type=int, default=0, help="first seed (default 0)")
    ap.add_argument("--count", type=int, default=100,
                    help="number of consecutive seeds, >= 1 (default 100)")
    args = ap.parse_args(argv)
    if args.count < 1:
        ap.error(f"--count = {args.count} is outside the allowed range [1, inf)")
    if args.start < 0:
        ap.error(f"--start = {args.start} is outside the allowed range [0, inf)")

    t0, bad = time.monotonic(), []
    seeds = range(args.start, args.start + args.count)
    print(f"property tests: {' '.join(args.targets)}")
    for seed in seeds:
        ok, failed, tail = run_seed(seed, args.targets)
        if not ok:
            bad.append(seed)
            what = ", ".join(failed) if failed else tail
            print(f"seed {seed}: FAILED {what}", flush=True)
    passed = len(seeds) - len(bad)
    print(f"{passed}/{len(seeds)} seeds passed (seeds {seeds.start}..{seeds.stop - 1}, "
          f"{time.monotonic() - t0:.0f} s)")
    if bad:
        print(f"failing seeds: {bad}")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
