/* A virtual ECU as an FMI 3.0 model-exchange FMU (no co-simulation), for
 * skyloop's test of its fixed-step solver: each corner's current lags behind
 * a target set by the vehicle speed,
 *
 *     der(current_i) = (gain_i * speed_mps - current_i) / tau_s,
 *     gain = {0.05, 0.04, 0.03, 0.02} A s/m, current_i(0) = 0.3 A,
 *
 * a linear ODE whose exact solution over a step with the speed held is the
 * test's reference. Only the functions an importer stepping it calls are
 * here; it is built with the system C compiler and zipped by the test. */

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

typedef int fmi3Status; /* fmi3OK = 0, fmi3Error = 3 */
typedef struct {
    double time_s, speed_mps, tau_s, x[4];
} Lag;

static const double GAIN[4] = {0.05, 0.04, 0.03, 0.02};

const char *fmi3GetVersion(void) { return "3.0"; }

void *fmi3InstantiateModelExchange(const char *name, const char *token, const char *resources, bool visible, bool logging, void *env, void *log) {
    (void)name; (void)token; (void)resources; (void)visible; (void)logging; (void)env; (void)log;
    Lag *m = calloc(1, sizeof(Lag));
    m->tau_s = 0.02;
    for (int i = 0; i < 4; i++) m->x[i] = 0.3;
    return m;
}

void fmi3FreeInstance(void *m) { free(m); }
fmi3Status fmi3SetDebugLogging(void *m, bool on, size_t n, const char *const c[]) { (void)m; (void)on; (void)n; (void)c; return 0; }
fmi3Status fmi3EnterInitializationMode(void *m, bool td, double t, double start, bool sd, double stop) { (void)td; (void)t; (void)sd; (void)stop; ((Lag *)m)->time_s = start; return 0; }
fmi3Status fmi3ExitInitializationMode(void *m) { (void)m; return 0; }
fmi3Status fmi3EnterEventMode(void *m) { (void)m; return 0; }
fmi3Status fmi3EnterContinuousTimeMode(void *m) { (void)m; return 0; }
fmi3Status fmi3Terminate(void *m) { (void)m; return 0; }
fmi3Status fmi3Reset(void *m) { (void)m; return 0; }

fmi3Status fmi3UpdateDiscreteStates(void *m, bool *update, bool *terminate, bool *nominals, bool *values, bool *next_defined, double *next) {
    (void)m; (void)next;
    *update = *terminate = *nominals = *values = *next_defined = false;
    return 0;
}

fmi3Status fmi3CompletedIntegratorStep(void *m, bool no_prior, bool *enter_event, bool *terminate) {
    (void)m; (void)no_prior;
    *enter_event = *terminate = false;
    return 0;
}

fmi3Status fmi3SetTime(void *m, double t) { ((Lag *)m)->time_s = t; return 0; }
fmi3Status fmi3GetNumberOfContinuousStates(void *m, size_t *n) { (void)m; *n = 4; return 0; }
fmi3Status fmi3GetNumberOfEventIndicators(void *m, size_t *n) { (void)m; *n = 0; return 0; }

fmi3Status fmi3SetContinuousStates(void *m, const double x[], size_t n) {
    if (n != 4) return 3;
    for (int i = 0; i < 4; i++) ((Lag *)m)->x[i] = x[i];
    return 0;
}

fmi3Status fmi3GetContinuousStates(void *m, double x[], size_t n) {
    if (n != 4) return 3;
    for (int i = 0; i < 4; i++) x[i] = ((Lag *)m)->x[i];
    return 0;
}

fmi3Status fmi3GetContinuousStateDerivatives(void *m, double dx[], size_t n) {
    Lag *l = m;
    if (n != 4) return 3;
    for (int i = 0; i < 4; i++) dx[i] = (GAIN[i] * l->speed_mps - l->x[i]) / l->tau_s;
    return 0;
}

/* Value references: 1 speed_mps (input), 2 tau_s (parameter), 3..6 the
 * currents (outputs, the states), 7..10 their derivatives. */
static double *slot(Lag *l, uint32_t vr) {
    if (vr == 1) return &l->speed_mps;
    if (vr == 2) return &l->tau_s;
    if (vr >= 3 && vr <= 6) return &l->x[vr - 3];
    return NULL;
}

fmi3Status fmi3SetFloat64(void *m, const uint32_t vr[], size_t nvr, const double v[], size_t nv) {
    if (nvr != nv) return 3;
    for (size_t k = 0; k < nvr; k++) {
        double *p = slot(m, vr[k]);
        if (!p) return 3;
        *p = v[k];
    }
    return 0;
}

fmi3Status fmi3GetFloat64(void *m, const uint32_t vr[], size_t nvr, double v[], size_t nv) {
    Lag *l = m;
    if (nvr != nv) return 3;
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] >= 7 && vr[k] <= 10) {
            v[k] = (GAIN[vr[k] - 7] * l->speed_mps - l->x[vr[k] - 7]) / l->tau_s;
            continue;
        }
        double *p = slot(l, vr[k]);
        if (!p) return 3;
        v[k] = *p;
    }
    return 0;
}
