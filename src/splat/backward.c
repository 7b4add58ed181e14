/* backward.c - see backward.h; the kernels are kernels/splat_bwd.cl. */
#include "backward.h"

#include <string.h>
#include <time.h>

#include "../util/util.h"

#define PLANES_BASE 14
#define OFF_B 512 /* kernels/splat_bwd.cl */

static void bwd_need(SplatBackward *b, SplatBuf *s, size_t bytes) { splat_buf_need(b->c, s, bytes, &b->bytes); }

/* process CPU seconds (the host thread and the runtime's worker threads) */
static double cpu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int splat_backward_init(SplatBackward *b, Clx *c) {
    memset(b, 0, sizeof *b);
    b->c = c;
    if (!clx_program_try(c, "splat_bwd.cl", "")) return CN_ERUNTIME;
    b->k_blend_bwd = clx_kernel(c, "splat_bwd.cl", "splat_blend_bwd", "");
    b->k_blend_bwd_scalar = clx_kernel(c, "splat_bwd.cl", "splat_blend_bwd_scalar", "");
    b->scalar = c->is_oclgrind;
    b->k_project_bwd = clx_kernel(c, "splat_bwd.cl", "splat_project_bwd", "");
    b->k_off_blocks = clx_kernel(c, "splat_bwd.cl", "splat_bwd_off_blocks", "");
    b->k_off_top = clx_kernel(c, "splat_bwd.cl", "splat_bwd_off_top", "");
    b->k_off = clx_kernel(c, "splat_bwd.cl", "splat_bwd_off", "");
    b->k_slots = clx_kernel(c, "splat_bwd.cl", "splat_bwd_slots", "");
    return 0;
}

void splat_backward_free(SplatBackward *b) {
    SplatBuf *all[] = {&b->eg, &b->off, &b->obsum, &b->slot};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) {
        if (all[i]->m) clx_free(b->c, all[i]->m);
        all[i]->m = NULL;
        all[i]->cap = 0;
    }
    b->bytes = 0;
}

size_t splat_backward_grad_floats(const SplatRaster *r) {
    return (size_t)(PLANES_BASE + 3 * SPLAT_REST_PER_CHANNEL(r->sh_degree)) * (size_t)r->ld;
}

int splat_backward(SplatRaster *r, SplatBackward *b, const SplatCamera *cam, const float bg[3], cl_mem dL_drgb,
                   cl_mem dL_dalpha, cl_mem grads, cl_mem g2d, cl_mem vis) {
    if (!r->out_T.m || !r->ranges.m)
        return cn_err(CN_ERUNTIME, "splat backward: no forward frame (splat_render first)");
    if (cam->w != r->w || cam->h != r->h)
        return cn_err(CN_EINPUT, "splat backward: camera %dx%d, the forward frame was %dx%d", cam->w, cam->h, r->w,
                      r->h);
    Clx *c = b->c;
    double t0 = cn_now(), u0 = b->profile ? cpu_now() : 0;
    cl_int W = r->w, H = r->h, tx = r->tiles_x, nt = r->tiles_x * r->tiles_y, has_a = dL_dalpha != NULL;
    bwd_need(b, &b->eg, ((size_t)(r->nkeys > 0 ? r->nkeys : 1)) * SPLAT_BWD_EG * sizeof(float));
    if (!r->vals[r->sorted].m) splat_raster_reserve_keys(r, 1);
    cl_float4 bgv = {{bg[0], bg[1], bg[2], 0.0f}};
    cl_mem da = has_a ? dL_dalpha : dL_drgb;
    cl_kernel k = b->scalar ? b->k_blend_bwd_scalar : b->k_blend_bwd;
    CLX_ARG(k, 0, W); CLX_ARG(k, 1, H); CLX_ARG(k, 2, tx); CLX_ARG(k, 3, nt); CLX_ARG(k, 4, r->ranges.m);
    CLX_ARG(k, 5, r->vals[r->sorted].m); CLX_ARG(k, 6, r->g_xy.m); CLX_ARG(k, 7, r->g_conic.m);
    CLX_ARG(k, 8, r->g_rgb.m); CLX_ARG(k, 9, r->g_box.m); CLX_ARG(k, 10, r->out_T.m); CLX_ARG(k, 11, r->out_last.m);
    CLX_ARG(k, 12, bgv); CLX_ARG(k, 13, dL_drgb); CLX_ARG(k, 14, da); CLX_ARG(k, 15, has_a); CLX_ARG(k, 16, b->eg.m);
    clx_run1(c, k, (size_t)nt, 1);
    if (b->profile) {
        clx_finish(c);
        double t1 = cn_now();
        double u1 = cpu_now();
        b->t_blend = t1 - t0;
        b->cpu_blend = u1 - u0;
        t0 = t1;
        u0 = u1;
    }
    /* the camera as splat_project packs it */
    cl_float16 cm;
    cl_float4 cp, lim;
    splat_camera_pack(cam, &cm, &cp, &lim);
    cl_int4 dims = {{cam->w, cam->h, r->tiles_x, r->tiles_y}};
    cl_int n = r->n, ld = r->ld, K = SPLAT_REST_PER_CHANNEL(r->sh_degree), deg = r->deg;
    /* each Gaussian's entries: offsets (a scan of the tiles touched), then the slots */
    cl_int nb = (r->n + OFF_B - 1) / OFF_B;
    cl_uint nk = (cl_uint)r->nkeys;
    bwd_need(b, &b->off, (size_t)r->ld * 4);
    bwd_need(b, &b->obsum, ((size_t)nb + 1) * 4);
    bwd_need(b, &b->slot, ((size_t)nk + 1) * 4);
    if (r->n > 0) {
        k = b->k_off_blocks;
        CLX_ARG(k, 0, n); CLX_ARG(k, 1, r->tiles.m); CLX_ARG(k, 2, b->obsum.m);
        clx_run1(c, k, (size_t)nb, 1);
        k = b->k_off_top;
        CLX_ARG(k, 0, nb); CLX_ARG(k, 1, b->obsum.m);
        clx_run1(c, k, 1, 1);
        k = b->k_off;
        CLX_ARG(k, 0, n); CLX_ARG(k, 1, r->tiles.m); CLX_ARG(k, 2, b->obsum.m); CLX_ARG(k, 3, b->off.m);
        clx_run1(c, k, (size_t)nb, 1);
    }
    if (nk > 0) {
        k = b->k_slots;
        CLX_ARG(k, 0, nk); CLX_ARG(k, 1, r->keys[r->sorted].m); CLX_ARG(k, 2, r->vals[r->sorted].m);
        CLX_ARG(k, 3, r->g_xy.m); CLX_ARG(k, 4, r->radii.m); CLX_ARG(k, 5, dims); CLX_ARG(k, 6, b->off.m);
        CLX_ARG(k, 7, b->slot.m);
        clx_run1(c, k, nk, 64);
    }
    k = b->k_project_bwd;
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, ld); CLX_ARG(k, 2, K); CLX_ARG(k, 3, deg); CLX_ARG(k, 4, r->params.m);
    CLX_ARG(k, 5, cm); CLX_ARG(k, 6, cp); CLX_ARG(k, 7, lim); CLX_ARG(k, 8, dims); CLX_ARG(k, 9, r->g_xy.m);
    CLX_ARG(k, 10, r->radii.m); CLX_ARG(k, 11, r->tiles.m); CLX_ARG(k, 12, r->clamped.m);
    CLX_ARG(k, 13, b->off.m); CLX_ARG(k, 14, b->slot.m); CLX_ARG(k, 15, b->eg.m); CLX_ARG(k, 16, grads);
    CLX_ARG(k, 17, g2d); CLX_ARG(k, 18, vis);
    if (r->n > 0) clx_run1(c, k, (size_t)r->n, c->is_cpu ? 8 : 64);
    if (b->profile) {
        clx_finish(c);
        b->t_project = cn_now() - t0;
        b->cpu_project = cpu_now() - u0;
    }
    return 0;
}
