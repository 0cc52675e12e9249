/* The C side of fmu_base.JointControllerFmu: the coefficient cache of the joint controllers.
 *
 * A controller's coefficients are a pure function of some of its parameters and the sample
 * time h (pid_coefficients, ladrc_coefficients, fntsmc_coefficients). As in Python, they are
 * recomputed only when one of those parameters changes or h moves by more than
 * STEP_RTOL relative to the step they were computed for (a master on an integer-nanosecond
 * grid passes steps an ulp apart).
 */
#ifndef CAM_JOINT_CONTROLLER_H
#define CAM_JOINT_CONTROLLER_H

#include "cam_fmu.h"
#include "pymath.h"

#define JC_MAX_PARAMETERS 16

/* The cache key: the step and the parameters the coefficients were computed from. */
typedef struct {
    int valid;
    double h;
    double parameters[JC_MAX_PARAMETERS];
} JointControllerKey;

/* Fills coefficients from parameters[0..n) and h, or an error message (then nonzero). */
typedef int (*CoefficientFunction)(const double *parameters, double h, void *coefficients,
                                   char error[CAM_ERROR_SIZE]);

/* JointControllerFmu.coefficients(h, t) of the controller being built: its
 * coefficient_parameters (JC_PARAMETERS, generated from the adapter) and h;
 * has_time = 0 is "at initialization". */
fmi2Status joint_controller_coefficients(CamInstance *c, JointControllerKey *key, double h,
                                         int has_time, double t, CoefficientFunction make,
                                         void *coefficients);

/* JointControllerFmu.on_state_restored: the observer state is () (started = 0) or n finite
 * numbers (values), and the coefficients are computed again at the next step (the key is
 * invalidated: a state never brings its own). */
fmi2Status joint_controller_state_restored(CamInstance *c, JointControllerKey *key,
                                          int started, const double *values, size_t n);

/* JointControllerFmu.exit_initialization_mode: the range check, then the coefficients at
 * the default step (the gains are validated now rather than at the first step). */
fmi2Status joint_controller_exit_initialization(CamInstance *c, JointControllerKey *key,
                                                CoefficientFunction make,
                                                void *coefficients);

#endif
