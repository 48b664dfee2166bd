/* Linked statically with one model's FMI 2.0 or FMI 3.0 sources (-DFMI_VERSION=2 or 3) and built
 * with AddressSanitizer and UndefinedBehaviorSanitizer by tests/test_native_sanitizers.py: a
 * normal run, the FMU state functions, and every misuse of docs/fmus.md, each of which must
 * return Error (never crash, leak or read out of bounds). Exit status = failed expectations. */
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if FMI_VERSION == 3
#define INSTANTIATION_TOKEN INSTANTIATION_TOKEN_FMI3
#include "fmi3Functions.h"
#else
#define INSTANTIATION_TOKEN INSTANTIATION_TOKEN_FMI2
#include "fmi2Functions.h"
#endif
#include "model.h"

static int failures, logged;

/* -- one API for both versions --------------------------------------------------------- */
#if FMI_VERSION == 3
typedef fmi3Instance Instance;
typedef fmi3FMUState State;
typedef fmi3ValueReference Vr;
typedef fmi3Byte Byte;
enum { OKAY = fmi3OK, ERROR = fmi3Error };
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category; (void)message;
    if (status >= fmi3Error) logged++;
}
static Instance instantiate(const char *token) {
    return fmi3InstantiateCoSimulation("driver", token, "/tmp/", false, false, false, false, NULL, 0, NULL, logger, NULL);
}
static int instantiateModelExchange(void) {
    return fmi3InstantiateModelExchange("x", INSTANTIATION_TOKEN, "", false, false, NULL, logger) != NULL;
}
static int initialize(Instance c) {
    fmi3EnterInitializationMode(c, false, 0.0, 0.0, false, 0.0);
    return fmi3ExitInitializationMode(c);
}
static int step(Instance c, double t, double h) {
    bool event, terminate, early;
    double last;
    return fmi3DoStep(c, t, h, true, &event, &terminate, &early, &last);
}
#define getReal(c, vr, n, v) fmi3GetFloat64(c, vr, n, v, n)
#define setReal(c, vr, n, v) fmi3SetFloat64(c, vr, n, v, n)
#define getState fmi3GetFMUState
#define setState fmi3SetFMUState
#define freeState fmi3FreeFMUState
#define stateSize fmi3SerializedFMUStateSize
#define serialize fmi3SerializeFMUState
#define deserialize fmi3DeserializeFMUState
#define reset fmi3Reset
#define terminate fmi3Terminate
#define freeInstance fmi3FreeInstance
#else
typedef fmi2Component Instance;
typedef fmi2FMUstate State;
typedef fmi2ValueReference Vr;
typedef fmi2Byte Byte;
enum { OKAY = fmi2OK, ERROR = fmi2Error };
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)category; (void)message;
    if (status >= fmi2Error) logged++;
}
static fmi2CallbackFunctions callbacks = {logger, NULL, NULL, NULL, NULL};
static Instance instantiate(const char *token) {
    return fmi2Instantiate("driver", fmi2CoSimulation, token, "file:///tmp/", &callbacks, fmi2False, fmi2False);
}
static int instantiateModelExchange(void) {
    return fmi2Instantiate("x", fmi2ModelExchange, INSTANTIATION_TOKEN, "", &callbacks, fmi2False, fmi2False) != NULL;
}
static int initialize(Instance c) {
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    return fmi2ExitInitializationMode(c);
}
static int step(Instance c, double t, double h) { return fmi2DoStep(c, t, h, fmi2True); }
#define getReal fmi2GetReal
#define setReal fmi2SetReal
#define getState fmi2GetFMUstate
#define setState fmi2SetFMUstate
#define freeState fmi2FreeFMUstate
#define stateSize fmi2SerializedFMUstateSize
#define serialize fmi2SerializeFMUstate
#define deserialize(c, b, n, s) fmi2DeSerializeFMUstate(c, b, n, s)
#define reset fmi2Reset
#define terminate fmi2Terminate
#define freeInstance fmi2FreeInstance
#endif

#define EXPECT(what, call, status)                                                             \
    do {                                                                                       \
        int before = logged;                                                                   \
        int got = (int)(call);                                                                 \
        if (got != (status) || ((status) == ERROR && logged == before)) {                      \
            fprintf(stderr, "%s: %s returned %d (expected %d, logged %d)\n", MODEL_IDENTIFIER_STRING, \
                    what, (int)got, (int)(status), logged - before);                          \
            failures++;                                                                        \
        }                                                                                      \
    } while (0)

static Instance fresh(int initialized) {
    Instance c = instantiate(INSTANTIATION_TOKEN);
    if (!c) {
        fprintf(stderr, "instantiate failed\n");
        exit(100);
    }
    if (initialized && initialize(c) != OKAY) failures++;
    return c;
}

static int find(Causality causality, VariableType type) {
    int vr;
    for (vr = 0; vr < N_VARIABLES; vr++)
        if (modelVariables[vr].causality == causality && modelVariables[vr].type == type) return vr;
    return -1;
}

int main(void) {
    const double h = 1e-3;
    Instance c, other;
    State state = NULL, foreign = NULL, copy = NULL, freed;
    Vr all[N_VARIABLES], vr;
    double values[N_VARIABLES], nan = NAN, x;
    size_t size;
    unsigned char *bytes;
    int i, n = 0, input = find(CAUSALITY_INPUT, TYPE_REAL), output = find(CAUSALITY_OUTPUT, TYPE_REAL);

    /* a normal run with every Real read each step, state saved, restored, serialized */
    c = fresh(1);
    for (i = 0; i < N_VARIABLES; i++)
        if (modelVariables[i].type == TYPE_REAL) all[n++] = (Vr)i;
    for (i = 0; i < 200; i++) {
        EXPECT("doStep", step(c, i * h, h), OKAY);
        EXPECT("getReal", getReal(c, all, n, values), OKAY);
        if (i == 100) EXPECT("getFMUstate", getState(c, &state), OKAY);
    }
    EXPECT("setFMUstate", setState(c, state), OKAY);
    EXPECT("serializedFMUstateSize", stateSize(c, state, &size), OKAY);
    bytes = (unsigned char *)malloc(size);
    EXPECT("serializeFMUstate", serialize(c, state, (Byte *)bytes, size), OKAY);
    EXPECT("deSerializeFMUstate", deserialize(c, (Byte *)bytes, size, &copy), OKAY);
    EXPECT("setFMUstate(copy)", setState(c, copy), OKAY);
    /* misuse of states: garbage, truncated, freed, freed twice, foreign, NULL */
    bytes[0] ^= 0xff;
    EXPECT("deSerialize(garbage)", deserialize(c, (Byte *)bytes, size, &copy), ERROR);
    EXPECT("deSerialize(truncated)", deserialize(c, (Byte *)bytes, size - 1, &copy), ERROR);
    free(bytes);
    freed = state;
    EXPECT("freeFMUstate", freeState(c, &state), OKAY);
    EXPECT("setFMUstate(freed)", setState(c, freed), ERROR);
    EXPECT("freeFMUstate(freed)", freeState(c, &freed), ERROR);
    other = fresh(1);
    EXPECT("getFMUstate(other)", getState(other, &foreign), OKAY);
    EXPECT("setFMUstate(foreign)", setState(c, foreign), ERROR);
    EXPECT("setFMUstate(NULL)", setState(c, NULL), ERROR);
    freeInstance(other); /* frees its live state `foreign` too */
    EXPECT("reset", reset(c), OKAY);
    freeInstance(c); /* `copy` is still live: freed with the instance */

    /* life cycle misuse */
    c = fresh(0);
    EXPECT("doStep before initialization", step(c, 0.0, h), ERROR);
    freeInstance(c);
    c = fresh(1);
    EXPECT("doStep(h = 0)", step(c, 0.0, 0.0), ERROR);
    EXPECT("reset", reset(c), OKAY);
    freeInstance(c);
    c = fresh(1);
    EXPECT("doStep(h < 0)", step(c, 0.0, -h), ERROR);
    freeInstance(c);
    c = fresh(1);
    EXPECT("doStep(h = NaN)", step(c, 0.0, nan), ERROR);
    freeInstance(c);
    c = fresh(1);
    EXPECT("doStep", step(c, 0.0, h), OKAY);
    EXPECT("doStep(other h)", step(c, h, 2 * h), ERROR);
    freeInstance(c);
    c = fresh(1);
    EXPECT("terminate", terminate(c), OKAY);
    EXPECT("doStep after terminate", step(c, 0.0, h), ERROR);
    freeInstance(c);
    /* value misuse */
    c = fresh(1);
    vr = N_VARIABLES + 5;
    EXPECT("getReal(unknown vr)", getReal(c, &vr, 1, &x), ERROR);
    freeInstance(c);
    if (output >= 0) {
        c = fresh(1);
        vr = (Vr)output;
        x = 1.0;
        EXPECT("setReal(output)", setReal(c, &vr, 1, &x), ERROR);
        freeInstance(c);
    }
    if (input >= 0 && !ACCEPT_NONFINITE_INPUTS) {
        c = fresh(1);
        vr = (Vr)input;
        EXPECT("setReal(NaN input)", setReal(c, &vr, 1, &nan), ERROR);
        freeInstance(c);
    }
    if (step(NULL, 0.0, h) != ERROR) failures++; /* no instance: nothing to log with */
    if (instantiate("{wrong}") != NULL) failures++;
    if (instantiateModelExchange()) failures++;
    return failures;
}
