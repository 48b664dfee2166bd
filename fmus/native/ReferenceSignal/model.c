/* ReferenceSignal: the desired path r(t) = [r1, r2] of the engraving task [m].
 * Twin of fmus/slaves/escmrac_reference_signal.py (fmus/models/reference.py): the built-in
 * EngravingDemonstration (depth 0 -> 2 -> 3 -> 1 mm, 5 cm sweep, quintic C2 segments), or, with
 * csv_file, a CsvDemonstration (time [s], r1 [m], r2 [m], linear interpolation as numpy.interp,
 * first/last value held outside). The CSV is read once, at initialization (modelBuild); doStep
 * only interpolates. In Initialization Mode r(t_start); after doStep(t_k, h) r(t_{k+1}) with
 * t_{k+1} = (k + 1) h (integer ticks). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "segments.h" /* DEPTH, SWEEP and the CSV size limit: from fmus/models/reference.py */

#define MAX_BYTES CSV_MAX_BYTES

typedef struct {
    size_t n;
    double *time, *r1, *r2;
} Table;

const size_t modelInternalSize = 0;

/* -- EngravingDemonstration ---------------------------------------------------------------- */
typedef struct { double t0, t1, y0, y1; } Segment;
static const Segment DEPTH[] = SEGMENTS_DEPTH;
static const Segment SWEEP[] = SEGMENTS_SWEEP;

static double smoothstep(double s) {
    s = s < 0.0 ? 0.0 : s > 1.0 ? 1.0 : s;
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
}

static double piecewise(const Segment *segments, int n, double t) {
    double value = segments[0].y0;
    int i;
    for (i = 0; i < n; i++)
        if (t >= segments[i].t0)
            value = segments[i].y0 + (segments[i].y1 - segments[i].y0) *
                                         smoothstep((t - segments[i].t0) / (segments[i].t1 - segments[i].t0));
    return value;
}

/* -- CsvDemonstration ---------------------------------------------------------------------- */
static double interpolate(const double *x, const double *y, size_t n, double t) {
    size_t lo = 0, hi = n - 1;
    double slope, value;
    if (t < x[0]) return y[0]; /* numpy.interp: the first value before the first sample */
    if (t >= x[n - 1]) return y[n - 1];
    while (hi - lo > 1) { /* x[lo] <= t < x[hi] */
        size_t mid = lo + (hi - lo) / 2;
        if (x[mid] <= t) lo = mid; else hi = mid;
    }
    if (t == x[lo]) return y[lo];
    slope = (y[lo + 1] - y[lo]) / (x[lo + 1] - x[lo]);
    value = slope * (t - x[lo]) + y[lo];
    if (isnan(value)) value = slope * (t - x[lo + 1]) + y[lo + 1];
    return value;
}

static void freeTable(Table *table) {
    if (!table) return;
    free(table->time);
    free(table->r1);
    free(table->r2);
    free(table);
}

static int grow(double **column, size_t n) {
    double *grown = (double *)realloc(*column, n * sizeof *grown);
    if (!grown) return 0;
    *column = grown;
    return 1;
}

static int blank(const char *s) {
    for (; *s; s++)
        if (*s != ' ' && *s != '\t' && *s != '\r' && *s != '\n' && *s != ',') return 0;
    return 1;
}

/* Parse "a,b,c": returns the number of fields, -1 if one is not a number (as Python float()). */
static int parseRow(char *line, double values[3]) {
    int count = 0;
    char *field = line;
    for (;;) {
        char *end, *comma = strchr(field, ',');
        double v;
        if (comma) *comma = '\0';
        while (*field == ' ' || *field == '\t') field++;
        v = strtod(field, &end);
        if (end == field) return -1;
        while (*end == ' ' || *end == '\t' || *end == '\r' || *end == '\n') end++;
        if (*end) return -1;
        if (count < 3) values[count] = v;
        count++;
        if (!comma) return count;
        field = comma + 1;
    }
}

static Status loadTable(ModelInstance *comp, const char *path, Table **out) {
    FILE *file = fopen(path, "rb");
    Table *table;
    char line[4096];
    size_t capacity = 0;
    long size, lineNo = 0;
    if (!file) {
        logError(comp, "%s: demonstration file not found", path);
        return Error;
    }
    if (fseek(file, 0, SEEK_END) == 0 && (size = ftell(file)) > MAX_BYTES) {
        fclose(file);
        logError(comp, "%s: demonstration file larger than %ld bytes", path, MAX_BYTES);
        return Error;
    }
    rewind(file);
    table = (Table *)calloc(1, sizeof *table);
    if (!table) goto memory;
    while (fgets(line, sizeof line, file)) {
        double v[3];
        int fields;
        lineNo++;
        if (blank(line)) continue;
        fields = parseRow(line, v);
        if (fields < 0) {
            if (table->n == 0 && lineNo == 1) continue; /* header */
            logError(comp, "%s:%ld: not a number", path, lineNo);
            goto fail;
        }
        if (fields != 3) {
            logError(comp, "%s:%ld: expected 3 columns (time, r1, r2), got %d", path, lineNo, fields);
            goto fail;
        }
        if (!isfinite(v[0]) || !isfinite(v[1]) || !isfinite(v[2])) {
            logError(comp, "%s:%ld: non-finite value", path, lineNo);
            goto fail;
        }
        if (table->n == capacity) {
            size_t grown = capacity ? 2 * capacity : 256;
            if (!grow(&table->time, grown) || !grow(&table->r1, grown) || !grow(&table->r2, grown)) goto memory;
            capacity = grown;
        }
        if (table->n > 0 && !(v[0] > table->time[table->n - 1])) {
            logError(comp, "%s: time must increase strictly (sample %lu)", path, (unsigned long)table->n + 1);
            goto fail;
        }
        table->time[table->n] = v[0];
        table->r1[table->n] = v[1];
        table->r2[table->n] = v[2];
        table->n++;
    }
    fclose(file);
    if (table->n < 2) {
        logError(comp, "%s: need at least two samples (time, r1, r2)", path);
        freeTable(table);
        return Error;
    }
    *out = table;
    return OK;
memory:
    logError(comp, "%s: out of memory", path);
fail:
    fclose(file);
    freeTable(table);
    return Error;
}

/* -- hooks --------------------------------------------------------------------------------- */
Status modelBuild(ModelInstance *comp) {
    Table *table = NULL;
    if (M(comp)->csv_file[0]) {
        Status s = loadTable(comp, M(comp)->csv_file, &table);
        if (s >= Error) return s;
    }
    comp->resources = table;
    return OK;
}

static void referenceAt(ModelInstance *comp, double t) {
    ModelData *m = M(comp);
    const Table *table = (const Table *)comp->resources;
    if (table) {
        m->r1 = interpolate(table->time, table->r1, table->n, t);
        m->r2 = interpolate(table->time, table->r2, table->n, t);
    } else {
        m->r1 = piecewise(DEPTH, SEGMENTS_DEPTH_N, t);
        m->r2 = piecewise(SWEEP, SEGMENTS_SWEEP_N, t);
    }
}

Status modelEvaluate(ModelInstance *comp) {
    referenceAt(comp, comp->time);
    return OK;
}

Status modelSetStepSize(ModelInstance *comp, double h) { (void)comp; (void)h; return OK; }

Status modelStep(ModelInstance *comp, double t, double h) {
    referenceAt(comp, tickTime(t, h));
    return OK;
}

void modelFreeResources(ModelInstance *comp) {
    freeTable((Table *)comp->resources);
    comp->resources = NULL;
}
