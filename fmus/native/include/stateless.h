/* The hooks of a model without internal state (the contact environments): nothing to build or
 * discretize, and doStep(t_k, h) computes the outputs from the inputs set before it (the model's
 * modelEvaluate) and holds them over the step, as fmus/slaves/base.py does for such a slave.
 * Included once, by that model's model.c. */
#ifndef ESCMRAC_STATELESS_H
#define ESCMRAC_STATELESS_H

#include "model.h"

const size_t modelInternalSize = 0;

Status modelBuild(ModelInstance *comp) { (void)comp; return OK; }

Status modelSetStepSize(ModelInstance *comp, double h) { (void)comp; (void)h; return OK; }

Status modelStep(ModelInstance *comp, double t, double h) {
    (void)t; (void)h;
    return modelEvaluate(comp);
}

void modelFreeResources(ModelInstance *comp) { (void)comp; }

#endif
