/* The instance every native escmrac FMU shares, and the hooks a model implements.
 *
 * After the Reference-FMUs (modelica/Reference-FMUs include/model.h): one ModelInstance per FMU
 * instance, holding the mode, the variables (ModelData, generated into the model's config.h
 * from the Python slave's declare()), the model's own pointer-free internal block and the
 * callbacks. src/cosimulation.c does everything that is not model-specific (life cycle checks,
 * value access through the generated variable table, logging, FMU state); src/fmi2Functions.c
 * and src/fmi3Functions.c map one FMI API each onto it. A model's model.c holds only the hooks
 * declared at the end of this file, as fmus/slaves/base.py's build/evaluate/advance.
 *
 * C99, libm only. No allocation and no blocking call in doStep.
 */
#ifndef ESCMRAC_MODEL_H
#define ESCMRAC_MODEL_H

#include <stddef.h>
#include <stdint.h>

#include "config.h"

#ifndef ACCEPT_NONFINITE_INPUTS
#define ACCEPT_NONFINITE_INPUTS 0 /* a model may accept NaN/inf inputs (e.g. to raise an alarm) */
#endif

/* Same numbers as fmi2Status and fmi3Status. */
typedef enum { OK = 0, Warning = 1, Discard = 2, Error = 3, Fatal = 4 } Status;

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_STRING } VariableType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT } Causality;

/* Life-cycle states; every entry point checks its allowed set (a bit mask). */
typedef enum {
    StartAndEnd        = 1 << 0,
    Instantiated       = 1 << 1,
    InitializationMode = 1 << 2,
    StepMode           = 1 << 3,
    Terminated         = 1 << 4,
    ErrorState         = 1 << 5
} ModelState;

typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
    size_t offset; /* of the value in ModelData */
} VariableInfo;

/* One row per value reference, in value-reference order (src/cosimulation.c, from config.h). */
extern const VariableInfo modelVariables[N_VARIABLES];

typedef void (*LogFunction)(void *instance, Status status, const char *category, const char *message);

typedef struct FmuState FmuState;

typedef struct ModelInstance {
    char *instanceName;
    char *resourceLocation;  /* as passed to instantiate (a file: URI in FMI 2, a path in FMI 3) */
    int fmiVersion;          /* 2 or 3 */
    ModelState state;
    double startTime;
    double time;             /* start time + the sum of the step sizes */
    double stepSize;         /* fixed by the first doStep; 0 before it */
    int loggingOn;
    int built;               /* modelBuild ran for the current parameters */
    int parametersChanged;
    int stale;               /* outputs must be recomputed (modelEvaluate) before a get */
    int terminateRequested;  /* a step was discarded for good (a fault): the host must stop
                              * (fmi2Terminated true, FMI 3 terminateSimulation true) */
    ModelData data;          /* every variable, in the order of config.h */
    void *internal;          /* the model's own state: modelInternalSize bytes, no pointers */
    void *resources;         /* the model's non-state resources (file tables, sockets) */
    LogFunction log;         /* set by the FMI 2 or FMI 3 wrapper */
    void *logContext;        /* the wrapper's logger data */
    void (*onTerminate)(struct ModelInstance *comp); /* set by a model that acts at terminate (HIL: end the session) */
    FmuState **states;       /* live FMU states made by this instance (foreign/freed ones are refused) */
    size_t nStates, capacityStates;
} ModelInstance;

/* -- src/cosimulation.c: used by the FMI wrappers ------------------------------------------ */
ModelInstance *createModelInstance(const char *instanceName, const char *instantiationToken,
                                   const char *resourceLocation, int fmiVersion, int loggingOn,
                                   LogFunction log, void *logContext);
void freeModelInstance(ModelInstance *comp);
Status resetModel(ModelInstance *comp);
void modelLog(ModelInstance *comp, Status status, const char *category, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
#define logError(comp, ...) modelLog((comp), Error, "logStatusError", __VA_ARGS__)
/* Returns 1 if the call is allowed in the current state; else logs why and returns 0. */
int allowedIn(ModelInstance *comp, const char *function, int mask);
Status setupExperiment(ModelInstance *comp, double startTime);
Status enterInitializationMode(ModelInstance *comp);
Status exitInitializationMode(ModelInstance *comp);
Status doStep(ModelInstance *comp, double currentTime, double stepSize);
Status terminateModel(ModelInstance *comp);

Status getReal(ModelInstance *comp, const uint32_t vr[], size_t n, double value[]);
Status getInteger(ModelInstance *comp, const uint32_t vr[], size_t n, int32_t value[]);
Status getBoolean(ModelInstance *comp, const uint32_t vr[], size_t n, int value[]); /* 0/1 */
Status getString(ModelInstance *comp, const uint32_t vr[], size_t n, const char *value[]);
Status setReal(ModelInstance *comp, const uint32_t vr[], size_t n, const double value[]);
Status setInteger(ModelInstance *comp, const uint32_t vr[], size_t n, const int32_t value[]);
Status setBoolean(ModelInstance *comp, const uint32_t vr[], size_t n, const int value[]);
Status setString(ModelInstance *comp, const uint32_t vr[], size_t n, const char *const value[]);

Status getFmuState(ModelInstance *comp, FmuState **state);  /* *state NULL: a new one */
Status setFmuState(ModelInstance *comp, FmuState *state);
Status freeFmuState(ModelInstance *comp, FmuState **state);
Status serializedFmuStateSize(ModelInstance *comp, FmuState *state, size_t *size);
Status serializeFmuState(ModelInstance *comp, FmuState *state, unsigned char bytes[], size_t size);
Status deserializeFmuState(ModelInstance *comp, const unsigned char bytes[], size_t size, FmuState **state);

/* Communication-point index k = round(t / h) (half to even, as Python's round) and the end of
 * doStep(t, h): (k + 1) h on the grid t = k h, else t + h (fmus/slaves/base.py tick, tick_time). */
long long tickIndex(double t, double h);
double tickTime(double t, double h);

/* -- src/cosimulation.c: used by the models ----------------------------------------------- */
/* modelSetStepSize of a linear model x' = A x + B w (n states, m inputs): its exact zero-order
 * hold for h into (Phi, Gamma) (zoh.h), or Error logged with the model's name and its matrix A. */
Status holdLinearModel(ModelInstance *comp, const char *model, const char *matrix, int n, int m, const double *a,
                       const double *b, double h, double *phi, double *gamma);

/* -- the hooks: each model's model.c ------------------------------------------------------- */
extern const size_t modelInternalSize;
/* Parameters -> internal (derived matrices, initial state); Error (logged) for bad parameters. */
Status modelBuild(ModelInstance *comp);
/* Outputs from the current inputs and internal state, without advancing (Initialization Mode). */
Status modelEvaluate(ModelInstance *comp);
/* Once, at the first doStep, with the step size every later step uses (e.g. the exact ZOH). */
Status modelSetStepSize(ModelInstance *comp, double h);
/* doStep(t, h): advance the internal state and set the outputs; no allocation, no blocking. */
Status modelStep(ModelInstance *comp, double t, double h);
/* Release comp->resources (called at reset, before a rebuild and at freeInstance). */
void modelFreeResources(ModelInstance *comp);

#define INTERNAL(comp, Type) ((Type *)(comp)->internal)
#define M(comp) (&(comp)->data)

#endif
