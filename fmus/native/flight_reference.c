/* Native twin of fmus/flight_reference.py (CamFlightReference): take-off-to-hover reference
 * for the quadrotor autopilot, math in models/flight_reference.c.
 *
 * The outputs after do_step(t, h) are the reference at t + h; after initialization, at the
 * start time. The parameters are fixed: they are read into S->p at exitInitializationMode
 * (and again when an FMU state is restored), as the adapter reads them into self._p. */
#include <math.h>

#include "cam_fmu.h"
#include "flight_reference.h"

typedef struct {
    FlightReferenceParameters p;    /* CamFlightReference._p */
    double start;                   /* CamFlightReference._start (s) */
} State;

const size_t MODEL_STATE_SIZE = sizeof(State);
#define S ((State *)c->state)

/* CamFlightReference._parameters: the parameter variables as FlightReferenceParameters. */
static fmi2Status parameters(CamInstance *c, FlightReferenceParameters *out) {
    char error[CAM_ERROR_SIZE];
    if (flight_reference_parameters(c->v.x_hold, c->v.y_hold, c->v.psi_hold, c->v.z_hover,
                                    c->v.t_takeoff, c->v.T_climb, out, error) != 0)
        return cam_fail(c, "%s", error);
    return fmi2OK;
}

/* CamFlightReference._publish: the outputs at time t (s). */
static void publish(CamInstance *c, double t) {
    FlightReferenceOutput r;
    flight_reference(t, &S->p, &r);
    c->v.x_ref = r.x_ref;
    c->v.y_ref = r.y_ref;
    c->v.z_ref = r.z_ref;
    c->v.psi_ref = r.psi_ref;
    c->v.vz_ref = r.vz_ref;
    c->v.az_ref = r.az_ref;
}

void model_init(CamInstance *c) {
    S->p = DEFAULT_FLIGHT_REFERENCE;
    S->start = 0.0;
    publish(c, 0.0);
}

void model_setup_experiment(CamInstance *c, double start_time) { S->start = start_time; }

fmi2Status model_exit_initialization(CamInstance *c) {
    fmi2Status status = cam_check_range(c);
    if (status != fmi2OK) return status;
    FlightReferenceParameters p;
    status = parameters(c, &p);
    if (status != fmi2OK) return status;
    S->p = p;
    publish(c, S->start);
    return fmi2OK;
}

fmi2Status model_do_step(CamInstance *c, double current_time, double step_size) {
    publish(c, current_time + step_size);
    return fmi2OK;
}

/* on_state_restored: self._p = self._parameters(); a refusal fails fmi2SetFMUstate, as
 * Python's does, and S->p is left as it was (as the Python assignment leaves self._p). */
fmi2Status model_state_restored(CamInstance *c) {
    char r[PY_REPR_SIZE];
    if (!isfinite(S->start))
        return cam_fail(c, "restored state: start time %s s is not finite",
                        py_repr(S->start, r));
    FlightReferenceParameters p;
    fmi2Status status = parameters(c, &p);
    if (status == fmi2OK) S->p = p;
    return status;
}
