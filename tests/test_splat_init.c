/* test_splat_init.c - splats_from_points (src/splat/init.c) against a plain O(N^2) search of the
 * 3 nearest other points: the same scales bit for bit, on a uniform cloud, a flat one (a plane),
 * clusters far apart, duplicated points (distance 0: the 1e-7 floor) and tiny sets (1, 2, 3 points);
 * the other attributes as the reference initialises them; splats_random_points is reproducible
 * and inside its box. No device. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "splat/splat.h"
#include "util/util.h"

/* The reference: every other point's squared distance, the 3 smallest in ascending order, summed
 * in that order as the grid search sums them. */
static float ref_scale(const float *xyz, int n, int i) {
    double b[3] = {INFINITY, INFINITY, INFINITY};
    int nb = 0;
    for (int j = 0; j < n; j++) {
        if (j == i) continue;
        double d = 0;
        for (int k = 0; k < 3; k++) d += ((double)xyz[3 * j + k] - xyz[3 * i + k]) * ((double)xyz[3 * j + k] - xyz[3 * i + k]);
        if (nb < 3) nb++;
        else if (d >= b[2]) continue;
        int p = nb - 1;
        while (p > 0 && b[p - 1] > d) { b[p] = b[p - 1]; p--; }
        b[p] = d;
    }
    double m = 0;
    for (int k = 0; k < nb; k++) m += b[k];
    m = nb ? m / nb : 0;
    return (float)(0.5 * log(m > 1e-7 ? m : 1e-7));
}

static void check_cloud(const char *what, const float *xyz, int n) {
    unsigned char *rgb = cn_malloc((size_t)n * 3 + 1);
    for (int i = 0; i < 3 * n; i++) rgb[i] = (unsigned char)(i * 37);
    Splats s;
    assert_int_equal(splats_from_points(&s, xyz, rgb, n, 3, 0.1f), 0);
    assert_int_equal(s.n, n);
    assert_int_equal(s.sh_degree, 3);
    int bad = 0;
    for (int i = 0; i < n; i++) {
        float want = ref_scale(xyz, n, i);
        for (int k = 0; k < 3; k++) {
            if (s.scale[3 * i + k] != want) bad++;
            assert_true(s.xyz[3 * i + k] == xyz[3 * i + k]);
            assert_float_equal(s.f_dc[3 * i + k], (rgb[3 * i + k] / 255.0 - 0.5) / 0.28209479177387814, 1e-6);
        }
        assert_float_equal(s.opacity[i], logf(0.1f / 0.9f), 1e-6);
        assert_true(s.rot[4 * i] == 1 && s.rot[4 * i + 1] == 0 && s.rot[4 * i + 2] == 0 && s.rot[4 * i + 3] == 0);
        for (int k = 0; k < 45; k++) assert_true(s.f_rest[45 * i + k] == 0);
    }
    print_message("%s: %d points, %d scales differ from the O(N^2) search\n", what, n, bad);
    assert_int_equal(bad, 0);
    splats_free(&s);
    free(rgb);
}

static void test_clouds(void **state) {
    (void)state;
    enum { N = 3000 };
    float *p = cn_malloc(N * 3 * sizeof(float));
    th_fill_uniform(p, N * 3, 1, -1.3f, 1.3f);
    check_cloud("uniform", p, N);
    for (int i = 0; i < N; i++) p[3 * i + 2] = 0.25f; /* a plane */
    check_cloud("plane", p, N);
    th_fill_uniform(p, N * 3, 2, -0.01f, 0.01f); /* two tight clusters far apart, one a line */
    for (int i = 0; i < N / 2; i++) { p[3 * i] += 50; p[3 * i + 1] = 0; p[3 * i + 2] = 0; }
    check_cloud("clusters", p, N);
    for (int i = 0; i < N; i++) memmove(p + 3 * i, p + 3 * (i / 4 * 4), 3 * sizeof(float)); /* 4 copies each */
    check_cloud("duplicates", p, N);
    for (int n = 1; n <= 4; n++) {
        th_fill_uniform(p, 12, 3, -1, 1);
        check_cloud("tiny", p, n);
    }
    free(p);
}

static void test_random_points(void **state) {
    (void)state;
    const float lo[3] = {-1.3f, -1.3f, -1.3f}, hi[3] = {1.3f, 1.3f, 1.3f};
    float *a, *b;
    unsigned char *ca, *cb;
    assert_int_equal(splats_random_points(1000, lo, hi, 7, &a, &ca), 0);
    assert_int_equal(splats_random_points(1000, lo, hi, 7, &b, &cb), 0);
    assert_memory_equal(a, b, 3000 * sizeof(float));
    assert_memory_equal(ca, cb, 3000);
    double mean = 0;
    for (int i = 0; i < 3000; i++) {
        assert_true(a[i] >= lo[i % 3] && a[i] <= hi[i % 3]);
        mean += a[i] / 3000.0;
    }
    assert_true(fabs(mean) < 0.1);
    free(b);
    free(cb);
    assert_int_equal(splats_random_points(1000, lo, hi, 8, &b, &cb), 0);
    assert_true(memcmp(a, b, 3000 * sizeof(float)) != 0);
    free(a); free(b); free(ca); free(cb);
    Splats s;
    assert_int_equal(splats_from_points(&s, NULL, NULL, 0, 3, 0.1f), CN_EINPUT);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_clouds),
        cmocka_unit_test(test_random_points),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
