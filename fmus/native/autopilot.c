/* Native twin of fmus/autopilot.py (CamAutopilot): cascaded PID autopilot, math in
 * models/autopilot.c. Each do_step(t, h) is one controller sample: the references and
 * measurements set at t, the errors integrated over h, the rotor commands published at
 * once; at the end of initialization the commands come from the initial inputs without
 * integrating. All parameters fixed. */
#include <stdio.h>

#include "autopilot.h"
#include "cam_fmu.h"

typedef struct {
    AutopilotParameters p;          /* CamAutopilot._p */
    double s[AUTOPILOT_N_STATE];    /* CamAutopilot._s */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* _parameters without the fail: 0, or nonzero with the message (names: _GAIN_NAMES, then
 * _MODEL_PARAMETERS, which together are the dataclass's fields). */
static int parameters(CamInstance *c, AutopilotParameters *p, char error[CAM_ERROR_SIZE]) {
    p->kp_x = c->v.kp_x;
    p->ki_x = c->v.ki_x;
    p->kd_x = c->v.kd_x;
    p->kp_y = c->v.kp_y;
    p->ki_y = c->v.ki_y;
    p->kd_y = c->v.kd_y;
    p->kp_z = c->v.kp_z;
    p->ki_z = c->v.ki_z;
    p->kd_z = c->v.kd_z;
    p->kp_phi = c->v.kp_phi;
    p->ki_phi = c->v.ki_phi;
    p->kd_phi = c->v.kd_phi;
    p->kp_theta = c->v.kp_theta;
    p->ki_theta = c->v.ki_theta;
    p->kd_theta = c->v.kd_theta;
    p->kp_psi = c->v.kp_psi;
    p->ki_psi = c->v.ki_psi;
    p->kd_psi = c->v.kd_psi;
    p->m_est = c->v.m_est;
    p->Ixx_est = c->v.Ixx_est;
    p->Iyy_est = c->v.Iyy_est;
    p->Izz_est = c->v.Izz_est;
    p->k_t = c->v.k_t;
    p->k_m = c->v.k_m;
    p->l = c->v.l;
    p->w_min = c->v.w_min;
    p->w_max = c->v.w_max;
    p->g = c->v.g;
    p->tilt_max = c->v.tilt_max;
    p->a_int_max = c->v.a_int_max;
    p->alpha_int_max = c->v.alpha_int_max;
    p->z_landed = c->v.z_landed;
    return autopilot_parameters_check(p, error);
}

/* _compute: one sample over h; nonzero with the message where Python raises. */
static int compute(CamInstance *c, double h, char error[CAM_ERROR_SIZE]) {
    const double ref[6] = {c->v.x_ref, c->v.y_ref, c->v.z_ref, c->v.psi_ref, c->v.vz_ref,
                           c->v.az_ref};
    const double meas[12] = {c->v.x, c->v.y, c->v.z, c->v.vx, c->v.vy, c->v.vz,
                             c->v.phi, c->v.theta, c->v.psi, c->v.wx, c->v.wy, c->v.wz};
    double w[4], info[6];
    if (autopilot_step(S->s, ref, meas, h, &S->p, w, info, error) != 0) return -1;
    c->v.w1 = w[0], c->v.w2 = w[1], c->v.w3 = w[2], c->v.w4 = w[3];
    c->v.U1 = info[0], c->v.U2 = info[1], c->v.U3 = info[2], c->v.U4 = info[3];
    c->v.phi_d = info[4], c->v.theta_d = info[5];
    return 0;
}

void model_init(CamInstance *c) {
    char error[CAM_ERROR_SIZE];
    autopilot_default_parameters(&S->p);
    for (int i = 0; i < AUTOPILOT_N_STATE; i++) S->s[i] = 0.0; /* INITIAL_STATE */
    compute(c, 0.0, error); /* the inputs hold their (finite) starts: cannot fail */
}

void model_setup_experiment(CamInstance *c, double start_time) { (void)c; (void)start_time; }

fmi2Status model_exit_initialization(CamInstance *c) {
    char error[CAM_ERROR_SIZE];
    fmi2Status status = cam_check_range(c);
    if (status != fmi2OK) return status;
    if (parameters(c, &S->p, error) != 0) return cam_fail(c, "%s", error);
    for (int i = 0; i < AUTOPILOT_N_STATE; i++) S->s[i] = 0.0; /* INITIAL_STATE */
    if (compute(c, 0.0, error) != 0) return cam_fail(c, "%s", error);
    return fmi2OK;
}

fmi2Status model_state_restored(CamInstance *c) {
    /* on_state_restored: self._p = self._parameters(), failing as Python does when the
     * restored parameters are refused. */
    fmi2Status status = cam_check_finite(c, "_s", S->s, AUTOPILOT_N_STATE);
    if (status != fmi2OK) return status;
    char error[CAM_ERROR_SIZE];
    AutopilotParameters p;
    if (parameters(c, &p, error) != 0) return cam_fail(c, "%s", error);
    S->p = p;
    return fmi2OK;
}

fmi2Status model_do_step(CamInstance *c, double current_time, double step_size) {
    char error[CAM_ERROR_SIZE];
    (void)current_time;
    if (compute(c, step_size, error) != 0) return cam_fail(c, "%s", error);
    return fmi2OK;
}
