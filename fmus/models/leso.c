/* cam_cosim_fmus.models.leso in C, function by function (see leso.h and the Python module). */
#include <math.h>
#include <stdio.h>

#include "leso.h"

void leso_continuous_gains(double wo, double gains[3]) {
    gains[0] = 3.0 * wo;
    gains[1] = 3.0 * wo * wo;
    gains[2] = wo * wo * wo;
}

/* As in Python, h so small that h*h underflows to 0 gives a division by zero (Python raises
 * ZeroDivisionError there; C returns an infinite l3). */
int leso_zoh_coefficients(double wo, double b0, double h, LesoCoefficients *out,
                          char error[CAM_ERROR_SIZE]) {
    char r[PY_REPR_SIZE];
    if (!(wo > 0.0 && isfinite(wo))) {
        snprintf(error, CAM_ERROR_SIZE,
                 "LESO bandwidth wo must be positive and finite, got %s", py_repr(wo, r));
        return -1;
    }
    if (!(h > 0.0 && isfinite(h))) {
        snprintf(error, CAM_ERROR_SIZE,
                 "LESO sample time h must be positive and finite, got %s", py_repr(h, r));
        return -1;
    }
    if (!isfinite(b0)) {
        snprintf(error, CAM_ERROR_SIZE, "LESO input gain b0 must be finite, got %s",
                 py_repr(b0, r));
        return -1;
    }
    double beta = exp(-wo * h);
    double one_m = 1.0 - beta;
    double l1 = 1.0 - beta * beta * beta;
    double l2 = 1.5 * one_m * one_m * (1.0 + beta) / h;
    double l3 = one_m * one_m * one_m / (h * h);
    double half_h2 = 0.5 * h * h;
    out->h = h;
    out->half_h2 = half_h2;
    out->g1 = b0 * half_h2;
    out->g2 = b0 * h;
    out->l1 = l1;
    out->l2 = l2;
    out->l3 = l3;
    return 0;
}

LesoVector leso_initial(double q0) {
    LesoVector z = {q0, 0.0, 0.0};
    return z;
}

LesoVector leso_correct(const LesoCoefficients *c, LesoVector zbar, double y) {
    double innovation = y - zbar.z1;
    LesoVector z = {zbar.z1 + c->l1 * innovation, zbar.z2 + c->l2 * innovation,
                    zbar.z3 + c->l3 * innovation};
    return z;
}

LesoVector leso_predict(const LesoCoefficients *c, LesoVector z, double u) {
    double h = c->h, half_h2 = c->half_h2, g1 = c->g1, g2 = c->g2;
    LesoVector zbar = {z.z1 + h * z.z2 + half_h2 * z.z3 + g1 * u, z.z2 + h * z.z3 + g2 * u,
                       z.z3};
    return zbar;
}

int leso_zoh_error_matrix(double wo, double h, double m[3][3], char error[CAM_ERROR_SIZE]) {
    LesoCoefficients c;
    if (leso_zoh_coefficients(wo, 0.0, h, &c, error) != 0)
        return -1;
    double half_h2 = c.half_h2, l1 = c.l1, l2 = c.l2, l3 = c.l3;
    /* first row of Phi; C Phi = row0 because C = (1, 0, 0) */
    const double row0[3] = {1.0, h, half_h2};
    const double phi1[3] = {0.0, 1.0, h};
    const double phi2[3] = {0.0, 0.0, 1.0};
    for (int j = 0; j < 3; j++) {
        m[0][j] = (1.0 - l1) * row0[j];
        m[1][j] = phi1[j] - l2 * row0[j];
        m[2][j] = phi2[j] - l3 * row0[j];
    }
    return 0;
}

LesoVector leso_euler_step(double wo, double b0, double h, LesoVector z, double y, double u) {
    double l[3];
    leso_continuous_gains(wo, l);
    double l1 = l[0], l2 = l[1], l3 = l[2];
    double innovation = y - z.z1;
    LesoVector out = {z.z1 + h * (z.z2 + l1 * innovation),
                      z.z2 + h * (z.z3 + b0 * u + l2 * innovation),
                      z.z3 + h * l3 * innovation};
    return out;
}

void leso_euler_error_matrix(double wo, double h, double m[3][3]) {
    double l[3];
    leso_continuous_gains(wo, l);
    double l1 = l[0], l2 = l[1], l3 = l[2];
    m[0][0] = 1.0 - h * l1;
    m[0][1] = h;
    m[0][2] = 0.0;
    m[1][0] = -h * l2;
    m[1][1] = 1.0;
    m[1][2] = h;
    m[2][0] = -h * l3;
    m[2][1] = 0.0;
    m[2][2] = 1.0;
}
