/*
 * golfrig_vars.h -- the variable table type and FMI states shared by golfrig's two C FMI
 * layers: the loader shim in front of pythonfmu (golfrig_shim.c) and the native FMUs'
 * glue (golfrig_native.c).  One copy of the checks, so a bad call gets the same fmi2Error
 * and message from both (see golfrig_checks.h).  Plain C99, no platform API.
 */
#ifndef GOLFRIG_VARS_H
#define GOLFRIG_VARS_H

#include "golfrig_fmi2.h"

#if defined(__GNUC__) || defined(__clang__)
#define GR_PRINTF(fmt, args) __attribute__((format(printf, fmt, args)))
#define GR_MAYBE_UNUSED __attribute__((unused))
#else
#define GR_PRINTF(fmt, args)
#define GR_MAYBE_UNUSED
#endif

#define GR_MAX_CATEGORIES 16
#define GR_MSG 2048

/* FMI 2.0 CS states (section 4.2.4), as bits; ST_FAILED: a refused call stopped the
   instance (fmi2Error) until fmi2Reset, fmi2FreeInstance or (if recoverable) fmi2SetFMUstate */
enum {
    ST_INSTANTIATED = 1,
    ST_INIT = 2,
    ST_STEP = 4,
    ST_TERMINATED = 8,
    ST_FAILED = 16
};
#define ST_ANY_LIVE (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED)

enum { GR_REAL, GR_INTEGER, GR_BOOLEAN, GR_STRING };
enum { GR_PARAMETER, GR_CALCULATED_PARAMETER, GR_INPUT, GR_OUTPUT, GR_LOCAL, GR_INDEPENDENT };
enum { GR_CONSTANT, GR_FIXED, GR_TUNABLE, GR_DISCRETE, GR_CONTINUOUS };
enum { GR_INITIAL_NONE, GR_EXACT, GR_APPROX, GR_CALCULATED };

typedef struct {
    fmi2ValueReference vr;
    int type, causality, variability, initial;
    double min, max;             /* -inf/+inf (Real) or INT_MIN/INT_MAX (Integer) if absent */
    const char *min_str, *max_str; /* bounds as written in modelDescription.xml */
    const char *unit;            /* "" if none */
    const char *name;
} gr_var;

static const char *const GR_TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};
static const char *const GR_CAUSALITY_NAMES[] = {"parameter", "calculatedParameter", "input",
                                                 "output",    "local",               "independent"};

#endif /* GOLFRIG_VARS_H */
