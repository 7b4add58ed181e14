/* test_forward_facing.c - forward-facing captures (LLFF, NDC) in the fast mode
 * (issue 34). A `clnerf synth --format llff --scene unbounded` rig (20 views of 96x72: the
 * objects inside a textured background sphere; centres spread over
 * a patch, each looking a little aside):
 *  - test_ndc_box_holds_rays: every pixel ray of every camera, moved to NDC by the
 *    training's own kernels (rays_generate: rays.cl + ndc.cl), stays inside the scene box
 *    (the fast mode's hash and occupancy grids) in x and y from the scene's near bound
 *    (NDC z = 1 - 2/near) to infinity (z = 1), and the box is no more than 5 % wider than
 *    those rays need. nerf-pytorch's NDC cube [-1, 1]^2 is the reference camera's frustum
 *    only: on this rig about a fifth of the rays leave it before the far bound, and the
 *    fast mode rendered those image corners black (the old box fails here: the fraction
 *    outside [-1, 1]^2 is printed).
 *  - test_corners_learned: `clnerf train --config configs/llff_ngp.txt` (with a smaller
 *    sample budget) for 60 steps, then every 4th training view rendered: the mean
 *    absolute error of the views' four corner blocks (12 x 9 px) must be below 0.085 and
 *    that of their centre block below 0.145. Measured: the shipped config (world rays,
 *    contracted) 0.060 and 0.114; the old one (NDC rays in the NDC cube) 0.111 and 0.177.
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

#define FF_STEPS "60"
#define FF_CORNER_MAX 0.085
#define FF_CENTRE_MAX 0.145

static char g_out[1 << 16];
static char g_syn[1024];

static int setup(void **state) {
    (void)state;
    snprintf(g_syn, sizeof g_syn, "%s/ff_synth", th_tmpdir());
    if (th_run_clif(g_out, sizeof g_out, "synth --out %s --format llff --scene unbounded --size 96 --views 20 --quiet", g_syn)) {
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

/* The mean absolute error of a block (bw x bh at x0, y0) of a render against its ground truth. */
static double block_mae(const Image *a, const Image *b, int x0, int y0, int bw, int bh) {
    double e = 0;
    for (int y = y0; y < y0 + bh; y++)
        for (int x = x0; x < x0 + bw; x++)
            for (int k = 0; k < 3; k++)
                e += fabs(a->px[((size_t)y * a->w + x) * a->c + k] - b->px[((size_t)y * b->w + x) * b->c + k]);
    return e / (3.0 * bw * bh);
}

static void test_corners_learned(void **state) {
    (void)state;
    char run[1200];
    snprintf(run, sizeof run, "%s/ff_run", th_tmpdir());
    /* configs/llff_ngp.txt as shipped, with a smaller sample budget for a short test */
    int rc = th_run_clif(g_out, sizeof g_out,
                         "train --config configs/llff_ngp.txt --data %s --factor 1 --out %s --iters " FF_STEPS
                         " --N_rand 1024 --target_sample_batch_size 32768 --i_print 1000",
                         g_syn, run);
    if (rc) fail_msg("train exited %d: %.2000s", rc, g_out);
    rc = th_run_clif(g_out, sizeof g_out, "render --run %s --split train --every 4", run);
    if (rc) fail_msg("render exited %d: %.2000s", rc, g_out);
    double corner = 0, centre = 0;
    int views = 0;
    for (int i = 1; i < 20; i++) {
        if (i % 8 == 0) continue;
        char pr[1400], pg[1400];
        snprintf(pr, sizeof pr, "%s/render_train/img_%04d.png", run, i);
        snprintf(pg, sizeof pg, "%s/images/img_%04d.png", g_syn, i);
        if (!cn_file_exists(pr)) continue;
        Image a, b;
        if (img_read(pr, &a) || img_read(pg, &b)) fail_msg("%s: %s", pr, cn_errmsg());
        assert_true(a.w == b.w && a.h == b.h && a.c >= 3 && b.c >= 3);
        int bw = a.w / 8, bh = a.h / 8;
        double c4 = block_mae(&a, &b, 0, 0, bw, bh) + block_mae(&a, &b, a.w - bw, 0, bw, bh) +
                    block_mae(&a, &b, 0, a.h - bh, bw, bh) + block_mae(&a, &b, a.w - bw, a.h - bh, bw, bh);
        double ce = block_mae(&a, &b, (a.w - bw) / 2, (a.h - bh) / 2, bw, bh);
        print_message("%s: corner blocks' mean absolute error %.4f, centre block's %.4f\n", pr, c4 / 4, ce);
        corner += c4 / 4;
        centre += ce;
        views++;
        img_free(&a);
        img_free(&b);
    }
    assert_true(views >= 3);
    corner /= views;
    centre /= views;
    print_message("%d training views after " FF_STEPS " steps: corners %.4f, centre %.4f (mean absolute error)\n", views,
                  corner, centre);
    assert_true(corner < FF_CORNER_MAX);
    assert_true(centre < FF_CENTRE_MAX);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ndc_box_holds_rays),
        cmocka_unit_test(test_corners_learned),
    };
    return cmocka_run_group_tests_name("forward_facing", tests, setup, NULL);
}
