/*
 * golfrig_checks.h -- logging and the checks of every FMI call, shared by golfrig_shim.c
 * and golfrig_native.c (static functions: include it once per translation unit).
 *
 * The including file first includes golfrig_vars.h and its generated golfrig_model.h
 * (GR_MODEL_IDENTIFIER, GR_GUID, GR_VARS, GR_NVARS), then defines `struct gr_inst` with at
 * least: fmi2CallbackFunctions cb; char *name; fmi2Boolean logging_on;
 * char categories[GR_MAX_CATEGORIES][64]; size_t ncategories; int state.
 * Needs <math.h>, <stdarg.h>, <stdint.h>, <stdio.h>, <stdlib.h>, <string.h>.
 */
#ifndef GOLFRIG_CHECKS_H
#define GOLFRIG_CHECKS_H

GR_MAYBE_UNUSED static void gr_emit_text(const fmi2CallbackFunctions *cb, const char *instance,
                         fmi2Status status, const char *category, const char *msg) {
    char esc[2 * GR_MSG];
    /* The logger's message is a printf format: double every '%'. */
    size_t j = 0;
    for (size_t i = 0; msg[i] != '\0' && j + 2 < sizeof esc; i++) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = '\0';
    if (instance == NULL) instance = GR_MODEL_IDENTIFIER;
    if (cb != NULL && cb->logger != NULL)
        cb->logger(cb->componentEnvironment, instance, status, category, esc);
    else
        fprintf(stderr, "[%s] %s: %s\n", category, instance, msg);
}

GR_MAYBE_UNUSED static void gr_emit(const fmi2CallbackFunctions *cb, const char *instance, fmi2Status status,
                    const char *category, const char *fmt, va_list ap) {
    char msg[GR_MSG];
    vsnprintf(msg, sizeof msg, fmt, ap);
    gr_emit_text(cb, instance, status, category, msg);
}

GR_MAYBE_UNUSED static fmi2Status gr_error(gr_inst *g, const char *fmt, ...) GR_PRINTF(2, 3);
GR_MAYBE_UNUSED static fmi2Status gr_error(gr_inst *g, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    gr_emit(g ? &g->cb : NULL, g ? g->name : NULL, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
    return fmi2Error;
}

/* Non-error messages pass while logging is on and their category was asked for. */
GR_MAYBE_UNUSED static int gr_wanted(const gr_inst *g, const char *category) {
    if (!g->logging_on) return 0;
    if (g->ncategories == 0) return 1;
    for (size_t i = 0; i < g->ncategories; i++)
        if (strcmp(g->categories[i], "logAll") == 0 ||
            (category != NULL && strcmp(g->categories[i], category) == 0))
            return 1;
    return 0;
}

GR_MAYBE_UNUSED static void gr_info(gr_inst *g, const char *fmt, ...) GR_PRINTF(2, 3);
GR_MAYBE_UNUSED static void gr_info(gr_inst *g, const char *fmt, ...) {
    if (!gr_wanted(g, "logAll")) return;
    va_list ap;
    va_start(ap, fmt);
    gr_emit(&g->cb, g->name, fmi2OK, "logAll", fmt, ap);
    va_end(ap);
}

GR_MAYBE_UNUSED static void gr_cb_error(const fmi2CallbackFunctions *cb, const char *name, const char *fmt, ...)
    GR_PRINTF(3, 4);
GR_MAYBE_UNUSED static void gr_cb_error(const fmi2CallbackFunctions *cb, const char *name, const char *fmt,
                        ...) {
    va_list ap;
    va_start(ap, fmt);
    gr_emit(cb, name, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}

GR_MAYBE_UNUSED static const char *gr_state_name(int st) {
    switch (st) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_INIT: return "initializationMode";
    case ST_STEP: return "stepComplete";
    case ST_TERMINATED: return "terminated";
    default: return "error";
    }
}

GR_MAYBE_UNUSED static const char *gr_status_name(fmi2Status s) {
    static const char *const names[] = {"fmi2OK",    "fmi2Warning", "fmi2Discard",
                                        "fmi2Error", "fmi2Fatal",   "fmi2Pending"};
    return (s >= fmi2OK && s <= fmi2Pending) ? names[s] : "unknown status";
}

GR_MAYBE_UNUSED static const gr_var *gr_find(int type, fmi2ValueReference vr) {
    for (int i = 0; i < GR_NVARS; i++)
        if (GR_VARS[i].type == type && GR_VARS[i].vr == vr) return &GR_VARS[i];
    return NULL;
}

/* Refuses a call unless the instance is in one of `allowed` states. */
GR_MAYBE_UNUSED static int gr_guard(gr_inst *g, const char *fn, int allowed) {
    if (g == NULL) {
        gr_cb_error(NULL, NULL, "%s called with a NULL instance", fn);
        return -1;
    }
    if (g->state & allowed) return 0;
    if (g->state == ST_FAILED)
        gr_error(g, "%s refused: the instance is in the error state (%s); only fmi2Reset, "
                    "fmi2FreeInstance and fmi2GetStatus are accepted",
                 fn, g->failure);
    else
        gr_error(g, "%s is not allowed in state %s", fn, gr_state_name(g->state));
    return -1;
}

GR_MAYBE_UNUSED static int gr_check_array(gr_inst *g, const char *fn, const void *vr, size_t nvr,
                          const void *values) {
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        gr_error(g, "%s: vr or value array is NULL with nvr = %lu", fn,
                 (unsigned long)nvr);
        return -1;
    }
    return 0;
}

GR_MAYBE_UNUSED static const gr_var *gr_lookup(gr_inst *g, const char *fn, int type, fmi2ValueReference vr) {
    const gr_var *v = gr_find(type, vr);
    if (v == NULL) gr_error(g, "%s: %s has no %s variable with value reference %u", fn,
                            GR_MODEL_IDENTIFIER, GR_TYPE_NAMES[type], vr);
    return v;
}

/* May variable v be set now? (FMI 2.0 CS, section 4.2.4 state table.) */
GR_MAYBE_UNUSED static int gr_settable(gr_inst *g, const char *fn, const gr_var *v) {
    int before_init_end = (g->state & (ST_INSTANTIATED | ST_INIT)) != 0;
    const char *why = NULL;
    if (v->causality == GR_OUTPUT || v->causality == GR_CALCULATED_PARAMETER ||
        v->causality == GR_INDEPENDENT)
        why = "only inputs and parameters can be set";
    else if (v->variability == GR_CONSTANT)
        why = "it is a constant";
    else if (v->causality == GR_PARAMETER && v->variability == GR_FIXED && !before_init_end)
        why = "a fixed parameter can only be set before fmi2ExitInitializationMode";
    else if (v->causality == GR_LOCAL && !(before_init_end && (v->initial == GR_EXACT ||
                                                               v->initial == GR_APPROX)))
        why = "a local variable can only be set before fmi2ExitInitializationMode and only "
              "if its initial is exact or approx";
    if (why == NULL) return 0;
    gr_error(g, "%s: %s (value reference %u, causality %s) cannot be set in state %s: %s", fn,
             v->name, v->vr, GR_CAUSALITY_NAMES[v->causality], gr_state_name(g->state), why);
    return -1;
}

/* The shortest of %.15g, %.16g, %.17g that reads back as x (as Python's repr). */
GR_MAYBE_UNUSED static const char *gr_num(char *buf, size_t cap, double x) {
    for (int prec = 15; prec <= 17; prec++) {
        snprintf(buf, cap, "%.*g", prec, x);
        if (!isfinite(x) || strtod(buf, NULL) == x) break;
    }
    return buf;
}

GR_MAYBE_UNUSED static int gr_check_number(gr_inst *g, const char *fn, const gr_var *v, double x) {
    const char *sep = v->unit[0] ? " " : "";
    char num[32];
    if (!isfinite(x)) {
        gr_error(g, "%s: %s = %s%s%s is not a finite number; allowed range [%s, %s]%s%s",
                 fn, v->name, gr_num(num, sizeof num, x), sep, v->unit, v->min_str, v->max_str,
                 sep, v->unit);
        return -1;
    }
    if (x < v->min || x > v->max) {
        gr_error(g, "%s: %s = %s%s%s is outside the allowed range [%s, %s]%s%s", fn,
                 v->name, gr_num(num, sizeof num, x), sep, v->unit, v->min_str, v->max_str,
                 sep, v->unit);
        return -1;
    }
    return 0;
}

/* CRC-32 (IEEE 802.3, reflected 0xEDB88320: zlib's crc32, which the Python side uses). */
GR_MAYBE_UNUSED static uint32_t gr_crc32(const unsigned char *p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++) {
        c ^= p[i];
        for (int k = 0; k < 8; k++) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return c ^ 0xFFFFFFFFu;
}

#endif /* GOLFRIG_CHECKS_H */
