/* ThrustTubeDevice: the simulated 2-DoF ThrustTube engraving plasticine (Sec. IV-B, Fig. 4).
 * Twin of fmus/slaves/escmrac_thrusttube_device.py: the device model of fmus/hil/device.py
 * (ThrustTubeDevice, DeviceParameters) and the plasticine of fmus/models/plasticine.py, written
 * operation by operation in the same order, so the results are the Python twin's bit for bit.
 *
 * Per axis i, m_i x_i'' = sat(u_i, +-F_max,i) - f_fric,i(x_i') - f_e,i(x, x') - f_c,i + m_i g_i with
 * viscous + Stribeck friction, Karnopp stiction, the cross-coupling k12/d12, gravity on axis 1;
 * doStep(t, h) holds the clamped u over h and integrates n = ceil(h/substep - 1e-9) semi-implicit
 * Euler substeps, the plastic depth by implicit Euler after each; then the hard stops (inelastic)
 * and their limit switches (status 1, 2; 64: force clamped). Sensors at t + h: encoder-quantised
 * positions (round half to even, as Python's round), velocities and contact forces with Gaussian
 * noise. In Initialization Mode the outputs are one measurement of the initial state, drawn when
 * the parameters are built (as the Python slave's build()).
 *
 * Sensor delay (delay_steps = d, 0..MAX_DELAY_STEPS): the sensor outputs x1 ... f2 after step k are
 * the measurement y_(k+1-d) (y_0 until d steps have passed), from a ring of the last d + 1
 * measurements (the Python twin's deque); x1_undelayed, x2_undelayed are y_(k+1)'s positions.
 *
 * Noise: bit-identical to Python's random.Random(seed).gauss. The generator is CPython's
 * (Modules/_randommodule.c): MT19937 seeded by init_by_array over the 32-bit words of |seed|
 * (one word: seed is an Int32), random() = (a 2^26 + b) / 2^53 from two draws a >> 5, b >> 6, and
 * gauss() the Box-Muller pair of Lib/random.py (the second value cached). The libm functions are
 * called through volatile pointers, so the compiler cannot replace pow(x, 2) by x*x or sin and
 * cos by sincos: the FMU calls the C library's functions, as CPython does. */
#include <math.h>

#include "model.h"

#define MT_N 624
#define MT_M 397
#define LIMIT_1 1
#define LIMIT_2 2
#define STATUS_CLAMPED 64
#define MAX_DELAY_STEPS 100 /* as MAX_DELAY_STEPS of the Python twin */

typedef struct {
    uint32_t mt[MT_N];
    int32_t index;
    int hasGaussNext;
    double gaussNext;
} Random;

typedef struct {
    double x[2], v[2];
    double force[2];   /* the clamped drive force, held between commands */
    double plastic;    /* plastic depth p of the groove [m] */
    double time;
    int32_t limits;
    int clamped;
    double initial[6]; /* the measurement of the initial state (Initialization Mode outputs) */
    double delayed[MAX_DELAY_STEPS + 1][6]; /* measurement n at delayed[n % (d + 1)] */
    long long measured;                     /* measurements taken since the start (y_0 is number 0) */
    Random rng;
} Device;

const size_t modelInternalSize = sizeof(Device);

static double (*volatile libmPow)(double, double) = pow;
static double (*volatile libmLog)(double) = log;
static double (*volatile libmSin)(double) = sin;
static double (*volatile libmCos)(double) = cos;

/* -- CPython's Mersenne Twister and gauss ---------------------------------------------------- */
static void initGenrand(Random *r, uint32_t s) {
    int i;
    r->mt[0] = s;
    for (i = 1; i < MT_N; i++) r->mt[i] = 1812433253U * (r->mt[i - 1] ^ (r->mt[i - 1] >> 30)) + (uint32_t)i;
    r->index = MT_N;
}

/* random.Random(seed): init_by_array over the one 32-bit word of |seed|. */
static void seedRandom(Random *r, int32_t seed) {
    const uint32_t key = seed < 0 ? 0U - (uint32_t)seed : (uint32_t)seed;
    uint32_t *mt = r->mt;
    int i = 1, k;
    initGenrand(r, 19650218U);
    for (k = MT_N; k; k--) { /* key length 1: j is always 0 */
        mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1664525U)) + key;
        i++;
        if (i >= MT_N) {
            mt[0] = mt[MT_N - 1];
            i = 1;
        }
    }
    for (k = MT_N - 1; k; k--) {
        mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1566083941U)) - (uint32_t)i;
        i++;
        if (i >= MT_N) {
            mt[0] = mt[MT_N - 1];
            i = 1;
        }
    }
    mt[0] = 0x80000000U;
    r->hasGaussNext = 0;
    r->gaussNext = 0.0;
}

static uint32_t genrandUint32(Random *r) {
    static const uint32_t mag01[2] = {0x0U, 0x9908b0dfU};
    uint32_t *mt = r->mt, y;
    if (r->index >= MT_N) {
        int kk;
        for (kk = 0; kk < MT_N - MT_M; kk++) {
            y = (mt[kk] & 0x80000000U) | (mt[kk + 1] & 0x7fffffffU);
            mt[kk] = mt[kk + MT_M] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        for (; kk < MT_N - 1; kk++) {
            y = (mt[kk] & 0x80000000U) | (mt[kk + 1] & 0x7fffffffU);
            mt[kk] = mt[kk + (MT_M - MT_N)] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        y = (mt[MT_N - 1] & 0x80000000U) | (mt[0] & 0x7fffffffU);
        mt[MT_N - 1] = mt[MT_M - 1] ^ (y >> 1) ^ mag01[y & 0x1U];
        r->index = 0;
    }
    y = mt[r->index++];
    y ^= (y >> 11);
    y ^= (y << 7) & 0x9d2c5680U;
    y ^= (y << 15) & 0xefc60000U;
    y ^= (y >> 18);
    return y;
}

static double randomUniform(Random *r) { /* random.random(): 53 bits in [0, 1) */
    const uint32_t a = genrandUint32(r) >> 5, b = genrandUint32(r) >> 6;
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0);
}

static double gauss(Random *r) { /* random.gauss(0.0, 1.0) */
    const double twoPi = 2.0 * 3.141592653589793; /* random.TWOPI = 2.0 * math.pi */
    double z;
    if (r->hasGaussNext) {
        z = r->gaussNext;
        r->hasGaussNext = 0;
    } else {
        const double x2pi = randomUniform(r) * twoPi;
        const double g2rad = sqrt(-2.0 * libmLog(1.0 - randomUniform(r)));
        z = libmCos(x2pi) * g2rad;
        r->gaussNext = libmSin(x2pi) * g2rad;
        r->hasGaussNext = 1;
    }
    return 0.0 + z * 1.0; /* mu + z * sigma */
}

/* -- the plasticine (fmus/models/plasticine.py Plasticine) ----------------------------------- */
static void contactForce(const ModelData *m, double plastic, double x1, double v1, double x2, double v2,
                         double f[2]) {
    const double tilt = m->plasticine_tilt;
    const double delta = x1 + tilt * x2;
    double f1 = 0.0, sliding;
    if (delta <= 0.0) {
        f[0] = f[1] = 0.0;
        return;
    }
    if (delta > plastic) {
        const double elastic = m->plasticine_stiffness * (delta - plastic) + m->plasticine_damping * (v1 + tilt * v2);
        f1 = elastic > 0.0 ? elastic : 0.0; /* max(0.0, elastic) */
    }
    sliding = tanh(v2 / m->plasticine_plough_velocity);
    f[0] = f1;
    f[1] = delta * (m->plasticine_plough_force * sliding + m->plasticine_plough_damping * v2) +
           m->plasticine_groove_friction * f1 * sliding;
}

/* Plasticine.flow: the plastic depth after h with the tool held at (x1, x2), implicit Euler. */
static double plasticFlow(const ModelData *m, double plastic, double x1, double x2, double h) {
    const double k = m->plasticine_stiffness;
    const double delta = x1 + m->plasticine_tilt * x2;
    const double fy = m->plasticine_yield_force + m->plasticine_hardening * plastic;
    double a, updated;
    if (k * (delta - plastic) <= fy) return plastic; /* elastic or out of contact: p never decreases */
    a = h * m->plasticine_flow_velocity / fy;
    updated = (plastic + a * (k * delta - fy)) / (1.0 + a * k);
    return updated > plastic ? updated : plastic; /* max(pd, new) */
}

/* -- the axes (fmus/hil/device.py ThrustTubeDevice) ------------------------------------------ */
static double friction(const ModelData *m, int i, double v) { /* viscous + Stribeck, v != 0 */
    const double fc = m->coulomb[i], fs = m->stiction[i];
    return m->viscous[i] * v + copysign(fc + (fs - fc) * exp(-libmPow(v / m->stribeck_velocity[i], 2.0)), v);
}

/* One semi-implicit Euler substep of axis i under the net non-friction force (Karnopp stiction). */
static void axisStep(const ModelData *m, int i, double *x, double *v, double force, double h) {
    const double mass = m->mass[i], fs = m->stiction[i];
    double vNew;
    if (*v == 0.0) {
        if (fabs(force) <= fs) {
            *v = 0.0; /* stuck below breakaway */
            return;
        }
        vNew = h * (force - copysign(fs, force)) / mass; /* breaks away against F_s */
    } else {
        vNew = *v + h * (force - friction(m, i, *v)) / mass;
        if (vNew * *v < 0.0) vNew = 0.0; /* friction stops the axis within the substep: it sticks */
    }
    *x = *x + h * vNew;
    *v = vNew;
}

static void setForce(const ModelData *m, Device *d, double u1, double u2) {
    double u[2];
    int i;
    u[0] = u1;
    u[1] = u2;
    d->clamped = 0;
    for (i = 0; i < 2; i++) {
        if (fabs(u[i]) > m->force_max[i]) {
            u[i] = copysign(m->force_max[i], u[i]);
            d->clamped = 1;
        }
        d->force[i] = u[i];
    }
}

static void advance(const ModelData *m, Device *d, double dt) {
    const double k12 = m->cross_stiffness, d12 = m->cross_damping, weight = m->mass[0] * m->gravity;
    double n, h, fe[2], net[2], *x = d->x, *v = d->v;
    const double *u = d->force;
    long long step, steps;
    int i;
    if (dt <= 0.0) return;
    n = ceil(dt / m->substep - 1e-9);
    if (n < 1.0) n = 1.0;
    h = dt / n;
    steps = (long long)n;
    for (step = 0; step < steps; step++) {
        contactForce(m, d->plastic, x[0], v[0], x[1], v[1], fe);
        net[0] = u[0] - fe[0] - k12 * x[1] - d12 * v[1] + weight;
        net[1] = u[1] - fe[1] - k12 * x[0] - d12 * v[0];
        for (i = 0; i < 2; i++) axisStep(m, i, &x[i], &v[i], net[i], h);
        d->plastic = plasticFlow(m, d->plastic, x[0], x[1], h);
    }
    d->limits = 0;
    for (i = 0; i < 2; i++) {
        const double lo = m->travel_min[i], hi = m->travel_max[i];
        if (x[i] <= lo || x[i] >= hi) { /* hard stop: inelastic, switch closed */
            double c = lo > x[i] ? lo : x[i]; /* min(max(x, lo), hi) */
            x[i] = hi < c ? hi : c;
            if ((x[i] == lo && v[i] < 0.0) || (x[i] == hi && v[i] > 0.0)) v[i] = 0.0;
            d->limits |= i == 0 ? LIMIT_1 : LIMIT_2;
        }
    }
    d->time += dt;
}

/* ThrustTubeDevice.measure: (x1, v1, x2, v2, f1, f2), the noise drawn in that order. */
static void measure(const ModelData *m, Device *d, double out[6]) {
    const double q = m->encoder_resolution;
    double f[2];
    contactForce(m, d->plastic, d->x[0], d->v[0], d->x[1], d->v[1], f);
    out[0] = nearbyint(d->x[0] / q) * q; /* round(x / q) * q: half to even */
    out[1] = d->v[0] + m->velocity_noise * gauss(&d->rng);
    out[2] = nearbyint(d->x[1] / q) * q;
    out[3] = d->v[1] + m->velocity_noise * gauss(&d->rng);
    out[4] = f[0] + m->force_noise * gauss(&d->rng);
    out[5] = f[1] + m->force_noise * gauss(&d->rng);
}

/* Keep a new measurement in the ring of the last delay_steps + 1. */
static void keep(const ModelData *m, Device *d, const double sensors[6]) {
    double *slot = d->delayed[d->measured % ((long long)m->delay_steps + 1)];
    int i;
    for (i = 0; i < 6; i++) slot[i] = sensors[i];
    d->measured++;
}

/* Publish the sensors: x1 ... f2 from the measurement delay_steps before the newest (``now``). */
static void publish(ModelData *m, const Device *d, const double now[6]) {
    const long long ring = (long long)m->delay_steps + 1, newest = d->measured - 1;
    const long long shown = newest > m->delay_steps ? newest - m->delay_steps : 0;
    const double *sensors = d->delayed[shown % ring];
    m->x1 = sensors[0];
    m->v1 = sensors[1];
    m->x2 = sensors[2];
    m->v2 = sensors[3];
    m->f1 = sensors[4];
    m->f2 = sensors[5];
    m->x1_undelayed = now[0];
    m->x2_undelayed = now[2];
    m->groove = d->plastic;
    m->status = d->limits | (d->clamped ? STATUS_CLAMPED : 0);
}

/* -- parameters: the checks of DeviceParameters and PlasticineParameters -------------------- */
static Status checkParameters(ModelInstance *comp) {
    const ModelData *m = M(comp);
    const double plasticine[] = {m->plasticine_stiffness,      m->plasticine_damping,
                                 m->plasticine_yield_force,    m->plasticine_hardening,
                                 m->plasticine_flow_velocity,  m->plasticine_plough_force,
                                 m->plasticine_plough_damping, m->plasticine_plough_velocity,
                                 m->plasticine_groove_friction};
    const double scalars[] = {m->cross_stiffness, m->cross_damping, m->gravity, m->plasticine_tilt};
    size_t j;
    int i;
    for (i = 0; i < 2; i++) {
        const double pair[] = {m->mass[i], m->viscous[i], m->coulomb[i], m->stiction[i], m->stribeck_velocity[i],
                               m->force_max[i], m->travel_min[i], m->travel_max[i]};
        for (j = 0; j < sizeof pair / sizeof pair[0]; j++)
            if (!isfinite(pair[j])) {
                logError(comp, "device parameters of axis %d must be finite numbers", i + 1);
                return Error;
            }
        if (!(m->mass[i] > 0.0) || !(m->force_max[i] > 0.0) || !(m->stribeck_velocity[i] > 0.0)) {
            logError(comp, "device masses, force limits and Stribeck velocities must be > 0");
            return Error;
        }
        if (m->viscous[i] < 0.0 || m->coulomb[i] < 0.0) {
            logError(comp, "device friction must be >= 0");
            return Error;
        }
        if (m->stiction[i] < m->coulomb[i]) {
            logError(comp, "breakaway (stiction) force must be >= the Coulomb force");
            return Error;
        }
        if (!(m->travel_min[i] < m->travel_max[i])) {
            logError(comp, "travel must be two (min, max) ranges with min < max");
            return Error;
        }
    }
    if (m->delay_steps < 0 || m->delay_steps > MAX_DELAY_STEPS) {
        logError(comp, "delay_steps must be in 0..%d, got %d", MAX_DELAY_STEPS, (int)m->delay_steps);
        return Error;
    }
    if (!(m->substep > 0.0) || !(m->encoder_resolution > 0.0) || !isfinite(m->substep) ||
        !isfinite(m->encoder_resolution)) {
        logError(comp, "device parameters substep and encoder_resolution must be > 0");
        return Error;
    }
    if (!(m->velocity_noise >= 0.0) || !(m->force_noise >= 0.0) || !isfinite(m->velocity_noise) ||
        !isfinite(m->force_noise)) {
        logError(comp, "noise levels must be >= 0");
        return Error;
    }
    for (j = 0; j < sizeof scalars / sizeof scalars[0]; j++)
        if (!isfinite(scalars[j])) {
            logError(comp, "device parameters cross_stiffness, cross_damping, gravity and plasticine_tilt "
                           "must be finite");
            return Error;
        }
    for (j = 0; j < 4; j++)
        if (!isfinite(m->x_start[j])) {
            logError(comp, "x_start must be four finite numbers");
            return Error;
        }
    for (j = 0; j < sizeof plasticine / sizeof plasticine[0]; j++)
        if (!isfinite(plasticine[j]) || plasticine[j] < 0.0) {
            logError(comp, "plasticine parameters must be finite and >= 0 (except the tilt)");
            return Error;
        }
    if (!(m->plasticine_stiffness > 0.0) || !(m->plasticine_yield_force > 0.0) ||
        !(m->plasticine_flow_velocity > 0.0) || !(m->plasticine_plough_velocity > 0.0)) {
        logError(comp, "plasticine parameters stiffness, yield_force, flow_velocity and plough_velocity must be > 0");
        return Error;
    }
    return OK;
}

/* -- the hooks -------------------------------------------------------------------------------- */
Status modelBuild(ModelInstance *comp) {
    const ModelData *m = M(comp);
    Device *d = INTERNAL(comp, Device);
    Status s = checkParameters(comp);
    if (s >= Error) return s;
    d->x[0] = m->x_start[0];
    d->v[0] = m->x_start[1];
    d->x[1] = m->x_start[2];
    d->v[1] = m->x_start[3];
    d->force[0] = d->force[1] = 0.0;
    d->plastic = 0.0;
    d->time = 0.0;
    d->limits = 0;
    d->clamped = 0;
    seedRandom(&d->rng, m->seed);
    measure(m, d, d->initial);
    d->measured = 0;
    keep(m, d, d->initial);
    return OK;
}

Status modelEvaluate(ModelInstance *comp) {
    Device *d = INTERNAL(comp, Device);
    publish(M(comp), d, d->initial);
    return OK;
}

Status modelSetStepSize(ModelInstance *comp, double h) { (void)comp; (void)h; return OK; }

Status modelStep(ModelInstance *comp, double t, double h) {
    ModelData *m = M(comp);
    Device *d = INTERNAL(comp, Device);
    double sensors[6];
    (void)t;
    setForce(m, d, m->u1, m->u2);
    advance(m, d, h);
    measure(m, d, sensors);
    keep(m, d, sensors);
    publish(m, d, sensors);
    return OK;
}

void modelFreeResources(ModelInstance *comp) { (void)comp; }
