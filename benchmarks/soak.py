"""Soak benchmark: thousands of planned, co-simulated swings in one process; RSS, open file
descriptors and memory maps.

A campaign runs many swings in one process. Each swing used to leave ~0.9 MB of RSS and
26 memory maps behind (each run unzipped the FMUs into a new folder and loaded a new copy
of their binaries), until the process hit the kernel's map limit after ~2,500 swings and
aborted. Now the FMUs are unzipped once per process (rigs.cosim.fmu_cache) and the shim reuses
its parked instances whatever their name. This script measures it (issue 9; issue 27
item 5: planned swings, file descriptors):

    python benchmarks/soak.py [--swings 10000] [--plan] [--t-end 0.05] [--warmup 100]
                              [--robust-every N] [--minutes M]

It builds the FMUs into a temp folder, runs ``--warmup`` swings, reads RSS
(/proc/self/statm), the open file descriptors (/proc/self/fd) and the number of lines of
/proc/self/maps, runs the rest and prints them every ``--every`` swings with the growth
over the last ``--every`` swings (the trend), and at the end. ``--plan``: every swing is a
fresh planned-mode scenario planned by the planner (``rigs.plan.scenarios.plan``: its
sampled-reference runs on the compiled core), v_x cycling over 24, 26, 28 and 30 m/s,
then co-simulated, what ``golfrig swing`` and a campaign case do (``--robust-every N``:
only every N-th plan by the robust search, the others by the ladders, ``--uncertainty
none``: 10,000 robust plans take ~6 h of one core); without it the plan is
fixed (E_margin = 1.011) and only the co-simulation is measured. ``--minutes``: stop
after this wall time even if fewer swings ran (the count is printed). Target (issue 9,
issue 27): RSS growth < 20 MB after the warm-up, no growth of the map count or of the
file descriptors. Every ``--every``-th swing is compared with the first swing of the same
v_x (the same run must give the same rows, bit for bit). Memory is noisy: read the trend,
not one number. Not a test (no timed or memory assertion in the suite;
``tests/cosim/test_soak.py`` bounds a short run).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import build_fmus  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402
from rigs.outputs.procstat import map_count, rss_bytes  # noqa: E402
from rigs.plan.scenarios import fmu_parameters, paper_scenario, plan  # noqa: E402

TARGET_MB = 20.0  # RSS growth allowed after the warm-up [MB]
SPEEDS = (24.0, 26.0, 28.0, 30.0)  # m/s: --plan cycles v_x over these


def map_limit() -> int | None:
    """The kernel's per-process map limit (vm.max_map_count), if readable."""
    try:
        return int(Path("/proc/sys/vm/max_map_count").read_text())
    except (OSError, ValueError):
        return None


def fd_count() -> int:
    """Open file descriptors of this process (entries of /proc/self/fd)."""
    return len(os.listdir("/proc/self/fd"))


def _quiet(*_a, **_k):
    return None


def _swinger(a, fmus):
    """A function ``swing(i) -> (v_x, rows)`` of the soak's i-th swing."""
    fixed = paper_scenario("planned", h=a.h, t_end=a.t_end)
    fixed.pc = fixed.pc._replace(E_margin=1.011)  # fixed: the planner is not measured
    fixed_params = fmu_parameters(fixed)

    def swing(i):
        robust = a.plan and i % a.robust_every == 0
        if a.plan:
            sc = paper_scenario("planned", v_x=SPEEDS[i % len(SPEEDS)], h=a.h, t_end=a.t_end)
            if not robust:
                sc.uncertainty = ()  # golfrig swing --uncertainty none: the ladders
            plan(sc, log=_quiet)
            pp, cp = fmu_parameters(sc)
        else:
            sc, (pp, cp) = fixed, fixed_params
        r = cosimulate(fmus["plant"], fmus["controller"], t_end=a.t_end, h=a.h,
                       plant_params=pp, controller_params=cp)
        if r.error is not None:
            raise SystemExit(f"swing {i} failed: {r.error}")
        return (sc.pc.v_x, robust), r.data
    return swing


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--swings", type=int, default=10_000, help="swings after the warm-up")
    ap.add_argument("--warmup", type=int, default=100, help="swings before the baseline")
    ap.add_argument("--t-end", type=float, default=0.05, help="simulated time per swing [s]")
    ap.add_argument("--h", type=float, default=1e-3, help="macro step [s]")
    ap.add_argument("--every", type=int, default=1000, help="print every N swings")
    ap.add_argument("--plan", action="store_true", help="plan every swing (planned mode)")
    ap.add_argument("--robust-every", type=int, default=1, metavar="N",
                    help="with --plan: every N-th swing is planned by the robust search "
                    "(the default planner, ~2 s of CPU a plan), the others by the ladders "
                    "on the model alone (--uncertainty none, ~15 ms); default 1: all robust")
    ap.add_argument("--minutes", type=float, default=None,
                    help="stop after this wall time [min] (default: all --swings)")
    ap.add_argument("--figure", type=Path, default=None, metavar="PNG",
                    help="draw RSS, file descriptors and maps against the swings into PNG "
                    "(docs/figures/soak.png in docs/safety.md)")
    a = ap.parse_args(argv)
    if a.robust_every < 1:
        ap.error(f"--robust-every {a.robust_every}: allowed an integer >= 1")
    trace = []  # (swings, RSS growth [MB], fds, maps) at each printed line
    with tempfile.TemporaryDirectory(prefix="golfrig_soak_") as tmp:
        fmus = build_fmus.build(Path(tmp), force=True)
        swing = _swinger(a, fmus)
        first = {}
        for i in range(a.warmup):
            v, data = swing(i)
            first.setdefault(v, data.tobytes())
        rss0, maps0, fds0, t0 = rss_bytes(), map_count(), fd_count(), time.perf_counter()
        kind = (f"planned (every {a.robust_every}. by the robust search, the others by "
                f"the ladders) " if a.plan and a.robust_every > 1
                else "planned " if a.plan else "")
        print(f"up to {a.swings} {kind}swings of {a.t_end} s "
              f"(h = {a.h} s) after {a.warmup} warm-up swings; baseline RSS "
              f"{rss0 / 1e6:.1f} MB, {fds0} fds, {maps0} maps (limit {map_limit()})")
        print(f"{'swings':>8} {'RSS [MB]':>9} {'growth [MB]':>12} {'last N [kB]':>12} "
              f"{'fds':>5} {'maps':>6} {'ms/swing':>9}")
        same, last_rss, done = True, rss0, 0
        deadline = t0 + 60.0 * a.minutes if a.minutes else None
        for i in range(1, a.swings + 1):
            v, data = swing(a.warmup + i)
            done = i
            out_of_time = deadline is not None and time.perf_counter() > deadline
            if i % a.every == 0 or i == a.swings or out_of_time:
                same = same and data.tobytes() == first.setdefault(v, data.tobytes())
                rss = rss_bytes()
                print(f"{i:>8} {rss / 1e6:>9.1f} {(rss - rss0) / 1e6:>12.2f} "
                      f"{(rss - last_rss) / 1e3:>12.0f} {fd_count():>5} {map_count():>6} "
                      f"{1e3 * (time.perf_counter() - t0) / i:>9.2f}", flush=True)
                last_rss = rss
                trace.append((i, (rss - rss0) / 1e6, fd_count(), map_count()))
            if out_of_time:
                break
        growth = (rss_bytes() - rss0) / 1e6
        dmaps, dfds = map_count() - maps0, fd_count() - fds0
    ok = growth < TARGET_MB and dmaps <= 0 and dfds <= 0
    print(f"{done} swings after the warm-up: RSS growth {growth:.2f} MB (target < "
          f"{TARGET_MB} MB), map count change {dmaps:+d}, file descriptors {dfds:+d} (target "
          f"<= 0 each): {'meets' if ok else 'MISSES'} the target; every sampled swing "
          f"{'equals' if same else 'DIFFERS FROM'} the first of its v_x, bit for bit")
    if a.figure is not None and trace:
        _figure(a, trace, fds0, maps0)
    return 0


def _figure(a, trace, fds0, maps0) -> None:
    """RSS growth, and the changes of file descriptors and maps, against the swings."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [t[0] for t in trace]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(n, [t[1] for t in trace], "o-", label="RSS growth [MB]")
    ax.plot(n, [t[2] - fds0 for t in trace], "s--", label="file descriptors (change)")
    ax.plot(n, [t[3] - maps0 for t in trace], "^:", label="memory maps (change)")
    ax.axhline(TARGET_MB, color="r", lw=0.8, label=f"RSS bound {TARGET_MB:g} MB")
    ax.set_xlabel("swings after the warm-up")
    ax.set_ylabel("MB (RSS), count (fds, maps)")
    kind = ("freshly planned" if a.plan else "fixed-plan")
    ax.set_title(f"soak: {n[-1]} {kind} swings of {a.t_end:g} s in one process", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.figure, dpi=90)
    plt.close(fig)
    print(f"figure: {a.figure}")


if __name__ == "__main__":
    sys.exit(main())
