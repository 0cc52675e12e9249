/* cam_cosim_fmus.models.cable_manipulator in C: the cable-driven two-link arm, Spong's
 * flexible-joint model (paper eq. 11-12), or rigid joints (eq. 13).
 *
 * What the manipulator FMU uses: ArmParameters (its validation and derived constants),
 * gravity_vector, accelerations, step, equilibrium_state and end_effector, with the private
 * helpers they call (_accel, _accel_rigid, _saturate, _rigid_step, _moving_base_step).
 *
 * Conventions (see the Python module): the arm plane is the body x-z plane, origin at
 * joint 1; q1 is link 1's angle from the downward vertical, q2 link 2's relative to link 1,
 * both positive about body +y. tau_ext sits on the left-hand side of eq. (11) (a load
 * torque, positive opposes positive motion); u is the motor torque reflected to the joint
 * side (N.m), saturated at +-u_max; tau_m, a load on the motor side of the cables (left-hand
 * side of eq. 12, positive opposes positive qm), is subtracted after the saturation.
 * State x = (q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2) in rad and rad/s.
 */
#ifndef CAM_MODELS_CABLE_MANIPULATOR_H
#define CAM_MODELS_CABLE_MANIPULATOR_H

#include "arm_base.h"
#include "pymath.h"

#define ARM_STATE_SIZE 8

/* ArmParameters (SI units): link masses m (kg), lengths l (m), centre-of-mass distances
 * lc (m), link inertias I about their centre of mass (kg.m^2), motor inertias J (kg.m^2)
 * and damping D (N.m.s/rad) on the joint side, cable stiffness Ks (N.m/rad) and damping Kd
 * (N.m.s/rad), gravity g (m/s^2, along body -z), torque limit u_max (N.m), largest RK4
 * step h_max (s), rigid joints (eq. 13). c is ArmParameters._c, the derived constants of
 * the hot path: (a1, a2, a3, g1, g2, 1/J1, 1/J2, D1, D2, Ks1, Ks2, Kd1, Kd2). */
typedef struct ArmParameters {
    double m1, m2, l1, l2, lc1, lc2, I1, I2, J1, J2, D1, D2, Ks1, Ks2, Kd1, Kd2, g, u_max,
        h_max;
    int rigid;
    double c[13];
} ArmParameters;

/* ArmParameters.__post_init__: validates the fields (set by the caller) and fills c.
 * Nonzero with the ValueError's message where Python raises. */
int arm_parameters_init(ArmParameters *p, char error[CAM_ERROR_SIZE]);
/* DEFAULT_ARM (from the PY_cable_manipulator_DEFAULT_ARM_* constants). */
void arm_default(ArmParameters *p);

/* domain_error: see arm_base.h (math.sin of an infinite angle). */

/* gravity_vector(q, p): out = (G1, G2) (N.m). */
void arm_gravity_vector(const double q[2], const ArmParameters *p, double out[2],
                        int *domain_error);
/* accelerations(x, u, tau_ext, p, base, tau_m): out = (ddq1, ddq2, ddqm1, ddqm2)
 * (rad/s^2); base NULL is Python's base=None (at rest and level). tau_m (N.m, joint side)
 * is the load on the motor side of the cables, left-hand side of eq. (12), subtracted from
 * the saturated u (Python's default tau_m=(0.0, 0.0) is {0.0, 0.0}). */
void arm_accelerations(const double x[ARM_STATE_SIZE], const double u[2],
                       const double tau_ext[2], const ArmParameters *p, const ArmBase *base,
                       const double tau_m[2], double out[4], int *domain_error);
/* step(x, u1, u2, tau_ext1, tau_ext2, h_comm, p, base, tau_m): x_new (state at the end of
 * the step) and ddq (link accelerations at its end); tau_m as in arm_accelerations.
 * Nonzero with the message where Python raises ValueError: substep_count refusing h_comm,
 * or math.sin of an infinite angle (ARM_MATH_DOMAIN_ERROR; x_new and ddq are then
 * meaningless). x_new may alias x. */
int arm_step(const double x[ARM_STATE_SIZE], double u1, double u2, double tau_ext1,
             double tau_ext2, double h_comm, const ArmParameters *p, const ArmBase *base,
             const double tau_m[2], double x_new[ARM_STATE_SIZE], double ddq[2],
             char error[CAM_ERROR_SIZE]);
/* equilibrium_state(q1_0, q2_0, p): rest state with the cables pre-deflected. */
void arm_equilibrium_state(double q1_0, double q2_0, const ArmParameters *p,
                           double x[ARM_STATE_SIZE], int *domain_error);
/* end_effector(q, p): out = (x, z) (m), body axes, origin at joint 1. */
void arm_end_effector(const double q[2], const ArmParameters *p, double out[2],
                      int *domain_error);

#endif
