/* Native twin of fmus/quadrotor.py (CamQuadrotor): 6-DOF quadrotor plant, math in
 * models/quadrotor.c. RK4 with ceil(h / h_max) internal steps per communication step,
 * inputs held, ground constraint at z = 0; all parameters fixed. */
#include <stdio.h>

#include "cam_fmu.h"
#include "quadrotor.h"

typedef struct {
    QuadrotorParameters p;          /* CamQuadrotor._p */
    double x[QUADROTOR_N_STATE];    /* CamQuadrotor._x */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* _parameters without the fail: 0, or nonzero with the message. */
static int parameters(CamInstance *c, QuadrotorParameters *p, char error[CAM_ERROR_SIZE]) {
    p->m = c->v.m;
    p->Ixx = c->v.Ixx;
    p->Iyy = c->v.Iyy;
    p->Izz = c->v.Izz;
    p->k_t = c->v.k_t;
    p->k_m = c->v.k_m;
    p->l = c->v.l;
    p->w_min = c->v.w_min;
    p->w_max = c->v.w_max;
    p->tau_rotor = c->v.tau_rotor;
    p->g = c->v.g;
    p->h_max = c->v.h_max;
    return quadrotor_parameters_check(p, error);
}

/* _publish */
static void publish(CamInstance *c) {
    double out[QUADROTOR_N_OUTPUTS];
    quadrotor_outputs(S->x, out);
    c->v.x = out[0], c->v.y = out[1], c->v.z = out[2];
    c->v.vx = out[3], c->v.vy = out[4], c->v.vz = out[5];
    c->v.phi = out[6], c->v.theta = out[7], c->v.psi = out[8];
    c->v.wx = out[9], c->v.wy = out[10], c->v.wz = out[11];
    /* The accelerations a coupled arm needs: the derivative at the end of the step, with
     * the inputs held (the rotor commands as the step limited them). */
    double lo = S->p.w_min, hi = S->p.w_max;
    const double cmd[4] = {c->v.w1, c->v.w2, c->v.w3, c->v.w4};
    double w[4];
    for (int i = 0; i < 4; i++) w[i] = py_min(py_max(cmd[i], lo), hi);
    const double f_ext[3] = {c->v.fx, c->v.fy, c->v.fz};
    const double m_ext[3] = {c->v.mx, c->v.my, c->v.mz};
    double d[QUADROTOR_N_STATE];
    int domain_error = 0; /* the state is finite here: do_step checked it */
    quadrotor_derivatives(S->x, w, f_ext, m_ext, &S->p, d, &domain_error);
    c->v.ax = d[3], c->v.ay = d[4], c->v.az = d[5];
    c->v.dwx = d[9], c->v.dwy = d[10], c->v.dwz = d[11];
}

void model_init(CamInstance *c) {
    char error[CAM_ERROR_SIZE];
    const double w0[4] = {0.0, 0.0, 0.0, 0.0};
    quadrotor_default_parameters(&S->p);
    quadrotor_initial_state(0.0, 0.0, 0.0, 0.0, w0, &S->p, S->x, error);
    publish(c);
}

void model_setup_experiment(CamInstance *c, double start_time) { (void)c; (void)start_time; }

fmi2Status model_exit_initialization(CamInstance *c) {
    char error[CAM_ERROR_SIZE];
    fmi2Status status = cam_check_range(c);
    if (status != fmi2OK) return status;
    if (parameters(c, &S->p, error) != 0) return cam_fail(c, "%s", error);
    const double w0[4] = {c->v.w1, c->v.w2, c->v.w3, c->v.w4};
    if (quadrotor_initial_state(c->v.x0, c->v.y0, c->v.z0, c->v.psi0, w0, &S->p, S->x,
                                error) != 0)
        return cam_fail(c, "%s", error);
    publish(c);
    return fmi2OK;
}

fmi2Status model_state_restored(CamInstance *c) {
    /* on_state_restored: self._p = self._parameters(), failing as Python does when the
     * restored parameters are refused. */
    fmi2Status status = cam_check_finite(c, "_x", S->x, QUADROTOR_N_STATE);
    if (status != fmi2OK) return status;
    char error[CAM_ERROR_SIZE];
    QuadrotorParameters p;
    if (parameters(c, &p, error) != 0) return cam_fail(c, "%s", error);
    S->p = p;
    return fmi2OK;
}

fmi2Status model_do_step(CamInstance *c, double current_time, double step_size) {
    char error[CAM_ERROR_SIZE];
    double x[QUADROTOR_N_STATE];
    for (int i = 0; i < QUADROTOR_N_STATE; i++) x[i] = S->x[i];
    const double w_cmd[4] = {c->v.w1, c->v.w2, c->v.w3, c->v.w4};
    const double f_ext[3] = {c->v.fx, c->v.fy, c->v.fz};
    const double m_ext[3] = {c->v.mx, c->v.my, c->v.mz};
    if (quadrotor_step(x, w_cmd, f_ext, m_ext, step_size, &S->p, error) != 0)
        return cam_fail(c, "%s", error);
    for (int i = 0; i < QUADROTOR_N_STATE; i++) {
        double v = x[i];
        if ((v - v) != 0.0)
            return cam_fail(c, "quadrotor state became non-finite in the step from "
                               "t=%.9g s", current_time);
    }
    for (int i = 0; i < QUADROTOR_N_STATE; i++) S->x[i] = x[i];
    publish(c);
    return fmi2OK;
}
