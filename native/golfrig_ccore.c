/*
 * golfrig_ccore.c -- the compiled core of the pythonfmu FMUs (issue 13): a flat C API over
 * the functions native/codegen.py generates from fmu_src (golfrig_gen.c), for ctypes
 * (fmu_src/ccore.py).  Arrays of doubles in, arrays of doubles out; parameter sets are the
 * namedtuples' fields in table order.  Every function returns 0, or 1 when the Python
 * would have raised: then `type` receives the exception class name and `msg` its message.
 * No equation here: only packing.
 */
#include <stddef.h>
#include <string.h>

#include "golfrig_gen.h"

#if defined(_WIN32)
#define GC_EXPORT __declspec(dllexport)
#elif defined(__GNUC__) || defined(__clang__)
#define GC_EXPORT __attribute__((visibility("default")))
#else
#define GC_EXPORT
#endif

#define GC_ABI 1

static int gc_fail(const golfrig_err *e, char *type, char *msg, size_t cap) {
    if (!e->raised) return 0;
    if (cap > 0) {
        size_t n = strlen(e->type);
        if (n >= cap) n = cap - 1;
        memcpy(type, e->type, n);
        type[n] = '\0';
        n = e->msg.n;
        if (n >= cap) n = cap - 1;
        memcpy(msg, e->msg.s, n);
        msg[n] = '\0';
    }
    return 1;
}

/* ABI version and the field counts of the parameter sets (checked by the loader). */
GC_EXPORT int golfrig_ccore_abi(int *n_plant, int *n_setup, int *n_ctrl, int *n_out) {
    *n_plant = GOLFRIG_PLANTPARAMS_N;
    *n_setup = GOLFRIG_PLANTSETUP_N;
    *n_ctrl = GOLFRIG_CONTROLLERPARAMS_N;
    *n_out = (int)(sizeof(golfrig_ControlOutput) / sizeof(double));
    return GC_ABI;
}

/* fmu_src.integrate.substeps */
GC_EXPORT int golfrig_ccore_substeps(double h, double h_int_max, double *n, char *type,
                                     char *msg, size_t cap) {
    golfrig_err e;
    e.raised = 0;
    *n = golfrig_substeps(h, h_int_max, &e);
    return gc_fail(&e, type, msg, cap);
}

/* fmu_src.integrate.plant_step: out = x[4], lag[2], tau1, tau2, saturated (0/1) */
GC_EXPORT int golfrig_ccore_plant_step(const double x[4], const double lag[2], double tau1,
                                       double tau2, const double p[], double h, double n,
                                       double out[9], char *type, char *msg, size_t cap) {
    golfrig_err e;
    golfrig_PlantParams pp;
    golfrig_Tdddd_ xs = {x[0], x[1], x[2], x[3]};
    golfrig_Tdd_ ls = {lag[0], lag[1]};
    e.raised = 0;
    memcpy(&pp, p, sizeof pp);
    golfrig_TTdddd_Tdd_Tddb__ r = golfrig_plant_step(xs, ls, tau1, tau2, &pp, h, n, &e);
    if (gc_fail(&e, type, msg, cap)) return 1;
    out[0] = r.f0.f0;
    out[1] = r.f0.f1;
    out[2] = r.f0.f2;
    out[3] = r.f0.f3;
    out[4] = r.f1.f0;
    out[5] = r.f1.f1;
    out[6] = r.f2.f0;
    out[7] = r.f2.f1;
    out[8] = r.f2.f2 ? 1.0 : 0.0;
    return 0;
}

/* fmu_src.integrate.plant_outputs */
GC_EXPORT int golfrig_ccore_plant_outputs(const double x[4], const double p[], double out[7],
                                          char *type, char *msg, size_t cap) {
    golfrig_err e;
    golfrig_PlantParams pp;
    golfrig_Tdddd_ xs = {x[0], x[1], x[2], x[3]};
    e.raised = 0;
    memcpy(&pp, p, sizeof pp);
    golfrig_Tddddddd_ r = golfrig_plant_outputs(xs, &pp, &e);
    if (gc_fail(&e, type, msg, cap)) return 1;
    memcpy(out, &r, sizeof r);
    return 0;
}

/* fmu_src.control.polynomial */
GC_EXPORT int golfrig_ccore_polynomial(const double pc[], const double pm[], double out[7],
                                       char *type, char *msg, size_t cap) {
    golfrig_err e;
    golfrig_ControllerParams c;
    golfrig_PlantParams m;
    e.raised = 0;
    memcpy(&c, pc, sizeof c);
    memcpy(&m, pm, sizeof m);
    golfrig_Tddddddd_ r = golfrig_polynomial(&c, &m, &e);
    if (gc_fail(&e, type, msg, cap)) return 1;
    memcpy(out, &r, sizeof r);
    return 0;
}

/* fmu_src.control.control_law; prev: (tau1, tau2, dt) or NULL (no previous command) */
GC_EXPORT int golfrig_ccore_control_law(const double th[4], const double pc[], const double pm[],
                                        const double poly[7], const double *prev,
                                        double out[], char *type, char *msg, size_t cap) {
    golfrig_err e;
    golfrig_ControllerParams c;
    golfrig_PlantParams m;
    golfrig_Tddddddd_ po;
    golfrig_OTddd_ pr;
    e.raised = 0;
    memcpy(&c, pc, sizeof c);
    memcpy(&m, pm, sizeof m);
    memcpy(&po, poly, sizeof po);
    memset(&pr, 0, sizeof pr);
    if (prev != NULL) {
        pr.some = 1;
        pr.v.f0 = prev[0];
        pr.v.f1 = prev[1];
        pr.v.f2 = prev[2];
    }
    golfrig_ControlOutput r = golfrig_control_law(th[0], th[1], th[2], th[3], &c, &m, po, pr, &e);
    if (gc_fail(&e, type, msg, cap)) return 1;
    memcpy(out, &r, sizeof r);
    return 0;
}
