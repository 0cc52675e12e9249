/* cam_cosim_fmus.models.integrators in C, function by function, in the same operation order. */
#include <math.h>
#include <stdio.h>

#include "cam_constants.h"
#include "integrators.h"

int substep_count(double h_comm, double h_max, long *count, char error[CAM_ERROR_SIZE]) {
    char r[PY_REPR_SIZE], r2[PY_REPR_SIZE];
    if (!(h_max > 0.0)) {
        snprintf(error, CAM_ERROR_SIZE, "h_max must be > 0, got %s", py_repr(h_max, r));
        return -1;
    }
    if (!(h_comm >= 0.0 && isfinite(h_comm))) {
        snprintf(error, CAM_ERROR_SIZE, "communication step must be finite and >= 0, got %s",
                 py_repr(h_comm, r));
        return -1;
    }
    double x = h_comm / h_max * (1.0 - PY_integrators_SLACK);
    if (!(x <= (double)PY_integrators_MAX_SUBSTEPS)) {
        snprintf(error, CAM_ERROR_SIZE, "communication step %s s needs more than %llu "
                 "internal steps of h_max = %s s, the most one step may take",
                 py_repr(h_comm, r), (unsigned long long)PY_integrators_MAX_SUBSTEPS,
                 py_repr(h_max, r2));
        return -1;
    }
    double n = ceil(x);
    *count = n < 1.0 ? 1 : (long)n;
    return 0;
}

void rk4_step(Derivative f, const void *context, double *x, int n, double h) {
    double k1[RK4_MAX_STATE], k2[RK4_MAX_STATE], k3[RK4_MAX_STATE], k4[RK4_MAX_STATE];
    double y[RK4_MAX_STATE];
    f(x, k1, context);
    double h2 = 0.5 * h;
    for (int i = 0; i < n; i++) y[i] = x[i] + h2 * k1[i];
    f(y, k2, context);
    for (int i = 0; i < n; i++) y[i] = x[i] + h2 * k2[i];
    f(y, k3, context);
    for (int i = 0; i < n; i++) y[i] = x[i] + h * k3[i];
    f(y, k4, context);
    double h6 = h / 6.0;
    for (int i = 0; i < n; i++) x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
}

int rk4_integrate(Derivative f, const void *context, double *x, int n, double h_comm,
                  double h_max, Projection project, char error[CAM_ERROR_SIZE]) {
    long steps;
    if (substep_count(h_comm, h_max, &steps, error) != 0) return -1;
    double h = h_comm / (double)steps;
    for (long i = 0; i < steps; i++) {
        rk4_step(f, context, x, n, h);
        if (project) project(x, context);
    }
    return 0;
}
