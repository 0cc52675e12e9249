/* cam_cosim_fmus.models.integrators in C: fixed-step RK4 over whole internal steps. */
#ifndef CAM_MODELS_INTEGRATORS_H
#define CAM_MODELS_INTEGRATORS_H

#include "pymath.h"

/* The largest state an integrator here takes (the quadrotor's is 16). */
#define RK4_MAX_STATE 32

/* dx = f(x) for n states; context carries the held inputs and parameters. */
typedef void (*Derivative)(const double *x, double *dx, const void *context);
/* Applied to the state after every internal step (may be NULL). */
typedef void (*Projection)(double *x, const void *context);

/* substep_count(h_comm, h_max): ceil(h_comm/h_max*(1 - 1e-9)), at least 1 and at most
 * MAX_SUBSTEPS; nonzero return with the message where the Python function raises
 * ValueError. */
int substep_count(double h_comm, double h_max, long *count, char error[CAM_ERROR_SIZE]);
/* rk4_step(f, x, h): x is replaced by the state after the step. */
void rk4_step(Derivative f, const void *context, double *x, int n, double h);
/* rk4_integrate(f, x, h_comm, h_max, project): x is replaced by the state at the end. */
int rk4_integrate(Derivative f, const void *context, double *x, int n, double h_comm,
                  double h_max, Projection project, char error[CAM_ERROR_SIZE]);

#endif
