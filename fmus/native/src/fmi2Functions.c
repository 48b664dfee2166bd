/* FMI 2.0 co-simulation API over src/cosimulation.c (one entry point each, a state mask each). */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

#define MASK_ANY (Instantiated | InitializationMode | StepMode | Terminated | ErrorState)
#define MASK_GET (Instantiated | InitializationMode | StepMode | Terminated | ErrorState)
#define MASK_SET (Instantiated | InitializationMode | StepMode)

#define ENTER(function, mask)                                   \
    ModelInstance *comp = (ModelInstance *)c;                   \
    if (!comp) return fmi2Error;                                \
    if (!allowedIn(comp, function, (mask))) return fmi2Error

typedef struct {
    fmi2CallbackFunctions functions;
} Fmi2Context;

/* The host's logger is printf-like: the formatted message goes out with every % doubled. */
static void fmi2Log(void *instance, Status status, const char *category, const char *message) {
    ModelInstance *comp = (ModelInstance *)instance;
    Fmi2Context *context = (Fmi2Context *)comp->logContext;
    char escaped[2048];
    size_t i = 0;
    if (!context || !context->functions.logger) return;
    for (; *message && i + 2 < sizeof escaped; message++) {
        if (*message == '%') escaped[i++] = '%';
        escaped[i++] = *message;
    }
    escaped[i] = '\0';
    context->functions.logger(context->functions.componentEnvironment, comp->instanceName,
                              (fmi2Status)status, category, escaped);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ENTER("fmi2SetDebugLogging", MASK_ANY);
    (void)nCategories;
    (void)categories;
    comp->loggingOn = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Fmi2Context *context = (Fmi2Context *)calloc(1, sizeof *context);
    ModelInstance probe, *comp;
    (void)visible;
    if (!context) return NULL;
    if (functions) context->functions = *functions;
    memset(&probe, 0, sizeof probe);
    probe.instanceName = (char *)(instanceName ? instanceName : "?");
    probe.log = fmi2Log;
    probe.logContext = context;
    if (fmuType != fmi2CoSimulation) {
        logError(&probe, "fmi2Instantiate: " MODEL_IDENTIFIER_STRING " implements co-simulation only");
        free(context);
        return NULL;
    }
    comp = createModelInstance(instanceName, fmuGUID, fmuResourceLocation, 2, loggingOn ? 1 : 0, fmi2Log, context);
    if (!comp) free(context);
    return comp;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    void *context;
    if (!comp) return;
    context = comp->logContext;
    freeModelInstance(comp);
    free(context);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER("fmi2SetupExperiment", Instantiated);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi2Status)setupExperiment(comp, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ENTER("fmi2EnterInitializationMode", Instantiated);
    return (fmi2Status)enterInitializationMode(comp);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ENTER("fmi2ExitInitializationMode", InitializationMode);
    return (fmi2Status)exitInitializationMode(comp);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ENTER("fmi2Terminate", StepMode | ErrorState); /* hosts end a failed run with terminate */
    return (fmi2Status)terminateModel(comp);
}

fmi2Status fmi2Reset(fmi2Component c) {
    ENTER("fmi2Reset", MASK_ANY);
    return (fmi2Status)resetModel(comp);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ENTER("fmi2GetReal", MASK_GET);
    return (fmi2Status)getReal(comp, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    ENTER("fmi2GetInteger", MASK_GET);
    return (fmi2Status)getInteger(comp, vr, nvr, (int32_t *)value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    ENTER("fmi2GetBoolean", MASK_GET);
    return (fmi2Status)getBoolean(comp, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ENTER("fmi2GetString", MASK_GET);
    return (fmi2Status)getString(comp, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    ENTER("fmi2SetReal", MASK_SET);
    return (fmi2Status)setReal(comp, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    ENTER("fmi2SetInteger", MASK_SET);
    return (fmi2Status)setInteger(comp, vr, nvr, (const int32_t *)value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    ENTER("fmi2SetBoolean", MASK_SET);
    return (fmi2Status)setBoolean(comp, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ENTER("fmi2SetString", MASK_SET);
    return (fmi2Status)setString(comp, vr, nvr, value);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER("fmi2GetFMUstate", MASK_ANY);
    return (fmi2Status)getFmuState(comp, (FmuState **)FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ENTER("fmi2SetFMUstate", MASK_ANY);
    return (fmi2Status)setFmuState(comp, (FmuState *)FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER("fmi2FreeFMUstate", MASK_ANY);
    return (fmi2Status)freeFmuState(comp, (FmuState **)FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ENTER("fmi2SerializedFMUstateSize", MASK_ANY);
    return (fmi2Status)serializedFmuStateSize(comp, (FmuState *)FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ENTER("fmi2SerializeFMUstate", MASK_ANY);
    return (fmi2Status)serializeFmuState(comp, (FmuState *)FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ENTER("fmi2DeSerializeFMUstate", MASK_ANY);
    return (fmi2Status)deserializeFmuState(comp, (const unsigned char *)serializedState, size, (FmuState **)FMUstate);
}

static fmi2Status notProvided(ModelInstance *comp, const char *function) {
    logError(comp, "%s: not provided by " MODEL_IDENTIFIER_STRING " (see its modelDescription)", function);
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ENTER("fmi2GetDirectionalDerivative", MASK_ANY);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return notProvided(comp, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    ENTER("fmi2SetRealInputDerivatives", MASK_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    return notProvided(comp, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    ENTER("fmi2GetRealOutputDerivatives", MASK_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    return notProvided(comp, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ENTER("fmi2DoStep", StepMode);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)doStep(comp, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ENTER("fmi2CancelStep", MASK_ANY);
    return notProvided(comp, "fmi2CancelStep (doStep never returns fmi2Pending)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ENTER("fmi2GetStatus", MASK_ANY);
    (void)s; (void)value;
    return fmi2Discard; /* only for asynchronous doStep, which this FMU never does */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ENTER("fmi2GetRealStatus", MASK_ANY);
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = comp->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ENTER("fmi2GetIntegerStatus", MASK_ANY);
    (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ENTER("fmi2GetBooleanStatus", MASK_ANY);
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = comp->terminateRequested ? fmi2True : fmi2False; /* after a Discard that is for good (4.2.3) */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ENTER("fmi2GetStringStatus", MASK_ANY);
    (void)s; (void)value;
    return fmi2Discard;
}
