/* Native twin of fmus/pid.py (CamPid): joint PID, math in models/pid.c. */
#include "cam_fmu.h"
#include "joint_controller.h"
#include "pid.h"

typedef struct {
    JointControllerKey key;     /* JointControllerFmu._key */
    PidCoefficients coeffs;     /* JointControllerFmu._coeffs */
    PidState state;             /* JointControllerFmu._state */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* make_coefficients(*coefficient_parameters, h) */
static int make_coefficients(const double *p, double h, void *out,
                             char error[CAM_ERROR_SIZE]) {
    return pid_coefficients(p[0], p[1], p[2], p[3], p[4], p[5], p[6], h, out, error);
}

void model_init(CamInstance *c) { (void)c; }

void model_setup_experiment(CamInstance *c, double start_time) { (void)c; (void)start_time; }

fmi2Status model_exit_initialization(CamInstance *c) {
    return joint_controller_exit_initialization(c, &S->key, make_coefficients, &S->coeffs);
}

fmi2Status model_do_step(CamInstance *c, double current_time, double step_size) {
    fmi2Status status = joint_controller_coefficients(c, &S->key, step_size, 1, current_time,
                                                      make_coefficients, &S->coeffs);
    if (status != fmi2OK) return status;
    c->v.tau = pid_step(&S->coeffs, &S->state, c->v.q_ref, c->v.dq_ref, c->v.ddq_ref,
                        c->v.q, c->v.dq);
    return fmi2OK;
}

fmi2Status model_state_restored(CamInstance *c) {
    const double values[3] = {S->state.integral, S->state.q_prev, S->state.w};
    return joint_controller_state_restored(c, &S->key, S->state.started, values, 3);
}
