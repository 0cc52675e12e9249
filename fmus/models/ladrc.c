/* cam_cosim_fmus.models.ladrc in C, function by function (see ladrc.h and the Python module). */
#include <math.h>
#include <stdio.h>

#include "ladrc.h"

int ladrc_coefficients(double b0, double wc, double wo, double tau_max, double h,
                       LadrcCoefficients *out, char error[CAM_ERROR_SIZE]) {
    const char *names[] = {"b0", "wc"};
    const double values[] = {b0, wc};
    char r[PY_REPR_SIZE];
    for (int i = 0; i < 2; i++) {
        if (!(values[i] > 0.0 && isfinite(values[i]))) {
            snprintf(error, CAM_ERROR_SIZE, "LADRC %s must be positive and finite, got %s",
                     names[i], py_repr(values[i], r));
            return -1;
        }
    }
    if (!(tau_max >= 0.0 && isfinite(tau_max))) {
        snprintf(error, CAM_ERROR_SIZE, "LADRC tau_max must be >= 0 and finite, got %s",
                 py_repr(tau_max, r));
        return -1;
    }
    if (leso_zoh_coefficients(wo, b0, h, &out->leso, error) != 0)
        return -1;
    out->kp = wc * wc;
    out->kd = 2.0 * wc;
    out->inv_b0 = 1.0 / b0;
    out->tau_max = tau_max;
    return 0;
}

double ladrc_step(const LadrcCoefficients *c, LesoState *state, double q_ref, double dq_ref,
                  double ddq_ref, double q, LesoVector *z) {
    double h = c->leso.h, half_h2 = c->leso.half_h2, g1 = c->leso.g1, g2 = c->leso.g2;
    double l1 = c->leso.l1, l2 = c->leso.l2, l3 = c->leso.l3;
    double kp = c->kp, kd = c->kd, inv_b0 = c->inv_b0, tau_max = c->tau_max;
    LesoVector zb = state->started ? state->zbar : leso_initial(q);
    /* Correction with the current measurement (inlined leso_correct, as in Python). */
    double innovation = q - zb.z1;
    double z1 = zb.z1 + l1 * innovation;
    double z2 = zb.z2 + l2 * innovation;
    double z3 = zb.z3 + l3 * innovation;
    double u = (kp * (q_ref - z1) + kd * (dq_ref - z2) + ddq_ref - z3) * inv_b0;
    if (u > tau_max)
        u = tau_max;
    else if (u < -tau_max)
        u = -tau_max;
    /* Prediction with the saturated torque (inlined leso_predict). */
    state->started = 1;
    state->zbar.z1 = z1 + h * z2 + half_h2 * z3 + g1 * u;
    state->zbar.z2 = z2 + h * z3 + g2 * u;
    state->zbar.z3 = z3;
    z->z1 = z1;
    z->z2 = z2;
    z->z3 = z3;
    return u;
}
