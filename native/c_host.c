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
 * The command line, inputs and output are golfrig_host.h's, shared by both hosts.
 */
#define _GNU_SOURCE
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "golfrig_fmi2.h"

#define HOST_NAME "c_host"
#define HOST_VR fmi2ValueReference
#define HOST_WARNING fmi2Warning
#include "golfrig_host.h"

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

int main(int argc, char **argv) {
    host_run r;
    const int bad = host_open(argc, argv, "GUID", &r);
    if (bad) return bad;
    void *lib = r.lib;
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

    char uri[PATH_MAX + 32];
    if (host_resources(argv[1], "file://%s/resources", uri, sizeof uri)) return 2;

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

    host_header(&r);
    double u[MAXV], y[MAXV];
    const double h = r.h;
    for (long k = 0; k < r.n; k++) {
        const double t = (double)k * h; /* count steps: t_k = k h */
        if (r.nin > 0) {
            if (host_inputs(&r, k, u)) return 2;
            CHECK(set_real(c, r.in_vr, (size_t)r.nin, u), "fmi2SetReal");
        }
        CHECK(do_step(c, t, h, fmi2True), "fmi2DoStep");
        CHECK(get_real(c, r.out_vr, (size_t)r.nout, y), "fmi2GetReal");
        host_row(&r, k, y);
    }
    CHECK(terminate(c), "fmi2Terminate");
    free_instance(c);
    return 0;
}
