/* cam_cosim_fmus.models.leso in C: third-order linear extended state observer of one joint,
 * discretised exactly (zero-order-hold current observer), and its forward-Euler foil.
 *
 * Joint model ddq = b0*u + f, y = q: q joint angle (rad), u applied torque (N.m), b0 input
 * gain (rad/(N.m.s2)), f total disturbance (rad/s2). The observer state z = (z1, z2, z3)
 * estimates (q, dq, f) in (rad, rad/s, rad/s2).
 *
 * Not mirrored: leso_disturbance_transfer (a complex frequency response for analysis; no
 * FMU calls it, and CPython's complex ** and / are not C99's complex arithmetic).
 */
#ifndef CAM_MODELS_LESO_H
#define CAM_MODELS_LESO_H

#include "pymath.h"

/* The tuple of leso_zoh_coefficients: (h, h**2/2, b0*h**2/2, b0*h, l1, l2, l3), i.e. the
 * entries of Phi (s, s2) and Gamma (rad/(N.m.s), rad/(N.m)) then the current-estimator gain
 * Lc (1, 1/s, 1/s2). */
typedef struct {
    double h, half_h2, g1, g2, l1, l2, l3;
} LesoCoefficients;

/* An observer vector (z1, z2, z3) in (rad, rad/s, rad/s2). */
typedef struct {
    double z1, z2, z3;
} LesoVector;

/* The controllers' observer state: () before the first sample (started = 0), else the
 * prediction zbar for the next sample. */
typedef struct {
    int started;
    LesoVector zbar;
} LesoState;

/* (3*wo, 3*wo**2, wo**3) in (1/s, 1/s2, 1/s3) for the bandwidth wo (rad/s). */
void leso_continuous_gains(double wo, double gains[3]);
/* Coefficients of the ZOH current observer; nonzero return with the message where the
 * Python function raises ValueError (wo or h not positive and finite, b0 not finite). */
int leso_zoh_coefficients(double wo, double b0, double h, LesoCoefficients *out,
                          char error[CAM_ERROR_SIZE]);
/* zbar_0 = (q0, 0, 0) from the first measured angle q0 (rad). */
LesoVector leso_initial(double q0);
/* z_k = zbar_k + Lc*(y - zbar1_k), y the measured angle (rad). */
LesoVector leso_correct(const LesoCoefficients *c, LesoVector zbar, double y);
/* zbar_{k+1} = Phi z_k + Gamma u, u the (saturated) torque over the sample (N.m). */
LesoVector leso_predict(const LesoCoefficients *c, LesoVector z, double u);
/* (I - Lc C) Phi, row by row into m; nonzero return as leso_zoh_coefficients. */
int leso_zoh_error_matrix(double wo, double h, double m[3][3], char error[CAM_ERROR_SIZE]);
/* One forward-Euler step (h in s) of the continuous LESO (comparison only). */
LesoVector leso_euler_step(double wo, double b0, double h, LesoVector z, double y, double u);
/* I + h (A - L C) of the forward-Euler LESO, row by row into m. */
void leso_euler_error_matrix(double wo, double h, double m[3][3]);

#endif
