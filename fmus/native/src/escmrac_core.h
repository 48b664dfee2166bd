/* MIMO and SISO ESC-MRAC (Sec. III-B), the numerical core of the native EscMracController.
 *
 * The C twin of controllers/escmrac.py, controllers/esc.py, controllers/law.py,
 * controllers/cost.py and design.demodulation_phases: computed-torque law (8)-(9), cost (13),
 * perturbation extremum seeking (10)-(12) on the integer tick k (t = k h), MIMO or SISO.
 * Pure C99 + libm, no allocation: an EscCore is plain data (copy it to save the state).
 * Parameter index j follows eq. (6): regressors x1, dx1, z1, x2, dx2 (j = 0..4, in u1) and
 * x2, dx2, z2, x1, dx1 (j = 5..9, in u2).
 */
#ifndef ESCMRAC_CORE_H
#define ESCMRAC_CORE_H

#include <stddef.h>

#define ESC_LOOPS 10

#include "escmrac_alarms.h" /* the alarm bits ESC_ALARM_*: from controllers/escmrac.py */

/* All parameters (EscMracSettings). */
typedef struct {
    double h;                 /* sampling step [s] */
    int mimo;                 /* 1: MIMO, 0: SISO baseline */
    int adapt;                /* 0: fixed law, a_check = a_hat(0) + dither */
    int auto_phi;             /* 1: phi designed from beta (with the PD, design_beta), q, omega (phi ignored) */
    int distinct_loops;       /* 1: quadrature dither for loops sharing a frequency (esc.quadrature_offsets) */
    double omega[ESC_LOOPS], c[ESC_LOOPS], g[ESC_LOOPS], d[ESC_LOOPS], phi[ESC_LOOPS];
    double a_hat_start[ESC_LOOPS];
    double beta[8], q[4];
    double u_max, j_max, a_hat_max;
    double pd_kp[2], pd_kd[2];
} EscSettings;

typedef struct {
    /* design, fixed by esc_core_init */
    double h;
    double omega[ESC_LOOPS], c[ESC_LOOPS], phi[ESC_LOOPS], gh[ESC_LOOPS], gd[ESC_LOOPS];
    double theta[ESC_LOOPS];  /* quadrature offsets: dither sin(w t + theta), demodulation sin(w t + theta - phi) */
    double active[ESC_LOOPS]; /* 1 or 0: the row of S (u = S (a_check o v)) */
    double beta[8], q[4];
    double u_max, j_max, a_hat_max, pd_kp[2], pd_kd[2];
    int mimo, has_compensator_zero, has_pd;
    /* state */
    double eta[ESC_LOOPS];
    long long k; /* tick: t = k h */
    double last_u[2];
    int alarm;
} EscCore;

typedef struct {
    double u[2];            /* [N] */
    double cost;            /* J = J1 + J2 of (13) */
    double a_hat[ESC_LOOPS];
    double e[4];            /* e1, de1, e2, de2 */
    int alarm;
} EscOutput;

/* Defaults of EscMracSettings (controllers/presets.py, docs/choices.md). */
void esc_default_settings(EscSettings *s);

/* phi_j = -(arg H_j(i omega_j) - arg H_j(0)) of design.demodulation_phases. 0, or -1 if
 * (sI - E) is singular for some loop. */
int esc_demodulation_phases(const double beta[8], const double q[4], const double omega[ESC_LOOPS],
                            double phi[ESC_LOOPS]);

/* beta of the error dynamics with the superposed PD (escmrac.design_beta): K_p/a2, K_d/a2 added to
 * beta0, beta1 and K_p/a7, K_d/a7 to beta4, beta5, inertias from a_hat(0) (ignored where <= 0). */
void esc_design_beta(const double beta[8], const double pd_kp[2], const double pd_kd[2],
                     const double a_hat_start[ESC_LOOPS], double out[8]);

/* theta_j of esc.quadrature_offsets: 0 for the first loop of a frequency, pi/2 for the second;
 * 0, or -1 (the frequency in *shared) if more than two loops share one. */
int esc_quadrature_offsets(const double omega[ESC_LOOPS], double theta[ESC_LOOPS], double *shared);

/* Build the controller at tick 0. 0 on success; else -1 and a message in msg. */
int esc_core_init(EscCore *core, const EscSettings *s, char *msg, size_t msg_size);

/* Outputs at the current tick for these measurements, without advancing (Initialization Mode). */
void esc_core_output(const EscCore *core, const double state[4], const double ref_state[4],
                     const double ref_acc[2], EscOutput *out);

/* u_k etc. at tick k, then advance the ESC loops to k + 1. */
void esc_core_step(EscCore *core, const double state[4], const double ref_state[4],
                   const double ref_acc[2], EscOutput *out);

#endif
