/* A joint PID controller as an FMI 2.0 co-simulation FMU written in C, without pythonfmu.
 *
 * The test suite builds it (tests/fmi/test_foreign_fmus.py) against the FMI 2.0 headers that
 * fmpy ships and drops it into Case B's controller slots through the scenario alone. It is
 * the same law and discretisation as cam_cosim_fmus.models.pid (see that module's docstring):
 *
 *     w_k   = tf/(tf+h) w_{k-1} + (q_k - q_{k-1})/(tf+h)      (w_0 = 0)
 *     u_k   = kp e_k + I_k + kd (dq_ref_k - rate_k) + kff ddq_ref_k,  e = q_ref - q
 *     tau_k = clamp(u_k, -tau_max, tau_max)
 *     I_{k+1} = I_k + ki h e_k   unless saturated and e u > 0  (conditional integration)
 *
 * Value references: see modelDescription.xml written by the test (same order as VR_*).
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { VR_KP, VR_KI, VR_KD, VR_TF, VR_TAU_MAX, VR_KFF,          /* Real parameters */
       VR_Q_REF, VR_DQ_REF, VR_DDQ_REF, VR_Q, VR_DQ,             /* Real inputs */
       VR_TAU,                                                  /* Real output */
       N_REAL };
enum { VR_USE_DQ = 0, N_INTEGER };

typedef struct {
    double r[N_REAL];
    int use_dq;
    int started;            /* a sample has been taken since (re)initialisation */
    double integral, q_prev, w;
    fmi2CallbackFunctions cb;
    fmi2String name;
} Pid;

static const double START[N_REAL] = {10.0, 5.0, 0.6, 0.005, 5.0, 0.0,
                                     0.0, 0.0, 0.0, 0.0, 0.0, 0.0};

static void reset_state(Pid *p) {
    memcpy(p->r, START, sizeof START);
    p->use_dq = 0;
    p->started = 0;
    p->integral = p->q_prev = p->w = 0.0;
}

static fmi2Status fail(Pid *p, const char *message) {
    if (p && p->cb.logger)
        p->cb.logger(p->cb.componentEnvironment, p->name, fmi2Error, "logError", message);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || strcmp(guid, "{6c1d2a40-0c5a-4f1e-9a51-c0517d000001}") != 0)
        return NULL;
    Pid *p = calloc(1, sizeof *p);
    if (!p) return NULL;
    if (cb) p->cb = *cb;
    p->name = name;
    reset_state(p);
    return p;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)c; (void)tol_defined; (void)tol; (void)start; (void)stop_defined; (void)stop;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    reset_state((Pid *)c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    Pid *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL) return fail(p, "unknown Real value reference");
        value[i] = p->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    Pid *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL || vr[i] == VR_TAU) return fail(p, "cannot set this Real");
        if (vr[i] <= VR_TAU_MAX && vr[i] != VR_KFF && !(value[i] >= 0.0))
            return fail(p, "gains, tf and tau_max must be >= 0");
        p->r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    Pid *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_USE_DQ) return fail(p, "unknown Integer value reference");
        value[i] = p->use_dq;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    Pid *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_USE_DQ || (value[i] != 0 && value[i] != 1))
            return fail(p, "use_dq must be 0 or 1");
        p->use_dq = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    (void)vr; (void)value;
    return n ? fail(c, "no Boolean variables") : fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return n ? fail(c, "no Boolean variables") : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    (void)vr; (void)value;
    return n ? fail(c, "no String variables") : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    (void)vr; (void)value;
    return n ? fail(c, "no String variables") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    Pid *p = c;
    double *r = p->r;
    (void)t; (void)no_prior;
    if (!(h > 0.0)) return fail(p, "the step size must be positive");
    double tf = r[VR_TF];
    if (p->started) {
        p->w = tf / (tf + h) * p->w + 1.0 / (tf + h) * (r[VR_Q] - p->q_prev);
    } else {
        p->integral = 0.0;
        p->w = 0.0;
        p->started = 1;
    }
    double e = r[VR_Q_REF] - r[VR_Q];
    double rate = p->use_dq ? r[VR_DQ] : p->w;
    double u = r[VR_KP] * e + p->integral + r[VR_KD] * (r[VR_DQ_REF] - rate)
               + r[VR_KFF] * r[VR_DDQ_REF];
    double tau_max = r[VR_TAU_MAX];
    double tau = u > tau_max ? tau_max : (u < -tau_max ? -tau_max : u);
    if (tau == u || e * u <= 0.0)
        p->integral += r[VR_KI] * h * e;
    p->q_prev = r[VR_Q];
    r[VR_TAU] = tau;
    return fmi2OK;
}

/* What this FMU does not support (its modelDescription says so). */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return fail(c, "no state"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return fail(c, "no state"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return fail(c, "no state"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; return fail(c, "no state");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return fail(c, "no state");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) {
    (void)b; (void)n; (void)s; return fail(c, "no state");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fail(c, "no directional derivatives");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value; return fail(c, "no input derivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value; return fail(c, "no output derivatives");
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k; (void)v; return fail(c, "no status");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)k; (void)v; return fail(c, "no status");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)k; (void)v; return fail(c, "no status");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)k; (void)v; return fail(c, "no status");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)k; (void)v; return fail(c, "no status");
}
