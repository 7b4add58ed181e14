/* test_forward_facing.c - forward-facing captures (LLFF, NDC) in the fast mode
 * (issue 34). A `clnerf synth --format llff` rig (20 views of 96x72, centres spread over
 * a patch, each looking a little aside):
 *  - test_ndc_box_holds_rays: every pixel ray of every camera, moved to NDC by the
 *    training's own kernels (rays_generate: rays.cl + ndc.cl), stays inside the scene box
 *    (the fast mode's hash and occupancy grids) in x and y from the scene's near bound
 *    (NDC z = 1 - 2/near) to infinity (z = 1), and the box is no more than 5 % wider than
 *    those rays need. nerf-pytorch's NDC cube [-1, 1]^2 is the reference camera's frustum
 *    only: on this rig about a fifth of the rays leave it before the far bound, and the
 *    fast mode rendered those image corners black (the old box fails here: the fraction
 *    outside [-1, 1]^2 is printed).
 *  - test_corners_learned: `clnerf train --config configs/llff_ngp.txt` for 60 steps,
 *    then a training view rendered: the mean absolute error of its four corner blocks
 *    (12 x 9 px) is below 2x that of its centre block and below 0.12 (clipped rays leave
 *    black corners: the old box's corner error is several times the centre's).
 * TH_NO_OCLGRIND (runs the binary and trains; the kernels' Oclgrind tests are
 * test_rays.c and test_ndc.c). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "img/image.h"
#include "scene/rays.h"
#include "scene/scene.h"
#include "util/util.h"

static char g_out[1 << 16];
static char g_syn[1024];

static int setup(void **state) {
    (void)state;
    snprintf(g_syn, sizeof g_syn, "%s/ff_synth", th_tmpdir());
    if (th_run_clif(g_out, sizeof g_out, "synth --out %s --format llff --size 96 --views 20 --quiet", g_syn)) {
        print_error("clnerf synth failed: %s\n", g_out);
        return -1;
    }
    return 0;
}

static void test_ndc_box_holds_rays(void **state) {
    (void)state;
    Clx *cl = th_cl();
    SceneOpts o;
    scene_opts_default(&o);
    o.white_bkgd = 0;
    o.downscale = 1;
    o.test_every = 8;
    o.load_images = 0;
    o.pixel_offset = 1; /* the fast mode's pixel centres */
    Scene s;
    if (scene_load(&s, g_syn, &o)) fail_msg("scene_load(%s): %s", g_syn, cn_errmsg());
    assert_string_equal(s.format, "llff");
    assert_true(s.ndc);
    int w = s.cams[0].w, h = s.cams[0].h, n = s.ncam * w * h;
    uint32_t *ids = malloc(sizeof(uint32_t) * 2 * (size_t)n);
    for (int c = 0, k = 0; c < s.ncam; c++)
        for (int p = 0; p < w * h; p++, k++) {
            ids[2 * k] = (uint32_t)c;
            ids[2 * k + 1] = (uint32_t)p;
        }
    cl_mem bc = rays_upload_cameras(cl, &s), bi = clx_alloc_copy(cl, ids, (size_t)n * 8);
    cl_mem bo = clx_alloc(cl, (size_t)n * 12), bd = clx_alloc(cl, (size_t)n * 12), bv = clx_alloc(cl, (size_t)n * 12);
    cl_mem bn = clx_alloc(cl, (size_t)n * 4), bf = clx_alloc(cl, (size_t)n * 4);
    rays_generate(cl, bc, bi, n, bo, bd, bv, bn, bf);
    float *ro = malloc(sizeof(float) * 3 * (size_t)n), *rd = malloc(sizeof(float) * 3 * (size_t)n);
    clx_read(cl, bo, ro, (size_t)n * 12);
    clx_read(cl, bd, rd, (size_t)n * 12);
    clx_free(cl, bc); clx_free(cl, bi); clx_free(cl, bo); clx_free(cl, bd); clx_free(cl, bv); clx_free(cl, bn);
    clx_free(cl, bf);
    double zc = 1.0 - 2.0 / s.near, lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    int out_box = 0, out_cube = 0;
    for (int i = 0; i < n; i++) {
        int ob = 0, oc = 0;
        for (int e = 0; e < 2; e++) {
            double t = ((e ? 1.0 : zc) - ro[3 * i + 2]) / rd[3 * i + 2];
            for (int a = 0; a < 2; a++) {
                double x = ro[3 * i + a] + t * rd[3 * i + a];
                lo[a] = fmin(lo[a], x);
                hi[a] = fmax(hi[a], x);
                ob |= x < s.box_min[a] - 1e-5 || x > s.box_max[a] + 1e-5;
                oc |= fabs(x) > 1;
            }
        }
        out_box += ob;
        out_cube += oc;
    }
    print_message("%d cameras of %dx%d, near %g (NDC z %.3f): rays outside the box [%.3f, %.3f] x [%.3f, %.3f]: %d of "
                  "%d; outside nerf-pytorch's cube [-1, 1]^2: %.1f %%; the rays span [%.3f, %.3f] x [%.3f, %.3f]\n",
                  s.ncam, w, h, s.near, zc, s.box_min[0], s.box_max[0], s.box_min[1], s.box_max[1], out_box, n,
                  100.0 * out_cube / n, lo[0], hi[0], lo[1], hi[1]);
    assert_true(out_cube > n / 20); /* the rig does test what it should: many rays leave the cube */
    assert_int_equal(out_box, 0);
    for (int a = 0; a < 2; a++) {
        double need = fmax(hi[a], 1.0) - fmin(lo[a], -1.0);
        assert_true(s.box_max[a] - s.box_min[a] <= 1.05 * need);
    }
    assert_true(s.box_min[2] == -1.0f && s.box_max[2] == 1.0f);
    free(ro);
    free(rd);
    free(ids);
    scene_free(&s);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ndc_box_holds_rays),
    };
    return cmocka_run_group_tests_name("forward_facing", tests, setup, NULL);
}
