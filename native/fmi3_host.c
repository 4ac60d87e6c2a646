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
 * The command line, inputs and output are golfrig_host.h's, shared by both hosts.
 */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>

#include "fmi3_types.h"

#define HOST_NAME "fmi3_host"
#define HOST_VR fmi3ValueReference
#define HOST_WARNING fmi3Warning
#include "golfrig_host.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    static const char *const names[] = {"OK", "WARNING", "DISCARD", "ERROR", "FATAL"};
    (void)env;
    fprintf(stderr, "[%s] (%s): %s\n", (unsigned)status < 5 ? names[status] : "?",
            category ? category : "", message ? message : "");
}

int main(int argc, char **argv) {
    host_run r;
    const int bad = host_open(argc, argv, "TOKEN", &r);
    if (bad) return bad;
    void *lib = r.lib;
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

    char uri[PATH_MAX + 32];
    if (host_resources(argv[1], "%s/resources/", uri, sizeof uri)) return 2;

    fmi3Instance c = instantiate("fmi3_host", argv[3], uri, fmi3False, fmi3False, fmi3False,
                                 fmi3False, NULL, 0, NULL, logger, NULL);
    if (c == NULL) {
        fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation returned NULL\n");
        return 4;
    }
    CHECK(enter_init(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "fmi3EnterInitializationMode");
    CHECK(exit_init(c), "fmi3ExitInitializationMode");

    host_header(&r);
    double u[MAXV], y[MAXV];
    const double h = r.h;
    for (long k = 0; k < r.n; k++) {
        const double t = (double)k * h; /* count steps: t_k = k h */
        if (r.nin > 0) {
            if (host_inputs(&r, k, u)) return 2;
            CHECK(set_real(c, r.in_vr, (size_t)r.nin, u, (size_t)r.nin), "fmi3SetFloat64");
        }
        fmi3Boolean event, stop, early;
        fmi3Float64 last;
        CHECK(do_step(c, t, h, fmi3True, &event, &stop, &early, &last), "fmi3DoStep");
        CHECK(get_real(c, r.out_vr, (size_t)r.nout, y, (size_t)r.nout), "fmi3GetFloat64");
        host_row(&r, k, y);
    }
    CHECK(terminate(c), "fmi3Terminate");
    free_instance(c);
    return 0;
}
