/* What every native escmrac FMU shares: instance, life cycle, values, logging, FMU state.
 *
 * The FMI 2 and FMI 3 wrappers (fmi2Functions.c, fmi3Functions.c) call only this file; this
 * file calls only the model hooks of model.h. Semantics are those of fmus/slaves/base.py:
 * before the first doStep every get recomputes stale outputs (modelBuild if a parameter
 * changed, then modelEvaluate); parameters are fixed after exitInitializationMode; after it
 * outputs change only in doStep. Every misuse a careful importer could make returns Error with
 * a log line and puts the instance in ErrorState (then only getters, FMU state functions,
 * terminate, reset and free are allowed), never a crash.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "zoh.h"

/* -- the variable table, from config.h --------------------------------------------------- */
#define ROW_REAL(vr, name, causality, member, start) {name, TYPE_REAL, causality, offsetof(ModelData, member)},
#define ROW_INTEGER(vr, name, causality, member, start) {name, TYPE_INTEGER, causality, offsetof(ModelData, member)},
#define ROW_BOOLEAN(vr, name, causality, member, start) {name, TYPE_BOOLEAN, causality, offsetof(ModelData, member)},
#define ROW_STRING(vr, name, causality, member, start) {name, TYPE_STRING, causality, offsetof(ModelData, member)},
const VariableInfo modelVariables[N_VARIABLES] = {
    MODEL_VARIABLES(ROW_REAL, ROW_INTEGER, ROW_BOOLEAN, ROW_STRING)
};

static void setStartValues(ModelData *m) {
#define START_NUMBER(vr, name, causality, member, start) m->member = start;
#define START_STRING(vr, name, causality, member, start) strcpy(m->member, start);
    memset(m, 0, sizeof *m);
    MODEL_VARIABLES(START_NUMBER, START_NUMBER, START_NUMBER, START_STRING)
}

#define VALUE(comp, vr, Type) ((Type *)((char *)&(comp)->data + modelVariables[vr].offset))

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

/* A step size within this relative distance of the first one is the same step: hosts that
 * compute h as a difference of times (fmusim) or keep integer-ns clocks (libcosim) jitter by
 * ~1e-12 h (the Python controller slave uses the same bound). */
#define STEP_TOLERANCE 1e-6

/* -- FMU state ----------------------------------------------------------------------------- */
#define STATE_MAGIC 0x45534d52u /* "ESMR" */
#define SERIAL_HEADER "escmrac-native-fmu-state-1 " MODEL_IDENTIFIER_STRING " " INSTANTIATION_TOKEN_FMI2 \
    " " INSTANTIATION_TOKEN_FMI3

/* What an FMU state saves of an instance, in one list: the struct, getFmuState and setFmuState. */
#define SAVED_FIELDS(X)                                                                      \
    X(ModelState, state) X(double, startTime) X(double, time) X(double, stepSize) X(int, built) \
    X(int, parametersChanged) X(int, stale) X(int, terminateRequested) X(ModelData, data)
#define DECLARE_FIELD(Type, name) Type name;
#define SAVE_FIELD(Type, name) s->name = comp->name;
#define RESTORE_FIELD(Type, name) comp->name = s->name;

struct FmuState {
    uint32_t magic;
    SAVED_FIELDS(DECLARE_FIELD)
    /* modelInternalSize bytes of the model's internal block follow */
};

static size_t stateSize(void) { return sizeof(FmuState) + modelInternalSize; }
static unsigned char *stateInternal(FmuState *s) { return (unsigned char *)s + sizeof(FmuState); }

/* -- logging ------------------------------------------------------------------------------- */
void modelLog(ModelInstance *comp, Status status, const char *category, const char *format, ...) {
    char buffer[1024];
    va_list args;
    if (!comp || !comp->log) return;
    if (status == OK && !comp->loggingOn) return; /* errors and warnings are always logged */
    va_start(args, format);
    vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    comp->log(comp, status, category, buffer);
}

static Status fail(ModelInstance *comp, Status status) {
    if (status >= Error) comp->state = ErrorState;
    return status;
}

int allowedIn(ModelInstance *comp, const char *function, int mask) {
    static const char *const names[] = {"start", "instantiated", "Initialization Mode", "Step Mode",
                                        "terminated", "error"};
    int i;
    if (!comp) return 0;
    if (comp->state & mask) return 1;
    for (i = 0; i < 6 && !(comp->state & (1 << i)); i++) {}
    logError(comp, "%s: not allowed when the instance is %s", function, i < 6 ? names[i] : "?");
    fail(comp, Error);
    return 0;
}

/* -- instance ------------------------------------------------------------------------------ */
static char *duplicate(const char *s) {
    size_t n = strlen(s ? s : "") + 1;
    char *copy = (char *)malloc(n);
    if (copy) memcpy(copy, s ? s : "", n);
    return copy;
}

static void initialState(ModelInstance *comp) {
    setStartValues(&comp->data);
    memset(comp->internal, 0, modelInternalSize ? modelInternalSize : 1);
    comp->state = Instantiated;
    comp->startTime = comp->time = 0.0;
    comp->stepSize = 0.0;
    comp->built = 0;
    comp->parametersChanged = 1;
    comp->stale = 1;
    comp->terminateRequested = 0;
}

ModelInstance *createModelInstance(const char *instanceName, const char *instantiationToken,
                                   const char *resourceLocation, int fmiVersion, int loggingOn,
                                   LogFunction log, void *logContext) {
    ModelInstance probe;
    ModelInstance *comp;
    const char *expected;
    memset(&probe, 0, sizeof probe);
    probe.instanceName = (char *)(instanceName ? instanceName : "?");
    probe.log = log;
    probe.logContext = logContext;
    if (!instanceName || !*instanceName) {
        logError(&probe, "instantiate: %s instance name", instanceName ? "empty" : "NULL");
        return NULL;
    }
    /* FMI 2.0: a URI, always given; FMI 3.0: a path, or NULL where the importer has none (2.3.1) */
    if ((fmiVersion == 2 && !resourceLocation) || (resourceLocation && !*resourceLocation)) {
        logError(&probe, "instantiate: %s resource location", resourceLocation ? "empty" : "NULL");
        return NULL;
    }
    expected = fmiVersion == 2 ? INSTANTIATION_TOKEN_FMI2 : INSTANTIATION_TOKEN_FMI3;
    if (!instantiationToken || strcmp(instantiationToken, expected) != 0) {
        logError(&probe, "instantiate: %s \"%s\" is not this FMU's \"%s\" (modelDescription of another FMU?)",
                 fmiVersion == 2 ? "GUID" : "instantiationToken", instantiationToken ? instantiationToken : "(null)",
                 expected);
        return NULL;
    }
    comp = (ModelInstance *)calloc(1, sizeof *comp);
    if (!comp) return NULL;
    comp->instanceName = duplicate(instanceName);
    comp->resourceLocation = duplicate(resourceLocation);
    comp->internal = calloc(1, modelInternalSize ? modelInternalSize : 1);
    comp->fmiVersion = fmiVersion;
    comp->loggingOn = loggingOn;
    comp->log = log;
    comp->logContext = logContext;
    if (!comp->instanceName || !comp->resourceLocation || !comp->internal) {
        logError(&probe, "instantiate: out of memory");
        freeModelInstance(comp);
        return NULL;
    }
    initialState(comp);
    return comp;
}

void freeModelInstance(ModelInstance *comp) {
    size_t i;
    if (!comp) return;
    modelFreeResources(comp);
    for (i = 0; i < comp->nStates; i++) {
        comp->states[i]->magic = 0;
        free(comp->states[i]);
    }
    free(comp->states);
    free(comp->internal);
    free(comp->instanceName);
    free(comp->resourceLocation);
    free(comp);
}

Status resetModel(ModelInstance *comp) {
    modelFreeResources(comp);
    initialState(comp);
    return OK;
}

/* -- life cycle ---------------------------------------------------------------------------- */
static Status build(ModelInstance *comp) {
    Status s;
    modelFreeResources(comp);
    memset(comp->internal, 0, modelInternalSize ? modelInternalSize : 1);
    s = modelBuild(comp);
    comp->built = s < Error;
    comp->parametersChanged = !comp->built;
    return s;
}

/* "name = value; ..." of the Real variables of one causality, into buf. */
static void listValues(const ModelInstance *comp, Causality causality, char *buf, size_t size) {
    size_t used = 0;
    int vr;
    buf[0] = '\0';
    for (vr = 0; vr < N_VARIABLES && used + 2 < size; vr++) {
        const VariableInfo *v = &modelVariables[vr];
        if (v->type != TYPE_REAL || v->causality != causality) continue;
        used += (size_t)snprintf(buf + used, size - used, "%s%s = %.17g", used ? "; " : "", v->name,
                                 *(const double *)((const char *)&comp->data + v->offset));
    }
    if (used >= size) buf[size - 1] = '\0';
}

/* The Real outputs' value references in order, from config.h, -1 last: checked after every
 * step, so the check does not walk the whole variable table (that walk was 6 % of a sweep run). */
#define REAL_OUTPUT_CAUSALITY_OUTPUT(vr) vr,
#define REAL_OUTPUT_CAUSALITY_INPUT(vr)
#define REAL_OUTPUT_CAUSALITY_PARAMETER(vr)
#define ROW_REAL_OUTPUT(vr, name, causality, member, start) REAL_OUTPUT_##causality(vr)
#define ROW_OTHER(vr, name, causality, member, start)
static const int realOutputs[] = {MODEL_VARIABLES(ROW_REAL_OUTPUT, ROW_OTHER, ROW_OTHER, ROW_OTHER) - 1};

/* Error if a Real output is not finite (never returned with OK): names it and what made it. */
static Status checkOutputs(ModelInstance *comp, const char *where) {
    const int *vr;
    for (vr = realOutputs; *vr >= 0; vr++) {
        const VariableInfo *v = &modelVariables[*vr];
        double x = *VALUE(comp, *vr, double);
        char inputs[400], parameters[400];
        if (isfinite(x)) continue;
        listValues(comp, CAUSALITY_INPUT, inputs, sizeof inputs);
        listValues(comp, CAUSALITY_PARAMETER, parameters, sizeof parameters);
        logError(comp, "%s: output %s = %g is not finite: refused; the inputs (%s) or parameters (%s) are "
                 "outside what the model can compute", where, v->name, x, *inputs ? inputs : "none",
                 *parameters ? parameters : "none");
        return Error;
    }
    return OK;
}

/* Bring the outputs up to date with the inputs and parameters (before the first doStep). */
static Status refresh(ModelInstance *comp) {
    Status s = OK, e;
    if (comp->parametersChanged) {
        s = build(comp);
        if (s >= Error) return fail(comp, s);
    }
    e = modelEvaluate(comp);
    if (e > s) s = e;
    if (s >= Error) return fail(comp, s);
    if (checkOutputs(comp, "initialization") >= Error) return fail(comp, Error);
    comp->stale = 0;
    return s;
}

Status setupExperiment(ModelInstance *comp, double startTime) {
    if (!isfinite(startTime)) {
        logError(comp, "setupExperiment: start time %g is not finite", startTime);
        return fail(comp, Error);
    }
    comp->startTime = comp->time = startTime;
    comp->stale = 1;
    return OK;
}

Status enterInitializationMode(ModelInstance *comp) {
    comp->state = InitializationMode;
    comp->stale = 1;
    return OK;
}

Status exitInitializationMode(ModelInstance *comp) {
    Status s = refresh(comp);
    if (s < Error) comp->state = StepMode;
    return s;
}

Status doStep(ModelInstance *comp, double currentTime, double h) {
    Status s;
    if (!isfinite(currentTime)) {
        logError(comp, "doStep(%.17g, %.17g): the communication point %s", currentTime, h,
                 isnan(currentTime) ? "is NaN (not a number)" : "must be finite");
        return fail(comp, Error);
    }
    if (!isfinite(h) || !(h > 0.0)) {
        logError(comp, "doStep(%.17g, %.17g): the step size %s", currentTime, h,
                 isnan(h) ? "is NaN (not a number)" : "must be finite and positive");
        return fail(comp, Error);
    }
    /* after a discarding fault the model refuses every step anyway (and commands its safe state again) */
    if (!comp->terminateRequested && fabs(currentTime - comp->time) > STEP_TOLERANCE * h + 1e-12 * fabs(comp->time)) {
        logError(comp, "doStep(%.17g, %.17g): the communication point is not the last one reached, %.17g "
                 "(time cannot go back or jump ahead)", currentTime, h, comp->time);
        return fail(comp, Error);
    }
    if (comp->stepSize == 0.0) {
        s = modelSetStepSize(comp, h);
        if (s >= Error) return fail(comp, s);
        comp->stepSize = h;
    } else if (fabs(h - comp->stepSize) > STEP_TOLERANCE * comp->stepSize) {
        logError(comp, "doStep(%.17g, %.17g): the step size differs from the first one, %.17g "
                 "(the model is sampled/discretised at a fixed step: canHandleVariableCommunicationStepSize=false)",
                 currentTime, h, comp->stepSize);
        return fail(comp, Error);
    }
    s = modelStep(comp, currentTime, h);
    if (s >= Error) return fail(comp, s);
    if (s < Discard && checkOutputs(comp, "doStep") >= Error) return fail(comp, Error);
    if (s == Discard) { /* the models discard only on a fault that later steps cannot undo */
        comp->terminateRequested = 1;
        return s;
    }
    comp->time = currentTime + h;
    return s;
}

Status terminateModel(ModelInstance *comp) {
    if (comp->onTerminate) comp->onTerminate(comp);
    comp->state = Terminated;
    return OK;
}

/* -- values -------------------------------------------------------------------------------- */
static int checkReference(ModelInstance *comp, const char *function, uint32_t vr, VariableType type) {
    if (vr >= N_VARIABLES) {
        logError(comp, "%s: value reference %u does not exist (%d variables)", function, (unsigned)vr, N_VARIABLES);
        return 0;
    }
    if (modelVariables[vr].type != type) {
        logError(comp, "%s: value reference %u (%s) is a %s variable, not %s", function, (unsigned)vr,
                 modelVariables[vr].name, TYPE_NAMES[modelVariables[vr].type], TYPE_NAMES[type]);
        return 0;
    }
    return 1;
}

/* Error for a non-finite output: after a refused step or initialization its value stays, and an
 * output is never returned non-finite with OK. */
static int finiteOutputs(ModelInstance *comp, const char *function, const uint32_t vr[], size_t n,
                         const double value[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] >= N_VARIABLES || modelVariables[vr[i]].causality != CAUSALITY_OUTPUT || isfinite(value[i]))
            continue;
        logError(comp, "%s: output %s = %g is not finite (the step or initialization that made it was refused)",
                 function, modelVariables[vr[i]].name, value[i]);
        return 0;
    }
    return 1;
}

/* Outputs up to date before a get: recompute before the first doStep (base.py _get). */
static Status prepareGet(ModelInstance *comp) {
    if (comp->stale && (comp->state & (Instantiated | InitializationMode))) return refresh(comp);
    return OK;
}

#define GETTER(Function, CType, TYPE)                                                        \
    Status Function(ModelInstance *comp, const uint32_t vr[], size_t n, CType value[]) {     \
        size_t i;                                                                            \
        Status s = prepareGet(comp);                                                         \
        if (s >= Error) return s;                                                            \
        if (n && (!vr || !value)) {                                                          \
            logError(comp, #Function ": NULL array");                                        \
            return fail(comp, Error);                                                        \
        }                                                                                    \
        for (i = 0; i < n; i++) {                                                            \
            if (TYPE == TYPE_REAL && vr[i] == N_VARIABLES && comp->fmiVersion == 3) {        \
                value[i] = (CType)comp->time; /* FMI 3 independent variable */             \
                continue;                                                                    \
            }                                                                                \
            if (!checkReference(comp, #Function, vr[i], TYPE)) return fail(comp, Error);     \
            value[i] = *VALUE(comp, vr[i], CType);                                           \
        }                                                                                    \
        return s;                                                                            \
    }

static GETTER(getRealValues, double, TYPE_REAL)
GETTER(getInteger, int32_t, TYPE_INTEGER)
GETTER(getBoolean, int, TYPE_BOOLEAN)

Status getReal(ModelInstance *comp, const uint32_t vr[], size_t n, double value[]) {
    Status s = getRealValues(comp, vr, n, value);
    if (s >= Error) return s;
    if (!finiteOutputs(comp, "getReal", vr, n, value)) return fail(comp, Error);
    return s;
}

Status getString(ModelInstance *comp, const uint32_t vr[], size_t n, const char *value[]) {
    size_t i;
    Status s = prepareGet(comp);
    if (s >= Error) return s;
    if (n && (!vr || !value)) {
        logError(comp, "getString: NULL array");
        return fail(comp, Error);
    }
    for (i = 0; i < n; i++) {
        if (!checkReference(comp, "getString", vr[i], TYPE_STRING)) return fail(comp, Error);
        value[i] = VALUE(comp, vr[i], char);
    }
    return s;
}

/* May vr be set now? Outputs never; parameters until exitInitializationMode; inputs until terminate. */
static int checkSettable(ModelInstance *comp, const char *function, uint32_t vr, VariableType type) {
    const VariableInfo *v;
    if (!checkReference(comp, function, vr, type)) return 0;
    v = &modelVariables[vr];
    if (v->causality == CAUSALITY_OUTPUT) {
        logError(comp, "%s: %s is an output and cannot be set", function, v->name);
        return 0;
    }
    if (v->causality == CAUSALITY_PARAMETER && !(comp->state & (Instantiated | InitializationMode))) {
        logError(comp, "%s: parameter %s is fixed after initialization", function, v->name);
        return 0;
    }
    return 1;
}

/* Every vr settable (checked before any value changes: a refused set changes nothing). */
static int checkSettableArray(ModelInstance *comp, const char *function, const uint32_t vr[], size_t n,
                              const void *value, VariableType type) {
    size_t i;
    if (n && (!vr || !value)) {
        logError(comp, "%s: NULL array", function);
        return 0;
    }
    for (i = 0; i < n; i++)
        if (!checkSettable(comp, function, vr[i], type)) return 0;
    return 1;
}

static void afterSet(ModelInstance *comp, uint32_t vr) {
    if (modelVariables[vr].causality == CAUSALITY_PARAMETER) comp->parametersChanged = 1;
    if (comp->state != StepMode) comp->stale = 1;
}

Status setReal(ModelInstance *comp, const uint32_t vr[], size_t n, const double value[]) {
    size_t i;
    if (!checkSettableArray(comp, "setReal", vr, n, value, TYPE_REAL)) return fail(comp, Error);
    for (i = 0; i < n; i++) {
        if (!ACCEPT_NONFINITE_INPUTS && modelVariables[vr[i]].causality == CAUSALITY_INPUT && !isfinite(value[i])) {
            logError(comp, "setReal: input %s = %g is not finite", modelVariables[vr[i]].name, value[i]);
            return fail(comp, Error);
        }
        if (modelVariables[vr[i]].causality == CAUSALITY_PARAMETER && isnan(value[i])) {
            logError(comp, "setReal: parameter %s = NaN", modelVariables[vr[i]].name);
            return fail(comp, Error);
        }
    }
    for (i = 0; i < n; i++) {
        *VALUE(comp, vr[i], double) = value[i];
        afterSet(comp, vr[i]);
    }
    return OK;
}

#define SETTER(Function, CType, TYPE, stored)                                                    \
    Status Function(ModelInstance *comp, const uint32_t vr[], size_t n, const CType value[]) {   \
        size_t i;                                                                                \
        if (!checkSettableArray(comp, #Function, vr, n, value, TYPE)) return fail(comp, Error);  \
        for (i = 0; i < n; i++) {                                                                \
            *VALUE(comp, vr[i], CType) = (stored);                                               \
            afterSet(comp, vr[i]);                                                               \
        }                                                                                        \
        return OK;                                                                               \
    }

SETTER(setInteger, int32_t, TYPE_INTEGER, value[i])
SETTER(setBoolean, int, TYPE_BOOLEAN, value[i] ? 1 : 0)

Status setString(ModelInstance *comp, const uint32_t vr[], size_t n, const char *const value[]) {
    size_t i;
    if (!checkSettableArray(comp, "setString", vr, n, value, TYPE_STRING)) return fail(comp, Error);
    for (i = 0; i < n; i++) {
        if (!value[i] || strlen(value[i]) >= STRING_CAPACITY) {
            logError(comp, "setString: %s: %s", modelVariables[vr[i]].name,
                     value[i] ? "longer than " "the capacity of the FMU" : "NULL string");
            return fail(comp, Error);
        }
    }
    for (i = 0; i < n; i++) {
        strcpy(VALUE(comp, vr[i], char), value[i]);
        afterSet(comp, vr[i]);
    }
    return OK;
}

/* -- time grid (fmus/slaves/base.py tick, tick_time) -------------------------------------- */
long long tickIndex(double t, double h) {
    return (long long)nearbyint(t / h); /* default rounding mode: half to even, as Python round() */
}

double tickTime(double t, double h) {
    long long k = tickIndex(t, h);
    double scale = fabs(t) > 1.0 ? fabs(t) : 1.0;
    if (fabs((double)k * h - t) <= 1e-9 * scale) return (double)(k + 1) * h;
    return t + h;
}

/* -- helpers of the models ---------------------------------------------------------------- */
Status holdLinearModel(ModelInstance *comp, const char *model, const char *matrix, int n, int m, const double *a,
                       const double *b, double h, double *phi, double *gamma) {
    if (zeroOrderHold(n, m, a, b, h, phi, gamma)) return OK;
    logError(comp, "zero-order hold of the %s failed for h = %g (non-finite %s)", model, h, matrix);
    return Error;
}

/* -- FMU state ----------------------------------------------------------------------------- */
static long findState(ModelInstance *comp, const FmuState *s) {
    size_t i;
    for (i = 0; i < comp->nStates; i++)
        if (comp->states[i] == s) return (long)i;
    return -1;
}

static FmuState *newState(ModelInstance *comp) {
    FmuState *s;
    if (comp->nStates == comp->capacityStates) {
        size_t capacity = comp->capacityStates ? 2 * comp->capacityStates : 8;
        FmuState **grown = (FmuState **)realloc(comp->states, capacity * sizeof *grown);
        if (!grown) return NULL;
        comp->states = grown;
        comp->capacityStates = capacity;
    }
    s = (FmuState *)calloc(1, stateSize());
    if (!s) return NULL;
    s->magic = STATE_MAGIC;
    comp->states[comp->nStates++] = s;
    return s;
}

static int checkState(ModelInstance *comp, const char *function, const FmuState *s) {
    if (!s) {
        logError(comp, "%s: NULL FMU state", function);
        return 0;
    }
    if (findState(comp, s) < 0) {
        logError(comp, "%s: not a live FMU state of this instance (freed, or made by another instance)", function);
        return 0;
    }
    return 1;
}

Status getFmuState(ModelInstance *comp, FmuState **state) {
    FmuState *s;
    Status status;
    if (!state) {
        logError(comp, "getFMUstate: NULL pointer");
        return fail(comp, Error);
    }
    status = prepareGet(comp);
    if (status >= Error) return status;
    if (*state) {
        if (!checkState(comp, "getFMUstate", *state)) return fail(comp, Error);
        s = *state;
    } else {
        s = newState(comp);
        if (!s) {
            logError(comp, "getFMUstate: out of memory");
            return fail(comp, Error);
        }
    }
    SAVED_FIELDS(SAVE_FIELD)
    memcpy(stateInternal(s), comp->internal, modelInternalSize);
    *state = s;
    return OK;
}

static int sameParameters(const ModelData *a, const ModelData *b) {
    int vr;
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const VariableInfo *v = &modelVariables[vr];
        const char *pa = (const char *)a + v->offset, *pb = (const char *)b + v->offset;
        size_t size;
        if (v->causality != CAUSALITY_PARAMETER) continue;
        if (v->type == TYPE_STRING) {
            if (strcmp(pa, pb) != 0) return 0;
            continue;
        }
        size = v->type == TYPE_REAL ? sizeof(double) : v->type == TYPE_INTEGER ? sizeof(int32_t) : sizeof(int);
        if (memcmp(pa, pb, size) != 0) return 0;
    }
    return 1;
}

Status setFmuState(ModelInstance *comp, FmuState *s) {
    if (!checkState(comp, "setFMUstate", s)) return fail(comp, Error);
    if (s->built && (!comp->built || !sameParameters(&comp->data, &s->data))) {
        /* the saved state's parameters: rebuild the model's resources (e.g. a CSV table) first */
        Status b;
        comp->data = s->data;
        b = build(comp);
        if (b >= Error) return fail(comp, b);
    }
    SAVED_FIELDS(RESTORE_FIELD)
    memcpy(comp->internal, stateInternal(s), modelInternalSize);
    return OK;
}

Status freeFmuState(ModelInstance *comp, FmuState **state) {
    long i;
    if (!state) {
        logError(comp, "freeFMUstate: NULL pointer");
        return fail(comp, Error);
    }
    if (!*state) return OK; /* FMI: freeing NULL is a no-op */
    i = findState(comp, *state);
    if (i < 0) {
        logError(comp, "freeFMUstate: not a live FMU state of this instance (freed twice, or made by another instance)");
        return fail(comp, Error);
    }
    (*state)->magic = 0;
    free(*state);
    comp->states[i] = comp->states[--comp->nStates];
    *state = NULL;
    return OK;
}

Status serializedFmuStateSize(ModelInstance *comp, FmuState *state, size_t *size) {
    if (!checkState(comp, "serializedFMUstateSize", state) || !size) return fail(comp, Error);
    *size = sizeof SERIAL_HEADER + stateSize();
    return OK;
}

Status serializeFmuState(ModelInstance *comp, FmuState *state, unsigned char bytes[], size_t size) {
    if (!checkState(comp, "serializeFMUstate", state)) return fail(comp, Error);
    if (!bytes || size < sizeof SERIAL_HEADER + stateSize()) {
        logError(comp, "serializeFMUstate: buffer of %lu bytes, need %lu", (unsigned long)size,
                 (unsigned long)(sizeof SERIAL_HEADER + stateSize()));
        return fail(comp, Error);
    }
    memcpy(bytes, SERIAL_HEADER, sizeof SERIAL_HEADER);
    memcpy(bytes + sizeof SERIAL_HEADER, state, stateSize());
    return OK;
}

Status deserializeFmuState(ModelInstance *comp, const unsigned char bytes[], size_t size, FmuState **state) {
    FmuState *s;
    ModelState mode;
    if (!state || !bytes) {
        logError(comp, "deserializeFMUstate: NULL pointer");
        return fail(comp, Error);
    }
    if (size != sizeof SERIAL_HEADER + stateSize() || memcmp(bytes, SERIAL_HEADER, sizeof SERIAL_HEADER) != 0) {
        logError(comp, "deserializeFMUstate: %lu bytes that are not a serialized state of this FMU "
                 "(" MODEL_IDENTIFIER_STRING ", this build)", (unsigned long)size);
        return fail(comp, Error);
    }
    if (*state && !checkState(comp, "deserializeFMUstate", *state)) return fail(comp, Error);
    s = *state ? *state : newState(comp);
    if (!s) {
        logError(comp, "deserializeFMUstate: out of memory");
        return fail(comp, Error);
    }
    memcpy(s, bytes + sizeof SERIAL_HEADER, stateSize());
    mode = s->state;
    if (s->magic != STATE_MAGIC || !(mode == Instantiated || mode == InitializationMode || mode == StepMode ||
                                      mode == Terminated)) {
        logError(comp, "deserializeFMUstate: corrupt state");
        s->magic = STATE_MAGIC;
        s->state = Instantiated;
        freeFmuState(comp, &s);
        return fail(comp, Error);
    }
    *state = s;
    return OK;
}
