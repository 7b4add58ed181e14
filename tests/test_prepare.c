/* test_prepare.c - `clnerf prepare` end to end with the real COLMAP and ffmpeg (Debian's
 * colmap and ffmpeg): photos of the synth scene (24 views at 384 px, known cameras) to
 * a scene whose recovered cameras, after a similarity alignment, lie within 1% of the
 * scene size of the true ones with rotations within 1 degree on average (the mapper run
 * twice, the larger model kept), and which trains; a video
 * of the same views; bad input (no COLMAP on PATH, no images, garbage files, mixed sizes,
 * an existing --out, an unreadable video), too few registered images (exit 1), and an
 * interrupted run: never a half-written scene.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <jansson.h>

#include "harness.h"
#include "img/image.h"
#include "ref/align_ref.h"
#include "scene/scene.h"
#include "util/util.h"

static char out[1 << 17];
static char syn[700], imgs[700];
static int have_colmap, have_ffmpeg;

#define run(...) th_run_clif(out, sizeof out, __VA_ARGS__)

#define sh th_sh

static int setup(void **state) {
    (void)state;
    have_colmap = system("command -v colmap >/dev/null 2>&1") == 0;
    have_ffmpeg = system("command -v ffmpeg >/dev/null 2>&1 && command -v ffprobe >/dev/null 2>&1") == 0;
    if ((!have_colmap || !have_ffmpeg) && th_is_ci()) {
        print_error("colmap and ffmpeg must be installed under CI (make deps installs them)\n");
        return -1;
    }
    snprintf(syn, sizeof syn, "%s/syn", th_tmpdir());
    snprintf(imgs, sizeof imgs, "%s/photos", th_tmpdir());
    if (run("synth --out %s --size 384 --views 24 --supersample 2 --quiet", syn)) return -1;
    return sh("mkdir -p '%s' && cp '%s'/rgba_*.png '%s'/", imgs, syn, imgs);
}

#define NEED(x, what)                                                         \
    do {                                                                      \
        if (!(x)) {                                                           \
            print_message("SKIP: %s is not installed\n", what);               \
            skip();                                                           \
        }                                                                     \
    } while (0)

static void load(const char *dir, Scene *s) {
    SceneOpts so;
    scene_opts_default(&so);
    so.load_images = 0;
    if (scene_load(s, dir, &so)) fail_msg("%s: %s", dir, cn_errmsg());
}

/* The recovered cameras against the synth's own, after a similarity alignment of the
 * centres: the mean centre error within tol of the scene size (the diagonal of the true
 * centres' box) and the mean rotation error within tol_deg; every camera but the worst
 * within twice those, and the worst within five times (a camera COLMAP got wrong is off
 * by tens of degrees). COLMAP 3.8's geometric verification draws its RANSAC samples
 * from unseeded per-thread generators, so no two runs agree, even single-threaded; on
 * this floor-dominated scene one weakly constrained camera's rotation error was seen
 * at 0.84-2.20 deg over 7 runs (the means 0.31-0.43 deg, the centres' worst 0.63-0.90%),
 * which made the old "no camera beyond twice" bound fail about one run in seven.
 * Returns the number of cameras compared. */
static int check_poses(const char *scene_dir, const char *truth_dir, double tol, double tol_deg) {
    Scene a, b;
    load(scene_dir, &a);
    load(truth_dir, &b);
    double *pa = cn_malloc(sizeof(double) * 3 * (size_t)a.ncam), *pb = cn_malloc(sizeof(double) * 3 * (size_t)a.ncam);
    int *ia = cn_malloc(sizeof(int) * (size_t)a.ncam), *ib = cn_malloc(sizeof(int) * (size_t)a.ncam), n = 0;
    for (int i = 0; i < a.ncam; i++)
        for (int j = 0; j < b.ncam; j++)
            if (!strcmp(a.cams[i].name, b.cams[j].name)) {
                for (int k = 0; k < 3; k++) {
                    pa[3 * n + k] = a.cams[i].c2w_orig[4 * k + 3];
                    pb[3 * n + k] = b.cams[j].c2w_orig[4 * k + 3];
                }
                ia[n] = i;
                ib[n] = j;
                n++;
            }
    assert_true(n >= 3);
    double s, R[9], t[3];
    ref_align_similarity(pa, pb, n, &s, R, t);
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) { lo[k] = fmin(lo[k], pb[3 * i + k]); hi[k] = fmax(hi[k], pb[3 * i + k]); }
    double size = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) + (hi[2] - lo[2]) * (hi[2] - lo[2]));
    double *ec = cn_malloc(sizeof(double) * (size_t)n), *er = cn_malloc(sizeof(double) * (size_t)n);
    double mean = 0, mean_deg = 0;
    int wc = 0, wr = 0;
    for (int i = 0; i < n; i++) {
        double e2 = 0;
        for (int r = 0; r < 3; r++) {
            double p = s * (R[3 * r] * pa[3 * i] + R[3 * r + 1] * pa[3 * i + 1] + R[3 * r + 2] * pa[3 * i + 2]) + t[r];
            e2 += (p - pb[3 * i + r]) * (p - pb[3 * i + r]);
        }
        ec[i] = sqrt(e2) / size;
        mean += ec[i] / n;
        if (ec[i] > ec[wc]) wc = i;
        /* rotation: trace(Rb^T (R Ra)) = 1 + 2 cos(angle) */
        const double *ma = a.cams[ia[i]].c2w_orig, *mb = b.cams[ib[i]].c2w_orig;
        double tr = 0;
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) {
                double rr = R[3 * r] * ma[c] + R[3 * r + 1] * ma[4 + c] + R[3 * r + 2] * ma[8 + c];
                tr += mb[4 * r + c] * rr;
            }
        double ang = acos(fmax(-1.0, fmin(1.0, (tr - 1) / 2))) * 180.0 / M_PI;
        er[i] = ang;
        mean_deg += ang / n;
        if (er[i] > er[wr]) wr = i;
    }
    /* the worst but one of each */
    double next = 0, next_deg = 0;
    for (int i = 0; i < n; i++) {
        if (i != wc) next = fmax(next, ec[i]);
        if (i != wr) next_deg = fmax(next_deg, er[i]);
    }
    print_message("prepare: %d cameras; centre error mean %.3f%%, worst %.3f%% (%s), next %.3f%% of the scene size; "
                  "rotation error mean %.3f, worst %.3f (%s), next %.3f deg\n", n, 100 * mean, 100 * ec[wc],
                  a.cams[ia[wc]].name, 100 * next, mean_deg, er[wr], a.cams[ia[wr]].name, next_deg);
    assert_true(mean < tol);
    assert_true(mean_deg < tol_deg);
    assert_true(next < 2 * tol);
    assert_true(next_deg < 2 * tol_deg);
    assert_true(ec[wc] < 5 * tol);
    assert_true(er[wr] < 5 * tol_deg);
    free(pa); free(pb); free(ia); free(ib); free(ec); free(er);
    scene_free(&a);
    scene_free(&b);
    return n;
}

static int count_dir(const char *dir) {
    DIR *d = opendir(dir);
    if (!d) return -1;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) n += e->d_name[0] != '.';
    closedir(d);
    return n;
}

/* No OUT and no OUT.tmp.* are left. */
static void nothing_left(const char *outdir) {
    assert_false(cn_file_exists(outdir) || cn_is_dir(outdir));
    char cmd[1024];
    snprintf(cmd, sizeof cmd, "ls -d '%s'.tmp.* >/dev/null 2>&1", outdir);
    if (system(cmd) == 0) fail_msg("a temporary %s.tmp.* was left behind", outdir);
}

static void test_prepare_photos(void **state) {
    (void)state;
    NEED(have_colmap, "colmap");
    char scene[800], p[900];
    snprintf(scene, sizeof scene, "%s/scene_photos", th_tmpdir());
    double t0 = cn_now();
    /* the renders' principal point is exactly the image centre; on this floor-dominated
     * (nearly planar) scene a free principal point trades against the rotations (seen:
     * mean rotation error 0.4 -> 1.2 deg), so the last bundle adjustment keeps it.
     * --map-again-below 1: 21-22 of the 24 register, so the mapper always runs twice here
     * (the second start, and keeping the larger model, are what is tested; a first run
     * that collapsed, about one in eight, is mended by the second) */
    /* --out with a trailing slash: the same scene (its work directory beside it, not in it) */
    assert_int_equal(run("prepare --images %s --out %s/ --camera-model pinhole --refine-principal-point false "
                         "--map-again-below 1", imgs, scene), 0);
    double took = cn_now() - t0;
    print_message("prepare of 24 photos at 384 px: %.1f s\n", took);
    assert_non_null(strstr(out, "images registered"));
    assert_non_null(strstr(out, "[3/4] mapping again"));
    assert_non_null(strstr(out, "[4/4] writing"));
    /* the files */
    snprintf(p, sizeof p, "%s/transforms.json", scene);
    json_error_t e;
    json_t *j = json_load_file(p, 0, &e);
    if (!j) fail_msg("%s: %s", p, e.text);
    json_t *pr = json_object_get(j, "clnerf_prepare");
    int reg = (int)json_integer_value(json_object_get(pr, "registered"));
    double err = json_number_value(json_object_get(pr, "mean_reprojection_error_px"));
    print_message("prepare: %d of 24 registered, fl_x %.2f (the synth's 463.49), reprojection error %.3f px\n", reg,
                  json_number_value(json_object_get(j, "fl_x")), err);
    assert_string_equal(json_string_value(json_object_get(j, "camera_model")), "PINHOLE");
    assert_true(json_number_value(json_object_get(j, "fl_x")) > 300 && json_number_value(json_object_get(j, "fl_x")) < 600);
    assert_int_equal(json_integer_value(json_object_get(j, "w")), 384);
    assert_int_equal((int)json_array_size(json_object_get(j, "frames")), reg);
    assert_int_equal((int)json_integer_value(json_object_get(pr, "images")), 24);
    assert_true(reg >= 18);
    assert_int_equal((int)json_integer_value(json_object_get(pr, "mapper_runs")), 2);
    assert_true(err > 0 && err < 1.5);
    assert_non_null(json_object_get(j, "applied_transform"));
    assert_non_null(json_object_get(j, "aabb"));
    json_decref(j);
    const int ks[3] = {2, 4, 8};
    for (int q = 0; q < 3; q++) {
        snprintf(p, sizeof p, "%s/images_%d", scene, ks[q]);
        assert_int_equal(count_dir(p), 24);
        snprintf(p, sizeof p, "%s/images_%d/rgba_00000.png", scene, ks[q]);
        int w, h, c;
        assert_int_equal(img_probe(p, &w, &h, &c), 0);
        assert_int_equal(w, 384 / ks[q]);
    }
    snprintf(p, sizeof p, "%s/colmap/sparse/0", scene);
    assert_true(cn_is_dir(p));
    snprintf(p, sizeof p, "%s/prepare.log", scene);
    assert_true(cn_file_exists(p));
    /* the cameras are the synth's own (pixel-accurate SIFT on 256 px renders) */
    assert_true(check_poses(scene, syn, 0.01, 1.0) == reg);
    /* the command it prints: the capture config (a path that opens from here), a run of the
     * scene's own, the resolution explicit (384 px: the images' own) */
    char *line = strstr(out, "train it with: clnerf train ");
    assert_non_null(line);
    char cmd[2048];
    snprintf(cmd, sizeof cmd, "%.*s", (int)strcspn(line + 22, "\n"), line + 22);
    print_message("prepare's next step: clnerf %s\n", cmd);
    char cfg[1024] = "", want[1024];
    const char *c = strstr(cmd, " --config ");
    assert_non_null(c);
    sscanf(c + 10, "%1023s", cfg);
    assert_true(strlen(cfg) >= strlen("configs/capture_ngp.txt"));
    assert_string_equal(cfg + strlen(cfg) - strlen("configs/capture_ngp.txt"), "configs/capture_ngp.txt");
    assert_true(cn_file_exists(cfg));
    snprintf(want, sizeof want, "train --data %s --config ", scene);
    assert_true(strncmp(cmd, want, strlen(want)) == 0);
    assert_non_null(strstr(cmd, " --out runs/scene_photos --downscale 1"));
    assert_non_null(strstr(out, "the images are 384x384; --downscale 1: 384x384, 2: 192x192, 4: 96x96, 8: 48x48."));
    /* and the scene trains with it (a few steps, into the test's own run directory) and renders */
    char r[900];
    snprintf(r, sizeof r, "%s/run_photos", th_tmpdir());
    assert_int_equal(run("%s --out %s --N_rand 512 --iters 5 --i_print 1000", cmd, r), 0);
    assert_non_null(strstr(out, "(transforms)"));
    assert_non_null(strstr(out, "384x384"));
    assert_int_equal(run("render --run %s --split test --max-views 1 --downscale 8", r), 0);
}

/* The views ordered by azimuth as a camera moving around the scene would see them. */
static int make_video(const char *video) {
    Scene s;
    load(syn, &s);
    int n = s.ncam, *ord = cn_malloc(sizeof(int) * (size_t)n);
    double *az = cn_malloc(sizeof(double) * (size_t)n);
    for (int i = 0; i < n; i++) {
        ord[i] = i;
        az[i] = atan2(s.cams[i].c2w_orig[7], s.cams[i].c2w_orig[3]);
    }
    for (int i = 1; i < n; i++)
        for (int k = i; k > 0 && az[ord[k]] < az[ord[k - 1]]; k--) { int x = ord[k]; ord[k] = ord[k - 1]; ord[k - 1] = x; }
    char dir[800];
    snprintf(dir, sizeof dir, "%s/video_frames", th_tmpdir());
    int rc = sh("mkdir -p '%s'", dir);
    for (int i = 0; i < n && !rc; i++) rc = sh("cp '%s' '%s/f_%03d.png'", s.cams[ord[i]].file, dir, i);
    if (!rc) rc = sh("ffmpeg -v error -y -framerate 8 -i '%s/f_%%03d.png' -pix_fmt yuv420p -c:v libx264 -crf 12 '%s'", dir, video);
    free(ord);
    free(az);
    scene_free(&s);
    return rc;
}

static void test_prepare_video(void **state) {
    (void)state;
    NEED(have_colmap, "colmap");
    NEED(have_ffmpeg, "ffmpeg");
    char video[800], scene[800], p[900];
    snprintf(video, sizeof video, "%s/orbit.mp4", th_tmpdir());
    snprintf(scene, sizeof scene, "%s/scene_video", th_tmpdir());
    assert_int_equal(make_video(video), 0);
    assert_int_equal(run("prepare --video %s --frames 16 --out %s --camera-model pinhole --matcher exhaustive", video, scene), 0);
    assert_non_null(strstr(out, "[1/5] frames"));
    assert_non_null(strstr(out, "16 frames (the sharpest of"));
    snprintf(p, sizeof p, "%s/images", scene);
    assert_int_equal(count_dir(p), 16);
    snprintf(p, sizeof p, "%s/transforms.json", scene);
    json_error_t e;
    json_t *j = json_load_file(p, 0, &e);
    if (!j) fail_msg("%s: %s", p, e.text);
    json_t *fr = json_object_get(j, "frames");
    assert_true(json_array_size(fr) >= 8);
    assert_true(json_number_value(json_object_get(json_array_get(fr, 0), "sharpness")) > 0);
    json_decref(j);
}

static void test_prepare_bad_input(void **state) {
    (void)state;
    char scene[800], d[800], p[900];
    snprintf(scene, sizeof scene, "%s/scene_bad", th_tmpdir());
    assert_int_equal(run("prepare --out %s", scene), 2);
    assert_non_null(strstr(out, "--images DIR or --video FILE"));
    assert_int_equal(run("prepare --images %s --video x.mp4 --out %s", imgs, scene), 2);
    assert_int_equal(run("prepare --images %s", imgs), 2);
    assert_non_null(strstr(out, "--out SCENE is required"));
    assert_int_equal(run("prepare --images %s --out %s", imgs, syn), 2); /* exists */
    assert_non_null(strstr(out, "already exists"));
    assert_int_equal(run("prepare --images %s --out %s --camera-model fisheye9", imgs, scene), 2);
    /* no COLMAP on PATH: the message names the Debian package */
    const char *path = getenv("PATH");
    char saved[4096];
    snprintf(saved, sizeof saved, "%s", path ? path : "/usr/bin:/bin");
    setenv("PATH", "/nonexistent", 1);
    int rc = run("prepare --images %s --out %s", imgs, scene);
    setenv("PATH", saved, 1);
    assert_int_equal(rc, 2);
    assert_non_null(strstr(out, "Debian package colmap"));
    NEED(have_colmap, "colmap");
    /* no images; a garbage image; mixed sizes */
    snprintf(d, sizeof d, "%s/no_images", th_tmpdir());
    assert_int_equal(sh("mkdir -p '%s' && echo hi > '%s/readme.txt'", d, d), 0);
    assert_int_equal(run("prepare --images %s --out %s", d, scene), 2);
    assert_non_null(strstr(out, "no images"));
    assert_int_equal(run("prepare --images %s/nope --out %s", d, scene), 2);
    snprintf(d, sizeof d, "%s/garbage", th_tmpdir());
    assert_int_equal(sh("mkdir -p '%s' && cp '%s'/rgba_0000[0-3].png '%s'/ && echo junk > '%s/zz.jpg'", d, imgs, d, d), 0);
    assert_int_equal(run("prepare --images %s --out %s", d, scene), 2);
    assert_non_null(strstr(out, "zz.jpg"));
    snprintf(d, sizeof d, "%s/mixed", th_tmpdir());
    assert_int_equal(sh("mkdir -p '%s' && cp '%s'/rgba_0000[0-3].png '%s'/", d, imgs, d), 0);
    float px[3 * 16 * 8] = {0};
    snprintf(p, sizeof p, "%s/small.png", d);
    assert_int_equal(img_write_png(p, 16, 8, 3, px), 0);
    assert_int_equal(run("prepare --images %s --out %s", d, scene), 2);
    assert_non_null(strstr(out, "one size"));
    nothing_left(scene);
    /* an unreadable video */
    if (have_ffmpeg) {
        snprintf(p, sizeof p, "%s/broken.mp4", th_tmpdir());
        assert_int_equal(sh("head -c 5000 /dev/urandom > '%s'", p), 0);
        assert_int_equal(run("prepare --video %s --out %s", p, scene), 2);
        assert_non_null(strstr(out, "not a readable video"));
        assert_int_equal(run("prepare --video %s/none.mp4 --out %s", th_tmpdir(), scene), 2);
        nothing_left(scene);
    }
}

/* Noise: nothing to match. Exit 1, what to try, no scene, the log beside it. */
static void test_prepare_too_few_registered(void **state) {
    (void)state;
    NEED(have_colmap, "colmap");
    char d[800], scene[800], p[900];
    snprintf(d, sizeof d, "%s/noise", th_tmpdir());
    snprintf(scene, sizeof scene, "%s/scene_noise", th_tmpdir());
    assert_int_equal(sh("mkdir -p '%s'", d), 0);
    float *px = cn_malloc(sizeof(float) * 3 * 128 * 128);
    for (int i = 0; i < 4; i++) {
        th_fill_uniform(px, 3 * 128 * 128, 100 + (uint32_t)i, 0, 1);
        snprintf(p, sizeof p, "%s/noise_%d.png", d, i);
        assert_int_equal(img_write_png(p, 128, 128, 3, px), 0);
    }
    free(px);
    assert_int_equal(run("prepare --images %s --out %s", d, scene), 1);
    assert_non_null(strstr(out, "registered only"));
    assert_non_null(strstr(out, "try"));
    nothing_left(scene);
    snprintf(p, sizeof p, "%s.log", scene);
    assert_true(cn_file_exists(p));
}

/* SIGINT in the middle: exit 1, no scene, no temporary directory. */
static void test_prepare_interrupted(void **state) {
    (void)state;
    NEED(have_colmap, "colmap");
    char scene[800];
    snprintf(scene, sizeof scene, "%s/scene_interrupted", th_tmpdir());
    const char *bin = getenv("CLNERF_BIN");
    if (!bin) bin = "./clnerf";
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        int fd = open("/dev/null", O_WRONLY);
        if (fd >= 0) { dup2(fd, 1); dup2(fd, 2); }
        execl(bin, bin, "prepare", "--images", imgs, "--out", scene, (char *)NULL);
        _exit(127);
    }
    /* wait until COLMAP is at work (its database exists), then interrupt */
    char db[900];
    snprintf(db, sizeof db, "%s.tmp.%ld/colmap/database.db", scene, (long)pid);
    for (int i = 0; i < 600 && !cn_file_exists(db); i++) usleep(50000);
    assert_true(cn_file_exists(db));
    usleep(300000);
    kill(pid, SIGINT);
    int st = 0;
    assert_int_equal(waitpid(pid, &st, 0), pid);
    assert_true(WIFEXITED(st));
    assert_int_equal(WEXITSTATUS(st), 1);
    nothing_left(scene);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_prepare_photos),
        cmocka_unit_test(test_prepare_video),
        cmocka_unit_test(test_prepare_bad_input),
        cmocka_unit_test(test_prepare_too_few_registered),
        cmocka_unit_test(test_prepare_interrupted),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
