/*
 * golfrig_master_loop.c -- the stepping loop of rigs.cosim.master's lean path, in C.
 *
 * rigs/cosim/master.py (cosimulate) makes the same FMI 2.0 calls per macro step whether its loop
 * runs in Python or here; from Python each call through ctypes costs about a microsecond,
 * which is most of a step of the native FMUs. This file runs the loop over rows
 * [ctx->k, k_end) with the FMUs' own fmi2* function pointers (looked up by the Python
 * master from the loaded FMU libraries) and writes every value straight into the master's
 * preallocated raw tables (Y, U, PH, CA: row k at offset k * width). It holds no equation
 * and no model knowledge: only the order of the calls, which is the Python loop's:
 *
 * (`skip` leaves calls out: only the benchmark's floor of empty FMUs uses it.)
 *
 *   row k (t = t0 + k h):
 *     plant  GetReal(y_vr, ny)      -> Y[k]        then: Y[k][0..3] all finite?
 *     ctrl   SetReal(cx_vr, 4)      <- Y[k][0..3]  (the joint state)
 *     ctrl   GetReal(cu_vr, nu)     -> U[k]
 *     ctrl   GetInteger(ci_vr, 1)   -> PH[k]
 *     ctrl   GetBoolean(cb_vr, 1)   -> CA[k]       row k written
 *     if k < n_steps:
 *       stop hook (if any)          -> a stop ends the run
 *       plant  SetReal(pu_vr, 2)    <- U[k][0..1] (Gauss-Seidel) or U[max(k-1,0)] (Jacobi)
 *       plant  DoStep(t, h), ctrl DoStep(t, h)
 *     progress hook (if any)
 *
 * It returns at the end of the chunk, at the first status above fmi2Warning (which call,
 * which status), at a non-finite plant output, at a stop request and when a hook raised,
 * with the counters (n_y, written, done) exactly where the Python loop has them at that
 * point, so the Python master attributes the error, builds the message and fills the
 * result table exactly as for its own loop. The hooks are Python callables behind ctypes
 * callbacks (they take the GIL themselves); the loop returns to Python every chunk so a
 * signal (Ctrl-C) is handled within one chunk.
 *
 * Built by native/master_loop.py at first use with the compiler of the shim (C99, -O2,
 * -ffp-contract=off: t0 + k * h is the same double as Python's). No platform API.
 */
#include <math.h>
#include <stddef.h>

#include "golfrig_fmi2.h"

#if defined(_WIN32)
#define GOLFRIG_LOOP_EXPORT __declspec(dllexport)
#else
#define GOLFRIG_LOOP_EXPORT __attribute__((visibility("default")))
#endif

typedef fmi2Status (*get_real_fn)(fmi2Component, const fmi2ValueReference *, size_t,
                                  fmi2Real *);
typedef fmi2Status (*set_real_fn)(fmi2Component, const fmi2ValueReference *, size_t,
                                  const fmi2Real *);
typedef fmi2Status (*get_int_fn)(fmi2Component, const fmi2ValueReference *, size_t,
                                 fmi2Integer *);
typedef fmi2Status (*do_step_fn)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
/* hooks: stop returns 1 (stop), 0 (go on), -1 (raised); progress 0 or -1 (raised) */
typedef int (*hook_fn)(long k);

/* Must match rigs/cosim/master.py's _LoopContext field for field. */
typedef struct {
    void *pc, *cc; /* the plant's and the controller's fmi2Component */
    get_real_fn p_get;
    set_real_fn p_set;
    do_step_fn p_step;
    set_real_fn c_set;
    get_real_fn c_get;
    get_int_fn c_geti, c_getb;
    do_step_fn c_step;
    const fmi2ValueReference *y_vr, *pu_vr, *cx_vr, *cu_vr, *ci_vr, *cb_vr;
    size_t ny, nu;
    fmi2Real *Y, *U;
    fmi2Integer *PH, *CA;
    double t0, h;
    long n_steps;
    int jacobi;
    hook_fn stop, progress; /* NULL: none */
    /* the loop's state: where the Python loop would be */
    long k;       /* the row being (or next to be) computed */
    long n_y;     /* rows of Y read and checked finite */
    long written; /* rows complete */
    long done;    /* macro steps done (both FMUs stepped) */
    int call;     /* on GOLFRIG_LOOP_STATUS: which call (GOLFRIG_CALL_*) */
    int status;   /* ... and its fmi2Status */
    /* bit i set: call GOLFRIG_CALL_i is not made (0, the master's: every call). Only for
       benchmarks/benchmark_swing.py's floor of the calls that reach Python on empty FMUs */
    unsigned skip;
} golfrig_loop_ctx;

/* what golfrig_loop_run returns */
enum {
    GOLFRIG_LOOP_CHUNK = 0,     /* rows up to k_end done; ctx->k == k_end */
    GOLFRIG_LOOP_STATUS = 1,    /* an FMI call returned > fmi2Warning: ctx->call, status */
    GOLFRIG_LOOP_NOT_FINITE = 2, /* Y[k][0..3] not all finite */
    GOLFRIG_LOOP_STOP = 3,      /* the stop hook said stop before step k */
    GOLFRIG_LOOP_STOP_RAISED = 4,
    GOLFRIG_LOOP_PROGRESS_RAISED = 5
};

/* which call failed (GOLFRIG_LOOP_STATUS) */
enum {
    GOLFRIG_CALL_P_GET = 0,
    GOLFRIG_CALL_C_SET,
    GOLFRIG_CALL_C_GET,
    GOLFRIG_CALL_C_GETI,
    GOLFRIG_CALL_C_GETB,
    GOLFRIG_CALL_P_SET,
    GOLFRIG_CALL_P_STEP,
    GOLFRIG_CALL_C_STEP
};

#define GOLFRIG_CALL(ctx, code, expr)                                                      \
    do {                                                                                   \
        if ((ctx)->skip & (1u << (code))) break;                                           \
        fmi2Status st_ = (expr);                                                           \
        if (st_ > fmi2Warning) {                                                           \
            (ctx)->call = (code);                                                          \
            (ctx)->status = (int)st_;                                                      \
            return GOLFRIG_LOOP_STATUS;                                                    \
        }                                                                                  \
    } while (0)

GOLFRIG_LOOP_EXPORT int golfrig_loop_abi(void) { return (int)sizeof(golfrig_loop_ctx); }

GOLFRIG_LOOP_EXPORT int golfrig_loop_run(golfrig_loop_ctx *ctx, long k_end) {
    const size_t ny = ctx->ny, nu = ctx->nu;
    for (long k = ctx->k; k < k_end; k++) {
        const double t = ctx->t0 + (double)k * ctx->h;
        fmi2Real *yk = ctx->Y + (size_t)k * ny;
        fmi2Real *uk = ctx->U + (size_t)k * nu;
        ctx->k = k;
        GOLFRIG_CALL(ctx, GOLFRIG_CALL_P_GET, ctx->p_get(ctx->pc, ctx->y_vr, ny, yk));
        if (!(isfinite(yk[0]) && isfinite(yk[1]) && isfinite(yk[2]) && isfinite(yk[3])))
            return GOLFRIG_LOOP_NOT_FINITE;
        ctx->n_y = k + 1;
        GOLFRIG_CALL(ctx, GOLFRIG_CALL_C_SET, ctx->c_set(ctx->cc, ctx->cx_vr, 4, yk));
        GOLFRIG_CALL(ctx, GOLFRIG_CALL_C_GET, ctx->c_get(ctx->cc, ctx->cu_vr, nu, uk));
        GOLFRIG_CALL(ctx, GOLFRIG_CALL_C_GETI, ctx->c_geti(ctx->cc, ctx->ci_vr, 1, ctx->PH + k));
        GOLFRIG_CALL(ctx, GOLFRIG_CALL_C_GETB, ctx->c_getb(ctx->cc, ctx->cb_vr, 1, ctx->CA + k));
        ctx->written = k + 1;
        if (k < ctx->n_steps) {
            if (ctx->stop != NULL) {
                int s = ctx->stop(k);
                if (s < 0) return GOLFRIG_LOOP_STOP_RAISED;
                if (s > 0) return GOLFRIG_LOOP_STOP;
            }
            /* Jacobi: the plant gets the command computed one step earlier (u_0 twice) */
            const fmi2Real *cmd = ctx->jacobi && k > 0 ? uk - nu : uk;
            GOLFRIG_CALL(ctx, GOLFRIG_CALL_P_SET, ctx->p_set(ctx->pc, ctx->pu_vr, 2, cmd));
            GOLFRIG_CALL(ctx, GOLFRIG_CALL_P_STEP, ctx->p_step(ctx->pc, t, ctx->h, fmi2True));
            GOLFRIG_CALL(ctx, GOLFRIG_CALL_C_STEP, ctx->c_step(ctx->cc, t, ctx->h, fmi2True));
            ctx->done += 1;
        }
        if (ctx->progress != NULL && ctx->progress(k) < 0) return GOLFRIG_LOOP_PROGRESS_RAISED;
    }
    ctx->k = k_end;
    return GOLFRIG_LOOP_CHUNK;
}
