/* cam_cosim_fmus.models.autopilot in C, function by function, in the same operation order.
 *
 * See autopilot.h and the Python module's docstring: position PIDs (derivative on the
 * measured velocity) give a desired acceleration, its horizontal part is tilt-limited and
 * turned into roll/pitch set-points, attitude PIDs give torques, and the inverse mixer of
 * quadrotor.c the rotor commands. Below z_landed the integrators are frozen, a level
 * attitude is commanded and the yaw error is ignored.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "autopilot.h"
#include "cam_constants.h"
#include "quadrotor.h"

/* math.pi */
#define MATH_PI 0x1.921fb54442d18p+1

void autopilot_default_parameters(AutopilotParameters *p) {
    p->kp_x = PY_autopilot_DEFAULT_AUTOPILOT_kp_x;
    p->ki_x = PY_autopilot_DEFAULT_AUTOPILOT_ki_x;
    p->kd_x = PY_autopilot_DEFAULT_AUTOPILOT_kd_x;
    p->kp_y = PY_autopilot_DEFAULT_AUTOPILOT_kp_y;
    p->ki_y = PY_autopilot_DEFAULT_AUTOPILOT_ki_y;
    p->kd_y = PY_autopilot_DEFAULT_AUTOPILOT_kd_y;
    p->kp_z = PY_autopilot_DEFAULT_AUTOPILOT_kp_z;
    p->ki_z = PY_autopilot_DEFAULT_AUTOPILOT_ki_z;
    p->kd_z = PY_autopilot_DEFAULT_AUTOPILOT_kd_z;
    p->kp_phi = PY_autopilot_DEFAULT_AUTOPILOT_kp_phi;
    p->ki_phi = PY_autopilot_DEFAULT_AUTOPILOT_ki_phi;
    p->kd_phi = PY_autopilot_DEFAULT_AUTOPILOT_kd_phi;
    p->kp_theta = PY_autopilot_DEFAULT_AUTOPILOT_kp_theta;
    p->ki_theta = PY_autopilot_DEFAULT_AUTOPILOT_ki_theta;
    p->kd_theta = PY_autopilot_DEFAULT_AUTOPILOT_kd_theta;
    p->kp_psi = PY_autopilot_DEFAULT_AUTOPILOT_kp_psi;
    p->ki_psi = PY_autopilot_DEFAULT_AUTOPILOT_ki_psi;
    p->kd_psi = PY_autopilot_DEFAULT_AUTOPILOT_kd_psi;
    p->m_est = PY_autopilot_DEFAULT_AUTOPILOT_m_est;
    p->Ixx_est = PY_autopilot_DEFAULT_AUTOPILOT_Ixx_est;
    p->Iyy_est = PY_autopilot_DEFAULT_AUTOPILOT_Iyy_est;
    p->Izz_est = PY_autopilot_DEFAULT_AUTOPILOT_Izz_est;
    p->k_t = PY_autopilot_DEFAULT_AUTOPILOT_k_t;
    p->k_m = PY_autopilot_DEFAULT_AUTOPILOT_k_m;
    p->l = PY_autopilot_DEFAULT_AUTOPILOT_l;
    p->w_min = PY_autopilot_DEFAULT_AUTOPILOT_w_min;
    p->w_max = PY_autopilot_DEFAULT_AUTOPILOT_w_max;
    p->g = PY_autopilot_DEFAULT_AUTOPILOT_g;
    p->tilt_max = PY_autopilot_DEFAULT_AUTOPILOT_tilt_max;
    p->a_int_max = PY_autopilot_DEFAULT_AUTOPILOT_a_int_max;
    p->alpha_int_max = PY_autopilot_DEFAULT_AUTOPILOT_alpha_int_max;
    p->z_landed = PY_autopilot_DEFAULT_AUTOPILOT_z_landed;
}

#define N_FIELDS 32

int autopilot_parameters_check(const AutopilotParameters *p, char error[CAM_ERROR_SIZE]) {
    /* fields(self), in order */
    static const char *const names[N_FIELDS] = {
        "kp_x", "ki_x", "kd_x", "kp_y", "ki_y", "kd_y", "kp_z", "ki_z", "kd_z",
        "kp_phi", "ki_phi", "kd_phi", "kp_theta", "ki_theta", "kd_theta",
        "kp_psi", "ki_psi", "kd_psi", "m_est", "Ixx_est", "Iyy_est", "Izz_est",
        "k_t", "k_m", "l", "w_min", "w_max", "g", "tilt_max", "a_int_max",
        "alpha_int_max", "z_landed"};
    const double values[N_FIELDS] = {
        p->kp_x, p->ki_x, p->kd_x, p->kp_y, p->ki_y, p->kd_y, p->kp_z, p->ki_z, p->kd_z,
        p->kp_phi, p->ki_phi, p->kd_phi, p->kp_theta, p->ki_theta, p->kd_theta,
        p->kp_psi, p->ki_psi, p->kd_psi, p->m_est, p->Ixx_est, p->Iyy_est, p->Izz_est,
        p->k_t, p->k_m, p->l, p->w_min, p->w_max, p->g, p->tilt_max, p->a_int_max,
        p->alpha_int_max, p->z_landed};
    /* indices of ("m_est", "Ixx_est", "Iyy_est", "Izz_est", "k_t", "k_m", "l", "w_max") */
    static const int positive[8] = {18, 19, 20, 21, 22, 23, 24, 26};
    char r[PY_REPR_SIZE];
    for (int i = 0; i < N_FIELDS; i++) {
        const char *name = names[i];
        double v = values[i];
        if (!isfinite(v)) {
            snprintf(error, CAM_ERROR_SIZE, "autopilot parameter %s = %s is not a finite number",
                     name, py_repr(v, r));
            return -1;
        }
        /* f.name.startswith("k") and f.name[1] in "pid" */
        if (name[0] == 'k' && name[1] != '\0' && strchr("pid", name[1]) && v < 0.0) {
            snprintf(error, CAM_ERROR_SIZE, "autopilot gain %s must be >= 0, got %s", name,
                     py_repr(v, r));
            return -1;
        }
    }
    for (int j = 0; j < 8; j++) {
        if (!(values[positive[j]] > 0.0)) {
            snprintf(error, CAM_ERROR_SIZE, "autopilot parameter %s must be > 0",
                     names[positive[j]]);
            return -1;
        }
    }
    if (!quadrotor_mixer_invertible(p->k_t, p->l)) {
        char r2[PY_REPR_SIZE];
        snprintf(error, CAM_ERROR_SIZE, "autopilot parameters k_t = %s and l = %s are too "
                 "small: the inverse mixer divides by sqrt(1/2) k_t l, which is 0",
                 py_repr(p->k_t, r), py_repr(p->l, r2));
        return -1;
    }
    if (!(0.0 < p->tilt_max && p->tilt_max < 0.5 * MATH_PI)) {
        snprintf(error, CAM_ERROR_SIZE, "tilt_max must lie in (0, pi/2)");
        return -1;
    }
    if (p->w_min < 0.0 || p->w_min > p->w_max) {
        snprintf(error, CAM_ERROR_SIZE, "need 0 <= w_min <= w_max");
        return -1;
    }
    if (py_min(py_min(py_min(p->a_int_max, p->alpha_int_max), p->g), p->z_landed) < 0.0) {
        snprintf(error, CAM_ERROR_SIZE, "a_int_max, alpha_int_max, g and z_landed must be >= 0");
        return -1;
    }
    return 0;
}

double autopilot_wrap_angle(double a) {
    return py_fmod(a + MATH_PI, 2.0 * MATH_PI) - MATH_PI;
}

/* _integrate: i + e h, clamped so that ki i stays within +-limit (if ki > 0). */
static double integrate(double i, double e, double h, double ki, double limit) {
    i += e * h;
    if (ki > 0.0) {
        double bound = limit / ki;
        i = i > bound ? bound : (i < -bound ? -bound : i);
    }
    return i;
}

int autopilot_step(double state[AUTOPILOT_N_STATE], const double ref[6], const double meas[12],
                   double h, const AutopilotParameters *p, double w_out[4], double info[6],
                   char error[CAM_ERROR_SIZE]) {
    double x_ref = ref[0], y_ref = ref[1], z_ref = ref[2], psi_ref = ref[3],
           vz_ref = ref[4], az_ref = ref[5];
    double x = meas[0], y = meas[1], z = meas[2], vx = meas[3], vy = meas[4], vz = meas[5],
           phi = meas[6], theta = meas[7], psi = meas[8], wx = meas[9], wy = meas[10],
           wz = meas[11];
    double ix = state[0], iy = state[1], iz = state[2], iphi = state[3], itheta = state[4],
           ipsi = state[5];
    double g = p->g;

    /* math.cos and math.sin of an infinite angle raise ValueError. */
    if (isinf(psi) || isinf(phi) || isinf(theta)) {
        snprintf(error, CAM_ERROR_SIZE, "math domain error");
        return -1;
    }

    int landed = z < p->z_landed;
    double hi = landed ? 0.0 : h;
    double ex = x_ref - x, ey = y_ref - y, ez = z_ref - z;
    ix = integrate(ix, ex, hi, p->ki_x, p->a_int_max);
    iy = integrate(iy, ey, hi, p->ki_y, p->a_int_max);
    iz = integrate(iz, ez, hi, p->ki_z, p->a_int_max);
    double ax, ay;
    if (landed) {
        ax = ay = 0.0;
    } else {
        ax = p->kp_x * ex + p->ki_x * ix - p->kd_x * vx;
        ay = p->kp_y * ey + p->ki_y * iy - p->kd_y * vy;
    }
    double az = az_ref + p->kp_z * ez + p->ki_z * iz + p->kd_z * (vz_ref - vz);

    /* Never ask for less than 10 % of g upwards: the thrust cannot pull down, and the tilt
     * limit below needs a positive vertical component. */
    double gz = py_max(g + az, 0.1 * g);
    double cpsi = cos(psi), spsi = sin(psi);
    double axb = cpsi * ax + spsi * ay;
    double ayb = -spsi * ax + cpsi * ay;
    double ah = sqrt(axb * axb + ayb * ayb);
    double ah_max = gz * tan(p->tilt_max);
    if (ah > ah_max) {
        axb *= ah_max / ah;
        ayb *= ah_max / ah;
    }
    double theta_d = atan2(axb, gz);
    double phi_d = atan2(-ayb, sqrt(axb * axb + gz * gz));

    double tilt = cos(phi) * cos(theta);
    double tilt_floor = py_pow(cos(p->tilt_max), 2.0);
    double U1 = p->m_est * gz / (tilt > tilt_floor ? tilt : tilt_floor);

    double ephi = phi_d - phi;
    double etheta = theta_d - theta;
    double epsi = landed ? 0.0 : autopilot_wrap_angle(psi_ref - psi);
    iphi = integrate(iphi, ephi, hi, p->ki_phi, p->alpha_int_max);
    itheta = integrate(itheta, etheta, hi, p->ki_theta, p->alpha_int_max);
    ipsi = integrate(ipsi, epsi, hi, p->ki_psi, p->alpha_int_max);
    double Ixx = p->Ixx_est, Iyy = p->Iyy_est, Izz = p->Izz_est;
    double U2 = Ixx * (p->kp_phi * ephi + p->ki_phi * iphi - p->kd_phi * wx)
                - (Iyy - Izz) * wy * wz;
    double U3 = Iyy * (p->kp_theta * etheta + p->ki_theta * itheta - p->kd_theta * wy)
                - (Izz - Ixx) * wx * wz;
    double U4 = Izz * (p->kp_psi * epsi + p->ki_psi * ipsi - p->kd_psi * wz)
                - (Ixx - Iyy) * wx * wy;

    quadrotor_inverse_mixer(U1, U2, U3, U4, p->k_t, p->k_m, p->l, p->w_min, p->w_max, w_out);
    state[0] = ix, state[1] = iy, state[2] = iz;
    state[3] = iphi, state[4] = itheta, state[5] = ipsi;
    info[0] = U1, info[1] = U2, info[2] = U3, info[3] = U4;
    info[4] = phi_d, info[5] = theta_d;
    return 0;
}
