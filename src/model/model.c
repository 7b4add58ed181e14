/* model.c - model dispatch and the shared parameter-buffer helpers. */
#include "model.h"

#include <stdlib.h>
#include <string.h>

#include <math.h>

#include "../train/safetensors.h"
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
    clx_fill0(m->c, m->params, bytes);
}

void model_train_bufs(Model *m) {
    if (m->grads) return;
    size_t bytes = m->nparams * sizeof(float);
    m->grads = clx_alloc(m->c, bytes);
    m->adam_m = clx_alloc(m->c, bytes);
    m->adam_v = clx_alloc(m->c, bytes);
    clx_fill0(m->c, m->grads, bytes);
    clx_fill0(m->c, m->adam_m, bytes);
    clx_fill0(m->c, m->adam_v, bytes);
}

// ----------------------------------------------------------------------------
// weights I/O

float *model_download(Model *m, cl_mem which) {
    float *h = cn_malloc(m->nparams * sizeof(float));
    clx_read(m->c, which, h, m->nparams * sizeof(float));
    return h;
}

static void shape_str(char *buf, size_t n, int ndim, const int *s32, const int64_t *s64) {
    size_t k = (size_t)snprintf(buf, n, "(");
    for (int i = 0; i < ndim && k < n; i++)
        k += (size_t)snprintf(buf + k, n - k, i ? ", %lld" : "%lld", s32 ? (long long)s32[i] : (long long)s64[i]);
    if (k < n) snprintf(buf + k, n - k, ")");
}

int model_upload_from(Model *m, const St *st, const char *file, const char *suffix, cl_mem which) {
    float *h = model_download(m, which);
    int rc = 0;
    for (int t = 0; t < m->ntensors && !rc; t++) {
        const ModelTensor *T = &m->tensors[t];
        char name[160];
        snprintf(name, sizeof name, "%s%s", T->name, suffix);
        const int64_t *shape;
        int ndim;
        const float *data = st_get(st, name, &shape, &ndim);
        if (!data) {
            if (!strncmp(T->name, "state.", 6)) continue;
            rc = cn_err(CN_EINPUT, "%s: tensor '%s' is missing (a checkpoint of another model or architecture?)", file, name);
            break;
        }
        int same = ndim == T->ndim;
        for (int i = 0; same && i < ndim; i++) same = shape[i] == T->shape[i];
        if (!same) {
            char a[64], b[64];
            shape_str(a, sizeof a, ndim, NULL, shape);
            shape_str(b, sizeof b, T->ndim, T->shape, NULL);
            rc = cn_err(CN_EINPUT, "%s: tensor '%s' has shape %s but this model's is %s (another architecture: check netdepth, netwidth, multires, skips, use_viewdirs)",
                        file, name, a, b);
            break;
        }
        for (size_t i = 0; i < T->n; i++) {
            if (!isfinite(data[i])) {
                rc = cn_err(CN_EINPUT, "%s: tensor '%s' holds a non-finite value at element %zu", file, name, i);
                break;
            }
        }
        memcpy(h + T->off, data, T->n * sizeof(float));
    }
    if (!rc) clx_write(m->c, which, h, m->nparams * sizeof(float));
    free(h);
    return rc;
}

int model_load_weights(Model *m, const char *path) {
    St *st = st_open(path);
    if (!st) return CN_EINPUT;
    int rc = model_upload_from(m, st, path, "", m->params);
    st_close(st);
    return rc;
}
