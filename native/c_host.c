/*
 * c_host.c -- a minimal plain-C FMI 2.0 Co-Simulation host (golfrig's non-Python importer).
 *
 * It stands for the FMI tools that are not Python processes (OpenModelica, Dymola, Simulink,
 * libcosim's CLI): no Python, no LD_PRELOAD, the FMU's binary opened with
 * dlopen(RTLD_LOCAL | RTLD_NOW).
 *
 * Usage:
 *   c_host UNZIP_DIR LIBRARY GUID STEP N INPUT_VRS OUTPUT_VRS < inputs.csv
 *
 *   UNZIP_DIR   the unzipped FMU (its resources/ folder is passed as a file:// URI)
 *   LIBRARY     binaries/linux64/<modelIdentifier>.so
 *   STEP, N     communication step size [s] and number of steps; t_k = k * STEP
 *   INPUT_VRS   comma-separated Real value references set before each step ("-": none)
 *   OUTPUT_VRS  comma-separated Real value references read after each step
 *   inputs.csv  N lines, line k: the comma-separated input values for the step from t_k
 *
 * Output (stdout): a CSV line "time,<vr>,..." then, after each step, t_{k+1} and the outputs,
 * all with %.17g (exact round trip).  FMU log messages go to stderr.  Exit status: 0 ok,
 * 2 usage, 3 library not loadable, 4 fmi2Instantiate returned NULL, 5 an FMI call failed.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "golfrig_fmi2.h"

#define MAXV 64

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    static const char *const names[] = {"OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"};
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s] %s (%s): ", (unsigned)status < 6 ? names[status] : "?",
            name ? name : "", category ? category : "");
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static int parse_vrs(const char *s, fmi2ValueReference *vr) {
    int n = 0;
    if (strcmp(s, "-") == 0) return 0;
    for (char *end; *s != '\0' && n < MAXV; s = (*end == ',') ? end + 1 : end) {
        vr[n++] = (fmi2ValueReference)strtoul(s, &end, 10);
        if (end == s) return -1;
    }
    return n;
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "c_host: %s not exported\n", name);
        exit(3);
    }
    return f;
}

#define CHECK(call, what)                                                                      \
    do {                                                                                       \
        fmi2Status s_ = (call);                                                                \
        if (s_ > fmi2Warning) {                                                                \
            fprintf(stderr, "c_host: %s returned status %d\n", (what), (int)s_);               \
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
    fmi2ValueReference in_vr[MAXV], out_vr[MAXV];
    const int nin = parse_vrs(argv[6], in_vr), nout = parse_vrs(argv[7], out_vr);
    if (nin < 0 || nout < 0 || n < 0) {
        fprintf(stderr, "c_host: bad value reference list or step count\n");
        return 2;
    }

    void *lib = dlopen(argv[2], RTLD_LOCAL | RTLD_NOW);
    if (lib == NULL) {
        fprintf(stderr, "c_host: dlopen failed: %s\n", dlerror());
        return 3;
    }
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean) =
        sym(lib, "fmi2Instantiate");
    fmi2Status (*setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real) =
        sym(lib, "fmi2SetupExperiment");
    fmi2Status (*enter_init)(fmi2Component) = sym(lib, "fmi2EnterInitializationMode");
    fmi2Status (*exit_init)(fmi2Component) = sym(lib, "fmi2ExitInitializationMode");
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference[], size_t,
                           const fmi2Real[]) = sym(lib, "fmi2SetReal");
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]) =
        sym(lib, "fmi2GetReal");
    fmi2Status (*do_step)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) =
        sym(lib, "fmi2DoStep");
    fmi2Status (*terminate)(fmi2Component) = sym(lib, "fmi2Terminate");
    void (*free_instance)(fmi2Component) = sym(lib, "fmi2FreeInstance");

    char dir[PATH_MAX], uri[PATH_MAX + 32];
    if (realpath(argv[1], dir) == NULL) {
        fprintf(stderr, "c_host: no such directory %s\n", argv[1]);
        return 2;
    }
    snprintf(uri, sizeof uri, "file://%s/resources", dir);

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", fmi2CoSimulation, argv[3], uri, &cb, fmi2False,
                                  fmi2False);
    if (c == NULL) {
        fprintf(stderr, "c_host: fmi2Instantiate returned NULL\n");
        return 4;
    }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    CHECK(enter_init(c), "fmi2EnterInitializationMode");
    CHECK(exit_init(c), "fmi2ExitInitializationMode");

    printf("time");
    for (int j = 0; j < nout; j++) printf(",%u", out_vr[j]);
    printf("\n");
    char line[4096];
    fmi2Real u[MAXV], y[MAXV];
    for (long k = 0; k < n; k++) {
        const double t = (double)k * h; /* count steps: t_k = k h */
        if (nin > 0) {
            if (fgets(line, sizeof line, stdin) == NULL) {
                fprintf(stderr, "c_host: inputs.csv has %ld lines, %ld needed\n", k, n);
                return 2;
            }
            char *p = line;
            for (int j = 0; j < nin; j++, p = (*p == ',') ? p + 1 : p) u[j] = strtod(p, &p);
            CHECK(set_real(c, in_vr, (size_t)nin, u), "fmi2SetReal");
        }
        CHECK(do_step(c, t, h, fmi2True), "fmi2DoStep");
        CHECK(get_real(c, out_vr, (size_t)nout, y), "fmi2GetReal");
        printf("%.17g", (double)(k + 1) * h);
        for (int j = 0; j < nout; j++) printf(",%.17g", y[j]);
        printf("\n");
    }
    CHECK(terminate(c), "fmi2Terminate");
    free_instance(c);
    return 0;
}
