/* A small FMI 2.0 co-simulation FMU in C, no Python: the checker's test of an FMU that is not
   a pythonfmu one. The same model as checkee.py: x' = 1 + u from x(0) = x0, outputs x and
   y = gain x + u; x0 fixed, gain tunable. It behaves as the checker expects: a late fixed
   parameter or a non-finite input is refused with fmi2Error (and logged), the FMU state is
   a copy of the instance's struct, and the step is exact for any step size. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_X0, VR_GAIN, VR_U, VR_X, VR_Y };

typedef struct { double x0, gain, u, x, time; int initialised; } State;
typedef struct { State s; fmi2CallbackFunctions cb; char name[64]; } Instance;

static void say(Instance *c, fmi2Status status, const char *msg) {
    if (c->cb.logger) c->cb.logger(c->cb.componentEnvironment, c->name, status,
                                   status == fmi2Error ? "logStatusError" : "logAll", "%s", msg);
}

static double out_x(const State *s) { return s->initialised ? s->x : s->x0; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2CoSimulation || !cb) return NULL;
    Instance *c = calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->cb = *cb;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "cfmu");
    c->s.x0 = 0.5; c->s.gain = 2.0; c->s.u = 0.0; c->s.x = 0.5;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    ((Instance *)c)->s.time = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    State *s = &((Instance *)c)->s;
    s->x = s->x0;
    s->initialised = 1;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Instance *i = c;
    double t = i->s.time;
    memset(&i->s, 0, sizeof i->s);
    i->s.x0 = 0.5; i->s.gain = 2.0; i->s.x = 0.5; i->s.time = t;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    const State *s = &((Instance *)c)->s;
    for (size_t k = 0; k < n; k++) {
        switch (vr[k]) {
        case VR_X0: value[k] = s->x0; break;
        case VR_GAIN: value[k] = s->gain; break;
        case VR_U: value[k] = s->u; break;
        case VR_X: value[k] = out_x(s); break;
        case VR_Y: value[k] = s->gain * out_x(s) + s->u; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *i = c;
    for (size_t k = 0; k < n; k++) {
        if (!isfinite(value[k])) { say(i, fmi2Error, "refused a non-finite value"); return fmi2Error; }
        switch (vr[k]) {
        case VR_X0:
            if (i->s.initialised) { say(i, fmi2Error, "x0 is fixed after initialisation"); return fmi2Error; }
            i->s.x0 = value[k]; break;
        case VR_GAIN: i->s.gain = value[k]; break;
        case VR_U: i->s.u = value[k]; break;
        default: say(i, fmi2Error, "not a settable variable"); return fmi2Error;
        }
    }
    return fmi2OK;
}

#define NONE(T, name) fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) \
    { return n ? fmi2Error : fmi2OK; }
NONE(fmi2Integer, fmi2GetInteger)
NONE(fmi2Boolean, fmi2GetBoolean)
NONE(fmi2String, fmi2GetString)
NONE(const fmi2Integer, fmi2SetInteger)
NONE(const fmi2Boolean, fmi2SetBoolean)
NONE(const fmi2String, fmi2SetString)

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    State *s = &((Instance *)c)->s;
    if (!(h > 0)) return fmi2Error;
    s->x += h * (1.0 + s->u);
    s->time = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    State *copy = *state ? *state : malloc(sizeof(State));
    if (!copy) return fmi2Error;
    *copy = ((Instance *)c)->s;
    *state = copy;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    if (!state) return fmi2Error;
    ((Instance *)c)->s = *(State *)state;
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    free(*state);
    *state = NULL;
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    *size = sizeof(State);
    return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    if (size < sizeof(State)) return fmi2Error;
    memcpy(bytes, state, sizeof(State));
    return fmi2OK;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    if (size != sizeof(State)) return fmi2Error;
    State *copy = malloc(sizeof(State));
    if (!copy) return fmi2Error;
    memcpy(copy, bytes, sizeof(State));
    *state = copy;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Instance *)c)->s.time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) { return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) { return fmi2Discard; }
