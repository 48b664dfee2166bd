/* ContactEnvironment: the paper's plasticine f_e = K_e x + D_e x', K_e = k_e I, D_e = d_e I (Sec. II-A).
 * Twin of fmus/slaves/escmrac_contact_environment.py (fmus/models/environment.py LinearContact):
 * no state; doStep(t_k, h) computes f_e(x_k, v_k) from the inputs set before it and holds it. */
#include "stateless.h"

Status modelEvaluate(ModelInstance *comp) {
    ModelData *m = M(comp);
    m->fe1 = m->k_e * m->x1 + m->d_e * m->v1;
    m->fe2 = m->k_e * m->x2 + m->d_e * m->v2;
    return OK;
}
