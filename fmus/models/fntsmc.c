/* cam_cosim_fmus.models.fntsmc in C, function by function (see fntsmc.h and the Python module). */
#include <math.h>
#include <stdio.h>

#include "fntsmc.h"

double sig(double x, double a) {
    return copysign(py_pow(fabs(x), a), x);
}

double sig_tanh(double x, double a) {
    return py_pow(fabs(x), a) * tanh(x);
}

double fntsmc_surface(double e, double de, double beta, double gamma, int use_tanh) {
    return e + beta * (use_tanh ? sig_tanh(de, gamma) : sig(de, gamma));
}

double fntsmc_law(double e, double de, double ddq_ref, double f_hat, double mbar, double beta,
                  double gamma, double k1, double k2, double p, int literal_eq22,
                  int use_tanh, double *s_out) {
    double (*sg)(double, double) = use_tanh ? sig_tanh : sig;
    double s = e + beta * sg(de, gamma);
    double bg = beta * gamma;
    double c_eq = literal_eq22 ? bg : 1.0 / bg;
    double u = mbar * (ddq_ref - f_hat + c_eq * sg(de, 2.0 - gamma)) + k1 * s + k2 * sg(s, p);
    *s_out = s;
    return u;
}

double fntsmc_reaching_budget(double s0, double k1, double k2, double p) {
    double w0 = py_pow(fabs(s0), 1.0 - p);
    if (k1 == 0.0)
        return w0 / ((1.0 - p) * k2);
    return log1p(k1 * w0 / k2) / ((1.0 - p) * k1);
}

int fntsmc_coefficients(double mbar, double wo, double beta, double gamma, double k1,
                        double k2, double p, double tau_max, double literal_eq22,
                        double use_tanh, double use_dq, double h, FntsmcCoefficients *out,
                        char error[CAM_ERROR_SIZE]) {
    char r[PY_REPR_SIZE];
    {
        const char *names[] = {"mbar", "beta"};
        const double values[] = {mbar, beta};
        for (int i = 0; i < 2; i++) {
            if (!(values[i] > 0.0 && isfinite(values[i]))) {
                snprintf(error, CAM_ERROR_SIZE,
                         "FNTSMC %s must be positive and finite, got %s", names[i],
                         py_repr(values[i], r));
                return -1;
            }
        }
    }
    {
        const char *names[] = {"k1", "k2", "tau_max"};
        const double values[] = {k1, k2, tau_max};
        for (int i = 0; i < 3; i++) {
            if (!(values[i] >= 0.0 && isfinite(values[i]))) {
                snprintf(error, CAM_ERROR_SIZE, "FNTSMC %s must be >= 0 and finite, got %s",
                         names[i], py_repr(values[i], r));
                return -1;
            }
        }
    }
    if (!(1.0 <= gamma && gamma < 2.0)) {
        /* gamma >= 2 would make sig(de)**(2-gamma) a discontinuous sign (or singular). */
        snprintf(error, CAM_ERROR_SIZE, "FNTSMC gamma must satisfy 1 <= gamma < 2, got %s",
                 py_repr(gamma, r));
        return -1;
    }
    if (!(0.0 < p && p <= 1.0)) {
        snprintf(error, CAM_ERROR_SIZE, "FNTSMC p must satisfy 0 < p <= 1, got %s",
                 py_repr(p, r));
        return -1;
    }
    {
        /* Python ints: repr is the integer's digits. */
        const char *names[] = {"literal_eq22", "sig_tanh", "use_dq"};
        const double values[] = {literal_eq22, use_tanh, use_dq};
        for (int i = 0; i < 3; i++) {
            if (values[i] != 0.0 && values[i] != 1.0) {
                snprintf(error, CAM_ERROR_SIZE, "FNTSMC %s must be 0 or 1, got %.0f",
                         names[i], values[i]);
                return -1;
            }
        }
    }
    double bg = beta * gamma;
    double c_eq = literal_eq22 != 0.0 ? bg : 1.0 / bg;
    if (leso_zoh_coefficients(wo, 1.0 / mbar, h, &out->leso, error) != 0)
        return -1;
    out->mbar = mbar;
    out->beta = beta;
    out->gamma = gamma;
    out->gamma_eq = 2.0 - gamma;
    out->k1 = k1;
    out->k2 = k2;
    out->p = p;
    out->c_eq = c_eq;
    out->tau_max = tau_max;
    out->use_tanh = (int)use_tanh;
    out->use_dq = (int)use_dq;
    return 0;
}

double fntsmc_step(const FntsmcCoefficients *c, LesoState *state, double q_ref, double dq_ref,
                   double ddq_ref, double q, double dq, LesoVector *z, double *s_out) {
    double h = c->leso.h, half_h2 = c->leso.half_h2, g1 = c->leso.g1, g2 = c->leso.g2;
    double l1 = c->leso.l1, l2 = c->leso.l2, l3 = c->leso.l3;
    double mbar = c->mbar, beta = c->beta, gamma = c->gamma, gamma_eq = c->gamma_eq;
    double k1 = c->k1, k2 = c->k2, p = c->p, c_eq = c->c_eq, tau_max = c->tau_max;
    LesoVector zb = state->started ? state->zbar : leso_initial(q);
    double innovation = q - zb.z1;
    double z1 = zb.z1 + l1 * innovation;
    double z2 = zb.z2 + l2 * innovation;
    double z3 = zb.z3 + l3 * innovation;
    double e = q_ref - q;
    double de = dq_ref - (c->use_dq ? dq : z2);
    double s, u;
    if (c->use_tanh) {
        s = e + beta * py_pow(fabs(de), gamma) * tanh(de);
        u = (mbar * (ddq_ref - z3 + c_eq * py_pow(fabs(de), gamma_eq) * tanh(de))
             + k1 * s + k2 * py_pow(fabs(s), p) * tanh(s));
    } else {
        /* Inlined sig(), as in Python. */
        s = e + beta * copysign(py_pow(fabs(de), gamma), de);
        u = (mbar * (ddq_ref - z3 + c_eq * copysign(py_pow(fabs(de), gamma_eq), de))
             + k1 * s + k2 * copysign(py_pow(fabs(s), p), s));
    }
    if (u > tau_max)
        u = tau_max;
    else if (u < -tau_max)
        u = -tau_max;
    state->started = 1;
    state->zbar.z1 = z1 + h * z2 + half_h2 * z3 + g1 * u;
    state->zbar.z2 = z2 + h * z3 + g2 * u;
    state->zbar.z3 = z3;
    z->z1 = z1;
    z->z2 = z2;
    z->z3 = z3;
    *s_out = s;
    return u;
}
