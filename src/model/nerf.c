/* nerf.c - the vanilla NeRF model. */
#include "../util/util.h"
#include "model.h"

Model *nerf_model_create(Clx *c, const NerfConfig *cfg, const Scene *s) {
    (void)c; (void)cfg; (void)s;
    cn_err(CN_ERUNTIME, "config: model: the vanilla model is not built yet in this version");
    return NULL;
}
