/* cam_cosim_fmus.models.flight_reference in C: take-off-to-hover reference for the quadrotor.
 *
 * The altitude reference climbs from z = 0 to z_hover along the quintic
 * s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = (t - t_takeoff)/T_climb clipped to [0, 1];
 * x, y and the yaw psi are held. Inertial frame, z up; m, rad, s.
 */
#ifndef CAM_MODELS_FLIGHT_REFERENCE_H
#define CAM_MODELS_FLIGHT_REFERENCE_H

#include "pymath.h"

/* FlightReferenceParameters: held x, y (m) and yaw psi (rad); hover altitude z_hover (m,
 * >= 0); climb start t_takeoff (s) and duration T_climb (s, > 0). */
typedef struct {
    double x_hold, y_hold, psi_hold, z_hover, t_takeoff, T_climb;
} FlightReferenceParameters;

/* The tuple (x_ref, y_ref, z_ref, psi_ref, vz_ref, az_ref): m, m, m, rad, m/s, m/s^2. */
typedef struct {
    double x_ref, y_ref, z_ref, psi_ref, vz_ref, az_ref;
} FlightReferenceOutput;

/* DEFAULT_FLIGHT_REFERENCE: the documented default parameter set. */
extern const FlightReferenceParameters DEFAULT_FLIGHT_REFERENCE;

/* FlightReferenceParameters(...) with its __post_init__ checks: returns nonzero (message in
 * error) where Python raises ValueError, else fills out. */
int flight_reference_parameters(double x_hold, double y_hold, double psi_hold, double z_hover,
                                double t_takeoff, double T_climb,
                                FlightReferenceParameters *out, char error[CAM_ERROR_SIZE]);
/* flight_reference: the reference at time t (s). */
void flight_reference(double t, const FlightReferenceParameters *p, FlightReferenceOutput *out);

#endif
