/*
 * golfrig_fmi_common.h -- what golfrig's two C FMI layers, the loader shim in front of
 * pythonfmu (golfrig_shim.c) and the native FMUs' glue (golfrig_native.c), do the same way:
 * the FMI functions that neither forwards (inquiry, debug logging, the status inquiries, the
 * calls not provided) and the checks and bookkeeping at the start of the life-cycle, get/set,
 * stepping and FMU-state calls.  One copy, so both builds refuse a bad call with the same fmi2Error
 * and message.  Plain C99, no platform API.
 *
 * The including file includes golfrig_checks.h first, defines GR_EXPORT, and its
 * `struct gr_inst` has, besides what golfrig_checks.h needs: double t_expected;
 * int time_known, stop_defined; double t_stop; fmi2Status last_step_status;
 * int terminated_by_slave; char failure[GR_MSG].  Its FMU-state boxes start with
 * `uint32_t magic`.  Needs <float.h>, <math.h>, <stdint.h>, <stdlib.h>, <string.h>.
 * Defines exported functions: include it once per FMU binary.
 */
#ifndef GOLFRIG_FMI_COMMON_H
#define GOLFRIG_FMI_COMMON_H

/* ---------------------------------------------------------------- inquiry, logging */

GR_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
GR_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

GR_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                                         size_t nCategories, const fmi2String categories[]) {
    gr_inst *g = c;
    if (gr_guard(g, "fmi2SetDebugLogging", ST_ANY_LIVE)) return fmi2Error;
    if (nCategories > 0 && categories == NULL)
        return gr_error(g, "fmi2SetDebugLogging: categories is NULL with nCategories = %lu",
                        (unsigned long)nCategories);
    if (nCategories > GR_MAX_CATEGORIES)
        return gr_error(g, "fmi2SetDebugLogging: nCategories = %lu, at most %d are supported",
                        (unsigned long)nCategories, GR_MAX_CATEGORIES);
    for (size_t i = 0; i < nCategories; i++)
        if (categories[i] == NULL)
            return gr_error(g, "fmi2SetDebugLogging: categories[%lu] is NULL", (unsigned long)i);
    /* The layer filters (gr_wanted); the shim's inner instance keeps logging everything. */
    g->logging_on = loggingOn ? fmi2True : fmi2False;
    g->ncategories = nCategories;
    for (size_t i = 0; i < nCategories; i++)
        snprintf(g->categories[i], sizeof g->categories[i], "%s", categories[i]);
    return fmi2OK;
}

/* ---------------------------------------------------------------- life cycle */

/* fmi2Instantiate's checks of its arguments: 0, or -1 after logging why. */
GR_MAYBE_UNUSED static int gr_check_instantiate(const char *name, fmi2Type fmuType,
                                                fmi2String fmuGUID,
                                                const fmi2CallbackFunctions *functions) {
    if (functions == NULL) {
        gr_cb_error(NULL, name, "fmi2Instantiate: the callback functions are NULL");
        return -1;
    }
    if (fmuType != fmi2CoSimulation) {
        gr_cb_error(functions, name, "fmi2Instantiate: fmuType = %d, but %s supports only "
                    "fmi2CoSimulation (1)", (int)fmuType, GR_MODEL_IDENTIFIER);
        return -1;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, GR_GUID) != 0) {
        gr_cb_error(functions, name, "fmi2Instantiate: GUID \"%s\" does not match this FMU's "
                    "GUID \"%s\"", fmuGUID ? fmuGUID : "(null)", GR_GUID);
        return -1;
    }
    return 0;
}

/* fmi2Reset's bookkeeping: instantiated again, no experiment set up, no step taken, no
   failure. */
GR_MAYBE_UNUSED static void gr_reset_run(gr_inst *g) {
    g->time_known = 0;
    g->stop_defined = 0;
    g->last_step_status = fmi2OK;
    g->terminated_by_slave = 0;
    g->state = ST_INSTANTIATED;
    g->failure[0] = '\0';
}

/* fmi2SetupExperiment's state guard and argument checks: fmi2OK or fmi2Error. */
GR_MAYBE_UNUSED static fmi2Status gr_check_setup(gr_inst *g, const char *fn,
                                                 fmi2Boolean toleranceDefined,
                                                 fmi2Real tolerance, fmi2Real startTime,
                                                 fmi2Boolean stopTimeDefined,
                                                 fmi2Real stopTime) {
    if (gr_guard(g, fn, ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime))
        return gr_error(g, "%s: startTime = %.17g s is not a finite number", fn, startTime);
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0))
        return gr_error(g, "%s: tolerance = %.17g must be finite and > 0", fn, tolerance);
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return gr_error(g, "%s: stopTime = %.17g s must be finite and >= startTime = %.17g s",
                        fn, stopTime, startTime);
    return fmi2OK;
}

/* Records an accepted fmi2SetupExperiment: the first communication point and the stop time. */
GR_MAYBE_UNUSED static void gr_setup_done(gr_inst *g, fmi2Real startTime,
                                          fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    g->t_expected = startTime;
    g->time_known = 1;
    g->stop_defined = stopTimeDefined ? 1 : 0;
    g->t_stop = stopTime;
}

/* ---------------------------------------------------------------- get, set */

#define GR_SET_ALLOWED (ST_INSTANTIATED | ST_INIT | ST_STEP)

/* The checks before an fmi2Get* call reads anything: the state (any live one, or the error
   state if diag: FMI 2.0 lets a master read values then, for diagnostics) and the arrays;
   0, or -1 after logging why. */
GR_MAYBE_UNUSED static int gr_check_get(gr_inst *g, const char *fn, int diag, const void *vr,
                                        size_t nvr, const void *value) {
    if ((!diag && gr_guard(g, fn, ST_ANY_LIVE)) || gr_check_array(g, fn, vr, nvr, value))
        return -1;
    return 0;
}

/* The checks before an fmi2Set* call looks at a value: the state and the arrays; 0 or -1. */
GR_MAYBE_UNUSED static int gr_check_set(gr_inst *g, const char *fn, const void *vr, size_t nvr,
                                        const void *value) {
    if (gr_guard(g, fn, GR_SET_ALLOWED) || gr_check_array(g, fn, vr, nvr, value)) return -1;
    return 0;
}

/* ---------------------------------------------------------------- stepping */

/* fmi2DoStep's state guard and checks of the step [t, t + h]: fmi2OK or fmi2Error. */
GR_MAYBE_UNUSED static fmi2Status gr_check_step(gr_inst *g, const char *fn, double t,
                                                double h) {
    if (gr_guard(g, fn, ST_STEP)) return fmi2Error;
    if (!(isfinite(h) && h > 0))
        return gr_error(g, "%s: communicationStepSize = %.17g s must be finite and > 0", fn, h);
    if (!isfinite(t))
        return gr_error(g, "%s: currentCommunicationPoint = %.17g s is not a finite number", fn,
                        t);
    if (g->time_known) {
        /* Masters count t_k = t0 + k h: allow their round-off, never a skipped step. */
        double tol = 1e-6 * h + 16 * DBL_EPSILON * fmax(fabs(t), fabs(g->t_expected));
        if (fabs(t - g->t_expected) > tol)
            return gr_error(g, "%s: currentCommunicationPoint = %.17g s does not match the end "
                               "of the previous step, %.17g s (allowed difference %.3g s)",
                            fn, t, g->t_expected, tol);
        if (g->stop_defined && t + h > g->t_stop + tol)
            return gr_error(g, "%s: the step [%.17g, %.17g] s passes the stop time %.17g s "
                               "given in fmi2SetupExperiment",
                            fn, t, t + h, g->t_stop);
    }
    return fmi2OK;
}

GR_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {
    gr_inst *g = c;
    if (gr_guard(g, "fmi2CancelStep", ST_ANY_LIVE)) return fmi2Error;
    return gr_error(g, "fmi2CancelStep: %s never returns fmi2Pending from fmi2DoStep, so "
                       "there is no step to cancel", GR_MODEL_IDENTIFIER);
}

/* ---------------------------------------------------------------- status inquiries */

GR_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s,
                                   fmi2Status *value) {
    gr_inst *g = c;
    if (gr_guard(g, "fmi2GetStatus", ST_ANY_LIVE | ST_FAILED)) return fmi2Error;
    if (value == NULL) return gr_error(g, "fmi2GetStatus: value is NULL");
    if (s != fmi2DoStepStatus) return fmi2Discard; /* no other kind is fmi2Status-valued here */
    *value = g->state == ST_FAILED ? fmi2Error : g->last_step_status;
    return fmi2OK;
}

GR_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s,
                                       fmi2Real *value) {
    gr_inst *g = c;
    if (gr_guard(g, "fmi2GetRealStatus", ST_ANY_LIVE)) return fmi2Error;
    if (value == NULL) return gr_error(g, "fmi2GetRealStatus: value is NULL");
    if (s != fmi2LastSuccessfulTime || !g->time_known) return fmi2Discard;
    *value = g->t_expected;
    return fmi2OK;
}

GR_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                          fmi2Integer *value) {
    (void)s, (void)value;
    gr_inst *g = c;
    if (gr_guard(g, "fmi2GetIntegerStatus", ST_ANY_LIVE)) return fmi2Error;
    return fmi2Discard; /* FMI 2.0 defines no Integer-valued status */
}

GR_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s,
                                          fmi2Boolean *value) {
    gr_inst *g = c;
    if (gr_guard(g, "fmi2GetBooleanStatus", ST_ANY_LIVE)) return fmi2Error;
    if (value == NULL) return gr_error(g, "fmi2GetBooleanStatus: value is NULL");
    if (s != fmi2Terminated) return fmi2Discard;
    *value = g->terminated_by_slave ? fmi2True : fmi2False;
    return fmi2OK;
}

GR_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s,
                                         fmi2String *value) {
    (void)s, (void)value;
    gr_inst *g = c;
    if (gr_guard(g, "fmi2GetStringStatus", ST_ANY_LIVE)) return fmi2Error;
    return fmi2Discard; /* fmi2PendingStatus: this FMU is never pending */
}

/* ---------------------------------------------------------------- FMU state */

/* The box behind FMU state s if this layer made it (its first field is `magic`), else NULL
   after logging why. */
GR_MAYBE_UNUSED static void *gr_state_of(gr_inst *g, const char *fn, fmi2FMUstate s,
                                         uint32_t magic) {
    if (s == NULL || *(const uint32_t *)s != magic) {
        gr_error(g, "%s: the FMU state is NULL or was not made by this FMU", fn);
        return NULL;
    }
    return s;
}

/* The checks of fmi2GetFMUstate and fmi2DeSerializeFMUstate before they make a state: the
   state guard and the pointer the state goes to; 0, or -1 after logging why. */
GR_MAYBE_UNUSED static int gr_check_state_out(gr_inst *g, const char *fn,
                                              fmi2FMUstate *FMUstate) {
    if (gr_guard(g, fn, ST_ANY_LIVE)) return -1;
    if (FMUstate == NULL) {
        gr_error(g, "%s: FMUstate is NULL", fn);
        return -1;
    }
    return 0;
}

/* fmi2GetFMUstate's checks: the box to fill (*FMUstate, or a new zeroed one of `size`
   bytes, which the caller stores in *FMUstate), or NULL after logging why. */
GR_MAYBE_UNUSED static void *gr_state_target(gr_inst *g, const char *fn,
                                             fmi2FMUstate *FMUstate, uint32_t magic,
                                             size_t size) {
    if (gr_check_state_out(g, fn, FMUstate)) return NULL;
    void *b = *FMUstate;
    if (b != NULL) return gr_state_of(g, fn, b, magic);
    if ((b = calloc(1, size)) == NULL) gr_error(g, "%s: out of memory", fn);
    return b;
}

/* fmi2FreeFMUstate's checks: 1 with the box in *box, 0 if there is nothing to free, -1
   after logging why the call is refused. */
GR_MAYBE_UNUSED static int gr_state_to_free(gr_inst *g, const char *fn, fmi2FMUstate *FMUstate,
                                            uint32_t magic, void **box) {
    if (gr_guard(g, fn, ST_ANY_LIVE)) return -1;
    if (FMUstate == NULL || *FMUstate == NULL) return 0;
    *box = gr_state_of(g, fn, *FMUstate, magic);
    return *box != NULL ? 1 : -1;
}

/* The box of FMU state s for the size and serialize calls (state guard first), or NULL. */
GR_MAYBE_UNUSED static void *gr_live_state(gr_inst *g, const char *fn, fmi2FMUstate s,
                                           uint32_t magic) {
    if (gr_guard(g, fn, ST_ANY_LIVE)) return NULL;
    return gr_state_of(g, fn, s, magic);
}

/* After fmi2SetFMUstate restored a state saved before a refused call: its status is undone. */
GR_MAYBE_UNUSED static void gr_recovered(gr_inst *g) {
    g->failure[0] = '\0';
    g->last_step_status = fmi2OK;
    g->terminated_by_slave = 0;
}

/* ---------------------------------------------------------------- not provided */

GR_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                                  const fmi2ValueReference vUnknown_ref[],
                                                  size_t nUnknown,
                                                  const fmi2ValueReference vKnown_ref[],
                                                  size_t nKnown, const fmi2Real dvKnown[],
                                                  fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown,
        (void)dvUnknown;
    gr_inst *g = c;
    if (gr_guard(g, "fmi2GetDirectionalDerivative", ST_ANY_LIVE)) return fmi2Error;
    return gr_error(g, "fmi2GetDirectionalDerivative: not provided by %s "
                       "(providesDirectionalDerivative is false)", GR_MODEL_IDENTIFIER);
}

GR_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                 size_t nvr, const fmi2Integer order[],
                                                 const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    gr_inst *g = c;
    if (gr_guard(g, "fmi2SetRealInputDerivatives", ST_ANY_LIVE)) return fmi2Error;
    return gr_error(g, "fmi2SetRealInputDerivatives: not provided by %s "
                       "(canInterpolateInputs is false)", GR_MODEL_IDENTIFIER);
}

GR_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                  size_t nvr, const fmi2Integer order[],
                                                  fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    gr_inst *g = c;
    if (gr_guard(g, "fmi2GetRealOutputDerivatives", ST_ANY_LIVE)) return fmi2Error;
    return gr_error(g, "fmi2GetRealOutputDerivatives: not provided by %s "
                       "(maxOutputDerivativeOrder is 0)", GR_MODEL_IDENTIFIER);
}

#endif /* GOLFRIG_FMI_COMMON_H */
