/* The compiled stepping lane of cam-cosim's Jacobi master (see src/cam_cosim/engine/lane.py).
 *
 * It runs the macro steps of cam_cosim.engine.algorithm.JacobiAlgorithm.simulate that need no
 * Python: no scenario event and no observer call at that step. For each step k it does
 * what the Python loop does, in the same order and with the same arithmetic:
 *
 *   t_k   = start + k*step                      (time_grid "float")
 *         = (start_ns + k*step_ns) / 1e9        (time_grid "nanoseconds")
 *   for each instance due at k (k % rate == 0), in declaration order, that has connected
 *   outputs: fmi2GetReal of its outputs into outputs[];
 *   every outputs[] finite, else stop (the Python side raises NonFiniteOutputError);
 *   inputs[j] = outputs[src[j]], then, unless every link is the identity,
 *   inputs[j] = inputs[j]*gain[j], inputs[j] = inputs[j] + offset[j]  (two roundings);
 *   for each due instance with connected inputs: fmi2SetReal;
 *   the row of t_k, if one is due and the recorder lets the lane write it;
 *   for each due instance: fmi2DoStep(t_k, h), h = rate*step, shortened to end at t_n;
 *   an injected instance (inj_unit) also gets its injection's value set before its step
 *   and its watched inputs kept after its inputs are set, as InjectionSlave does.
 *
 * The lane calls the FMUs' own fmi2GetReal, fmi2SetReal and fmi2DoStep through the pointers
 * the Python side resolved; it allocates nothing. A status worse than fmi2Warning stops it
 * and is reported (step, instance, function, status) for the Python side to raise the same
 * error as the Python loop would.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

typedef int (*GetReal)(void *, const unsigned int *, size_t, double *);
typedef int (*SetReal)(void *, const unsigned int *, size_t, const double *);
typedef int (*DoStep)(void *, double, double, int);

enum { LANE_OK = 0, LANE_FMI_ERROR = 1, LANE_NON_FINITE = 2 };
enum { FN_GET_REAL = 0, FN_SET_REAL = 1, FN_DO_STEP = 2 };

/* Mirrors the ctypes Structure _LanePlan in lane.py, field for field. */
typedef struct {
    int64_t n_units;
    void **components;
    void **get_real;
    void **set_real;
    void **do_step;
    int64_t *rate;
    int64_t *read;          /* 1: outputs read whenever the instance is due */
    int64_t *out_offset;    /* into outputs[] and out_vrs[] */
    int64_t *out_count;
    unsigned int *out_vrs;
    int64_t *in_offset;     /* into inputs[] and in_vrs[] */
    int64_t *in_count;
    unsigned int *in_vrs;
    double *outputs;
    int64_t n_outputs;
    double *inputs;
    int64_t n_inputs;
    int64_t *src_index;
    double *gain;
    double *offset;
    int64_t identity;
    int64_t nanoseconds;
    double start;
    double step;
    int64_t start_ns;
    int64_t step_ns;
    int64_t n;
    /* rows written here, in Recorder.commit's place (record = 1): at each k with
     * row_flags[k], rows[row*row_stride] = t_k and rows[row*row_stride + 1 + j] =
     * outputs[row_pos[j]], then row += 1 */
    int64_t record;
    double *rows;
    int64_t row_stride;
    int64_t *row_pos;
    int64_t n_row_pos;
    const unsigned char *row_flags;
    int64_t row;
    /* per instance, NULL or its sample flags (Recorder.sample_flags): at those steps its
     * outputs are read if they are connected to nothing (lazy[u], the Python loop's read
     * before sampling) and its other recorded Reals into stage (other_*) */
    const unsigned char **sample_flags;
    int64_t *lazy;
    /* staged rows (stage != NULL): row = stage with stage[0] = t_k and
     * stage[out_col[j]] = outputs[row_pos[j]]; else row[1 + j] = outputs[row_pos[j]] */
    double *stage;
    int64_t *out_col;
    int64_t *other_count;
    int64_t *other_offset;   /* into other_vrs */
    int64_t *other_col;      /* where in stage */
    unsigned int *other_vrs;
    /* An injection on one instance (inj_unit >= 0; cam_cosim.margins.measure.InjectionSlave):
     * *inj_count is its steps so far (shared with the Python side). After its fmi2SetReal
     * at k, while j = *inj_count < inj_end, kept[j*keep_count + i] = inputs[keep_pos[i]];
     * before its fmi2DoStep, while inj_begin <= j < inj_end, one fmi2SetReal of the inj_n
     * values inj_values[j*inj_n .. j*inj_n + inj_n - 1] on inj_vrs; after it,
     * *inj_count = j + 1. */
    int64_t inj_unit;
    int64_t inj_n;
    const unsigned int *inj_vrs;
    const double *inj_values;
    int64_t inj_begin;
    int64_t inj_end;
    int64_t *inj_count;
    int64_t keep_count;
    int64_t *keep_pos;
    double *kept;
    /* filled on a failure */
    int64_t fail_k;
    int64_t fail_unit;
    int64_t fail_function;
    int64_t fail_status;
} LanePlan;

static double time_at(const LanePlan *p, int64_t k) {
    if (p->nanoseconds)
        return (double)(p->start_ns + k * p->step_ns) / 1e9;
    return p->start + (double)k * p->step;
}

/* The step passed to fmi2DoStep from t_k over r base steps (TimeGrid.h). */
static double step_length(const LanePlan *p, int64_t k, int64_t r) {
    if (p->nanoseconds)
        return time_at(p, k + r) - time_at(p, k);
    return (double)r * p->step;
}

static int fail(LanePlan *p, int64_t k, int64_t unit, int64_t function, int status) {
    p->fail_k = k;
    p->fail_unit = unit;
    p->fail_function = function;
    p->fail_status = status;
    return LANE_FMI_ERROR;
}

/* fmi2GetReal of instance u's outputs into outputs[]. */
static int read_outputs(LanePlan *p, int64_t k, int64_t u) {
    int64_t o = p->out_offset[u];
    int s = ((GetReal)p->get_real[u])(p->components[u], p->out_vrs + o,
                                      (size_t)p->out_count[u], p->outputs + o);
    return s > 1 ? fail(p, k, u, FN_GET_REAL, s) : LANE_OK;
}

/* Before the steps of k: read, check, transfer, set. */
static int lane_pre(LanePlan *p, int64_t k) {
    int s;
    for (int64_t u = 0; u < p->n_units; u++) {
        if (k % p->rate[u] == 0 && p->read[u] && (s = read_outputs(p, k, u)) != LANE_OK)
            return s;
    }
    for (int64_t i = 0; i < p->n_outputs; i++) {
        if (!isfinite(p->outputs[i])) {
            p->fail_k = k;
            p->fail_unit = -1;
            return LANE_NON_FINITE;
        }
    }
    for (int64_t j = 0; j < p->n_inputs; j++)
        p->inputs[j] = p->outputs[p->src_index[j]];
    if (!p->identity) {
        for (int64_t j = 0; j < p->n_inputs; j++)
            p->inputs[j] = p->inputs[j] * p->gain[j];
        for (int64_t j = 0; j < p->n_inputs; j++)
            p->inputs[j] = p->inputs[j] + p->offset[j];
    }
    for (int64_t u = 0; u < p->n_units; u++) {
        if (k % p->rate[u] != 0 || p->in_count[u] == 0)
            continue;
        int64_t o = p->in_offset[u];
        s = ((SetReal)p->set_real[u])(p->components[u], p->in_vrs + o,
                                      (size_t)p->in_count[u], p->inputs + o);
        if (s > 1)
            return fail(p, k, u, FN_SET_REAL, s);
        if (u == p->inj_unit) {
            int64_t j = *p->inj_count;
            if (j < p->inj_end) {
                double *row = p->kept + j * p->keep_count;
                for (int64_t i = 0; i < p->keep_count; i++)
                    row[i] = p->inputs[p->keep_pos[i]];
            }
        }
    }
    return LANE_OK;
}

/* The injection before instance u's step (see LanePlan). */
static int inject(LanePlan *p, int64_t k, int64_t u) {
    int64_t j = *p->inj_count;
    if (j < p->inj_begin || j >= p->inj_end)
        return LANE_OK;
    int s = ((SetReal)p->set_real[u])(p->components[u], p->inj_vrs, (size_t)p->inj_n,
                                      p->inj_values + j * p->inj_n);
    return s > 1 ? fail(p, k, u, FN_SET_REAL, s) : LANE_OK;
}

/* The steps of k. */
static int lane_steps(LanePlan *p, int64_t k) {
    double t = time_at(p, k);
    for (int64_t u = 0; u < p->n_units; u++) {
        int64_t r = p->rate[u];
        if (k % r != 0)
            continue;
        double h = k + r <= p->n ? step_length(p, k, r) : step_length(p, k, p->n - k);
        int s;
        if (u == p->inj_unit && (s = inject(p, k, u)) != LANE_OK)
            return s;
        s = ((DoStep)p->do_step[u])(p->components[u], t, h, 1);
        if (s > 1)
            return fail(p, k, u, FN_DO_STEP, s);
        if (u == p->inj_unit)
            *p->inj_count += 1;
    }
    return LANE_OK;
}

/* Recorder.sample for the instances due at k: the lazy read of outputs only the recorder
 * wants, and the other recorded Reals into the staging row. */
static int samples(LanePlan *p, int64_t k) {
    for (int64_t u = 0; u < p->n_units; u++) {
        const unsigned char *f = p->sample_flags[u];
        if (!f || !f[k] || k % p->rate[u] != 0)
            continue;
        if (p->other_count[u] > 0) {
            int s = ((GetReal)p->get_real[u])(p->components[u],
                                              p->other_vrs + p->other_offset[u],
                                              (size_t)p->other_count[u],
                                              p->stage + p->other_col[u]);
            if (s > 1)
                return fail(p, k, u, FN_GET_REAL, s);
        }
        if (!p->lazy[u])
            continue;
        int s = read_outputs(p, k, u);
        if (s != LANE_OK)
            return s;
        int64_t o = p->out_offset[u];
        for (int64_t i = o; i < o + p->out_count[u]; i++) {
            if (!isfinite(p->outputs[i])) {
                p->fail_k = k;
                p->fail_unit = u;
                return LANE_NON_FINITE;
            }
        }
    }
    return LANE_OK;
}

/* Recorder.commit in direct mode: the row of t_k. */
static void write_row(LanePlan *p, int64_t k) {
    double *row = p->rows + p->row * p->row_stride;
    if (p->stage) {
        for (int64_t j = 0; j < p->n_row_pos; j++)
            p->stage[p->out_col[j]] = p->outputs[p->row_pos[j]];
        p->stage[0] = time_at(p, k);
        for (int64_t c = 0; c < p->row_stride; c++)
            row[c] = p->stage[c];
    } else {
        row[0] = time_at(p, k);
        for (int64_t j = 0; j < p->n_row_pos; j++)
            row[1 + j] = p->outputs[p->row_pos[j]];
    }
    p->row += 1;
}

/* Run steps k_begin .. k_end-1 whole; with first_pre_done, the pre part of k_begin (and
 * its row) has been done already; with last_pre_only, k_end itself gets its pre part and
 * no step (and no row: the caller writes it). */
int lane_run(LanePlan *p, int64_t k_begin, int64_t k_end, int first_pre_done,
             int last_pre_only) {
    int s;
    for (int64_t k = k_begin; k < k_end; k++) {
        if (!(first_pre_done && k == k_begin)) {
            if ((s = lane_pre(p, k)) != LANE_OK)
                return s;
            if (p->record && (s = samples(p, k)) != LANE_OK)
                return s;
            if (p->record && p->row_flags[k])
                write_row(p, k);
        }
        if ((s = lane_steps(p, k)) != LANE_OK)
            return s;
    }
    if (last_pre_only && (s = lane_pre(p, k_end)) != LANE_OK)
        return s;
    return LANE_OK;
}

/* For the Python side: the size of the plan it fills, to check the two layouts agree. */
size_t lane_plan_size(void) { return sizeof(LanePlan); }
