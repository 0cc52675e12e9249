/* Native twin of fmus/disturbance.py (CamDisturbance): zero / cosine / seeded Gaussian
 * torque, math in models/disturbance.c.
 *
 * Timing: the output at communication point t_k is the torque held over [t_k, t_k + h):
 * the cosine at t_k or noise sample k (k counts steps from the start and is the only
 * internal state). do_step(t, h) sets the output for t + h and sample k + 1;
 * initialization sets sample 0 at the start time. */
#include <math.h>

#include "cam_fmu.h"
#include "disturbance.h"

typedef struct {
    double start_time;          /* CamDisturbance._start_time (s) */
    int64_t k;                  /* CamDisturbance._k: index of the current interval */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* CamDisturbance._evaluate: publish the torque for interval S->k, which starts at t (s). */
static fmi2Status evaluate(CamInstance *c, double t) {
    char error[CAM_ERROR_SIZE];
    double tau;
    if (disturbance_torque(t, S->k, c->v.mode, c->v.amplitude, c->v.omega, c->v.phase,
                           c->v.offset, c->v.sigma, c->v.seed, c->v.clip, c->v.t_on, &tau,
                           error) != 0)
        return cam_fail(c, "t = %.9g s: %s", t, error);
    c->v.tau = tau;
    return fmi2OK;
}

void model_init(CamInstance *c) {
    S->start_time = 0.0;
    S->k = 0;
}

void model_setup_experiment(CamInstance *c, double start_time) { S->start_time = start_time; }

fmi2Status model_exit_initialization(CamInstance *c) {
    fmi2Status status = cam_check_range(c);
    if (status != fmi2OK) return status;
    S->k = 0;
    return evaluate(c, S->start_time);
}

fmi2Status model_do_step(CamInstance *c, double current_time, double step_size) {
    S->k += 1;
    return evaluate(c, current_time + step_size);
}

fmi2Status model_state_restored(CamInstance *c) {
    /* on_state_restored: the counter in range (it can then never overflow) */
    char error[CAM_ERROR_SIZE], r[PY_REPR_SIZE];
    if (!isfinite(S->start_time))
        return cam_fail(c, "restored state: start time %s s is not finite",
                        py_repr(S->start_time, r));
    if (disturbance_check_interval(S->k, error) != 0)
        return cam_fail(c, "restored state: %s", error);
    return fmi2OK;
}
