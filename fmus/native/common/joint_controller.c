/* See joint_controller.h. */
#include <math.h>

#include "joint_controller.h"

fmi2Status joint_controller_coefficients(CamInstance *c, JointControllerKey *key,
                                         const double *parameters, size_t n, double h,
                                         int has_time, double t, CoefficientFunction make,
                                         void *coefficients) {
    int same = key->valid && key->n == n;
    for (size_t i = 0; same && i < n; i++)
        same = !(parameters[i] != key->parameters[i]);
    if (!same || fabs(h - key->h) > PY_fmu_base_STEP_RTOL * key->h) {
        char error[CAM_ERROR_SIZE];
        if (make(parameters, h, coefficients, error) != 0) {
            if (has_time)
                return cam_fail(c, "t = %.9g s: %s", t, error);
            return cam_fail(c, "at initialization: %s", error);
        }
        key->valid = 1;
        key->h = h;
        key->n = n;
        for (size_t i = 0; i < n; i++)
            key->parameters[i] = parameters[i];
    }
    return fmi2OK;
}
