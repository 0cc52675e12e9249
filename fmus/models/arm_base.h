/* cam_cosim_fmus.models.arm_base in C: the arm on a moving base (the scalar forms the FMU uses).
 *
 * The arm's links move in the body x-z plane, their joints turning about body +y, joint 1
 * at the mount point O. The base (the quadrotor body) moves: a_O is the inertial
 * acceleration of O, w and dw the body's angular velocity and acceleration, g_b gravity,
 * all in body coordinates. Each link is a slender rod. What is here: cross, _link_states
 * (link_states), base_forces (the generalized forces the moving base puts on the joints,
 * N.m, on the right-hand side of the joint equations) and reaction_wrench (the force and
 * the moment about O the arm exerts on the body). The vector reference forms
 * (link_kinematics, _link_terms, base_forces_vector, reaction_wrench_vector, _add) are
 * not used by the FMU and not mirrored.
 */
#ifndef CAM_MODELS_ARM_BASE_H
#define CAM_MODELS_ARM_BASE_H

#include <math.h>

#include "pymath.h"

/* math.sin and math.cos: CPython raises ValueError("math domain error") for an infinite
 * argument, where libm returns NaN. These return libm's value and then set *domain_error
 * (sticky: never cleared here), so that a caller fails with ARM_MATH_DOMAIN_ERROR where
 * the Python function raises. Every function below that takes domain_error sets it where
 * its Python twin would raise that ValueError. */
#define ARM_MATH_DOMAIN_ERROR "math domain error"
static inline double arm_sin(double x, int *domain_error) {
    if (isinf(x)) *domain_error = 1;
    return sin(x);
}
static inline double arm_cos(double x, int *domain_error) {
    if (isinf(x)) *domain_error = 1;
    return cos(x);
}

/* cable_manipulator.ArmParameters (defined in cable_manipulator.h): only l1, lc1, lc2, m1,
 * m2, I1, I2 and g are read here. */
struct ArmParameters;

/* Base: (g_b, a_O, w, dw), each a 3-vector in body coordinates (m/s^2, m/s^2, rad/s,
 * rad/s^2): gravity, inertial acceleration of the mount point, body angular velocity and
 * acceleration. */
typedef struct {
    double g_b[3];
    double a_o[3];
    double w[3];
    double dw[3];
} ArmBase;

/* cross(a, b): out = a x b (out may not alias a or b). */
void arm_base_cross(const double a[3], const double b[3], double out[3]);

/* _link_states(q, dq, ddq, p): per link (rx, rz, vx, vz, ax, az, dx, dz, dth, ddth) in body
 * coordinates from O (m, m/s, m/s^2, unit direction, rad/s, rad/s^2). */
void arm_base_link_states(const double q[2], const double dq[2], const double ddq[2],
                          const struct ArmParameters *p, double link1[10], double link2[10],
                          int *domain_error);

/* base_forces(q, dq, p, base): out = generalized forces (N.m) of the moving base on the
 * joints beside the planar model (zero with the base at rest and level). */
void arm_base_forces(const double q[2], const double dq[2], const struct ArmParameters *p,
                     const ArmBase *base, double out[2], int *domain_error);

/* reaction_wrench(q, dq, ddq, p, base, tau_ext): force (N, on the body, at O) and moment
 * (N.m, on the body, about O) the arm exerts on the body, body coordinates. */
void arm_base_reaction_wrench(const double q[2], const double dq[2], const double ddq[2],
                              const struct ArmParameters *p, const ArmBase *base,
                              const double tau_ext[2], double force[3], double moment[3],
                              int *domain_error);

#endif
