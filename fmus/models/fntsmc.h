/* cam_cosim_fmus.models.fntsmc in C: fast nonsingular terminal sliding-mode control of one joint
 * with the ZOH current-observer LESO of leso.h (b0 = 1/mbar), paper eq. (18)-(26).
 *
 * e = q_ref - q (rad), de = dq_ref - rate (rad/s), rate = z2 (use_dq = 0) or dq (use_dq = 1);
 * s = e + beta*sig(de)**gamma (rad);
 * u = mbar*(ddq_ref - z3 + c_eq*sig(de)**(2 - gamma)) + k1*s + k2*sig(s)**p (N.m), clamped
 * to [-tau_max, tau_max]; c_eq = 1/(beta*gamma) (literal_eq22 = 0) or beta*gamma (1, the
 * paper's eq. (22) as printed); sig(x)**a = |x|**a*sign(x) (sig_tanh = 0) or |x|**a*tanh(x)
 * (sig_tanh = 1, the paper's printed form).
 */
#ifndef CAM_MODELS_FNTSMC_H
#define CAM_MODELS_FNTSMC_H

#include "leso.h"

/* The seven LESO coefficients followed by
 * (mbar, beta, gamma, 2-gamma, k1, k2, p, c_eq, tau_max, use_tanh, use_dq). */
typedef struct {
    LesoCoefficients leso;
    double mbar, beta, gamma, gamma_eq, k1, k2, p, c_eq, tau_max;
    int use_tanh, use_dq;
} FntsmcCoefficients;

/* |x|**a with the sign of x (0 at 0). */
double sig(double x, double a);
/* |x|**a * tanh(x). */
double sig_tanh(double x, double a);
/* s = e + beta*sig(de)**gamma (rad), e (rad), de (rad/s). */
double fntsmc_surface(double e, double de, double beta, double gamma, int use_tanh);
/* Unsaturated torque (N.m); the sliding variable (rad) into *s. */
double fntsmc_law(double e, double de, double ddq_ref, double f_hat, double mbar, double beta,
                  double gamma, double k1, double k2, double p, int literal_eq22,
                  int use_tanh, double *s);
/* theta* (rad/(N.m)) of the reaching phase from s0 (rad); k2 > 0 and p < 1 (where Python
 * would raise ZeroDivisionError, C returns an infinity or a NaN). */
double fntsmc_reaching_budget(double s0, double k1, double k2, double p);
/* Nonzero return with the message where the Python function raises ValueError; the integer
 * switches are passed as doubles (the coefficient parameters of the cache key). */
int fntsmc_coefficients(double mbar, double wo, double beta, double gamma, double k1,
                        double k2, double p, double tau_max, double literal_eq22,
                        double use_tanh, double use_dq, double h, FntsmcCoefficients *out,
                        char error[CAM_ERROR_SIZE]);
/* One sample: returns the saturated torque (N.m), replaces *state by the LESO prediction
 * for the next sample, writes the current estimate (q_hat, dq_hat, x3_hat) into *z and the
 * sliding variable (rad) into *s. */
double fntsmc_step(const FntsmcCoefficients *c, LesoState *state, double q_ref, double dq_ref,
                   double ddq_ref, double q, double dq, LesoVector *z, double *s);

#endif
