/* model.c - model dispatch and the shared parameter-buffer helpers. */
#include "model.h"

#include <stdlib.h>
#include <string.h>

#include "../util/util.h"

Model *model_create(Clx *c, const NerfConfig *cfg, const Scene *s) {
    if (!strcmp(cfg->model, "nerf")) return nerf_model_create(c, cfg, s);
    if (!strcmp(cfg->model, "ngp")) return ngp_model_create(c, cfg, s);
    cn_err(CN_EINPUT, "config: model: unknown model '%s' (use nerf or ngp)", cfg->model);
    return NULL;
}

void model_destroy(Model *m) {
    if (!m) return;
    if (m->destroy) m->destroy(m);
    clx_free(m->c, m->params);
    clx_free(m->c, m->grads);
    clx_free(m->c, m->adam_m);
    clx_free(m->c, m->adam_v);
    free(m->tensors);
    free(m);
}

const ModelTensor *model_tensor(const Model *m, const char *name) {
    for (int i = 0; i < m->ntensors; i++)
        if (!strcmp(m->tensors[i].name, name)) return &m->tensors[i];
    return NULL;
}

void model_alloc_params(Model *m) {
    size_t bytes = m->nparams * sizeof(float);
    m->params = clx_alloc(m->c, bytes);
    m->grads = clx_alloc(m->c, bytes);
    m->adam_m = clx_alloc(m->c, bytes);
    m->adam_v = clx_alloc(m->c, bytes);
    clx_fill0(m->c, m->params, bytes);
    clx_fill0(m->c, m->grads, bytes);
    clx_fill0(m->c, m->adam_m, bytes);
    clx_fill0(m->c, m->adam_v, bytes);
}
