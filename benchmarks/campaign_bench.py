"""Benchmark (not a test): ``golfrig campaign`` throughput on 1 and 2 local processes.

Runs one campaign (planned mode, light club, ``--cases`` speeds from 20 m/s in 0.5 m/s
steps, ``--t-end`` s) into a fresh folder with 1 process and again with 2, and prints
cases per second for each, their ratio, and the campaign's overhead per case on one
process: its wall time minus the sum of the cases' own plan + co-simulation times
(``seconds`` of each row), divided by the number of cases (file checking, CSV appends,
progress, JUnit and report). Both runs must give the same table (checked, printed).

Usage:
    python benchmarks/campaign_bench.py              # 8 cases, t_end 4.5 s
    python benchmarks/campaign_bench.py --cases 4 --t-end 2
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import build_fmus  # noqa: E402
from rigs import campaign  # noqa: E402

KEEP = ("case", "verdict") + tuple(f"{q}.{f}" for q in campaign.REQUIREMENTS
                                   for f in ("verdict", "value", "margin"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--t-end", type=float, default=4.5)
    a = ap.parse_args()
    fmus = build_fmus.build()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "bench.toml"
        stop = 20.0 + 0.5 * (a.cases - 1)
        src.write_text(f"format_version = 1\nname = \"bench\"\n[base]\nt_end = {a.t_end}\n"
                       f"[axes]\nv_x = {{start = 20.0, stop = {stop}, step = 0.5}}\n")
        camp = campaign.load_campaign(src)
        runs, tables = {}, {}
        for n in (1, 2):
            out = Path(tmp) / f"out{n}"
            camp = campaign.load_campaign(src)  # fresh, unplanned scenarios
            s = campaign.run_campaign(camp, out, n, plant_fmu=fmus["plant"],
                                      controller_fmu=fmus["controller"], log=lambda *_: None)
            rows = campaign.read_results(out / campaign.RESULTS, campaign.columns(camp.axes))
            runs[n] = (s, sum(float(r["seconds"]) for r in rows))
            tables[n] = [{k: r[k] for k in KEEP} for r in rows]
    for n, (s, own) in runs.items():
        print(f"{n} process(es): {s['cases']} cases in {s['seconds']:.2f} s = "
              f"{s['cases'] / s['seconds']:.3f} cases/s (cases' own time {own:.2f} s)")
    s1, own1 = runs[1]
    print(f"speed-up 2 vs 1 process: {runs[1][0]['seconds'] / runs[2][0]['seconds']:.2f}x")
    print(f"campaign overhead per case (1 process): "
          f"{1e3 * (s1['seconds'] - own1) / s1['cases']:.1f} ms")
    print(f"same table on 1 and 2 processes: {tables[1] == tables[2]}")
    return 0 if tables[1] == tables[2] else 1


if __name__ == "__main__":
    sys.exit(main())
