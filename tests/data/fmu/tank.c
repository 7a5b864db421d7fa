/* A water tank as an FMI 2.0 co-simulation FMU, for fuzzytune's FMU plant tests.
 *
 * The same plant as fuzzytune.plants.tank (MATLAB's sltank):
 *     A dh/dt = b v - a sqrt(h)      (h >= 0: an empty tank does not drain further)
 *     dv/dt   = valve                (valve rate limited to +-1/s; the opening stops at 0 and 1)
 * integrated with classic RK4 at an internal step of at most `max_step_s` per communication
 * step (the input held). Outputs: level = error = setpoint - h, rate = dh/dt, setpoint, h,
 * valve_opening (setpoint: the parameter sp). The start level is h0, or (seed > 0) drawn uniformly from [0.4, 1.6) by a
 * 64-bit LCG on seed; the valve starts at its equilibrium opening a sqrt(h0) / b.
 *
 * Built by tests/test_plants_fmu.py: gcc -shared -fPIC -I<fmpy>/c-code tank.c -lm.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUID "{5d9f4a8e-7c3b-4e2a-9f1d-22b6a0c4e7d1}"

/* value references (modelDescription.xml) */
enum { VR_VALVE, VR_LEVEL, VR_RATE, VR_ERROR, VR_SETPOINT, VR_H, VR_VALVE_OPENING,
       VR_AREA, VR_INFLOW, VR_OUTFLOW, VR_H0, VR_MAX_STEP, VR_SP, N_REAL };
#define VR_SEED 0

typedef struct {
    double r[N_REAL];
    int seed;
    double h, v;    /* states */
    double time;
    fmi2CallbackFunctions cb;
} Tank;

static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

static void deriv(const Tank *m, double h, double v, double u, double *dh, double *dv) {
    double rate = clip(u, -1.0, 1.0);
    h = h > 0.0 ? h : 0.0;
    if ((v <= 0.0 && rate < 0.0) || (v >= 1.0 && rate > 0.0)) rate = 0.0;
    *dh = (m->r[VR_INFLOW] * clip(v, 0.0, 1.0) - m->r[VR_OUTFLOW] * sqrt(h)) / m->r[VR_AREA];
    if (h <= 0.0 && *dh < 0.0) *dh = 0.0;
    *dv = rate;
}

static void outputs(Tank *m) {
    double h = m->h > 0.0 ? m->h : 0.0, v = clip(m->v, 0.0, 1.0);
    m->r[VR_H] = h;
    m->r[VR_VALVE_OPENING] = v;
    m->r[VR_RATE] = (m->r[VR_INFLOW] * v - m->r[VR_OUTFLOW] * sqrt(h)) / m->r[VR_AREA];
    m->r[VR_SETPOINT] = m->r[VR_SP];
    m->r[VR_LEVEL] = m->r[VR_ERROR] = m->r[VR_SP] - h;
}

static void start(Tank *m) {
    double h0 = m->r[VR_H0];
    if (m->seed > 0) {
        uint64_t s = (uint64_t)m->seed * 6364136223846793005ULL + 1442695040888963407ULL;
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        h0 = 0.4 + 1.2 * (double)(s >> 11) / 9007199254740992.0; /* 2^53 */
    }
    m->h = h0;
    m->v = m->r[VR_OUTFLOW] * sqrt(h0 > 0.0 ? h0 : 0.0) / m->r[VR_INFLOW];
    m->time = 0.0;
    outputs(m);
}

static void defaults(Tank *m) {
    memset(m->r, 0, sizeof m->r);
    m->r[VR_SP] = 1.0;
    m->r[VR_AREA] = 20.0;
    m->r[VR_INFLOW] = 5.0;
    m->r[VR_OUTFLOW] = 2.0;
    m->r[VR_H0] = 1.0;
    m->r[VR_MAX_STEP] = 0.01;
    m->seed = 0;
    start(m);
}

/* ---- FMI 2.0 common functions ---- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)location; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    Tank *m = calloc(1, sizeof(Tank));
    if (m == NULL) return NULL;
    if (cb != NULL) m->cb = *cb;
    defaults(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real t0, fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Tank *)c)->time = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Tank *m = c;
    double t = m->time;
    start(m);
    m->time = t;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { defaults((Tank *)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Tank *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL) return fmi2Error;
        v[i] = m->r[vr[i]];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Tank *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_SEED) return fmi2Error;
        v[i] = m->seed;
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Tank *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL || (vr[i] >= VR_LEVEL && vr[i] <= VR_VALVE_OPENING))
            return fmi2Error; /* outputs are not settable */
        m->r[vr[i]] = v[i];
    }
    if (n > 0) outputs(m);
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Tank *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_SEED) return fmi2Error;
        m->seed = v[i];
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}

/* no FMU state handling, no directional derivatives (capability flags false) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)b; (void)n; (void)s;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk,
                                        const fmi2Real dk[], fmi2Real du[]) {
    (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    return fmi2Error;
}

/* ---- co-simulation ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real dt, fmi2Boolean noSetPrior) {
    Tank *m = c;
    (void)noSetPrior;
    if (!(dt > 0.0)) return fmi2Error;
    int n = (int)ceil(dt / m->r[VR_MAX_STEP] - 1e-9);
    if (n < 1) n = 1;
    double k = dt / n, u = m->r[VR_VALVE], h = m->h, v = m->v;
    for (int i = 0; i < n; i++) {
        double h1, v1, h2, v2, h3, v3, h4, v4;
        deriv(m, h, v, u, &h1, &v1);
        deriv(m, h + k / 2 * h1, v + k / 2 * v1, u, &h2, &v2);
        deriv(m, h + k / 2 * h2, v + k / 2 * v2, u, &h3, &v3);
        deriv(m, h + k * h3, v + k * v3, u, &h4, &v4);
        h += k / 6 * (h1 + 2 * h2 + 2 * h3 + h4);
        v += k / 6 * (v1 + 2 * v2 + 2 * v3 + v4);
    }
    m->h = h;
    m->v = v;
    m->time = t + dt;
    outputs(m);
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    Tank *m = c;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = m->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
