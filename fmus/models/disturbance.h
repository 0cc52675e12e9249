/* cam_cosim_fmus.models.disturbance in C: zero, cosine and seeded Gaussian joint torques.
 *
 * The torque is in N.m, with the sign of the plant's tau_ext input. Mode 0 zero, 1
 * amplitude*cos(omega*t + phase) + offset, 2 offset + sigma*n_k with n_k ~ N(0, 1); zero
 * before t_on in every mode. Noise sample k is a pure function of (seed, k): SplitMix64's
 * finaliser over a Weyl sequence, then Box-Muller. Python's integers are taken modulo 2**64
 * there (the & _MASK64 masks); here that is uint64_t's own wrap-around.
 */
#ifndef CAM_MODELS_DISTURBANCE_H
#define CAM_MODELS_DISTURBANCE_H

#include <stdint.h>

#include "pymath.h"

/* uniform_sample: a multiple of 2**-53 in [0, 1), a function of (seed mod 2**64, index). */
double uniform_sample(int64_t seed, int64_t index);
/* gaussian_sample: N(0, 1) from uniforms 2*index and 2*index + 1 (Box-Muller). */
double gaussian_sample(int64_t seed, int64_t index);
/* check_interval: 0, or nonzero with the message unless 0 <= k <= MAX_INTERVAL. */
int disturbance_check_interval(int64_t k, char error[CAM_ERROR_SIZE]);
/* disturbance_torque: the torque (N.m) held over communication interval k, which starts at
 * t (s). Returns nonzero (message in error) on an unknown mode, where Python raises. */
int disturbance_torque(double t, int64_t k, long mode, double amplitude, double omega,
                       double phase, double offset, double sigma, int64_t seed, double clip,
                       double t_on, double *tau, char error[CAM_ERROR_SIZE]);

#endif
