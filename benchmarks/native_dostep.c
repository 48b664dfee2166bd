/* Raw cost of a native FMU's communication step, from C (no Python in the loop):
 *   native_dostep LIBRARY GUID STEPS RUNS [INPUT_VR ...]
 * loads an FMI 2.0 binary, initializes it, and per run times STEPS x (fmi2SetReal of every input
 * + fmi2DoStep). Prints the median ns per step. Built and run by benchmarks/closed_loop.py. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int compare(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) { fprintf(stderr, "no " #name "\n"); return 2; }

int main(int argc, char **argv) {
    void *lib;
    long steps, runs, k, r;
    int nin = argc - 5, i;
    fmi2ValueReference vr[64];
    fmi2CallbackFunctions callbacks = {0};
    fmi2Component c;
    double *times, *table, h = 1e-3;
    if (argc < 5 || nin > 64) {
        fprintf(stderr, "usage: %s LIBRARY GUID STEPS RUNS [INPUT_VR ...]\n", argv[0]);
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    {
        LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2DoStep) LOAD(fmi2FreeInstance)
        steps = atol(argv[3]);
        runs = atol(argv[4]);
        for (i = 0; i < nin; i++) vr[i] = (fmi2ValueReference)atol(argv[5 + i]);
        c = fmi2Instantiate("bench", fmi2CoSimulation, argv[2], "file:///tmp/", &callbacks, fmi2False, fmi2False);
        if (!c) { fprintf(stderr, "instantiate failed\n"); return 2; }
        fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        fmi2EnterInitializationMode(c);
        fmi2ExitInitializationMode(c);
        times = (double *)malloc(sizeof(double) * runs);
        table = (double *)malloc(sizeof(double) * (size_t)steps * (nin ? nin : 1));
        if (!times || !table) return 2;
        for (r = 0; r < runs; r++) {
            double t0;
            for (k = 0; k < steps; k++) /* the inputs, outside the timed loop */
                for (i = 0; i < nin; i++) table[k * nin + i] = 1e-3 * sin(1e-3 * (r * steps + k) + i);
            t0 = now();
            for (k = 0; k < steps; k++) {
                long tick = r * steps + k;
                if (nin && fmi2SetReal(c, vr, nin, &table[k * nin]) > fmi2Warning) return 1;
                if (fmi2DoStep(c, tick * h, h, fmi2True) > fmi2Warning) return 1;
            }
            times[r] = (now() - t0) / steps;
        }
        qsort(times, runs, sizeof *times, compare);
        printf("%.3f\n", times[runs / 2] * 1e9);
        fmi2FreeInstance(c);
    }
    return 0;
}
