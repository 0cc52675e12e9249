/* See pymath.h. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pymath.h"

double py_fmod(double x, double y) {
    double mod = fmod(x, y);
    if (mod != 0.0) {
        if ((y < 0.0) != (mod < 0.0))
            mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

double py_pow(double x, double y) {
    int negate = 0;
    if (y == 0.0)
        return 1.0;
    if (isnan(x))
        return x;
    if (x < 0.0 && isfinite(x)) {
        if (y != floor(y))
            return NAN; /* Python would give a complex number; no model asks for one */
        x = -x;
        negate = fmod(fabs(y), 2.0) == 1.0;
    }
    if (x == 1.0)
        return negate ? -1.0 : 1.0;
    double r = pow(x, y);
    return negate ? -r : r;
}

char *py_repr(double x, char buf[PY_REPR_SIZE]) {
    if (isnan(x)) {
        strcpy(buf, "nan");
        return buf;
    }
    if (isinf(x)) {
        strcpy(buf, x > 0 ? "inf" : "-inf");
        return buf;
    }
    /* The fewest significant digits that read back as x. */
    char e[PY_REPR_SIZE];
    int digits = 1;
    for (; digits < 17; digits++) {
        snprintf(e, sizeof e, "%.*e", digits - 1, x);
        if (strtod(e, NULL) == x)
            break;
    }
    snprintf(e, sizeof e, "%.*e", digits - 1, x);
    /* e is [-]d[.ddd]e[+-]XX: take the digits and the exponent apart. */
    char mantissa[24];
    int n = 0, negative = 0;
    const char *p = e;
    if (*p == '-') {
        negative = 1;
        p++;
    }
    for (; *p && *p != 'e'; p++)
        if (*p != '.')
            mantissa[n++] = *p;
    mantissa[n] = '\0';
    int exponent = atoi(p + 1);
    char *out = buf;
    if (negative)
        *out++ = '-';
    if (exponent < -4 || exponent >= 16) {
        /* d.ddde+XX, with at least two exponent digits, as Python writes it */
        *out++ = mantissa[0];
        if (n > 1) {
            *out++ = '.';
            memcpy(out, mantissa + 1, (size_t)(n - 1));
            out += n - 1;
        }
        snprintf(out, PY_REPR_SIZE - (size_t)(out - buf), "e%c%02d", exponent < 0 ? '-' : '+',
                 exponent < 0 ? -exponent : exponent);
    } else if (exponent < 0) {
        /* 0.000ddd */
        *out++ = '0';
        *out++ = '.';
        for (int i = 0; i < -exponent - 1; i++)
            *out++ = '0';
        memcpy(out, mantissa, (size_t)n);
        out[n] = '\0';
    } else {
        /* ddd.ddd, or ddd.0 when integral */
        int whole = exponent + 1;
        for (int i = 0; i < whole; i++)
            *out++ = i < n ? mantissa[i] : '0';
        *out++ = '.';
        if (n > whole) {
            memcpy(out, mantissa + whole, (size_t)(n - whole));
            out += n - whole;
        } else {
            *out++ = '0';
        }
        *out = '\0';
    }
    return buf;
}
