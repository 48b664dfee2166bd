/* A small FMI 2.0 + FMI 3.0 co-simulation host, built for Windows (x86_64-windows-gnu, run under
 * wine) and for Linux by tests/fmus/native/test_native_windows.py: the same host on the Windows DLL
 * and the Linux .so of an FMU must print the same numbers.
 *
 * Usage: win_host PLAN. The plan is a text file of lines (one FMU after another in one process, so
 * wine starts once):
 *   fmu VERSION NAME TOKEN     begin an FMU: FMI version 2 or 3, its model identifier and GUID/token
 *   dll PATH                   the shared library (the rest of the line)
 *   resources LOCATION         FMI 2.0 resource URI / FMI 3.0 resource path (the rest of the line)
 *   input VR VALUE             a real input: VALUE * (1 + k / STEPS) before step k+1 (k = 0 in
 *                              Initialization Mode), a ramp, so that algebraic models move too
 *   real VR / int VR           an output to print (Real/Float64, Integer/Int32)
 *   run STEPS H                instantiate, set up, initialize, step STEPS times of H from 0, free
 * For each step it prints "NAME k t v1 v2 ..." (%.17g, the outputs in plan order, k = 0 being the
 * values after initialization). Exit status 0 when every call returned OK, else 1 (the failing
 * call on stderr); the FMU's log goes to stderr. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(Library lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static void close_library(Library lib) { FreeLibrary(lib); }
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(Library lib, const char *name) { return dlsym(lib, name); }
static void close_library(Library lib) { dlclose(lib); }
#endif

#define MAX_PORTS 64
#define MAX_LINE 4096

typedef struct {
    int version;
    char name[256], token[256], dll[MAX_LINE], resources[MAX_LINE];
    unsigned int in_vr[MAX_PORTS], out_vr[MAX_PORTS];
    double in_value[MAX_PORTS], ramped[MAX_PORTS];
    int out_int[MAX_PORTS]; /* 1: an Integer/Int32 output */
    size_t n_in, n_out;
} Fmu;

static int failed;

static void *need(Library lib, const char *name) {
    void *f = symbol(lib, name);
    if (!f) {
        fprintf(stderr, "win_host: %s not exported\n", name);
        exit(2);
    }
    return f;
}

#define CHECK(call, what)                                                                   \
    do {                                                                                    \
        int status_ = (int)(call);                                                          \
        if (status_ != 0) {                                                                 \
            fprintf(stderr, "win_host: %s: %s returned status %d\n", fmu->name, what, status_); \
            failed = 1;                                                                     \
            goto done;                                                                      \
        }                                                                                   \
    } while (0)

static void logger2(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                 fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", instance ? instance : "?", (int)status, category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[fmi3 %d %s] %s\n", (int)status, category ? category : "", message ? message : "");
}

/* the inputs at step k of steps (the same IEEE arithmetic on every platform) */
static const double *inputs(Fmu *fmu, int k, int steps) {
    size_t i;
    for (i = 0; i < fmu->n_in; i++) fmu->ramped[i] = fmu->in_value[i] * (1.0 + (double)k / (double)steps);
    return fmu->ramped;
}

static void print_row(const Fmu *fmu, int k, double t, const double *real, const int *integer) {
    size_t i;
    printf("%s %d %.17g", fmu->name, k, t);
    for (i = 0; i < fmu->n_out; i++) {
        if (fmu->out_int[i])
            printf(" %d", integer[i]);
        else
            printf(" %.17g", real[i]);
    }
    putchar('\n');
}

/* the outputs, one call per value (a plan's outputs mix types; order kept) */
static int get2(Fmu *fmu, Library lib, fmi2Component c, double *real, int *integer) {
    fmi2GetRealTYPE *getReal = (fmi2GetRealTYPE *)need(lib, "fmi2GetReal");
    fmi2GetIntegerTYPE *getInteger = (fmi2GetIntegerTYPE *)need(lib, "fmi2GetInteger");
    size_t i;
    for (i = 0; i < fmu->n_out; i++) {
        int status = fmu->out_int[i] ? (int)getInteger(c, &fmu->out_vr[i], 1, &integer[i])
                                     : (int)getReal(c, &fmu->out_vr[i], 1, &real[i]);
        if (status != 0) return status;
    }
    return 0;
}

static void run2(Fmu *fmu, Library lib, int steps, double h) {
    fmi2CallbackFunctions callbacks = {logger2, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)need(lib, "fmi2Instantiate");
    fmi2SetRealTYPE *setReal = (fmi2SetRealTYPE *)need(lib, "fmi2SetReal");
    fmi2DoStepTYPE *doStep = (fmi2DoStepTYPE *)need(lib, "fmi2DoStep");
    fmi2FreeInstanceTYPE *freeInstance = (fmi2FreeInstanceTYPE *)need(lib, "fmi2FreeInstance");
    double real[MAX_PORTS];
    int integer[MAX_PORTS], k;
    fmi2Component c = instantiate(fmu->name, fmi2CoSimulation, fmu->token, fmu->resources, &callbacks,
                                  fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "win_host: %s: fmi2Instantiate returned NULL\n", fmu->name);
        failed = 1;
        return;
    }
    CHECK(((fmi2SetupExperimentTYPE *)need(lib, "fmi2SetupExperiment"))(c, fmi2False, 0.0, 0.0, fmi2False, 0.0),
          "fmi2SetupExperiment");
    CHECK(((fmi2EnterInitializationModeTYPE *)need(lib, "fmi2EnterInitializationMode"))(c),
          "fmi2EnterInitializationMode");
    CHECK(setReal(c, fmu->in_vr, fmu->n_in, inputs(fmu, 0, steps)), "fmi2SetReal");
    CHECK(((fmi2ExitInitializationModeTYPE *)need(lib, "fmi2ExitInitializationMode"))(c),
          "fmi2ExitInitializationMode");
    CHECK(get2(fmu, lib, c, real, integer), "fmi2Get*");
    print_row(fmu, 0, 0.0, real, integer);
    for (k = 1; k <= steps; k++) {
        CHECK(setReal(c, fmu->in_vr, fmu->n_in, inputs(fmu, k - 1, steps)), "fmi2SetReal");
        CHECK(doStep(c, (k - 1) * h, h, fmi2True), "fmi2DoStep");
        CHECK(get2(fmu, lib, c, real, integer), "fmi2Get*");
        print_row(fmu, k, k * h, real, integer);
    }
    CHECK(((fmi2TerminateTYPE *)need(lib, "fmi2Terminate"))(c), "fmi2Terminate");
done:
    freeInstance(c);
}

static int get3(Fmu *fmu, Library lib, fmi3Instance c, double *real, int *integer) {
    fmi3GetFloat64TYPE *getFloat64 = (fmi3GetFloat64TYPE *)need(lib, "fmi3GetFloat64");
    fmi3GetInt32TYPE *getInt32 = (fmi3GetInt32TYPE *)need(lib, "fmi3GetInt32");
    size_t i;
    for (i = 0; i < fmu->n_out; i++) {
        fmi3Int32 value = 0;
        int status = fmu->out_int[i] ? (int)getInt32(c, &fmu->out_vr[i], 1, &value, 1)
                                     : (int)getFloat64(c, &fmu->out_vr[i], 1, &real[i], 1);
        integer[i] = (int)value;
        if (status != 0) return status;
    }
    return 0;
}

static void run3(Fmu *fmu, Library lib, int steps, double h) {
    fmi3InstantiateCoSimulationTYPE *instantiate =
        (fmi3InstantiateCoSimulationTYPE *)need(lib, "fmi3InstantiateCoSimulation");
    fmi3SetFloat64TYPE *setFloat64 = (fmi3SetFloat64TYPE *)need(lib, "fmi3SetFloat64");
    fmi3DoStepTYPE *doStep = (fmi3DoStepTYPE *)need(lib, "fmi3DoStep");
    fmi3FreeInstanceTYPE *freeInstance = (fmi3FreeInstanceTYPE *)need(lib, "fmi3FreeInstance");
    double real[MAX_PORTS], last;
    int integer[MAX_PORTS], k;
    fmi3Boolean event, terminate, early;
    fmi3Instance c = instantiate(fmu->name, fmu->token, fmu->resources, fmi3False, fmi3False, fmi3False,
                                 fmi3False, NULL, 0, NULL, logger3, NULL);
    if (!c) {
        fprintf(stderr, "win_host: %s: fmi3InstantiateCoSimulation returned NULL\n", fmu->name);
        failed = 1;
        return;
    }
    CHECK(((fmi3EnterInitializationModeTYPE *)need(lib, "fmi3EnterInitializationMode"))(c, fmi3False, 0.0, 0.0,
                                                                                       fmi3False, 0.0),
          "fmi3EnterInitializationMode");
    CHECK(setFloat64(c, fmu->in_vr, fmu->n_in, inputs(fmu, 0, steps), fmu->n_in), "fmi3SetFloat64");
    CHECK(((fmi3ExitInitializationModeTYPE *)need(lib, "fmi3ExitInitializationMode"))(c),
          "fmi3ExitInitializationMode");
    CHECK(get3(fmu, lib, c, real, integer), "fmi3Get*");
    print_row(fmu, 0, 0.0, real, integer);
    for (k = 1; k <= steps; k++) {
        CHECK(setFloat64(c, fmu->in_vr, fmu->n_in, inputs(fmu, k - 1, steps), fmu->n_in), "fmi3SetFloat64");
        CHECK(doStep(c, (k - 1) * h, h, fmi3True, &event, &terminate, &early, &last), "fmi3DoStep");
        if (terminate) {
            fprintf(stderr, "win_host: %s: fmi3DoStep asked to terminate at t = %g\n", fmu->name, last);
            failed = 1;
            goto done;
        }
        CHECK(get3(fmu, lib, c, real, integer), "fmi3Get*");
        print_row(fmu, k, k * h, real, integer);
    }
    CHECK(((fmi3TerminateTYPE *)need(lib, "fmi3Terminate"))(c), "fmi3Terminate");
done:
    freeInstance(c);
}

static void run(Fmu *fmu, int steps, double h) {
    Library lib = open_library(fmu->dll);
    if (!lib) {
        fprintf(stderr, "win_host: %s: cannot load %s\n", fmu->name, fmu->dll);
        failed = 1;
        return;
    }
    if (fmu->version == 3)
        run3(fmu, lib, steps, h);
    else
        run2(fmu, lib, steps, h);
    fflush(stdout);
    close_library(lib);
}

/* the rest of the line after the keyword, without its line end */
static void rest(char *dest, size_t size, const char *line, size_t skip) {
    size_t n;
    line += skip;
    while (*line == ' ') line++;
    n = strcspn(line, "\r\n");
    if (n >= size) n = size - 1;
    memcpy(dest, line, n);
    dest[n] = '\0';
}

int main(int argc, char **argv) {
    static Fmu fmu;
    char line[MAX_LINE];
    FILE *plan;
    if (argc != 2 || !(plan = fopen(argv[1], "r"))) {
        fprintf(stderr, "usage: win_host PLAN (see win_host.c)\n");
        return 2;
    }
    while (fgets(line, sizeof line, plan)) {
        unsigned int vr;
        double value;
        int steps;
        if (strncmp(line, "fmu ", 4) == 0) {
            memset(&fmu, 0, sizeof fmu);
            if (sscanf(line + 4, "%d %255s %255s", &fmu.version, fmu.name, fmu.token) != 3) goto bad;
        } else if (strncmp(line, "dll ", 4) == 0) {
            rest(fmu.dll, sizeof fmu.dll, line, 4);
        } else if (strncmp(line, "resources ", 10) == 0) {
            rest(fmu.resources, sizeof fmu.resources, line, 10);
        } else if (sscanf(line, "input %u %lf", &vr, &value) == 2 && fmu.n_in < MAX_PORTS) {
            fmu.in_vr[fmu.n_in] = vr;
            fmu.in_value[fmu.n_in++] = value;
        } else if (sscanf(line, "real %u", &vr) == 1 && fmu.n_out < MAX_PORTS) {
            fmu.out_vr[fmu.n_out++] = vr;
        } else if (sscanf(line, "int %u", &vr) == 1 && fmu.n_out < MAX_PORTS) {
            fmu.out_int[fmu.n_out] = 1;
            fmu.out_vr[fmu.n_out++] = vr;
        } else if (sscanf(line, "run %d %lf", &steps, &value) == 2) {
            run(&fmu, steps, value);
        } else if (line[0] != '\n' && line[0] != '#') {
            goto bad;
        }
    }
    fclose(plan);
    return failed;
bad:
    fprintf(stderr, "win_host: bad plan line: %s", line);
    return 2;
}
