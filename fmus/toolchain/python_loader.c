/* The binary of every escmrac Python FMU (binaries/linux64/<id>.so): it loads Python, then
 * pythonfmu's library (shipped beside it as libpythonfmu-export.so), and forwards every FMI 2.0
 * function to that library.
 *
 * Why: pythonfmu's library does not link libpython (its Python symbols must already be in the
 * process: NTNU-IHB/PythonFMU #202, #206), so a host with no Python loaded (a C/C++ importer)
 * cannot load it. This loader finds a libpython at the first fmi2Instantiate, in this order:
 *
 *   1. a Python already in the process (a Python host: nothing is loaded);
 *   2. $ESCMRAC_LIBPYTHON, a path to libpython3.X.so (when set, only that one);
 *   3. the libpython of the Python that built the FMU (ESCMRAC_RECORDED_LIBPYTHON, below);
 *   4. libpython3.14 ... 3.11 (.so.1.0) by name through the dynamic linker's search
 *      (LD_LIBRARY_PATH, the ldconfig cache, /lib, /usr/lib).
 *
 * It loads it RTLD_GLOBAL and initializes it with the program name $ESCMRAC_PYTHON or, when the
 * library is the recorded one, the interpreter that built the FMU, so that the sys.path (a venv's
 * site-packages, hence numpy) is that interpreter's. Where none is found, or the Python found has
 * no numpy, fmi2Instantiate logs one line saying so and how to point the FMU at a Python, and
 * returns NULL. docs/fmus.md documents this search.
 *
 * build.py compiles this file with config.h defining ESCMRAC_RECORDED_LIBPYTHON and
 * ESCMRAC_RECORDED_PYTHON (C string literals, possibly empty).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#include "config.h"

/* The FMI 2.0 types and the prototypes of the functions this loader exports: the vendored headers
 * of the native FMUs (fmus/native/include/, on the include path; escmrac.fmus.toolchain.python_loader). */
#include "fmi2Functions.h"

#define EXPORT FMI2_Export /* the header's: visibility("default") */

#define REAL_LIBRARY "libpythonfmu-export.so"
#define MESSAGE_SIZE 2048

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static void *real_library;                       /* pythonfmu's library, once loaded */
static char load_error[MESSAGE_SIZE];            /* why loading failed (logged at every instantiate) */

/* -- finding Python ------------------------------------------------------------------------- */

static int python_in_process(void)
{
    return dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL;
}

/* Append "; <what>: <dlerror>" to the list of what was tried. */
static void tried(char *list, const char *what)
{
    const char *why = dlerror();
    size_t used = strlen(list);
    snprintf(list + used, MESSAGE_SIZE - used, "%s%s (%s)", used ? "; " : "", what, why ? why : "not found");
}

static void *open_libpython(const char **chosen, char *attempts)
{
    static char by_name[32];
    const char *env = getenv("ESCMRAC_LIBPYTHON");
    void *lib;
    int minor;

    if (env && *env) { /* the user's choice: no fallback behind it */
        if ((lib = dlopen(env, RTLD_NOW | RTLD_GLOBAL))) { *chosen = env; return lib; }
        tried(attempts, env);
        return NULL;
    }
    if (*ESCMRAC_RECORDED_LIBPYTHON) {
        if ((lib = dlopen(ESCMRAC_RECORDED_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL))) {
            *chosen = ESCMRAC_RECORDED_LIBPYTHON;
            return lib;
        }
        tried(attempts, ESCMRAC_RECORDED_LIBPYTHON);
    }
    for (minor = 14; minor >= 11; minor--) {
        snprintf(by_name, sizeof by_name, "libpython3.%d.so.1.0", minor);
        if ((lib = dlopen(by_name, RTLD_NOW | RTLD_GLOBAL))) { *chosen = by_name; return lib; }
    }
    tried(attempts, "libpython3.14 ... 3.11 .so.1.0 on the library search path");
    return NULL;
}

typedef int (*IntVoid)(void);
typedef void (*VoidInt)(int);
typedef void *(*PtrVoid)(void);
typedef const char *(*StrVoid)(void);
typedef void (*SetName)(const wchar_t *);
typedef wchar_t *(*Decode)(const char *, size_t *);
typedef int (*GilEnsure)(void);
typedef void (*GilRelease)(int);
typedef void *(*Import)(const char *);
typedef void (*DecRef)(void *);

/* Initialize the Python in lib (unless it already is) and check its version and numpy.
 * Returns 0, or -1 with message filled. */
static int start_python(void *lib, const char *libname, char *message)
{
    IntVoid is_initialized = (IntVoid)dlsym(lib, "Py_IsInitialized");
    VoidInt initialize = (VoidInt)dlsym(lib, "Py_InitializeEx");
    PtrVoid save_thread = (PtrVoid)dlsym(lib, "PyEval_SaveThread");
    StrVoid version = (StrVoid)dlsym(lib, "Py_GetVersion");
    SetName set_program_name = (SetName)dlsym(lib, "Py_SetProgramName");
    Decode decode = (Decode)dlsym(lib, "Py_DecodeLocale");
    GilEnsure gil_ensure = (GilEnsure)dlsym(lib, "PyGILState_Ensure");
    GilRelease gil_release = (GilRelease)dlsym(lib, "PyGILState_Release");
    Import import = (Import)dlsym(lib, "PyImport_ImportModule");
    DecRef decref = (DecRef)dlsym(lib, "Py_DecRef");
    void (*clear_error)(void) = (void (*)(void))dlsym(lib, "PyErr_Clear");
    const char *program = getenv("ESCMRAC_PYTHON");
    int major = 0, minor = 0, gil;
    void *numpy;

    if (!is_initialized || !initialize || !save_thread || !version || !gil_ensure || !gil_release
        || !import || !decref || !clear_error) {
        snprintf(message, MESSAGE_SIZE, "%s is not a CPython library (Py_InitializeEx missing)", libname);
        return -1;
    }
    if (sscanf(version(), "%d.%d", &major, &minor) != 2 || major != 3 || minor < 11) {
        snprintf(message, MESSAGE_SIZE, "%s is Python %.20s; the FMU needs Python >= 3.11", libname, version());
        return -1;
    }
    if (!is_initialized()) {
        if (!(program && *program) && strcmp(libname, ESCMRAC_RECORDED_LIBPYTHON) == 0)
            program = ESCMRAC_RECORDED_PYTHON;
        /* The program name decides sys.prefix, so a venv's interpreter brings its site-packages. */
        if (program && *program && set_program_name && decode) {
            static wchar_t *wide; /* Python keeps the pointer */
            if ((wide = decode(program, NULL)))
                set_program_name(wide);
        }
        initialize(0);    /* 0: leave the host's signal handlers alone */
        save_thread();    /* release the GIL: pythonfmu takes it per call, from any thread */
    }
    gil = gil_ensure();
    numpy = import("numpy");
    if (numpy) decref(numpy); else clear_error();
    gil_release(gil);
    if (!numpy) {
        snprintf(message, MESSAGE_SIZE, "the Python of %s (program %s) cannot import numpy", libname,
                 program && *program ? program : "default");
        return -1;
    }
    return 0;
}

/* The directory of this library, with a trailing '/'. */
static int own_directory(char *out, size_t size, const char **self)
{
    Dl_info info;
    const char *slash;
    if (!dladdr((void *)own_directory, &info) || !info.dli_fname || !(slash = strrchr(info.dli_fname, '/')))
        return -1;
    if ((size_t)(slash - info.dli_fname + 2) > size)
        return -1;
    memcpy(out, info.dli_fname, slash - info.dli_fname + 1);
    out[slash - info.dli_fname + 1] = '\0';
    *self = info.dli_fname;
    return 0;
}

static void finalize_real_library(void)
{
    /* pythonfmu frees its static PyState at exit and then writes to it again (fmus/slaves/base.py,
     * third defect); emptying it first, as the Python side's atexit hook does, avoids that. */
    void (*finalize)(void) = real_library ? (void (*)(void))dlsym(real_library, "finalizePythonInterpreter") : NULL;
    if (finalize) finalize();
}

static int load(char *message)
{
    char path[4096], attempts[MESSAGE_SIZE] = "";
    const char *chosen = NULL, *self = NULL;
    int had_python;
    void *lib;

    if (own_directory(path, sizeof path - sizeof REAL_LIBRARY, &self) != 0) {
        snprintf(message, MESSAGE_SIZE, "cannot locate the FMU's binaries folder (dladdr failed)");
        return -1;
    }
    had_python = python_in_process();
    if (!had_python) {
        if (!(lib = open_libpython(&chosen, attempts))) {
            snprintf(message, MESSAGE_SIZE,
                     "no Python library found (tried %s): set ESCMRAC_LIBPYTHON to the libpython3.X.so "
                     "(X >= 11) of a Python with numpy, and ESCMRAC_PYTHON to its interpreter if that "
                     "is a virtual environment", attempts);
            return -1;
        }
        if (start_python(lib, chosen, message) != 0) {
            size_t used = strlen(message);
            snprintf(message + used, MESSAGE_SIZE - used,
                     ": set ESCMRAC_LIBPYTHON (and ESCMRAC_PYTHON for a virtual environment) to a "
                     "Python >= 3.11 with numpy");
            return -1;
        }
    }
    strcat(path, REAL_LIBRARY);
    if (!(real_library = dlopen(path, RTLD_NOW | RTLD_LOCAL))) {
        snprintf(message, MESSAGE_SIZE, "cannot load %s: %s", path, dlerror());
        return -1;
    }
    if (!had_python) {
        dlopen(self, RTLD_NOW | RTLD_NODELETE | RTLD_NOLOAD); /* keep the exit hook's code mapped */
        atexit(finalize_real_library);
    }
    return 0;
}

/* -- FMI 2.0 ------------------------------------------------------------------------------- */

/* pythonfmu's function of that name, with the header's type (fmi2DoStep: fmi2DoStepTYPE) */
#define REAL(name) ((name##TYPE *)dlsym(real_library, #name))

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type type, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    static fmi2InstantiateTYPE *instantiate;
    char message[MESSAGE_SIZE];
    int failed = 0;

    pthread_mutex_lock(&load_lock);
    if (!real_library && !load_error[0] && load(message) != 0)
        memcpy(load_error, message, sizeof load_error);
    if (real_library && !instantiate && !(instantiate = REAL(fmi2Instantiate)))
        snprintf(load_error, sizeof load_error, "%s has no fmi2Instantiate", REAL_LIBRARY);
    failed = !instantiate;
    pthread_mutex_unlock(&load_lock);
    if (failed) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "%s: %s", instanceName ? instanceName : "FMU", load_error);
        else
            fprintf(stderr, "%s: %s\n", instanceName ? instanceName : "FMU", load_error);
        return NULL;
    }
    return instantiate(instanceName, type, guid, resources, functions, visible, loggingOn);
}

/* Every other function takes an instance, which only exists once the library is loaded. */
#define FORWARD(name, params, args)                                                           \
    EXPORT fmi2Status name params                                                             \
    {                                                                                         \
        static name##TYPE *f;                                                                 \
        if (!f && !(real_library && (f = REAL(name)))) return fmi2Error;                      \
        return f args;                                                                        \
    }

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    static fmi2FreeInstanceTYPE *f;
    if (!f && !(real_library && (f = REAL(fmi2FreeInstance)))) return;
    f(c);
}

typedef const fmi2ValueReference *VRs;
FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]), (c, on, n, cats))
FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef, fmi2Real stop), (c, tolDef, tol, start, stopDef, stop))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Reset, (fmi2Component c), (c))
FORWARD(fmi2GetReal, (fmi2Component c, VRs vr, size_t n, fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, VRs vr, size_t n, fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, VRs vr, size_t n, fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, VRs vr, size_t n, fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, VRs vr, size_t n, const fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, VRs vr, size_t n, const fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, VRs vr, size_t n, const fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, VRs vr, size_t n, const fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size), (c, s, size))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size), (c, s, b, size))
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s), (c, b, size, s))
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, VRs u, size_t nu, VRs z, size_t nz, const fmi2Real dv[], fmi2Real dz[]), (c, u, nu, z, nz, dv, dz))
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, VRs vr, size_t n, const fmi2Integer order[], const fmi2Real v[]), (c, vr, n, order, v))
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, VRs vr, size_t n, const fmi2Integer order[], fmi2Real v[]), (c, vr, n, order, v))
FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior), (c, t, h, noPrior))
FORWARD(fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))
