/* test_badinput_table.c - ONE table of the bad inputs clnerf rejects: command
 * lines, config files, scenes of every format, images that lie about their size,
 * checkpoints and weights files, render/eval/info/synth arguments. Each row gives a
 * shell set-up (run in the row's own directory $T; $S is a good KLEVR scene, $B a
 * good Blender scene, $R a good run, all made once), the command line (run through
 * th_run_cli under `timeout 60`, from an empty sentinel directory), the exit code
 * and a fragment the message must contain. No row may crash (exit >= 128), hang
 * (timeout's 124) or write outside the row's directory: the sentinel (the working
 * directory, where a default ./logs/ would appear) stays empty and $S, $B, $R stay
 * unchanged. Rows overlap tests/test_scene_badinput.c and tests/test_train.c on
 * purpose: this is the one list.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "harness.h"
#include "th_png.h"
#include "util/util.h"

#define SMALL "--netdepth 2 --netwidth 32 --netdepth_fine 2 --netwidth_fine 32 --skips [0] --multires 4 " \
              "--multires_views 2 --N_samples 16 --N_importance 16 --N_rand 128 --use_viewdirs true " \
              "--white_bkgd true --i_print 100 --i_weights 100000"
/* a training command on the good scene into the row's run dir */
#define TRAIN "train --data $S --out $T/out " SMALL " --iters 2 "
#define RESUME "train --data $S --out $T/run " SMALL " --resume --iters 6 "

static char out[1 << 17];
static char g_dir[600], g_sentinel[700];

// --- image files that lie (made in C: they need valid CRCs) -------------------------
static void liar_png(const char *T, const char *rel, uint32_t w, uint32_t h) {
    char p[1200];
    snprintf(p, sizeof p, "%s/%s", T, rel);
    if (th_png_write_liar(p, w, h) != 0) fail_msg("cannot write %s", p);
}
static void prep_klevr_huge(const char *T) { liar_png(T, "s/rgba_00000.png", 100000, 100000); }
static void prep_klevr_zero(const char *T) { liar_png(T, "s/rgba_00000.png", 0, 16); }
static void prep_blender_huge(const char *T) { liar_png(T, "b/train/r_0.png", 40000, 3); }
static void prep_blender_liar(const char *T) { liar_png(T, "b/train/r_0.png", 16, 16); } /* header ok, data short */

// --- the table -------------------------------------------------------------------------
typedef struct Row {
    const char *name;
    const char *setup;  /* sh, run in $T (NULL: none) */
    void (*prep)(const char *T);
    const char *args;   /* clnerf arguments (shell words; $T $S $B $R expand) */
    int rc;
    const char *frag;   /* must appear in the output */
} Row;

/* 299 bytes of fixed binary junk without NUL bytes */
#define JUNK "awk 'BEGIN { for (i = 1; i < 300; i++) printf \"%c\", (i * 131 + 17) % 255 + 1 }' "
#define KLEVR_COPY "cp -r $S s && "
#define BLENDER_COPY "cp -r $B b && "
#define RUN_COPY "cp -r $R run && "
#define META "s/metadata.json"
#define WJSON "run/checkpoint.json"

static const Row rows[] = {
    /* --- command line -------------------------------------------------------------- */
    {"no command", NULL, NULL, "", 2, "usage: clnerf COMMAND"},
    {"unknown command", NULL, NULL, "trian --data $S", 2, "unknown command 'trian'"},
    {"unknown option", NULL, NULL, "train --no_such_option 1", 2, "unknown option '--no_such_option'"},
    {"option without value", NULL, NULL, "train --iters", 2, "'--iters' needs a value"},
    {"positional argument", NULL, NULL, "train $S", 2, "unexpected argument"},
    {"integer is text", NULL, NULL, "train --iters abc", 2, "'iters' expects an integer"},
    {"integer overflows", NULL, NULL, "train --iters 99999999999999999999", 2, "'iters' expects an integer"},
    {"negative count", NULL, NULL, "train --N_samples -4", 2, "'N_samples' = -4 is out of range"},
    {"zero width", NULL, NULL, "train --netwidth 0", 2, "'netwidth' = 0 is out of range"},
    {"huge batch", NULL, NULL, "train --N_rand 99999999999", 2, "'N_rand' = 99999999999 is out of range"},
    {"NaN number", NULL, NULL, "train --lrate nan", 2, "'lrate' expects a finite number"},
    {"Inf number", NULL, NULL, "train --lrate inf", 2, "'lrate' expects a finite number"},
    {"number overflows", NULL, NULL, "train --lrate 1e999", 2, "'lrate' expects a finite number"},
    {"bad boolean", NULL, NULL, "train --white_bkgd maybe --data $S", 2, "unexpected argument 'maybe'"},
    {"bad list", NULL, NULL, "train --skips [1,x]", 2, "'skips' expects a list of integers"},
    {"list too long", NULL, NULL, "train --skips 1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17", 2, "more than 16 items"},
    {"skip listed twice", NULL, NULL, TRAIN "--netdepth 4 --netdepth_fine 4 --skips 1,1", 2, "lists layer 1 twice"},
    {"skip beyond depth", NULL, NULL, TRAIN "--skips [7]", 2, "'skips' item 7 is out of range"},
    {"fine net missing", NULL, NULL, TRAIN "--netdepth_fine 0", 2, "needs a fine network"},
    {"unknown model", NULL, NULL, TRAIN "--model gan", 2, "'model' = 'gan' is not one of"},
    {"expname with slash", NULL, NULL, TRAIN "--expname a/b", 2, "must be a plain name"},
    {"text too long", NULL, NULL,
     "train --datadir xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx"
     "xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx"
     "xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx"
     "xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx",
     2, "value of 'datadir' is too long"},
    {"resume without --out", NULL, NULL, "train --data $S --resume", 2, "--resume needs --out"},
    {"devices bad option", NULL, NULL, "devices --verbose-ish", 2, "unknown option"},
    /* --- config files -------------------------------------------------------------- */
    {"config missing", NULL, NULL, TRAIN "--config $T/none.txt", 2, "none.txt: cannot open"},
    {"config is a directory", "mkdir c", NULL, TRAIN "--config $T/c", 2, "is a directory"},
    {"config with NUL bytes", "printf 'N_rand = 8\\000\\001\\n' >c.txt", NULL, TRAIN "--config $T/c.txt", 2, "NUL bytes"},
    {"config line without =", "printf 'N_rand 8\\n' >c.txt", NULL, TRAIN "--config $T/c.txt", 2, "c.txt:1: expected 'key = value'"},
    {"config unknown key", "printf 'N_rand = 8\\nno_such_key = 1\\n' >c.txt", NULL, TRAIN "--config $T/c.txt", 2,
     "c.txt:2: unknown config key 'no_such_key'"},
    {"config negative", "printf 'N_importance = -4\\n' >c.txt", NULL, TRAIN "--config $T/c.txt", 2, "'N_importance' = -4 is out of range"},
    {"config NaN", "printf 'lrate = NaN\\n' >c.txt", NULL, TRAIN "--config $T/c.txt", 2, "'lrate' expects a finite number"},
    {"config binary", JUNK ">c.txt", NULL, TRAIN "--config $T/c.txt", 2, "c.txt:"},
    /* --- scene directories --------------------------------------------------------- */
    {"data missing", NULL, NULL, "train --data $T/none --out $T/out", 2, "no such directory"},
    {"data is a file", "touch f", NULL, "train --data $T/f --out $T/out", 2, "is a file, not a dataset directory"},
    {"data empty dir", "mkdir e", NULL, "train --data $T/e --out $T/out", 2, "no dataset found"},
    {"forced wrong format", NULL, NULL, TRAIN "--dataset_type blender", 2, "transforms_train.json: file not found"},
    {"klevr truncated json", KLEVR_COPY "head -c 100 $S/metadata.json >" META, NULL, "info --data $T/s", 2, "malformed JSON"},
    {"klevr json is a list", KLEVR_COPY "echo '[1, 2]' >" META, NULL, "info --data $T/s", 2, "top level is not a JSON object"},
    {"klevr NaN literal", KLEVR_COPY "sed -i 's/\"focal_length\": [0-9.e+-]*/\"focal_length\": NaN/' " META, NULL,
     "info --data $T/s", 2, "malformed JSON"},
    {"klevr width negative", KLEVR_COPY "sed -i '0,/\"width\": [0-9]*/s//\"width\": -16/' " META, NULL, "info --data $T/s", 2,
     "width/height"},
    {"klevr width huge", KLEVR_COPY "sed -i '0,/\"width\": [0-9]*/s//\"width\": 1e9/' " META, NULL, "info --data $T/s", 2,
     "is not an image size in 1..16384"},
    {"klevr num_frames 1e30", KLEVR_COPY "sed -i 's/\"num_frames\": [0-9]*/\"num_frames\": 1e30/' " META, NULL, "info --data $T/s",
     2, "metadata.num_frames"},
    {"klevr focal is text", KLEVR_COPY "sed -i 's/\"focal_length\": [0-9.e+-]*/\"focal_length\": \"35mm\"/' " META, NULL,
     "info --data $T/s", 2, "camera.focal_length: expected a number"},
    {"klevr zero quaternion", KLEVR_COPY "tr -d '\\n' <$S/metadata.json | sed 's/\"quaternions\": *\\[ *\\[[^]]*\\]/\"quaternions\": [[0, 0, 0, 0]/' >" META,
     NULL, "info --data $T/s", 2, "not a unit quaternion"},
    {"klevr negative frame id", KLEVR_COPY "tr -d '\\n' <$S/metadata.json | sed 's/\"train\": *\\[/\"train\": [-1, /' >" META, NULL,
     "info --data $T/s", 2, "frame id -1 is outside"},
    {"klevr empty box", KLEVR_COPY "tr -d '\\n' <$S/metadata.json | sed 's/\"max\": *\\[[^]]*\\]/\"max\": [-5, -5, -5]/' >" META,
     NULL, "info --data $T/s", 2, "scene_boundaries: max[0]"},
    {"klevr truncated image", KLEVR_COPY "head -c 60 $S/rgba_00000.png >s/rgba_00000.png", NULL, TRAIN "--data $T/s", 2,
     "rgba_00000.png"},
    {"klevr image 1e5 x 1e5", KLEVR_COPY "true", prep_klevr_huge, TRAIN "--data $T/s", 2, "is outside 1..16384"},
    {"klevr image 0 wide", KLEVR_COPY "true", prep_klevr_zero, TRAIN "--data $T/s", 2, "rgba_00000.png"},
    {"klevr image is a dir", KLEVR_COPY "rm s/rgba_00001.png && mkdir s/rgba_00001.png", NULL, TRAIN "--data $T/s", 2,
     "is a directory"},
    {"klevr no train split", KLEVR_COPY "tr -d '\\n' <$S/metadata.json | sed 's/\"train\": *\\[[^]]*\\]/\"train\": []/' >" META,
     NULL, TRAIN "--data $T/s", 2, "split_ids.train: the split is empty"},
    {"blender angle beyond pi", BLENDER_COPY "sed -i 's/\"camera_angle_x\": [0-9.e+-]*/\"camera_angle_x\": 4/' b/transforms_train.json",
     NULL, "info --data $T/b", 2, "is not a field of view"},
    {"blender scaled pose", BLENDER_COPY "tr -d '\\n' <$B/transforms_train.json | sed 's/\"transform_matrix\": *\\[ *\\[ *[-0-9.e]*/\"transform_matrix\": [[2.5/' >b/transforms_train.json",
     NULL, "info --data $T/b", 2, "not orthonormal"},
    {"blender pose 1e300", BLENDER_COPY "tr -d '\\n' <$B/transforms_train.json | sed 's/\"transform_matrix\": *\\[ *\\[\\([^]]*\\),[^],]*\\]/\"transform_matrix\": [[\\1, 1e300]/' >b/transforms_train.json",
     NULL, "info --data $T/b", 2, "beyond single precision"},
    {"blender matrix 2x4", BLENDER_COPY "tr -d '\\n' <$B/transforms_train.json | sed 's/\"transform_matrix\": *\\[ *\\[[^]]*\\] *, *\\[[^]]*\\] *,/\"transform_matrix\": [/' >b/transforms_train.json",
     NULL, "info --data $T/b", 2, "expected a 4x4 (or 3x4) matrix"},
    {"blender frames not list", BLENDER_COPY "echo '{\"camera_angle_x\": 0.7, \"frames\": {}}' >b/transforms_train.json", NULL,
     "info --data $T/b", 2, "frames: missing or not an array"},
    {"blender missing image", BLENDER_COPY "rm b/train/r_0.png", NULL, "info --data $T/b", 2, "r_0.png: image file not found"},
    {"blender image 40000 wide", BLENDER_COPY "true", prep_blender_huge, "info --data $T/b", 2, "is outside 1..16384"},
    {"blender image data short", BLENDER_COPY "true", prep_blender_liar, TRAIN "--data $T/b", 2, "r_0.png"},
    {"transforms w zero", "mkdir t && echo '{\"fl_x\": 5, \"w\": 0, \"h\": 4, \"frames\": [{\"file_path\": \"a.png\", "
     "\"transform_matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}' >t/transforms.json", NULL, "info --data $T/t", 2,
     "w/h: 0x4 is not an image size"},
    {"transforms no focal", "mkdir t && echo '{\"w\": 4, \"h\": 4, \"frames\": [{\"file_path\": \"a.png\", "
     "\"transform_matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}' >t/transforms.json", NULL, "info --data $T/t", 2,
     "no focal length"},
    {"transforms near > far", "mkdir t && echo '{\"fl_x\": 5, \"w\": 4, \"h\": 4, \"near\": 5, \"far\": 1, \"frames\": [{\"file_path\": "
     "\"a.png\", \"transform_matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}' >t/transforms.json", NULL,
     "info --data $T/t", 2, "is not 0 < near < far"},
    {"transforms path is /etc", "mkdir t && echo '{\"fl_x\": 5, \"frames\": [{\"file_path\": \"/etc\", "
     "\"transform_matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}' >t/transforms.json", NULL, "info --data $T/t", 2,
     "/etc.png: image file not found"},
    {"downscale not divisor", NULL, NULL, "info --data $S --downscale 3", 2, "is not divisible by 3"},
    /* --- runs, checkpoints, weights ------------------------------------------------- */
    {"run exists, no resume", RUN_COPY "true", NULL, "train --data $S --out $T/run " SMALL " --iters 6", 2,
     "already holds a checkpoint"},
    {"checkpoint truncated json", RUN_COPY "head -c 40 $R/checkpoint.json >" WJSON, NULL, RESUME, 2, "not valid JSON"},
    {"checkpoint wrong format", RUN_COPY "sed -i 's/clnerf-checkpoint/other-thing/' " WJSON, NULL, RESUME, 2,
     "not a clnerf checkpoint"},
    {"checkpoint version 99", RUN_COPY "sed -i 's/\"version\": 1/\"version\": 99/' " WJSON, NULL, RESUME, 2, "version 99"},
    {"checkpoint step negative", RUN_COPY "sed -i 's/\"step\": [0-9]*/\"step\": -3/' " WJSON, NULL, RESUME, 2, "bad step"},
    {"checkpoint name escapes", RUN_COPY "sed -i 's/\"name\": \"weights_/\"name\": \"..\\/weights_/' " WJSON, NULL, RESUME, 2,
     "bad file name"},
    {"checkpoint bytes negative", RUN_COPY "sed -i '0,/\"bytes\": [0-9]*/s//\"bytes\": -1/' " WJSON, NULL, RESUME, 2,
     "expected {name, bytes, fnv1a64}"},
    {"checkpoint bad checksum", RUN_COPY "sed -i '0,/\"fnv1a64\": \"[0-9a-f]*\"/s//\"fnv1a64\": \"zz\"/' " WJSON, NULL, RESUME, 2,
     "bad fnv1a64"},
    {"weights truncated", RUN_COPY "f=$(ls run/weights_*.safetensors | tail -1) && truncate -s 100 $f", NULL, RESUME, 2,
     "truncated or replaced file"},
    {"weights flipped byte", RUN_COPY "f=$(ls run/weights_*.safetensors | tail -1) && printf 'Z' | dd of=$f bs=1 seek=300 conv=notrunc 2>/dev/null",
     NULL, RESUME, 2, "checksum mismatch"},
    {"weights file missing", RUN_COPY "rm run/weights_*.safetensors", NULL, RESUME, 2, "cannot open"},
    {"other architecture", RUN_COPY "true", NULL, RESUME "--netwidth 48", 2, "the model expects [48"},
    {"run config broken", RUN_COPY "echo 'netwidth = wide' >>run/config.txt", NULL, RESUME, 2, "config.txt:"},
    {"init weights missing", NULL, NULL, TRAIN "--init-weights $T/none.safetensors", 2, "none.safetensors: cannot open"},
    {"init weights garbage", JUNK ">w.safetensors", NULL, TRAIN "--init-weights $T/w.safetensors", 2,
     "w.safetensors"},
    {"init weights header huge", "printf '\\377\\377\\377\\377\\377\\377\\377\\177{}' >w.safetensors", NULL,
     TRAIN "--init-weights $T/w.safetensors", 2, "exceeds the 100 MiB limit"},
    {"init weights offsets lie",
     "printf '\\100\\000\\000\\000\\000\\000\\000\\000{\"a\":{\"dtype\":\"F32\",\"shape\":[4],\"data_offsets\":[0,99999]}}      ' >w.safetensors",
     NULL, TRAIN "--init-weights $T/w.safetensors", 2, "beyond the 0 data bytes"},
    /* --- render, eval, info, synth ----------------------------------------------------- */
    {"render no run dir", NULL, NULL, "render --run $T/none", 2, "no such run directory"},
    {"render run w/o checkpoint", "mkdir r", NULL, "render --run $T/r", 2, "no checkpoint.json"},
    {"render rays missing", NULL, NULL, "render --run $R --rays $T/none.json --json $T/o.json", 2, "none.json"},
    {"render rays far < near", "echo '{\"rays_o\": [[0,0,0]], \"rays_d\": [[0,0,1]], \"near\": 2, \"far\": 1}' >r.json", NULL,
     "render --run $R --rays $T/r.json --json $T/o.json", 2, "far > near"},
    {"render rays wrong type", "echo '{\"rays_o\": 5, \"rays_d\": [[0,0,1]]}' >r.json", NULL,
     "render --run $R --rays $T/r.json --json $T/o.json", 2, "rays_o and rays_d must be arrays"},
    {"eval pred missing", NULL, NULL, "eval --pred $T/none --gt $S --lpips-net none", 2, "none"},
    {"info without data", NULL, NULL, "info", 2, "--data"},
    {"synth out is a file", "touch f", NULL, "synth --out $T/f --size 8 --views 3", 2, "not a directory"},
    {"synth cameras width 1e9", KLEVR_COPY "sed -i '0,/\"width\": [0-9]*/s//\"width\": 1e9/' " META, NULL,
     "synth --out $T/o --cameras $T/" META, 2, "metadata.width"},
    {"synth size too small", NULL, NULL, "synth --out $T/o --size 2", 2, "'size' = 2 is out of range"},
};
#define NROWS (int)(sizeof rows / sizeof rows[0])

// --- running -----------------------------------------------------------------------------
/* A listing of dir (path, size, mtime of every entry), to see that nothing changed. */
static char *listing(const char *dir) {
    char cmd[1200], p[800];
    snprintf(p, sizeof p, "%s/listing.txt", g_dir);
    snprintf(cmd, sizeof cmd, "find '%s' -printf '%%P %%s %%T@\\n' | sort >'%s'", dir, p);
    if (system(cmd) != 0) fail_msg("find %s failed", dir);
    size_t n;
    char *s = cn_read_file(p, &n);
    if (!s) fail_msg("%s", cn_errmsg());
    return s;
}

static int setup(void **state) {
    (void)state;
    snprintf(g_dir, sizeof g_dir, "%s", th_tmpdir());
    char S[700], B[700], R[700], cmd[4096];
    snprintf(S, sizeof S, "%s/good_klevr", g_dir);
    snprintf(B, sizeof B, "%s/good_blender", g_dir);
    snprintf(R, sizeof R, "%s/good_run", g_dir);
    snprintf(g_sentinel, sizeof g_sentinel, "%s/sentinel", g_dir);
    setenv("S", S, 1);
    setenv("B", B, 1);
    setenv("R", R, 1);
    setenv("SENTINEL", g_sentinel, 1);
    if (cn_mkdirs(g_sentinel) != 0) return -1;
    snprintf(cmd, sizeof cmd, "synth --out %s --format klevr --size 16 --views 8 --quiet", S);
    if (th_run_cli(cmd, out, sizeof out) != 0) { print_error("%s\n", out); return -1; }
    snprintf(cmd, sizeof cmd, "synth --out %s --format blender --size 16 --views 8 --quiet", B);
    if (th_run_cli(cmd, out, sizeof out) != 0) { print_error("%s\n", out); return -1; }
    snprintf(cmd, sizeof cmd, "train --data %s --out %s " SMALL " --iters 3", S, R);
    if (th_run_cli(cmd, out, sizeof out) != 0) { print_error("%s\n", out); return -1; }
    /* every row runs `timeout 60 clnerf ...` from the sentinel directory */
    const char *bin = getenv("CLNERF_BIN");
    char real[700], wrap[800];
    if (!bin) bin = "./clnerf";
    if (bin[0] == '/') snprintf(real, sizeof real, "%s", bin);
    else if (!realpath(bin, real)) return -1;
    setenv("REALBIN", real, 1);
    snprintf(wrap, sizeof wrap, "%s/clnerf-in-sentinel.sh", g_dir);
    const char *script = "#!/bin/sh\ncd \"$SENTINEL\" || exit 99\nexec timeout 60 \"$REALBIN\" \"$@\"\n";
    if (cn_write_atomic(wrap, script, strlen(script)) != 0 || chmod(wrap, 0755) != 0) return -1;
    setenv("CLNERF_BIN", wrap, 1);
    return 0;
}

static void test_table(void **state) {
    (void)state;
    char *before[3];
    const char *watched[3] = {getenv("S"), getenv("B"), getenv("R")};
    for (int k = 0; k < 3; k++) before[k] = listing(watched[k]);
    char *sent0 = listing(g_sentinel); /* the empty directory and its mtime */
    int bad = 0;
    for (int i = 0; i < NROWS; i++) {
        const Row *r = &rows[i];
        char T[800], cmd[8192];
        snprintf(T, sizeof T, "%s/row%02d", g_dir, i);
        if (cn_mkdirs(T) != 0) fail_msg("%s", cn_errmsg());
        setenv("T", T, 1);
        if (r->setup) {
            snprintf(cmd, sizeof cmd, "cd \"$T\" && { %s; }", r->setup);
            if (system(cmd) != 0) fail_msg("row %d '%s': set-up failed: %s", i, r->name, r->setup);
        }
        if (r->prep) r->prep(T);
        int rc = th_run_cli(r->args, out, sizeof out);
        const char *why = NULL;
        if (rc >= 124) why = rc == 124 ? "hung (timeout 60)" : "crashed";
        else if (rc != r->rc) why = "wrong exit code";
        else if (!strstr(out, r->frag)) why = "message lacks the fragment";
        char *sent = listing(g_sentinel);
        if (!why && strcmp(sent, sent0) != 0) why = "wrote into the working directory";
        free(sent);
        for (int k = 0; k < 3 && !why; k++) {
            char *now = listing(watched[k]);
            if (strcmp(now, before[k]) != 0) why = "changed a good scene or run outside its row";
            free(now);
        }
        if (why) {
            bad++;
            print_error("row %d '%s': %s: exit %d (want %d, '%s'):\n  $ clnerf %s\n  %.600s\n", i, r->name, why, rc, r->rc, r->frag,
                        r->args, out);
        } else if (getenv("CLNERF_TEST_VERBOSE")) {
            const char *e = strstr(out, "clnerf: error: ");
            print_message("row %2d %-26s exit %d: %.160s\n", i, r->name, rc, e ? e : out);
        }
    }
    for (int k = 0; k < 3; k++) free(before[k]);
    free(sent0);
    print_message("%d rows, %d bad\n", NROWS, bad);
    assert_int_equal(bad, 0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_table),
    };
    return cmocka_run_group_tests_name("badinput_table", tests, setup, NULL);
}
