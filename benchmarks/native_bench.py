"""Benchmark: the native source-code FMUs next to the pythonfmu FMUs, in one run.

Prints (medians of interleaved rounds; the machine is shared, so only numbers measured
together mean anything; nothing is asserted):

* **co-simulation** through the project's master (``rigs.cosim.master.cosimulate``, the 6 s
  planned swing, h = 1 ms) for the native pair and the pythonfmu pair, each with the
  master's compiled loop (``loop="c"``, ``native/golfrig_master_loop.c``: what
  ``loop="auto"`` runs) and its pure-Python lean loop (``loop="python"``, the fallback
  without a C compiler): µs per macro step of the stepping loop, the real-time factor of
  the whole ``cosimulate`` call (setup and result table included) and of the loop alone,
  the wall and CPU time of the whole call; that every loop gives the same table bit for
  bit; and the largest difference between the two pairs' results over every column;
* **C host**: ``native/c_host.c`` stepping the native plant 6000 times with no Python at
  all (µs per step, from the process's wall time minus an empty run);
* **C master**: the same Gauss-Seidel loop as the master's (the same 8 FMI calls per step)
  in a small stand-alone C program (``LOOP_C`` below, compiled here) on the native pair:
  what the FMUs cost without any Python, as a tool like a HIL target would run them.

Target (issue 15): RTF >= 200 at 1 ms through the project's master (<= 5 µs per step).

Usage: python benchmarks/native_bench.py [--rounds 5] [--fmus DIR]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import build_fmus  # noqa: E402
from rigs.cosim.master import cosimulate  # noqa: E402

T_END, H = 6.0, 1e-3
N = round(T_END / H)


def run_master(fmus, loop, mode=1.0):
    """One ``cosimulate`` call: (wall s, CPU s, loop s, result)."""
    w0, c0 = time.perf_counter(), time.process_time()
    r = cosimulate(fmus[0], fmus[1], t_end=T_END, h=H, controller_params={"mode": mode},
                   logging_on=False, loop=loop)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if r.error:
        raise SystemExit(f"co-simulation failed: {r.error}")
    if r.loop != loop:
        raise SystemExit(f"asked for loop {loop!r}, ran {r.loop!r} ({r.loop_note})")
    return wall, cpu, r.seconds["loop"], r


def c_host_step_us(plant_fmu: Path, tmp: Path) -> float:
    from fmpy import read_model_description

    from native.build_native import compile_c_host

    host = compile_c_host(tmp / "c_host")
    d = tmp / "host_plant"
    with zipfile.ZipFile(plant_fmu) as z:
        z.extractall(d)
    md = read_model_description(str(d))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lib = d / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    lib.chmod(0o755)

    def run(n):
        args = [str(host), str(d), str(lib), md.guid, repr(H), str(n),
                f"{vr['tau1']},{vr['tau2']}", str(vr["theta1"])]
        stdin = "".join("1.0,0.5\n" for _ in range(n))
        t0 = time.perf_counter()
        subprocess.run(args, input=stdin, capture_output=True, text=True, check=True)
        return time.perf_counter() - t0

    return (min(run(N) for _ in range(3)) - min(run(1) for _ in range(3))) / (N - 1) * 1e6


LOOP_C = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "golfrig_fmi2.h"
typedef void *(*inst_t)(const char *, int, const char *, const char *,
                        const fmi2CallbackFunctions *, int, int);
typedef int (*f0_t)(void *);
typedef int (*setup_t)(void *, int, double, double, int, double);
typedef int (*real_t)(void *, const unsigned *, size_t, double *);
typedef int (*int_t)(void *, const unsigned *, size_t, int *);
typedef int (*step_t)(void *, double, double, int);
static void logger(void *e, const char *n, int s, const char *c, const char *m, ...) {
    (void)e; (void)s; (void)c; fprintf(stderr, "%s: %s\n", n, m);
}
typedef struct { void *c; real_t get, set; int_t geti, getb; step_t step; } fmu;
static fmu load(const char *lib, const char *guid) {
    fmu f;
    void *h = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (!h) { fprintf(stderr, "%s\n", dlerror()); exit(2); }
    static fmi2CallbackFunctions cb = {(fmi2CallbackLogger)logger, calloc, free, NULL, NULL};
    f.c = ((inst_t)dlsym(h, "fmi2Instantiate"))("i", 1, guid, "", &cb, 0, 0);
    ((setup_t)dlsym(h, "fmi2SetupExperiment"))(f.c, 0, 0.0, 0.0, 0, 0.0);
    ((f0_t)dlsym(h, "fmi2EnterInitializationMode"))(f.c);
    ((f0_t)dlsym(h, "fmi2ExitInitializationMode"))(f.c);
    f.get = (real_t)dlsym(h, "fmi2GetReal");
    f.set = (real_t)dlsym(h, "fmi2SetReal");
    f.geti = (int_t)dlsym(h, "fmi2GetInteger");
    f.getb = (int_t)dlsym(h, "fmi2GetBoolean");
    f.step = (step_t)dlsym(h, "fmi2DoStep");
    return f;
}
int main(int argc, char **argv) {
    /* plant.so plant_guid ctrl.so ctrl_guid n h; then 9 plant vrs, 4 ctrl in, 7+2 ctrl out,
       2 plant in (24 value references) */
    fmu p = load(argv[1], argv[2]), c = load(argv[3], argv[4]);
    int n = atoi(argv[5]);
    double h = atof(argv[6]), y[9], u[7];
    unsigned v[24];
    int ph, ca;
    for (int i = 0; i < 24; i++) v[i] = (unsigned)atoi(argv[7 + i]);
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int k = 0; k < n; k++) {
        double t = k * h;
        if (p.get(p.c, v, 9, y) || c.set(c.c, v + 9, 4, y) ||
            c.get(c.c, v + 13, 7, u) || c.geti(c.c, v + 20, 1, &ph) ||
            c.getb(c.c, v + 21, 1, &ca) || p.set(p.c, v + 22, 2, u) ||
            p.step(p.c, t, h, 1) || c.step(c.c, t, h, 1)) {
            fprintf(stderr, "call failed at step %d\n", k);
            return 1;
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.9f %.17g\n", (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec), y[5]);
    return 0;
}
"""


def c_master_step_us(plant_fmu: Path, ctrl_fmu: Path, tmp: Path) -> float:
    """µs per step of the Gauss-Seidel loop in C on the native pair (no Python)."""
    from fmpy import read_model_description

    from native.build_native import NATIVE_DIR, find_compiler

    src = tmp / "loop.c"
    src.write_text(LOOP_C)
    exe = tmp / "loop"
    subprocess.run([find_compiler(), "-std=gnu99", "-O2", f"-I{NATIVE_DIR}", str(src), "-o",
                    str(exe), "-ldl"], check=True)
    libs, guids, vrs = [], [], []
    for f in (plant_fmu, ctrl_fmu):
        d = tmp / f"loop_{f.stem}"
        with zipfile.ZipFile(f) as z:
            z.extractall(d)
        md = read_model_description(str(d))
        libs.append(str(d / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"))
        guids.append(md.guid)
        vrs.append({v.name: v.valueReference for v in md.modelVariables})
    vp, vc = vrs
    y = ["theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head", "v_head_x",
         "tau1_applied", "tau2_applied"]
    u = ["tau1", "tau2", "theta", "dtheta", "E", "E_star", "tau2_over"]
    refs = ([vp[n] for n in y] + [vc[n] for n in y[:4]]
            + [vc[n] for n in u] + [vc["phase"], vc["comp_active"], vp["tau1"], vp["tau2"]])
    times = []
    for _ in range(5):
        out = subprocess.run([str(exe), libs[0], guids[0], libs[1], guids[1], str(N), repr(H),
                              *map(str, refs)], capture_output=True, text=True, check=True)
        times.append(float(out.stdout.split()[0]))
    return statistics.median(times) / N * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--fmus", type=Path, default=None,
                    help="folder to build the FMUs into (default: a temporary folder)")
    args = ap.parse_args(argv)
    loops = ("c", "python")
    with tempfile.TemporaryDirectory(prefix="golfrig_native_bench_") as tmp:
        tmp = Path(tmp)
        out = args.fmus or tmp / "fmus"
        f = build_fmus.build(out, native=True)
        pairs = {"native": (f["plant_native"], f["controller_native"]),
                 "pythonfmu": (f["plant"], f["controller"])}
        cases = [(k, loop) for k in pairs for loop in loops]
        for k, loop in cases:  # warm-up: unzip, first loads, the loop library's build
            run_master(pairs[k], loop)
        res = {c: [] for c in cases}
        data = {}
        for _ in range(args.rounds):
            for k, loop in cases:
                wall, cpu, lp, r = run_master(pairs[k], loop)
                res[(k, loop)].append((wall, cpu, lp, r.seconds["setup"], r.seconds["finish"]))
                data[(k, loop)] = r.data
        same = all(data[(k, "c")][n].tobytes() == data[(k, "python")][n].tobytes()
                   for k in pairs for n in data[(k, "c")].dtype.names)
        a, b = data[("pythonfmu", "c")], data[("native", "c")]
        worst = max(float(np.max(np.abs(a[n].astype(float) - b[n].astype(float))))
                    for n in b.dtype.names)
        host = c_host_step_us(f["plant_native"], tmp)
        c_loop = c_master_step_us(*pairs["native"], tmp)

    def med(case, i):
        return statistics.median(r[i] for r in res[case])

    print(f"6 s planned swing, h = {H * 1e3:g} ms, {N} macro steps, {args.rounds} rounds "
          f"(medians; wall and CPU of one whole cosimulate call)")
    print(f"{'FMUs':<10} {'loop':<7} {'us/step':>8} {'RTF call':>9} {'RTF loop':>9} "
          f"{'wall ms':>8} {'CPU ms':>8} {'setup ms':>9} {'finish ms':>10}")
    for case in cases:
        wall, cpu, lp, setup, fin = (med(case, i) for i in range(5))
        print(f"{case[0]:<10} {case[1]:<7} {lp / N * 1e6:>8.2f} {T_END / wall:>9.0f} "
              f"{T_END / lp:>9.0f} {wall * 1e3:>8.1f} {cpu * 1e3:>8.1f} {setup * 1e3:>9.1f} "
              f"{fin * 1e3:>10.1f}")
    for k in pairs:
        print(f"{k}: compiled / Python loop time {med((k, 'c'), 2) / med((k, 'python'), 2):.3f}")
    print(f"compiled and Python loops give the same table, bit for bit: {same}")
    print(f"largest |native - pythonfmu| over every column: {worst:.3g} (target <= 1e-12)")
    print(f"native plant alone in the plain C host: {host:.2f} us/step")
    print(f"native pair in a stand-alone C Gauss-Seidel loop (the master's 8 calls, no "
          f"Python): {c_loop:.2f} us/step, RTF {T_END / (c_loop * 1e-6 * N):.0f}")
    nat = ("native", "c")
    rtf, rtf_loop = T_END / med(nat, 0), T_END / med(nat, 2)
    print(f"target RTF >= 200 through the master (native pair, loop='auto' = 'c'): "
          f"{'met' if rtf >= 200 else 'NOT met'} for the whole call (RTF {rtf:.0f}), "
          f"{'met' if rtf_loop >= 200 else 'NOT met'} for the stepping loop "
          f"(RTF {rtf_loop:.0f}, {med(nat, 2) / N * 1e6:.2f} us/step)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
