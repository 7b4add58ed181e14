/* test_progress.c - the progress line on a fake clock (it/s, rays/s, ETA from steps
 * or the time limit, redraw throttling on a terminal, plain lines otherwise), the
 * CSV log truncated on resume, and the curve plot (size and content). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "img/image.h"
#include "train/plot.h"
#include "train/progress.h"
#include "util/util.h"

static double g_now;
static double fake_clock(void) { return g_now; }

/* A Progress writing into a memory stream, on the fake clock at t = 100. */
static Progress make(FILE *out, int tty, long start, long total, double limit, int every) {
    Progress p;
    progress_init(&p, out, start, total, limit, every, 1024);
    p.tty = tty;
    p.clock = fake_clock;
    g_now = 100;
    progress_restart(&p, start);
    return p;
}

static int count(const char *s, const char *needle) {
    int n = 0;
    for (const char *p = s; (p = strstr(p, needle)) != NULL; p += strlen(needle)) n++;
    return n;
}

// ---------------------------------------------------------------------------
// the line

static void test_hms(void **state) {
    (void)state;
    char b[32];
    assert_string_equal(progress_hms(0, b, sizeof b), "0:00:00");
    assert_string_equal(progress_hms(3725.4, b, sizeof b), "1:02:05");
    assert_string_equal(progress_hms(59.6, b, sizeof b), "0:01:00");
    assert_string_equal(progress_hms(100 * 3600, b, sizeof b), "100:00:00");
    assert_string_equal(progress_hms(-1, b, sizeof b), "--:--");
    assert_string_equal(progress_hms(NAN, b, sizeof b), "--:--");
}

static void test_rate_and_eta(void **state) {
    (void)state;
    FILE *f = tmpfile();
    Progress p = make(f, 0, 0, 1000, 0, 0);
    char line[512];
    /* before any step: no rate, unknown ETA */
    progress_format(&p, 0, NAN, NAN, 5e-4, g_now, 0, line, sizeof line);
    assert_non_null(strstr(line, "0.00 it/s"));
    assert_non_null(strstr(line, "ETA --:--"));
    /* 2 steps a second for 20 steps: the window then spans steps 10..20 (5 s) */
    for (long s = 1; s <= 20; s++) {
        g_now = 100 + 0.5 * (double)s;
        progress_update(&p, s, 0.01, 20, 5e-4);
    }
    assert_true(fabs(progress_rate(&p, 20, g_now) - 2.0) < 1e-12);
    int by_time;
    assert_true(fabs(progress_eta(&p, 20, g_now, &by_time) - 490.0) < 1e-9);
    assert_false(by_time);
    progress_format(&p, 20, 0.0123456, 19.876, 4.9e-4, g_now, 0, line, sizeof line);
    assert_string_equal(line, "step 20/1000 loss 0.01235 psnr 19.88 lr 0.00049 2.00 it/s 2048 rays/s elapsed 0:00:10 ETA 0:08:10");
    /* the speed changes: the window follows within 10 s */
    for (long s = 21; s <= 60; s++) {
        g_now += 0.25;
        progress_update(&p, s, 0.01, 20, 5e-4);
    }
    assert_true(fabs(progress_rate(&p, 60, g_now) - 4.0) < 1e-9);
    progress_format(&p, 60, 0.01, 20, 5e-4, g_now, 1, line, sizeof line);
    assert_non_null(strstr(line, "60/1000 [#...................]   6.0% loss 0.01000 psnr 20.00 4.00 it/s 4096 rays/s"));
    assert_non_null(strstr(line, "ETA 0:03:55"));
    fclose(f);
}

static void test_time_limit_eta(void **state) {
    (void)state;
    FILE *f = tmpfile();
    Progress p = make(f, 0, 500, 100000, 60, 0);
    for (long s = 501; s <= 540; s++) {
        g_now += 0.25;
        progress_update(&p, s, 0.01, 20, 5e-4);
    }
    /* 4 it/s: 99460 steps would take 6.9 h; the time limit ends in 50 s */
    int by_time;
    assert_true(fabs(progress_eta(&p, 540, g_now, &by_time) - 50.0) < 1e-9);
    assert_true(by_time);
    char line[512];
    progress_format(&p, 540, 0.01, 20, 5e-4, g_now, 0, line, sizeof line);
    assert_non_null(strstr(line, "ETA 0:00:50 (time limit)"));
    assert_non_null(strstr(line, "elapsed 0:00:10"));
    assert_non_null(strstr(line, "4.00 it/s 4096 rays/s"));
    fclose(f);
}

static void test_tty_redraw_is_throttled(void **state) {
    (void)state;
    char *buf = NULL;
    size_t n = 0;
    FILE *f = open_memstream(&buf, &n);
    Progress p = make(f, 1, 0, 200, 0, 10);
    /* 200 steps at 100 it/s = 2 s: at most ~10 draws a second, plus the last */
    for (long s = 1; s <= 200; s++) {
        g_now += 0.01;
        progress_update(&p, s, 0.5, 10, 1e-3);
    }
    progress_note(&p, "checkpoint at step %d", 200);
    progress_end(&p);
    fclose(f);
    int draws = count(buf, "\r");
    /* 20 or 21 timed draws + the final step; the note clears (1 \r) and redraws (1 \r) */
    if (draws < 20 || draws > 24) fail_msg("%d redraws:\n%s", draws, buf);
    assert_non_null(strstr(buf, "\r\033[Kcheckpoint at step 200\n\r200/200 [####################] 100.0%"));
    assert_int_equal(buf[n - 1], '\n');
    assert_null(strstr(buf, "step 10/")); /* no plain lines on a terminal */
    free(buf);
}

static void test_plain_lines_every_i_print(void **state) {
    (void)state;
    char *buf = NULL;
    size_t n = 0;
    FILE *f = open_memstream(&buf, &n);
    Progress p = make(f, 0, 0, 23, 0, 5);
    for (long s = 1; s <= 23; s++) {
        g_now += 0.01;
        progress_update(&p, s, 0.5, 10, 1e-3);
    }
    progress_note(&p, "done");
    progress_end(&p);
    fclose(f);
    /* steps 5, 10, 15, 20 and the last (23) */
    assert_int_equal(count(buf, "\n"), 6);
    assert_int_equal(count(buf, "\r"), 0);
    assert_non_null(strstr(buf, "step 5/23 loss 0.50000 psnr 10.00 lr 0.001"));
    assert_non_null(strstr(buf, "step 23/23 "));
    assert_non_null(strstr(buf, "\ndone\n"));
    free(buf);
}

// ---------------------------------------------------------------------------
// the CSV log

static const char *tmp_path(const char *name) {
    static char p[2048];
    snprintf(p, sizeof p, "%s/%s", th_tmpdir(), name);
    return p;
}

static void test_csv_truncated_on_resume(void **state) {
    (void)state;
    char path[2048];
    snprintf(path, sizeof path, "%s", tmp_path("log.csv"));
    CsvLog l;
    assert_int_equal(csvlog_open(&l, path, -1), 0);
    for (long s = 1; s <= 10; s++) assert_int_equal(csvlog_append(&l, s, 1.0 / (double)s, 10 + (double)s, 5e-4, 0.5 * (double)s), 0);
    /* rows are on disk before close (flushed each step) */
    LogRows r;
    assert_int_equal(csvlog_read(path, &r), 0);
    assert_int_equal(r.n, 10);
    logrows_free(&r);
    csvlog_close(&l);
    /* a crash mid-row after step 10 */
    FILE *f = fopen(path, "a");
    fputs("11,0.09", f);
    fclose(f);
    /* resume from a checkpoint at step 6 */
    assert_int_equal(csvlog_open(&l, path, 6), 0);
    assert_int_equal(csvlog_append(&l, 7, 0.125, 17, 4e-4, 3.5), 0);
    csvlog_close(&l);
    size_t len;
    char *text = cn_read_file(path, &len);
    assert_non_null(text);
    assert_true(!strncmp(text, "step,loss,psnr,lr,seconds\n1,1,11.000000,0.0005,0.500\n", 53));
    assert_int_equal(count(text, "\n"), 8);
    assert_null(strstr(text, "\n8,"));
    assert_null(strstr(text, "0.09"));
    assert_non_null(strstr(text, "\n6,0.166666667,16.000000,0.0005,3.000\n7,0.125,17.000000,0.0004,3.500\n"));
    free(text);
    assert_int_equal(csvlog_read(path, &r), 0);
    assert_int_equal(r.n, 7);
    assert_int_equal(r.step[6], 7);
    assert_true(r.loss[6] == 0.125 && r.psnr[6] == 17 && r.lr[6] == 4e-4 && r.seconds[6] == 3.5);
    logrows_free(&r);
    /* a new run: header only; a resume with no log yet: header only */
    assert_int_equal(csvlog_open(&l, path, -1), 0);
    csvlog_close(&l);
    text = cn_read_file(path, &len);
    assert_string_equal(text, "step,loss,psnr,lr,seconds\n");
    free(text);
    snprintf(path, sizeof path, "%s", tmp_path("none.csv"));
    assert_int_equal(csvlog_open(&l, path, 100), 0);
    csvlog_close(&l);
    assert_true(cn_file_exists(path));
}

// ---------------------------------------------------------------------------
// the plot

/* Pixels that are not white, and that are clearly blue / red (the two curves). */
static void census(const float *px, int w, int h, long *ink, long *blue, long *red) {
    *ink = *blue = *red = 0;
    for (long i = 0; i < (long)w * h; i++) {
        const float *p = px + 3 * i;
        if (p[0] < 0.99f || p[1] < 0.99f || p[2] < 0.99f) (*ink)++;
        if (p[2] > 0.6f && p[0] < 0.3f) (*blue)++;
        if (p[0] > 0.7f && p[2] < 0.2f) (*red)++;
    }
}

static void test_plot_written(void **state) {
    (void)state;
    enum { N = 20000 };
    long *step = cn_malloc(N * sizeof *step);
    double *loss = cn_malloc(N * sizeof *loss), *psnr = cn_malloc(N * sizeof *psnr);
    for (int i = 0; i < N; i++) {
        step[i] = i + 1;
        double noise = 1 + 0.3 * (cn_rng_uniform(9, 1, (uint32_t)i) - 0.5);
        loss[i] = (0.002 + 0.1 * exp(-(double)i / 2000.0)) * noise;
        psnr[i] = -10 * log10(loss[i]);
    }
    loss[5] = NAN; /* skipped */
    psnr[6] = INFINITY;
    char png[2048];
    snprintf(png, sizeof png, "%s", tmp_path("curve.png"));
    if (plot_curves(png, step, loss, psnr, N, PLOT_W, PLOT_H) != 0) fail_msg("%s", cn_errmsg());
    Image im;
    if (img_read(png, &im) != 0) fail_msg("%s", cn_errmsg());
    assert_int_equal(im.w, PLOT_W);
    assert_int_equal(im.h, PLOT_H);
    assert_true(im.c == 3 || im.c == 4);
    long ink, blue, red;
    float *rgb = cn_malloc((size_t)im.w * im.h * 3 * sizeof(float));
    for (long i = 0; i < (long)im.w * im.h; i++)
        for (int k = 0; k < 3; k++) rgb[3 * i + k] = im.px[(size_t)i * im.c + k];
    census(rgb, im.w, im.h, &ink, &blue, &red);
    if (ink < 20000 || blue < 1500 || red < 1500) fail_msg("plot content: %ld ink, %ld blue, %ld red pixels", ink, blue, red);
    free(rgb);
    img_free(&im);
    /* the same from a CSV log */
    char csv[2048];
    snprintf(csv, sizeof csv, "%s", tmp_path("plot.csv"));
    CsvLog l;
    assert_int_equal(csvlog_open(&l, csv, -1), 0);
    for (int i = 0; i < 500; i++) csvlog_append(&l, step[i], loss[i], psnr[i], 5e-4, i * 0.1);
    csvlog_close(&l);
    snprintf(png, sizeof png, "%s", tmp_path("curve2.png"));
    assert_int_equal(plot_log(csv, png), 0);
    int w, h, c;
    assert_int_equal(img_probe(png, &w, &h, &c), 0);
    assert_true(w == PLOT_W && h == PLOT_H);
    /* no data, one point, a constant: no crash, axes still drawn */
    float *px = plot_render(NULL, NULL, NULL, 0, 400, 300);
    census(px, 400, 300, &ink, &blue, &red);
    assert_true(ink > 1000);
    free(px);
    px = plot_render(step, (double[]){0.5}, (double[]){3}, 1, 400, 300);
    free(px);
    assert_int_equal(plot_curves(png, step, loss, psnr, N, 100, 100), CN_EINPUT);
    free(step);
    free(loss);
    free(psnr);
}

static void test_plot_text(void **state) {
    (void)state;
    float px[60 * 12 * 3];
    for (int i = 0; i < 60 * 12 * 3; i++) px[i] = 1;
    const float black[3] = {0, 0, 0};
    assert_int_equal(plot_text_width("0.25"), 23);
    assert_int_equal(plot_text_width(""), 0);
    plot_text(px, 60, 12, 2, 2, "1.5e-3", black);
    plot_text(px, 60, 12, 55, 8, "CLIPPED", black); /* partly outside: clipped */
    int dark = 0;
    for (int i = 0; i < 60 * 12; i++) dark += px[3 * i] == 0;
    assert_true(dark > 30 && dark < 200);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_hms),
        cmocka_unit_test(test_rate_and_eta),
        cmocka_unit_test(test_time_limit_eta),
        cmocka_unit_test(test_tty_redraw_is_throttled),
        cmocka_unit_test(test_plain_lines_every_i_print),
        cmocka_unit_test(test_csv_truncated_on_resume),
        cmocka_unit_test(test_plot_written),
        cmocka_unit_test(test_plot_text),
    };
    return cmocka_run_group_tests_name("progress", tests, NULL, NULL);
}
