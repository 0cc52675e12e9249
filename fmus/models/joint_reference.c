/* cam_cosim_fmus.models.joint_reference in C, function by function, in the same operation order
 * (see joint_reference.h and the Python module). */
#include <math.h>
#include <stdio.h>

#include "cam_constants.h"
#include "joint_reference.h"

void step_reference(double t, double q0, double qf, double t_step, JointReferenceSample *out) {
    out->q_ref = t >= t_step - PY_joint_reference_TIME_TOLERANCE ? qf : q0;
    out->dq_ref = 0.0;
    out->ddq_ref = 0.0;
}

int cycloidal_reference(double t, double q0, double qf, double t0, double duration,
                        JointReferenceSample *out, char error[CAM_ERROR_SIZE]) {
    char r[PY_REPR_SIZE];
    if (!(duration > 0.0)) {
        snprintf(error, CAM_ERROR_SIZE, "cycloidal duration must be positive, got %s",
                 py_repr(duration, r));
        return -1;
    }
    double tau = (t - t0) / duration;
    if (tau <= 0.0) {
        out->q_ref = q0;
        out->dq_ref = 0.0;
        out->ddq_ref = 0.0;
        return 0;
    }
    if (tau >= 1.0) {
        out->q_ref = qf;
        out->dq_ref = 0.0;
        out->ddq_ref = 0.0;
        return 0;
    }
    double dist = qf - q0;
    double angle = PY_joint_reference_TWO_PI * tau;
    out->q_ref = q0 + dist * (tau - sin(angle) / PY_joint_reference_TWO_PI);
    out->dq_ref = dist / duration * (1.0 - cos(angle));
    out->ddq_ref = dist * PY_joint_reference_TWO_PI / (duration * duration) * sin(angle);
    return 0;
}

int joint_reference(double t, long mode, double q0, double qf, double t_step, double t0,
                    double duration, JointReferenceSample *out, char error[CAM_ERROR_SIZE]) {
    if (mode == 0) {
        step_reference(t, q0, qf, t_step, out);
        return 0;
    }
    if (mode == 1)
        return cycloidal_reference(t, q0, qf, t0, duration, out, error);
    /* "[0, 1]" is sorted(MODES) */
    snprintf(error, CAM_ERROR_SIZE, "joint reference mode must be one of [0, 1], got %ld",
             mode);
    return -1;
}
