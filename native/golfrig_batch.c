/*
 * golfrig_batch.c -- many co-simulated swings per call (issue 26 item 2): the master's
 * loop over golfrig's own plant and controller FMUs (rigs.cosim.master, lean link, either
 * coupling) with the FMUs' per-step logic, on the functions native/codegen.py generates
 * from fmu_src (golfrig_gen.c, the one copy of the equations), for a batch of swings in
 * one call (rigs/cosim/batch.py loads it with ctypes; native/batch.py builds it).
 *
 * No equation here: only the sequencing of generated functions in the order the FMUs and
 * the master call them, and the result table's rows as the master fills them
 * (rigs.cosim.fastloop.FastTables.fill):
 *
 *   row k:  y_k = plant_outputs(x_k)                 (the plant's outputs: encoder angles)
 *           u_k = control_law(y_k[0..3], prev)       (the controller, direct feedthrough;
 *                                                     prev = its last committed command)
 *           row k of the table; the stop test (if asked) on every row but the last
 *   step k: plant_step(x_k, lag_k, u_j) over [t_k, t_k + h) with j = k (Gauss-Seidel)
 *           or j = k - 1, 0 at k = 0 (Jacobi); the new state's physical bounds and
 *           finite outputs (the plant FMU's checks); the controller commits u_k.
 *
 * Column v_head is |v| as Python's math.hypot takes it (gb_py_hypot), as the plant FMU does
 * (C's hypot differs by an ulp at times).
 * The applied torques of row k are the plant's of step k; those of the last row written
 * are the command clipped to the controller model's limits (as the master fills them).
 *
 * Status of a swing: GB_DONE (rows 0 .. n_steps), GB_STOPPED (the stop test met on the
 * last row written), GB_PLANT (the plant's step after the last row written refused: it
 * raised, left the physical bounds or gave a non-finite output), GB_CONTROLLER (the law
 * of row n_rows raised or gave a non-finite output; no row), GB_SETUP (the polynomial
 * raised: no row).  type/msg: the exception raised, if one was; a broken physical bound
 * leaves type "" and its reason (dynamics.physical_bound_violation) in msg.
 *
 * Threads: golfrig_batch_run(..., threads) shares the swings among up to `threads`
 * POSIX threads (the generated code keeps no global state); 1 runs them here.
 */
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <string.h>

#include "golfrig_gen.h"
#include "golfrig_row.h"

#if !defined(_WIN32)
#include <pthread.h>
#define GB_THREADS 1
#endif

#if defined(_WIN32)
#define GB_EXPORT __declspec(dllexport)
#elif defined(__GNUC__) || defined(__clang__)
#define GB_EXPORT __attribute__((visibility("default")))
#else
#define GB_EXPORT
#endif

#define GB_ABI 1
#define GB_ROW 20 /* columns of a row: rigs.cosim.results.NAMES */
#define GB_TEXT 256
#define GB_MAX_THREADS 64

enum { GB_DONE = 0, GB_STOPPED = 1, GB_PLANT = 2, GB_CONTROLLER = 3, GB_SETUP = 4 };

/* One swing: inputs, then outputs (rigs/cosim/batch.py, Swing). */
typedef struct {
    const double *pp;   /* PlantParams of the plant FMU (the robot) */
    const double *pm;   /* PlantParams of the controller's model (model.*) */
    const double *pc;   /* ControllerParams */
    double x0[4];       /* start state */
    double h;           /* macro step */
    double nsub;        /* RK4 substeps per macro step (integrate.substeps) */
    int64_t n_steps;    /* macro steps */
    int32_t jacobi;     /* 1: the plant applies u_{k-1} */
    int32_t stop;       /* 1: stop on the row where theta crosses 0 upward, t > 0 */
    double *rows;       /* (n_steps + 1) x GB_ROW, row after row */
    int64_t n_rows;     /* out: rows written */
    int64_t n_done;     /* out: macro steps done */
    int32_t status;     /* out: GB_* */
    int32_t reserved;
    char type[GB_TEXT]; /* out: the exception class raised, or "" */
    char msg[GB_TEXT];  /* out: its message */
} gb_swing;

static void gb_note(gb_swing *s, const golfrig_err *e) {
    if (!e->raised) return;
    size_t n = strlen(e->type);
    if (n >= GB_TEXT) n = GB_TEXT - 1;
    memcpy(s->type, e->type, n);
    s->type[n] = '\0';
    n = e->msg.n;
    if (n >= GB_TEXT) n = GB_TEXT - 1;
    memcpy(s->msg, e->msg.s, n);
    s->msg[n] = '\0';
}

static double gb_clip(double v, double lim) {
    /* np.minimum(np.maximum(v, -lim), lim), NaN kept */
    double a = v < -lim ? -lim : v;
    return a > lim ? lim : a;
}

static int gb_finite(const double *v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/*
 * Python's math.hypot(x, y) (CPython 3.10/3.11's vector_norm: scaled, Dekker-split squares
 * summed with compensation, one correction step), not libm's hypot, which differs by an
 * ulp at times: the plant FMU takes |v_head| with Python's.  Needs -ffp-contract=off (no
 * fused multiply-add in the split).  tests/cosim/test_batch.py checks it bit for bit
 * against math.hypot (golfrig_batch_hypot).
 */
static double gb_vector_norm(int n, const double *vec, double max, int found_nan) {
    const double T27 = 134217729.0; /* 2**27 + 1 */
    double x, scale, oldcsum, csum = 1.0, frac1 = 0.0, frac2 = 0.0, frac3 = 0.0;
    double t, hi, lo, h;
    int max_e;
    if (isinf(max)) return max;
    if (found_nan) return NAN;
    if (max == 0.0 || n <= 1) return max;
    frexp(max, &max_e);
    if (max_e >= -1023) {
        scale = ldexp(1.0, -max_e);
        for (int i = 0; i < n; i++) {
            x = vec[i] * scale;
            t = x * T27;
            hi = t - (t - x);
            lo = x - hi;
            x = hi * hi;
            oldcsum = csum;
            csum += x;
            frac1 += (oldcsum - csum) + x;
            x = 2.0 * hi * lo;
            oldcsum = csum;
            csum += x;
            frac2 += (oldcsum - csum) + x;
            frac3 += lo * lo;
        }
        h = sqrt(csum - 1.0 + (frac1 + frac2 + frac3));
        x = h;
        t = x * T27;
        hi = t - (t - x);
        lo = x - hi;
        x = -hi * hi;
        oldcsum = csum;
        csum += x;
        frac1 += (oldcsum - csum) + x;
        x = -2.0 * hi * lo;
        oldcsum = csum;
        csum += x;
        frac2 += (oldcsum - csum) + x;
        x = -lo * lo;
        oldcsum = csum;
        csum += x;
        frac3 += (oldcsum - csum) + x;
        x = csum - 1.0 + (frac1 + frac2 + frac3);
        return (h + x / (2.0 * h)) / scale;
    }
    for (int i = 0; i < n; i++) { /* max_e < -1023: divide by max instead of scaling */
        x = vec[i] / max;
        x = x * x;
        oldcsum = csum;
        csum += x;
        frac1 += (oldcsum - csum) + x;
    }
    return max * sqrt(csum - 1.0 + frac1);
}

static double gb_py_hypot(double x, double y) {
    double v[2];
    double max = 0.0;
    v[0] = fabs(x);
    v[1] = fabs(y);
    if (v[0] > max) max = v[0];
    if (v[1] > max) max = v[1];
    return gb_vector_norm(2, v, max, isnan(v[0]) || isnan(v[1]));
}

/* math.hypot(x[i], y[i]) into out[i], i < n (for the tests) */
GB_EXPORT void golfrig_batch_hypot(const double *x, const double *y, double *out, long n) {
    for (long i = 0; i < n; i++) out[i] = gb_py_hypot(x[i], y[i]);
}

/* The plant's outputs of state x: 7 values, |v_head| with Python's hypot.  0: raised. */
static int gb_outputs(golfrig_Tdddd_ x, const golfrig_PlantParams *p, double y[7],
                      golfrig_err *e) {
    golfrig_Tddddddd_ o = golfrig_plant_outputs(x, p, e);
    if (e->raised) return 0;
    golfrig_Tdddd_ head = golfrig_club_head(x.f0, x.f1, x.f2, x.f3, p, e);
    if (e->raised) return 0;
    y[0] = o.f0;
    y[1] = o.f1;
    y[2] = o.f2;
    y[3] = o.f3;
    y[4] = o.f4;
    y[5] = gb_py_hypot(o.f6, head.f3); /* math.hypot(v_x, v_y), as plant_outputs */
    y[6] = o.f6;
    return 1;
}

static void gb_swing_run(gb_swing *s) {
    golfrig_err e;
    golfrig_PlantParams pp, pm;
    golfrig_ControllerParams pc;
    golfrig_OTddd_ prev;
    golfrig_Tdddd_ x = {s->x0[0], s->x0[1], s->x0[2], s->x0[3]};
    golfrig_Tdd_ lag = {0.0, 0.0};
    double y[7], u1[2] = {0.0, 0.0}; /* u_{k-1}'s torques (Jacobi) */
    double last_theta = 0.0;
    int asked = 0;
    const double h = s->h;
    e.raised = 0;
    memcpy(&pp, s->pp, sizeof pp);
    memcpy(&pm, s->pm, sizeof pm);
    memcpy(&pc, s->pc, sizeof pc);
    memset(&prev, 0, sizeof prev);
    s->n_rows = s->n_done = 0;
    s->status = GB_DONE;
    s->type[0] = s->msg[0] = '\0';
    golfrig_Tddddddd_ poly = golfrig_polynomial(&pc, &pm, &e);
    if (e.raised) {
        gb_note(s, &e);
        s->status = GB_SETUP;
        return;
    }
    if (!gb_outputs(x, &pp, y, &e) || !gb_finite(y, 7)) {
        gb_note(s, &e);
        s->status = GB_PLANT;
        return;
    }
    for (int64_t k = 0; k <= s->n_steps; k++) {
        /* row k: the controller's law on the plant's outputs y_k */
        golfrig_ControlOutput o = golfrig_control_law(y[0], y[1], y[2], y[3], &pc, &pm, poly,
                                                      prev, &e);
        double reals[7] = {o.tau1, o.tau2, o.theta, o.dtheta, o.E, o.E_star, o.tau2_over};
        if (e.raised || !gb_finite(reals, 7)) {
            gb_note(s, &e);
            s->status = GB_CONTROLLER;
            return;
        }
        double c1 = o.tau1, c2 = o.tau2; /* the command the plant gets over step k */
        if (s->jacobi && k > 0) {
            c1 = u1[0];
            c2 = u1[1];
        }
        double e_st = golfrig_stop_energy(y[1], &pm, &e); /* the master's E_st: the model's */
        if (e.raised) { /* the master's column would raise: no such row */
            gb_note(s, &e);
            s->status = GB_CONTROLLER;
            return;
        }
        double *r = s->rows + (size_t)k * GB_ROW;
        r[0] = (double)k * h; /* t0 = 0: t_k = t0 + k * h */
        r[1] = y[0];
        r[2] = y[1];
        r[3] = y[2];
        r[4] = y[3];
        r[5] = c1;
        r[6] = c2;
        r[7] = gb_clip(c1, pm.tau1_max); /* the last row's; step k's applied below */
        r[8] = gb_clip(c2, pm.tau2_max);
        r[9] = y[4];
        golfrig_row_energy(r, &o, e_st);
        r[16] = o.comp_active != 0.0 ? 1.0 : 0.0;
        r[17] = o.tau2_over;
        r[18] = y[5];
        r[19] = y[6];
        s->n_rows = k + 1;
        if (k == s->n_steps) break;
        if (s->stop) {
            int hit = asked && last_theta < 0.0 && 0.0 <= o.theta && r[0] > 0.0;
            asked = 1;
            last_theta = o.theta;
            if (hit) {
                s->status = GB_STOPPED;
                return;
            }
        }
        /* step k: the plant (its FMU's step and checks), then the controller commits */
        golfrig_TTdddd_Tdd_Tddb__ st = golfrig_plant_step(x, lag, c1, c2, &pp, h, s->nsub,
                                                          &e);
        if (e.raised || !isfinite(st.f0.f0 + st.f0.f1)) {
            gb_note(s, &e);
            s->status = GB_PLANT;
            return;
        }
        double yn[7];
        golfrig_str why;
        why.n = 0;
        why.s[0] = '\0';
        if (!gb_outputs(st.f0, &pp, yn, &e)
            || golfrig_physical_bound_violation(st.f0, yn[4], &why, &e) || e.raised) {
            gb_note(s, &e);
            if (!e.raised) { /* the bound broken, as the plant FMU's message says it */
                size_t n = why.n < GB_TEXT ? why.n : GB_TEXT - 1;
                memcpy(s->msg, why.s, n);
                s->msg[n] = '\0';
            }
            s->status = GB_PLANT;
            return;
        }
        double applied[2] = {st.f2.f0, st.f2.f1};
        if (!gb_finite(yn, 7) || !gb_finite(applied, 2)) {
            s->status = GB_PLANT;
            return;
        }
        r[7] = applied[0];
        r[8] = applied[1];
        prev.some = 1;
        prev.v.f0 = o.tau1;
        prev.v.f1 = o.tau2;
        prev.v.f2 = h;
        u1[0] = o.tau1;
        u1[1] = o.tau2;
        x = st.f0;
        lag = st.f1;
        memcpy(y, yn, sizeof y);
        s->n_done = k + 1;
    }
}

/* ABI version, the field counts of the parameter sets and the swing struct's size. */
GB_EXPORT int golfrig_batch_abi(int *n_plant, int *n_ctrl, int *row, int *swing_size) {
    *n_plant = GOLFRIG_PLANTPARAMS_N;
    *n_ctrl = GOLFRIG_CONTROLLERPARAMS_N;
    *row = GB_ROW;
    *swing_size = (int)sizeof(gb_swing);
    return GB_ABI;
}

typedef struct {
    gb_swing *s;
    long n, first, stride;
} gb_share;

static void *gb_worker(void *arg) {
    gb_share *w = (gb_share *)arg;
    for (long i = w->first; i < w->n; i += w->stride) gb_swing_run(&w->s[i]);
    return NULL;
}

/* Run swings s[0 .. n-1]; on up to `threads` threads (< 1: 1).  Returns the threads used. */
GB_EXPORT int golfrig_batch_run(gb_swing *s, long n, int threads) {
    if (threads < 1) threads = 1;
    if (threads > GB_MAX_THREADS) threads = GB_MAX_THREADS;
    if (threads > n) threads = n > 0 ? (int)n : 1;
#ifdef GB_THREADS
    if (threads > 1) {
        pthread_t tid[GB_MAX_THREADS];
        gb_share share[GB_MAX_THREADS];
        int started = 0;
        for (int t = 1; t < threads; t++) {
            share[t].s = s;
            share[t].n = n;
            share[t].first = t;
            share[t].stride = threads;
            if (pthread_create(&tid[t], NULL, gb_worker, &share[t]) != 0) break;
            started = t;
        }
        /* this thread takes its own share and whatever a thread that did not start left */
        long stride = threads;
        for (long i = 0; i < n; i += stride) gb_swing_run(&s[i]);
        for (int t = started + 1; t < threads; t++)
            for (long i = t; i < n; i += stride) gb_swing_run(&s[i]);
        for (int t = 1; t <= started; t++) pthread_join(tid[t], NULL);
        return started + 1;
    }
#endif
    for (long i = 0; i < n; i++) gb_swing_run(&s[i]);
    return 1;
}
