/* cam_cosim_fmus.models.pid in C, function by function (see pid.h and the Python module). */
#include <math.h>
#include <stdio.h>

#include "pid.h"

int pid_coefficients(double kp, double ki, double kd, double tf, double tau_max, double kff,
                     double use_dq, double h, PidCoefficients *out,
                     char error[CAM_ERROR_SIZE]) {
    const char *names[] = {"kp", "ki", "kd", "tf", "tau_max"};
    const double values[] = {kp, ki, kd, tf, tau_max};
    char r[PY_REPR_SIZE];
    for (int i = 0; i < 5; i++) {
        if (!(values[i] >= 0.0 && isfinite(values[i]))) {
            snprintf(error, CAM_ERROR_SIZE, "PID %s must be >= 0 and finite, got %s",
                     names[i], py_repr(values[i], r));
            return -1;
        }
    }
    if (!isfinite(kff)) {
        snprintf(error, CAM_ERROR_SIZE, "PID kff must be finite, got %s", py_repr(kff, r));
        return -1;
    }
    if (!(h > 0.0 && isfinite(h))) {
        snprintf(error, CAM_ERROR_SIZE,
                 "PID sample time h must be positive and finite, got %s", py_repr(h, r));
        return -1;
    }
    if (use_dq != 0.0 && use_dq != 1.0) {
        snprintf(error, CAM_ERROR_SIZE, "PID use_dq must be 0 or 1, got %.0f", use_dq);
        return -1;
    }
    out->kp = kp;
    out->ki_h = ki * h;
    out->kd = kd;
    out->a = tf / (tf + h);
    out->b = 1.0 / (tf + h);
    out->tau_max = tau_max;
    out->kff = kff;
    out->use_dq = (int)use_dq;
    return 0;
}

double pid_step(const PidCoefficients *c, PidState *state, double q_ref, double dq_ref,
                double ddq_ref, double q, double dq) {
    double integral, w, tau;
    if (state->started) {
        integral = state->integral;
        w = c->a * state->w + c->b * (q - state->q_prev);
    } else {
        integral = 0.0;
        w = 0.0;
    }
    double e = q_ref - q;
    double u = c->kp * e + integral + c->kd * (dq_ref - (c->use_dq ? dq : w)) + c->kff * ddq_ref;
    if (u > c->tau_max)
        tau = c->tau_max;
    else if (u < -c->tau_max)
        tau = -c->tau_max;
    else
        tau = u;
    if (tau == u || e * u <= 0.0)
        integral += c->ki_h * e;
    state->started = 1;
    state->integral = integral;
    state->q_prev = q;
    state->w = w;
    return tau;
}
