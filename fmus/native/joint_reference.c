/* Native twin of fmus/joint_reference.py (CamJointReference): step / cycloidal joint
 * reference, math in models/joint_reference.c.
 *
 * Timing: the outputs at communication point t_k are the reference at t_k: do_step(t, h)
 * sets them to the value at t + h, initialization to the value at the start time. */
#include <math.h>

#include "cam_fmu.h"
#include "joint_reference.h"

typedef struct {
    double start_time;          /* CamJointReference._start_time (s) */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* CamJointReference._evaluate: publish the reference at time t (s). */
static fmi2Status evaluate(CamInstance *c, double t) {
    char error[CAM_ERROR_SIZE];
    JointReferenceSample r;
    if (joint_reference(t, c->v.mode, c->v.q0, c->v.qf, c->v.t_step, c->v.t0, c->v.duration,
                        &r, error) != 0)
        return cam_fail(c, "t = %.9g s: %s", t, error);
    c->v.q_ref = r.q_ref;
    c->v.dq_ref = r.dq_ref;
    c->v.ddq_ref = r.ddq_ref;
    return fmi2OK;
}

void model_init(CamInstance *c) { S->start_time = 0.0; }

void model_setup_experiment(CamInstance *c, double start_time) { S->start_time = start_time; }

fmi2Status model_exit_initialization(CamInstance *c) {
    fmi2Status status = cam_check_range(c);
    if (status != fmi2OK) return status;
    return evaluate(c, S->start_time);
}

fmi2Status model_do_step(CamInstance *c, double current_time, double step_size) {
    return evaluate(c, current_time + step_size);
}

fmi2Status model_state_restored(CamInstance *c) {
    char r[PY_REPR_SIZE];
    if (!isfinite(S->start_time))
        return cam_fail(c, "restored state: start time %s s is not finite",
                        py_repr(S->start_time, r));
    return fmi2OK;
}
