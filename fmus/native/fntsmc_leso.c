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

/* CamFntsmcLeso.coefficient_parameters, in order */
#define N_COEFFICIENT_PARAMETERS 11
static void coefficient_parameters(CamInstance *c, double p[N_COEFFICIENT_PARAMETERS]) {
    p[0] = c->v.mbar;
    p[1] = c->v.wo;
    p[2] = c->v.beta;
    p[3] = c->v.gamma;
    p[4] = c->v.k1;
    p[5] = c->v.k2;
    p[6] = c->v.p;
    p[7] = c->v.tau_max;
    p[8] = c->v.literal_eq22;
    p[9] = c->v.sig_tanh;
    p[10] = c->v.use_dq;
}

static int make_coefficients(const double *p, double h, void *out,
                             char error[CAM_ERROR_SIZE]) {
    return fntsmc_coefficients(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9],
                               p[10], h, out, error);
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
    (void)c;
    return fmi2OK;
}
