/* The master's compiled stepping kernel: the macro-step loop of masters/cosim/execution.py in C.
 *
 * Python (masters/cosim/kernel.py) prepares everything once: one float64 value array, per
 * slave the FMI function pointers, value-reference arrays, input buffers and the index map of
 * the connections (with factor/offset where a connection has a linear transformation), the
 * recording buffer and, for real time, the timer state. escmrac_run then makes the same FMI
 * calls, in the same order, with the same arithmetic as the Python loop (built with
 * -ffp-contract=off: factor * v + offset is two roundings there too), for as many steps as it
 * can before Python must act, and returns why it stopped:
 *
 *   KERNEL_DONE         k_end reached
 *   KERNEL_FAILED       an FMI call returned discard/error/fatal: fail_* say who, what, when
 *   KERNEL_REALTIME     max_consecutive deadline misses in a row (RealTimeTimer's rule)
 *   KERNEL_INTERRUPTED  SIGINT (Ctrl-C) while the kernel ran
 *   KERNEL_FULL         the recording or real-time statistics buffer is full: drain, call again
 *   KERNEL_GUARD        the step just recorded left a guarded value out of its bound (or NaN)
 *
 * Time is t_k = t0 + k h from the integer tick k, as in Python. FMI 2 and FMI 3 differ here only
 * in signatures (`fmi` = 2 or 3): FMI 3 getters/setters take the number of values too (every
 * element of an array variable), fmi3Boolean is a C bool (one byte), every FMI 3 numeric type
 * has its own C type (typed_t.kind), and fmi3DoStep reports events and early return through
 * pointers. Every number travels in the one double value array.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

typedef int (*set_real_fn)(void *, const unsigned *, size_t, const double *);
typedef int (*get_real_fn)(void *, const unsigned *, size_t, double *);
typedef int (*set_int_fn)(void *, const unsigned *, size_t, const int *);
typedef int (*get_int_fn)(void *, const unsigned *, size_t, int *);
typedef int (*do_step2_fn)(void *, double, double, int);
/* fmi3DoStep(instance, t, h, noSetFMUStatePriorToCurrentPoint, *eventHandlingNeeded,
 *            *terminateSimulation, *earlyReturn, *lastSuccessfulTime) */
typedef int (*do_step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);
/* FMI 3 getters/setters also take the number of values (= nvr for scalars) */
typedef int (*set_real3_fn)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*get_real3_fn)(void *, const unsigned *, size_t, double *, size_t);
/* every other FMI 3 getter/setter: fmi3Get<T>(instance, vr, nvr, T *values, nValues), one shape
   for every T (the buffer's type is the kind's) */
typedef int (*typed3_fn)(void *, const unsigned *, size_t, void *, size_t);

enum { KERNEL_DONE = 0, KERNEL_FAILED = 1, KERNEL_REALTIME = 2, KERNEL_INTERRUPTED = 3, KERNEL_FULL = 4,
       KERNEL_GUARD = 5 };

/* One batch of values of one type of one slave: FMI 2 Integer/Enumeration/Boolean (int), or an
   FMI 3 type (masters/structure/fmi_types.py, the one type table: its kernel codes are these) */
enum { KIND_FMI2_INT, KIND_FLOAT64, KIND_FLOAT32, KIND_INT8, KIND_UINT8, KIND_INT16, KIND_UINT16,
       KIND_INT32, KIND_UINT32, KIND_INT64, KIND_UINT64, KIND_BOOL };

typedef struct {
    void *fn;
    int64_t kind;         /* KIND_* */
    int64_t fcode;        /* the FMI function, for failure reports (kernel.py FUNCTIONS) */
    const unsigned *vr;
    size_t n;             /* value references */
    size_t nv;            /* values: every element of array variables */
    void *buf;            /* nv values of the kind's C type */
    const intptr_t *idx;  /* set: source index per value; get: destination index */
} typed_t;

typedef struct {
    void *c;              /* the FMU instance */
    int64_t mult;         /* step multiple m: stepped at k = 0 (mod m) with step m h */
    double h;
    void *do_step;
    int64_t fmi;          /* 2 or 3 */
    /* Real inputs: in_buf[i] = values[src[i]] (* factor[i] + offset[i]); src NULL: in_buf is
       a slice of values already */
    set_real_fn set_real;
    size_t in_n;
    const unsigned *in_vr;
    double *in_buf;
    const intptr_t *src;
    const double *factor, *offset;
    /* Real outputs published after the step (out_buf: a slice of values) and, for a slow
       component, those published only when the master reaches the end of its step (late) */
    get_real_fn get_real;
    size_t out_n;
    const unsigned *out_vr;
    double *out_buf;
    size_t late_n;
    const unsigned *late_vr;
    double *late_buf;
    int64_t n_in_other, n_out_other, n_late_other;
    typed_t *in_other, *out_other, *late_other;
} slave_t;

typedef struct {
    int64_t n_slaves;
    slave_t *slaves;      /* in step order */
    int64_t jacobi;       /* 0: Gauss-Seidel, 1: Jacobi */
    int64_t snapshot;     /* Gauss-Seidel with cut links: values[n:2n] = values[:n] first */
    double *values;
    int64_t n_values;
    double t0, h;
    /* recording: values[rec_idx] at every tick k = 0 (mod rec_every), column-major: variable j's
     * samples are rec_data[j * rec_cap ...] (each variable's samples contiguous, no transposing copy) */
    int64_t rec_every, rec_vars;
    const intptr_t *rec_idx;
    double *rec_data;
    int64_t *rec_k;
    int64_t rec_cap, rec_n;
    /* real time (masters/cosim/realtime.py RealTimeTimer, same fields, same rule) */
    int64_t rt, catch_up, max_consecutive_misses;
    double factor, tolerance, spin, rt_t0;
    double wall0, wake, t_last, slip;
    int64_t misses, consecutive, max_consecutive;
    double *latency, *jitter;
    int64_t rt_cap, rt_n;
    double *miss_times;
    int64_t miss_cap, miss_n;
    /* the failure */
    int64_t fail_slave, fail_fn, fail_status;
    double fail_time;
    /* guards: stop after a step that leaves !(|values[bound_idx[j]]| <= bound_max[j]) for some j
       (NaN included): divergence.DivergenceGuard's test, for instance */
    int64_t n_bounds;
    const intptr_t *bound_idx;
    const double *bound_max;
} kernel_t;

enum { F_SET_REAL, F_DO_STEP, F_GET_REAL, F_SET_INTEGER, F_SET_BOOLEAN, F_GET_INTEGER, F_GET_BOOLEAN };

static volatile sig_atomic_t interrupted;

static void on_sigint(int sig) {
    (void)sig;
    interrupted = 1;
}

double escmrac_monotonic(void) {  /* = Python's time.perf_counter() on Linux */
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int fail(kernel_t *K, int64_t slave, int64_t fn, int status, double t) {
    K->fail_slave = slave;
    K->fail_fn = fn;
    K->fail_status = status;
    K->fail_time = t;
    return 1;
}

static int set_real(slave_t *s, const unsigned *vr, size_t n, const double *buf) {
    return s->fmi == 3 ? ((set_real3_fn)(void *)s->set_real)(s->c, vr, n, buf, n) : s->set_real(s->c, vr, n, buf);
}

static int get_real(slave_t *s, const unsigned *vr, size_t n, double *buf) {
    return s->fmi == 3 ? ((get_real3_fn)(void *)s->get_real)(s->c, vr, n, buf, n) : s->get_real(s->c, vr, n, buf);
}

/* A number of the value array into a typed buffer, as execution.py's _to_port: floats as they
   are (Float32 rounded to nearest), integers and Booleans rounded to the nearest integer. */
static void to_buf(int64_t kind, void *buf, size_t j, double x) {
    switch (kind) {
    case KIND_FLOAT64: ((double *)buf)[j] = x; break;
    case KIND_FLOAT32: ((float *)buf)[j] = (float)x; break;
    case KIND_INT8: ((int8_t *)buf)[j] = (int8_t)rint(x); break;
    case KIND_UINT8: ((uint8_t *)buf)[j] = (uint8_t)rint(x); break;
    case KIND_INT16: ((int16_t *)buf)[j] = (int16_t)rint(x); break;
    case KIND_UINT16: ((uint16_t *)buf)[j] = (uint16_t)rint(x); break;
    case KIND_INT32: ((int32_t *)buf)[j] = (int32_t)rint(x); break;
    case KIND_UINT32: ((uint32_t *)buf)[j] = (uint32_t)rint(x); break;
    case KIND_INT64: ((int64_t *)buf)[j] = (int64_t)rint(x); break;
    case KIND_UINT64: ((uint64_t *)buf)[j] = (uint64_t)rint(x); break;
    case KIND_BOOL: ((bool *)buf)[j] = rint(x) != 0.0; break;
    default: ((int *)buf)[j] = (int)rint(x); break; /* KIND_FMI2_INT */
    }
}

static double from_buf(int64_t kind, const void *buf, size_t j) {
    switch (kind) {
    case KIND_FLOAT64: return ((const double *)buf)[j];
    case KIND_FLOAT32: return (double)((const float *)buf)[j];
    case KIND_INT8: return (double)((const int8_t *)buf)[j];
    case KIND_UINT8: return (double)((const uint8_t *)buf)[j];
    case KIND_INT16: return (double)((const int16_t *)buf)[j];
    case KIND_UINT16: return (double)((const uint16_t *)buf)[j];
    case KIND_INT32: return (double)((const int32_t *)buf)[j];
    case KIND_UINT32: return (double)((const uint32_t *)buf)[j];
    case KIND_INT64: return (double)((const int64_t *)buf)[j];
    case KIND_UINT64: return (double)((const uint64_t *)buf)[j];
    case KIND_BOOL: return ((const bool *)buf)[j] ? 1.0 : 0.0;
    default: return (double)((const int *)buf)[j]; /* KIND_FMI2_INT */
    }
}

static int set_inputs(kernel_t *K, int64_t i, double t) {
    slave_t *s = &K->slaves[i];
    const double *v = K->values;
    if (s->in_n) {
        if (s->src) {
            for (size_t j = 0; j < s->in_n; j++) {
                double x = v[s->src[j]];
                if (s->factor) {
                    x = x * s->factor[j];
                    x = x + s->offset[j];
                }
                s->in_buf[j] = x;
            }
        }
        int st = set_real(s, s->in_vr, s->in_n, s->in_buf);
        if (st > 1) return fail(K, i, F_SET_REAL, st, t);
    }
    for (int64_t p = 0; p < s->n_in_other; p++) {
        typed_t *o = &s->in_other[p];
        for (size_t j = 0; j < o->nv; j++) to_buf(o->kind, o->buf, j, v[o->idx[j]]);
        int st = o->kind == KIND_FMI2_INT ? ((set_int_fn)o->fn)(s->c, o->vr, o->n, o->buf)
                                          : ((typed3_fn)o->fn)(s->c, o->vr, o->n, o->buf, o->nv);
        if (st > 1) return fail(K, i, o->fcode, st, t);
    }
    return 0;
}

static int get_typed(kernel_t *K, int64_t i, typed_t *list, int64_t n, double t) {
    slave_t *s = &K->slaves[i];
    for (int64_t p = 0; p < n; p++) {
        typed_t *o = &list[p];
        int st = o->kind == KIND_FMI2_INT ? ((get_int_fn)o->fn)(s->c, o->vr, o->n, o->buf)
                                          : ((typed3_fn)o->fn)(s->c, o->vr, o->n, o->buf, o->nv);
        if (st > 1) return fail(K, i, o->fcode, st, t);
        for (size_t j = 0; j < o->nv; j++) K->values[o->idx[j]] = from_buf(o->kind, o->buf, j);
    }
    return 0;
}

static int get_now(kernel_t *K, int64_t i, double t) {
    slave_t *s = &K->slaves[i];
    if (s->out_n) {
        int st = get_real(s, s->out_vr, s->out_n, s->out_buf);
        if (st > 1) return fail(K, i, F_GET_REAL, st, t);
    }
    return get_typed(K, i, s->out_other, s->n_out_other, t);
}

static int get_late(kernel_t *K, int64_t i, double t) {
    slave_t *s = &K->slaves[i];
    if (s->late_n) {
        int st = get_real(s, s->late_vr, s->late_n, s->late_buf);
        if (st > 1) return fail(K, i, F_GET_REAL, st, t);
    }
    return get_typed(K, i, s->late_other, s->n_late_other, t);
}

static int do_step(kernel_t *K, int64_t i, double t) {
    slave_t *s = &K->slaves[i];
    int st;
    if (s->fmi == 3) {
        bool event = false, terminate = false, early = false;
        double last = t;
        st = ((do_step3_fn)s->do_step)(s->c, t, s->h, true, &event, &terminate, &early, &last);
    } else {
        st = ((do_step2_fn)s->do_step)(s->c, t, s->h, 1);
    }
    if (st > 1) return fail(K, i, F_DO_STEP, st, t);
    return 0;
}

static int step_gauss_seidel(kernel_t *K, int64_t k, double t) {
    if (K->snapshot) memcpy(K->values + K->n_values, K->values, (size_t)K->n_values * sizeof(double));
    for (int64_t i = 0; i < K->n_slaves; i++) {
        slave_t *s = &K->slaves[i];
        int64_t m = s->mult;
        if (m == 1 || k % m == 0) {
            if (set_inputs(K, i, t) || do_step(K, i, t) || get_now(K, i, t + s->h)) return 1;
        }
        if (m != 1 && (k + 1) % m == 0 && get_late(K, i, t + K->h)) return 1;
    }
    return 0;
}

static int step_jacobi(kernel_t *K, int64_t k, double t) {
    int64_t n = K->n_slaves;
    for (int64_t i = 0; i < n; i++) {
        int64_t m = K->slaves[i].mult;
        if ((m == 1 || k % m == 0) && set_inputs(K, i, t)) return 1;
    }
    for (int64_t i = 0; i < n; i++) {
        int64_t m = K->slaves[i].mult;
        if ((m == 1 || k % m == 0) && do_step(K, i, t)) return 1;
    }
    double t1 = t + K->h;
    for (int64_t i = 0; i < n; i++) {
        int64_t m = K->slaves[i].mult;
        if ((m == 1 || (k + 1) % m == 0) && (get_now(K, i, t1) || get_late(K, i, t1))) return 1;
    }
    return 0;
}

static void sleep_until(double when) {  /* absolute, CLOCK_MONOTONIC; a signal ends it early */
    if (when <= 0) return;
    struct timespec ts;
    ts.tv_sec = (time_t)when;
    ts.tv_nsec = (long)((when - (double)ts.tv_sec) * 1e9);
    if (ts.tv_nsec >= 1000000000L) { ts.tv_sec += 1; ts.tv_nsec -= 1000000000L; }
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR && !interrupted) {}
}

/* RealTimeTimer.sleep_until(t): returns 1 after max_consecutive_misses misses in a row. */
static int pace(kernel_t *K, double t) {
    double now = escmrac_monotonic();
    if (t <= K->t_last) return 0;
    double target = K->wall0 + (t - K->rt_t0) / K->factor;
    K->latency[K->rt_n] = now - K->wake;
    K->t_last = t;
    double late = now - target;
    if (late > K->tolerance) {
        K->misses++;
        K->consecutive++;
        if (K->consecutive > K->max_consecutive) K->max_consecutive = K->consecutive;
        if (K->miss_n < K->miss_cap) K->miss_times[K->miss_n++] = t;
        K->jitter[K->rt_n++] = late;
        if (!K->catch_up) {
            K->wall0 += late;
            K->slip += late;
        }
        K->wake = now;
        return K->consecutive >= K->max_consecutive_misses;
    }
    K->consecutive = 0;
    if (target - now - K->spin > 0) sleep_until(target - K->spin);
    while (escmrac_monotonic() < target) {}
    K->wake = escmrac_monotonic();
    K->jitter[K->rt_n++] = K->wake - target;
    return 0;
}

/* Steps k .. k_end - 1 (pacing each step's start t_k first, and t_{k_end} when the run ends
 * there: call with k == k_end for that). *k_out: the ticks completed. With catch_sigint the
 * process's SIGINT handler is replaced by a flag for the duration of the call (so a Python
 * FMU's code never sees KeyboardInterrupt) and restored before returning. */
int escmrac_run(kernel_t *K, int64_t k, int64_t k_end, int64_t *k_out, int catch_sigint) {
    struct sigaction sa, old;
    int code = KERNEL_DONE;
    /* only the caller that owns SIGINT (the main thread) resets and reads the flag: kernels in
       other threads (a sweep's workers) neither lose nor see its Ctrl-C */
#define STOP (catch_sigint && interrupted)
    if (catch_sigint) {
        interrupted = 0;
        memset(&sa, 0, sizeof sa);
        sa.sa_handler = on_sigint;
        sigemptyset(&sa.sa_mask);
        sigaction(SIGINT, &sa, &old);
    }
    for (;;) {
        if (STOP) { code = KERNEL_INTERRUPTED; break; }
        double t = K->t0 + (double)k * K->h;
        if (K->rt) {
            if (K->rt_n >= K->rt_cap) { code = KERNEL_FULL; break; }
            if (pace(K, t)) { code = KERNEL_REALTIME; break; }
            if (STOP) { code = KERNEL_INTERRUPTED; break; }
        }
        if (k >= k_end) break;
        if (K->rec_every && (k + 1) % K->rec_every == 0 && K->rec_n >= K->rec_cap) { code = KERNEL_FULL; break; }
        if (K->jacobi ? step_jacobi(K, k, t) : step_gauss_seidel(K, k, t)) { code = KERNEL_FAILED; break; }
        k++;
        if (K->rec_every && k % K->rec_every == 0) {
            for (int64_t j = 0; j < K->rec_vars; j++) K->rec_data[j * K->rec_cap + K->rec_n] = K->values[K->rec_idx[j]];
            K->rec_k[K->rec_n++] = k;
        }
        if (K->n_bounds) {
            int out = 0;
            for (int64_t j = 0; j < K->n_bounds; j++) out |= !(fabs(K->values[K->bound_idx[j]]) <= K->bound_max[j]);
            if (out) { code = KERNEL_GUARD; break; }
        }
    }
#undef STOP
    if (catch_sigint) sigaction(SIGINT, &old, NULL);
    *k_out = k;
    return code;
}

/* The benchmark floor: the same FMI calls as a Gauss-Seidel step of every-tick slaves, from
 * fixed buffers, with no connection logic and no recording (benchmarks/cosim_engines.py). */
int escmrac_floor(kernel_t *K, int64_t k, int64_t k_end) {
    for (; k < k_end; k++) {
        double t = K->t0 + (double)k * K->h;
        for (int64_t i = 0; i < K->n_slaves; i++) {
            slave_t *s = &K->slaves[i];
            if (s->in_n && set_real(s, s->in_vr, s->in_n, s->in_buf) > 1) return 1;
            if (do_step(K, i, t)) return 1;
            if (s->out_n && get_real(s, s->out_vr, s->out_n, s->out_buf) > 1) return 1;
        }
    }
    return 0;
}
