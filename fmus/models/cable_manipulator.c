/* cam_cosim_fmus.models.cable_manipulator in C, function by function, in the same operation
 * order (see cable_manipulator.h and the Python module). */
#include <math.h>
#include <stdio.h>

#include "cam_constants.h"
#include "cable_manipulator.h"
#include "integrators.h"

/* ---------------------------------------------------------------------------- parameters */

int arm_parameters_init(ArmParameters *p, char error[CAM_ERROR_SIZE]) {
    char r[PY_REPR_SIZE];
    /* The dataclass fields in declaration order (rigid and _c skipped). */
    const char *names[] = {"m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2", "J1", "J2",
                           "D1", "D2", "Ks1", "Ks2", "Kd1", "Kd2", "g", "u_max", "h_max"};
    const double values[] = {p->m1, p->m2, p->l1, p->l2, p->lc1, p->lc2, p->I1, p->I2,
                             p->J1, p->J2, p->D1, p->D2, p->Ks1, p->Ks2, p->Kd1, p->Kd2,
                             p->g, p->u_max, p->h_max};
    /* ("m1", "m2", "l1", "l2", "J1", "J2", "Ks1", "Ks2", "u_max", "h_max") > 0 */
    const int positive[] = {0, 1, 2, 3, 8, 9, 12, 13, 17, 18};
    /* ("lc1", "lc2", "I1", "I2", "D1", "D2", "Kd1", "Kd2", "g") >= 0 */
    const int nonnegative[] = {4, 5, 6, 7, 10, 11, 14, 15, 16};
    for (int i = 0; i < 19; i++) {
        if (!isfinite(values[i])) {
            snprintf(error, CAM_ERROR_SIZE, "arm parameter %s = %s is not a finite number",
                     names[i], py_repr(values[i], r));
            return -1;
        }
    }
    for (int i = 0; i < 10; i++) {
        int j = positive[i];
        if (!(values[j] > 0.0)) {
            snprintf(error, CAM_ERROR_SIZE, "arm parameter %s must be > 0, got %s", names[j],
                     py_repr(values[j], r));
            return -1;
        }
    }
    for (int i = 0; i < 9; i++) {
        int j = nonnegative[i];
        if (values[j] < 0.0) {
            snprintf(error, CAM_ERROR_SIZE, "arm parameter %s must be >= 0, got %s",
                     names[j], py_repr(values[j], r));
            return -1;
        }
    }
    if (p->lc1 > p->l1 || p->lc2 > p->l2) {
        snprintf(error, CAM_ERROR_SIZE,
                 "a link's centre of mass must lie on the link (lc <= l)");
        return -1;
    }
    double m1 = p->m1, m2 = p->m2, l1 = p->l1, lc1 = p->lc1, lc2 = p->lc2;
    double a1 = m1 * lc1 * lc1 + p->I1 + m2 * (l1 * l1 + lc2 * lc2) + p->I2;
    double a2 = m2 * l1 * lc2;
    double a3 = m2 * lc2 * lc2 + p->I2;
    double g1 = (m1 * lc1 + m2 * l1) * p->g;
    double g2 = m2 * lc2 * p->g;
    /* M is positive definite for every q2 iff det(M) = a1 a3 - a3^2 - a2^2 cos^2 q2 > 0 at
     * cos^2 q2 = 1; that holds for physical links, so a failure is a bad parameter set. */
    if (!(a1 * a3 - a3 * a3 - a2 * a2 > 0.0 && a3 > 0.0)) {
        snprintf(error, CAM_ERROR_SIZE,
                 "these link parameters give a singular inertia matrix");
        return -1;
    }
    p->c[0] = a1;
    p->c[1] = a2;
    p->c[2] = a3;
    p->c[3] = g1;
    p->c[4] = g2;
    p->c[5] = 1.0 / p->J1;
    p->c[6] = 1.0 / p->J2;
    p->c[7] = p->D1;
    p->c[8] = p->D2;
    p->c[9] = p->Ks1;
    p->c[10] = p->Ks2;
    p->c[11] = p->Kd1;
    p->c[12] = p->Kd2;
    return 0;
}

void arm_default(ArmParameters *p) {
    char error[CAM_ERROR_SIZE];
    p->m1 = PY_cable_manipulator_DEFAULT_ARM_m1;
    p->m2 = PY_cable_manipulator_DEFAULT_ARM_m2;
    p->l1 = PY_cable_manipulator_DEFAULT_ARM_l1;
    p->l2 = PY_cable_manipulator_DEFAULT_ARM_l2;
    p->lc1 = PY_cable_manipulator_DEFAULT_ARM_lc1;
    p->lc2 = PY_cable_manipulator_DEFAULT_ARM_lc2;
    p->I1 = PY_cable_manipulator_DEFAULT_ARM_I1;
    p->I2 = PY_cable_manipulator_DEFAULT_ARM_I2;
    p->J1 = PY_cable_manipulator_DEFAULT_ARM_J1;
    p->J2 = PY_cable_manipulator_DEFAULT_ARM_J2;
    p->D1 = PY_cable_manipulator_DEFAULT_ARM_D1;
    p->D2 = PY_cable_manipulator_DEFAULT_ARM_D2;
    p->Ks1 = PY_cable_manipulator_DEFAULT_ARM_Ks1;
    p->Ks2 = PY_cable_manipulator_DEFAULT_ARM_Ks2;
    p->Kd1 = PY_cable_manipulator_DEFAULT_ARM_Kd1;
    p->Kd2 = PY_cable_manipulator_DEFAULT_ARM_Kd2;
    p->g = PY_cable_manipulator_DEFAULT_ARM_g;
    p->u_max = PY_cable_manipulator_DEFAULT_ARM_u_max;
    p->h_max = PY_cable_manipulator_DEFAULT_ARM_h_max;
    p->rigid = 0; /* DEFAULT_ARM.rigid is False */
    /* The documented defaults are valid (Python builds DEFAULT_ARM at import). */
    (void)arm_parameters_init(p, error);
}

/* ---------------------------------------------------------------------------- model terms */

void arm_gravity_vector(const double q[2], const ArmParameters *p, double out[2],
                        int *domain_error) {
    double g1 = p->c[3], g2 = p->c[4];
    double s12 = arm_sin(q[0] + q[1], domain_error);
    out[0] = g1 * arm_sin(q[0], domain_error) + g2 * s12;
    out[1] = g2 * s12;
}

/* _accel: link and motor accelerations (rad/s^2) for saturated torques u; hot path. */
static void accel(double q1, double q2, double dq1, double dq2, double qm1, double qm2,
                  double dqm1, double dqm2, const double c[13], double u1, double u2,
                  double te1, double te2, double out[4], int *domain_error) {
    double a1 = c[0], a2 = c[1], a3 = c[2], g1 = c[3], g2 = c[4], ij1 = c[5], ij2 = c[6];
    double d1 = c[7], d2 = c[8], ks1 = c[9], ks2 = c[10], kd1 = c[11], kd2 = c[12];
    double c2 = arm_cos(q2, domain_error);
    double s2 = arm_sin(q2, domain_error);
    double s12 = arm_sin(q1 + q2, domain_error);
    double m11 = a1 + 2.0 * a2 * c2;
    double m12 = a3 + a2 * c2;
    double h = a2 * s2;
    /* Cable torques on the links (and, with the opposite sign, on the motors). */
    double f1 = ks1 * (qm1 - q1) + kd1 * (dqm1 - dq1);
    double f2 = ks2 * (qm2 - q2) + kd2 * (dqm2 - dq2);
    double gs = g2 * s12;
    /* r = cable torque - C dq - G - tau_ext, with C dq = (-h (2 dq1 dq2 + dq2^2), h dq1^2). */
    double r1 = f1 + h * (2.0 * dq1 + dq2) * dq2 - g1 * arm_sin(q1, domain_error) - gs
                - te1;
    double r2 = f2 - h * dq1 * dq1 - gs - te2;
    double det = m11 * a3 - m12 * m12;
    out[0] = (a3 * r1 - m12 * r2) / det;
    out[1] = (m11 * r2 - m12 * r1) / det;
    out[2] = (u1 - d1 * dqm1 - f1) * ij1;
    out[3] = (u2 - d2 * dqm2 - f2) * ij2;
}

/* _accel_rigid: link accelerations (rad/s^2) of eq. (13) for saturated torques u. */
static void accel_rigid(double q1, double q2, double dq1, double dq2, const double c[13],
                        double u1, double u2, double te1, double te2, double out[2],
                        int *domain_error) {
    double a1 = c[0], a2 = c[1], a3 = c[2], g1 = c[3], g2 = c[4], ij1 = c[5], ij2 = c[6];
    double d1 = c[7], d2 = c[8];
    double c2 = arm_cos(q2, domain_error);
    double s2 = arm_sin(q2, domain_error);
    double s12 = arm_sin(q1 + q2, domain_error);
    double m11 = a1 + 2.0 * a2 * c2 + 1.0 / ij1;
    double m12 = a3 + a2 * c2;
    double m22 = a3 + 1.0 / ij2;
    double h = a2 * s2;
    double gs = g2 * s12;
    double r1 = u1 - d1 * dq1 + h * (2.0 * dq1 + dq2) * dq2 - g1 * arm_sin(q1, domain_error)
                - gs - te1;
    double r2 = u2 - d2 * dq2 - h * dq1 * dq1 - gs - te2;
    double det = m11 * m22 - m12 * m12;
    out[0] = (m22 * r1 - m12 * r2) / det;
    out[1] = (m11 * r2 - m12 * r1) / det;
}

/* _saturate(u, u_max) */
static double saturate(double u, double u_max) {
    return u > u_max ? u_max : (u < -u_max ? -u_max : u);
}

void arm_accelerations(const double x[ARM_STATE_SIZE], const double u[2],
                       const double tau_ext[2], const ArmParameters *p, const ArmBase *base,
                       const double tau_m[2], double out[4], int *domain_error) {
    /* The motor-side load tau_m is subtracted after the saturation. */
    double u1 = saturate(u[0], p->u_max) - tau_m[0], u2 = saturate(u[1], p->u_max) - tau_m[1];
    double te1 = tau_ext[0], te2 = tau_ext[1];
    if (base != NULL) {
        double bf[2];
        arm_base_forces(&x[0], &x[2], p, base, bf, domain_error);
        te1 = tau_ext[0] - bf[0];
        te2 = tau_ext[1] - bf[1];
    }
    if (p->rigid) {
        double ab[2];
        accel_rigid(x[0], x[1], x[2], x[3], p->c, u1, u2, te1, te2, ab, domain_error);
        out[0] = ab[0];
        out[1] = ab[1];
        out[2] = ab[0];
        out[3] = ab[1];
        return;
    }
    accel(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], p->c, u1, u2, te1, te2, out,
          domain_error);
}

/* _rigid_step(x, u1, u2, te1, te2, h, n, c): n RK4 steps of h (s) of eq. (13); u already
 * saturated. */
static void rigid_step(const double x[ARM_STATE_SIZE], double u1, double u2, double te1,
                       double te2, double h, long n, const double c[13],
                       double x_new[ARM_STATE_SIZE], double ddq[2], int *domain_error) {
    double hh = 0.5 * h;
    double h6 = h / 6.0;
    double q1 = x[0], q2 = x[1], dq1 = x[2], dq2 = x[3];
    double k[2];
    for (long i = 0; i < n; i++) {
        accel_rigid(q1, q2, dq1, dq2, c, u1, u2, te1, te2, k, domain_error);
        double a1 = k[0], b1 = k[1];
        double v1 = dq1 + hh * a1, v2 = dq2 + hh * b1;
        accel_rigid(q1 + hh * dq1, q2 + hh * dq2, v1, v2, c, u1, u2, te1, te2, k,
                    domain_error);
        double a2 = k[0], b2 = k[1];
        double v1b = dq1 + hh * a2, v2b = dq2 + hh * b2;
        accel_rigid(q1 + hh * v1, q2 + hh * v2, v1b, v2b, c, u1, u2, te1, te2, k,
                    domain_error);
        double a3 = k[0], b3 = k[1];
        double v1c = dq1 + h * a3, v2c = dq2 + h * b3;
        accel_rigid(q1 + h * v1b, q2 + h * v2b, v1c, v2c, c, u1, u2, te1, te2, k,
                    domain_error);
        double a4 = k[0], b4 = k[1];
        q1 += h6 * (dq1 + 2.0 * (v1 + v1b) + v1c);
        q2 += h6 * (dq2 + 2.0 * (v2 + v2b) + v2c);
        dq1 += h6 * (a1 + 2.0 * (a2 + a3) + a4);
        dq2 += h6 * (b1 + 2.0 * (b2 + b3) + b4);
    }
    accel_rigid(q1, q2, dq1, dq2, c, u1, u2, te1, te2, ddq, domain_error);
    x_new[0] = q1;
    x_new[1] = q2;
    x_new[2] = dq1;
    x_new[3] = dq2;
    x_new[4] = q1;
    x_new[5] = q2;
    x_new[6] = dq1;
    x_new[7] = dq2;
}

/* The closure f of _moving_base_step: what it captures. */
typedef struct {
    const ArmParameters *p;
    const ArmBase *base;
    double u1, u2, te1, te2;
    int *domain_error;
} MovingBase;

/* f(y) of _moving_base_step: the state derivative with the base's generalized forces as
 * load torques (- base_forces on the left-hand side). */
static void moving_base_derivative(const MovingBase *m, const double y[ARM_STATE_SIZE],
                                   double dy[ARM_STATE_SIZE]) {
    const double *c = m->p->c;
    double bf[2];
    arm_base_forces(&y[0], &y[2], m->p, m->base, bf, m->domain_error);
    if (m->p->rigid) {
        double ab[2];
        accel_rigid(y[0], y[1], y[2], y[3], c, m->u1, m->u2, m->te1 - bf[0], m->te2 - bf[1],
                    ab, m->domain_error);
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = ab[0];
        dy[3] = ab[1];
        dy[4] = y[2];
        dy[5] = y[3];
        dy[6] = ab[0];
        dy[7] = ab[1];
        return;
    }
    double a[4];
    accel(y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], c, m->u1, m->u2, m->te1 - bf[0],
          m->te2 - bf[1], a, m->domain_error);
    dy[0] = y[2];
    dy[1] = y[3];
    dy[2] = a[0];
    dy[3] = a[1];
    dy[4] = y[6];
    dy[5] = y[7];
    dy[6] = a[2];
    dy[7] = a[3];
}

/* _moving_base_step(x, u1, u2, te1, te2, h, n, p, base): n RK4 steps of h (s) on a moving
 * base, the base's generalized forces re-evaluated at every stage. */
static void moving_base_step(const double x[ARM_STATE_SIZE], double u1, double u2,
                             double te1, double te2, double h, long n, const ArmParameters *p,
                             const ArmBase *base, double x_new[ARM_STATE_SIZE],
                             double ddq[2], int *domain_error) {
    const MovingBase m = {p, base, u1, u2, te1, te2, domain_error};
    double y[ARM_STATE_SIZE], t[ARM_STATE_SIZE];
    double k1[ARM_STATE_SIZE], k2[ARM_STATE_SIZE], k3[ARM_STATE_SIZE], k4[ARM_STATE_SIZE];
    for (int i = 0; i < ARM_STATE_SIZE; i++) y[i] = x[i];
    for (long s = 0; s < n; s++) {
        moving_base_derivative(&m, y, k1);
        for (int i = 0; i < ARM_STATE_SIZE; i++) t[i] = y[i] + 0.5 * h * k1[i];
        moving_base_derivative(&m, t, k2);
        for (int i = 0; i < ARM_STATE_SIZE; i++) t[i] = y[i] + 0.5 * h * k2[i];
        moving_base_derivative(&m, t, k3);
        for (int i = 0; i < ARM_STATE_SIZE; i++) t[i] = y[i] + h * k3[i];
        moving_base_derivative(&m, t, k4);
        for (int i = 0; i < ARM_STATE_SIZE; i++)
            y[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    double end[ARM_STATE_SIZE];
    moving_base_derivative(&m, y, end);
    for (int i = 0; i < ARM_STATE_SIZE; i++) x_new[i] = y[i];
    ddq[0] = end[2];
    ddq[1] = end[3];
}

/* The planar flexible-joint branch of step, inline there in Python: n RK4 steps of
 * h_comm / n; u already saturated. */
static void flexible_step(const double x[ARM_STATE_SIZE], double u1, double u2,
                          double tau_ext1, double tau_ext2, double h_comm, long n,
                          const double c[13], double x_new[ARM_STATE_SIZE], double ddq[2],
                          int *domain_error) {
    double h = h_comm / (double)n;
    double hh = 0.5 * h;
    double h6 = h / 6.0;
    double q1 = x[0], q2 = x[1], dq1 = x[2], dq2 = x[3];
    double qm1 = x[4], qm2 = x[5], dqm1 = x[6], dqm2 = x[7];
    double k[4];
    for (long i = 0; i < n; i++) {
        accel(q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2, c, u1, u2, tau_ext1, tau_ext2, k,
              domain_error);
        double a1 = k[0], b1 = k[1], c1 = k[2], d1 = k[3];
        /* Stage 2 velocities are the stage-1 velocities advanced by half a step. */
        double v1 = dq1 + hh * a1;
        double v2 = dq2 + hh * b1;
        double w1 = dqm1 + hh * c1;
        double w2 = dqm2 + hh * d1;
        accel(q1 + hh * dq1, q2 + hh * dq2, v1, v2, qm1 + hh * dqm1, qm2 + hh * dqm2, w1, w2,
              c, u1, u2, tau_ext1, tau_ext2, k, domain_error);
        double a2 = k[0], b2 = k[1], c2 = k[2], d2 = k[3];
        double v1b = dq1 + hh * a2;
        double v2b = dq2 + hh * b2;
        double w1b = dqm1 + hh * c2;
        double w2b = dqm2 + hh * d2;
        accel(q1 + hh * v1, q2 + hh * v2, v1b, v2b, qm1 + hh * w1, qm2 + hh * w2, w1b, w2b,
              c, u1, u2, tau_ext1, tau_ext2, k, domain_error);
        double a3 = k[0], b3 = k[1], c3 = k[2], d3 = k[3];
        double v1c = dq1 + h * a3;
        double v2c = dq2 + h * b3;
        double w1c = dqm1 + h * c3;
        double w2c = dqm2 + h * d3;
        accel(q1 + h * v1b, q2 + h * v2b, v1c, v2c, qm1 + h * w1b, qm2 + h * w2b, w1c, w2c,
              c, u1, u2, tau_ext1, tau_ext2, k, domain_error);
        double a4 = k[0], b4 = k[1], c4 = k[2], d4 = k[3];
        q1 += h6 * (dq1 + 2.0 * (v1 + v1b) + v1c);
        q2 += h6 * (dq2 + 2.0 * (v2 + v2b) + v2c);
        qm1 += h6 * (dqm1 + 2.0 * (w1 + w1b) + w1c);
        qm2 += h6 * (dqm2 + 2.0 * (w2 + w2b) + w2c);
        dq1 += h6 * (a1 + 2.0 * (a2 + a3) + a4);
        dq2 += h6 * (b1 + 2.0 * (b2 + b3) + b4);
        dqm1 += h6 * (c1 + 2.0 * (c2 + c3) + c4);
        dqm2 += h6 * (d1 + 2.0 * (d2 + d3) + d4);
    }
    accel(q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2, c, u1, u2, tau_ext1, tau_ext2, k,
          domain_error);
    x_new[0] = q1;
    x_new[1] = q2;
    x_new[2] = dq1;
    x_new[3] = dq2;
    x_new[4] = qm1;
    x_new[5] = qm2;
    x_new[6] = dqm1;
    x_new[7] = dqm2;
    ddq[0] = k[0];
    ddq[1] = k[1];
}

int arm_step(const double x[ARM_STATE_SIZE], double u1, double u2, double tau_ext1,
             double tau_ext2, double h_comm, const ArmParameters *p, const ArmBase *base,
             const double tau_m[2], double x_new[ARM_STATE_SIZE], double ddq[2],
             char error[CAM_ERROR_SIZE]) {
    const double *c = p->c;
    double u_max = p->u_max;
    /* Saturated, less the motor-side load tau_m (from here on "u"). */
    u1 = (u1 > u_max ? u_max : (u1 < -u_max ? -u_max : u1)) - tau_m[0];
    u2 = (u2 > u_max ? u_max : (u2 < -u_max ? -u_max : u2)) - tau_m[1];
    long n;
    int domain_error = 0;
    if (substep_count(h_comm, p->h_max, &n, error) != 0) return -1;
    if (base != NULL)
        moving_base_step(x, u1, u2, tau_ext1, tau_ext2, h_comm / (double)n, n, p, base,
                         x_new, ddq, &domain_error);
    else if (p->rigid)
        rigid_step(x, u1, u2, tau_ext1, tau_ext2, h_comm / (double)n, n, c, x_new, ddq,
                   &domain_error);
    else
        flexible_step(x, u1, u2, tau_ext1, tau_ext2, h_comm, n, c, x_new, ddq,
                      &domain_error);
    if (domain_error) {
        snprintf(error, CAM_ERROR_SIZE, "%s", ARM_MATH_DOMAIN_ERROR);
        return -1;
    }
    return 0;
}

void arm_equilibrium_state(double q1_0, double q2_0, const ArmParameters *p,
                           double x[ARM_STATE_SIZE], int *domain_error) {
    x[0] = q1_0;
    x[1] = q2_0;
    x[2] = 0.0;
    x[3] = 0.0;
    x[6] = 0.0;
    x[7] = 0.0;
    if (p->rigid) {
        x[4] = q1_0;
        x[5] = q2_0;
        return;
    }
    const double q0[2] = {q1_0, q2_0};
    double g[2];
    arm_gravity_vector(q0, p, g, domain_error);
    x[4] = q1_0 + g[0] / p->Ks1;
    x[5] = q2_0 + g[1] / p->Ks2;
}

void arm_end_effector(const double q[2], const ArmParameters *p, double out[2],
                      int *domain_error) {
    double q12 = q[0] + q[1];
    out[0] = -p->l1 * arm_sin(q[0], domain_error) - p->l2 * arm_sin(q12, domain_error);
    out[1] = -p->l1 * arm_cos(q[0], domain_error) - p->l2 * arm_cos(q12, domain_error);
}
