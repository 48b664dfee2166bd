/* ReferenceModel: the reference model (5), x*' = A* x* + B* M r, integrated exactly with r held.
 * Twin of fmus/slaves/escmrac_reference_model.py (fmus/models/reference.py ReferenceModel):
 * prefilter M = (-C A*^-1 B*)^-1 (C picks the positions) unless prefilter = false (then M = I).
 * After doStep(t_k, h): x*_{k+1}, x*'_{k+1} and x*''(t_{k+1}-) = rows 2, 4 of A* x* + B* M r_held.
 * In Initialization Mode x* = 0 and x*'' responds to r. */
#include "model.h"
#include "zoh.h"

typedef struct {
    double aStar[16], bm[8]; /* A*, B* M (row-major) */
    double phi[16], gamma[8];
    double state[4];         /* [x1*, v1*, x2*, v2*] */
    double r[2];             /* r held on the current step */
} Reference;

const size_t modelInternalSize = sizeof(Reference);

Status modelBuild(ModelInstance *comp) {
    ModelData *m = M(comp);
    Reference *p = INTERNAL(comp, Reference);
    double prefilter[4] = {1.0, 0.0, 0.0, 1.0};
    int i, j;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) p->aStar[4 * i + j] = m->A_star[i][j];
    if (m->prefilter) {
        double lu[16], x[8], gain[4];
        for (i = 0; i < 16; i++) lu[i] = p->aStar[i];
        for (i = 0; i < 4; i++)
            for (j = 0; j < 2; j++) x[2 * i + j] = m->B_star[i][j];
        if (!linearSolve(4, 2, lu, x)) {
            logError(comp, "A* is singular: the prefilter M = (-C A*^-1 B*)^-1 does not exist (set prefilter = false)");
            return Error;
        }
        for (j = 0; j < 2; j++) {
            gain[j] = -x[0 * 2 + j];     /* row of x1* */
            gain[2 + j] = -x[2 * 2 + j]; /* row of x2* */
        }
        if (!linearSolve(2, 2, gain, prefilter)) {
            logError(comp, "the static gain -C A*^-1 B* is singular: no prefilter M (set prefilter = false)");
            return Error;
        }
    }
    for (i = 0; i < 4; i++)
        for (j = 0; j < 2; j++) p->bm[2 * i + j] = m->B_star[i][0] * prefilter[j] + m->B_star[i][1] * prefilter[2 + j];
    for (i = 0; i < 4; i++) p->state[i] = 0.0;
    p->r[0] = p->r[1] = 0.0;
    return OK;
}

static void publish(ModelData *m, const Reference *p) {
    double d[4];
    int i;
    for (i = 0; i < 4; i++)
        d[i] = (p->aStar[4 * i] * p->state[0] + p->aStar[4 * i + 1] * p->state[1] + p->aStar[4 * i + 2] * p->state[2] +
                p->aStar[4 * i + 3] * p->state[3]) + (p->bm[2 * i] * p->r[0] + p->bm[2 * i + 1] * p->r[1]);
    m->x1_ref = p->state[0];
    m->v1_ref = p->state[1];
    m->x2_ref = p->state[2];
    m->v2_ref = p->state[3];
    m->a1_ref = d[1];
    m->a2_ref = d[3];
}

/* The input of (5): r, held over the step (in Initialization Mode x*''_0 uses r_0, as the monolithic loop). */
static void holdReference(const ModelData *m, Reference *p) {
    p->r[0] = m->r1;
    p->r[1] = m->r2;
}

Status modelEvaluate(ModelInstance *comp) {
    Reference *p = INTERNAL(comp, Reference);
    holdReference(M(comp), p);
    publish(M(comp), p);
    return OK;
}

Status modelSetStepSize(ModelInstance *comp, double h) {
    Reference *p = INTERNAL(comp, Reference);
    return holdLinearModel(comp, "reference model", "A*", 4, 2, p->aStar, p->bm, h, p->phi, p->gamma);
}

Status modelStep(ModelInstance *comp, double t, double h) {
    Reference *p = INTERNAL(comp, Reference);
    (void)t; (void)h;
    holdReference(M(comp), p);
    zohAdvance(4, 2, p->phi, p->gamma, p->state, p->r);
    publish(M(comp), p);
    return OK;
}

void modelFreeResources(ModelInstance *comp) { (void)comp; }
