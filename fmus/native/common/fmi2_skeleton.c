/* The FMI 2.0 co-simulation layer every native cam-cosim FMU links (see cam_fmu.h).
 *
 * It mirrors what pythonfmu and fmus/fmu_base.py (CamFmu) do for the Python FMUs:
 * variables are read and written by value reference through the generated table
 * CAM_VARIABLES; parameters may be set in any phase (a tunable parameter between steps, a
 * fixed one before exitInitializationMode, where the model reads it); an unknown value
 * reference or a value of the wrong type is an error; fmi2Reset returns the instance to what
 * fmi2Instantiate made (pythonfmu re-creates the Python object); the FMU state holds the
 * variables and the model's internal state, byte for byte.
 *
 * One deliberate difference from pythonfmu: pythonfmu turns every Python exception into
 * fmi2Fatal (the instance is dead); here a meaningless parameter, a non-finite state or a
 * bad call is fmi2Error with the same message, and fmi2Reset makes the instance usable again.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cam_fmu.h"
#include "pymath.h"

#define N_VARIABLES (sizeof CAM_VARIABLES / sizeof CAM_VARIABLES[0])
#define STATE_MAGIC 0x43414d53u /* "CAMS" */

/* ------------------------------------------------------------------ helpers */

static void cam_log(CamInstance *c, fmi2Status status, const char *category,
                    const char *message) {
    if (c && c->callbacks.logger && (c->logging_on || status >= fmi2Error))
        c->callbacks.logger(c->callbacks.componentEnvironment, c->name, status, category,
                            "%s", message);
}

fmi2Status cam_fail(CamInstance *c, const char *format, ...) {
    char message[1024];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    cam_log(c, fmi2Error, "logStatusError", message);
    return fmi2Error;
}

static double *real_field(CamInstance *c, const CamVariable *var) {
    return (double *)((char *)&c->v + var->offset);
}

static fmi2Integer *integer_field(CamInstance *c, const CamVariable *var) {
    return (fmi2Integer *)((char *)&c->v + var->offset);
}

static void apply_starts(CamInstance *c) {
    for (size_t i = 0; i < N_VARIABLES; i++) {
        const CamVariable *var = &CAM_VARIABLES[i];
        if (var->type == CAM_REAL)
            *real_field(c, var) = var->start;
        else
            *integer_field(c, var) = (fmi2Integer)var->start;
    }
}

/* CamFmu._range_problem for every variable of v (CamFmu.check_range), the message prefixed. */
static fmi2Status check_variables(CamInstance *c, const CamVariables *v, const char *prefix) {
    char r1[PY_REPR_SIZE], r2[PY_REPR_SIZE];
    for (size_t i = 0; i < N_VARIABLES; i++) {
        const CamVariable *var = &CAM_VARIABLES[i];
        const char *field = (const char *)v + var->offset;
        double x;
        if (var->type == CAM_REAL) {
            memcpy(&x, field, sizeof x);
            if (!isfinite(x))
                return cam_fail(c, "%s%s = %s is not finite", prefix, var->name,
                                py_repr(x, r1));
        } else {
            fmi2Integer n;
            memcpy(&n, field, sizeof n);
            x = (double)n;
        }
        /* Python prints the value with repr and the bound with str: an Integer's as an
         * integer, a Real's as a float. */
        if (var->type == CAM_REAL) py_repr(x, r1); else snprintf(r1, sizeof r1, "%.0f", x);
        if (var->has_min && x < var->min) {
            if (var->type == CAM_REAL) py_repr(var->min, r2);
            else snprintf(r2, sizeof r2, "%.0f", var->min);
            return cam_fail(c, "%s%s = %s is below its minimum %s", prefix, var->name, r1, r2);
        }
        if (var->has_max && x > var->max) {
            if (var->type == CAM_REAL) py_repr(var->max, r2);
            else snprintf(r2, sizeof r2, "%.0f", var->max);
            return cam_fail(c, "%s%s = %s is above its maximum %s", prefix, var->name, r1, r2);
        }
    }
    return fmi2OK;
}

fmi2Status cam_check_range(CamInstance *c) { return check_variables(c, &c->v, ""); }

fmi2Status cam_check_finite(CamInstance *c, const char *name, const double *x, size_t n) {
    char r[PY_REPR_SIZE];
    for (size_t i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return cam_fail(c, "restored state: %s[%zu] = %s is not finite", name, i,
                            py_repr(x[i], r));
    return fmi2OK;
}

static const CamVariable *lookup(CamInstance *c, fmi2ValueReference vr, CamType type,
                                 const char *function) {
    if (vr >= N_VARIABLES) {
        cam_fail(c, "%s: no variable with valueReference=%u", function, (unsigned)vr);
        return NULL;
    }
    if (CAM_VARIABLES[vr].type != type) {
        cam_fail(c, "%s: variable with valueReference=%u (%s) is not of type %s", function,
                 (unsigned)vr, CAM_VARIABLES[vr].name, type == CAM_REAL ? "Real" : "Integer");
        return NULL;
    }
    return &CAM_VARIABLES[vr];
}

/* ------------------------------------------------------------------ FMI: inquiry, logging */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    (void)n; (void)categories;
    if (!comp) return fmi2Error;
    ((CamInstance *)comp)->logging_on = on ? 1 : 0;
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: lifecycle */

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *callbacks,
                              fmi2Boolean visible, fmi2Boolean logging_on) {
    (void)resources; (void)visible;
    if (!name || type != fmi2CoSimulation || !guid || strcmp(guid, MODEL_GUID) != 0) {
        if (callbacks && callbacks->logger)
            callbacks->logger(callbacks->componentEnvironment, name, fmi2Error,
                              "logStatusError", "%s",
                              type != fmi2CoSimulation
                                  ? "only co-simulation is supported"
                                  : "the GUID does not match this FMU's model description");
        return NULL;
    }
    CamInstance *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->state = calloc(1, MODEL_STATE_SIZE ? MODEL_STATE_SIZE : 1);
    c->name = malloc(strlen(name) + 1);
    if (!c->state || !c->name) {
        free(c->state);
        free(c->name);
        free(c);
        return NULL;
    }
    strcpy(c->name, name);
    if (callbacks) c->callbacks = *callbacks;
    c->logging_on = logging_on ? 1 : 0;
    apply_starts(c);
    model_init(c);
    c->phase = CAM_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    CamInstance *c = comp;
    if (!c) return;
    free(c->state);
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolerance_defined,
                               fmi2Real tolerance, fmi2Real start_time,
                               fmi2Boolean stop_time_defined, fmi2Real stop_time) {
    CamInstance *c = comp;
    (void)tolerance_defined; (void)tolerance; (void)stop_time_defined; (void)stop_time;
    if (!c) return fmi2Error;
    if (c->phase != CAM_INSTANTIATED)
        return cam_fail(c, "fmi2SetupExperiment is allowed only after fmi2Instantiate or "
                           "fmi2Reset");
    c->start_time = start_time;
    model_setup_experiment(c, start_time);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    CamInstance *c = comp;
    if (!c) return fmi2Error;
    if (c->phase != CAM_INSTANTIATED)
        return cam_fail(c, "fmi2EnterInitializationMode is allowed only once, after "
                           "fmi2Instantiate or fmi2Reset");
    c->phase = CAM_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    CamInstance *c = comp;
    if (!c) return fmi2Error;
    if (c->phase != CAM_INITIALIZATION)
        return cam_fail(c, "fmi2ExitInitializationMode without fmi2EnterInitializationMode");
    fmi2Status status = model_exit_initialization(c);
    c->phase = status <= fmi2Warning ? CAM_STEP : CAM_ERROR;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    CamInstance *c = comp;
    if (!c) return fmi2Error;
    c->phase = CAM_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    CamInstance *c = comp;
    if (!c) return fmi2Error;
    memset(c->state, 0, MODEL_STATE_SIZE);
    memset(&c->v, 0, sizeof c->v);
    apply_starts(c);
    c->start_time = 0.0;
    model_init(c);
    c->phase = CAM_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: get and set */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    CamInstance *c = comp;
    if (!c) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        const CamVariable *var = lookup(c, vr[i], CAM_REAL, "fmi2GetReal");
        if (!var) return fmi2Error;
        value[i] = *real_field(c, var);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    CamInstance *c = comp;
    if (!c) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        const CamVariable *var = lookup(c, vr[i], CAM_INTEGER, "fmi2GetInteger");
        if (!var) return fmi2Error;
        value[i] = *integer_field(c, var);
    }
    return fmi2OK;
}

static fmi2Status settable(CamInstance *c, const CamVariable *var, const char *function) {
    if (var->causality == CAM_OUTPUT)
        return cam_fail(c, "%s: %s is an output; outputs cannot be set", function, var->name);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    CamInstance *c = comp;
    if (!c) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        const CamVariable *var = lookup(c, vr[i], CAM_REAL, "fmi2SetReal");
        if (!var || settable(c, var, "fmi2SetReal") != fmi2OK) return fmi2Error;
        *real_field(c, var) = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    CamInstance *c = comp;
    if (!c) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        const CamVariable *var = lookup(c, vr[i], CAM_INTEGER, "fmi2SetInteger");
        if (!var || settable(c, var, "fmi2SetInteger") != fmi2OK) return fmi2Error;
        *integer_field(c, var) = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    (void)value;
    return n ? cam_fail(comp, "fmi2GetBoolean: variable with valueReference=%u is not of "
                              "type Boolean", (unsigned)vr[0]) : fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    (void)value;
    return n ? cam_fail(comp, "fmi2SetBoolean: variable with valueReference=%u is not of "
                              "type Boolean", (unsigned)vr[0]) : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    (void)value;
    return n ? cam_fail(comp, "fmi2GetString: variable with valueReference=%u is not of "
                              "type String", (unsigned)vr[0]) : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    (void)value;
    return n ? cam_fail(comp, "fmi2SetString: variable with valueReference=%u is not of "
                              "type String", (unsigned)vr[0]) : fmi2OK;
}

/* ------------------------------------------------------------------ FMI: stepping */

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real current_time, fmi2Real step_size,
                      fmi2Boolean no_set_prior) {
    CamInstance *c = comp;
    (void)no_set_prior;
    if (!c) return fmi2Error;
    if (c->phase != CAM_STEP)
        return cam_fail(c, "fmi2DoStep is allowed only after fmi2ExitInitializationMode "
                           "(and not after an error)");
    fmi2Status status = model_do_step(c, current_time, step_size);
    if (status > fmi2Warning) c->phase = CAM_ERROR;
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    return cam_fail(comp, "fmi2CancelStep: steps are never asynchronous here");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return n ? cam_fail(comp, "fmi2SetRealInputDerivatives: inputs cannot be interpolated "
                              "(canInterpolateInputs = false)") : fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return n ? cam_fail(comp, "fmi2GetRealOutputDerivatives: not provided "
                              "(maxOutputDerivativeOrder = 0)") : fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return cam_fail(comp, "fmi2GetDirectionalDerivative: not provided");
}

static fmi2Status no_status(fmi2Component comp, const char *function) {
    return cam_fail(comp, "%s: steps are never asynchronous, there is no pending status",
                    function);
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s,
                                fmi2Integer *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s,
                                fmi2Boolean *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s,
                               fmi2String *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetStringStatus");
}

/* ------------------------------------------------------------------ FMI: FMU state */

/* A saved state: a header naming the FMU and the sizes, then the variables, then the
 * model's internal state, then the phase and the start time. */
typedef struct {
    uint32_t magic;
    uint32_t variables_size;
    uint32_t state_size;
    char guid[40];
} StateHeader;

typedef struct {
    StateHeader header;
    CamVariables v;
    CamPhase phase;
    double start_time;
    /* MODEL_STATE_SIZE bytes follow */
} SavedState;

static size_t saved_size(void) { return sizeof(SavedState) + MODEL_STATE_SIZE; }

static void header_for_this_fmu(StateHeader *h) {
    memset(h, 0, sizeof *h);
    h->magic = STATE_MAGIC;
    h->variables_size = (uint32_t)sizeof(CamVariables);
    h->state_size = (uint32_t)MODEL_STATE_SIZE;
    strncpy(h->guid, MODEL_GUID, sizeof h->guid - 1);
}

static int header_matches(const StateHeader *h) {
    StateHeader own;
    header_for_this_fmu(&own);
    return memcmp(h, &own, sizeof own) == 0;
}

static void save_into(CamInstance *c, SavedState *s) {
    memset(s, 0, saved_size());
    header_for_this_fmu(&s->header);
    s->v = c->v;
    s->phase = c->phase;
    s->start_time = c->start_time;
    memcpy((char *)s + sizeof *s, c->state, MODEL_STATE_SIZE);
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    CamInstance *c = comp;
    if (!c || !state) return fmi2Error;
    SavedState *s = *state ? (SavedState *)*state : malloc(saved_size());
    if (!s) return cam_fail(c, "fmi2GetFMUstate: out of memory");
    save_into(c, s);
    *state = s;
    return fmi2OK;
}

/* Copy a saved state into an instance (the model's caches not yet rebuilt). */
static void put_state(CamInstance *c, const SavedState *s) {
    c->v = s->v;
    c->phase = s->phase;
    c->start_time = s->start_time;
    memcpy(c->state, (const char *)s + sizeof *s, MODEL_STATE_SIZE);
}

/* Whether a saved state (its header already checked) can be restored: the phase one of an
 * instance's, the start time finite, every variable as fmi2ExitInitializationMode checks it
 * (CamFmu._state_problem), and the model's internal state (model_state_restored: finite,
 * counters in range), tried on a scratch copy of the instance, so that nothing changes. */
static fmi2Status check_state(CamInstance *c, const SavedState *s) {
    char r[PY_REPR_SIZE];
    int phase;
    memcpy(&phase, &s->phase, sizeof phase);
    if (phase < (int)CAM_INSTANTIATED || phase > (int)CAM_TERMINATED)
        return cam_fail(c, "restored state: phase %d is not one of an instance", phase);
    if (!isfinite(s->start_time))
        return cam_fail(c, "restored state: start time %s s is not finite",
                        py_repr(s->start_time, r));
    fmi2Status status = check_variables(c, &s->v, "restored state: ");
    if (status != fmi2OK) return status;
    CamInstance scratch = *c;
    scratch.state = malloc(MODEL_STATE_SIZE ? MODEL_STATE_SIZE : 1);
    if (!scratch.state) return cam_fail(c, "restored state: out of memory");
    put_state(&scratch, s);
    status = model_state_restored(&scratch);
    free(scratch.state);
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    CamInstance *c = comp;
    const SavedState *s = state;
    if (!c) return fmi2Error;
    if (!s || !header_matches(&s->header))
        return cam_fail(c, "fmi2SetFMUstate: not a state of this FMU");
    fmi2Status status = check_state(c, s);
    if (status > fmi2Warning) return status;
    put_state(c, s);
    return model_state_restored(c);
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    (void)comp;
    if (state) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    (void)state;
    if (!comp || !size) return fmi2Error;
    *size = saved_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    CamInstance *c = comp;
    if (!c || !state) return fmi2Error;
    if (size < saved_size())
        return cam_fail(c, "fmi2SerializeFMUstate: %zu bytes given, %zu needed", size,
                        saved_size());
    memcpy(bytes, state, saved_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    CamInstance *c = comp;
    if (!c || !state) return fmi2Error;
    if (!bytes || size != saved_size() || !header_matches((const StateHeader *)bytes))
        return cam_fail(c, "fmi2DeSerializeFMUstate: not a serialized state of this FMU");
    void *s = malloc(saved_size());
    if (!s) return cam_fail(c, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(s, bytes, saved_size());   /* aligned for the checks, whatever bytes is */
    fmi2Status status = check_state(c, s);
    if (status > fmi2Warning) {
        free(s);
        return status;
    }
    if (*state) {
        /* As fmi2GetFMUstate: a state this FMU returned before is overwritten in place
         * (the host frees it once, with fmi2FreeFMUstate), never freed here. */
        memcpy(*state, s, saved_size());
        free(s);
    } else {
        *state = s;
    }
    return fmi2OK;
}
