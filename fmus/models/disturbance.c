/* cam_cosim_fmus.models.disturbance in C, function by function, in the same operation order
 * (see disturbance.h and the Python module). Python's "(expr) & _MASK64" is uint64_t
 * arithmetic, which wraps modulo 2**64 by itself; the mask is applied anyway where Python
 * applies it, so that a reader sees the same expression. */
#include <math.h>
#include <stdio.h>

#include "cam_constants.h"
#include "disturbance.h"

/* _mix64: SplitMix64 output function, a bijective avalanche mix of a 64-bit integer. */
static uint64_t mix64(uint64_t z) {
    z = ((z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9)) & PY_disturbance_MASK64;
    z = ((z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB)) & PY_disturbance_MASK64;
    return z ^ (z >> 31);
}

double uniform_sample(int64_t seed, int64_t index) {
    /* seed & _MASK64: two's complement, as Python's & gives for a negative seed */
    uint64_t key = mix64((((uint64_t)seed & PY_disturbance_MASK64) + PY_disturbance_GOLDEN)
                         & PY_disturbance_MASK64);  /* decorrelate neighbouring seeds */
    return (double)(mix64((key + ((uint64_t)index + 1u) * PY_disturbance_GOLDEN)
                          & PY_disturbance_MASK64) >> 11)
           * PY_disturbance_INV_2_53;
}

double gaussian_sample(int64_t seed, int64_t index) {
    /* 2*index and 2*index + 1 in uint64_t: uniform_sample only sees them modulo 2**64 */
    double u1 = 1.0 - uniform_sample(seed, (int64_t)(2u * (uint64_t)index));  /* in (0, 1] */
    double u2 = uniform_sample(seed, (int64_t)(2u * (uint64_t)index + 1u));
    return sqrt(-2.0 * log(u1)) * cos(PY_disturbance_TWO_PI * u2);
}

int disturbance_check_interval(int64_t k, char error[CAM_ERROR_SIZE]) {
    if (k < 0 || (uint64_t)k > PY_disturbance_MAX_INTERVAL) {
        snprintf(error, CAM_ERROR_SIZE, "interval index %lld is outside [0, %llu]",
                 (long long)k, (unsigned long long)PY_disturbance_MAX_INTERVAL);
        return -1;
    }
    return 0;
}

int disturbance_torque(double t, int64_t k, long mode, double amplitude, double omega,
                       double phase, double offset, double sigma, int64_t seed, double clip,
                       double t_on, double *tau, char error[CAM_ERROR_SIZE]) {
    if (disturbance_check_interval(k, error) != 0)
        return -1;
    if (mode < 0 || mode > 2) {  /* mode not in MODES = {0, 1, 2} */
        snprintf(error, CAM_ERROR_SIZE,
                 "disturbance mode must be one of [0, 1, 2], got %ld", mode);
        return -1;
    }
    if (mode == 0 || t < t_on - PY_disturbance_TIME_TOLERANCE) {
        *tau = 0.0;
        return 0;
    }
    if (mode == 1) {
        *tau = amplitude * cos(omega * t + phase) + offset;
        return 0;
    }
    double noise = sigma * gaussian_sample(seed, k);
    if (clip > 0.0)
        noise = py_min(clip, py_max(-clip, noise));
    *tau = offset + noise;
    return 0;
}
