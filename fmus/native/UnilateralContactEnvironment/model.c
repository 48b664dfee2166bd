/* UnilateralContactEnvironment: stiffer nonlinear plasticine, in contact only while x1 > 0 (not in the paper).
 * Twin of fmus/slaves/escmrac_unilateral_contact.py (fmus/models/environment.py UnilateralContact):
 *   f_e1 = k_e x1 (1 + x1/depth_scale) + d_e x1',  f_e2 = k_e x2 + d_e x2'  for x1 > 0, else f_e = 0.
 * No state; sampled like ContactEnvironment. */
#include "stateless.h"

Status modelEvaluate(ModelInstance *comp) {
    ModelData *m = M(comp);
    if (m->x1 <= 0.0) {
        m->fe1 = 0.0;
        m->fe2 = 0.0;
        return OK;
    }
    m->fe1 = m->k_e * m->x1 * (1.0 + m->x1 / m->depth_scale) + m->d_e * m->v1;
    m->fe2 = m->k_e * m->x2 + m->d_e * m->v2;
    return OK;
}
