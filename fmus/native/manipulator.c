/* Native twin of fmus/manipulator.py (CamManipulator): the cable-driven two-link arm,
 * flexible joints (paper eq. 11-12) or rigid (eq. 13), at rest and level or coupled to a
 * moving base; math in models/cable_manipulator.c and models/arm_base.c.
 *
 * Frames: the arm's quantities are body coordinates (arm plane = body x-z, joint 1 at the
 * mount point r_O from the quadrotor's centre of mass); the base_* inputs give the
 * quadrotor's inertial acceleration (m/s^2, z up), ZYX Euler attitude (rad), body rates
 * (rad/s) and body angular acceleration (rad/s^2); reaction_f* are inertial (N),
 * reaction_m* body (N.m, about the quadrotor's centre of mass).
 *
 * Where the Python adapter raises (self.fail, or a ValueError of the model: math.sin of an
 * infinite angle is "math domain error", see arm_base.h), the functions here return
 * cam_fail with the same message at the same point. */
#include "arm_base.h"
#include "cable_manipulator.h"
#include "cam_fmu.h"

typedef struct {
    ArmParameters p;            /* _p (rebuilt from the parameters on restore, as Python) */
    double x[ARM_STATE_SIZE];   /* _x */
    double ddq[2];              /* _ddq */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* _rotation(phi, theta, psi): R_IB (body to inertial) of ZYX Euler angles, as rows. */
static void rotation(double phi, double theta, double psi, double r[3][3],
                     int *domain_error) {
    double cf = arm_cos(phi, domain_error), sf = arm_sin(phi, domain_error);
    double ct = arm_cos(theta, domain_error), st = arm_sin(theta, domain_error);
    double cp = arm_cos(psi, domain_error), sp = arm_sin(psi, domain_error);
    r[0][0] = ct * cp;
    r[0][1] = sf * st * cp - cf * sp;
    r[0][2] = cf * st * cp + sf * sp;
    r[1][0] = ct * sp;
    r[1][1] = sf * st * sp + cf * cp;
    r[1][2] = cf * st * sp - sf * cp;
    r[2][0] = -st;
    r[2][1] = sf * ct;
    r[2][2] = cf * ct;
}

/* CamManipulator._parameters: ArmParameters from the FMU parameters; nonzero (the error
 * logged as Python's self.fail) where ArmParameters refuses them. */
static int parameters(CamInstance *c, ArmParameters *p, char error[CAM_ERROR_SIZE]) {
    p->m1 = c->v.m1;
    p->m2 = c->v.m2;
    p->l1 = c->v.l1;
    p->l2 = c->v.l2;
    p->lc1 = c->v.lc1;
    p->lc2 = c->v.lc2;
    p->I1 = c->v.I1;
    p->I2 = c->v.I2;
    p->J1 = c->v.J1;
    p->J2 = c->v.J2;
    p->D1 = c->v.D1;
    p->D2 = c->v.D2;
    p->Ks1 = c->v.Ks1;
    p->Ks2 = c->v.Ks2;
    p->Kd1 = c->v.Kd1;
    p->Kd2 = c->v.Kd2;
    p->g = c->v.g;
    p->u_max = c->v.u_max;
    p->h_max = c->v.h_max;
    p->rigid = c->v.rigid != 0;   /* bool(self.rigid) */
    return arm_parameters_init(p, error);
}

/* CamManipulator._publish; nonzero where end_effector raises. */
static int publish(CamInstance *c) {
    int domain_error = 0;
    const double *x = S->x;
    c->v.q1 = x[0];
    c->v.q2 = x[1];
    c->v.dq1 = x[2];
    c->v.dq2 = x[3];
    c->v.qm1 = x[4];
    c->v.qm2 = x[5];
    c->v.dqm1 = x[6];
    c->v.dqm2 = x[7];
    c->v.ddq1 = S->ddq[0];
    c->v.ddq2 = S->ddq[1];
    double ee[2];
    arm_end_effector(&x[0], &S->p, ee, &domain_error);
    if (domain_error) return -1;
    c->v.x_ee = ee[0];
    c->v.z_ee = ee[1];
    return 0;
}

/* CamManipulator._base: the base motion in body coordinates, and what turns it back
 * (R, r_O); nonzero where _rotation raises. */
static int base_motion(CamInstance *c, ArmBase *base, double r[3][3], double r_o[3]) {
    int domain_error = 0;
    rotation(c->v.base_phi, c->v.base_theta, c->v.base_psi, r, &domain_error);
    if (domain_error) return -1;
    double g = S->p.g;
    base->g_b[0] = -r[2][0] * g;                    /* R^T (0, 0, -g) */
    base->g_b[1] = -r[2][1] * g;
    base->g_b[2] = -r[2][2] * g;
    const double a[3] = {c->v.base_ax, c->v.base_ay, c->v.base_az};
    double a_c[3];
    for (int i = 0; i < 3; i++) a_c[i] = r[0][i] * a[0] + r[1][i] * a[1] + r[2][i] * a[2];
    base->w[0] = c->v.base_wx;
    base->w[1] = c->v.base_wy;
    base->w[2] = c->v.base_wz;
    base->dw[0] = c->v.base_dwx;
    base->dw[1] = c->v.base_dwy;
    base->dw[2] = c->v.base_dwz;
    r_o[0] = c->v.mount_x;
    r_o[1] = c->v.mount_y;
    r_o[2] = c->v.mount_z;
    double c1[3], w_r[3], c2[3];
    arm_base_cross(base->dw, r_o, c1);
    arm_base_cross(base->w, r_o, w_r);
    arm_base_cross(base->w, w_r, c2);
    for (int i = 0; i < 3; i++) base->a_o[i] = a_c[i] + c1[i] + c2[i];
    return 0;
}

/* CamManipulator._publish_reaction; nonzero where reaction_wrench raises. */
static int publish_reaction(CamInstance *c, const ArmBase *base, double r[3][3],
                            const double r_o[3]) {
    int domain_error = 0;
    const double *x = S->x;
    const double tau_ext[2] = {c->v.tau_ext1, c->v.tau_ext2};
    double force[3], moment[3], rf[3];
    arm_base_reaction_wrench(&x[0], &x[2], S->ddq, &S->p, base, tau_ext, force, moment,
                             &domain_error);
    if (domain_error) return -1;
    arm_base_cross(r_o, force, rf);
    for (int i = 0; i < 3; i++) moment[i] = moment[i] + rf[i];
    c->v.reaction_fx = r[0][0] * force[0] + r[0][1] * force[1] + r[0][2] * force[2];
    c->v.reaction_fy = r[1][0] * force[0] + r[1][1] * force[1] + r[1][2] * force[2];
    c->v.reaction_fz = r[2][0] * force[0] + r[2][1] * force[1] + r[2][2] * force[2];
    c->v.reaction_mx = moment[0];
    c->v.reaction_my = moment[1];
    c->v.reaction_mz = moment[2];
    return 0;
}

void model_init(CamInstance *c) {
    int domain_error = 0;   /* sin(0) */
    arm_default(&S->p);
    arm_equilibrium_state(0.0, 0.0, &S->p, S->x, &domain_error);
    S->ddq[0] = 0.0;
    S->ddq[1] = 0.0;
    (void)publish(c);
}

void model_setup_experiment(CamInstance *c, double start_time) { (void)c; (void)start_time; }

fmi2Status model_exit_initialization(CamInstance *c) {
    char error[CAM_ERROR_SIZE];
    int domain_error = 0;
    fmi2Status status = cam_check_range(c);
    if (status != fmi2OK) return status;
    ArmParameters p;
    if (parameters(c, &p, error) != 0) return cam_fail(c, "%s", error);
    S->p = p;
    double x[ARM_STATE_SIZE];
    arm_equilibrium_state(c->v.q1_0, c->v.q2_0, &S->p, x, &domain_error);
    if (domain_error) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
    for (int i = 0; i < ARM_STATE_SIZE; i++) S->x[i] = x[i];
    const double u[2] = {c->v.u1, c->v.u2};
    const double tau_ext[2] = {c->v.tau_ext1, c->v.tau_ext2};
    const double tau_m[2] = {c->v.tau_m1, c->v.tau_m2};
    double acc[4];
    if (c->v.coupled) {
        ArmBase base;
        double r[3][3], r_o[3];
        if (base_motion(c, &base, r, r_o) != 0) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
        arm_accelerations(S->x, u, tau_ext, &S->p, &base, tau_m, acc, &domain_error);
        if (domain_error) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
        S->ddq[0] = acc[0];
        S->ddq[1] = acc[1];
        if (publish_reaction(c, &base, r, r_o) != 0) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
    } else {
        arm_accelerations(S->x, u, tau_ext, &S->p, NULL, tau_m, acc, &domain_error);
        if (domain_error) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
        S->ddq[0] = acc[0];
        S->ddq[1] = acc[1];
    }
    if (publish(c) != 0) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
    return fmi2OK;
}

fmi2Status model_state_restored(CamInstance *c) {
    /* on_state_restored: self._p = self._parameters(), failing as Python does when the
     * restored parameters are refused. */
    fmi2Status status = cam_check_finite(c, "_x", S->x, ARM_STATE_SIZE);
    if (status == fmi2OK) status = cam_check_finite(c, "_ddq", S->ddq, 2);
    if (status != fmi2OK) return status;
    char error[CAM_ERROR_SIZE];
    ArmParameters p;
    if (parameters(c, &p, error) != 0) return cam_fail(c, "%s", error);
    S->p = p;
    return fmi2OK;
}

/* x - x is 0 only for finite values (a NaN compares false with everything). */
static int non_finite(const double x[ARM_STATE_SIZE]) {
    for (int i = 0; i < ARM_STATE_SIZE; i++)
        if ((x[i] - x[i]) != 0.0) return 1;
    return 0;
}

/* CamManipulator._coupled_step */
static fmi2Status coupled_step(CamInstance *c, double current_time, double step_size) {
    char error[CAM_ERROR_SIZE];
    ArmBase base;
    double r[3][3], r_o[3], x[ARM_STATE_SIZE], ddq[2];
    const double tau_m[2] = {c->v.tau_m1, c->v.tau_m2};
    if (base_motion(c, &base, r, r_o) != 0) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
    if (arm_step(S->x, c->v.u1, c->v.u2, c->v.tau_ext1, c->v.tau_ext2, step_size, &S->p,
                 &base, tau_m, x, ddq, error) != 0)
        return cam_fail(c, "%s", error);
    if (non_finite(x))
        return cam_fail(c, "arm state became non-finite in the step from t=%.9g s",
                        current_time);
    for (int i = 0; i < ARM_STATE_SIZE; i++) S->x[i] = x[i];
    S->ddq[0] = ddq[0];
    S->ddq[1] = ddq[1];
    if (publish_reaction(c, &base, r, r_o) != 0) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
    if (publish(c) != 0) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
    return fmi2OK;
}

fmi2Status model_do_step(CamInstance *c, double current_time, double step_size) {
    char error[CAM_ERROR_SIZE];
    double x[ARM_STATE_SIZE], ddq[2];
    if (c->v.coupled) return coupled_step(c, current_time, step_size);
    const double tau_m[2] = {c->v.tau_m1, c->v.tau_m2};
    if (arm_step(S->x, c->v.u1, c->v.u2, c->v.tau_ext1, c->v.tau_ext2, step_size, &S->p,
                 NULL, tau_m, x, ddq, error) != 0)
        return cam_fail(c, "%s", error);
    if (non_finite(x))
        return cam_fail(c, "arm state became non-finite in the step from t=%.9g s",
                        current_time);
    for (int i = 0; i < ARM_STATE_SIZE; i++) S->x[i] = x[i];
    S->ddq[0] = ddq[0];
    S->ddq[1] = ddq[1];
    if (publish(c) != 0) return cam_fail(c, ARM_MATH_DOMAIN_ERROR);
    return fmi2OK;
}
