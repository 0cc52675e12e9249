/* A minimal FMI 2.0 co-simulation host in C: loads one extracted FMU, sets Real inputs,
 * steps it and prints the chosen Real outputs after each step, one CSV line per step.
 *
 *   host FMU_DIR MODEL_IDENTIFIER GUID STEP N_STEPS "VR=VALUE,..." "VR,VR,..."
 *
 * The test suite (tests/fmi/test_foreign_fmus.py) builds it and runs one of cam-cosim's
 * pythonfmu FMUs in it, with the environment `cam-cosim host-env` prints. Exit code 0 on
 * success, 1 if a call fails (the FMU's log is printed to stderr).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name ? name : "?", (int)status, category ? category : "");
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static void *load(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "host: %s not found: %s\n", name, dlerror());
        exit(1);
    }
    return f;
}

#define CHECK(call)                                                     \
    do {                                                                \
        if ((call) > fmi2Warning) {                                     \
            fprintf(stderr, "host: %s failed\n", #call);                \
            return 1;                                                   \
        }                                                               \
    } while (0)

static size_t parse_list(const char *text, fmi2ValueReference *vr, double *value, size_t cap) {
    size_t n = 0;
    char *copy = strdup(text), *save = NULL;
    for (char *tok = strtok_r(copy, ",", &save); tok && n < cap; tok = strtok_r(NULL, ",", &save)) {
        char *eq = strchr(tok, '=');
        vr[n] = (fmi2ValueReference)strtoul(tok, NULL, 10);
        if (value) value[n] = eq ? strtod(eq + 1, NULL) : 0.0;
        n++;
    }
    free(copy);
    return n;
}

int main(int argc, char **argv) {
    if (argc != 8) {
        fprintf(stderr, "usage: host FMU_DIR MODEL_IDENTIFIER GUID STEP N_STEPS "
                        "\"VR=VALUE,...\" \"VR,...\"\n");
        return 2;
    }
    const char *dir = argv[1], *id = argv[2], *guid = argv[3];
    double h = strtod(argv[4], NULL);
    long n_steps = strtol(argv[5], NULL, 10);
    fmi2ValueReference in_vr[64], out_vr[64];
    double in_value[64], out_value[64];
    size_t n_in = argv[6][0] ? parse_list(argv[6], in_vr, in_value, 64) : 0;
    size_t n_out = parse_list(argv[7], out_vr, NULL, 64);

    char path[4096], resources[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host: cannot load %s: %s\n", path, dlerror());
        return 1;
    }
    fmi2InstantiateTYPE *instantiate = load(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = load(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = load(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init = load(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = load(lib, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = load(lib, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = load(lib, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = load(lib, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = load(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("host", fmi2CoSimulation, guid, resources, &cb,
                                  fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "host: fmi2Instantiate failed\n");
        return 1;
    }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(enter(c));
    if (n_in) CHECK(set_real(c, in_vr, n_in, in_value));
    CHECK(exit_init(c));
    for (long k = 0; k < n_steps; k++) {
        double t = k * h;   /* time from the step count, never accumulated */
        CHECK(do_step(c, t, h, fmi2True));
        CHECK(get_real(c, out_vr, n_out, out_value));
        printf("%.17g", (k + 1) * h);
        for (size_t i = 0; i < n_out; i++) printf(",%.17g", out_value[i]);
        putchar('\n');
    }
    CHECK(terminate(c));
    free_instance(c);
    dlclose(lib);
    return 0;
}
