/* Native twin of fmus/fntsmc_leso.py (CamFntsmcLeso): joint FNTSMC-LESO, paper eq. (18)-(26),
 * math in models/fntsmc.c.
 *
 * Slot interface: inputs q_ref (rad), dq_ref (rad/s), ddq_ref (rad/s2), q (rad), dq (rad/s,
 * used only with use_dq = 1); output tau (N.m) for [t_k, t_k + h) from the inputs at t_k,
 * the sliding variable s (rad) and the LESO estimate q_hat (rad), dq_hat (rad/s),
 * f_hat (rad/s2, of x3 = -N/Mbar) it used.
 */
#include "cam_fmu.h"
#include "fntsmc.h"
#include "joint_controller.h"

typedef struct {
    JointControllerKey key;     /* JointControllerFmu._key */
    FntsmcCoefficients coeffs;  /* JointControllerFmu._coeffs */
    LesoState state;            /* JointControllerFmu._state */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* make_coefficients(*coefficient_parameters, h) */
static int make_coefficients(const double *p, double h, void *out,
                             char error[CAM_ERROR_SIZE]) {
    return fntsmc_coefficients(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9],
                               p[10], h, out, error);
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
    double s;
    c->v.tau = fntsmc_step(&S->coeffs, &S->state, c->v.q_ref, c->v.dq_ref, c->v.ddq_ref,
                           c->v.q, c->v.dq, &z, &s);
    c->v.q_hat = z.z1;
    c->v.dq_hat = z.z2;
    c->v.f_hat = z.z3;
    c->v.s = s;
    return fmi2OK;
}

fmi2Status model_state_restored(CamInstance *c) {
    const double values[3] = {S->state.zbar.z1, S->state.zbar.z2, S->state.zbar.z3};
    return joint_controller_state_restored(c, &S->key, S->state.started, values, 3);
}
