/* cam_cosim_fmus.models.autopilot in C: cascaded PID autopilot for the quadrotor, position (outer)
 * and attitude (inner) loops, rotor commands through the inverse mixer of quadrotor.h.
 *
 * Frames and signs are those of quadrotor.h (inertial z up; body x forward, y left, z up;
 * ZYX Euler angles). Gains are per unit mass or inertia: position kp (1/s^2), ki (1/s^3),
 * kd (1/s); attitude the same units on angles. The Python names carry an "autopilot_"
 * prefix here (all model files are linked into one library).
 */
#ifndef CAM_MODELS_AUTOPILOT_H
#define CAM_MODELS_AUTOPILOT_H

#include "pymath.h"

/* AutopilotParameters, fields in the dataclass's order. */
typedef struct {
    double kp_x, ki_x, kd_x, kp_y, ki_y, kd_y, kp_z, ki_z, kd_z; /* position loop gains */
    double kp_phi, ki_phi, kd_phi, kp_theta, ki_theta, kd_theta, kp_psi, ki_psi, kd_psi;
    double m_est;                       /* mass estimate (kg) */
    double Ixx_est, Iyy_est, Izz_est;   /* inertia estimates (kg.m^2) */
    double k_t, k_m, l;                 /* mixer constants (N.s^2/rad^2, N.m.s^2/rad^2, m) */
    double w_min, w_max;                /* rotor speed command limits (rad/s) */
    double g;                           /* gravitational acceleration (m/s^2) */
    double tilt_max;                    /* largest commanded tilt (rad), in (0, pi/2) */
    double a_int_max;                   /* bound on a position integrator's part (m/s^2) */
    double alpha_int_max;               /* bound on an attitude integrator's part (rad/s^2) */
    double z_landed;                    /* below this altitude (m) the vehicle is landed */
} AutopilotParameters;

/* AutopilotState: integrals of the errors in x, y, z (m.s) and phi, theta, psi (rad.s);
 * INITIAL_STATE is all zeros. */
#define AUTOPILOT_N_STATE 6

/* DEFAULT_AUTOPILOT. */
void autopilot_default_parameters(AutopilotParameters *p);
/* AutopilotParameters.__post_init__: 0 if valid, else nonzero with the message. */
int autopilot_parameters_check(const AutopilotParameters *p, char error[CAM_ERROR_SIZE]);
/* wrap_angle: a (rad) wrapped to [-pi, pi). */
double autopilot_wrap_angle(double a);
/* autopilot_step: one controller sample.
 *   state  error integrals (x, y, z, phi, theta, psi), updated in place
 *   ref    (x_ref, y_ref, z_ref, psi_ref, vz_ref, az_ref) (m, rad, m/s, m/s^2)
 *   meas   (x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz) (m, m/s, rad, rad/s)
 *   h      sample time (s) the errors are integrated over (0: no integration)
 *   w      rotor speed commands (rad/s)
 *   info   (U1, U2, U3, U4, phi_d, theta_d) (N, N.m, rad)
 * Nonzero with "math domain error" where Python's math.cos/sin would raise (an infinite
 * angle); state, w and info are then left unchanged. */
int autopilot_step(double state[AUTOPILOT_N_STATE], const double ref[6], const double meas[12],
                   double h, const AutopilotParameters *p, double w[4], double info[6],
                   char error[CAM_ERROR_SIZE]);

#endif
