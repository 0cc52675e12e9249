/* cam_cosim_fmus.models.pid in C: joint PID with a filtered derivative and anti-windup. */
#ifndef CAM_MODELS_PID_H
#define CAM_MODELS_PID_H

#include "pymath.h"

/* (kp, ki*h, kd, tf/(tf+h), 1/(tf+h), tau_max, kff, use_dq) */
typedef struct {
    double kp, ki_h, kd, a, b, tau_max, kff;
    int use_dq;
} PidCoefficients;

/* () before the first sample (started = 0), else (I, q_prev, w). */
typedef struct {
    int started;
    double integral, q_prev, w;
} PidState;

int pid_coefficients(double kp, double ki, double kd, double tf, double tau_max, double kff,
                     double use_dq, double h, PidCoefficients *out,
                     char error[CAM_ERROR_SIZE]);
double pid_step(const PidCoefficients *c, PidState *state, double q_ref, double dq_ref,
                double ddq_ref, double q, double dq);

#endif
