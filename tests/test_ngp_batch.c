/* test_ngp_batch.c - the fast mode's learning-per-step settings (issue 15), end to end on
 * `clnerf synth --format blender` (RGBA images, transparent background):
 *  - target_sample_batch_size: each step's rays adapt so that about that many samples are
 *    trained (instant-ngp's batch sizing); the next step's count is in checkpoint.json
 *    (rays_per_step, a multiple of 256) and grows from N_rand when rays need few samples;
 *  - random_bkgd: every training ray gets its own random background (the run says so);
 *    its default, auto, turns it on for the fast mode on this RGBA scene and off for the
 *    vanilla model and for a scene without alpha (KLEVR); config.txt holds the resolved
 *    value, --resume keeps it, and a run from before the key resumes without it;
 *  - both together: 6 + 6 resumed steps equal 12 uninterrupted ones (weights and optimiser),
 *    so the adapted ray count and the random colours follow the checkpoint exactly;
 *  - bad values are exit-2 errors naming the key.
 * TH_NO_OCLGRIND (runs the binary in subprocesses; the kernels are checked in
 * test_ngp_render: random_bg, composite_train with a background per ray). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

#include "harness.h"
#include "util/util.h"

static char out[1 << 16];
static char scene[700];

#define run(...) th_run_clif(out, sizeof out, __VA_ARGS__)
#define sh th_sh
#define NGP "--model ngp --use_viewdirs True --white_bkgd True --lrate 1e-2 --adam_beta2 0.99 --adam_eps 1e-15 --i_print 1000"
/* buf (a char array) = the test directory / name */
#define TMP(buf, name) snprintf(buf, sizeof buf, "%s/%s", th_tmpdir(), name)
#define VANILLA "--N_rand 64 --netdepth 2 --netwidth 16 --skips 0 --N_samples 8 --i_print 1000"
/* test_pixel_offset's runs: a quarter of the default sample budget (the same margin) */
#define SMALL "--N_rand 512 --target_sample_batch_size 65536"
#define ADAPT "--N_rand 512 --target_sample_batch_size 131072 --random_bkgd True"

static int setup(void **state) {
    (void)state;
    snprintf(scene, sizeof scene, "%s/blender", th_tmpdir());
    return run("synth --out %s --format blender --size 32 --views 24 --supersample 1 --quiet", scene) ? -1 : 0;
}

/* checkpoint.json's rays_per_step (-1: absent) */
static long rays_per_step(const char *runp) {
    char p[800];
    snprintf(p, sizeof p, "%s/checkpoint.json", runp);
    json_error_t e;
    json_t *j = json_load_file(p, 0, &e);
    if (!j) fail_msg("%s: %s", p, e.text);
    json_t *v = json_object_get(j, "rays_per_step");
    long r = v ? (long)json_integer_value(v) : -1;
    json_decref(j);
    return r;
}

static void test_rays_adapt(void **state) {
    (void)state;
    char r1[800], r0[800];
    snprintf(r1, sizeof r1, "%s/adapt", th_tmpdir());
    snprintf(r0, sizeof r0, "%s/fixed", th_tmpdir());
    assert_int_equal(run("train --data %s --out %s " NGP " " ADAPT " --iters 30", scene, r1), 0);
    assert_non_null(strstr(out, "random_bkgd: every training ray"));
    long r = rays_per_step(r1);
    print_message("rays per step after 30 steps: %ld (N_rand 512, target 131072 samples)\n", r);
    /* fewer than 256 samples a ray (the box's diagonal is 1024 steps; rays stop once opaque): more rays */
    assert_true(r > 512 && r % 256 == 0 && r <= (1 << 18));
    /* without the key the count stays N_rand and is not written; random_bkgd False: nothing said */
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 3 --random_bkgd False", scene, r0), 0);
    assert_int_equal(rays_per_step(r0), -1);
    assert_null(strstr(out, "random_bkgd"));
}

#define RB_ON "random_bkgd: every training ray is composited onto its own random background colour"

/* random_bkgd: off by default (the weights equal False's, config.txt says False); auto
 * turns it on for the fast mode on the RGBA Blender scene (and it changes the training: the
 * weights differ from False's), written resolved, kept by --resume (3 + 3 resumed steps
 * equal 6 straight ones); auto is off for the vanilla model on the same scene and for the
 * fast mode on a KLEVR scene (no alpha); a run whose config.txt predates the key resumes
 * without random backgrounds, as such runs trained. */
static void test_random_bkgd_auto(void **state) {
    (void)state;
    char a[800], b[800], f0[800], d0[800], old[800], v[800], k[800], kd[800];
    TMP(a, "auto_a");
    TMP(b, "auto_b");
    TMP(f0, "auto_false");
    TMP(d0, "auto_default");
    TMP(old, "auto_old");
    TMP(v, "auto_vanilla");
    TMP(k, "auto_klevr");
    TMP(kd, "klevr");
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 6 --random_bkgd auto", scene, a), 0);
    assert_non_null(strstr(out, RB_ON " (auto: the images have alpha)"));
    assert_string_equal(th_run_config(a, "random_bkgd"), "True");
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 6 --random_bkgd False", scene, f0), 0);
    assert_null(strstr(out, "random_bkgd"));
    assert_string_equal(th_run_config(f0, "random_bkgd"), "False");
    assert_false(th_same_checkpoint(a, f0, 6));
    /* the default is False */
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 6", scene, d0), 0);
    assert_null(strstr(out, "random_bkgd"));
    assert_string_equal(th_run_config(d0, "random_bkgd"), "False");
    assert_true(th_same_checkpoint(d0, f0, 6));
    /* resumed: read back as True from config.txt (no longer auto), the same as straight */
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 3 --random_bkgd auto", scene, b), 0);
    assert_string_equal(th_run_config(b, "random_bkgd"), "True");
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 6 --resume", scene, b), 0);
    assert_non_null(strstr(out, RB_ON "\n"));
    assert_string_equal(th_run_config(b, "random_bkgd"), "True");
    assert_true(th_same_checkpoint(a, b, 6));
    /* a run from before the key: config.txt without it resumes with random_bkgd False */
    assert_int_equal(sh("cp -r '%s' '%s' && sed -i '/^random_bkgd = /d' '%s/config.txt'", b, old, old), 0);
    assert_string_equal(th_run_config(old, "random_bkgd"), "");
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 7 --resume", scene, old), 0);
    assert_null(strstr(out, "random_bkgd"));
    assert_string_equal(th_run_config(old, "random_bkgd"), "False");
    /* the vanilla model on the same RGBA scene: off (True would be an error, test_bad_keys) */
    assert_int_equal(run("train --data %s --out %s " VANILLA " --iters 1 --random_bkgd auto", scene, v), 0);
    assert_null(strstr(out, "random_bkgd"));
    assert_string_equal(th_run_config(v, "random_bkgd"), "False");
    /* the fast mode on a scene without alpha (KLEVR): off; True there only says it does nothing */
    assert_int_equal(run("synth --out %s --format klevr --size 32 --views 24 --supersample 1 --quiet", kd), 0);
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 1 --random_bkgd auto", kd, k), 0);
    assert_null(strstr(out, "random_bkgd"));
    assert_string_equal(th_run_config(k, "random_bkgd"), "False");
    TMP(k, "auto_klevr_true");
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 512 --iters 1 --random_bkgd True", kd, k), 0);
    assert_non_null(strstr(out, "random_bkgd: the training images have no alpha"));
    assert_string_equal(th_run_config(k, "random_bkgd"), "True");
}

/* pixel_offset = auto, the default: pixel centres (+0.5) for the fast mode, as instant-ngp
 * and nerfacc trace them and as Blender (and the synth) renders, written resolved to
 * config.txt and scene.json; on the Blender synth scene (32 px: half a pixel is a lot)
 * 60 steps score more than with nerf-pytorch's corner rays (seen: 16.41 against
 * 16.09 dB; on lego_400 the gap is about 2 dB after 2k steps, README). The vanilla
 * model keeps the dataset's convention (Blender: corners as nerf-pytorch; KLEVR:
 * centres), and a run from before the key resumes with the convention it trained with,
 * whatever the model. */
static void test_pixel_offset(void **state) {
    (void)state;
    char c[800], k[800], v[800], vk[800], old[800], kd[800], aa[800];
    /* antialiased, as Blender renders (the shared scene is one sample a pixel) */
    TMP(aa, "blender_aa");
    assert_int_equal(run("synth --out %s --format blender --size 32 --views 24 --quiet", aa), 0);
    TMP(c, "po_auto");
    TMP(k, "po_false");
    TMP(v, "po_vanilla");
    TMP(vk, "po_vanilla_klevr");
    TMP(old, "po_old");
    TMP(kd, "po_klevr");
    assert_int_equal(run("train --data %s --out %s " NGP " " SMALL " --iters 60", aa, c), 0);
    assert_string_equal(th_run_config(c, "pixel_offset"), "True");
    assert_int_equal(sh("grep -q '\"pixel_offset\": 1' '%s/scene.json'", c), 0);
    assert_int_equal(run("train --data %s --out %s " NGP " " SMALL " --iters 60 --pixel_offset False", aa, k), 0);
    assert_string_equal(th_run_config(k, "pixel_offset"), "False");
    assert_int_equal(sh("grep -q '\"pixel_offset\": 0' '%s/scene.json'", k), 0);
    assert_false(th_same_checkpoint(c, k, 60));
    assert_int_equal(run("eval --run %s --lpips-net none", c), 0);
    assert_int_equal(run("eval --run %s --lpips-net none", k), 0);
    double pc = th_eval_psnr(c), pk = th_eval_psnr(k);
    print_message("Blender synth, 60 fast-mode steps: test PSNR %.2f dB through pixel centres, %.2f dB through corners\n",
                  pc, pk);
    assert_true(pc > pk + 0.1);
    /* the vanilla model: the dataset's convention */
    assert_int_equal(run("train --data %s --out %s " VANILLA " --iters 1", scene, v), 0);
    assert_string_equal(th_run_config(v, "pixel_offset"), "False");
    assert_int_equal(run("synth --out %s --format klevr --size 16 --views 8 --supersample 1 --quiet", kd), 0);
    assert_int_equal(run("train --data %s --out %s " VANILLA " --iters 1", kd, vk), 0);
    assert_string_equal(th_run_config(vk, "pixel_offset"), "True");
    /* a fast-mode run from before the key (config.txt without it, scene.json with the
     * loader's corners): resumed, it keeps the corners */
    assert_int_equal(sh("cp -r '%s' '%s' && sed -i '/^pixel_offset = /d' '%s/config.txt'", k, old, old), 0);
    assert_string_equal(th_run_config(old, "pixel_offset"), "");
    assert_int_equal(run("train --data %s --out %s " NGP " " SMALL " --iters 61 --resume", aa, old), 0);
    assert_string_equal(th_run_config(old, "pixel_offset"), "False");
}

/* 6 + 6 resumed steps equal 12 straight ones with both settings on; a target below N_rand's
 * samples makes the count change (fewer rays fit) */
#define ADAPT_LOW "--N_rand 512 --target_sample_batch_size 49152 --random_bkgd True"
static void test_resume_is_exact(void **state) {
    (void)state;
    char r1[800], r2[800];
    snprintf(r1, sizeof r1, "%s/straight", th_tmpdir());
    snprintf(r2, sizeof r2, "%s/resumed", th_tmpdir());
    assert_int_equal(run("train --data %s --out %s " NGP " " ADAPT_LOW " --iters 12", scene, r1), 0);
    assert_int_equal(run("train --data %s --out %s " NGP " " ADAPT_LOW " --iters 6", scene, r2), 0);
    long mid = rays_per_step(r2);
    assert_int_equal(run("train --data %s --out %s " NGP " " ADAPT_LOW " --iters 12 --resume", scene, r2), 0);
    print_message("rays per step at step 6: %ld, at 12: %ld\n", mid, rays_per_step(r2));
    assert_true(mid > 0 && mid != 512);
    assert_int_equal(rays_per_step(r1), rays_per_step(r2));
    assert_true(th_same_checkpoint(r1, r2, 12));
}

static void test_bad_keys(void **state) {
    (void)state;
    char o[800];
    snprintf(o, sizeof o, "%s/bad", th_tmpdir());
    assert_int_equal(run("train --data %s --out %s --iters 1 --target_sample_batch_size 4096", scene, o), 2);
    assert_non_null(strstr(out, "target_sample_batch_size"));
    assert_int_equal(run("train --data %s --out %s --model ngp --iters 1 --target_sample_batch_size -5", scene, o), 2);
    assert_non_null(strstr(out, "target_sample_batch_size"));
    char cf[800];
    snprintf(cf, sizeof cf, "%s/bad_bkgd.txt", th_tmpdir());
    FILE *f = fopen(cf, "w");
    assert_non_null(f);
    fprintf(f, "model = ngp\nrandom_bkgd = maybe\n");
    fclose(f);
    assert_int_equal(run("train --config %s --data %s --out %s --iters 1", cf, scene, o), 2);
    assert_non_null(strstr(out, "random_bkgd"));
    assert_int_equal(run("train --data %s --out %s --iters 1 --random_bkgd True", scene, o), 2);
    assert_non_null(strstr(out, "random_bkgd"));
    assert_int_equal(sh("test ! -e '%s'", o), 0); /* nothing written */
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rays_adapt),
        cmocka_unit_test(test_resume_is_exact),
        cmocka_unit_test(test_random_bkgd_auto),
        cmocka_unit_test(test_pixel_offset),
        cmocka_unit_test(test_bad_keys),
    };
    return cmocka_run_group_tests_name("ngp_batch", tests, setup, NULL);
}
