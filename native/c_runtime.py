"""The C runtime of the generated code (:mod:`native.codegen` writes it at the top of
``golfrig_gen.c``): messages, Python's ``repr`` of a float, ``min``/``max``, division and
``math`` error checks with Python's semantics on doubles."""

RUNTIME = r"""
#define gr_str_cat golfrig_str_cat
#define gr_str_repr golfrig_str_repr
/* ---- runtime of the generated code (Python semantics on doubles) ---- */
void golfrig_str_cat(golfrig_str *s, const char *t) {
    size_t k = strlen(t);
    if (s->n + k >= GOLFRIG_MSG) k = GOLFRIG_MSG - 1 - s->n;
    memcpy(s->s + s->n, t, k);
    s->n += k;
    s->s[s->n] = '\0';
}
/* repr(float) of Python: the shortest digits that read back, with '.0', 'e+NN', 'nan', 'inf' */
void golfrig_str_repr(golfrig_str *s, double x) {
    char buf[64], mant[40];
    if (isnan(x)) { gr_str_cat(s, "nan"); return; }
    if (isinf(x)) { gr_str_cat(s, x > 0 ? "inf" : "-inf"); return; }
    int prec;
    for (prec = 1; prec <= 17; prec++) {
        snprintf(buf, sizeof buf, "%.*e", prec - 1, x);
        if (strtod(buf, NULL) == x) break;
    }
    /* buf = [-]d.ddde[+-]XX: digits and decimal exponent */
    const char *p = buf;
    int neg = 0, nd = 0, e10;
    if (*p == '-') { neg = 1; p++; }
    for (; *p && *p != 'e'; p++) if (*p != '.') mant[nd++] = *p;
    mant[nd] = '\0';
    e10 = (int)strtol(p + 1, NULL, 10);
    char out[64];
    size_t n = 0;
    if (neg) out[n++] = '-';
    if (e10 >= -5 && e10 < 16) {
        if (e10 < 0) {
            out[n++] = '0'; out[n++] = '.';
            for (int i = 0; i < -e10 - 1; i++) out[n++] = '0';
            for (int i = 0; i < nd; i++) out[n++] = mant[i];
        } else {
            for (int i = 0; i <= e10; i++) out[n++] = i < nd ? mant[i] : '0';
            out[n++] = '.';
            if (nd > e10 + 1) for (int i = e10 + 1; i < nd; i++) out[n++] = mant[i];
            else out[n++] = '0';
        }
        out[n] = '\0';
    } else {
        out[n++] = mant[0];
        if (nd > 1) { out[n++] = '.'; for (int i = 1; i < nd; i++) out[n++] = mant[i]; }
        out[n] = '\0';
        snprintf(out + n, sizeof out - n, "e%c%02d", e10 < 0 ? '-' : '+', e10 < 0 ? -e10 : e10);
    }
    gr_str_cat(s, out);
}
static void gr_raise(golfrig_err *e, const char *type) {
    e->raised = 1;
    e->type = type;
    e->msg.n = 0;
    e->msg.s[0] = '\0';
}
static double gr_div(double a, double b, golfrig_err *e) {
    if (b == 0.0 && !e->raised) {
        gr_raise(e, "ZeroDivisionError");
        gr_str_cat(&e->msg, "float division by zero");
    }
    return a / b;
}
/* CPython's math module: a NaN from a non-NaN argument is "math domain error", an infinite
   result from a finite argument "math range error" (math_1 with can_overflow). */
static double gr_m1(double r, double x, int can_overflow, golfrig_err *e) {
    if (!e->raised) {
        if (isnan(r) && !isnan(x)) {
            gr_raise(e, "ValueError");
            gr_str_cat(&e->msg, "math domain error");
        } else if (isinf(r) && isfinite(x)) {
            gr_raise(e, can_overflow ? "OverflowError" : "ValueError");
            gr_str_cat(&e->msg, can_overflow ? "math range error" : "math domain error");
        }
    }
    return r;
}
static double gr_pow(double a, double b, golfrig_err *e) {
    double r = pow(a, b);
    if (!e->raised && isfinite(a) && isfinite(b)) {
        if (a == 0.0 && b < 0.0) {
            gr_raise(e, "ZeroDivisionError");
            gr_str_cat(&e->msg, "0.0 cannot be raised to a negative power");
        } else if (isinf(r)) {
            gr_raise(e, "OverflowError");
            gr_str_cat(&e->msg, "(34, 'Numerical result out of range')");
        } else if (isnan(r)) {
            gr_raise(e, "ValueError");
            gr_str_cat(&e->msg, "math domain error");
        }
    }
    return r;
}
/* int(x) of Python (math.ceil, math.floor return ints): NaN and infinities raise */
static double gr_to_int(double x, golfrig_err *e) {
    if (!e->raised && !isfinite(x)) {
        gr_raise(e, isnan(x) ? "ValueError" : "OverflowError");
        gr_str_cat(&e->msg, isnan(x) ? "cannot convert float NaN to integer"
                                     : "cannot convert float infinity to integer");
    }
    return x;
}
/* Python's min/max of two: the first argument unless the second compares smaller/larger */
static double gr_min(double a, double b) { return b < a ? b : a; }
static double gr_max(double a, double b) { return b > a ? b : a; }
""".strip()
