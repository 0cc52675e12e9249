/* cam_cosim_fmus.models.quadrotor in C: 6-DOF quadrotor with an X rotor mixer, paper eq. (1)-(10).
 *
 * Frames and signs are the Python module's: inertial z up (gravity along -z), body x
 * forward, y left, z up along the thrust; ZYX Euler angles (phi, theta, psi); rotor 1 rear
 * left, 2 rear right, 3 front right, 4 front left (1 and 3 counter-clockwise). The state is
 * x = (x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz, w1, w2, w3, w4)
 * (m, m/s, rad, rad/s body rates, rotor speeds rad/s).
 *
 * The Python names are kept with a "quadrotor_" prefix (all model files are linked into one
 * library): quadrotor_mixer is mixer, quadrotor_step is step, and so on.
 */
#ifndef CAM_MODELS_QUADROTOR_H
#define CAM_MODELS_QUADROTOR_H

#include "pymath.h"

/* Length of the quadrotor state. */
#define QUADROTOR_N_STATE 16
/* Length of outputs(x). */
#define QUADROTOR_N_OUTPUTS 12

/* QuadrotorParameters (SI units), fields in the dataclass's order. */
typedef struct {
    double m;           /* total mass (kg) */
    double Ixx, Iyy, Izz; /* principal inertias (kg.m^2) */
    double k_t;         /* thrust coefficient (N.s^2/rad^2): thrust k_t w^2 */
    double k_m;         /* drag-torque coefficient (N.m.s^2/rad^2): torque k_m w^2 */
    double l;           /* centre of mass to rotor (m) */
    double w_min, w_max; /* rotor speed command limits (rad/s) */
    double tau_rotor;   /* rotor speed time constant (s); 0: ideal rotors */
    double g;           /* gravitational acceleration (m/s^2) */
    double h_max;       /* largest internal RK4 step (s) */
} QuadrotorParameters;

/* DEFAULT_QUADROTOR. */
void quadrotor_default_parameters(QuadrotorParameters *p);
/* QuadrotorParameters.__post_init__: 0 if p is valid, else nonzero with the ValueError's
 * message in error. */
int quadrotor_parameters_check(const QuadrotorParameters *p, char error[CAM_ERROR_SIZE]);

/* mixer: U = (U1 thrust (N) along body +z, U2 roll, U3 pitch, U4 yaw torques (N.m)) from the
 * rotor speeds (rad/s), eq. (8). */
void quadrotor_mixer(double w1, double w2, double w3, double w4, double k_t, double k_m,
                     double l, double U[4]);
/* inverse_mixer: rotor speeds w (rad/s) within [w_min, w_max] that produce (U1..U4), with
 * roll/pitch first, then thrust, then yaw kept when they cannot all be met. */
/* mixer_invertible: whether the inverse mixer can divide by sqrt(1/2) k_t l (not 0). */
int quadrotor_mixer_invertible(double k_t, double l);
void quadrotor_inverse_mixer(double U1, double U2, double U3, double U4, double k_t,
                             double k_m, double l, double w_min, double w_max, double w[4]);
/* hover_speed: sqrt(m g / (4 k_t)) (rad/s). */
double quadrotor_hover_speed(const QuadrotorParameters *p);
/* thrust_to_weight: 4 k_t w_max^2 / (m g). */
double quadrotor_thrust_to_weight(const QuadrotorParameters *p);

/* derivatives: dx/dt with w_cmd (rad/s, already limited), f_ext (N, inertial) and m_ext
 * (N.m, body) held. *domain_error is set to 1 where Python's math.sin/cos would raise
 * ValueError (an infinite angle); it is never cleared here. */
void quadrotor_derivatives(const double x[QUADROTOR_N_STATE], const double w_cmd[4],
                           const double f_ext[3], const double m_ext[3],
                           const QuadrotorParameters *p, double dx[QUADROTOR_N_STATE],
                           int *domain_error);
/* step: x is advanced over h_comm (s) with ceil(h_comm / h_max) RK4 steps and the ground
 * constraint; w_cmd is limited to [w_min, w_max] here. Nonzero with the message in error
 * where Python raises ValueError (x is then unspecified). */
int quadrotor_step(double x[QUADROTOR_N_STATE], const double w_cmd[4], const double f_ext[3],
                   const double m_ext[3], double h_comm, const QuadrotorParameters *p,
                   char error[CAM_ERROR_SIZE]);
/* initial_state: level, at rest at (x0, y0, z0) (m) with yaw psi0 (rad) and rotor speeds
 * w0 (rad/s, limited); nonzero with the message if z0 < 0. */
int quadrotor_initial_state(double x0, double y0, double z0, double psi0, const double w0[4],
                            const QuadrotorParameters *p, double x[QUADROTOR_N_STATE],
                            char error[CAM_ERROR_SIZE]);
/* outputs: the first 12 states (x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz). */
void quadrotor_outputs(const double x[QUADROTOR_N_STATE], double out[QUADROTOR_N_OUTPUTS]);

#endif
