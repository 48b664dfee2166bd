/* FMI 3.0 co-simulation API over src/cosimulation.c (one entry point each, a state mask each).
 * Float64, Int32, Boolean and String variables (the types of fmus/slaves/base.py); every other
 * function of the standard is exported and returns fmi3Error with a log line. */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

#define MASK_ANY (Instantiated | InitializationMode | StepMode | Terminated | ErrorState)
#define MASK_GET (Instantiated | InitializationMode | StepMode | Terminated | ErrorState)
#define MASK_SET (Instantiated | InitializationMode | StepMode)

#define ENTER(function, mask)                                   \
    ModelInstance *comp = (ModelInstance *)instance;            \
    if (!comp) return fmi3Error;                                \
    if (!allowedIn(comp, function, (mask))) return fmi3Error

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logMessage;
} Fmi3Context;

static void fmi3Log(void *instance, Status status, const char *category, const char *message) {
    ModelInstance *comp = (ModelInstance *)instance;
    Fmi3Context *context = (Fmi3Context *)comp->logContext;
    if (context && context->logMessage)
        context->logMessage(context->environment, (fmi3Status)status, category, message);
}

static fmi3Status notProvided(ModelInstance *comp, const char *function) {
    if (!comp) return fmi3Error;
    logError(comp, "%s: not provided by " MODEL_IDENTIFIER_STRING " (see its modelDescription)", function);
    return fmi3Error;
}

static int sameCount(ModelInstance *comp, const char *function, size_t nvr, size_t nValues) {
    if (nvr == nValues) return 1;
    logError(comp, "%s: %lu value references but %lu values (all variables are scalars)", function,
             (unsigned long)nvr, (unsigned long)nValues);
    return 0;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ENTER("fmi3SetDebugLogging", MASK_ANY);
    (void)nCategories;
    (void)categories;
    comp->loggingOn = loggingOn ? 1 : 0;
    return fmi3OK;
}

static void logWithoutInstance(const char *name, fmi3InstanceEnvironment environment,
                               fmi3LogMessageCallback logMessage, const char *message) {
    Fmi3Context context;
    ModelInstance probe;
    context.environment = environment;
    context.logMessage = logMessage;
    memset(&probe, 0, sizeof probe);
    probe.instanceName = (char *)(name ? name : "?");
    probe.log = fmi3Log;
    probe.logContext = &context;
    logError(&probe, "%s", message);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    logWithoutInstance(instanceName, instanceEnvironment, logMessage,
                       "fmi3InstantiateModelExchange: " MODEL_IDENTIFIER_STRING " implements co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Fmi3Context *context;
    ModelInstance *comp;
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        logWithoutInstance(instanceName, instanceEnvironment, logMessage,
                           "fmi3InstantiateCoSimulation: event mode requested, but " MODEL_IDENTIFIER_STRING
                           " has no event mode (hasEventMode=false)");
        return NULL;
    }
    context = (Fmi3Context *)calloc(1, sizeof *context);
    if (!context) return NULL;
    context->environment = instanceEnvironment;
    context->logMessage = logMessage;
    comp = createModelInstance(instanceName, instantiationToken, resourcePath, 3, loggingOn ? 1 : 0, fmi3Log, context);
    if (!comp) free(context);
    return comp;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    logWithoutInstance(instanceName, instanceEnvironment, logMessage,
                       "fmi3InstantiateScheduledExecution: " MODEL_IDENTIFIER_STRING " implements co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    ModelInstance *comp = (ModelInstance *)instance;
    void *context;
    if (!comp) return;
    context = comp->logContext;
    freeModelInstance(comp);
    free(context);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Status s;
    ENTER("fmi3EnterInitializationMode", Instantiated);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    s = setupExperiment(comp, startTime);
    if (s >= Error) return (fmi3Status)s;
    return (fmi3Status)enterInitializationMode(comp);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ENTER("fmi3ExitInitializationMode", InitializationMode);
    return (fmi3Status)exitInitializationMode(comp);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ENTER("fmi3Terminate", StepMode | ErrorState); /* hosts end a failed run with terminate */
    return (fmi3Status)terminateModel(comp);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    ENTER("fmi3Reset", MASK_ANY);
    return (fmi3Status)resetModel(comp);
}

/* A get or set of an array that maps one-to-one onto src/cosimulation.c (the same element type). */
#define VALUES_CALL(Function, Const, FmiType, mask, core)                                                       \
    fmi3Status Function(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                        Const FmiType values[], size_t nValues) {                                             \
        ENTER(#Function, mask);                                                                               \
        if (!sameCount(comp, #Function, nValueReferences, nValues)) return fmi3Error;                         \
        return (fmi3Status)core(comp, valueReferences, nValueReferences, values);                             \
    }

VALUES_CALL(fmi3GetFloat64, , fmi3Float64, MASK_GET, getReal)

VALUES_CALL(fmi3GetInt32, , fmi3Int32, MASK_GET, getInteger)

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    size_t i;
    ENTER("fmi3GetBoolean", MASK_GET);
    if (!sameCount(comp, "fmi3GetBoolean", nValueReferences, nValues)) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        int value;
        Status s = getBoolean(comp, &valueReferences[i], 1, &value);
        if (s >= Error) return (fmi3Status)s;
        values[i] = value ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

VALUES_CALL(fmi3GetString, , fmi3String, MASK_GET, getString)

VALUES_CALL(fmi3SetFloat64, const, fmi3Float64, MASK_SET, setReal)

VALUES_CALL(fmi3SetInt32, const, fmi3Int32, MASK_SET, setInteger)

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    size_t i;
    ENTER("fmi3SetBoolean", MASK_SET);
    if (!sameCount(comp, "fmi3SetBoolean", nValueReferences, nValues)) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        int value = values[i] ? 1 : 0;
        Status s = setBoolean(comp, &valueReferences[i], 1, &value);
        if (s >= Error) return (fmi3Status)s;
    }
    return fmi3OK;
}

VALUES_CALL(fmi3SetString, const, fmi3String, MASK_SET, setString)

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER("fmi3GetFMUState", MASK_ANY);
    return (fmi3Status)getFmuState(comp, (FmuState **)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ENTER("fmi3SetFMUState", MASK_ANY);
    return (fmi3Status)setFmuState(comp, (FmuState *)FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER("fmi3FreeFMUState", MASK_ANY);
    return (fmi3Status)freeFmuState(comp, (FmuState **)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    ENTER("fmi3SerializedFMUStateSize", MASK_ANY);
    return (fmi3Status)serializedFmuStateSize(comp, (FmuState *)FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    ENTER("fmi3SerializeFMUState", MASK_ANY);
    return (fmi3Status)serializeFmuState(comp, (FmuState *)FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    ENTER("fmi3DeserializeFMUState", MASK_ANY);
    return (fmi3Status)deserializeFmuState(comp, serializedState, size, (FmuState **)FMUState);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Status s;
    ENTER("fmi3DoStep", StepMode);
    (void)noSetFMUStatePriorToCurrentPoint;
    s = doStep(comp, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = comp->terminateRequested ? fmi3True : fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = comp->time;
    return (fmi3Status)s;
}

/* -- the rest of the standard: exported, refused with a log line -------------------------- */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
#define REFUSE(name) { return notProvided((ModelInstance *)instance, #name); }
#define REFUSE_TYPE(name, Type)                                                                            \
    fmi3Status name(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    Type values[], size_t nValues) {                                                       \
        if (instance && nValueReferences == 0) return fmi3OK;                                              \
        return notProvided((ModelInstance *)instance, #name " (the FMU has no variable of this type)");    \
    }

REFUSE_TYPE(fmi3GetFloat32, fmi3Float32)
REFUSE_TYPE(fmi3GetInt8, fmi3Int8)
REFUSE_TYPE(fmi3GetUInt8, fmi3UInt8)
REFUSE_TYPE(fmi3GetInt16, fmi3Int16)
REFUSE_TYPE(fmi3GetUInt16, fmi3UInt16)
REFUSE_TYPE(fmi3GetUInt32, fmi3UInt32)
REFUSE_TYPE(fmi3GetInt64, fmi3Int64)
REFUSE_TYPE(fmi3GetUInt64, fmi3UInt64)
REFUSE_TYPE(fmi3SetFloat32, const fmi3Float32)
REFUSE_TYPE(fmi3SetInt8, const fmi3Int8)
REFUSE_TYPE(fmi3SetUInt8, const fmi3UInt8)
REFUSE_TYPE(fmi3SetInt16, const fmi3Int16)
REFUSE_TYPE(fmi3SetUInt16, const fmi3UInt16)
REFUSE_TYPE(fmi3SetUInt32, const fmi3UInt32)
REFUSE_TYPE(fmi3SetInt64, const fmi3Int64)
REFUSE_TYPE(fmi3SetUInt64, const fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) REFUSE(fmi3GetBinary)
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) REFUSE(fmi3SetBinary)
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) REFUSE(fmi3GetClock)
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) REFUSE(fmi3SetClock)
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) REFUSE(fmi3GetNumberOfVariableDependencies)
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) REFUSE(fmi3GetVariableDependencies)
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
    REFUSE(fmi3GetDirectionalDerivative)
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
    REFUSE(fmi3GetAdjointDerivative)
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) REFUSE(fmi3EnterConfigurationMode)
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) REFUSE(fmi3ExitConfigurationMode)
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) REFUSE(fmi3GetIntervalDecimal)
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) REFUSE(fmi3GetIntervalFraction)
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) REFUSE(fmi3GetShiftDecimal)
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
    REFUSE(fmi3GetShiftFraction)
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) REFUSE(fmi3SetIntervalDecimal)
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) REFUSE(fmi3SetIntervalFraction)
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) REFUSE(fmi3SetShiftDecimal)
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) REFUSE(fmi3SetShiftFraction)
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) REFUSE(fmi3EvaluateDiscreteStates)
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) REFUSE(fmi3UpdateDiscreteStates)
fmi3Status fmi3EnterEventMode(fmi3Instance instance) REFUSE(fmi3EnterEventMode)
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) REFUSE(fmi3EnterContinuousTimeMode)
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
    REFUSE(fmi3CompletedIntegratorStep)
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) REFUSE(fmi3SetTime)
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) REFUSE(fmi3SetContinuousStates)
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) REFUSE(fmi3GetContinuousStateDerivatives)
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
    REFUSE(fmi3GetEventIndicators)
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
    REFUSE(fmi3GetContinuousStates)
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
    REFUSE(fmi3GetNominalsOfContinuousStates)
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
    REFUSE(fmi3GetNumberOfEventIndicators)
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
    REFUSE(fmi3GetNumberOfContinuousStates)
fmi3Status fmi3EnterStepMode(fmi3Instance instance) REFUSE(fmi3EnterStepMode)
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) REFUSE(fmi3GetOutputDerivatives)
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) REFUSE(fmi3ActivateModelPartition)
