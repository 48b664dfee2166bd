/* Exact zero-order hold (port of fmus/models/linear.py expm and zoh), no allocation. */
#include <math.h>
#include <string.h>

#include "zoh.h"

#define MAXN ZOH_MAX

void matrixMultiply(int n, int k, int m, const double *a, const double *b, double *c) {
    int i, j, l;
    for (i = 0; i < n; i++)
        for (j = 0; j < m; j++) {
            double sum = 0.0;
            for (l = 0; l < k; l++) sum += a[i * k + l] * b[l * m + j];
            c[i * m + j] = sum;
        }
}

int linearSolve(int n, int m, double *a, double *b) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        double pivot = fabs(a[k * n + k]);
        for (i = k + 1; i < n; i++)
            if (fabs(a[i * n + k]) > pivot) {
                pivot = fabs(a[i * n + k]);
                p = i;
            }
        if (!(pivot > 0.0)) return 0;
        if (p != k) {
            for (j = 0; j < n; j++) {
                double t = a[k * n + j];
                a[k * n + j] = a[p * n + j];
                a[p * n + j] = t;
            }
            for (j = 0; j < m; j++) {
                double t = b[k * m + j];
                b[k * m + j] = b[p * m + j];
                b[p * m + j] = t;
            }
        }
        for (i = k + 1; i < n; i++) {
            double f = a[i * n + k] / a[k * n + k];
            a[i * n + k] = f;
            for (j = k + 1; j < n; j++) a[i * n + j] -= f * a[k * n + j];
            for (j = 0; j < m; j++) b[i * m + j] -= f * b[k * m + j];
        }
    }
    for (k = n - 1; k >= 0; k--)
        for (j = 0; j < m; j++) {
            double sum = b[k * m + j];
            for (i = k + 1; i < n; i++) sum -= a[k * n + i] * b[i * m + j];
            b[k * m + j] = sum / a[k * n + k];
        }
    return 1;
}

/* Pade coefficients b_k and the 1-norm bounds theta_m (Higham 2005, Table 2.3). */
static const double PADE3[] = {120.0, 60.0, 12.0, 1.0};
static const double PADE5[] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
static const double PADE7[] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0};
static const double PADE9[] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0,
                               2162160.0, 110880.0, 3960.0, 90.0, 1.0};
static const double PADE13[] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                1187353796428800.0, 129060195264000.0, 10559470521600.0,
                                670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0,
                                16380.0, 182.0, 1.0};
static const double THETA[] = {1.495585217958292e-2, 2.539398330063230e-1, 9.504178996162932e-1,
                               2.097847961257068e0};
static const int DEGREE[] = {3, 5, 7, 9};
static const double *const COEFFICIENTS[] = {PADE3, PADE5, PADE7, PADE9};
static const double THETA13 = 5.371920351148152e0;

static double norm1(int n, const double *a) {
    double best = 0.0;
    int i, j;
    for (j = 0; j < n; j++) {
        double sum = 0.0;
        for (i = 0; i < n; i++) sum += fabs(a[i * n + j]);
        if (sum > best) best = sum;
    }
    return best;
}

/* r = solve(v - u, v + u) */
static int padeQuotient(int n, const double *u, const double *v, double *r) {
    double lhs[MAXN * MAXN];
    int i;
    for (i = 0; i < n * n; i++) {
        lhs[i] = v[i] - u[i];
        r[i] = v[i] + u[i];
    }
    return linearSolve(n, n, lhs, r);
}

int matrixExponential(int n, const double *a_in, double *result) {
    double a[MAXN * MAXN], a2[MAXN * MAXN], u[MAXN * MAXN], v[MAXN * MAXN], t[MAXN * MAXN];
    double norm;
    int i, d, nn = n * n;
    if (n < 1 || n > MAXN) return 0;
    for (i = 0; i < nn; i++) {
        if (!isfinite(a_in[i])) return 0;
        a[i] = a_in[i];
    }
    norm = norm1(n, a);
    matrixMultiply(n, n, n, a, a, a2);
    for (d = 0; d < 4; d++) {
        if (norm <= THETA[d]) {
            const double *b = COEFFICIENTS[d];
            double power[MAXN * MAXN], next[MAXN * MAXN];
            int k;
            memset(u, 0, sizeof u);
            memset(v, 0, sizeof v);
            memset(power, 0, sizeof power);
            for (i = 0; i < n; i++) {
                u[i * n + i] = b[1];
                v[i * n + i] = b[0];
                power[i * n + i] = 1.0;
            }
            for (k = 2; k <= DEGREE[d]; k += 2) {
                matrixMultiply(n, n, n, power, a2, next);
                memcpy(power, next, sizeof(double) * nn);
                for (i = 0; i < nn; i++) {
                    u[i] = u[i] + b[k + 1] * power[i];
                    v[i] = v[i] + b[k] * power[i];
                }
            }
            matrixMultiply(n, n, n, a, u, t);
            return padeQuotient(n, t, v, result);
        }
    }
    {
        const double *b = PADE13;
        double a4[MAXN * MAXN], a6[MAXN * MAXN], w[MAXN * MAXN], r2[MAXN * MAXN];
        int s = 0, k;
        if (norm / THETA13 > 1.0) s = (int)ceil(log2(norm / THETA13));
        if (s < 0) s = 0;
        if (s) {
            double sa = ldexp(1.0, s), sa2 = ldexp(1.0, 2 * s);
            for (i = 0; i < nn; i++) {
                a[i] = a[i] / sa;
                a2[i] = a2[i] / sa2;
            }
        }
        matrixMultiply(n, n, n, a2, a2, a4);
        matrixMultiply(n, n, n, a4, a2, a6);
        /* u = a @ (a6 @ (b13 a6 + b11 a4 + b9 a2) + b7 a6 + b5 a4 + b3 a2 + b1 I) */
        for (i = 0; i < nn; i++) t[i] = b[13] * a6[i] + b[11] * a4[i] + b[9] * a2[i];
        matrixMultiply(n, n, n, a6, t, w);
        for (i = 0; i < nn; i++) w[i] = w[i] + b[7] * a6[i] + b[5] * a4[i] + b[3] * a2[i] + (i % (n + 1) == 0 ? b[1] : 0.0);
        matrixMultiply(n, n, n, a, w, u);
        /* v = a6 @ (b12 a6 + b10 a4 + b8 a2) + b6 a6 + b4 a4 + b2 a2 + b0 I */
        for (i = 0; i < nn; i++) t[i] = b[12] * a6[i] + b[10] * a4[i] + b[8] * a2[i];
        matrixMultiply(n, n, n, a6, t, v);
        for (i = 0; i < nn; i++) v[i] = v[i] + b[6] * a6[i] + b[4] * a4[i] + b[2] * a2[i] + (i % (n + 1) == 0 ? b[0] : 0.0);
        if (!padeQuotient(n, u, v, result)) return 0;
        for (k = 0; k < s; k++) {
            matrixMultiply(n, n, n, result, result, r2);
            memcpy(result, r2, sizeof(double) * nn);
        }
    }
    return 1;
}

int zeroOrderHold(int n, int m, const double *a, const double *b, double h, double *phi, double *gamma) {
    double aug[MAXN * MAXN], e[MAXN * MAXN];
    int N = n + m, i, j;
    if (!(h > 0.0) || N > MAXN) return 0;
    memset(aug, 0, sizeof(double) * N * N);
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) aug[i * N + j] = a[i * n + j] * h;
        for (j = 0; j < m; j++) aug[i * N + n + j] = b[i * m + j] * h;
    }
    if (!matrixExponential(N, aug, e)) return 0;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) phi[i * n + j] = e[i * N + j];
        for (j = 0; j < m; j++) gamma[i * m + j] = e[i * N + n + j];
    }
    return 1;
}

void zohAdvance(int n, int m, const double *phi, const double *gamma, double *state, const double *w) {
    double next[MAXN];
    int i, j;
    for (i = 0; i < n; i++) {
        double x = 0.0, u = 0.0;
        for (j = 0; j < n; j++) x += phi[i * n + j] * state[j];
        for (j = 0; j < m; j++) u += gamma[i * m + j] * w[j];
        next[i] = x + u; /* as numpy: phi @ state + gamma @ w */
    }
    for (i = 0; i < n; i++) state[i] = next[i];
}
