/* See joint_controller.h. */
#include <math.h>

#include "joint_controller.h"

/* Compiled into every native FMU; only a joint controller has coefficient parameters. */
#ifdef JC_N_PARAMETERS

#if JC_N_PARAMETERS > JC_MAX_PARAMETERS
#error "coefficient_parameters longer than JC_MAX_PARAMETERS"
#endif

fmi2Status joint_controller_coefficients(CamInstance *c, JointControllerKey *key, double h,
                                         int has_time, double t, CoefficientFunction make,
                                         void *coefficients) {
    double parameters[JC_N_PARAMETERS];
    const size_t n = JC_N_PARAMETERS;
    JC_PARAMETERS(c, parameters);
    int same = key->valid;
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
        for (size_t i = 0; i < n; i++)
            key->parameters[i] = parameters[i];
    }
    return fmi2OK;
}

fmi2Status joint_controller_state_restored(CamInstance *c, JointControllerKey *key,
                                          int started, const double *values, size_t n) {
    if (started != 0 && started != 1)
        return cam_fail(c, "restored state: _state is neither () nor %zu numbers", n);
    if (started) {
        fmi2Status status = cam_check_finite(c, "_state", values, n);
        if (status != fmi2OK) return status;
    }
    key->valid = 0;
    return fmi2OK;
}

fmi2Status joint_controller_exit_initialization(CamInstance *c, JointControllerKey *key,
                                                CoefficientFunction make,
                                                void *coefficients) {
    fmi2Status status = cam_check_range(c);
    if (status != fmi2OK) return status;
    return joint_controller_coefficients(c, key, MODEL_DEFAULT_STEP, 0, 0.0, make,
                                         coefficients);
}

#endif
