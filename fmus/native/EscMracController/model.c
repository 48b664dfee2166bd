/* EscMracController: MIMO (or SISO) ESC-MRAC, law (8)-(9) tuned by ten PESC loops (10)-(13).
 * Twin of fmus/slaves/escmrac_controller.py; the numbers are src/escmrac_core.c.
 *
 * Sampled data: the sampling step h is the communication step size, fixed at the first doStep
 * (the core is rebuilt for it if it differs from the default step); ticks k = round(t / h).
 * doStep(t_k, h) computes u_k, J_k, a_hat_k from the inputs set before it and holds them over
 * [t_k, t_k + h). In Initialization Mode the outputs are those of the tick of the start time,
 * without advancing. Non-finite inputs are accepted (ACCEPT_NONFINITE_INPUTS): they raise the
 * alarm bit 4, freeze the adaptation and hold the last u, as the Python controller. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "escmrac_core.h"
#include "model.h"

/* A raised alarm bit is logged unless the same bit was logged less than this long before (simulated
 * time): a bit that toggles every few steps (u at the clip) logs once a second, not every few ms,
 * which in a real-time run would put the importer's logger (a Python callback in fmpy) in the loop.
 * The Python twin: fmus/slaves/escmrac_controller.py ALARM_LOG_INTERVAL. */
#define ALARM_LOG_INTERVAL 1.0 /* s */

typedef struct {
    EscCore core;
    int alarmLogged;           /* the alarm bits of the last step */
    double alarmLoggedAt[4];   /* when each bit was last logged [s]; -INFINITY: never */
} Internal;

const size_t modelInternalSize = sizeof(Internal);

static Status buildCore(ModelInstance *comp, double h) {
    const ModelData *m = M(comp);
    Internal *in = INTERNAL(comp, Internal);
    EscSettings s;
    char msg[256];
    s.h = h;
    s.mimo = m->mimo;
    s.adapt = m->adapt;
    s.auto_phi = m->auto_phi;
    s.distinct_loops = m->distinct_loops;
    memcpy(s.omega, m->omega, sizeof s.omega);
    memcpy(s.c, m->c, sizeof s.c);
    memcpy(s.g, m->g, sizeof s.g);
    memcpy(s.d, m->d, sizeof s.d);
    memcpy(s.phi, m->phi, sizeof s.phi);
    memcpy(s.a_hat_start, m->a_hat_start, sizeof s.a_hat_start);
    memcpy(s.beta, m->beta, sizeof s.beta);
    memcpy(s.q, m->q, sizeof s.q);
    s.u_max = m->u_max;
    s.j_max = m->j_max;
    s.a_hat_max = m->a_hat_max;
    memcpy(s.pd_kp, m->pd_kp, sizeof s.pd_kp);
    memcpy(s.pd_kd, m->pd_kd, sizeof s.pd_kd);
    if (esc_core_init(&in->core, &s, msg, sizeof msg)) {
        logError(comp, "%s: %s", comp->instanceName, msg);
        return Error;
    }
    in->alarmLogged = 0;
    for (int bit = 0; bit < 4; bit++) in->alarmLoggedAt[bit] = -INFINITY;
    return OK;
}

Status modelBuild(ModelInstance *comp) {
    return buildCore(comp, comp->stepSize > 0.0 ? comp->stepSize : DEFAULT_STEP_SIZE);
}

static void measurements(const ModelData *m, double state[4], double ref[4], double acc[2]) {
    state[0] = m->x1; state[1] = m->v1; state[2] = m->x2; state[3] = m->v2;
    ref[0] = m->x1_ref; ref[1] = m->v1_ref; ref[2] = m->x2_ref; ref[3] = m->v2_ref;
    acc[0] = m->a1_ref; acc[1] = m->a2_ref;
}

static void publish(ModelData *m, const EscOutput *out) {
    m->u1 = out->u[0];
    m->u2 = out->u[1];
    m->J = out->cost;
    memcpy(m->a_hat, out->a_hat, sizeof m->a_hat);
    m->alarm = out->alarm;
}

Status modelEvaluate(ModelInstance *comp) {
    Internal *in = INTERNAL(comp, Internal);
    double state[4], ref[4], acc[2];
    EscOutput out;
    in->core.k = tickIndex(comp->startTime, in->core.h);
    measurements(M(comp), state, ref, acc);
    esc_core_output(&in->core, state, ref, acc, &out);
    publish(M(comp), &out);
    return OK;
}

Status modelSetStepSize(ModelInstance *comp, double h) {
    /* sampling step = communication step: rebuild for this h (nothing has advanced yet) */
    if (h != INTERNAL(comp, Internal)->core.h) return buildCore(comp, h);
    return OK;
}

static void logNewAlarms(ModelInstance *comp, double t, int alarm) {
    static const char *const reasons[4] = {"J above j_max (J = J1 + J2, the weighted squared tracking error of "
                                           "Eq. (13) the ESC minimises, exceeded the alarm bound j_max: the "
                                           "tracking is poor)",
                                           "|a_hat_j| reached a_hat_max (clipped)",
                                           "non-finite measurement: adaptation frozen, last u held",
                                           "|u_i| clipped at u_max"};
    Internal *in = INTERNAL(comp, Internal);
    int fresh = alarm & ~in->alarmLogged, bit;
    char text[512] = "";
    size_t used = 0;
    if (alarm == in->alarmLogged) return;
    in->alarmLogged = alarm;
    for (bit = 0; bit < 4; bit++)
        if ((fresh & (1 << bit)) && t - in->alarmLoggedAt[bit] >= ALARM_LOG_INTERVAL) {
            used += (size_t)snprintf(text + used, sizeof text - used, "%s%s", used ? "; " : "", reasons[bit]);
            in->alarmLoggedAt[bit] = t;
        }
    if (used)
        modelLog(comp, Warning, "logStatusWarning", "%s: t = %.6g s: alarm %d: %s", comp->instanceName, t,
                 alarm, text);
}

Status modelStep(ModelInstance *comp, double t, double h) {
    Internal *in = INTERNAL(comp, Internal);
    double state[4], ref[4], acc[2];
    EscOutput out;
    (void)h; /* ticks on the sampling step fixed at the first doStep (a host's clock may jitter h) */
    in->core.k = tickIndex(t, in->core.h);
    measurements(M(comp), state, ref, acc);
    esc_core_step(&in->core, state, ref, acc, &out);
    publish(M(comp), &out);
    logNewAlarms(comp, t, out.alarm);
    return OK;
}

void modelFreeResources(ModelInstance *comp) { (void)comp; }
