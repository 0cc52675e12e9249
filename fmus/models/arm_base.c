/* cam_cosim_fmus.models.arm_base in C, function by function, in the same operation order (the
 * scalar forms cross, _link_states, base_forces and reaction_wrench; see arm_base.h).
 *
 * Frames: body coordinates, origin at the mount point O (joint 1); r = (rx, 0, rz) etc.,
 * the links having no y component. */
#include "arm_base.h"
#include "cable_manipulator.h"

void arm_base_cross(const double a[3], const double b[3], double out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

void arm_base_link_states(const double q[2], const double dq[2], const double ddq[2],
                          const struct ArmParameters *p, double link1[10], double link2[10],
                          int *domain_error) {
    double s1 = arm_sin(q[0], domain_error), c1 = arm_cos(q[0], domain_error);
    double s12 = arm_sin(q[0] + q[1], domain_error);
    double c12 = arm_cos(q[0] + q[1], domain_error);
    double w1 = dq[0], w12 = dq[0] + dq[1];
    double a1 = ddq[0], a12 = ddq[0] + ddq[1];
    double lc1 = p->lc1, l1 = p->l1, lc2 = p->lc2;
    /* r = l d, d = (-sin th, 0, -cos th); dr = l dth (-cos th, 0, sin th);
     * ddr = l ddth (-cos th, 0, sin th) + l dth^2 (sin th, 0, cos th) */
    link1[0] = -lc1 * s1;
    link1[1] = -lc1 * c1;
    link1[2] = -lc1 * w1 * c1;
    link1[3] = lc1 * w1 * s1;
    link1[4] = lc1 * (-a1 * c1 + w1 * w1 * s1);
    link1[5] = lc1 * (a1 * s1 + w1 * w1 * c1);
    link1[6] = -s1;
    link1[7] = -c1;
    link1[8] = w1;
    link1[9] = a1;
    link2[0] = -l1 * s1 - lc2 * s12;
    link2[1] = -l1 * c1 - lc2 * c12;
    link2[2] = -l1 * w1 * c1 - lc2 * w12 * c12;
    link2[3] = l1 * w1 * s1 + lc2 * w12 * s12;
    link2[4] = l1 * (-a1 * c1 + w1 * w1 * s1) + lc2 * (-a12 * c12 + w12 * w12 * s12);
    link2[5] = l1 * (a1 * s1 + w1 * w1 * c1) + lc2 * (a12 * s12 + w12 * w12 * c12);
    link2[6] = -s12;
    link2[7] = -c12;
    link2[8] = w12;
    link2[9] = a12;
}

void arm_base_forces(const double q[2], const double dq[2], const struct ArmParameters *p,
                     const ArmBase *base, double out[2], int *domain_error) {
    double gx = base->g_b[0], gz = base->g_b[2];
    double aox = base->a_o[0], aoz = base->a_o[2];
    double wx = base->w[0], wy = base->w[1], wz = base->w[2];
    double dwy = base->dw[1];
    /* What differs from the planar model: the apparent gravity... */
    double ex = aox - gx, ez = aoz - gz - p->g;
    double wxx = wx * wx, wyy = wy * wy, wzz = wz * wz, wxz = wx * wz;
    double terms[2][3];
    double links[2][10];
    const double zero[2] = {0.0, 0.0};
    arm_base_link_states(q, dq, zero, p, links[0], links[1], domain_error);
    for (int i = 0; i < 2; i++) {
        double rx = links[i][0], rz = links[i][1], vx = links[i][2], vz = links[i][3];
        double dx = links[i][6], dz = links[i][7];
        /* ...plus dw x r, w x (w x r) and 2 w x dr (x and z components) */
        double fx = ex + dwy * rz - (wyy + wzz) * rx + wxz * rz + 2.0 * wy * vz;
        double fz = ez - dwy * rx + wxz * rx - (wxx + wyy) * rz - 2.0 * wy * vx;
        double k = dx * wx + dz * wz;
        terms[i][0] = fx;
        terms[i][1] = fz;
        terms[i][2] = dwy + k * (wx * dz - wz * dx);
    }
    double f1x = terms[0][0], f1z = terms[0][1], h1 = terms[0][2];
    double f2x = terms[1][0], f2z = terms[1][1], h2 = terms[1][2];
    double r1x = links[0][0], r1z = links[0][1], r2x = links[1][0], r2z = links[1][1];
    double m1 = p->m1, m2 = p->m2, i1 = p->I1, i2 = p->I2;
    double q1 = m1 * (r1z * f1x - r1x * f1z) + i1 * h1 + m2 * (r2z * f2x - r2x * f2z)
                + i2 * h2;
    /* Link 2 about joint 2: rho = r2 - l1 d1 = lc2 d12. */
    double rho_x = r2x + p->l1 * arm_sin(q[0], domain_error);
    double rho_z = r2z + p->l1 * arm_cos(q[0], domain_error);
    double q2 = m2 * (rho_z * f2x - rho_x * f2z) + i2 * h2;
    out[0] = -q1;
    out[1] = -q2;
}

void arm_base_reaction_wrench(const double q[2], const double dq[2], const double ddq[2],
                              const struct ArmParameters *p, const ArmBase *base,
                              const double tau_ext[2], double force[3], double moment[3],
                              int *domain_error) {
    double gx = base->g_b[0], gy = base->g_b[1], gz = base->g_b[2];
    double aox = base->a_o[0], aoy = base->a_o[1], aoz = base->a_o[2];
    double wx = base->w[0], wy = base->w[1], wz = base->w[2];
    double dwx = base->dw[0], dwy = base->dw[1], dwz = base->dw[2];
    double ex = aox - gx, ey = aoy - gy, ez = aoz - gz;
    double wxx = wx * wx, wyy = wy * wy, wzz = wz * wz;
    double fx_t = 0.0, fy_t = 0.0, fz_t = 0.0, mx_t = 0.0, my_t = 0.0, mz_t = 0.0;
    double links[2][10];
    const double masses[2] = {p->m1, p->m2}, inertias[2] = {p->I1, p->I2};
    arm_base_link_states(q, dq, ddq, p, links[0], links[1], domain_error);
    for (int i = 0; i < 2; i++) {
        double rx = links[i][0], rz = links[i][1], vx = links[i][2], vz = links[i][3];
        double ax = links[i][4], az = links[i][5], dx = links[i][6], dz = links[i][7];
        double dth = links[i][8], ddth = links[i][9];
        double m = masses[i], inertia = inertias[i];
        /* m (A - g_b): a_O - g_b + dw x r + w x (w x r) + 2 w x dr + ddr */
        double fx = m * (ex + dwy * rz - (wyy + wzz) * rx + wx * wz * rz + 2.0 * wy * vz + ax);
        double fy = m * (ey + dwz * rx - dwx * rz + wy * (wz * rz + wx * rx)
                         + 2.0 * (wz * vx - wx * vz));
        double fz = m * (ez - dwy * rx + wx * wz * rx - (wxx + wyy) * rz - 2.0 * wy * vx + az);
        /* dH of the rod: W = w + dth y, dW = dw + ddth y + w x (dth y) */
        double big_wy = wy + dth;
        double dwx_l = dwx - wz * dth, dwy_l = dwy + ddth, dwz_l = dwz + wx * dth;
        double kd = dx * dwx_l + dz * dwz_l;
        double k = dx * wx + dz * wz;
        double hx = inertia * (dwx_l - dx * kd - k * big_wy * dz);
        double hy = inertia * (dwy_l - k * (wz * dx - wx * dz));
        double hz = inertia * (dwz_l - dz * kd + k * big_wy * dx);
        fx_t += fx;
        fy_t += fy;
        fz_t += fz;
        /* r x f with r = (rx, 0, rz) */
        mx_t += -rz * fy + hx;
        my_t += rz * fx - rx * fz + hy;
        mz_t += rx * fy + hz;
    }
    force[0] = -fx_t;
    force[1] = -fy_t;
    force[2] = -fz_t;
    moment[0] = -mx_t;
    moment[1] = -(my_t + tau_ext[0]);
    moment[2] = -mz_t;
}
