/* ThrustTubeAdapter: the HIL bridge to the 2-DoF ThrustTube device (Sec. IV-B) over UDP,
 * protocol v2 (HMAC-SHA-256 under the key in key_file or $ESCMRAC_HIL_KEY_FILE; the default) or v1
 * (protocol_version = 1) (docs/hil.md; src/hil_protocol.c, src/hil_link.c, src/hil_sha256.c). Twin of
 * fmus/slaves/escmrac_thrusttube_adapter.py.
 *
 * doStep(t_k, h) sends the command u_k (held by the device until the next one) and waits, never
 * longer than receive_timeout, for the device's state answering it; the outputs are that
 * measurement. No output has direct feedthrough. In Initialization Mode the outputs are the
 * state answering a HELLO command (zero force); that wait is bounded by connect_timeout.
 *
 * Safety, whatever the device does: u clamped to +-force_limit[i] (status 512); a non-finite u
 * commands zero force and faults (4096); lost link, device fault or e-stop, a limit switch or a
 * position outside [position_min[i], position_max[i]]: a zero-force FAULT command, the fault
 * bits, the reason logged as an error, fmi2Discard; later steps are refused (and command zero
 * force again). Bad parameters or no device at initialization never fail the instance: the first
 * doStep refuses with the logged reason. Terminate and freeInstance send FINAL (zero force,
 * session closed). The socket lives in comp->resources (opened at initialization). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hil_link.h"
#include "model.h"

typedef struct {
    uint32_t faulted;   /* adapter fault bits, sticky */
    uint32_t refusals;  /* steps refused since the fault: only the first one is logged */
    char faultMessage[768];
} Internal;

const size_t modelInternalSize = sizeof(Internal);

#define LINK(comp) ((HilLink *)(comp)->resources)

/* The parameters of direction i (1 or 2). */
static double forceLimit(const ModelData *m, int i) { return m->force_limit[i - 1]; }
static double positionMin(const ModelData *m, int i) { return m->position_min[i - 1]; }
static double positionMax(const ModelData *m, int i) { return m->position_max[i - 1]; }

static void initFault(ModelInstance *comp, const char *message, uint32_t bit) {
    Internal *in = INTERNAL(comp, Internal);
    in->faulted |= bit;
    M(comp)->status = (int32_t)in->faulted;
    snprintf(in->faultMessage, sizeof in->faultMessage, "%s", message);
    logError(comp, "%s: %s", comp->instanceName, message);
}

/* Append "; " + one formatted problem to buf. */
static void addProblem(char *buf, size_t size, const char *format, ...) {
    size_t used = strlen(buf);
    va_list args;
    if (used + 3 >= size) return;
    if (used) {
        strcpy(buf + used, "; ");
        used += 2;
    }
    va_start(args, format);
    vsnprintf(buf + used, size - used, format, args);
    va_end(args);
}

static void endSession(ModelInstance *comp);

Status modelBuild(ModelInstance *comp) {
    const ModelData *m = M(comp);
    char problems[640] = "";
    int i;
    for (i = 1; i <= 2; i++) {
        double lo = positionMin(m, i), hi = positionMax(m, i), f = forceLimit(m, i);
        if (!(lo < hi && isfinite(lo) && isfinite(hi)))
            addProblem(problems, sizeof problems, "need position_min[%d] < position_max[%d], finite (got %g, %g)",
                       i, i, lo, hi);
        if (!(f >= 0 && f < INFINITY))
            addProblem(problems, sizeof problems, "force_limit[%d] must be finite and >= 0 N, got %g", i, f);
    }
    if (!(m->receive_timeout > 0))
        addProblem(problems, sizeof problems, "receive_timeout must be > 0 s, got %g", m->receive_timeout);
    if (!(m->connect_timeout > 0))
        addProblem(problems, sizeof problems, "connect_timeout must be > 0 s, got %g", m->connect_timeout);
    if (m->port < 0 || m->port > 65535)
        addProblem(problems, sizeof problems, "port must be 0..65535, got %d", (int)m->port);
    if (m->local_port < 0 || m->local_port > 65535)
        addProblem(problems, sizeof problems, "local_port must be 0..65535, got %d", (int)m->local_port);
    comp->onTerminate = endSession;
    if (m->protocol_version != 1 && m->protocol_version != HIL_VERSION_AUTH) {
        logError(comp, "%s: protocol_version must be 1 or 2, got %d (the native ThrustTubeAdapter speaks HIL "
                 "protocol versions 1 and 2)", comp->instanceName, (int)m->protocol_version);
        return Error;
    }
    if (*problems) { /* refused at the first step, not here: the instance stays usable */
        char message[720];
        snprintf(message, sizeof message, "bad parameters: %s", problems);
        initFault(comp, message, HIL_ADAPTER_BAD_INPUT);
    }
    return OK;
}

static void counters(ModelInstance *comp) {
    ModelData *m = M(comp);
    const HilCounters *c = &LINK(comp)->counters;
    m->rejected = (int32_t)hil_total_rejected(c);
    m->rejected_malformed = (int32_t)(c->rejected[HIL_TRUNCATED] + c->rejected[HIL_BAD_MAGIC] +
                                      c->rejected[HIL_BAD_LENGTH] + c->rejected[HIL_BAD_CHECKSUM] +
                                      c->rejected[HIL_BAD_TYPE] + c->rejected[HIL_NON_FINITE] +
                                      c->rejected[HIL_BAD_MAC]);
    m->rejected_version = (int32_t)c->rejected[HIL_BAD_VERSION];
    m->rejected_sequence = (int32_t)(c->rejected[HIL_SESSION] + c->rejected[HIL_DUPLICATE] +
                                     c->rejected[HIL_OUT_OF_ORDER] + c->rejected[HIL_STALE]);
    m->retries = (int32_t)c->retries;
}

static void publish(ModelInstance *comp, const HilState *s, uint32_t bits) {
    ModelData *m = M(comp);
    m->x1 = s->x1; m->v1 = s->v1; m->x2 = s->x2; m->v2 = s->v2; m->f1 = s->f1; m->f2 = s->f2;
    m->status = (int32_t)(s->status | bits | INTERNAL(comp, Internal)->faulted);
    m->device_rejected = (int32_t)s->rejected;
    m->rtt = LINK(comp)->last_rtt;
    counters(comp);
}

/* Connect and send HELLO (zero force); outputs = the device's initial state. Failing faults. */
static void openLink(ModelInstance *comp) {
    const ModelData *m = M(comp);
    char msg[512], message[768];
    HilLink *link = (HilLink *)calloc(1, sizeof *link); /* at initialization, never in doStep */
    HilState s;
    unsigned char key[HIL_MAX_KEY_BYTES];
    size_t key_len = 0;
    const char *path = "";
    if (!link) {
        initFault(comp, "out of memory", HIL_ADAPTER_LINK_LOST);
        return;
    }
    if (m->protocol_version == HIL_VERSION_AUTH) {
        path = *m->key_file ? m->key_file : getenv(HIL_KEY_ENV);
        if (!path || !*path) {
            free(link);
            initFault(comp, "no HIL key: set key_file (or $" HIL_KEY_ENV ") to the device's key file, or "
                      "protocol_version = 1 for an unauthenticated device", HIL_ADAPTER_BAD_INPUT);
            return;
        }
        if (hil_load_key(path, key, &key_len, message, sizeof message)) {
            free(link);
            initFault(comp, message, HIL_ADAPTER_BAD_INPUT);
            return;
        }
    }
    if (hil_link_open(link, m->address, m->port, m->local_port, m->connect_timeout, m->retry_interval, 0, msg,
                      sizeof msg)) {
        free(link);
        snprintf(message, sizeof message, "cannot open a UDP socket to %.200s:%d: %.400s", m->address, (int)m->port, msg);
        initFault(comp, message, HIL_ADAPTER_LINK_LOST);
        return;
    }
    comp->resources = link;
    hil_link_set_key(link, key, key_len);
    memset(key, 0, sizeof key);
    if (hil_link_exchange(link, comp->startTime, 0.0, 0.0, HIL_FLAG_HELLO, 0, &s, msg, sizeof msg)) {
        /* nothing valid came back: a device under another key drops every datagram (the key file by
         * its path, never the key) */
        char why[300] = "";
        if (*path)
            snprintf(why, sizeof why, "; a wrong key looks like this (the device drops datagrams whose tag its "
                     "key does not match): is the key file %.120s the one the device program reads?", path);
        snprintf(message, sizeof message, "no device answering at %.60s:%d (%.120s): the device answered nothing "
                 "valid%s; is the device program (or `escmrac thrusttube-emulator`) running there, and idle?",
                 m->address, (int)m->port, msg, why);
        initFault(comp, message, HIL_ADAPTER_LINK_LOST);
        return;
    }
    link->receive_timeout = m->receive_timeout;
    publish(comp, &s, 0);
}

Status modelEvaluate(ModelInstance *comp) {
    if (!comp->resources && !INTERNAL(comp, Internal)->faulted) openLink(comp);
    return OK;
}

Status modelSetStepSize(ModelInstance *comp, double h) { (void)comp; (void)h; return OK; }

static void zeroForce(ModelInstance *comp, double t) {
    if (LINK(comp)) hil_link_send(LINK(comp), t, 0.0, 0.0, HIL_FLAG_FAULT);
}

/* Zero force first of all, then the fault bit, the logged reason and fmi2Discard. */
static Status fault(ModelInstance *comp, double t, uint32_t bit, const char *reason) {
    Internal *in = INTERNAL(comp, Internal);
    char text[512] = "";
    zeroForce(comp, t);
    in->faulted |= bit;
    M(comp)->status = (int32_t)((uint32_t)M(comp)->status | in->faulted);
    if (LINK(comp)) {
        counters(comp);
        hil_counters_text(&LINK(comp)->counters, text, sizeof text);
    }
    snprintf(in->faultMessage, sizeof in->faultMessage, "%s", reason);
    logError(comp, "%s: t = %.6g s: %s; zero force commanded, run stopped (link counters %s)", comp->instanceName,
             t, reason, text);
    return Discard;
}

Status modelStep(ModelInstance *comp, double t, double h) {
    const ModelData *m = M(comp);
    Internal *in = INTERNAL(comp, Internal);
    char msg[512], reason[640];
    double u[2];
    uint32_t bits = 0;
    HilState s;
    int i;
    (void)h;
    if (in->faulted) {
        zeroForce(comp, t);
        if (in->refusals++ == 0) /* once: a host that retries must not fill its log */
            logError(comp, "%s: t = %.6g s: step refused, adapter in fault: %s (later steps are refused "
                     "without a log line)", comp->instanceName, t, in->faultMessage);
        return Discard;
    }
    if (!LINK(comp)) /* a restored FMU state rebuilt the adapter: the device session is gone */
        return fault(comp, t, HIL_ADAPTER_LINK_LOST, "no device session (the adapter was rebuilt by setting an FMU "
                     "state: a device cannot be rolled back)");
    u[0] = m->u1;
    u[1] = m->u2;
    if (!isfinite(u[0]) || !isfinite(u[1])) {
        snprintf(reason, sizeof reason, "non-finite commanded force u = [%g, %g]", u[0], u[1]);
        return fault(comp, t, HIL_ADAPTER_BAD_INPUT, reason);
    }
    for (i = 0; i < 2; i++) {
        double lim = forceLimit(m, i + 1);
        if (fabs(u[i]) > lim) {
            u[i] = copysign(lim, u[i]);
            bits |= HIL_ADAPTER_FORCE_CLAMPED;
        }
    }
    if (hil_link_exchange(LINK(comp), t, u[0], u[1], HIL_FLAG_ENABLE, 1, &s, msg, sizeof msg)) {
        snprintf(reason, sizeof reason, "lost link: %s", msg);
        return fault(comp, t, HIL_ADAPTER_LINK_LOST, reason);
    }
    publish(comp, &s, bits);
    if (s.status & (HIL_STATUS_FAULT | HIL_STATUS_ESTOP)) {
        int both = (s.status & HIL_STATUS_FAULT) && (s.status & HIL_STATUS_ESTOP);
        snprintf(reason, sizeof reason, "device reports %s (status %lu)",
                 both ? "fault and emergency stop" : s.status & HIL_STATUS_FAULT ? "fault" : "emergency stop",
                 (unsigned long)s.status);
        return fault(comp, t, HIL_ADAPTER_DEVICE_FAULT, reason);
    }
    if (s.status & (HIL_STATUS_LIMIT_1 | HIL_STATUS_LIMIT_2)) {
        snprintf(reason, sizeof reason, "device limit switch closed (status %lu) at x = (%.6g, %.6g) m",
                 (unsigned long)s.status, s.x1, s.x2);
        return fault(comp, t, HIL_ADAPTER_POSITION_LIMIT, reason);
    }
    for (i = 1; i <= 2; i++) {
        double x = i == 1 ? s.x1 : s.x2, lo = positionMin(m, i), hi = positionMax(m, i);
        if (!(lo <= x && x <= hi)) {
            snprintf(reason, sizeof reason, "measured x%d = %.6g m outside [position_min[%d], position_max[%d]] = "
                     "[%g, %g] m", i, x, i, i, lo, hi);
            return fault(comp, t, HIL_ADAPTER_POSITION_LIMIT, reason);
        }
    }
    return OK;
}

/* FINAL (zero force, session closed; FAULT too after a fault), then close: at terminate, reset,
 * a rebuild and freeInstance (also after a failed run without terminate). */
void modelFreeResources(ModelInstance *comp) {
    HilLink *link = LINK(comp);
    if (!link) return;
    comp->resources = NULL;
    hil_link_send_final(link, comp->time, INTERNAL(comp, Internal)->faulted ? HIL_FLAG_FAULT : 0u);
    hil_link_close(link);
    free(link);
}

/* terminate: log the link counters, FINAL (comp->onTerminate, set by modelBuild). */
static void endSession(ModelInstance *comp) {
    if (LINK(comp)) {
        char text[512];
        hil_counters_text(&LINK(comp)->counters, text, sizeof text);
        modelLog(comp, OK, "logAll", "%s: link counters %s", comp->instanceName, text);
    }
    modelFreeResources(comp);
}
