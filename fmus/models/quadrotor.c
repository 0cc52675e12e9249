/* cam_cosim_fmus.models.quadrotor in C, function by function, in the same operation order.
 *
 * See quadrotor.h and the Python module's docstring for the frames, the state and the
 * ground model. Where Python's math.sin or math.cos would raise ValueError ("math domain
 * error", an infinite angle), the C functions compute on (with NaN) and report it at the end
 * of the step, which ends the same way: the step fails with that message.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cam_constants.h"
#include "integrators.h"
#include "quadrotor.h"

/* ---------------------------------------------------------------------------- parameters */

void quadrotor_default_parameters(QuadrotorParameters *p) {
    p->m = PY_quadrotor_DEFAULT_QUADROTOR_m;
    p->Ixx = PY_quadrotor_DEFAULT_QUADROTOR_Ixx;
    p->Iyy = PY_quadrotor_DEFAULT_QUADROTOR_Iyy;
    p->Izz = PY_quadrotor_DEFAULT_QUADROTOR_Izz;
    p->k_t = PY_quadrotor_DEFAULT_QUADROTOR_k_t;
    p->k_m = PY_quadrotor_DEFAULT_QUADROTOR_k_m;
    p->l = PY_quadrotor_DEFAULT_QUADROTOR_l;
    p->w_min = PY_quadrotor_DEFAULT_QUADROTOR_w_min;
    p->w_max = PY_quadrotor_DEFAULT_QUADROTOR_w_max;
    p->tau_rotor = PY_quadrotor_DEFAULT_QUADROTOR_tau_rotor;
    p->g = PY_quadrotor_DEFAULT_QUADROTOR_g;
    p->h_max = PY_quadrotor_DEFAULT_QUADROTOR_h_max;
}

int quadrotor_parameters_check(const QuadrotorParameters *p, char error[CAM_ERROR_SIZE]) {
    /* fields(self), in order */
    const char *names[] = {"m", "Ixx", "Iyy", "Izz", "k_t", "k_m", "l", "w_min", "w_max",
                           "tau_rotor", "g", "h_max"};
    const double values[] = {p->m, p->Ixx, p->Iyy, p->Izz, p->k_t, p->k_m, p->l, p->w_min,
                             p->w_max, p->tau_rotor, p->g, p->h_max};
    /* indices of ("m", "Ixx", "Iyy", "Izz", "k_t", "k_m", "l", "w_max", "h_max") */
    const int positive[] = {0, 1, 2, 3, 4, 5, 6, 8, 11};
    /* indices of ("w_min", "tau_rotor", "g") */
    const int nonnegative[] = {7, 9, 10};
    char r[PY_REPR_SIZE];
    for (int i = 0; i < 12; i++) {
        if (!isfinite(values[i])) {
            snprintf(error, CAM_ERROR_SIZE, "quadrotor parameter %s = %s is not a finite number",
                     names[i], py_repr(values[i], r));
            return -1;
        }
    }
    for (int j = 0; j < 9; j++) {
        int i = positive[j];
        if (!(values[i] > 0.0)) {
            snprintf(error, CAM_ERROR_SIZE, "quadrotor parameter %s must be > 0, got %s",
                     names[i], py_repr(values[i], r));
            return -1;
        }
    }
    for (int j = 0; j < 3; j++) {
        int i = nonnegative[j];
        if (values[i] < 0.0) {
            snprintf(error, CAM_ERROR_SIZE, "quadrotor parameter %s must be >= 0, got %s",
                     names[i], py_repr(values[i], r));
            return -1;
        }
    }
    if (p->w_min > p->w_max) {
        snprintf(error, CAM_ERROR_SIZE, "w_min must not exceed w_max");
        return -1;
    }
    return 0;
}

/* ---------------------------------------------------------------------------- mixer */

void quadrotor_mixer(double w1, double w2, double w3, double w4, double k_t, double k_m,
                     double l, double U[4]) {
    double s1 = w1 * w1, s2 = w2 * w2, s3 = w3 * w3, s4 = w4 * w4;
    double b = PY_quadrotor_SQRT1_2 * k_t * l;
    U[0] = k_t * (s1 + s2 + s3 + s4);
    U[1] = b * (s1 - s2 - s3 + s4);
    U[2] = b * (s1 + s2 - s3 - s4);
    U[3] = k_m * (-s1 + s2 - s3 + s4);
}

int quadrotor_mixer_invertible(double k_t, double l) {
    return PY_quadrotor_SQRT1_2 * k_t * l != 0.0;
}

void quadrotor_inverse_mixer(double U1, double U2, double U3, double U4, double k_t,
                             double k_m, double l, double w_min, double w_max, double w[4]) {
    double t = U1 / k_t;
    double r = U2 / (PY_quadrotor_SQRT1_2 * k_t * l);
    double p = U3 / (PY_quadrotor_SQRT1_2 * k_t * l);
    double y = 0.25 * U4 / k_m;
    double lo = w_min * w_min, hi = w_max * w_max;
    /* Squared speeds for thrust, roll and pitch; the yaw part adds (-y, +y, -y, +y). */
    double b1 = 0.25 * (t + r + p), b2 = 0.25 * (t - r + p);
    double b3 = 0.25 * (t - r - p), b4 = 0.25 * (t + r - p);
    double s[4] = {b1 - y, b2 + y, b3 - y, b4 + y};
    double s_min = py_min(py_min(py_min(s[0], s[1]), s[2]), s[3]);
    double s_max = py_max(py_max(py_max(s[0], s[1]), s[2]), s[3]);
    if (lo <= s_min && s_max <= hi) {
        for (int i = 0; i < 4; i++) w[i] = sqrt(s[i]);
        return;
    }
    /* Feasible collective offsets for a yaw fraction k: L(k) <= c <= U(k), where rotors 1,
     * 3 (yaw part -k y) and rotors 2, 4 (+k y) each contribute one line:
     *   L(k) = max(la + k y, lb - k y),  U(k) = min(ua + k y, ub - k y). */
    double la = lo - py_min(b1, b3), lb = lo - py_min(b2, b4);
    double ua = hi - py_max(b1, b3), ub = hi - py_max(b2, b4);
    double candidates[12];
    int n = 0;
    candidates[n++] = 0.0;
    candidates[n++] = 1.0;
    if (y != 0.0) {
        const double pair[4] = {lb - la, ub - ua, ub - la, lb - ua};
        for (int i = 0; i < 4; i++) candidates[n++] = pair[i] / (2.0 * y);
        const double crossing[4] = {-la, lb, -ua, ub}; /* low or high crossing c = 0 */
        for (int i = 0; i < 4; i++) candidates[n++] = crossing[i] / y;
        const double mid[2] = {-(la + ua), lb + ub}; /* the mid-range offset crossing c = 0 */
        for (int i = 0; i < 2; i++) candidates[n++] = mid[i] / (2.0 * y);
    }
    /* Rank the candidates by (range overshoot, |c|, -k), comparing with a tolerance; for
     * feasible points the overshoot is 0 and c is the feasible offset closest to 0. */
    double tol = 1e-12 * hi;
    int have_best = 0;
    double b_over = 0.0, b_c = 0.0, b_k = 0.0;
    for (int i = 0; i < n; i++) {
        double k = candidates[i];
        if (!(0.0 <= k && k <= 1.0)) continue;
        double low = py_max(la + k * y, lb - k * y);
        double high = py_min(ua + k * y, ub - k * y);
        double over, c;
        if (low > high + tol) {
            over = low - high;
            c = 0.5 * (low + high);
        } else {
            over = 0.0;
            c = low > 0.0 ? low : (high < 0.0 ? high : 0.0);
        }
        if (!have_best) {
            have_best = 1;
            b_over = over, b_c = c, b_k = k;
            continue;
        }
        if (over < b_over - tol) {
            b_over = over, b_c = c, b_k = k;
        } else if (over <= b_over + tol) {
            if (fabs(c) < fabs(b_c) - tol || (fabs(c) <= fabs(b_c) + tol && k > b_k))
                b_over = over, b_c = c, b_k = k;
        }
    }
    /* 0.0 and 1.0 are always candidates, so there is a best. */
    double c = b_c, k = b_k;
    double yk = k * y;
    s[0] = b1 + c - yk;
    s[1] = b2 + c + yk;
    s[2] = b3 + c - yk;
    s[3] = b4 + c + yk;
    /* Clipping also removes rounding an ulp outside the limits (sqrt needs v >= 0). */
    for (int i = 0; i < 4; i++) {
        double v = s[i];
        w[i] = sqrt(v > hi ? hi : (v < lo ? lo : v));
    }
}

double quadrotor_hover_speed(const QuadrotorParameters *p) {
    return sqrt(p->m * p->g / (4.0 * p->k_t));
}

double quadrotor_thrust_to_weight(const QuadrotorParameters *p) {
    return 4.0 * p->k_t * p->w_max * p->w_max / (p->m * p->g);
}

/* ---------------------------------------------------------------------------- dynamics */

/* _forces: thrust direction terms and net vertical force. */
typedef struct {
    double U[4];
    double bx, by, bz, fz_net;
    double sphi, cphi, sth, cth;
} Forces;

/* math.sin(a) / math.cos(a) raise ValueError for an infinite a. */
static void angle_domain(double a, int *domain_error) {
    if (isinf(a)) *domain_error = 1;
}

static void forces(const double *x, const double f_ext[3], const QuadrotorParameters *p,
                   Forces *f, int *domain_error) {
    double phi = x[6], theta = x[7], psi = x[8];
    angle_domain(phi, domain_error);
    angle_domain(theta, domain_error);
    angle_domain(psi, domain_error);
    double sphi = sin(phi), cphi = cos(phi);
    double sth = sin(theta), cth = cos(theta);
    double spsi = sin(psi), cpsi = cos(psi);
    double w1 = x[12], w2 = x[13], w3 = x[14], w4 = x[15];
    quadrotor_mixer(w1, w2, w3, w4, p->k_t, p->k_m, p->l, f->U);
    /* Third column of R_IB (eq. 7): the body z axis in inertial coordinates. */
    f->bx = cphi * sth * cpsi + sphi * spsi;
    f->by = cphi * sth * spsi - sphi * cpsi;
    f->bz = cphi * cth;
    f->fz_net = f->bz * f->U[0] + f_ext[2] - p->m * p->g;
    f->sphi = sphi, f->cphi = cphi, f->sth = sth, f->cth = cth;
}

static int grounded(const double *x, double fz_net) {
    return x[2] <= 0.0 && x[5] <= 0.0 && fz_net <= 0.0;
}

void quadrotor_derivatives(const double x[QUADROTOR_N_STATE], const double w_cmd[4],
                           const double f_ext[3], const double m_ext[3],
                           const QuadrotorParameters *p, double dx[QUADROTOR_N_STATE],
                           int *domain_error) {
    Forces f;
    forces(x, f_ext, p, &f, domain_error);
    double wx = x[9], wy = x[10], wz = x[11];
    if (p->tau_rotor > 0.0) {
        double k = 1.0 / p->tau_rotor;
        dx[12] = (w_cmd[0] - x[12]) * k;
        dx[13] = (w_cmd[1] - x[13]) * k;
        dx[14] = (w_cmd[2] - x[14]) * k;
        dx[15] = (w_cmd[3] - x[15]) * k;
    } else {
        dx[12] = dx[13] = dx[14] = dx[15] = 0.0;
    }
    double tq = wy * f.sphi + wz * f.cphi;
    dx[6] = wx + tq * f.sth / f.cth;
    dx[7] = wy * f.cphi - wz * f.sphi;
    dx[8] = tq / f.cth;
    dx[0] = x[3];
    dx[1] = x[4];
    dx[2] = x[5];
    if (grounded(x, f.fz_net)) {
        dx[3] = dx[4] = dx[5] = 0.0;
        dx[9] = dx[10] = dx[11] = 0.0;
        return;
    }
    double im = 1.0 / p->m;
    dx[3] = (f.bx * f.U[0] + f_ext[0]) * im;
    dx[4] = (f.by * f.U[0] + f_ext[1]) * im;
    dx[5] = f.fz_net * im;
    double Ixx = p->Ixx, Iyy = p->Iyy, Izz = p->Izz;
    dx[9] = ((Iyy - Izz) * wy * wz + f.U[1] + m_ext[0]) / Ixx;
    dx[10] = ((Izz - Ixx) * wx * wz + f.U[2] + m_ext[1]) / Iyy;
    dx[11] = ((Ixx - Iyy) * wx * wy + f.U[3] + m_ext[2]) / Izz;
}

/* What step's lambdas close over: the held inputs and the parameters. */
typedef struct {
    const double *w_cmd, *f_ext, *m_ext;
    const QuadrotorParameters *p;
    int domain_error;
} StepContext;

static void step_derivative(const double *x, double *dx, const void *context) {
    StepContext *s = (StepContext *)context;
    quadrotor_derivatives(x, s->w_cmd, s->f_ext, s->m_ext, s->p, dx, &s->domain_error);
}

/* _ground_projection */
static void ground_projection(double *x, const void *context) {
    StepContext *s = (StepContext *)context;
    double z = x[2], vz = x[5];
    if (z > 0.0) return;
    x[2] = 0.0;
    if (vz < 0.0) x[5] = 0.0;
    Forces f;
    forces(x, s->f_ext, s->p, &f, &s->domain_error);
    if (grounded(x, f.fz_net)) {
        x[3] = x[4] = x[5] = 0.0;
        x[9] = x[10] = x[11] = 0.0;
    }
}

/* _limit */
static double limit(double w, double lo, double hi) {
    return w > hi ? hi : (w < lo ? lo : w);
}

int quadrotor_step(double x[QUADROTOR_N_STATE], const double w_cmd_in[4],
                   const double f_ext[3], const double m_ext[3], double h_comm,
                   const QuadrotorParameters *p, char error[CAM_ERROR_SIZE]) {
    double lo = p->w_min, hi = p->w_max;
    double w_cmd[4] = {limit(w_cmd_in[0], lo, hi), limit(w_cmd_in[1], lo, hi),
                       limit(w_cmd_in[2], lo, hi), limit(w_cmd_in[3], lo, hi)};
    if (p->tau_rotor == 0.0) memcpy(x + 12, w_cmd, sizeof w_cmd);
    StepContext context = {w_cmd, f_ext, m_ext, p, 0};
    if (rk4_integrate(step_derivative, &context, x, QUADROTOR_N_STATE, h_comm, p->h_max,
                      ground_projection, error) != 0)
        return -1;
    if (context.domain_error) {
        snprintf(error, CAM_ERROR_SIZE, "math domain error");
        return -1;
    }
    return 0;
}

int quadrotor_initial_state(double x0, double y0, double z0, double psi0, const double w0[4],
                            const QuadrotorParameters *p, double x[QUADROTOR_N_STATE],
                            char error[CAM_ERROR_SIZE]) {
    if (z0 < 0.0) {
        char r[PY_REPR_SIZE];
        snprintf(error, CAM_ERROR_SIZE,
                 "z0 = %s: the vehicle cannot start below the ground", py_repr(z0, r));
        return -1;
    }
    x[0] = x0, x[1] = y0, x[2] = z0;
    x[3] = x[4] = x[5] = 0.0;
    x[6] = x[7] = 0.0;
    x[8] = psi0;
    x[9] = x[10] = x[11] = 0.0;
    for (int i = 0; i < 4; i++) x[12 + i] = limit(w0[i], p->w_min, p->w_max);
    return 0;
}

void quadrotor_outputs(const double x[QUADROTOR_N_STATE], double out[QUADROTOR_N_OUTPUTS]) {
    memcpy(out, x, QUADROTOR_N_OUTPUTS * sizeof(double));
}
