/* Plant: the end-effector impedance (1) in state-space form (4), M_d x'' + K_D x' + K_P x = u - f_e.
 * Twin of fmus/slaves/escmrac_plant.py (fmus/models/plant.py ImpedancePlant): state
 * s = [x1, x1', x2, x2'], u and f_e held over each step and the step integrated exactly
 * (zero-order hold, Phi and Gamma from the matrix exponential at the first doStep). After
 * doStep(t_k, h): x_{k+1}, v_{k+1} and x''(t_{k+1}-) = M_d^-1 (u - f_e - K_D x' - K_P x) with the
 * held force. In Initialization Mode x = x_start and x'' responds to u and f_e. */
#include "model.h"
#include "zoh.h"

typedef struct {
    double mInv[4];   /* M_d^-1, row-major 2 x 2 */
    double a[16];     /* A of (4) without the environment */
    double b[8];      /* [0 1]^T M_d^-1 per direction */
    double phi[16], gamma[8];
    double state[4];  /* [x1, v1, x2, v2] */
    double force[2];  /* u - f_e held on the current step */
} Plant;

const size_t modelInternalSize = sizeof(Plant);

Status modelBuild(ModelInstance *comp) {
    ModelData *m = M(comp);
    Plant *p = INTERNAL(comp, Plant);
    double inv[4] = {1.0, 0.0, 0.0, 1.0}, lu[4], stiffness[4], damping[4];
    int i, j;
    for (i = 0; i < 2; i++)
        for (j = 0; j < 2; j++) lu[2 * i + j] = m->M_d[i][j];
    if (!linearSolve(2, 2, lu, inv)) {
        logError(comp, "M_d is singular: the impedance (1) needs an invertible inertia");
        return Error;
    }
    for (i = 0; i < 4; i++) p->mInv[i] = inv[i];
    matrixMultiply(2, 2, 2, inv, &m->K_P[0][0], stiffness);
    matrixMultiply(2, 2, 2, inv, &m->K_D[0][0], damping);
    for (i = 0; i < 16; i++) p->a[i] = 0.0;
    for (i = 0; i < 8; i++) p->b[i] = 0.0;
    p->a[0 * 4 + 1] = p->a[2 * 4 + 3] = 1.0;
    for (i = 0; i < 2; i++) {
        int row = 2 * i + 1; /* velocity rows 1, 3 */
        for (j = 0; j < 2; j++) {
            p->a[row * 4 + 2 * j] = -stiffness[2 * i + j];
            p->a[row * 4 + 2 * j + 1] = -damping[2 * i + j];
            p->b[row * 2 + j] = inv[2 * i + j];
        }
    }
    for (i = 0; i < 4; i++) p->state[i] = m->x_start[i];
    p->force[0] = p->force[1] = 0.0;
    return OK;
}

static void publishState(ModelData *m, const Plant *p) {
    m->x1 = p->state[0];
    m->v1 = p->state[1];
    m->x2 = p->state[2];
    m->v2 = p->state[3];
}

/* x'' = M_d^-1 (w - K_D x' - K_P x), eq. (1), at the current state. */
static void publishAcceleration(ModelData *m, const Plant *p, const double w[2]) {
    const double x[2] = {p->state[0], p->state[2]}, v[2] = {p->state[1], p->state[3]};
    double rhs[2];
    int i;
    for (i = 0; i < 2; i++)
        rhs[i] = w[i] - (m->K_D[i][0] * v[0] + m->K_D[i][1] * v[1]) - (m->K_P[i][0] * x[0] + m->K_P[i][1] * x[1]);
    m->a1 = p->mInv[0] * rhs[0] + p->mInv[1] * rhs[1];
    m->a2 = p->mInv[2] * rhs[0] + p->mInv[3] * rhs[1];
}

/* The force that drives (1): w = u - f_e, held over the step. */
static void holdForce(const ModelData *m, Plant *p) {
    p->force[0] = m->u1 - m->fe1;
    p->force[1] = m->u2 - m->fe2;
}

Status modelEvaluate(ModelInstance *comp) {
    Plant *p = INTERNAL(comp, Plant);
    holdForce(M(comp), p);
    publishState(M(comp), p);
    publishAcceleration(M(comp), p, p->force);
    return OK;
}

Status modelSetStepSize(ModelInstance *comp, double h) {
    Plant *p = INTERNAL(comp, Plant);
    return holdLinearModel(comp, "plant", "A", 4, 2, p->a, p->b, h, p->phi, p->gamma);
}

Status modelStep(ModelInstance *comp, double t, double h) {
    Plant *p = INTERNAL(comp, Plant);
    (void)t; (void)h;
    holdForce(M(comp), p);
    zohAdvance(4, 2, p->phi, p->gamma, p->state, p->force);
    publishState(M(comp), p);
    publishAcceleration(M(comp), p, p->force);
    return OK;
}

void modelFreeResources(ModelInstance *comp) { (void)comp; }
