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

/* CamPid.coefficient_parameters, in order */
#define N_COEFFICIENT_PARAMETERS 7
static void coefficient_parameters(CamInstance *c, double p[N_COEFFICIENT_PARAMETERS]) {
    p[0] = c->v.kp;
    p[1] = c->v.ki;
    p[2] = c->v.kd;
    p[3] = c->v.tf;
    p[4] = c->v.tau_max;
    p[5] = c->v.kff;
    p[6] = c->v.use_dq;
}

static int make_coefficients(const double *p, double h, void *out,
                             char error[CAM_ERROR_SIZE]) {
    return pid_coefficients(p[0], p[1], p[2], p[3], p[4], p[5], p[6], h, out, error);
}

static fmi2Status coefficients(CamInstance *c, double h, int has_time, double t) {
    double p[N_COEFFICIENT_PARAMETERS];
    coefficient_parameters(c, p);
    return joint_controller_coefficients(c, &S->key, p, N_COEFFICIENT_PARAMETERS, h,
                                         has_time, t, make_coefficients, &S->coeffs);
}

void model_init(CamInstance *c) { (void)c; }

void model_setup_experiment(CamInstance *c, double start_time) { (void)c; (void)start_time; }

fmi2Status model_exit_initialization(CamInstance *c) {
    fmi2Status status = cam_check_range(c);
    if (status != fmi2OK) return status;
    return coefficients(c, MODEL_DEFAULT_STEP, 0, 0.0);
}

fmi2Status model_do_step(CamInstance *c, double current_time, double step_size) {
    fmi2Status status = coefficients(c, step_size, 1, current_time);
    if (status != fmi2OK) return status;
    c->v.tau = pid_step(&S->coeffs, &S->state, c->v.q_ref, c->v.dq_ref, c->v.ddq_ref,
                        c->v.q, c->v.dq);
    return fmi2OK;
}

fmi2Status model_state_restored(CamInstance *c) {
    (void)c;
    return fmi2OK;
}
