/* test_safetensors.c - the safetensors reader and writer against files written by
 * Python's safetensors (tests/fixtures/make_safetensors_fixture.py), strict
 * validation of broken files, and the checkpoint of a run directory: round trip,
 * truncated and corrupted files, a different architecture, and a crash mid-save. */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"
#include "train/checkpoint.h"
#include "train/safetensors.h"
#include "util/util.h"

#define FIX_F32 "tests/fixtures/safetensors_f32.safetensors"
#define FIX_DT "tests/fixtures/safetensors_dtypes.safetensors"

/* The recorded error contains both needles. */
static void expect_err(const char *a, const char *b) {
    if (!strstr(cn_errmsg(), a) || (b && !strstr(cn_errmsg(), b)))
        fail_msg("error '%s' lacks '%s' / '%s'", cn_errmsg(), a, b ? b : "");
}

static void check_shape(const St *st, const char *name, int ndim, const int64_t *want) {
    const int64_t *shape;
    int nd;
    if (!st_get(st, name, &shape, &nd)) fail_msg("tensor '%s' missing", name);
    assert_int_equal(nd, ndim);
    for (int i = 0; i < ndim; i++) assert_int_equal(shape[i], want[i]);
}

// ---------------------------------------------------------------------------
// the Python fixture's tensors

static float w0[12], bvec[2] = {1.5f, -2.0f}, scalar = 3.25f, specials[4] = {0.1f, -1e-8f, 3.4e38f, 1.17549435e-38f};

static void fixture_values(void) {
    for (int i = 0; i < 12; i++) w0[i] = (float)i * 0.125f - 1.0f;
}

static void test_reads_python_f32(void **state) {
    (void)state;
    fixture_values();
    St *st = st_open(FIX_F32);
    if (!st) fail_msg("%s", cn_errmsg());
    assert_int_equal(st_count(st), 5);
    assert_string_equal(st_meta(st, "format"), "pt");
    assert_null(st_meta(st, "nothing"));
    check_shape(st, "coarse.layers.0.weight", 2, (int64_t[]){3, 4});
    check_shape(st, "b", 1, (int64_t[]){2});
    check_shape(st, "scalar", 0, NULL);
    check_shape(st, "empty", 2, (int64_t[]){0, 5});
    check_shape(st, "alpha.specials", 3, (int64_t[]){2, 2, 1});
    assert_memory_equal(st_get(st, "coarse.layers.0.weight", NULL, NULL), w0, sizeof w0);
    assert_memory_equal(st_get(st, "b", NULL, NULL), bvec, sizeof bvec);
    assert_memory_equal(st_get(st, "scalar", NULL, NULL), &scalar, 4);
    assert_memory_equal(st_get(st, "alpha.specials", NULL, NULL), specials, sizeof specials);
    assert_null(st_get(st, "missing", NULL, NULL));
    assert_string_equal(st_dtype(st, "b"), "F32");
    assert_string_equal(st_name(st, 0), "alpha.specials"); /* offset order */
    st_close(st);
}

static void test_writer_matches_python_bytes(void **state) {
    (void)state;
    fixture_values();
    StWriter *w = st_writer_new();
    /* another insertion order: the writer sorts by name as the reference does */
    assert_int_equal(st_writer_add(w, "scalar", 0, NULL, &scalar), 0);
    assert_int_equal(st_writer_add(w, "b", 1, (int64_t[]){2}, bvec), 0);
    assert_int_equal(st_writer_add(w, "empty", 2, (int64_t[]){0, 5}, NULL), 0);
    assert_int_equal(st_writer_add(w, "coarse.layers.0.weight", 2, (int64_t[]){3, 4}, w0), 0);
    assert_int_equal(st_writer_add(w, "alpha.specials", 3, (int64_t[]){2, 2, 1}, specials), 0);
    assert_int_equal(st_writer_meta(w, "format", "pt"), 0);
    size_t n, nref;
    unsigned char *mine = st_serialize(w, &n);
    char *ref = cn_read_file(FIX_F32, &nref);
    assert_non_null(ref);
    assert_int_equal(n, nref);
    for (size_t i = 0; i < n; i++)
        if (mine[i] != (unsigned char)ref[i]) fail_msg("byte %zu differs: 0x%02x vs python 0x%02x", i, mine[i], (unsigned char)ref[i]);
    /* st_write streams the same bytes */
    char path[2048];
    snprintf(path, sizeof path, "%s/w.safetensors", th_tmpdir());
    assert_int_equal(st_write(path, w), 0);
    size_t nf;
    char *file = cn_read_file(path, &nf);
    assert_int_equal(nf, n);
    assert_memory_equal(file, mine, n);
    free(file);
    free(ref);
    free(mine);
    /* writer errors */
    assert_int_equal(st_writer_add(w, "b", 1, (int64_t[]){2}, bvec), CN_EINPUT);
    expect_err("'b'", "twice");
    assert_int_equal(st_writer_add(w, "neg", 1, (int64_t[]){-1}, bvec), CN_EINPUT);
    assert_int_equal(st_writer_add(w, "__metadata__", 0, NULL, &scalar), CN_EINPUT);
    st_writer_free(w);
}

static void test_reads_other_dtypes(void **state) {
    (void)state;
    St *st = st_open(FIX_DT);
    if (!st) fail_msg("%s", cn_errmsg());
    const float h[9] = {1, -2, 0.5f, 65504, ldexpf(1, -24), ldexpf(1, -14), 3 * ldexpf(1, -24), -0.0f, INFINITY};
    const float bf[5] = {1, -3.5f, ldexpf(1, 100), ldexpf(1, -130), 0};
    const float d[4] = {0.1f, -0.25f, 0.0f, 1e30f};
    assert_string_equal(st_dtype(st, "h"), "F16");
    assert_string_equal(st_dtype(st, "bf"), "BF16");
    assert_string_equal(st_dtype(st, "d"), "F64");
    assert_memory_equal(st_get(st, "h", NULL, NULL), h, sizeof h); /* also the sign of -0 */
    assert_memory_equal(st_get(st, "bf", NULL, NULL), bf, sizeof bf);
    assert_memory_equal(st_get(st, "d", NULL, NULL), d, sizeof d);
    check_shape(st, "d", 2, (int64_t[]){2, 2});
    st_close(st);
}

static void test_round_trip(void **state) {
    (void)state;
    enum { N = 1000 };
    static float a[N], b[7];
    th_fill_uniform(a, N, 1, -3, 3);
    th_fill_uniform(b, 7, 2, -1e6f, 1e6f);
    StWriter *w = st_writer_new();
    assert_int_equal(st_writer_add(w, "net.w", 2, (int64_t[]){N / 10, 10}, a), 0);
    assert_int_equal(st_writer_add(w, "ünïcode \"quoted\"\n", 1, (int64_t[]){7}, b), 0);
    st_writer_meta(w, "step", "123");
    st_writer_meta(w, "note", "tab\there \x01");
    char path[2048];
    snprintf(path, sizeof path, "%s/rt.safetensors", th_tmpdir());
    assert_int_equal(st_write(path, w), 0);
    st_writer_free(w);
    St *st = st_open(path);
    if (!st) fail_msg("%s", cn_errmsg());
    assert_memory_equal(st_get(st, "net.w", NULL, NULL), a, sizeof a);
    assert_memory_equal(st_get(st, "ünïcode \"quoted\"\n", NULL, NULL), b, sizeof b);
    assert_string_equal(st_meta(st, "step"), "123");
    assert_string_equal(st_meta(st, "note"), "tab\there \x01");
    st_close(st);
    /* an empty file set: just the header */
    w = st_writer_new();
    size_t n;
    unsigned char *bytes = st_serialize(w, &n);
    assert_int_equal(n, 16);
    assert_memory_equal(bytes + 8, "{}      ", 8);
    st = st_open_mem(bytes, n, "empty");
    assert_non_null(st);
    assert_int_equal(st_count(st), 0);
    st_close(st);
    free(bytes);
    st_writer_free(w);
}

/* A file from a header text and `data` zero bytes. */
static unsigned char *mk(const char *header, size_t data, size_t *len) {
    size_t h = strlen(header);
    unsigned char *b = cn_calloc(8 + h + data + 1, 1);
    for (int i = 0; i < 8; i++) b[i] = (unsigned char)((uint64_t)h >> (8 * i));
    memcpy(b + 8, header, h);
    *len = 8 + h + data;
    return b;
}

static void expect_bad(const char *header, size_t data, const char *a, const char *b) {
    size_t len;
    unsigned char *buf = mk(header, data, &len);
    cn_errclear();
    St *st = st_open_mem(buf, len, "bad.safetensors");
    free(buf);
    if (st) fail_msg("accepted: %s", header);
    expect_err("bad.safetensors", a);
    if (b) expect_err(a, b);
}

static void test_rejects_broken_files(void **state) {
    (void)state;
    /* sanity: the helper makes a good file */
    size_t len;
    unsigned char *ok = mk("{\"a\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8]}}", 8, &len);
    St *st = st_open_mem(ok, len, "ok");
    if (!st) fail_msg("%s", cn_errmsg());
    st_close(st);
    /* truncated: below 8 bytes; header length beyond the file; data cut short */
    assert_null(st_open_mem(ok, 5, "bad.safetensors"));
    expect_err("bad.safetensors", "truncated");
    assert_null(st_open_mem(ok, 20, "bad.safetensors"));
    expect_err("bad.safetensors", "exceeds the file size");
    assert_null(st_open_mem(ok, len - 1, "bad.safetensors"));
    expect_err("bad.safetensors", "'a'");
    expect_err("truncated", NULL);
    unsigned char huge[16] = {0, 0, 0, 0, 0, 0, 0, 0x10, '{', '}', ' ', ' ', ' ', ' ', ' ', ' '};
    assert_null(st_open_mem(huge, 16, "bad.safetensors"));
    expect_err("bad.safetensors", "100 MiB");
    free(ok);
    /* malformed JSON and entries */
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8]}", 8, "JSON", NULL);
    expect_bad("[1, 2, 3, 4, 5, 6]      ", 0, "'{'", NULL);
    expect_bad("{\"a\":5}", 0, "'a'", "not an object");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[1]}}", 4, "'a'", "data_offsets");
    expect_bad("{\"a\":{\"dtype\":\"I64\",\"shape\":[1],\"data_offsets\":[0,8]}}", 8, "'a'", "not supported");
    expect_bad("{\"a\":{\"shape\":[1],\"data_offsets\":[0,4]}}", 4, "'a'", "dtype");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,4]},\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,4]}}", 4,
               "duplicate", NULL);
    expect_bad("{\"__metadata__\":{\"k\":1}}", 0, "__metadata__", "'k'");
    /* shapes */
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[-1],\"data_offsets\":[0,4]}}", 4, "'a'", "shape[0]");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[2.5],\"data_offsets\":[0,4]}}", 4, "'a'", "shape[0]");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[4294967296,4294967296,16],\"data_offsets\":[0,4]}}", 4, "'a'", "2^64");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[1,1,1,1,1,1,1,1,1],\"data_offsets\":[0,4]}}", 4, "'a'", "dimensions");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[3],\"data_offsets\":[0,8]}}", 8, "'a'", "needs");
    /* offsets */
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[8,0]}}", 8, "'a'", "bad data_offsets");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[-8,0]}}", 8, "'a'", "bad data_offsets");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[4],\"data_offsets\":[0,16]}}", 8, "'a'", "beyond");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8]},\"b\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[4,12]}}",
               12, "'b'", "overlaps");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[4,8]}}", 8, "'a'", "unused bytes");
    expect_bad("{\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,4]}}", 12, "end at data byte 4", NULL);
    /* a missing file */
    assert_null(st_open("/nonexistent/x.safetensors"));
    expect_err("/nonexistent/x.safetensors", NULL);
}

// ---------------------------------------------------------------------------
// checkpoints

enum { NT = 3 };
static float p1[6], p2[4], p3[1], m1[6], m2[4], m3[1], v1[6], v2[4], v3[1];

static void model_tensors(CkptTensor *t, float *const *data, float *const *m, float *const *v) {
    const char *names[NT] = {"coarse.pts_linears.0.weight", "coarse.pts_linears.0.bias", "fine.alpha_linear.bias"};
    int64_t shapes[NT][2] = {{2, 3}, {4, 0}, {1, 0}};
    int nd[NT] = {2, 1, 1};
    for (int i = 0; i < NT; i++) {
        memset(&t[i], 0, sizeof t[i]);
        t[i].name = names[i];
        t[i].ndim = nd[i];
        t[i].shape[0] = shapes[i][0];
        t[i].shape[1] = shapes[i][1];
        t[i].data = data[i];
        t[i].exp_avg = m ? m[i] : NULL;
        t[i].exp_avg_sq = v ? v[i] : NULL;
    }
}

static void fill_model(uint32_t seed) {
    float *all[9] = {p1, p2, p3, m1, m2, m3, v1, v2, v3};
    size_t n[9] = {6, 4, 1, 6, 4, 1, 6, 4, 1};
    for (int i = 0; i < 9; i++) th_fill_uniform(all[i], n[i], seed * 16 + (uint32_t)i, -1, 1);
}

static const char *run_dir(const char *name) {
    static char d[1024];
    snprintf(d, sizeof d, "%s/%s", th_tmpdir(), name);
    return d;
}

static CkptState state_at(long step) {
    CkptState s;
    memset(&s, 0, sizeof s);
    s.step = step;
    snprintf(s.model, sizeof s.model, "nerf");
    s.seed = 7;
    s.rng[0] = 0xfedcba9876543210ull;
    s.rng[3] = (uint64_t)step;
    s.seconds = 12.5 * (double)step;
    s.loss = 0.0123;
    s.psnr = NAN;
    return s;
}

static int save(const char *dir, long step, const NerfConfig *cfg) {
    CkptTensor t[NT];
    model_tensors(t, (float *[]){p1, p2, p3}, (float *[]){m1, m2, m3}, (float *[]){v1, v2, v3});
    CkptState s = state_at(step);
    return ckpt_save(dir, &s, cfg, t, NT);
}

/* Loads into fresh buffers and compares with the current p/m/v. */
static int load_and_compare(const char *dir, CkptState *s) {
    static float q1[6], q2[4], q3[1], a1[6], a2[4], a3[1], b1[6], b2[4], b3[1];
    CkptTensor t[NT];
    model_tensors(t, (float *[]){q1, q2, q3}, (float *[]){a1, a2, a3}, (float *[]){b1, b2, b3});
    int rc = ckpt_load(dir, s, t, NT);
    if (rc) return rc;
    assert_memory_equal(q1, p1, sizeof p1);
    assert_memory_equal(q2, p2, sizeof p2);
    assert_memory_equal(q3, p3, sizeof p3);
    assert_memory_equal(a1, m1, sizeof m1);
    assert_memory_equal(b2, v2, sizeof v2);
    assert_memory_equal(b3, v3, sizeof v3);
    return 0;
}

static void test_checkpoint_round_trip(void **state) {
    (void)state;
    const char *dir = run_dir("rt");
    NerfConfig cfg;
    nerf_config_defaults(&cfg);
    snprintf(cfg.expname, sizeof cfg.expname, "rt");
    cfg.netwidth = 128;
    fill_model(1);
    assert_false(ckpt_exists(dir));
    if (save(dir, 1000, &cfg) != 0) fail_msg("%s", cn_errmsg());
    assert_true(ckpt_exists(dir));
    CkptState s;
    if (load_and_compare(dir, &s) != 0) fail_msg("%s", cn_errmsg());
    CkptState want = state_at(1000);
    assert_int_equal(s.step, 1000);
    assert_string_equal(s.model, "nerf");
    assert_int_equal(s.seed, 7);
    assert_true(s.rng[0] == want.rng[0] && s.rng[1] == 0 && s.rng[3] == 1000);
    assert_true(s.seconds == want.seconds && s.loss == want.loss);
    assert_true(isnan(s.psnr));
    /* the weights alone (render/eval) */
    static float q1[6], q2[4], q3[1];
    CkptTensor t[NT];
    model_tensors(t, (float *[]){q1, q2, q3}, NULL, NULL);
    assert_int_equal(ckpt_load(dir, &s, t, NT), 0);
    assert_memory_equal(q2, p2, sizeof p2);
    /* config.txt and the config object in checkpoint.json */
    NerfConfig back;
    assert_int_equal(ckpt_read_config(dir, &back), 0);
    assert_int_equal(back.netwidth, 128);
    assert_string_equal(back.expname, "rt");
    char path[2048];
    snprintf(path, sizeof path, "%s/%s", dir, CKPT_JSON);
    json_t *j = json_load_file(path, 0, NULL);
    assert_non_null(j);
    assert_int_equal(json_integer_value(json_object_get(json_object_get(j, "config"), "netwidth")), 128);
    assert_true(json_is_true(json_object_get(json_object_get(j, "config"), "perturb")) == 0);
    assert_string_equal(json_string_value(json_object_get(json_object_get(json_object_get(j, "files"), "weights"), "name")),
                        "weights_00001000.safetensors");
    json_decref(j);
    /* the weights file is a plain safetensors file with the model's names */
    snprintf(path, sizeof path, "%s/weights_00001000.safetensors", dir);
    St *st = st_open(path);
    assert_non_null(st);
    assert_int_equal(st_count(st), NT);
    assert_memory_equal(st_get(st, "coarse.pts_linears.0.weight", NULL, NULL), p1, sizeof p1);
    st_close(st);
    snprintf(path, sizeof path, "%s/optimizer_00001000.safetensors", dir);
    st = st_open(path);
    assert_non_null(st);
    assert_memory_equal(st_get(st, "fine.alpha_linear.bias.exp_avg_sq", NULL, NULL), v3, sizeof v3);
    st_close(st);
}

static void test_checkpoint_keeps_previous(void **state) {
    (void)state;
    const char *dir = run_dir("keep");
    char path[2048];
    for (long step = 100; step <= 300; step += 100) {
        fill_model((uint32_t)step);
        if (save(dir, step, NULL) != 0) fail_msg("%s", cn_errmsg());
    }
    snprintf(path, sizeof path, "%s/weights_00000100.safetensors", dir);
    assert_false(cn_file_exists(path));
    snprintf(path, sizeof path, "%s/optimizer_00000100.safetensors", dir);
    assert_false(cn_file_exists(path));
    snprintf(path, sizeof path, "%s/weights_00000200.safetensors", dir);
    assert_true(cn_file_exists(path));
    snprintf(path, sizeof path, "%s/weights_00000300.safetensors", dir);
    assert_true(cn_file_exists(path));
    /* the same step again (a final save right after a periodic one) */
    if (save(dir, 300, NULL) != 0) fail_msg("%s", cn_errmsg());
    CkptState s;
    if (load_and_compare(dir, &s) != 0) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.step, 300);
    if (save(dir, 300, NULL) != 0) fail_msg("%s", cn_errmsg());
    if (load_and_compare(dir, &s) != 0) fail_msg("%s", cn_errmsg());
    snprintf(path, sizeof path, "%s/weights_00000200.safetensors", dir);
    assert_false(cn_file_exists(path));
}

static void test_checkpoint_detects_damage(void **state) {
    (void)state;
    const char *dir = run_dir("damage");
    char path[2048];
    fill_model(3);
    assert_int_equal(save(dir, 50, NULL), 0);
    snprintf(path, sizeof path, "%s/weights_00000050.safetensors", dir);
    size_t len;
    char *orig = cn_read_file(path, &len);
    assert_non_null(orig);
    CkptState s;
    /* truncated */
    assert_int_equal(cn_write_atomic(path, orig, len - 3), 0);
    assert_int_equal(load_and_compare(dir, &s), CN_EINPUT);
    expect_err("weights_00000050.safetensors", "truncated");
    /* one flipped byte in the data: same size, checksum differs */
    orig[len - 2] ^= 0x10;
    assert_int_equal(cn_write_atomic(path, orig, len), 0);
    assert_int_equal(load_and_compare(dir, &s), CN_EINPUT);
    expect_err("weights_00000050.safetensors", "checksum");
    orig[len - 2] ^= 0x10;
    assert_int_equal(cn_write_atomic(path, orig, len), 0);
    assert_int_equal(load_and_compare(dir, &s), 0);
    free(orig);
    /* the optimizer file missing */
    snprintf(path, sizeof path, "%s/optimizer_00000050.safetensors", dir);
    unlink(path);
    assert_int_equal(load_and_compare(dir, &s), CN_EINPUT);
    expect_err("optimizer_00000050.safetensors", NULL);
    /* checkpoint.json broken or absent */
    snprintf(path, sizeof path, "%s/%s", dir, CKPT_JSON);
    assert_int_equal(cn_write_atomic(path, "{\"format\": 1", 12), 0);
    assert_int_equal(load_and_compare(dir, &s), CN_EINPUT);
    expect_err(CKPT_JSON, "JSON");
    unlink(path);
    assert_int_equal(load_and_compare(dir, &s), CN_EINPUT);
    expect_err("no checkpoint", NULL);
}

static void test_checkpoint_wrong_architecture(void **state) {
    (void)state;
    const char *dir = run_dir("arch");
    fill_model(4);
    assert_int_equal(save(dir, 10, NULL), 0);
    static float big[12], q2[4], q3[1];
    CkptTensor t[NT];
    model_tensors(t, (float *[]){big, q2, q3}, NULL, NULL);
    t[0].shape[1] = 6; /* [2, 6] where the checkpoint has [2, 3] */
    CkptState s;
    assert_int_equal(ckpt_load(dir, &s, t, NT), CN_EINPUT);
    expect_err("'coarse.pts_linears.0.weight'", "[2, 3]");
    expect_err("[2, 6]", NULL);
    model_tensors(t, (float *[]){big, q2, q3}, NULL, NULL);
    t[2].name = "fine.other";
    assert_int_equal(ckpt_load(dir, &s, t, NT), CN_EINPUT);
    expect_err("'fine.other'", "missing");
    model_tensors(t, (float *[]){big, q2, q3}, NULL, NULL);
    assert_int_equal(ckpt_load(dir, &s, t, NT - 1), CN_EINPUT);
    expect_err("3 tensors", "has 2");
    /* Adam state for some tensors only */
    model_tensors(t, (float *[]){big, q2, q3}, (float *[]){m1, NULL, NULL}, (float *[]){v1, NULL, NULL});
    assert_int_equal(ckpt_load(dir, &s, t, NT), CN_EINPUT);
    expect_err("all or none", NULL);
}

static void test_checkpoint_survives_crash(void **state) {
    (void)state;
    const char *dir = run_dir("crash");
    char path[2048];
    fill_model(5);
    assert_int_equal(save(dir, 1000, NULL), 0);
    /* a crash while saving step 2000: a half-written tmp file and a complete but
     * unreferenced newer weights file (checkpoint.json was not replaced yet) */
    snprintf(path, sizeof path, "%s/optimizer_00002000.safetensors.tmp.99999", dir);
    assert_int_equal(cn_write_atomic(path, "\x40\x00\x00\x00\x00\x00\x00\x00{\"a\":", 13), 0);
    snprintf(path, sizeof path, "%s/weights_00002000.safetensors", dir);
    StWriter *w = st_writer_new();
    st_writer_add(w, "coarse.pts_linears.0.weight", 1, (int64_t[]){1}, p3);
    assert_int_equal(st_write(path, w), 0);
    st_writer_free(w);
    CkptState s;
    if (load_and_compare(dir, &s) != 0) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.step, 1000);
    /* the next save succeeds and sweeps the leftovers */
    assert_int_equal(save(dir, 3000, NULL), 0);
    assert_false(cn_file_exists(path));
    snprintf(path, sizeof path, "%s/optimizer_00002000.safetensors.tmp.99999", dir);
    assert_false(cn_file_exists(path));
    if (load_and_compare(dir, &s) != 0) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.step, 3000);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reads_python_f32),
        cmocka_unit_test(test_writer_matches_python_bytes),
        cmocka_unit_test(test_reads_other_dtypes),
        cmocka_unit_test(test_round_trip),
        cmocka_unit_test(test_rejects_broken_files),
        cmocka_unit_test(test_checkpoint_round_trip),
        cmocka_unit_test(test_checkpoint_keeps_previous),
        cmocka_unit_test(test_checkpoint_detects_damage),
        cmocka_unit_test(test_checkpoint_wrong_architecture),
        cmocka_unit_test(test_checkpoint_survives_crash),
    };
    return cmocka_run_group_tests_name("safetensors", tests, NULL, NULL);
}
