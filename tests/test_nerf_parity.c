/* test_nerf_parity.c - the vanilla model against a PyTorch reference written from
 * nerf-reference.md (tests/fixtures/make_nerf_parity.py, float64): the same seeded
 * weights (nerf-pytorch tensor names) and fixed rays, perturb 0, noise 0. Rendered
 * rgb, depth, opacity, disparity (fine and coarse), the loss and every gradient of
 * one step must match to 1e-4 relative; for gradients the absolute part of the
 * tolerance is 1e-4 x the largest gradient of the model (a normalised error: the
 * smallest gradients, sums of many cancelling float32 terms, are not relative-exact).
 * Where every weight of a ray is 0, PyTorch's disp is NaN (max(1e-10, 0/0)); clnerf
 * gives 1/1e-10 = 1e10, which the test expects there. */
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/model.h"
#include "train/config.h"
#include "train/safetensors.h"
#include "util/util.h"

static float *json_floats(json_t *a, int width, int *n) {
    *n = (int)json_array_size(a);
    float *x = malloc((size_t)*n * width * sizeof(float));
    for (int i = 0; i < *n; i++) {
        json_t *e = json_array_get(a, i);
        if (width == 1) x[i] = (float)json_number_value(e);
        else for (int k = 0; k < width; k++) x[i * width + k] = (float)json_number_value(json_array_get(e, k));
    }
    return x;
}

static double maxabs(const float *x, size_t n) {
    double m = 0;
    for (size_t i = 0; i < n; i++) m = fmax(m, fabs(x[i]));
    return m;
}

static void run_case(const char *name) {
    Clx *c = th_cl();
    char dir[256], path[512];
    snprintf(dir, sizeof dir, "tests/fixtures/nerf_parity/%s", name);
    NerfConfig cfg;
    nerf_config_defaults(&cfg);
    OptGroup g;
    nerf_config_group(&cfg, &g);
    snprintf(path, sizeof path, "%s/config.txt", dir);
    if (opt_parse_file(&g, 1, path) != 0) fail_msg("%s", cn_errmsg());
    snprintf(path, sizeof path, "%s/rays.json", dir);
    json_error_t je;
    json_t *root = json_load_file(path, 0, &je);
    assert_non_null(root);
    int n, k;
    float *o = json_floats(json_object_get(root, "rays_o"), 3, &n);
    float *d = json_floats(json_object_get(root, "rays_d"), 3, &k);
    float *nr = json_floats(json_object_get(root, "near"), 1, &k);
    float *fr = json_floats(json_object_get(root, "far"), 1, &k);
    float *tg = json_floats(json_object_get(root, "target"), 3, &k);
    json_decref(root);
    cfg.N_rand = n;
    Model *m = model_create(c, &cfg, NULL);
    if (!m) fail_msg("%s", cn_errmsg());
    snprintf(path, sizeof path, "%s/weights.safetensors", dir);
    if (model_load_weights(m, path) != 0) fail_msg("%s", cn_errmsg());
    float *vd = malloc((size_t)n * 3 * sizeof(float));
    for (int i = 0; i < n; i++) {
        float l = sqrtf(d[3 * i] * d[3 * i] + d[3 * i + 1] * d[3 * i + 1] + d[3 * i + 2] * d[3 * i + 2]);
        for (int j = 0; j < 3; j++) vd[3 * i + j] = d[3 * i + j] / l;
    }
    size_t f = sizeof(float);
    RayBatch b = {n, clx_alloc_copy(c, o, n * 3 * f), clx_alloc_copy(c, d, n * 3 * f), clx_alloc_copy(c, vd, n * 3 * f),
                  clx_alloc_copy(c, nr, n * f), clx_alloc_copy(c, fr, n * f), clx_alloc_copy(c, tg, n * 3 * f), NULL};
    RenderOut out;
    const char *names[] = {"rgb", "depth", "acc", "disp", "rgb0", "depth0", "acc0", "disp0"};
    cl_mem *bufs[] = {&out.rgb, &out.depth, &out.acc, &out.disp, &out.rgb0, &out.depth0, &out.acc0, &out.disp0};
    int widths[] = {3, 1, 1, 1, 3, 1, 1, 1};
    for (int i = 0; i < 8; i++) *bufs[i] = clx_alloc(c, (size_t)n * widths[i] * f);
    m->render(m, &b, &out);
    snprintf(path, sizeof path, "%s/expected.safetensors", dir);
    St *st = st_open(path);
    if (!st) fail_msg("%s", cn_errmsg());
    int ok = 1;
    float *h = malloc((size_t)n * 3 * f);
    for (int i = 0; i < 8; i++) {
        clx_read(c, *bufs[i], h, (size_t)n * widths[i] * f);
        const float *e0 = st_get(st, names[i], NULL, NULL);
        assert_non_null(e0);
        float *e = malloc((size_t)n * widths[i] * f);
        for (int j = 0; j < n * widths[i]; j++) e[j] = isnan(e0[j]) ? 1e10f : e0[j];
        char what[64];
        snprintf(what, sizeof what, "%s %s", name, names[i]);
        ok &= th_allclose(what, h, e, (size_t)n * widths[i], 1e-5, 1e-4);
        free(e);
        clx_free(c, *bufs[i]);
    }
    /* one training step's loss and gradients (no update) */
    m->skip_update = 1;
    StepStats s;
    if (m->train_step(m, &b, 1, 0.0, &s) != 0) fail_msg("%s", cn_errmsg());
    const float *eloss = st_get(st, "loss", NULL, NULL);
    ok &= th_allclose("loss", &s.loss, eloss, 1, 0, 1e-4);
    float *gr = model_download(m, m->grads);
    double gmax = 0;
    for (int t = 0; t < m->ntensors; t++) {
        char gname[160];
        snprintf(gname, sizeof gname, "grad.%s", m->tensors[t].name);
        const float *e = st_get(st, gname, NULL, NULL);
        if (e) gmax = fmax(gmax, maxabs(e, m->tensors[t].n));
    }
    for (int t = 0; t < m->ntensors; t++) {
        const ModelTensor *T = &m->tensors[t];
        char gname[160];
        snprintf(gname, sizeof gname, "grad.%s", T->name);
        const int64_t *shape;
        int nd;
        const float *e = st_get(st, gname, &shape, &nd);
        if (!e) fail_msg("fixture lacks %s", gname);
        ok &= th_allclose(gname, gr + T->off, e, T->n, 1e-4 * gmax, 1e-4);
    }
    free(gr);
    assert_true(ok);
    st_close(st);
    free(h); free(o); free(d); free(nr); free(fr); free(tg); free(vd);
    clx_free(c, b.o); clx_free(c, b.d); clx_free(c, b.vd); clx_free(c, b.near); clx_free(c, b.far); clx_free(c, b.target);
    model_destroy(m);
}

static void test_parity_viewdirs(void **state) { (void)state; run_case("viewdirs"); }
static void test_parity_noviewdirs(void **state) { (void)state; run_case("noviewdirs"); }

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_parity_viewdirs),
        cmocka_unit_test(test_parity_noviewdirs),
    };
    return cmocka_run_group_tests_name("nerf_parity", tests, NULL, NULL);
}
