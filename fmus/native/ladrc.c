/* Native twin of fmus/ladrc.py (CamLadrc): joint LADRC, math in models/ladrc.c.
 *
 * Slot interface: inputs q_ref (rad), dq_ref (rad/s), ddq_ref (rad/s2), q (rad), dq (rad/s,
 * unused: the LESO estimates the rate); output tau (N.m) for [t_k, t_k + h) from the inputs
 * at t_k, and the LESO estimate q_hat (rad), dq_hat (rad/s), f_hat (rad/s2) it used.
 */
#include "cam_fmu.h"
#include "joint_controller.h"
#include "ladrc.h"

typedef struct {
    JointControllerKey key;     /* JointControllerFmu._key */
    LadrcCoefficients coeffs;   /* JointControllerFmu._coeffs */
    LesoState state;            /* JointControllerFmu._state */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* make_coefficients(*coefficient_parameters, h) */
static int make_coefficients(const double *p, double h, void *out,
                             char error[CAM_ERROR_SIZE]) {
    return ladrc_coefficients(p[0], p[1], p[2], p[3], h, out, error);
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
    LesoVector z;
    c->v.tau = ladrc_step(&S->coeffs, &S->state, c->v.q_ref, c->v.dq_ref, c->v.ddq_ref,
                          c->v.q, &z);
    c->v.q_hat = z.z1;
    c->v.dq_hat = z.z2;
    c->v.f_hat = z.z3;
    return fmi2OK;
}

fmi2Status model_state_restored(CamInstance *c) {
    const double values[3] = {S->state.zbar.z1, S->state.zbar.z2, S->state.zbar.z3};
    return joint_controller_state_restored(c, &S->key, S->state.started, values, 3);
}
