/*
 * fmi3_host.c -- a minimal plain-C FMI 3.0 Co-Simulation host: c_host.c's FMI 3.0 twin, for
 * golfrig's FMI 3.0 FMUs (native/fmi3_fmu.py) in a process with no Python.
 *
 * It stands for the FMI tools that are not Python processes (OpenModelica, Dymola, Simulink,
 * libcosim's CLI): no Python, no LD_PRELOAD, the FMU's binary opened with
 * dlopen(RTLD_LOCAL | RTLD_NOW).
 *
 * Usage:
 *   fmi3_host UNZIP_DIR LIBRARY TOKEN STEP N INPUT_VRS OUTPUT_VRS < inputs.csv
 *
 *   UNZIP_DIR   the unzipped FMU (its resources/ folder is passed as a path ending in '/')
 *   LIBRARY     binaries/x86_64-linux/<modelIdentifier>.so
 *   TOKEN       the instantiationToken
 *   STEP, N     communication step size [s] and number of steps; t_k = k * STEP
 *   INPUT_VRS   comma-separated Float64 value references set before each step ("-": none)
 *   OUTPUT_VRS  comma-separated Float64 value references read after each step
 *   inputs.csv  N lines, line k: the comma-separated input values for the step from t_k
 *
 * Output (stdout): a CSV line "time,<vr>,..." then, after each step, t_{k+1} and the outputs,
 * all with %.17g (exact round trip).  FMU log messages go to stderr.  Exit status: 0 ok,
 * 2 usage, 3 library not loadable, 4 fmi3InstantiateCoSimulation returned NULL, 5 an FMI call
 * failed.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3_types.h"

#define MAXV 64

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    static const char *const names[] = {"OK", "WARNING", "DISCARD", "ERROR", "FATAL"};
    (void)env;
    fprintf(stderr, "[%s] (%s): %s\n", (unsigned)status < 5 ? names[status] : "?",
            category ? category : "", message ? message : "");
}

static int parse_vrs(const char *s, fmi3ValueReference *vr) {
    int n = 0;
    if (strcmp(s, "-") == 0) return 0;
    for (char *end; *s != '\0' && n < MAXV; s = (*end == ',') ? end + 1 : end) {
        vr[n++] = (fmi3ValueReference)strtoul(s, &end, 10);
        if (end == s) return -1;
    }
    return n;
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "fmi3_host: %s not exported\n", name);
        exit(3);
    }
    return f;
}

#define CHECK(call, what)                                                                      \
    do {                                                                                       \
        fmi3Status s_ = (call);                                                                \
        if (s_ > fmi3Warning) {                                                                \
            fprintf(stderr, "fmi3_host: %s returned status %d\n", (what), (int)s_);            \
            return 5;                                                                          \
        }                                                                                      \
    } while (0)

int main(int argc, char **argv) {
    if (argc != 8) {
        fprintf(stderr, "usage: %s UNZIP_DIR LIBRARY GUID STEP N INPUT_VRS OUTPUT_VRS "
                        "< inputs.csv\n", argv[0]);
        return 2;
    }
    const double h = strtod(argv[4], NULL);
    const long n = strtol(argv[5], NULL, 10);
    fmi3ValueReference in_vr[MAXV], out_vr[MAXV];
    const int nin = parse_vrs(argv[6], in_vr), nout = parse_vrs(argv[7], out_vr);
    if (nin < 0 || nout < 0 || n < 0) {
        fprintf(stderr, "fmi3_host: bad value reference list or step count\n");
        return 2;
    }

    void *lib = dlopen(argv[2], RTLD_LOCAL | RTLD_NOW);
    if (lib == NULL) {
        fprintf(stderr, "fmi3_host: dlopen failed: %s\n", dlerror());
        return 3;
    }
    fmi3Instance (*instantiate)(fmi3String, fmi3String, fmi3String, fmi3Boolean, fmi3Boolean,
                                fmi3Boolean, fmi3Boolean, const fmi3ValueReference[], size_t,
                                fmi3InstanceEnvironment, fmi3LogMessageCallback,
                                fmi3IntermediateUpdateCallback) =
        sym(lib, "fmi3InstantiateCoSimulation");
    fmi3Status (*enter_init)(fmi3Instance, fmi3Boolean, fmi3Float64, fmi3Float64, fmi3Boolean,
                             fmi3Float64) = sym(lib, "fmi3EnterInitializationMode");
    fmi3Status (*exit_init)(fmi3Instance) = sym(lib, "fmi3ExitInitializationMode");
    fmi3Status (*set_real)(fmi3Instance, const fmi3ValueReference[], size_t,
                           const fmi3Float64[], size_t) = sym(lib, "fmi3SetFloat64");
    fmi3Status (*get_real)(fmi3Instance, const fmi3ValueReference[], size_t, fmi3Float64[],
                           size_t) = sym(lib, "fmi3GetFloat64");
    fmi3Status (*do_step)(fmi3Instance, fmi3Float64, fmi3Float64, fmi3Boolean, fmi3Boolean *,
                          fmi3Boolean *, fmi3Boolean *, fmi3Float64 *) = sym(lib, "fmi3DoStep");
    fmi3Status (*terminate)(fmi3Instance) = sym(lib, "fmi3Terminate");
    void (*free_instance)(fmi3Instance) = sym(lib, "fmi3FreeInstance");

    char dir[PATH_MAX], uri[PATH_MAX + 32];
    if (realpath(argv[1], dir) == NULL) {
        fprintf(stderr, "fmi3_host: no such directory %s\n", argv[1]);
        return 2;
    }
    snprintf(uri, sizeof uri, "%s/resources/", dir);

    fmi3Instance c = instantiate("fmi3_host", argv[3], uri, fmi3False, fmi3False, fmi3False,
                                 fmi3False, NULL, 0, NULL, logger, NULL);
    if (c == NULL) {
        fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation returned NULL\n");
        return 4;
    }
    CHECK(enter_init(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "fmi3EnterInitializationMode");
    CHECK(exit_init(c), "fmi3ExitInitializationMode");

    printf("time");
    for (int j = 0; j < nout; j++) printf(",%u", out_vr[j]);
    printf("\n");
    char line[4096];
    fmi3Float64 u[MAXV], y[MAXV];
    for (long k = 0; k < n; k++) {
        const double t = (double)k * h; /* count steps: t_k = k h */
        if (nin > 0) {
            if (fgets(line, sizeof line, stdin) == NULL) {
                fprintf(stderr, "fmi3_host: inputs.csv has %ld lines, %ld needed\n", k, n);
                return 2;
            }
            char *p = line;
            for (int j = 0; j < nin; j++, p = (*p == ',') ? p + 1 : p) u[j] = strtod(p, &p);
            CHECK(set_real(c, in_vr, (size_t)nin, u, (size_t)nin), "fmi3SetFloat64");
        }
        fmi3Boolean event, stop, early;
        fmi3Float64 last;
        CHECK(do_step(c, t, h, fmi3True, &event, &stop, &early, &last), "fmi3DoStep");
        CHECK(get_real(c, out_vr, (size_t)nout, y, (size_t)nout), "fmi3GetFloat64");
        printf("%.17g", (double)(k + 1) * h);
        for (int j = 0; j < nout; j++) printf(",%.17g", y[j]);
        printf("\n");
    }
    CHECK(terminate(c), "fmi3Terminate");
    free_instance(c);
    return 0;
}
