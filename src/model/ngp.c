/* ngp.c - the fast mode (hash grid + occupancy grid + tiny MLPs). */
#include "../util/util.h"
#include "model.h"

Model *ngp_model_create(Clx *c, const NerfConfig *cfg, const Scene *s) {
    (void)c; (void)cfg; (void)s;
    cn_err(CN_ERUNTIME, "config: model: the ngp fast mode is not built yet in this version");
    return NULL;
}
