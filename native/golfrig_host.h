/*
 * golfrig_host.h -- what the plain-C test hosts c_host.c (FMI 2.0) and fmi3_host.c (FMI 3.0)
 * share: the command line, the library's symbols, the resources path, the inputs read from
 * stdin and the CSV written to stdout (see c_host.c for the usage and the exit codes).
 *
 * Define before including it: HOST_NAME (the program's name in messages, a string),
 * HOST_VR (the value reference type) and HOST_WARNING (the Warning status: a call that
 * returns more fails).  One translation unit per host: every function here is static.
 */
#ifndef GOLFRIG_HOST_H
#define GOLFRIG_HOST_H

#include <dlfcn.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAXV 64

/* The command line and the opened library. */
typedef struct {
    double h;
    long n;
    HOST_VR in_vr[MAXV], out_vr[MAXV];
    int nin, nout;
    void *lib;
} host_run;

static int parse_vrs(const char *s, HOST_VR *vr) {
    int n = 0;
    if (strcmp(s, "-") == 0) return 0;
    for (char *end; *s != '\0' && n < MAXV; s = (*end == ',') ? end + 1 : end) {
        vr[n++] = (HOST_VR)strtoul(s, &end, 10);
        if (end == s) return -1;
    }
    return n;
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, HOST_NAME ": %s not exported\n", name);
        exit(3);
    }
    return f;
}

#define CHECK(call, what)                                                                      \
    do {                                                                                       \
        int s_ = (int)(call);                                                                  \
        if (s_ > (int)HOST_WARNING) {                                                          \
            fprintf(stderr, HOST_NAME ": %s returned status %d\n", (what), s_);                \
            return 5;                                                                          \
        }                                                                                      \
    } while (0)

/* Parse the command line (argv[3], the GUID or token, is the caller's) and open LIBRARY:
 * 0, or the exit code (2 usage, 3 library not loadable). */
static int host_open(int argc, char **argv, const char *token_name, host_run *r) {
    if (argc != 8) {
        fprintf(stderr, "usage: %s UNZIP_DIR LIBRARY %s STEP N INPUT_VRS OUTPUT_VRS "
                        "< inputs.csv\n", argv[0], token_name);
        return 2;
    }
    r->h = strtod(argv[4], NULL);
    r->n = strtol(argv[5], NULL, 10);
    r->nin = parse_vrs(argv[6], r->in_vr);
    r->nout = parse_vrs(argv[7], r->out_vr);
    if (r->nin < 0 || r->nout < 0 || r->n < 0) {
        fprintf(stderr, HOST_NAME ": bad value reference list or step count\n");
        return 2;
    }
    r->lib = dlopen(argv[2], RTLD_LOCAL | RTLD_NOW);
    if (r->lib == NULL) {
        fprintf(stderr, HOST_NAME ": dlopen failed: %s\n", dlerror());
        return 3;
    }
    return 0;
}

/* The resources folder of the unzipped FMU in ``dir``, written with ``fmt`` (one %s: the
 * absolute folder) into ``uri``: 0, or 2 when the folder does not exist. */
static int host_resources(const char *dir_arg, const char *fmt, char *uri, size_t size) {
    char dir[PATH_MAX];
    if (realpath(dir_arg, dir) == NULL) {
        fprintf(stderr, HOST_NAME ": no such directory %s\n", dir_arg);
        return 2;
    }
    snprintf(uri, size, fmt, dir);
    return 0;
}

/* The CSV header "time,<vr>,...". */
static void host_header(const host_run *r) {
    printf("time");
    for (int j = 0; j < r->nout; j++) printf(",%u", (unsigned)r->out_vr[j]);
    printf("\n");
}

/* Step k's inputs from stdin into u: 0, or 2 when stdin has too few lines. */
static int host_inputs(const host_run *r, long k, double *u) {
    char line[4096];
    if (fgets(line, sizeof line, stdin) == NULL) {
        fprintf(stderr, HOST_NAME ": inputs.csv has %ld lines, %ld needed\n", k, r->n);
        return 2;
    }
    char *p = line;
    for (int j = 0; j < r->nin; j++, p = (*p == ',') ? p + 1 : p) u[j] = strtod(p, &p);
    return 0;
}

/* The CSV row after step k: t_{k+1} and the outputs, with %.17g (exact round trip). */
static void host_row(const host_run *r, long k, const double *y) {
    printf("%.17g", (double)(k + 1) * r->h);
    for (int j = 0; j < r->nout; j++) printf(",%.17g", y[j]);
    printf("\n");
}

#endif /* GOLFRIG_HOST_H */
