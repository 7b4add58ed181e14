/* prepare.c - `clnerf prepare`: photos (--images DIR) or a video (--video FILE) to a
 * scene: frames (video), COLMAP feature extraction, matching and mapping on the CPU,
 * then transforms.json + images/ + images_2/4/8/ (src/prepare/). Everything is built
 * in OUT.tmp.<pid> and renamed to OUT at the end. */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "../cli/opt.h"
#include "../img/image.h"
#include "../prepare/prepare.h"
#include "../util/util.h"
#include "cmd.h"

typedef struct PrepOpts {
    char images[OPT_STRLEN], video[OPT_STRLEN], out[OPT_STRLEN], matcher[OPT_STRLEN], camera_model[OPT_STRLEN];
    int frames, max_size, features, overlap, keep_database, refine_pp;
    double map_again;
} PrepOpts;

#define PO PrepOpts
static const OptDef prep_defs[] = {
    OPT_S(PO, images, "images", "", "a directory of photos (.jpg, .jpeg, .png)"),
    OPT_S(PO, video, "video", "", "a video file (frames are taken with ffmpeg)"),
    OPT_I(PO, frames, "frames", "100", 3, 100000, "with --video: frames to keep (the sharpest of each stretch)"),
    OPT_S(PO, out, "out", "", "the scene directory to write (must not exist)"),
    OPT_S(PO, matcher, "matcher", "auto", "COLMAP matcher: exhaustive, sequential, or auto (sequential for a video, "
          "exhaustive for photos)"),
    OPT_I(PO, overlap, "overlap", "12", 1, 1000, "sequential matcher: each image is matched with this many next ones"),
    OPT_S(PO, camera_model, "camera-model", "opencv", "lens model COLMAP fits: opencv, opencv_fisheye or pinhole"),
    OPT_I(PO, max_size, "max-size", "1024", 64, 16384, "longest image side COLMAP extracts features at (poses and "
          "intrinsics stay at full size)"),
    OPT_I(PO, features, "features", "2048", 64, 65536, "SIFT features per image at most"),
    OPT_B(PO, refine_pp, "refine-principal-point", "true", "a last bundle adjustment that also refines the principal "
          "point (as nerfstudio); the mapper keeps it at the image centre"),
    OPT_F(PO, map_again, "map-again-below", "0.8", 0, 1, "map a second time (another start) when fewer than this "
          "share of the images register, and keep the larger model (0: never)"),
    OPT_B(PO, keep_database, "keep-database", "false", "keep COLMAP's database.db in OUT/colmap"),
    OPT_END,
};
static PrepOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"prepare options", prep_defs, &g_o, g_given}};

void help_prepare(FILE *f) {
    opt_help(f,
             "usage: clnerf prepare --images DIR | --video FILE [--frames N] --out SCENE\n"
             "                      [--matcher exhaustive|sequential] [--camera-model opencv|opencv_fisheye|pinhole]\n"
             "                      [--max-size PX] [--features N]\n"
             "Recovers the cameras of a capture with COLMAP (Debian package colmap; CPU SIFT) and, for a video,\n"
             "picks frames with ffmpeg (Debian package ffmpeg). Writes SCENE/transforms.json (nerfstudio fields:\n"
             "camera_model, fl_x fl_y cx cy w h, k1 k2 p1 p2 or k1..k4, frames; oriented and scaled as instant-ngp's\n"
             "colmap2nerf, the transform in applied_transform/applied_scale), SCENE/images/, images_2/4/8/,\n"
             "SCENE/colmap/sparse/0 and SCENE/prepare.log. Exit 1 when COLMAP registers fewer than 3 or under\n"
             "half of the images; an interrupted run leaves no SCENE.",
             groups, 1);
}

// ---------------------------------------------------------------------------
// what to do next

/* A file of clnerf's configs/ directory beside the binary (the source tree: ./clnerf at
 * its root, build dirs below it; or PREFIX/share/clnerf/configs for PREFIX/bin/clnerf), as
 * a path to type: relative when under the current directory, else absolute. NULL when
 * there is none (the binary was copied elsewhere). */
static const char *shipped_config(const char *name, char *buf, size_t n) {
    char exe[4096], cwd[4096], cand[4200], real[4096];
    ssize_t len = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (len <= 0) return NULL;
    exe[len] = 0;
    char *sl = strrchr(exe, '/');
    if (!sl) return NULL;
    *sl = 0;
    const char *rel[] = {"configs", "../configs", "../share/clnerf/configs"};
    for (size_t i = 0; i < sizeof rel / sizeof rel[0]; i++) {
        snprintf(cand, sizeof cand, "%s/%s/%s", exe, rel[i], name);
        if (!cn_file_exists(cand) || !realpath(cand, real)) continue;
        size_t cl = getcwd(cwd, sizeof cwd) ? strlen(cwd) : 0;
        if (cl > 1 && !strncmp(real, cwd, cl) && real[cl] == '/') snprintf(buf, n, "%s", real + cl + 1);
        else snprintf(buf, n, "%s", real);
        return buf;
    }
    return NULL;
}

/* The command that trains the scene: configs/capture_ngp.txt, a run directory of its own,
 * and the resolution as an explicit --downscale (the config leaves it to the user): the
 * images' own size unless their long side is over 1920 px, and what each size costs. */
static void print_next_step(const char *scene, const char *image) {
    char p[2 * OPT_STRLEN], cfgp[4096], name[OPT_STRLEN];
    int w = 0, h = 0, c = 0;
    snprintf(p, sizeof p, "%s/images/%s", scene, image);
    if (img_probe(p, &w, &h, &c) != 0) cn_errclear();
    int k = 1;
    while (k < 8 && (w > h ? w : h) / k > 1920 && w % (2 * k) == 0 && h % (2 * k) == 0) k *= 2;
    snprintf(name, sizeof name, "%s", scene);
    const char *base = strrchr(name, '/') ? strrchr(name, '/') + 1 : name;
    const char *cfg = shipped_config("capture_ngp.txt", cfgp, sizeof cfgp);
    if (cfg) printf("train it with: clnerf train --data %s --config %s --out runs/%s --downscale %d\n", scene, cfg, base, k);
    else printf("train it with: clnerf train --data %s --model ngp --out runs/%s --downscale %d   (or with --config "
                "configs/capture_ngp.txt of clnerf's sources: not found beside this binary)\n", scene, base, k);
    if (w <= 0) return;
    char sizes[512] = "";
    for (int f = 1; f <= 8; f *= 2) /* the factors the loader takes: both sides divisible */
        if (w % f == 0 && h % f == 0)
            snprintf(sizes + strlen(sizes), sizeof sizes - strlen(sizes), "%s%d: %dx%d", f > 1 ? ", " : "", f, w / f, h / f);
    printf("  the images are %dx%d; --downscale %s. A step takes the same time at any size; the memory and the time a "
           "test view renders are 1/4 at each halving (instant-ngp's fox on 2 cores: about 25 s a view at 1080x1920, "
           "1.2 s at 270x480)\n", w, h, sizes);
}

/* Fewer than --map-again-below of the nin images registered: the mapper runs again. */
static int map_again_due(int registered, int nin) { return (double)registered < g_o.map_again * nin; }

static int is_image(const char *name) {
    const char *dot = strrchr(name, '.');
    return name[0] != '.' && dot &&
           (!strcasecmp(dot, ".jpg") || !strcasecmp(dot, ".jpeg") || !strcasecmp(dot, ".png"));
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

/* The image files of dir, sorted. */
static char **list_images(const char *dir, int *n) {
    *n = 0;
    DIR *d = opendir(dir);
    if (!d) return NULL;
    char **v = NULL;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        if (!is_image(e->d_name)) continue;
        v = cn_realloc(v, sizeof *v * (size_t)(*n + 1));
        v[(*n)++] = cn_strdup(e->d_name);
    }
    closedir(d);
    if (*n) qsort(v, (size_t)*n, sizeof *v, cmp_str);
    return v;
}

static void free_list(char **v, int n) {
    for (int i = 0; i < n; i++) free(v[i]);
    free(v);
}

/* Hard link, else a byte copy. */
static int link_or_copy(const char *src, const char *dst) {
    if (link(src, dst) == 0) return 0;
    size_t len;
    char *b = cn_read_file(src, &len);
    if (!b) return CN_EINPUT;
    FILE *f = fopen(dst, "wb");
    int ok = f && fwrite(b, 1, len, f) == len;
    if (f && fclose(f) != 0) ok = 0;
    free(b);
    return ok ? 0 : cn_err(CN_ERUNTIME, "%s: cannot write: %s", dst, strerror(errno));
}

// ---------------------------------------------------------------------------
// COLMAP's progress lines

typedef struct {
    PrepBar *bar;
    int kind; /* 0 features, 1 exhaustive, 2 sequential, 3 mapper */
    long n;
    long registered;
} ColmapLine;

static void colmap_line(const char *line, void *arg) {
    ColmapLine *c = arg;
    long a, b, i, j;
    if (c->kind == 0 && sscanf(line, "Processed file [%ld/%ld]", &a, &b) == 2) prep_bar_set(c->bar, a);
    else if (c->kind == 1 && sscanf(line, "Matching block [%ld/%ld, %ld/%ld]", &i, &a, &j, &b) == 4)
        prep_bar_set(c->bar, (i - 1) * b + j);
    else if (c->kind == 2 && sscanf(line, "Matching image [%ld/%ld]", &a, &b) == 2) prep_bar_set(c->bar, a);
    else if (c->kind == 3 && sscanf(line, "Registering image #%ld (%ld)", &a, &b) == 2) {
        c->registered = b;
        prep_bar_set(c->bar, b);
    }
}

/* The last few lines of the log, for an error message. */
static void log_tail(const char *path, char *out, size_t n) {
    size_t len;
    out[0] = 0;
    char *b = cn_read_file(path, &len);
    if (!b) { cn_errclear(); return; }
    size_t at = len, lines = 0;
    while (at > 0 && lines < 4) if (b[--at] == '\n') lines++;
    snprintf(out, n, "%s", b + at);
    for (char *p = out; *p; p++) if (*p == '\n') *p = ' ';
    free(b);
}

static int fail_tool(const char *what, int rc, const char *logpath) {
    char tail[600];
    log_tail(logpath, tail, sizeof tail);
    if (prep_interrupted()) return cn_err(CN_ERUNTIME, "prepare: interrupted during %s; nothing was written", what);
    return cn_err(CN_ERUNTIME, "prepare: COLMAP %s failed (exit %d): %s (full output in the log)", what, rc, tail);
}

/* Registered images, points and mean reprojection error of a model, from COLMAP's
 * model_analyzer. */
static int analyze(const char *colmap, const char *model, int *reg, int *points, double *err) {
    char out[16384];
    char *av[] = {(char *)colmap, "model_analyzer", "--path", (char *)model, NULL};
    int rc = prep_capture(av, out, sizeof out);
    *reg = 0; *points = 0; *err = -1;
    const char *p;
    if ((p = strstr(out, "Registered images:"))) *reg = atoi(p + 18);
    if ((p = strstr(out, "Points:"))) *points = atoi(p + 7);
    if ((p = strstr(out, "Mean reprojection error:"))) *err = atof(p + 24);
    return rc;
}

// ---------------------------------------------------------------------------

int cmd_prepare(int argc, char **argv) {
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_prepare);
    /* --out scenes/mine/ is scenes/mine (else the work directory OUT.tmp.PID would lie inside OUT) */
    for (size_t l = strlen(g_o.out); l > 1 && g_o.out[l - 1] == '/'; l--) g_o.out[l - 1] = 0;
    int video = g_o.video[0] != 0, rc = 0;
    const char *cm = !strcmp(g_o.camera_model, "opencv") ? "OPENCV"
                     : !strcmp(g_o.camera_model, "opencv_fisheye") ? "OPENCV_FISHEYE"
                     : !strcmp(g_o.camera_model, "pinhole") ? "PINHOLE" : NULL;
    const char *matcher = !strcmp(g_o.matcher, "auto") ? (video ? "sequential" : "exhaustive") : g_o.matcher;
    char colmap[1024], ffmpeg[1024], ffprobe[1024];
    if (video == (g_o.images[0] != 0)) rc = cn_err(CN_EINPUT, "command line: give --images DIR or --video FILE (one of them)");
    else if (!g_o.out[0]) rc = cn_err(CN_EINPUT, "command line: --out SCENE is required");
    else if (!cm) rc = cn_err(CN_EINPUT, "--camera-model: '%s' is not opencv, opencv_fisheye or pinhole", g_o.camera_model);
    else if (strcmp(matcher, "exhaustive") && strcmp(matcher, "sequential"))
        rc = cn_err(CN_EINPUT, "--matcher: '%s' is not exhaustive, sequential or auto", g_o.matcher);
    else if (cn_file_exists(g_o.out) || cn_is_dir(g_o.out))
        rc = cn_err(CN_EINPUT, "--out: %s already exists: remove it or choose another directory", g_o.out);
    else if (!prep_which("colmap", colmap, sizeof colmap))
        rc = cn_err(CN_EINPUT, "prepare: COLMAP is not installed (the Debian package colmap: apt-get install colmap)");
    else if (video && (!prep_which("ffmpeg", ffmpeg, sizeof ffmpeg) || !prep_which("ffprobe", ffprobe, sizeof ffprobe)))
        rc = cn_err(CN_EINPUT, "prepare: ffmpeg is not installed (the Debian package ffmpeg: apt-get install ffmpeg)");
    else if (!video && !cn_is_dir(g_o.images))
        rc = cn_err(CN_EINPUT, "--images: %s: no such directory", g_o.images);
    if (rc) { cn_report(); return rc; }

    /* the input images, checked before anything is written */
    int nin = 0;
    char **names = NULL;
    if (!video) {
        names = list_images(g_o.images, &nin);
        if (nin == 0) {
            cn_err(CN_EINPUT, "--images: %s: no images (.jpg, .jpeg, .png) in it", g_o.images);
            cn_report();
            return CN_EINPUT;
        }
        int w0 = 0, h0 = 0;
        for (int i = 0; i < nin && !rc; i++) {
            char p[2048];
            int w, h, c;
            if ((rc = img_probe(cn_path_join(p, sizeof p, g_o.images, names[i]), &w, &h, &c)) != 0) break;
            if (i == 0) { w0 = w; h0 = h; }
            else if (w != w0 || h != h0)
                rc = cn_err(CN_EINPUT, "%s: %dx%d, but %s is %dx%d (one camera: all images must have one size)", p, w, h,
                            names[0], w0, h0);
        }
        if (rc) { free_list(names, nin); cn_report(); return rc; }
    }

    char tmp[OPT_STRLEN + 64], sub[OPT_STRLEN + 128], logpath[OPT_STRLEN + 128], db[OPT_STRLEN + 128];
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld", g_o.out, (long)getpid());
    prep_rm_tree(tmp);
    prep_signals_install();
    double tstart = cn_now();
    int nst = video ? 5 : 4, st = 0;
    PrepStats ps;
    memset(&ps, 0, sizeof ps);
    ps.matcher = matcher;
    ps.camera_model = cm;
    ps.max_size = g_o.max_size;
    ps.features = g_o.features;
    double *sharp = NULL;
    FILE *log = NULL;
    char images_dir[OPT_STRLEN + 128];
    cn_path_join(images_dir, sizeof images_dir, tmp, "images");
    if ((rc = cn_mkdirs(images_dir)) != 0 || (rc = cn_mkdirs(cn_path_join(sub, sizeof sub, tmp, "colmap/sparse"))) != 0)
        goto fail;
    cn_path_join(logpath, sizeof logpath, tmp, "prepare.log");
    log = fopen(logpath, "w");
    if (!log) { rc = cn_err(CN_ERUNTIME, "%s: cannot create: %s", logpath, strerror(errno)); goto fail; }

    /* 1. frames or images */
    double t = cn_now();
    if (video) {
        PrepBar bar;
        prep_bar_start(&bar, "frames", ++st, nst, 1000);
        sharp = cn_calloc((size_t)g_o.frames, sizeof *sharp);
        int got = prep_video_frames(ffmpeg, ffprobe, g_o.video, g_o.frames, 4, images_dir, tmp, log, sharp, &bar);
        if (got < 0) { rc = -got; goto fail; }
        names = list_images(images_dir, &nin);
        ps.sharpness = sharp;
    } else {
        for (int i = 0; i < nin && !rc; i++) {
            char src[2048], dst[2048];
            cn_path_join(src, sizeof src, g_o.images, names[i]);
            rc = link_or_copy(src, cn_path_join(dst, sizeof dst, images_dir, names[i]));
        }
        if (rc) goto fail;
    }
    ps.names = names;
    ps.nnames = nin;
    ps.total = nin;
    ps.seconds[0] = cn_now() - t;

    /* COLMAP 3.8 names its CPU switches SiftExtraction/SiftMatching.use_gpu; 3.13+ renamed
     * them FeatureExtraction/FeatureMatching and rejects the old names */
    char help[1 << 16];
    char *hv[] = {colmap, "feature_extractor", "--help", NULL};
    prep_capture(hv, help, sizeof help);
    int newnames = strstr(help, "FeatureExtraction.use_gpu") != NULL;
    fprintf(log, "COLMAP option names: %s\n", newnames ? "3.13+ (FeatureExtraction/FeatureMatching)" : "3.8 (SiftExtraction/SiftMatching)");
    const char *ext_gpu = newnames ? "--FeatureExtraction.use_gpu" : "--SiftExtraction.use_gpu";
    const char *mat_gpu = newnames ? "--FeatureMatching.use_gpu" : "--SiftMatching.use_gpu";
    cn_path_join(db, sizeof db, tmp, "colmap/database.db");
    char maxsz[32], nfeat[32], ovl[32], blk[32];
    snprintf(maxsz, sizeof maxsz, "%d", g_o.max_size);
    snprintf(nfeat, sizeof nfeat, "%d", g_o.features);
    snprintf(ovl, sizeof ovl, "%d", g_o.overlap);
    snprintf(blk, sizeof blk, "%d", nin > 100 ? 25 : 10);

    /* 2. features */
    t = cn_now();
    {
        PrepBar bar;
        prep_bar_start(&bar, "features", ++st, nst, nin);
        ColmapLine cl = {&bar, 0, nin, 0};
        char *av[] = {colmap, "feature_extractor", "--database_path", db, "--image_path", images_dir,
                      "--ImageReader.single_camera", "1", "--ImageReader.camera_model", (char *)cm,
                      (char *)ext_gpu, "0", "--SiftExtraction.max_image_size", maxsz,
                      "--SiftExtraction.max_num_features", nfeat, NULL};
        rc = prep_exec(av, log, colmap_line, &cl);
        if (rc) { rc = fail_tool("feature extraction", rc, logpath); goto fail; }
        char s[64];
        snprintf(s, sizeof s, "%d images at most %d px, up to %d features each", nin, g_o.max_size, g_o.features);
        prep_bar_end(&bar, s);
    }
    ps.seconds[1] = cn_now() - t;

    /* 3. matching */
    t = cn_now();
    {
        int seq = !strcmp(matcher, "sequential");
        long nb = (nin + atoi(blk) - 1) / atoi(blk);
        PrepBar bar;
        prep_bar_start(&bar, "matching", ++st, nst, seq ? nin : nb * nb);
        ColmapLine cl = {&bar, seq ? 2 : 1, nin, 0};
        char *ex[] = {colmap, "exhaustive_matcher", "--database_path", db, (char *)mat_gpu, "0",
                      "--ExhaustiveMatching.block_size", blk, NULL};
        char *sq[] = {colmap, "sequential_matcher", "--database_path", db, (char *)mat_gpu, "0",
                      "--SequentialMatching.overlap", ovl, NULL};
        rc = prep_exec(seq ? sq : ex, log, colmap_line, &cl);
        if (rc) { rc = fail_tool("matching", rc, logpath); goto fail; }
        char s[96];
        snprintf(s, sizeof s, "%.20s matcher", matcher);
        prep_bar_end(&bar, s);
    }
    ps.seconds[2] = cn_now() - t;

    /* 4. mapping: the largest of the models it makes becomes colmap/sparse/0. COLMAP's
     * matches differ from run to run (its RANSAC is not seeded), and now and then the mapper
     * grows a model whose shared focal length collapses and which holds only part of the
     * images (the synth photos, nearly planar: about one run in eight, 16 of 24 registered at
     * a focal of 95-113 px against 466). The mapper is deterministic on one database, so a
     * second try changes its start: when fewer than --map-again-below of the images register,
     * it maps again with a lower initial triangulation angle (8 degrees; COLMAP's default
     * 16), which gave the full model on each of four such databases, and the larger
     * model is kept. */
    t = cn_now();
    {
        char sparse[2][OPT_STRLEN + 128];
        int best = -1, best_try = 0, tries = 0;
        for (int tr = 0; tr < 2; tr++) {
            if (tr == 1 && !map_again_due(ps.registered, nin)) break;
            cn_path_join(sparse[tr], sizeof sparse[tr], tmp, tr ? "colmap/mapped_again" : "colmap/mapped");
            if ((rc = cn_mkdirs(sparse[tr])) != 0) goto fail;
            PrepBar bar;
            prep_bar_start(&bar, tr ? "mapping again" : "mapping", tr ? st : ++st, nst, nin);
            ColmapLine cl = {&bar, 3, nin, 0};
            char *av[] = {colmap, "mapper", "--database_path", db, "--image_path", images_dir, "--output_path",
                          sparse[tr], "--Mapper.ba_global_function_tolerance", "0.000001",
                          tr ? "--Mapper.init_min_tri_angle" : NULL, "8", NULL}; /* the first run's argv ends at that NULL */
            if (tr) fprintf(log, "mapping again (%d of %d images registered, under --map-again-below %g): initial "
                            "triangulation angle 8 degrees\n", ps.registered, nin, g_o.map_again);
            int mrc = prep_exec(av, log, colmap_line, &cl);
            tries++;
            if (mrc && prep_interrupted()) { rc = fail_tool("mapping", mrc, logpath); goto fail; }
            /* a mapper that found nothing to start from fails: that is 0 registered, below */
            for (int k = 0; k < 100; k++) {
                char m[OPT_STRLEN + 160];
                snprintf(m, sizeof m, "%s/%d", sparse[tr], k);
                if (!cn_is_dir(m)) break;
                int reg, pts;
                double err;
                analyze(colmap, m, &reg, &pts, &err);
                fprintf(log, "try %d, model %d: %d images registered, %d points, mean reprojection error %.3f px\n",
                        tr + 1, k, reg, pts, err);
                if (reg > ps.registered) { ps.registered = reg; ps.points = pts; ps.reproj_px = err; best = k; best_try = tr; }
            }
            char s[160];
            snprintf(s, sizeof s, "%d of %d images registered%s", ps.registered, nin,
                     tr == 0 && map_again_due(ps.registered, nin) ? ": mapping again" : "");
            prep_bar_end(&bar, s);
        }
        ps.map_tries = tries;
        if (ps.registered < 3 || 2 * ps.registered < nin) {
            rc = cn_err(CN_ERUNTIME,
                        "prepare: COLMAP registered only %d of the %d images: try --matcher exhaustive, a larger "
                        "--max-size or more --features, %sand photos with more overlap and texture (COLMAP's output: %s.log)",
                        ps.registered, nin, video ? "more --frames, " : "", g_o.out);
            goto fail;
        }
        char from[OPT_STRLEN + 160], to[OPT_STRLEN + 160];
        snprintf(from, sizeof from, "%s/%d", sparse[best_try], best);
        cn_path_join(to, sizeof to, tmp, "colmap/sparse/0");
        /* a last bundle adjustment that also refines the principal point (as nerfstudio's
         * ns-process-data): the mapper keeps it at the image centre */
        char *ba[] = {colmap, "bundle_adjuster", "--input_path", from, "--output_path", to,
                      "--BundleAdjustment.refine_principal_point", "1", NULL};
        if ((rc = cn_mkdirs(to)) != 0) goto fail;
        int brc = g_o.refine_pp ? prep_exec(ba, log, NULL, NULL) : 1;
        if (prep_interrupted()) { rc = fail_tool("bundle adjustment", brc, logpath); goto fail; }
        if (brc == 0) {
            analyze(colmap, to, &ps.registered, &ps.points, &ps.reproj_px);
        } else { /* keep the mapper's model */
            if (g_o.refine_pp) fprintf(log, "bundle_adjuster failed (exit %d): the mapper's model is kept\n", brc);
            prep_rm_tree(to);
            if (rename(from, to) != 0) { rc = cn_err(CN_ERUNTIME, "%s: cannot move to %s: %s", from, to, strerror(errno)); goto fail; }
        }
        for (int tr = 0; tr < tries; tr++) prep_rm_tree(sparse[tr]);
        fprintf(log, "kept: try %d, %d of %d images registered, %d points, mean reprojection error %.2f px\n",
                best_try + 1, ps.registered, nin, ps.points, ps.reproj_px);
    }
    ps.seconds[3] = cn_now() - t;

    /* 5. the scene */
    t = cn_now();
    {
        PrepBar bar;
        prep_bar_start(&bar, "writing", ++st, nst, nin);
        if ((rc = prep_write_transforms(tmp, &ps)) != 0) goto fail;
        if ((rc = prep_downscales(tmp, names, nin, &bar)) != 0) goto fail;
        prep_bar_end(&bar, "transforms.json, images_2/4/8");
    }
    ps.seconds[4] = cn_now() - t;
    if (!g_o.keep_database) unlink(db);
    fprintf(log, "seconds: frames %.1f, features %.1f, matching %.1f, mapping %.1f, writing %.1f\n", ps.seconds[0],
            ps.seconds[1], ps.seconds[2], ps.seconds[3], ps.seconds[4]);
    fclose(log);
    log = NULL;
    if (prep_interrupted()) { rc = cn_err(CN_ERUNTIME, "prepare: interrupted; nothing was written"); goto fail; }
    if (rename(tmp, g_o.out) != 0) {
        rc = cn_err(CN_ERUNTIME, "%s: cannot move to %s: %s", tmp, g_o.out, strerror(errno));
        goto fail;
    }
    {   /* the rename is durable once the parent directory is synced */
        char parent[OPT_STRLEN];
        snprintf(parent, sizeof parent, "%s", g_o.out);
        char *sl = strrchr(parent, '/');
        if (sl) *sl = 0;
        else snprintf(parent, sizeof parent, ".");
        int fd = open(parent, O_RDONLY);
        if (fd >= 0) { (void)fsync(fd); close(fd); }
    }
    printf("prepare: %d of %d images registered, mean reprojection error %.2f px, %d points, in %.0f s; scene in %s\n",
           ps.registered, nin, ps.reproj_px, ps.points, cn_now() - tstart, g_o.out);
    print_next_step(g_o.out, names[0]);
    free_list(names, nin);
    free(sharp);
    return 0;
fail:
    if (log) fclose(log);
    if (rc == CN_ERUNTIME || prep_interrupted()) {
        /* keep the log beside OUT for a look at what COLMAP said */
        char keep[OPT_STRLEN + 16];
        snprintf(keep, sizeof keep, "%s.log", g_o.out);
        if (cn_file_exists(logpath)) rename(logpath, keep);
    }
    prep_rm_tree(tmp);
    free_list(names, nin);
    free(sharp);
    cn_report();
    return rc ? rc : CN_ERUNTIME;
}
