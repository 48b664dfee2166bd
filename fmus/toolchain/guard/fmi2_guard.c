/* fmi2_guard: the FMI 2.0 state machine and FMU-state handles in front of pythonfmu's library.
 *
 * pythonfmu 0.7.0 turns every Python exception into fmi2Fatal, hands the importer a raw PyObject*
 * as fmi2FMUstate (so fmi2SetFMUstate with a freed state dereferences freed memory and a second
 * fmi2FreeFMUstate frees it twice) and forwards calls in any order. This library sits between the
 * FMU's loader (binaries/linux64/<id>.so, fmus/toolchain/python_loader.c) and pythonfmu's library, which it
 * loads from beside itself (its own name with .so -> .pythonfmu.so), and:
 *
 *   - refuses, with a log line and NULL, fmi2Instantiate with a NULL or empty instance name or
 *     resource location, one that is no folder, or a GUID that is not the FMU's (resources/guid.txt);
 *   - refuses, with fmi2Error and a log line, calls outside the FMI 2.0 state machine: doStep
 *     before fmi2ExitInitializationMode, in Initialization Mode or after fmi2Terminate, a second
 *     fmi2Terminate (or one before Initialization Mode), setup/enter/exit out of order, a set
 *     after terminate, a step size <= 0;
 *   - gives out its own FMU-state tokens (never reused, looked up per instance): an unknown,
 *     freed or foreign token is fmi2Error, a second free is fmi2Error, nothing is dereferenced;
 *   - reports fmi2Error instead of fmi2Fatal when the slave refused a call without harm (the
 *     Python side raises FmuRefusal; its name is in the message pythonfmu logs).
 *
 * Compiled at build time (escmrac.fmus.toolchain.guard.guard_binary).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The FMI 2.0 types and the prototypes of the functions this library exports: the vendored
 * headers of the native FMUs (fmus/native/include/, on the include path; escmrac.fmus.toolchain.guard). */
#include "fmi2Functions.h"

typedef void finalizePythonInterpreterTYPE(void);

#define EXPORT FMI2_Export /* the header's: visibility("default") */

enum mode { INSTANTIATED, INITIALIZATION, STEP, TERMINATED };
static const char *MODE_NAME[] = {"Instantiated", "Initialization Mode", "Step Mode", "Terminated"};

typedef struct { uintptr_t token; fmi2FMUstate real; } State;

typedef struct {
    fmi2Component inner;
    enum mode mode;
    fmi2CallbackFunctions user;  /* the importer's callbacks */
    fmi2CallbackFunctions ours;  /* given to pythonfmu: our logger, environment = this guard */
    char *name;
    int refused;                 /* the last call's fatal was a harmless refusal */
    int logging;                 /* the importer's loggingOn: pythonfmu always logs (below) */
    State *states;
    size_t n_states, cap_states;
} Guard;

/* ---- pythonfmu's library, loaded once from beside this one -------------------------------- */
static void *real_lib;
static char real_error[512];

static void *real(const char *symbol) {
    if (!real_lib) {
        Dl_info info;
        if (!dladdr((void *)&real, &info) || !info.dli_fname) {
            snprintf(real_error, sizeof real_error, "fmi2_guard: cannot locate itself");
            return NULL;
        }
        size_t n = strlen(info.dli_fname);
        char *path = malloc(n + 16);
        if (!path) return NULL;
        memcpy(path, info.dli_fname, n + 1);
        if (n > 3 && strcmp(path + n - 3, ".so") == 0) path[n - 3] = '\0';
        strcat(path, ".pythonfmu.so");
        real_lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (!real_lib) snprintf(real_error, sizeof real_error, "fmi2_guard: %s", dlerror());
        free(path);
        if (!real_lib) return NULL;
    }
    return dlsym(real_lib, symbol);
}

/* REAL(fmi2DoStep): fmi2DoStep_real, pythonfmu's fmi2DoStep (the header's fmi2DoStepTYPE) */
#define REAL(name) static name##TYPE *name##_real; if (!name##_real) name##_real = (name##TYPE *)real(#name)

/* Load pythonfmu's library when this one is loaded, not at the first call: its C++ static
 * destructors must be registered before whatever the loader registers after loading us (the
 * loader's exit hook empties pythonfmu's PyState; run after those destructors it would touch
 * freed memory, the third defect of fmus/slaves/base.py). */
__attribute__((constructor)) static void load_early(void) { (void)real("fmi2Instantiate"); }

/* ---- logging ------------------------------------------------------------------------------ */
/* The host's logger is printf-like: the formatted text goes out as the format with every % doubled
 * (as the native FMUs do), so a host that formats and one that does not both show the text. */
static void emit(const fmi2CallbackFunctions *cb, fmi2String name, fmi2Status status, fmi2String category,
                 const char *text) {
    char escaped[8192];
    size_t i = 0;
    if (!cb->logger) return;
    for (; *text && i + 2 < sizeof escaped; text++) {
        if (*text == '%') escaped[i++] = '%';
        escaped[i++] = *text;
    }
    escaped[i] = '\0';
    cb->logger(cb->componentEnvironment, name, status, category, escaped);
}

static void say(Guard *g, fmi2Status status, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(&g->user, g->name, status, status >= fmi2Error ? "logStatusError" : "logAll", buf);
}

/* pythonfmu's messages pass through here: a fatal that is a refusal is reported as an error */
static void relay(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                  fmi2String message, ...) {
    Guard *g = (Guard *)env;
    char buf[4096];
    va_list ap;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    if (status == fmi2Fatal && strstr(buf, "FmuRefusal: ")) {
        g->refused = 1;
        status = fmi2Error;
        const char *why = strstr(buf, "FmuRefusal: ") + strlen("FmuRefusal: ");
        size_t n = strlen(why);
        while (n && (why[n - 1] == '\'' || why[n - 1] == ')' || why[n - 1] == '"' || why[n - 1] == '\n')) n--;
        char clean[4096];
        snprintf(clean, sizeof clean, "%.*s", (int)n, why);
        emit(&g->user, name, status, category, clean);
        return;
    }
    if (status == fmi2OK && !g->logging) return; /* the importer asked for no debug log */
    emit(&g->user, name, status, category, buf);
}

static fmi2Status outcome(Guard *g, fmi2Status status) {
    if (status == fmi2Fatal && g->refused) status = fmi2Error;
    g->refused = 0;
    return status;
}

static fmi2Status refuse(Guard *g, const char *function, const char *allowed) {
    say(g, fmi2Error, "%s refused in %s: allowed only %s", function, MODE_NAME[g->mode], allowed);
    return fmi2Error;
}

/* pythonfmu's exit-time fix (fmus/slaves/base.py, third defect): the loader calls this in the
 * library it loaded, which is this one */
EXPORT void finalizePythonInterpreter(void) {
    if (!real_lib) return;  /* never loaded: nothing to finalize */
    REAL(finalizePythonInterpreter);
    if (finalizePythonInterpreter_real) finalizePythonInterpreter_real();
}

/* ---- instance ----------------------------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

/* The folder a file: URI names, percent-decoded (file:///a/b, file:/a/b, file://localhost/a/b);
 * 0 and the reason in why when it is none. */
static int uri_path(const char *uri, char *out, size_t size, char *why, size_t nwhy) {
    const char *p;
    size_t n = 0;
    if (strncmp(uri, "file:", 5) != 0) {
        snprintf(why, nwhy, "resource location \"%.200s\" is not a file: URI", uri);
        return 0;
    }
    p = uri + 5;
    if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    else if (strncmp(p, "///", 3) == 0) p += 2;
    else if (strncmp(p, "//", 2) == 0) {
        snprintf(why, nwhy, "resource location \"%.200s\" names another host", uri);
        return 0;
    }
    for (; *p; p++) {
        int c = (unsigned char)*p;
        if (c == '%') {
            unsigned v;
            if (!p[1] || !p[2] || sscanf(p + 1, "%2x", &v) != 1 || v == 0) {
                snprintf(why, nwhy, "resource location \"%.200s\" has a bad or NUL percent-escape", uri);
                return 0;
            }
            c = (int)v;
            p += 2;
        }
        if (n + 1 >= size) {
            snprintf(why, nwhy, "resource location too long");
            return 0;
        }
        out[n++] = (char)c;
    }
    out[n] = '\0';
    if (!n) {
        snprintf(why, nwhy, "resource location \"%.200s\" names no folder", uri);
        return 0;
    }
    return 1;
}

/* The FMU's guid: resources/guid.txt, written by the build (escmrac.fmus.toolchain.build.GUID_FILE; hosts
 * such as fmpy.simulate_fmu unzip only resources/ and binaries/); 0 and why when unreadable. */
static int own_guid(const char *resources, char *guid, size_t size, char *why, size_t nwhy) {
    char dir[4096], path[4200];
    size_t n, len;
    FILE *f;
    if (!uri_path(resources, dir, sizeof dir, why, nwhy)) return 0;
    len = strlen(dir);
    while (len > 1 && dir[len - 1] == '/') dir[--len] = '\0';
    snprintf(path, sizeof path, "%s/guid.txt", dir);
    if (!(f = fopen(path, "rb"))) {
        snprintf(why, nwhy, "cannot read %.3000s (resource location \"%.300s\": not this FMU's resources?)",
                 path, resources);
        return 0;
    }
    n = fread(guid, 1, size - 1, f);
    fclose(f);
    guid[n] = '\0';
    while (n && (guid[n - 1] == '\n' || guid[n - 1] == '\r')) guid[--n] = '\0';
    if (!n) {
        snprintf(why, nwhy, "%.3000s is empty", path);
        return 0;
    }
    return 1;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    char why[4096], expected[256];
    REAL(fmi2Instantiate);
    if (!functions) return NULL;
    why[0] = '\0';
    if (!instanceName || !*instanceName)
        snprintf(why, sizeof why, "fmi2Instantiate refused: %s instance name", instanceName ? "empty" : "NULL");
    else if (!resources || !*resources)
        snprintf(why, sizeof why, "fmi2Instantiate refused: %s resource location (fmuResourceLocation)",
                 resources ? "empty" : "NULL");
    else if (!own_guid(resources, expected, sizeof expected, why, sizeof why)) {
        char reason[4096];
        snprintf(reason, sizeof reason, "fmi2Instantiate refused: %s", why);
        snprintf(why, sizeof why, "%s", reason);
    } else if (!guid || strcmp(guid, expected) != 0)
        snprintf(why, sizeof why, "fmi2Instantiate refused: GUID \"%.200s\" is not this FMU's \"%s\" "
                 "(modelDescription of another FMU?)", guid ? guid : "(null)", expected);
    if (why[0]) {
        emit(functions, instanceName ? instanceName : "?", fmi2Error, "logStatusError", why);
        return NULL;
    }
    if (!fmi2Instantiate_real) {
        emit(functions, instanceName, fmi2Fatal, "logStatusFatal",
             real_error[0] ? real_error : "fmi2_guard: pythonfmu library not found");
        return NULL;
    }
    Guard *g = calloc(1, sizeof *g);
    if (!g) return NULL;
    g->user = *functions;
    g->ours = *functions;
    g->ours.logger = relay;
    g->ours.componentEnvironment = g;
    g->name = strdup(instanceName ? instanceName : "");
    /* pythonfmu logging always on: with it off, pythonfmu drops the message of a refusal, which the
     * guard needs to report it as fmi2Error (not fmi2Fatal) with its reason */
    g->logging = loggingOn ? 1 : 0;
    g->inner = fmi2Instantiate_real(instanceName, fmuType, guid, resources, &g->ours, visible, 1);
    if (!g->inner) {
        free(g->name);
        free(g);
        return NULL;
    }
    g->mode = INSTANTIATED;
    return g;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    REAL(fmi2FreeInstance);
    REAL(fmi2FreeFMUstate);
    Guard *g = c;
    if (!g) return;
    for (size_t i = 0; i < g->n_states; i++)  /* states the importer did not free */
        if (fmi2FreeFMUstate_real) fmi2FreeFMUstate_real(g->inner, &g->states[i].real);
    if (fmi2FreeInstance_real) fmi2FreeInstance_real(g->inner);
    free(g->states);
    free(g->name);
    free(g);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    REAL(fmi2SetDebugLogging);
    Guard *g = c;
    g->logging = on ? 1 : 0;
    return outcome(g, fmi2SetDebugLogging_real(g->inner, 1, n, categories)); /* see fmi2Instantiate */
}

/* ---- life cycle --------------------------------------------------------------------------- */
/* The state machine follows a call that succeeded; a failed one leaves the mode as it was. */
static fmi2Status moved(Guard *g, fmi2Status s, enum mode next) {
    if (s <= fmi2Warning) g->mode = next;
    return s;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                                      fmi2Boolean stopDefined, fmi2Real stop) {
    REAL(fmi2SetupExperiment);
    Guard *g = c;
    if (g->mode != INSTANTIATED) return refuse(g, "fmi2SetupExperiment", "after fmi2Instantiate");
    return outcome(g, fmi2SetupExperiment_real(g->inner, tolDefined, tol, start, stopDefined, stop));
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    REAL(fmi2EnterInitializationMode);
    Guard *g = c;
    if (g->mode != INSTANTIATED) return refuse(g, "fmi2EnterInitializationMode", "after fmi2Instantiate");
    return moved(g, outcome(g, fmi2EnterInitializationMode_real(g->inner)), INITIALIZATION);
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    REAL(fmi2ExitInitializationMode);
    Guard *g = c;
    if (g->mode != INITIALIZATION) return refuse(g, "fmi2ExitInitializationMode", "in Initialization Mode");
    return moved(g, outcome(g, fmi2ExitInitializationMode_real(g->inner)), STEP);
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    REAL(fmi2Terminate);
    Guard *g = c;
    /* Initialization Mode too (the Reference-FMUs refuse it there; stopping a run that failed
     * during initialization is harmless) */
    if (g->mode != STEP && g->mode != INITIALIZATION)
        return refuse(g, "fmi2Terminate", "once, in Initialization or Step Mode");
    return moved(g, outcome(g, fmi2Terminate_real(g->inner)), TERMINATED);
}

EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    REAL(fmi2Reset);
    Guard *g = c;
    return moved(g, outcome(g, fmi2Reset_real(g->inner)), INSTANTIATED);
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    REAL(fmi2DoStep);
    Guard *g = c;
    if (g->mode != STEP) return refuse(g, "fmi2DoStep", "in Step Mode (after fmi2ExitInitializationMode, before fmi2Terminate)");
    if (h != h || t != t) {
        say(g, fmi2Error, "fmi2DoStep refused: the %s is NaN (not a number)", t != t ? "communication point" :
            "communication step size");
        return fmi2Error;
    }
    if (!(h > 0.0)) {
        say(g, fmi2Error, "fmi2DoStep refused: communication step size %g at t = %g must be > 0", h, t);
        return fmi2Error;
    }
    return outcome(g, fmi2DoStep_real(g->inner, t, h, noPrior));
}

/* ---- values ------------------------------------------------------------------------------- */
#define GETTER(NAME, T)                                                                           \
    EXPORT fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) { \
        REAL(NAME);                                                                            \
        Guard *g = c;                                                                             \
        return outcome(g, NAME##_real(g->inner, vr, n, value));                                   \
    }
#define SETTER(NAME, T)                                                                                 \
    EXPORT fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T value[]) { \
        REAL(NAME);                                                                                  \
        Guard *g = c;                                                                                   \
        if (g->mode == TERMINATED) return refuse(g, #NAME, "before fmi2Terminate");                     \
        return outcome(g, NAME##_real(g->inner, vr, n, value));                                         \
    }
GETTER(fmi2GetReal, fmi2Real)
GETTER(fmi2GetInteger, fmi2Integer)
GETTER(fmi2GetBoolean, fmi2Boolean)
GETTER(fmi2GetString, fmi2String)
SETTER(fmi2SetReal, fmi2Real)
SETTER(fmi2SetInteger, fmi2Integer)
SETTER(fmi2SetBoolean, fmi2Boolean)
SETTER(fmi2SetString, fmi2String)

/* ---- FMU state: tokens, never the library's pointers ------------------------------------ */
static uintptr_t next_token = 1;

static State *find(Guard *g, fmi2FMUstate token) {
    for (size_t i = 0; i < g->n_states; i++)
        if ((fmi2FMUstate)g->states[i].token == token) return &g->states[i];
    return NULL;
}

static fmi2Status add(Guard *g, fmi2FMUstate real_state, fmi2FMUstate *out) {
    if (g->n_states == g->cap_states) {
        size_t cap = g->cap_states ? 2 * g->cap_states : 8;
        State *s = realloc(g->states, cap * sizeof *s);
        if (!s) return fmi2Error;
        g->states = s;
        g->cap_states = cap;
    }
    uintptr_t token = (__atomic_fetch_add(&next_token, 1, __ATOMIC_RELAXED) << 4) | 0x8;
    g->states[g->n_states++] = (State){token, real_state};
    *out = (fmi2FMUstate)token;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    REAL(fmi2GetFMUstate);
    REAL(fmi2FreeFMUstate);
    Guard *g = c;
    if (!state) return refuse(g, "fmi2GetFMUstate", "with a place for the state");
    State *old = *state ? find(g, *state) : NULL;
    if (*state && !old) {
        say(g, fmi2Error, "fmi2GetFMUstate refused: %p is not a state of this instance", *state);
        return fmi2Error;
    }
    fmi2FMUstate fresh = NULL;
    fmi2Status s = outcome(g, fmi2GetFMUstate_real(g->inner, &fresh));
    if (s > fmi2Warning) return s;
    if (old) {  /* update in place: FMI 2.0 reuses a state the importer passes back */
        fmi2FreeFMUstate_real(g->inner, &old->real);
        old->real = fresh;
        return s;
    }
    return add(g, fresh, state) == fmi2OK ? s : fmi2Error;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    REAL(fmi2SetFMUstate);
    Guard *g = c;
    State *s = find(g, state);
    if (!s) {
        say(g, fmi2Error, "fmi2SetFMUstate refused: %p is not a live state of this instance (freed, or another "
            "instance's)", state);
        return fmi2Error;
    }
    return outcome(g, fmi2SetFMUstate_real(g->inner, s->real));
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    REAL(fmi2FreeFMUstate);
    Guard *g = c;
    if (!state || !*state) return fmi2OK;  /* FMI 2.0: freeing NULL does nothing */
    State *s = find(g, *state);
    if (!s) {
        say(g, fmi2Error, "fmi2FreeFMUstate refused: %p is not a live state of this instance (freed twice?)", *state);
        return fmi2Error;
    }
    fmi2Status st = outcome(g, fmi2FreeFMUstate_real(g->inner, &s->real));
    *s = g->states[--g->n_states];
    *state = NULL;
    return st;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    REAL(fmi2SerializedFMUstateSize);
    Guard *g = c;
    State *s = find(g, state);
    if (!s) return refuse(g, "fmi2SerializedFMUstateSize", "for a live state of this instance");
    return outcome(g, fmi2SerializedFMUstateSize_real(g->inner, s->real, size));
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    REAL(fmi2SerializeFMUstate);
    Guard *g = c;
    State *s = find(g, state);
    if (!s) return refuse(g, "fmi2SerializeFMUstate", "for a live state of this instance");
    return outcome(g, fmi2SerializeFMUstate_real(g->inner, s->real, bytes, size));
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    REAL(fmi2DeSerializeFMUstate);
    Guard *g = c;
    if (!state) return refuse(g, "fmi2DeSerializeFMUstate", "with a place for the state");
    fmi2FMUstate fresh = NULL;
    fmi2Status s = outcome(g, fmi2DeSerializeFMUstate_real(g->inner, bytes, size, &fresh));
    if (s > fmi2Warning) return s;
    return add(g, fresh, state) == fmi2OK ? s : fmi2Error;
}

/* ---- the rest, forwarded ------------------------------------------------------------------ */
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                               fmi2Real dz[]) {
    REAL(fmi2GetDirectionalDerivative);
    Guard *g = c;
    return outcome(g, fmi2GetDirectionalDerivative_real(g->inner, u, nu, z, nz, dv, dz));
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    REAL(fmi2SetRealInputDerivatives);
    Guard *g = c;
    return outcome(g, fmi2SetRealInputDerivatives_real(g->inner, vr, n, order, value));
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real value[]) {
    REAL(fmi2GetRealOutputDerivatives);
    Guard *g = c;
    return outcome(g, fmi2GetRealOutputDerivatives_real(g->inner, vr, n, order, value));
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {
    REAL(fmi2CancelStep);
    Guard *g = c;
    return outcome(g, fmi2CancelStep_real(g->inner));
}

#define STATUS_GETTER(NAME, T)                                                      \
    EXPORT fmi2Status NAME(fmi2Component c, const fmi2StatusKind kind, T *value) {  \
        REAL(NAME);                                                              \
        Guard *g = c;                                                               \
        return outcome(g, NAME##_real(g->inner, kind, value));                      \
    }
STATUS_GETTER(fmi2GetStatus, fmi2Status)
STATUS_GETTER(fmi2GetRealStatus, fmi2Real)
STATUS_GETTER(fmi2GetIntegerStatus, fmi2Integer)
STATUS_GETTER(fmi2GetBooleanStatus, fmi2Boolean)
STATUS_GETTER(fmi2GetStringStatus, fmi2String)
