/*
 * golfrig_ccore.c -- the compiled core of the pythonfmu FMUs (issue 13): a flat C API over
 * the functions native/codegen.py generates from fmu_src (golfrig_gen.c), for ctypes
 * (fmu_src/runtime/ccore.py).  Arrays of doubles in, arrays of doubles out; parameter sets are the
 * namedtuples' fields in table order.  Every function returns 0, or 1 when the Python
 * would have raised: then `type` receives the exception class name and `msg` its message.
 * No equation here: only packing, and (golfrig_ccore_sampled) the sequencing of the
 * generated functions in the sampled reference's loop.
 */
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <string.h>

#include "golfrig_gen.h"
#include "golfrig_row.h"

#if defined(_WIN32)
#define GC_EXPORT __declspec(dllexport)
#elif defined(__GNUC__) || defined(__clang__)
#define GC_EXPORT __attribute__((visibility("default")))
#else
#define GC_EXPORT
#endif

#define GC_ABI 3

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

/* fmu_src.model.integrate.substeps */
GC_EXPORT int golfrig_ccore_substeps(double h, double h_int_max, double *n, char *type,
                                     char *msg, size_t cap) {
    golfrig_err e;
    e.raised = 0;
    *n = golfrig_substeps(h, h_int_max, &e);
    return gc_fail(&e, type, msg, cap);
}

/* fmu_src.model.integrate.plant_step: out = x[4], lag[2], tau1, tau2, saturated (0/1) */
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

/*
 * The plant FMU's direct step (plant_fmu/golfrig_plant.py, GolfrigPlant._step_direct): one
 * communication step, its outputs and the physical-bound check of the step in one call, for
 * the Python side to commit or not.  One argument, so ctypes converts one pointer per call.
 *
 * s[cur] is the committed state (x[4], lag[2], the applied tau1, tau2 and saturated 0/1);
 * tau[0..1] the torque commands (the shim's I/O block in[]: the inputs as the Python side
 * holds them); p the PlantParams, h the step, n its substeps.  When the step, its outputs
 * and the checks pass, the new state goes to s[1 - cur] and its outputs to out[0..9] (the
 * block's out[], PLANT_OUTPUTS order: plant_outputs, then the applied torques and saturated
 * 0/1), except that out[5] receives the head's v_y, not |v|: the caller takes the norm with
 * Python's math.hypot (C's hypot differs by an ulp at times).  Returns 0 then; 1 with
 * nothing written when the step or the outputs raised, the new state is beyond the physical
 * bounds (dynamics.physical_bound_violation, and theta1 + theta2 finite as the plant checks)
 * or an output is not finite: the caller then takes its Python path, which raises or
 * reports exactly as before.  Only calls of generated functions, no equation.
 */
typedef struct {
    double s[2][9];
    int32_t cur, reserved;
    const double *tau;
    const double *p;
    double h, n;
    double *out;
} gc_plant_direct;

GC_EXPORT int golfrig_ccore_plant_step_direct(gc_plant_direct *d) {
    golfrig_err e;
    golfrig_PlantParams pp;
    const double *s = d->s[d->cur & 1];
    golfrig_Tdddd_ xs = {s[0], s[1], s[2], s[3]};
    golfrig_Tdd_ ls = {s[4], s[5]};
    double o[10];
    e.raised = 0;
    memcpy(&pp, d->p, sizeof pp);
    golfrig_TTdddd_Tdd_Tddb__ r = golfrig_plant_step(xs, ls, d->tau[0], d->tau[1], &pp, d->h,
                                                     d->n, &e);
    if (e.raised) return 1;
    golfrig_Tdddd_ x = r.f0;
    if (!isfinite(x.f0 + x.f1)) return 1;
    golfrig_Tddddddd_ y = golfrig_plant_outputs(x, &pp, &e);
    if (e.raised) return 1;
    golfrig_str why;
    why.n = 0;
    why.s[0] = '\0';
    if (golfrig_physical_bound_violation(x, y.f4, &why, &e) || e.raised) return 1;
    golfrig_Tdddd_ head = golfrig_club_head(x.f0, x.f1, x.f2, x.f3, &pp, &e);
    if (e.raised) return 1;
    o[0] = y.f0;
    o[1] = y.f1;
    o[2] = y.f2;
    o[3] = y.f3;
    o[4] = y.f4;
    o[5] = head.f3; /* v_y: the caller's hypot(out[6], out[5]) is the output */
    o[6] = y.f6;
    o[7] = r.f2.f0;
    o[8] = r.f2.f1;
    o[9] = r.f2.f2 ? 1.0 : 0.0;
    for (int i = 0; i < 10; i++)
        if (!isfinite(o[i])) return 1;
    double *ns = d->s[(d->cur & 1) ^ 1];
    ns[0] = x.f0;
    ns[1] = x.f1;
    ns[2] = x.f2;
    ns[3] = x.f3;
    ns[4] = r.f1.f0;
    ns[5] = r.f1.f1;
    ns[6] = o[7];
    ns[7] = o[8];
    ns[8] = o[9];
    memcpy(d->out, o, sizeof o);
    return 0;
}

/* fmu_src.model.integrate.plant_outputs */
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

/* fmu_src.model.stops.stop_energy of th2[0 .. n-1] into out[0 .. n-1] (the master's E_st column) */
GC_EXPORT int golfrig_ccore_stop_energy_n(const double *th2, long n, const double p[],
                                          double *out, char *type, char *msg, size_t cap) {
    golfrig_err e;
    golfrig_PlantParams pp;
    e.raised = 0;
    memcpy(&pp, p, sizeof pp);
    for (long i = 0; i < n; i++) {
        out[i] = golfrig_stop_energy(th2[i], &pp, &e);
        if (gc_fail(&e, type, msg, cap)) return 1;
    }
    return 0;
}

/* fmu_src.model.control.polynomial */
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

/* fmu_src.model.control.control_law; prev: (tau1, tau2, dt) or NULL (no previous command) */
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

/* Columns of a row of the sampled reference (rigs.cosim.results.NAMES). */
#define GC_ROW 20
#define GC_VHEAD 18

/*
 * The loop of rigs.plan.reference.simulate_sampled over rows k0 .. k1-1, in one call: per row k,
 * at t = t0 + k*h, the control law on the state x_k (with the previous command and its
 * hold, none before the first row), the row (the saturated torques, the stop torque and
 * energy, the head velocity of the true plant pp), then -- unless k == n_steps -- the plant
 * step on p_step (pp with the motor lag off: the reference steps the ideal motors) from
 * x_k to x_{k+1}, held commands saturated as the row's.  Only calls of generated functions
 * (golfrig_gen.c): the Python loop stays the oracle and the fallback.
 *
 * x[4]: in the state of row k0, out the last state reached.  prev[4]: in/out (has a
 * previous command 0/1, tau1, tau2, dt).  rows: (k1 - k0) x GC_ROW doubles; column GC_VHEAD
 * receives v_y of the head, not |v| (Python's math.hypot and C's differ by an ulp at times:
 * the caller takes the norm with Python's).  *n: rows written.
 * stop[5]: the stop test of rigs.plan.reference.CrossingStop, asked of every row but row
 * n_steps (as the Python loop asks its hook): column stop[0] (< 0: none, never GC_VHEAD)
 * crossing level stop[1] upward from the previous row asked, at a time > stop[2];
 * in/out stop[3], stop[4]: whether a row was asked before and its value.
 * Returns 0 (rows k0 .. k1-1, or up to n_steps, done), 1 (the law or the row of row
 * k0 + *n raised: no row), 2 (the step after row k0 + *n - 1 raised), 3 (the state after
 * that step is not finite: x holds it), 4 (row k0 + *n - 1 met the stop test); with 1 and
 * 2, type and msg as elsewhere.
 */
GC_EXPORT int golfrig_ccore_sampled(const double pc[], const double pm[], const double pp[],
                                    const double p_step[], const double poly[7], double t0,
                                    double h, double nsub, long k0, long k1, long n_steps,
                                    double x[4], double prev[4], double stop[5], double *rows,
                                    long *n, char *type, char *msg, size_t cap) {
    golfrig_err e;
    golfrig_ControllerParams c;
    golfrig_PlantParams m, p, ps;
    golfrig_Tddddddd_ po;
    golfrig_OTddd_ pr;
    golfrig_Tdddd_ xs = {x[0], x[1], x[2], x[3]};
    const golfrig_Tdd_ no_lag = {0.0, 0.0};
    e.raised = 0;
    memcpy(&c, pc, sizeof c);
    memcpy(&m, pm, sizeof m);
    memcpy(&p, pp, sizeof p);
    memcpy(&ps, p_step, sizeof ps);
    memcpy(&po, poly, sizeof po);
    memset(&pr, 0, sizeof pr);
    pr.some = prev[0] != 0.0;
    pr.v.f0 = prev[1];
    pr.v.f1 = prev[2];
    pr.v.f2 = prev[3];
    *n = 0;
    for (long k = k0; k < k1; k++) {
        double t = t0 + (double)k * h;
        golfrig_ControlOutput o = golfrig_control_law(xs.f0, xs.f1, xs.f2, xs.f3, &c, &m, po,
                                                      pr, &e);
        if (gc_fail(&e, type, msg, cap)) return 1;
        pr.some = 1;
        pr.v.f0 = o.tau1;
        pr.v.f1 = o.tau2;
        pr.v.f2 = h;
        prev[0] = 1.0;
        prev[1] = o.tau1;
        prev[2] = o.tau2;
        prev[3] = h;
        golfrig_Tddb_ sat = golfrig_saturate(o.tau1, o.tau2, &p, &e);
        if (gc_fail(&e, type, msg, cap)) return 1;
        golfrig_Tdddd_ head = golfrig_club_head(xs.f0, xs.f1, xs.f2, xs.f3, &p, &e);
        if (gc_fail(&e, type, msg, cap)) return 1;
        double tau_st = golfrig_stop_torque(xs.f1, xs.f3, &p, &e);
        if (gc_fail(&e, type, msg, cap)) return 1;
        double e_st = golfrig_stop_energy(xs.f1, &p, &e);
        if (gc_fail(&e, type, msg, cap)) return 1;
        double *r = rows + (size_t)(k - k0) * GC_ROW;
        r[0] = t;
        r[1] = xs.f0;
        r[2] = xs.f1;
        r[3] = xs.f2;
        r[4] = xs.f3;
        r[5] = o.tau1;
        r[6] = o.tau2;
        r[7] = sat.f0;
        r[8] = sat.f1;
        r[9] = tau_st;
        golfrig_row_energy(r, &o, e_st);
        r[16] = o.comp_active;
        r[17] = o.tau2_over;
        r[GC_VHEAD] = head.f3;
        r[19] = head.f2;
        *n += 1;
        if (k == n_steps) break;
        if (stop[0] >= 0.0) {
            double v = r[(int)stop[0]];
            int hit = stop[3] != 0.0 && stop[4] < stop[1] && stop[1] <= v && t > stop[2];
            stop[3] = 1.0;
            stop[4] = v;
            if (hit) return 4;
        }
        golfrig_TTdddd_Tdd_Tddb__ s = golfrig_plant_step(xs, no_lag, o.tau1, o.tau2, &ps, h,
                                                         nsub, &e);
        if (gc_fail(&e, type, msg, cap)) return 2;
        xs = s.f0;
        x[0] = xs.f0;
        x[1] = xs.f1;
        x[2] = xs.f2;
        x[3] = xs.f3;
        if (!(isfinite(xs.f0) && isfinite(xs.f1) && isfinite(xs.f2) && isfinite(xs.f3))) return 3;
    }
    return 0;
}
