/* cam_cosim_fmus.models.ladrc in C: discrete LADRC of one joint (Gao's bandwidth
 * parameterisation) on the ZOH current-observer LESO of leso.h.
 *
 * Model ddq = b0*u + f; e = q_ref - q; kp = wc**2 (1/s2), kd = 2*wc (1/s);
 * u = (kp*(q_ref - z1) + kd*(dq_ref - z2) + ddq_ref - z3)/b0, clamped to [-tau_max, tau_max]
 * (N.m); the LESO is predicted with the clamped torque.
 */
#ifndef CAM_MODELS_LADRC_H
#define CAM_MODELS_LADRC_H

#include "leso.h"

/* The seven LESO coefficients followed by (kp, kd, 1/b0, tau_max). */
typedef struct {
    LesoCoefficients leso;
    double kp, kd, inv_b0, tau_max;
} LadrcCoefficients;

/* b0 (rad/(N.m.s2)) > 0, wc (rad/s) > 0, wo (rad/s) > 0, tau_max (N.m) >= 0, h (s) > 0;
 * nonzero return with the message where the Python function raises ValueError. */
int ladrc_coefficients(double b0, double wc, double wo, double tau_max, double h,
                       LadrcCoefficients *out, char error[CAM_ERROR_SIZE]);
/* One sample: returns the saturated torque (N.m), replaces *state by the prediction for the
 * next sample and writes the current estimate (q_hat, dq_hat, f_hat) into *z. */
double ladrc_step(const LadrcCoefficients *c, LesoState *state, double q_ref, double dq_ref,
                  double ddq_ref, double q, LesoVector *z);

#endif
