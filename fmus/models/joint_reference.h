/* cam_cosim_fmus.models.joint_reference in C: step and cycloidal joint reference trajectories.
 *
 * Every function gives (q_ref, dq_ref, ddq_ref) in (rad, rad/s, rad/s2) at time t (s); the
 * step's derivatives are zero (its impulse is not representable). Switching instants are
 * compared with the tolerance PY_joint_reference_TIME_TOLERANCE.
 */
#ifndef CAM_MODELS_JOINT_REFERENCE_H
#define CAM_MODELS_JOINT_REFERENCE_H

#include "pymath.h"

/* The tuple (q_ref, dq_ref, ddq_ref): rad, rad/s, rad/s2. */
typedef struct {
    double q_ref, dq_ref, ddq_ref;
} JointReferenceSample;

/* step_reference: q0 before t_step (s), qf from t_step on; rates zero. */
void step_reference(double t, double q0, double qf, double t_step, JointReferenceSample *out);
/* cycloidal_reference: q0 at t0 to qf at t0 + duration (s). Returns nonzero (message in
 * error) if duration is not positive, where Python raises ValueError. */
int cycloidal_reference(double t, double q0, double qf, double t0, double duration,
                        JointReferenceSample *out, char error[CAM_ERROR_SIZE]);
/* joint_reference: mode 0 step (t_step), 1 cycloidal (t0, duration). Returns nonzero
 * (message in error) on an unknown mode or a non-positive cycloidal duration. */
int joint_reference(double t, long mode, double q0, double qf, double t_step, double t0,
                    double duration, JointReferenceSample *out, char error[CAM_ERROR_SIZE]);

#endif
