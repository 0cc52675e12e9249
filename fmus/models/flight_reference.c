/* cam_cosim_fmus.models.flight_reference in C, function by function, in the same operation order
 * (see flight_reference.h and the Python module). */
#include <math.h>
#include <stdio.h>

#include "cam_constants.h"
#include "flight_reference.h"

const FlightReferenceParameters DEFAULT_FLIGHT_REFERENCE = {
    PY_flight_reference_DEFAULT_FLIGHT_REFERENCE_x_hold,
    PY_flight_reference_DEFAULT_FLIGHT_REFERENCE_y_hold,
    PY_flight_reference_DEFAULT_FLIGHT_REFERENCE_psi_hold,
    PY_flight_reference_DEFAULT_FLIGHT_REFERENCE_z_hover,
    PY_flight_reference_DEFAULT_FLIGHT_REFERENCE_t_takeoff,
    PY_flight_reference_DEFAULT_FLIGHT_REFERENCE_T_climb,
};

int flight_reference_parameters(double x_hold, double y_hold, double psi_hold, double z_hover,
                                double t_takeoff, double T_climb,
                                FlightReferenceParameters *out, char error[CAM_ERROR_SIZE]) {
    /* __post_init__, fields in declaration order */
    const char *names[] = {"x_hold", "y_hold", "psi_hold", "z_hover", "t_takeoff", "T_climb"};
    const double values[] = {x_hold, y_hold, psi_hold, z_hover, t_takeoff, T_climb};
    char r[PY_REPR_SIZE];
    for (int i = 0; i < 6; i++) {
        if (!isfinite(values[i])) {
            snprintf(error, CAM_ERROR_SIZE, "flight reference parameter %s = %s is not finite",
                     names[i], py_repr(values[i], r));
            return -1;
        }
    }
    if (z_hover < 0.0) {
        snprintf(error, CAM_ERROR_SIZE,
                 "z_hover must be >= 0 (the vehicle starts on the ground)");
        return -1;
    }
    if (!(T_climb > 0.0)) {
        snprintf(error, CAM_ERROR_SIZE, "T_climb must be > 0");
        return -1;
    }
    out->x_hold = x_hold;
    out->y_hold = y_hold;
    out->psi_hold = psi_hold;
    out->z_hover = z_hover;
    out->t_takeoff = t_takeoff;
    out->T_climb = T_climb;
    return 0;
}

void flight_reference(double t, const FlightReferenceParameters *p, FlightReferenceOutput *out) {
    double s, ds, dds;
    double tau = (t - p->t_takeoff) / p->T_climb;
    if (tau <= 0.0) {
        s = ds = dds = 0.0;
    } else if (tau >= 1.0) {
        s = 1.0;
        ds = 0.0;
        dds = 0.0;
    } else {
        double t2 = tau * tau;
        s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2);
        ds = 30.0 * t2 * py_pow(1.0 - tau, 2.0);
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
    }
    double zh = p->z_hover, T = p->T_climb;
    out->x_ref = p->x_hold;
    out->y_ref = p->y_hold;
    out->z_ref = zh * s;
    out->psi_ref = p->psi_hold;
    out->vz_ref = zh * ds / T;
    out->az_ref = zh * dds / (T * T);
}
