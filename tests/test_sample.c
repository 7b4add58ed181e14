/* test_sample.c - kernels/sample.cl (op_sample_stratified, op_sample_pdf_merge)
 * against the plain-C transcription of nerf-pytorch (tests/ref/ops_ref.c), a
 * hand-worked sample_pdf example, the uniform-weights property (cdf inversion of
 * uniform weights reproduces uniform bins), sortedness, PyTorch's values
 * (tests/fixtures/ops_torch.txt), and bit-for-bit reruns. */
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ops.h"
#include "ref/ops_ref.h"
#include "util/util.h"

// ----------------------------------------------------------------------------
// helpers

static float *fmalloc(size_t n) { return malloc((n ? n : 1) * sizeof(float)); }

static cl_mem upload(Clx *c, const float *x, size_t n) { return clx_alloc_copy(c, x, n * sizeof(float)); }

static void download(Clx *c, cl_mem m, float *x, size_t n) { clx_read(c, m, x, n * sizeof(float)); }

/* Each row of rows x cols ascending. */
static int rows_sorted(const float *x, int rows, int cols) {
    for (int r = 0; r < rows; r++)
        for (int j = 1; j < cols; j++)
            if (x[(size_t)r * cols + j] < x[(size_t)r * cols + j - 1]) {
                print_error("row %d not sorted at %d: %.9g < %.9g\n", r, j, x[(size_t)r * cols + j],
                            x[(size_t)r * cols + j - 1]);
                return 0;
            }
    return 1;
}

static void rays_near_far(int R, float *near, float *far) {
    th_fill_uniform(near, (size_t)R, 11, 1.0f, 2.5f);
    th_fill_uniform(far, (size_t)R, 12, 4.0f, 6.0f);
}

// ----------------------------------------------------------------------------
// stratified

static void test_stratified_vs_ref(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = th_small() ? 8 : 256, S = th_small() ? 16 : 64;
    size_t N = (size_t)R * S;
    float *near = fmalloc(R), *far = fmalloc(R), *got = fmalloc(N), *ref = fmalloc(N);
    rays_near_far(R, near, far);
    cl_mem bn = upload(c, near, R), bf = upload(c, far, R), bz = clx_alloc(c, N * 4);
    for (int lindisp = 0; lindisp < 2; lindisp++)
        for (int perturb = 0; perturb < 2; perturb++) {
            op_sample_stratified(c, R, S, bn, bf, lindisp, perturb, 7, 3, bz);
            download(c, bz, got, N);
            ref_sample_stratified(R, S, near, far, lindisp, perturb, 7, 3, ref);
            /* the same float operations (FP_CONTRACT OFF); 1/x may differ by an ulp */
            assert_true(th_allclose("stratified z", got, ref, N, 0, 1e-6));
            assert_true(rows_sorted(got, R, S));
            for (int r = 0; r < R; r++) {
                float lo = got[(size_t)r * S], hi = got[(size_t)r * S + S - 1];
                assert_true(lo >= near[r] * (1 - 1e-6f) && hi <= far[r] * (1 + 1e-6f));
                if (!perturb) {
                    assert_true(fabsf(lo - near[r]) <= 1e-6f * near[r]);
                    assert_true(fabsf(hi - far[r]) <= 1e-6f * far[r]);
                }
            }
        }
    clx_free(c, bn); clx_free(c, bf); clx_free(c, bz);
    free(near); free(far); free(got); free(ref);
}

// ----------------------------------------------------------------------------
// sample_pdf + merge

/* Runs op_sample_pdf_merge on host z, w; z_new may be NULL. */
static void run_pdf(Clx *c, int R, int S, const float *z, const float *w, int NI, int det, uint32_t seed,
                    float *z_new, float *z_all) {
    cl_mem bz = upload(c, z, (size_t)R * S), bw = upload(c, w, (size_t)R * S);
    cl_mem bnew = z_new ? clx_alloc(c, (size_t)R * NI * 4) : NULL, ball = clx_alloc(c, (size_t)R * (S + NI) * 4);
    op_sample_pdf_merge(c, R, S, bz, bw, NI, det, seed, 5, bnew, ball);
    if (z_new) download(c, bnew, z_new, (size_t)R * NI);
    download(c, ball, z_all, (size_t)R * (S + NI));
    clx_free(c, bz); clx_free(c, bw); clx_free(c, bnew); clx_free(c, ball);
}

/* z = [0,1,2,3], weights[1:-1] = [1,3]: bins [.5,1.5,2.5], cdf ~ [0, .25, 1];
 * u = [0, .5, 1] -> s = [.5, 1.5 + .25/.75, 2.5]. */
static void test_pdf_hand_example(void **state) {
    (void)state;
    Clx *c = th_cl();
    const float z[4] = {0, 1, 2, 3}, w[4] = {0.7f, 1, 3, 0.2f};
    float z_new[3], z_all[7];
    run_pdf(c, 1, 4, z, w, 3, 1, 1, z_new, z_all);
    const float want_new[3] = {0.5f, 1.5f + 0.25f / 0.75f, 2.5f};
    const float want_all[7] = {0, 0.5f, 1, 1.5f + 0.25f / 0.75f, 2, 2.5f, 3};
    /* the 1e-5 added to the weights moves the cdf by ~1e-6 */
    assert_true(th_allclose("hand z_new", z_new, want_new, 3, 1e-5, 0));
    assert_true(th_allclose("hand z_all", z_all, want_all, 7, 1e-5, 0));
}

/* Uniform weights on evenly spaced z: the cdf is linear, so the deterministic
 * samples are evenly spaced from the first mid to the last: linspace(m_0, m_{S-2}, NI). */
static void test_pdf_uniform_weights(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = 4, S = th_small() ? 9 : 64, NI = th_small() ? 12 : 128;
    float *near = fmalloc(R), *far = fmalloc(R), *z = fmalloc((size_t)R * S), *w = fmalloc((size_t)R * S);
    float *z_new = fmalloc((size_t)R * NI), *z_all = fmalloc((size_t)R * (S + NI)), *want = fmalloc((size_t)R * NI);
    rays_near_far(R, near, far);
    ref_sample_stratified(R, S, near, far, 0, 0, 0, 0, z);
    for (size_t i = 0; i < (size_t)R * S; i++) w[i] = 0.25f;
    run_pdf(c, R, S, z, w, NI, 1, 1, z_new, z_all);
    for (int r = 0; r < R; r++) {
        const float *zr = z + (size_t)r * S;
        double m0 = 0.5 * (zr[0] + zr[1]), m1 = 0.5 * (zr[S - 2] + zr[S - 1]);
        for (int j = 0; j < NI; j++) want[(size_t)r * NI + j] = (float)(m0 + (m1 - m0) * j / (NI - 1));
    }
    assert_true(th_allclose("uniform-weight samples", z_new, want, (size_t)R * NI, 2e-5, 1e-5));
    assert_true(rows_sorted(z_all, R, S + NI));
    free(near); free(far); free(z); free(w); free(z_new); free(z_all); free(want);
}

/* Random (stratified, jittered) z and peaked weights with zeros, det and random u,
 * against the reference; the merge is sorted and holds z and the new samples. */
static void pdf_vs_ref(int R, int S, int NI) {
    Clx *c = th_cl();
    size_t N = (size_t)R * S, NA = (size_t)R * (S + NI), NN = (size_t)R * NI;
    float *near = fmalloc(R), *far = fmalloc(R), *z = fmalloc(N), *w = fmalloc(N);
    float *gn = fmalloc(NN), *ga = fmalloc(NA), *rn = fmalloc(NN), *ra = fmalloc(NA);
    rays_near_far(R, near, far);
    ref_sample_stratified(R, S, near, far, 0, 1, 9, 1, z);
    th_fill_uniform(w, N, 13, 0, 1);
    for (size_t i = 0; i < N; i++) {
        float x = w[i];
        w[i] = (i % 7 == 0) ? 0.0f : x * x * x * x * x * x * x * x; /* peaked, some exactly 0 */
    }
    for (int det = 0; det < 2; det++) {
        run_pdf(c, R, S, z, w, NI, det, 21, gn, ga);
        ref_sample_pdf_merge(R, S, z, w, NI, det, 21, 5, rn, ra);
        /* the same float operations in the same order (FP_CONTRACT OFF) */
        assert_true(th_allclose(det ? "pdf z_new (det)" : "pdf z_new (random)", gn, rn, NN, 1e-6, 1e-6));
        assert_true(th_allclose(det ? "pdf z_all (det)" : "pdf z_all (random)", ga, ra, NA, 1e-6, 1e-6));
        assert_true(rows_sorted(ga, R, S + NI));
        assert_true(rows_sorted(gn, R, NI));
        /* every coarse z is in the merge (a sorted superset) */
        for (int r = 0; r < R; r++) {
            int j = 0;
            for (int s = 0; s < S; s++) {
                while (j < S + NI && ga[(size_t)r * (S + NI) + j] != z[(size_t)r * S + s]) j++;
                assert_true(j < S + NI);
                j++;
            }
        }
    }
    free(near); free(far); free(z); free(w); free(gn); free(ga); free(rn); free(ra);
}

static void test_pdf_vs_ref(void **state) {
    (void)state;
    if (th_small()) pdf_vs_ref(8, 16, 16);
    else pdf_vs_ref(256, 64, 128);
}

/* NI above 256 (a larger private array) and a 2-sample ray (one bin, empty pdf). */
static void test_pdf_edges(void **state) {
    (void)state;
    pdf_vs_ref(th_small() ? 2 : 16, 16, 300);
    pdf_vs_ref(4, 2, 8);
    pdf_vs_ref(4, 3, 5);
}

/* Unsorted z (not what the pipeline produces): the merge still returns the true
 * sort of the union (this exercises the insertion path of emit_sorted). */
static void test_pdf_unsorted_z(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = 8, S = 16, NI = 24;
    size_t N = (size_t)R * S, NA = (size_t)R * (S + NI);
    float *z = fmalloc(N), *w = fmalloc(N), *ga = fmalloc(NA), *ra = fmalloc(NA), *rn = fmalloc((size_t)R * NI);
    th_fill_uniform(z, N, 31, 2, 6);
    th_fill_uniform(w, N, 32, 0, 1);
    for (int det = 0; det < 2; det++) {
        run_pdf(c, R, S, z, w, NI, det, 4, NULL, ga);
        ref_sample_pdf_merge(R, S, z, w, NI, det, 4, 5, rn, ra);
        assert_true(th_allclose("pdf z_all (unsorted z)", ga, ra, NA, 1e-6, 1e-6));
    }
    free(z); free(w); free(ga); free(ra); free(rn);
}

// ----------------------------------------------------------------------------
// PyTorch (tests/fixtures/ops_torch.txt)

/* torch.linspace-based z and nerf-pytorch's sample_pdf (det) + torch.sort: the
 * values agree to float rounding (torch's CPU cumsum accumulates in double). */
static void test_torch_fixture(void **state) {
    (void)state;
    Clx *c = th_cl();
    float near[3], far[3], got[24], want[24];
    assert_int_equal(ref_fixture("strat_near", near, 3), 0);
    assert_int_equal(ref_fixture("strat_far", far, 3), 0);
    cl_mem bn = upload(c, near, 3), bf = upload(c, far, 3), bz = clx_alloc(c, 24 * 4);
    for (int lindisp = 0; lindisp < 2; lindisp++) {
        op_sample_stratified(c, 3, 8, bn, bf, lindisp, 0, 0, 0, bz);
        download(c, bz, got, 24);
        assert_int_equal(ref_fixture(lindisp ? "strat_z_lindisp" : "strat_z", want, 24), 0);
        assert_true(th_allclose(lindisp ? "torch z (lindisp)" : "torch z", got, want, 24, 0, 1e-6));
    }
    clx_free(c, bn); clx_free(c, bf); clx_free(c, bz);
    float z[24], w[24], zn[24], za[48], wn[24], wa[48];
    assert_int_equal(ref_fixture("pdf_z", z, 24), 0);
    assert_int_equal(ref_fixture("pdf_w", w, 24), 0);
    assert_int_equal(ref_fixture("pdf_samples", wn, 24), 0);
    assert_int_equal(ref_fixture("pdf_z_all", wa, 48), 0);
    run_pdf(c, 3, 8, z, w, 8, 1, 0, zn, za);
    assert_true(th_allclose("torch sample_pdf", zn, wn, 24, 1e-6, 1e-6));
    assert_true(th_allclose("torch sort(z, samples)", za, wa, 48, 1e-6, 1e-6));
}

// ----------------------------------------------------------------------------
// determinism

static void test_sample_bitwise_rerun(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = th_small() ? 8 : 256, S = th_small() ? 16 : 64, NI = th_small() ? 16 : 128;
    size_t N = (size_t)R * S, NA = (size_t)R * (S + NI);
    float *near = fmalloc(R), *far = fmalloc(R), *w = fmalloc(N);
    float *z1 = fmalloc(N), *z2 = fmalloc(N), *a1 = fmalloc(NA), *a2 = fmalloc(NA);
    rays_near_far(R, near, far);
    th_fill_uniform(w, N, 3, 0, 1);
    cl_mem bn = upload(c, near, R), bf = upload(c, far, R), bz = clx_alloc(c, N * 4), bw = upload(c, w, N);
    cl_mem ba = clx_alloc(c, NA * 4);
    for (int run = 0; run < 2; run++) {
        op_sample_stratified(c, R, S, bn, bf, 0, 1, 99, 8, bz);
        op_sample_pdf_merge(c, R, S, bz, bw, NI, 0, 99, 9, NULL, ba);
        download(c, bz, run ? z2 : z1, N);
        download(c, ba, run ? a2 : a1, NA);
    }
    assert_memory_equal(z1, z2, N * sizeof(float));
    assert_memory_equal(a1, a2, NA * sizeof(float));
    clx_free(c, bn); clx_free(c, bf); clx_free(c, bz); clx_free(c, bw); clx_free(c, ba);
    free(near); free(far); free(w); free(z1); free(z2); free(a1); free(a2);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_stratified_vs_ref),
        cmocka_unit_test(test_pdf_hand_example),
        cmocka_unit_test(test_pdf_uniform_weights),
        cmocka_unit_test(test_pdf_vs_ref),
        cmocka_unit_test(test_pdf_edges),
        cmocka_unit_test(test_pdf_unsorted_z),
        cmocka_unit_test(test_torch_fixture),
        cmocka_unit_test(test_sample_bitwise_rerun),
    };
    return cmocka_run_group_tests_name("sample", tests, NULL, NULL);
}
