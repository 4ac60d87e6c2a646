"""Benchmark: the native source-code FMUs next to the pythonfmu FMUs, in one run.

Prints (medians of interleaved rounds; the machine is shared, so only numbers measured
together mean anything; nothing is asserted):

* **co-simulation** through the project's master (``rigs.master.cosimulate``, the 6 s
  planned swing, h = 1 ms) for the pythonfmu pair and the native pair: µs per macro step
  of the stepping loop, the real-time factor of the whole ``cosimulate`` call (setup and
  result table included) and of the loop alone, and the largest difference between the two
  pairs' results over every column;
* **raw calls**: the native pair driven by the same FMI calls per step as the master
  makes, straight through fmpy's ctypes functions (no master bookkeeping): the floor the
  master's own Python adds to;
* **C host**: ``native/c_host.c`` stepping the native plant 6000 times with no Python at
  all (µs per step, from the process's wall time minus an empty run);
* **C master**: the same Gauss-Seidel loop as the master's (the same FMI calls per step)
  in a small C program (``LOOP_C`` below, compiled here) on the native pair: what the FMUs
  cost without any Python, as a tool like a HIL target would run them.

Target (issue 15): RTF >= 200 at 1 ms through the project's master.

Usage: python benchmarks/native_bench.py [--rounds 5] [--fmus DIR]
"""

from __future__ import annotations

import argparse
import ctypes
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
from rigs.master import cosimulate  # noqa: E402

T_END, H = 6.0, 1e-3
N = round(T_END / H)


def run_master(fmus, mode=1.0):
    t0 = time.perf_counter()
    r = cosimulate(fmus[0], fmus[1], t_end=T_END, h=H, controller_params={"mode": mode},
                   logging_on=False)
    wall = time.perf_counter() - t0
    if r.error:
        raise SystemExit(f"co-simulation failed: {r.error}")
    return wall, r.seconds["loop"], r.data


def raw_calls(plant_fmu: Path, ctrl_fmu: Path, tmp: Path) -> float:
    """µs per step of the master's FMI calls on the native pair, through fmpy's ctypes."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves, vrs = [], []
    for f in (plant_fmu, ctrl_fmu):
        md = read_model_description(str(f))
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(f), str(tmp / f.stem)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f.stem)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves.append(s)
        vrs.append({v.name: v.valueReference for v in md.modelVariables})
    (p, vp), (c, vc) = zip(slaves, vrs)

    def refs(d, names):
        return (ctypes.c_uint * len(names))(*[d[n] for n in names])

    y_names = ["theta1", "theta2", "dtheta1", "dtheta2", "tau_st", "v_head", "v_head_x",
               "tau1_applied", "tau2_applied"]
    u_names = ["tau1", "tau2", "theta", "dtheta", "E", "E_star", "tau2_over"]
    y_ref, u_ref = refs(vp, y_names), refs(vc, u_names)
    c_in, p_in = refs(vc, y_names[:4]), refs(vp, ["tau1", "tau2"])
    ph, ca, sat = refs(vc, ["phase"]), refs(vc, ["comp_active"]), refs(vp, ["saturated"])
    y, u = (ctypes.c_double * 9)(), (ctypes.c_double * 7)()
    i1, b1, b2 = (ctypes.c_int * 1)(), (ctypes.c_int * 1)(), (ctypes.c_int * 1)()
    pc, cc = p.component, c.component
    pl, cl = p.dll, c.dll  # the libraries' own functions: no fmpy wrapper in between
    gR_p, gB_p, sR_p, st_p = pl.fmi2GetReal, pl.fmi2GetBoolean, pl.fmi2SetReal, pl.fmi2DoStep
    sR_c, gR_c, gI_c, gB_c, st_c = (cl.fmi2SetReal, cl.fmi2GetReal, cl.fmi2GetInteger,
                                    cl.fmi2GetBoolean, cl.fmi2DoStep)
    for fn in (st_p, st_c):
        fn.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    t0 = time.perf_counter()
    for k in range(N):
        t = k * H
        gR_p(pc, y_ref, 9, y)
        gB_p(pc, sat, 1, b2)
        sR_c(cc, c_in, 4, y)
        gR_c(cc, u_ref, 7, u)
        gI_c(cc, ph, 1, i1)
        gB_c(cc, ca, 1, b1)
        sR_p(pc, p_in, 2, u)
        if st_p(pc, t, H, 1) or st_c(cc, t, H, 1):
            raise SystemExit(f"raw calls: doStep failed at t = {t} s")
    dt = time.perf_counter() - t0
    for s in slaves:
        s.terminate()
        s.freeInstance()
    return dt / N * 1e6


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
    /* plant.so plant_guid ctrl.so ctrl_guid n h; then 9+1 plant vrs, 4 ctrl in, 7+2 ctrl out,
       2 plant in (25 value references) */
    fmu p = load(argv[1], argv[2]), c = load(argv[3], argv[4]);
    int n = atoi(argv[5]);
    double h = atof(argv[6]), y[9], u[7];
    unsigned v[25];
    int ph, ca, sat;
    for (int i = 0; i < 25; i++) v[i] = (unsigned)atoi(argv[7 + i]);
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int k = 0; k < n; k++) {
        double t = k * h;
        if (p.get(p.c, v, 9, y) || p.getb(p.c, v + 9, 1, &sat) || c.set(c.c, v + 10, 4, y) ||
            c.get(c.c, v + 14, 7, u) || c.geti(c.c, v + 21, 1, &ph) ||
            c.getb(c.c, v + 22, 1, &ca) || p.set(p.c, v + 23, 2, u) ||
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
    refs = ([vp[n] for n in y] + [vp["saturated"]] + [vc[n] for n in y[:4]]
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
    with tempfile.TemporaryDirectory(prefix="golfrig_native_bench_") as tmp:
        tmp = Path(tmp)
        out = args.fmus or tmp / "fmus"
        f = build_fmus.build(out, native=True)
        pairs = {"pythonfmu": (f["plant"], f["controller"]),
                 "native": (f["plant_native"], f["controller_native"])}
        for fmus in pairs.values():  # warm-up: unzip, first loads
            run_master(fmus)
        res = {k: [] for k in pairs}
        data = {}
        for _ in range(args.rounds):
            for k, fmus in pairs.items():
                wall, loop, data[k] = run_master(fmus)
                res[k].append((wall, loop))
        worst = max(float(np.max(np.abs(data["pythonfmu"][n].astype(float)
                                         - data["native"][n].astype(float))))
                    for n in data["native"].dtype.names)
        raw = statistics.median(raw_calls(*pairs["native"], tmp) for _ in range(3))
        host = c_host_step_us(f["plant_native"], tmp)
        c_loop = c_master_step_us(*pairs["native"], tmp)
    print(f"6 s planned swing, h = {H * 1e3:g} ms, {N} macro steps, {args.rounds} rounds "
          f"(medians)")
    print(f"{'FMUs':<10} {'us/step (loop)':>15} {'RTF (cosimulate)':>17} {'RTF (loop)':>11}")
    for k, rows in res.items():
        wall = statistics.median(r[0] for r in rows)
        loop = statistics.median(r[1] for r in rows)
        print(f"{k:<10} {loop / N * 1e6:>15.1f} {T_END / wall:>17.0f} {T_END / loop:>11.0f}")
    py_loop = statistics.median(r[1] for r in res["pythonfmu"])
    nat_loop = statistics.median(r[1] for r in res["native"])
    nat_wall = statistics.median(r[0] for r in res["native"])
    print(f"native / pythonfmu loop time: {nat_loop / py_loop:.3f} "
          f"({py_loop / nat_loop:.1f}x faster)")
    print(f"largest |native - pythonfmu| over every column: {worst:.3g} (target <= 1e-12)")
    print(f"raw FMI calls of the master's step on the native pair (ctypes, no master): "
          f"{raw:.1f} us/step, RTF {T_END / (raw * 1e-6 * N):.0f}")
    print(f"native plant alone in the plain C host: {host:.2f} us/step")
    print(f"native pair in a C Gauss-Seidel loop (the master's calls, no Python): "
          f"{c_loop:.2f} us/step, RTF {T_END / (c_loop * 1e-6 * N):.0f}")
    rtf = T_END / nat_wall
    print(f"target RTF >= 200 through the master: {'met' if rtf >= 200 else 'NOT met'} "
          f"(RTF {rtf:.0f}; the master's own per-step Python is "
          f"{nat_loop / N * 1e6 - raw:.1f} us of the {nat_loop / N * 1e6:.1f} us)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
