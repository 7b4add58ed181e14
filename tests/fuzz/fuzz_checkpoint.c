/* fuzz_checkpoint.c - libFuzzer target: ckpt_load on a run directory that holds a
 * valid checkpoint of a two-tensor model (weights + Adam state), with
 *   input[0] even: input[1..] as checkpoint.json (the files it may name are there);
 *   input[0] odd:  input[1..] as the weights file, with a checkpoint.json whose
 *                  size and checksum match it (so the bytes reach the safetensors
 *                  reader and the name/shape checks).
 * A load must fail with CN_EINPUT and a message, or succeed with the expected shapes. */
#include <inttypes.h>

#include "fuzz_common.h"
#include "train/checkpoint.h"

static char fz_ckpt_dir[1024];
static float fz_ckpt_buf[3][16];
static const char *fz_ckpt_names[2] = {"net.weight", "net.bias"};
static char fz_ckpt_opt[256]; /* the valid optimizer file's checkpoint.json entry */

static void fz_ckpt_tensors(CkptTensor t[2], int adam) {
    memset(t, 0, 2 * sizeof *t);
    for (int i = 0; i < 2; i++) {
        t[i].name = fz_ckpt_names[i];
        t[i].ndim = i == 0 ? 2 : 1;
        t[i].shape[0] = i == 0 ? 3 : 3;
        t[i].shape[1] = 2;
        int off = i == 0 ? 0 : 6;
        t[i].data = fz_ckpt_buf[0] + off;
        t[i].exp_avg = adam ? fz_ckpt_buf[1] + off : NULL;
        t[i].exp_avg_sq = adam ? fz_ckpt_buf[2] + off : NULL;
    }
}

static void fz_ckpt_setup(void) {
    fz_subdir("run", fz_ckpt_dir, sizeof fz_ckpt_dir);
    for (int k = 0; k < 3; k++)
        for (int i = 0; i < 16; i++) fz_ckpt_buf[k][i] = (float)(k + 1) * 0.25f * (float)(i - 4);
    CkptTensor t[2];
    fz_ckpt_tensors(t, 1);
    CkptState s;
    memset(&s, 0, sizeof s);
    s.step = 7;
    snprintf(s.model, sizeof s.model, "nerf");
    s.seed = 3;
    s.rng[0] = 7;
    s.seconds = 1.5;
    s.loss = 0.125;
    s.psnr = 9.0;
    if (ckpt_save(fz_ckpt_dir, &s, NULL, t, 2) != 0) {
        fprintf(stderr, "fuzz: cannot set up the checkpoint: %s\n", cn_errmsg());
        abort();
    }
    /* a copy of the valid checkpoint.json (tests/fuzz/make_seeds.sh takes it as a seed) */
    char p[1100];
    size_t len;
    char *js = cn_read_file(cn_path_join(p, sizeof p, fz_ckpt_dir, CKPT_JSON), &len);
    if (!js) abort();
    fz_write_in(fz_ckpt_dir, "checkpoint.json.orig", js, len);
    free(js);
    char *opt = cn_read_file(cn_path_join(p, sizeof p, fz_ckpt_dir, "optimizer_00000007.safetensors"), &len);
    if (!opt) abort();
    snprintf(fz_ckpt_opt, sizeof fz_ckpt_opt,
             "\"optimizer\": {\"name\": \"optimizer_00000007.safetensors\", \"bytes\": %zu, \"fnv1a64\": \"%016" PRIx64 "\"}",
             len, ckpt_fnv1a64(opt, len));
    free(opt);
}

static int fuzz_checkpoint(const uint8_t *d, size_t n) {
    if (!fz_ckpt_dir[0]) fz_ckpt_setup();
    if (n == 0) return 0;
    if (d[0] % 2 == 0) {
        fz_write_in(fz_ckpt_dir, CKPT_JSON, d + 1, n - 1);
    } else {
        fz_write_in(fz_ckpt_dir, "weights_fuzz.safetensors", d + 1, n - 1);
        char js[1024];
        int k = snprintf(js, sizeof js,
                         "{\"format\": \"clnerf-checkpoint\", \"version\": 1, \"step\": 7, \"model\": \"nerf\", "
                         "\"seed\": 3, \"rng\": [\"0000000000000007\", \"0000000000000000\", \"0000000000000000\", "
                         "\"0000000000000000\"], \"seconds\": 1.5, \"loss\": null, \"psnr\": null, \"tensors\": 2, "
                         "\"files\": {\"weights\": {\"name\": \"weights_fuzz.safetensors\", \"bytes\": %zu, "
                         "\"fnv1a64\": \"%016" PRIx64 "\"}, %s}}\n",
                         n - 1, ckpt_fnv1a64(d + 1, n - 1), fz_ckpt_opt);
        fz_write_in(fz_ckpt_dir, CKPT_JSON, js, (size_t)k);
    }
    for (int adam = 1; adam >= 0; adam--) {
        CkptTensor t[2];
        fz_ckpt_tensors(t, adam);
        CkptState s;
        int rc = ckpt_load(fz_ckpt_dir, &s, t, 2);
        fz_note("checkpoint", rc);
        if (rc != 0 && (rc != CN_EINPUT || !cn_errmsg()[0])) {
            fprintf(stderr, "fuzz: ckpt_load returned %d with message '%s'\n", rc, cn_errmsg());
            abort();
        }
        if (rc == 0 && (s.step < 0 || !memchr(s.model, 0, sizeof s.model))) abort();
        cn_errclear();
    }
    return 0;
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_checkpoint(d, n); }
#endif
