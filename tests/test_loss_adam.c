/* test_loss_adam.c - kernels/loss.cl (op_mse) and kernels/adam.cl (op_adam)
 * against the plain-C references, Adam's first step worked by hand, the host
 * helpers lr_schedule and psnr_from_mse, PyTorch's values (tests/fixtures/ops_torch.txt),
 * and bit-for-bit reruns. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ops.h"
#include "ref/ops_ref.h"
#include "util/util.h"

// ----------------------------------------------------------------------------
// mse

/* The loss: partial sums in float (tree per work-group) vs a double sum: rtol 1e-5.
 * The gradient is one float multiply on both sides: exact. */
static void check_mse(int R, float scale) {
    Clx *c = th_cl();
    size_t n = (size_t)R * 3;
    float *pred = malloc(n * 4), *tgt = malloc(n * 4), *got = malloc(n * 4), *ref = malloc(n * 4);
    th_fill_uniform(pred, n, 91, 0, 1);
    th_fill_uniform(tgt, n, 92, 0, 1);
    cl_mem bp = clx_alloc_copy(c, pred, n * 4), bt = clx_alloc_copy(c, tgt, n * 4), bd = clx_alloc(c, n * 4);
    cl_mem part = clx_alloc(c, 256 * 4);
    float loss = op_mse(c, R, bp, bt, bd, scale, part);
    double want = ref_mse(n, pred, tgt, ref, scale);
    clx_read(c, bd, got, n * 4);
    char w[64];
    snprintf(w, sizeof w, "mse loss (R %d)", R);
    assert_true(th_allclose_d(w, &(double){loss}, &want, 1, 0, 1e-5));
    snprintf(w, sizeof w, "mse dpred (R %d)", R);
    assert_true(th_allclose(w, got, ref, n, 0, 0));
    /* no gradient: same loss, dpred untouched */
    clx_fill0(c, bd, n * 4);
    float loss2 = op_mse(c, R, bp, bt, NULL, scale, part);
    assert_true(loss2 == loss);
    clx_read(c, bd, got, n * 4);
    for (size_t i = 0; i < n; i++) assert_true(got[i] == 0.0f);
    /* in place: the gradient overwrites pred */
    float loss3 = op_mse(c, R, bp, bt, bp, scale, part);
    assert_true(loss3 == loss);
    clx_read(c, bp, got, n * 4);
    assert_true(th_allclose("mse dpred in place", got, ref, n, 0, 0));
    clx_free(c, bp); clx_free(c, bt); clx_free(c, bd); clx_free(c, part);
    free(pred); free(tgt); free(got); free(ref);
}

static void test_mse(void **state) {
    (void)state;
    check_mse(1, 1.0f);
    check_mse(1000, 0.5f);                       /* not a multiple of the work-group */
    check_mse(th_small() ? 6000 : 100000, 1.0f); /* more than 256 groups' worth: grid stride */
}

static void test_mse_bitwise_rerun(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = th_small() ? 500 : 50000;
    size_t n = (size_t)R * 3;
    float *pred = malloc(n * 4), *tgt = malloc(n * 4), *g1 = malloc(n * 4), *g2 = malloc(n * 4);
    th_fill_uniform(pred, n, 93, -1, 2);
    th_fill_uniform(tgt, n, 94, 0, 1);
    cl_mem bp = clx_alloc_copy(c, pred, n * 4), bt = clx_alloc_copy(c, tgt, n * 4), bd = clx_alloc(c, n * 4);
    cl_mem part = clx_alloc(c, 256 * 4);
    float l1 = op_mse(c, R, bp, bt, bd, 1.0f, part);
    clx_read(c, bd, g1, n * 4);
    float l2 = op_mse(c, R, bp, bt, bd, 1.0f, part);
    clx_read(c, bd, g2, n * 4);
    assert_memory_equal(&l1, &l2, sizeof l1);
    assert_memory_equal(g1, g2, n * 4);
    clx_free(c, bp); clx_free(c, bt); clx_free(c, bd); clx_free(c, part);
    free(pred); free(tgt); free(g1); free(g2);
}

static void test_psnr_and_lr(void **state) {
    (void)state;
    assert_true(fabs(psnr_from_mse(0.01) - 20.0) < 1e-12);
    assert_true(fabs(psnr_from_mse(1e-4) - 40.0) < 1e-12);
    /* nerf-pytorch: lrate * 0.1^(step / (lrate_decay * 1000)) */
    assert_true(fabs(lr_schedule(5e-4, 500, 0) - 5e-4) < 1e-18);
    assert_true(fabs(lr_schedule(5e-4, 500, 500000) - 5e-5) < 1e-15);
    assert_true(fabs(lr_schedule(5e-4, 500, 250000) - 5e-4 * sqrt(0.1)) < 1e-15);
    assert_true(fabs(lr_schedule(1e-3, 250, 1000) - 1e-3 * pow(0.1, 1.0 / 250.0)) < 1e-15);
    /* nerfacc's schedule, as PyTorch's ChainedScheduler(LinearLR(0.01, 100), MultiStepLR([10000, 15000,
     * 18000], 0.33)) gives it for 20000 steps */
    assert_true(fabs(lr_multistep_factor(100, 20000, 0) - 0.01) < 1e-15);
    assert_true(fabs(lr_multistep_factor(100, 20000, 50) - 0.505) < 1e-15);
    assert_true(lr_multistep_factor(100, 20000, 100) == 1.0 && lr_multistep_factor(100, 20000, 9999) == 1.0);
    assert_true(fabs(lr_multistep_factor(100, 20000, 10000) - 0.33) < 1e-15);
    assert_true(fabs(lr_multistep_factor(100, 20000, 15000) - 0.33 * 0.33) < 1e-15);
    assert_true(fabs(lr_multistep_factor(100, 20000, 19999) - 0.33 * 0.33 * 0.33) < 1e-15);
}

// ----------------------------------------------------------------------------
// adam

typedef struct AdamBufs {
    cl_mem p, g, m, v;
} AdamBufs;

/* Several steps with fresh gradients: kernel vs reference. sqrt and / are correctly
 * rounded on PoCL (OpenCL allows 3 ulp / 2.5 ulp): rtol 1e-6, atol 1e-9. */
static void test_adam_vs_ref(void **state) {
    (void)state;
    Clx *c = th_cl();
    size_t n = th_small() ? 1000 : 100003;
    float *p = malloc(n * 4), *g = malloc(n * 4), *m = calloc(n, 4), *v = calloc(n, 4), *got = malloc(n * 4);
    th_fill_uniform(p, n, 95, -1, 1);
    AdamBufs b = {clx_alloc_copy(c, p, n * 4), clx_alloc(c, n * 4), clx_alloc_copy(c, m, n * 4),
                  clx_alloc_copy(c, v, n * 4)};
    const float lr = 5e-4f, b1 = 0.9f, b2 = 0.999f, eps = 1e-8f;
    for (int t = 1; t <= 4; t++) {
        th_fill_uniform(g, n, 100 + (uint32_t)t, -0.1f, 0.1f);
        for (size_t i = 0; i < n; i += 97) g[i] = 0.0f; /* some zero gradients */
        clx_write(c, b.g, g, n * 4);
        op_adam(c, n, b.p, b.g, b.m, b.v, lr, b1, b2, eps, t);
        ref_adam(n, p, g, m, v, lr, b1, b2, eps, t);
        char w[32];
        clx_read(c, b.p, got, n * 4);
        snprintf(w, sizeof w, "adam p (t %d)", t);
        assert_true(th_allclose(w, got, p, n, 1e-9, 1e-6));
        clx_read(c, b.m, got, n * 4);
        snprintf(w, sizeof w, "adam m (t %d)", t);
        assert_true(th_allclose(w, got, m, n, 1e-9, 1e-6));
        clx_read(c, b.v, got, n * 4);
        snprintf(w, sizeof w, "adam v (t %d)", t);
        assert_true(th_allclose(w, got, v, n, 1e-12, 1e-6));
        clx_read(c, b.g, got, n * 4);
        for (size_t i = 0; i < n; i++) assert_true(got[i] == 0.0f);
    }
    clx_free(c, b.p); clx_free(c, b.g); clx_free(c, b.m); clx_free(c, b.v);
    free(p); free(g); free(m); free(v); free(got);
}

/* Step 1 from zero moments: m^ = g, v^ = g^2, so p -= lr * g / (|g| + eps). */
static void test_adam_first_step(void **state) {
    (void)state;
    Clx *c = th_cl();
    const size_t n = 6;
    const float p0[6] = {0, 1, -1, 2, 0.5f, 3}, g[6] = {0.3f, -2, 1e-3f, -1e-5f, 0, 50};
    const float zero[6] = {0};
    AdamBufs b = {clx_alloc_copy(c, p0, sizeof p0), clx_alloc_copy(c, g, sizeof g), clx_alloc_copy(c, zero, sizeof zero),
                  clx_alloc_copy(c, zero, sizeof zero)};
    const double lr = 1e-2, eps = 1e-8;
    op_adam(c, n, b.p, b.g, b.m, b.v, (float)lr, 0.9f, 0.999f, (float)eps, 1);
    float got[6], want[6];
    clx_read(c, b.p, got, sizeof got);
    for (size_t i = 0; i < n; i++) want[i] = (float)(p0[i] - lr * g[i] / (fabs(g[i]) + eps));
    assert_true(th_allclose("adam first step", got, want, n, 1e-7, 1e-5));
    clx_free(c, b.p); clx_free(c, b.g); clx_free(c, b.m); clx_free(c, b.v);
}

static void test_adam_bitwise_rerun(void **state) {
    (void)state;
    Clx *c = th_cl();
    size_t n = th_small() ? 1000 : 100003;
    float *p = malloc(n * 4), *g = malloc(n * 4), *z = calloc(n, 4), *r1 = malloc(n * 4), *r2 = malloc(n * 4);
    th_fill_uniform(p, n, 96, -1, 1);
    th_fill_uniform(g, n, 97, -1, 1);
    for (int run = 0; run < 2; run++) {
        AdamBufs b = {clx_alloc_copy(c, p, n * 4), clx_alloc_copy(c, g, n * 4), clx_alloc_copy(c, z, n * 4),
                      clx_alloc_copy(c, z, n * 4)};
        op_adam(c, n, b.p, b.g, b.m, b.v, 1e-3f, 0.9f, 0.99f, 1e-15f, 1);
        clx_write(c, b.g, g, n * 4);
        op_adam(c, n, b.p, b.g, b.m, b.v, 1e-3f, 0.9f, 0.99f, 1e-15f, 2);
        clx_read(c, b.p, run ? r2 : r1, n * 4);
        clx_free(c, b.p); clx_free(c, b.g); clx_free(c, b.m); clx_free(c, b.v);
    }
    assert_memory_equal(r1, r2, n * 4);
    free(p); free(g); free(z); free(r1); free(r2);
}

/* F.mse_loss and torch.optim.Adam (3 steps; torch 2 forms m by lerp: rounding-level
 * differences) from tests/fixtures/ops_torch.txt. */
static void test_torch_fixture(void **state) {
    (void)state;
    Clx *c = th_cl();
    float pred[48], tgt[48], grad[48], want[48], loss_t;
    assert_int_equal(ref_fixture("mse_pred", pred, 48), 0);
    assert_int_equal(ref_fixture("mse_target", tgt, 48), 0);
    assert_int_equal(ref_fixture("mse_loss", &loss_t, 1), 0);
    assert_int_equal(ref_fixture("mse_grad", want, 48), 0);
    cl_mem bp = clx_alloc_copy(c, pred, sizeof pred), bt = clx_alloc_copy(c, tgt, sizeof tgt);
    cl_mem bd = clx_alloc(c, sizeof grad), part = clx_alloc(c, 256 * 4);
    float loss = op_mse(c, 16, bp, bt, bd, 1.0f, part);
    clx_read(c, bd, grad, sizeof grad);
    assert_true(th_allclose("torch mse loss", &loss, &loss_t, 1, 0, 1e-6));
    assert_true(th_allclose("torch mse grad", grad, want, 48, 1e-9, 1e-6));
    clx_free(c, bp); clx_free(c, bt); clx_free(c, bd); clx_free(c, part);

    float p[64], g[192], p3[64], zero[64] = {0};
    assert_int_equal(ref_fixture("adam_p0", p, 64), 0);
    assert_int_equal(ref_fixture("adam_g", g, 192), 0);
    assert_int_equal(ref_fixture("adam_p3", p3, 64), 0);
    AdamBufs b = {clx_alloc_copy(c, p, sizeof p), clx_alloc(c, sizeof p), clx_alloc_copy(c, zero, sizeof zero),
                  clx_alloc_copy(c, zero, sizeof zero)};
    for (int t = 1; t <= 3; t++) {
        clx_write(c, b.g, g + 64 * (t - 1), 64 * 4);
        op_adam(c, 64, b.p, b.g, b.m, b.v, 5e-4f, 0.9f, 0.999f, 1e-8f, t);
    }
    clx_read(c, b.p, p, sizeof p);
    assert_true(th_allclose("torch adam p after 3 steps", p, p3, 64, 1e-8, 1e-6));
    clx_free(c, b.p); clx_free(c, b.g); clx_free(c, b.m); clx_free(c, b.v);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_mse),
        cmocka_unit_test(test_mse_bitwise_rerun),
        cmocka_unit_test(test_psnr_and_lr),
        cmocka_unit_test(test_adam_vs_ref),
        cmocka_unit_test(test_adam_first_step),
        cmocka_unit_test(test_adam_bitwise_rerun),
        cmocka_unit_test(test_torch_fixture),
    };
    return cmocka_run_group_tests_name("loss_adam", tests, NULL, NULL);
}
