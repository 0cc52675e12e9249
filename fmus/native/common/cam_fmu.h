/* The shared FMI 2.0 co-simulation layer of cam-cosim's native FMUs (the C twins).
 *
 * This is the C side of fmus/fmu_base.py (CamFmu): one skeleton, fmi2_skeleton.c,
 * implements every FMI function once (the state machine, get/set by value reference, FMU
 * state save/restore/serialize, error reporting), and each model file <name>.c holds only
 * what its pythonfmu adapter in fmus/<name>.py holds: what __init__ computes beyond the
 * declarations, exit_initialization_mode, do_step, setup_experiment and on_state_restored.
 *
 * The variables are not declared here: cam_variables.h is generated at build time from the
 * pythonfmu adapter's own declarations (src/cam_cosim/fmi/native_interface.py), with
 *   - CamVariables: a struct with one field per FMU variable, named as in Python, so that
 *     the model reads c->v.kp where the adapter reads self.kp;
 *   - CAM_VARIABLES[]: value reference, name, type, causality, variability, start, min, max;
 *   - PY_<module>_<NAME>: every numeric module constant of cam_cosim_fmus.models and fmu_base,
 *     as an exact hex-float literal, so that no constant is kept twice.
 */
#ifndef CAM_FMU_H
#define CAM_FMU_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"

typedef enum { CAM_REAL, CAM_INTEGER } CamType;
typedef enum { CAM_PARAMETER, CAM_INPUT, CAM_OUTPUT } CamCausality;

typedef struct {
    const char *name;
    CamType type;
    CamCausality causality;
    size_t offset;          /* of the field in CamVariables */
    double start;           /* an Integer's start as a double (exact below 2^53) */
    int has_min;
    double min;
    int has_max;
    double max;
} CamVariable;

#include "cam_variables.h"

typedef enum {
    CAM_INSTANTIATED, CAM_INITIALIZATION, CAM_STEP, CAM_TERMINATED, CAM_ERROR
} CamPhase;

typedef struct CamInstance {
    CamVariables v;             /* the FMU variables, by name */
    void *state;                /* the model's internal state, MODEL_STATE_SIZE bytes */
    CamPhase phase;
    double start_time;
    char *name;
    fmi2CallbackFunctions callbacks;
    int logging_on;
} CamInstance;

/* Provided by each model file. */
extern const size_t MODEL_STATE_SIZE;
/* What the adapter's __init__ does after declaring its variables (the variables already
 * hold their start values; the state is zeroed). Also run by fmi2Reset.
 * model_state_restored (CamFmu.on_state_restored) checks the internal state just restored
 * (fmi2Error if it is bad: the skeleton then keeps the instance as it was) and rebuilds what
 * is cached from it or from the parameters. */
void model_init(CamInstance *c);
void model_setup_experiment(CamInstance *c, double start_time);
fmi2Status model_exit_initialization(CamInstance *c);
fmi2Status model_do_step(CamInstance *c, double current_time, double step_size);
fmi2Status model_state_restored(CamInstance *c);

/* Provided by the skeleton. */
/* CamFmu.fail: log an error (category logStatusError) and return fmi2Error. */
fmi2Status cam_fail(CamInstance *c, const char *format, ...);
/* CamFmu.check_range: every variable within its declared min/max and finite. */
fmi2Status cam_check_range(CamInstance *c);
/* CamFmu.restored_vector's finiteness check of a restored internal vector x[0..n) called
 * name: fmi2Error with "restored state: name[i] = ... is not finite" at the first. */
fmi2Status cam_check_finite(CamInstance *c, const char *name, const double *x, size_t n);

#endif
