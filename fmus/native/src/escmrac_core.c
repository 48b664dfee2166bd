/* ESC-MRAC numerical core: see escmrac_core.h. Every expression keeps the operation order of
 * the Python reference (the controllers package) so both give the same numbers to the last bits. */
#include "escmrac_core.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

/* a*b + c must round twice, as in Python: no fused multiply-add. */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#define M_PI_VALUE 3.14159265358979323846 /* math.pi (M_PI is not C99) */

static const int COUPLING[4] = {3, 4, 8, 9}; /* a3, a4, a8, a9: absent in SISO */
static const int CROSS_BETA[4] = {2, 3, 6, 7};

void esc_default_settings(EscSettings *s) {
    static const double omega[ESC_LOOPS] = {100.0, 8.0, 14.0, 110.0, 85.0, 15.0, 8.0, 14.0, 60.0, 50.0};
    static const double c[ESC_LOOPS] = {0.3, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2};
    static const double a0[ESC_LOOPS] = {1.5, 1.0, 0.7, 0.0, 0.0, 1.5, 1.0, 0.7, 0.0, 0.0};
    static const double beta[8] = {25.0, 10.0, 0.0, 0.0, 25.0, 10.0, 0.0, 0.0};
    static const double q[4] = {1.0, 0.2, 1.0, 0.2};
    int j;
    memset(s, 0, sizeof *s);
    s->h = 1e-3;
    s->mimo = 1;
    s->adapt = 1;
    s->auto_phi = 1;
    for (j = 0; j < ESC_LOOPS; j++) {
        s->omega[j] = omega[j];
        s->c[j] = c[j];
        s->g[j] = 1e8;
        s->d[j] = 0.0;
        s->a_hat_start[j] = a0[j];
    }
    memcpy(s->beta, beta, sizeof beta);
    memcpy(s->q, q, sizeof q);
    s->u_max = INFINITY;
    s->j_max = 1e-2;
    s->a_hat_max = 1e3;
    esc_demodulation_phases(s->beta, s->q, s->omega, s->phi);
}

/* -- design.path_to_cost: complex 4x4 solve by LU with partial pivoting ---------------------- */

typedef struct { double re, im; } Cx;

static Cx cx(double re, double im) { Cx z; z.re = re; z.im = im; return z; }
static Cx cx_sub(Cx a, Cx b) { return cx(a.re - b.re, a.im - b.im); }
static Cx cx_mul(Cx a, Cx b) { return cx(a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re); }
static Cx cx_div(Cx a, Cx b) { /* Smith's algorithm, as LAPACK's zladiv */
    double r, den;
    if (fabs(b.re) >= fabs(b.im)) {
        r = b.im / b.re;
        den = b.re + b.im * r;
        return cx((a.re + a.im * r) / den, (a.im - a.re * r) / den);
    }
    r = b.re / b.im;
    den = b.im + b.re * r;
    return cx((a.re * r + a.im) / den, (a.im * r - a.re) / den);
}

/* H(s) = Q1[i] (sI - E)^-1 b_i, s = s_re + i s_im; E of eq. (17). 0, or -1 if singular. */
static int path_to_cost(const double beta[8], const double q[4], int direction, double s_re, double s_im,
                        Cx *h) {
    const double e[4][4] = {{0.0, 1.0, 0.0, 0.0},
                            {-beta[0], -beta[1], -beta[2], -beta[3]},
                            {0.0, 0.0, 0.0, 1.0},
                            {-beta[6], -beta[7], -beta[4], -beta[5]}};
    const double row[2][4] = {{q[0], q[1], 0.0, 0.0}, {0.0, 0.0, q[2], q[3]}};
    Cx m[4][4], x[4], sum;
    int r, col, p, i;
    for (r = 0; r < 4; r++) {
        for (col = 0; col < 4; col++)
            m[r][col] = cx((r == col ? s_re : 0.0) - e[r][col], r == col ? s_im : 0.0);
        x[r] = cx(r == 1 + 2 * direction ? 1.0 : 0.0, 0.0);
    }
    for (col = 0; col < 4; col++) {
        p = col;
        for (r = col + 1; r < 4; r++)
            if (fabs(m[r][col].re) + fabs(m[r][col].im) > fabs(m[p][col].re) + fabs(m[p][col].im)) p = r;
        if (m[p][col].re == 0.0 && m[p][col].im == 0.0) return -1;
        if (p != col) {
            Cx t;
            for (i = 0; i < 4; i++) { t = m[p][i]; m[p][i] = m[col][i]; m[col][i] = t; }
            t = x[p]; x[p] = x[col]; x[col] = t;
        }
        for (r = col + 1; r < 4; r++) {
            Cx f = cx_div(m[r][col], m[col][col]);
            for (i = col; i < 4; i++) m[r][i] = cx_sub(m[r][i], cx_mul(f, m[col][i]));
            x[r] = cx_sub(x[r], cx_mul(f, x[col]));
        }
    }
    for (r = 3; r >= 0; r--) {
        for (i = r + 1; i < 4; i++) x[r] = cx_sub(x[r], cx_mul(m[r][i], x[i]));
        x[r] = cx_div(x[r], m[r][r]);
    }
    sum = cx(0.0, 0.0);
    for (i = 0; i < 4; i++) {
        sum.re += row[direction][i] * x[i].re;
        sum.im += row[direction][i] * x[i].im;
    }
    *h = sum;
    return 0;
}

int esc_demodulation_phases(const double beta[8], const double q[4], const double omega[ESC_LOOPS],
                            double phi[ESC_LOOPS]) {
    int j;
    for (j = 0; j < ESC_LOOPS; j++) {
        int dir = j < 5 ? 0 : 1;
        Cx hw, h0;
        double lag;
        if (path_to_cost(beta, q, dir, 0.0, omega[j], &hw) || path_to_cost(beta, q, dir, 1e-12, 0.0, &h0)) {
            phi[j] = NAN;
            return -1;
        }
        lag = atan2(hw.im, hw.re) - atan2(h0.im, h0.re);
        phi[j] = -atan2(sin(lag), cos(lag)); /* wrapped to (-pi, pi] */
    }
    return 0;
}

void esc_design_beta(const double beta[8], const double pd_kp[2], const double pd_kd[2],
                     const double a_hat_start[ESC_LOOPS], double out[8]) {
    static const int inertia_of[2] = {2, 7}, stiffness_of[2] = {0, 4}, damping_of[2] = {1, 5};
    int i;
    memcpy(out, beta, 8 * sizeof *out);
    for (i = 0; i < 2; i++) {
        double inertia = a_hat_start[inertia_of[i]];
        if (inertia > 0) {
            out[stiffness_of[i]] += pd_kp[i] / inertia;
            out[damping_of[i]] += pd_kd[i] / inertia;
        }
    }
}

int esc_quadrature_offsets(const double omega[ESC_LOOPS], double theta[ESC_LOOPS], double *shared) {
    int j, i;
    for (j = 0; j < ESC_LOOPS; j++) {
        int earlier = 0;
        for (i = 0; i < j; i++)
            if (omega[i] == omega[j]) earlier++;
        if (earlier > 1) {
            if (shared) *shared = omega[j];
            return -1;
        }
        theta[j] = 0.5 * M_PI_VALUE * earlier;
    }
    return 0;
}

/* -- the controller ------------------------------------------------------------------------ */

static int all_finite(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* max |v_i|, NaN if any is (numpy's np.abs(v).max()). */
static double peak(const double *v, int n) {
    double m = 0.0;
    int i;
    for (i = 0; i < n; i++) {
        double a = fabs(v[i]);
        if (isnan(a)) return NAN;
        if (a > m) m = a;
    }
    return m;
}

static double clip(double x, double lo, double hi) { /* np.clip: min(max(x, lo), hi) */
    double y = x < lo ? lo : x;
    return y > hi ? hi : y;
}

int esc_core_init(EscCore *core, const EscSettings *s, char *msg, size_t msg_size) {
    static const char *names[5] = {"omega", "c", "g", "phi", "a_hat_start"};
    double g[ESC_LOOPS], a0[ESC_LOOPS];
    const double *check[5];
    int j, n;
    memset(core, 0, sizeof *core);
    core->mimo = s->mimo != 0;
    memcpy(core->beta, s->beta, sizeof core->beta);
    memcpy(core->q, s->q, sizeof core->q);
    memcpy(core->omega, s->omega, sizeof core->omega);
    /* phases from the full beta (before SISO drops the cross gains) with the PD's share, as the
     * Python controller */
    if (s->auto_phi) {
        double designed[8];
        esc_design_beta(core->beta, s->pd_kp, s->pd_kd, s->a_hat_start, designed);
        esc_demodulation_phases(designed, core->q, core->omega, core->phi);
    } else
        memcpy(core->phi, s->phi, sizeof core->phi);
    for (j = 0; j < ESC_LOOPS; j++) {
        core->active[j] = 1.0;
        core->c[j] = s->c[j];
        a0[j] = s->a_hat_start[j];
        g[j] = s->adapt ? s->g[j] : 0.0;
    }
    if (!core->mimo) {
        for (n = 0; n < 4; n++) {
            j = COUPLING[n];
            core->active[j] = 0.0;
            core->c[j] = a0[j] = g[j] = 0.0;
            core->beta[CROSS_BETA[n]] = 0.0;
        }
    }
    check[0] = core->omega; check[1] = core->c; check[2] = g; check[3] = core->phi; check[4] = a0;
    for (n = 0; n < 5; n++) {
        if (!all_finite(check[n], ESC_LOOPS)) {
            if (msg && msg_size)
                snprintf(msg, msg_size, "controller parameter %s must be 10 finite values%s", names[n],
                         n == 3 && s->auto_phi ? " (the phases designed from beta, q, omega are not: "
                                                  "sI - E is singular or beta, q non-finite)" : "");
            return -1;
        }
    }
    if (s->distinct_loops) {
        double shared = 0.0;
        if (esc_quadrature_offsets(core->omega, core->theta, &shared)) {
            if (msg && msg_size)
                snprintf(msg, msg_size, "distinct loops: omega = %g rad/s is shared by more than two loops; "
                         "quadrature separates two per frequency", shared);
            return -1;
        }
    }
    core->h = s->h;
    core->has_compensator_zero = 0;
    for (j = 0; j < ESC_LOOPS; j++) {
        core->gh[j] = g[j] * s->h;
        core->gd[j] = g[j] * s->d[j];
        if (core->gd[j] != 0.0) core->has_compensator_zero = 1; /* NaN counts, as np.any */
        core->eta[j] = a0[j];
    }
    core->u_max = s->u_max;
    core->j_max = s->j_max;
    core->a_hat_max = s->a_hat_max;
    core->has_pd = 0;
    for (n = 0; n < 2; n++) {
        core->pd_kp[n] = s->pd_kp[n];
        core->pd_kd[n] = s->pd_kd[n];
        if (s->pd_kp[n] != 0.0 || s->pd_kd[n] != 0.0) core->has_pd = 1;
    }
    core->k = 0;
    core->last_u[0] = core->last_u[1] = 0.0;
    core->alarm = 0;
    return 0;
}

/* Outputs at the current tick; returns 1 with xi set when adaptation may move, else 0. */
static int evaluate(const EscCore *core, const double st[4], const double rs[4], const double acc[2],
                    EscOutput *out, double xi[ESC_LOOPS]) {
    const double *b = core->beta, *q = core->q;
    double t, s1, s2, j1, j2, j_total, z1, z2, v[ESC_LOOPS], dither[ESC_LOOPS], demod[ESC_LOOPS];
    double u1, u2;
    int j, alarm = 0, adapting;
    if (!isfinite(st[0] + st[1] + st[2] + st[3] + rs[0] + rs[1] + rs[2] + rs[3] + acc[0] + acc[1])) {
        out->u[0] = core->last_u[0];
        out->u[1] = core->last_u[1];
        out->cost = 0.0;
        for (j = 0; j < ESC_LOOPS; j++) out->a_hat[j] = clip(core->eta[j], -core->a_hat_max, core->a_hat_max);
        out->e[0] = out->e[1] = out->e[2] = out->e[3] = 0.0;
        out->alarm = ESC_ALARM_INPUT;
        return 0;
    }
    for (j = 0; j < 4; j++) out->e[j] = st[j] - rs[j];
    s1 = q[0] * out->e[0] + q[1] * out->e[1]; /* (13) */
    s2 = q[2] * out->e[2] + q[3] * out->e[3];
    j1 = s1 * s1;
    j2 = s2 * s2;
    j_total = j1 + j2;
    if (j_total > core->j_max) alarm |= ESC_ALARM_COST;
    t = (double)core->k * core->h;
    for (j = 0; j < ESC_LOOPS; j++) { /* dither c_j sin(w_j t + th_j), demodulation sin(w_j t + th_j - phi_j) */
        dither[j] = core->c[j] * sin(core->omega[j] * t - (-core->theta[j]));
        demod[j] = sin(core->omega[j] * t - (core->phi[j] - core->theta[j]));
    }
    if (!isfinite(j_total)) { /* error so large that J overflows: freeze adaptation */
        j_total = DBL_MAX;
        adapting = 0;
        memcpy(out->a_hat, core->eta, sizeof out->a_hat);
    } else {
        adapting = 1;
        for (j = 0; j < ESC_LOOPS; j++) {
            /* MIMO: every loop sees the global J; SISO: loop j sees its direction's J_i. */
            double cost_j = core->mimo ? j_total : (j < 5 ? 1.0 * j1 + 0.0 * j2 : 0.0 * j1 + 1.0 * j2);
            xi[j] = demod[j] * cost_j;
            /* (10): a_hat = eta - g d xi */
            out->a_hat[j] = core->has_compensator_zero ? core->eta[j] - core->gd[j] * xi[j] : core->eta[j];
        }
    }
    if (core->has_compensator_zero && peak(out->a_hat, ESC_LOOPS) >= core->a_hat_max) {
        alarm |= ESC_ALARM_ESTIMATE;
        for (j = 0; j < ESC_LOOPS; j++) out->a_hat[j] = clip(out->a_hat[j], -core->a_hat_max, core->a_hat_max);
    }
    z1 = acc[0] - b[0] * out->e[0] - b[1] * out->e[1] - b[2] * out->e[2] - b[3] * out->e[3]; /* (9) */
    z2 = acc[1] - b[4] * out->e[2] - b[5] * out->e[3] - b[6] * out->e[0] - b[7] * out->e[1];
    v[0] = st[0]; v[1] = st[1]; v[2] = z1; v[3] = st[2]; v[4] = st[3]; /* regressors of (6) */
    v[5] = st[2]; v[6] = st[3]; v[7] = z2; v[8] = st[0]; v[9] = st[1];
    u1 = u2 = 0.0; /* (8); SISO: the coupling rows are zero */
    for (j = 0; j < 5; j++) u1 += core->active[j] * ((out->a_hat[j] + dither[j]) * v[j]);
    for (j = 5; j < ESC_LOOPS; j++) u2 += core->active[j] * ((out->a_hat[j] + dither[j]) * v[j]);
    if (core->has_pd) { /* PD superposition of Sec. IV-B */
        u1 = u1 + (-core->pd_kp[0] * out->e[0] - core->pd_kd[0] * out->e[1]);
        u2 = u2 + (-core->pd_kp[1] * out->e[2] - core->pd_kd[1] * out->e[3]);
    }
    out->cost = j_total;
    if (!isfinite(u1 + u2)) {
        out->u[0] = core->last_u[0];
        out->u[1] = core->last_u[1];
        out->alarm = alarm | ESC_ALARM_INPUT;
        return 0;
    }
    if (fabs(u1) > core->u_max || fabs(u2) > core->u_max) {
        alarm |= ESC_ALARM_SATURATED;
        u1 = clip(u1, -core->u_max, core->u_max);
        u2 = clip(u2, -core->u_max, core->u_max);
    }
    out->u[0] = u1;
    out->u[1] = u2;
    out->alarm = alarm;
    return adapting;
}

void esc_core_output(const EscCore *core, const double state[4], const double ref_state[4],
                     const double ref_acc[2], EscOutput *out) {
    double xi[ESC_LOOPS];
    evaluate(core, state, ref_state, ref_acc, out, xi);
}

/* eta_{k+1} = eta_k - g h xi_k clipped to +-bound; 1 if the bound was reached. A non-finite
 * update never reaches the estimates. */
static int advance(EscCore *core, const double xi[ESC_LOOPS]) {
    double eta[ESC_LOOPS], p;
    int j;
    for (j = 0; j < ESC_LOOPS; j++) eta[j] = core->eta[j] - core->gh[j] * xi[j];
    core->k += 1;
    p = peak(eta, ESC_LOOPS);
    if (!isfinite(p)) return 0;
    if (p > core->a_hat_max)
        for (j = 0; j < ESC_LOOPS; j++) eta[j] = clip(eta[j], -core->a_hat_max, core->a_hat_max);
    memcpy(core->eta, eta, sizeof eta);
    return p > core->a_hat_max;
}

void esc_core_step(EscCore *core, const double state[4], const double ref_state[4],
                   const double ref_acc[2], EscOutput *out) {
    double xi[ESC_LOOPS];
    if (!evaluate(core, state, ref_state, ref_acc, out, xi))
        core->k += 1; /* frozen adaptation, the clock runs on */
    else if (advance(core, xi))
        out->alarm |= ESC_ALARM_ESTIMATE;
    core->last_u[0] = out->u[0];
    core->last_u[1] = out->u[1];
    core->alarm = out->alarm;
}
