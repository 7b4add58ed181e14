/* render.c - `clnerf render`: novel views of a trained run (a dataset split or a
 * camera path) with depth (EXR + colour-mapped PNG), opacity and comparison sheets;
 * or exactly the rays of a JSON file, written back as JSON. */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../cli/opt.h"
#include "../img/image.h"
#include "../mpi/par.h"
#include "../mpi/views.h"
#include "../render/render.h"
#include "../splat/splat_model.h"
#include "../train/train.h"
#include "../util/util.h"
#include "cmd.h"

typedef struct RenderOpts {
    char run[OPT_STRLEN], split[OPT_STRLEN], out[OPT_STRLEN], path[OPT_STRLEN], device[OPT_STRLEN];
    char data[OPT_STRLEN], depth_kind[OPT_STRLEN], colormap[OPT_STRLEN], rays[OPT_STRLEN], json[OPT_STRLEN];
    char poses[OPT_STRLEN], splats[OPT_STRLEN], bg[OPT_STRLEN];
    int every, frames, chunk, max_views, downscale;
} RenderOpts;

#define RO RenderOpts
static const OptDef render_defs[] = {
    OPT_S(RO, run, "run", "", "run directory written by clnerf train (or --splats)"),
    OPT_S(RO, splats, "splats", "", "render this 3D Gaussian splatting .ply (the reference's layout, in its dataset's world) "
          "instead of a run: with --data DIR, --poses FILE or --path FILE.json"),
    OPT_S(RO, bg, "bg", "auto", "with --splats: the background, auto (white for Blender scenes, else black), white, black "
          "or R,G,B"),
    OPT_S(RO, split, "split", "test", "dataset split to render: test, val or train"),
    OPT_I(RO, every, "every", "1", 1, 1e6, "render every K-th view of the split"),
    OPT_I(RO, max_views, "max-views", "0", 0, 1e6, "render at most this many views (0: all)"),
    OPT_S(RO, out, "out", "", "output directory (default RUN/render_SPLIT or RUN/path_KIND)"),
    OPT_S(RO, path, "path", "", "render a camera path instead of a split: orbit, spiral, or a camera path file "
          "(FILE.json, clnerf-camera-path)"),
    OPT_I(RO, frames, "frames", "60", 1, 100000, "frames of a built-in path, or of a path file's keyframes interpolated"),
    OPT_S(RO, depth_kind, "depth-kind", "distance", "depth written to the EXR: distance (along the ray) or z (camera z-depth)"),
    OPT_S(RO, colormap, "colormap", "turbo", "colour map of the depth PNG: turbo or viridis"),
    OPT_S(RO, rays, "rays", "", "render the rays of this JSON file (rays_o, rays_d, near, far) instead of views"),
    OPT_S(RO, json, "json", "", "with --rays: write per-ray rgb, depth, disp, acc (fine and coarse) to this JSON file"),
    OPT_S(RO, data, "data", "", "scene directory (default: the run's datadir); its images may be absent (poses alone)"),
    OPT_S(RO, poses, "poses", "", "render the --split cameras of this pose file: a KLEVR metadata.json, a transforms*.json, "
          "or the JSON of clnerf info --cameras (no images needed)"),
    OPT_I(RO, downscale, "downscale", "0", 0, 64, "render at the pose file's size divided by this (0: the run's downscale)"),
    OPT_I(RO, chunk, "chunk", "0", 0, 1 << 24, "rays per device batch (0: the model's, 4096 vanilla, 32768 fast mode)"),
    OPT_S(RO, device, "device", "auto", "OpenCL device: auto, cpu, gpu, accelerator, P:D, N or part of a name"),
    OPT_END,
};

static RenderOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"render options", render_defs, &g_o, g_given}};

void help_render(FILE *f) {
    opt_help(f,
             "usage: clnerf render --run RUN | --splats FILE.ply [--split test|val|train] [--every K] [--out DIR]\n"
             "                     [--data DIR | --poses FILE] [--path orbit|spiral|FILE.json --frames N]\n"
             "                     [--rays FILE.json --json OUT.json]\n"
             "Per view: NAME.png (RGB, named like the ground truth), NAME_depth.exr (float), NAME_depth.png\n"
             "(colour-mapped with a near/far bar), NAME_opacity.png, NAME_sheet.png (ground truth | render |\n"
             "|error| | depth; render | depth where the ground truth is absent). A path also gives video.mp4 when\n"
             "ffmpeg is installed. Novel views from poses alone: --data DIR holding only the pose file\n"
             "(metadata.json, transforms_test.json, ...) or --poses FILE; the poses are placed in the run's\n"
             "training world (RUN/scene.json), whatever box the pose file states.\n"
             "Paths: orbit (Blender, KLEVR: a circle at the cameras' mean height and radius around the box\n"
             "centre; captures: around the centre of attention, perpendicular to the mean camera up, radius and\n"
             "height following the cameras), spiral (LLFF: nerf-pytorch's render_poses; others: a rising orbit),\n"
             "or FILE.json: {\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": true|false,\n"
             "\"frames\": [{\"c2w\": 4x4 in the dataset's world (OpenGL axes), \"w\", \"h\", \"fl_x\", \"fl_y\",\n"
             "\"cx\", \"cy\"}, ...]} (keyframes: --frames frames through them, Catmull-Rom positions, slerp\n"
             "rotations; else the frames as given). Every path also writes its frames as OUT/camera_path.json.",
             groups, 1);
}

// ----------------------------------------------------------------------------
// --rays FILE.json

static int read_rays_json(const char *path, float **o, float **d, float **nr, float **fr, int *n) {
    if (!cn_file_exists(path)) return cn_err(CN_EINPUT, "--rays: %s: no such file", path);
    json_error_t je;
    json_t *root = json_load_file(path, 0, &je);
    if (!root) return cn_err(CN_EINPUT, "%s: malformed JSON at line %d column %d: %s", path, je.line, je.column, je.text);
    int rc = 0;
    json_t *jo = json_object_get(root, "rays_o"), *jd = json_object_get(root, "rays_d");
    json_t *jn = json_object_get(root, "near"), *jf = json_object_get(root, "far");
    if (!json_is_array(jo) || !json_is_array(jd)) { rc = cn_err(CN_EINPUT, "%s: rays_o and rays_d must be arrays of [x, y, z]", path); goto out; }
    *n = (int)json_array_size(jo);
    if (*n == 0 || json_array_size(jd) != (size_t)*n) { rc = cn_err(CN_EINPUT, "%s: rays_o and rays_d must be non-empty and the same length", path); goto out; }
    *o = cn_malloc((size_t)*n * 3 * sizeof(float));
    *d = cn_malloc((size_t)*n * 3 * sizeof(float));
    *nr = cn_malloc((size_t)*n * sizeof(float));
    *fr = cn_malloc((size_t)*n * sizeof(float));
    for (int i = 0; i < *n && !rc; i++) {
        json_t *a = json_array_get(jo, i), *b = json_array_get(jd, i);
        if (json_array_size(a) != 3 || json_array_size(b) != 3) { rc = cn_err(CN_EINPUT, "%s: rays_o[%d] / rays_d[%d]: expected 3 numbers", path, i, i); break; }
        for (int k = 0; k < 3; k++) {
            json_t *x = json_array_get(a, k), *y = json_array_get(b, k);
            if (!json_is_number(x) || !json_is_number(y)) { rc = cn_err(CN_EINPUT, "%s: rays_o[%d] / rays_d[%d]: not a number", path, i, i); break; }
            (*o)[3 * i + k] = (float)json_number_value(x);
            (*d)[3 * i + k] = (float)json_number_value(y);
        }
        if (rc) break;
        json_t *vn = json_is_array(jn) ? json_array_get(jn, i) : jn, *vf = json_is_array(jf) ? json_array_get(jf, i) : jf;
        if (!json_is_number(vn) || !json_is_number(vf)) { rc = cn_err(CN_EINPUT, "%s: near/far: expected numbers (or arrays of them) for ray %d", path, i); break; }
        (*nr)[i] = (float)json_number_value(vn);
        (*fr)[i] = (float)json_number_value(vf);
        if (!isfinite((*nr)[i]) || !isfinite((*fr)[i]) || !((*fr)[i] > (*nr)[i])) { rc = cn_err(CN_EINPUT, "%s: ray %d: near/far must be finite with far > near", path, i); break; }
    }
out:
    json_decref(root);
    if (rc) { /* the caller frees nothing on failure */
        free(*o); free(*d); free(*nr); free(*fr);
        *o = *d = *nr = *fr = NULL;
    }
    return rc;
}

static json_t *jarr(const float *x, int n, int k) {
    json_t *a = json_array();
    for (int i = 0; i < n; i++) {
        if (k == 1) { json_array_append_new(a, json_real(x[i])); continue; }
        json_t *r = json_array();
        for (int j = 0; j < k; j++) json_array_append_new(r, json_real(x[i * k + j]));
        json_array_append_new(a, r);
    }
    return a;
}

static int dump_json(FILE *f, void *arg) { return json_dumpf((json_t *)arg, f, JSON_INDENT(1)) ? cn_err(CN_ERUNTIME, "JSON write failed") : 0; }

static int render_rays(Run *r) {
    float *o = NULL, *d = NULL, *nr = NULL, *fr = NULL;
    int n = 0, rc;
    if ((rc = read_rays_json(g_o.rays, &o, &d, &nr, &fr, &n)) != 0) return rc;
    Clx *c = &r->cl;
    size_t f = sizeof(float);
    float *vd = cn_malloc((size_t)n * 3 * f);
    for (int i = 0; i < n; i++) {
        float l = sqrtf(d[3 * i] * d[3 * i] + d[3 * i + 1] * d[3 * i + 1] + d[3 * i + 2] * d[3 * i + 2]);
        if (!(l > 0) || !isfinite(l)) { rc = cn_err(CN_EINPUT, "%s: rays_d[%d] is zero or not finite", g_o.rays, i); break; }
        for (int k = 0; k < 3; k++) vd[3 * i + k] = d[3 * i + k] / l;
    }
    if (!rc) {
        RayBatch b = {n, clx_alloc_copy(c, o, (size_t)n * 3 * f), clx_alloc_copy(c, d, (size_t)n * 3 * f),
                      clx_alloc_copy(c, vd, (size_t)n * 3 * f), clx_alloc_copy(c, nr, (size_t)n * f),
                      clx_alloc_copy(c, fr, (size_t)n * f), NULL, NULL};
        RenderOut out;
        cl_mem *bufs[] = {&out.rgb, &out.depth, &out.acc, &out.disp, &out.rgb0, &out.depth0, &out.acc0, &out.disp0};
        int widths[] = {3, 1, 1, 1, 3, 1, 1, 1};
        const char *names[] = {"rgb", "depth", "acc", "disp", "rgb0", "depth0", "acc0", "disp0"};
        for (int i = 0; i < 8; i++) *bufs[i] = clx_alloc(c, (size_t)n * widths[i] * f);
        r->model->render(r->model, &b, &out);
        json_t *root = json_object();
        float *h = cn_malloc((size_t)n * 3 * f);
        for (int i = 0; i < 8; i++) {
            clx_read(c, *bufs[i], h, (size_t)n * widths[i] * f);
            json_object_set_new(root, names[i], jarr(h, n, widths[i]));
            clx_free(c, *bufs[i]);
        }
        free(h);
        json_object_set_new(root, "step", json_integer(r->step));
        if (g_o.json[0]) rc = cn_write_atomic_fn(g_o.json, dump_json, root);
        else json_dumpf(root, stdout, JSON_INDENT(1));
        json_decref(root);
        clx_free(c, b.o); clx_free(c, b.d); clx_free(c, b.vd); clx_free(c, b.near); clx_free(c, b.far);
        if (!rc && g_o.json[0]) printf("%d rays rendered to %s\n", n, g_o.json);
    }
    free(o); free(d); free(nr); free(fr); free(vd);
    return rc;
}

int cmd_render(int argc, char **argv) {
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_render);
    if (!g_o.run[0] == !g_o.splats[0]) {
        cn_err(CN_EINPUT, "command line: give --run RUN (a directory written by clnerf train) or --splats FILE.ply%s",
               g_o.run[0] ? ", not both" : "");
        cn_report();
        return CN_EINPUT;
    }
    if (g_o.splats[0] && g_o.rays[0]) {
        cn_err(CN_EINPUT, "command line: --rays renders a ray-marched run's rays; splats render whole views (--data, --poses or --path)");
        cn_report();
        return CN_EINPUT;
    }
    if (g_o.splats[0] && !g_o.data[0] && !g_o.poses[0] && (!g_o.path[0] || !strcmp(g_o.path, "orbit") || !strcmp(g_o.path, "spiral"))) {
        cn_err(CN_EINPUT, "command line: --splats needs cameras: --data DIR (a scene; its images may be absent), --poses FILE, "
               "or --path FILE.json (a camera path)%s", g_o.path[0] ? "; orbit and spiral follow a scene's cameras: add --data" : "");
        cn_report();
        return CN_EINPUT;
    }
    Run r;
    int with_gt = !g_o.path[0] && !g_o.rays[0];
    int mask = 0, split = -1;
    for (int k = 0; k < NSPLIT; k++) if (!strcmp(g_o.split, split_names[k])) split = k;
    if (with_gt && split >= 0) mask = 1 << split;
    if (g_o.poses[0] && g_o.data[0]) {
        cn_err(CN_EINPUT, "command line: give --data DIR or --poses FILE, not both");
        cn_report();
        return CN_EINPUT;
    }
    if (g_o.poses[0] && split < 0) {
        cn_err(CN_EINPUT, "--split: unknown split '%s' (test, val or train)", g_o.split);
        cn_report();
        return CN_EINPUT;
    }
    /* the ground truth of the views rendered only (lego_400 --every 16: 13 images decoded, not 200) */
    RunSource src = {g_o.data, g_o.poses[0] ? g_o.poses : NULL, split, g_o.downscale, g_o.every, g_o.max_views};
    int rc = g_o.splats[0] ? splat_run_open(&r, g_o.splats, &src, g_o.device, mask, g_o.bg)
                           : run_open(&r, g_o.run, &src, g_o.device, mask);
    if (rc) { cn_report(); return rc; }
    char outdir[2 * OPT_STRLEN + 16] = "";
    RenderSettings rs = {g_o.split, g_o.every, g_o.max_views, g_o.chunk, !strcmp(g_o.depth_kind, "z"),
                         !strcmp(g_o.colormap, "viridis")};
    if (strcmp(g_o.depth_kind, "z") && strcmp(g_o.depth_kind, "distance")) {
        rc = cn_err(CN_EINPUT, "--depth-kind: '%s' is not distance or z", g_o.depth_kind);
    } else if (strcmp(g_o.colormap, "turbo") && strcmp(g_o.colormap, "viridis")) {
        rc = cn_err(CN_EINPUT, "--colormap: '%s' is not turbo or viridis", g_o.colormap);
    } else
    if (g_o.rays[0]) {
        if (par_rank() == 0) rc = render_rays(&r); /* one small batch: rank 0's */
    } else if (g_o.path[0]) {
        Scene ps;
        int builtin = !strcmp(g_o.path, "orbit") || !strcmp(g_o.path, "spiral");
        char kind[OPT_STRLEN];
        if (builtin) {
            snprintf(kind, sizeof kind, "%s", g_o.path);
            rc = render_path_scene(&r.scene, g_o.path, g_o.frames, &ps);
        } else if (!cn_file_exists(g_o.path)) {
            rc = cn_err(CN_EINPUT, "--path: '%s' is not orbit, spiral or an existing camera path file", g_o.path);
        } else {
            /* RUN/path_STEM for FILE/STEM.json */
            const char *base = strrchr(g_o.path, '/');
            snprintf(kind, sizeof kind, "%s", base ? base + 1 : g_o.path);
            char *dot = strrchr(kind, '.');
            if (dot && dot != kind) *dot = 0;
            rc = render_path_file(&r.scene, g_o.path, g_o.frames, &ps);
        }
        if (!rc) {
            if (g_o.out[0]) snprintf(outdir, sizeof outdir, "%s", g_o.out);
            else snprintf(outdir, sizeof outdir, "%s%spath_%s", r.dir, g_o.splats[0] ? "_" : "/", kind);
            char cpath[sizeof outdir + 32];
            snprintf(cpath, sizeof cpath, "%s/camera_path.json", outdir);
            /* the frames first, so that a user can edit them while the views render */
            if ((rc = cn_mkdirs(outdir)) == 0 && par_rank() == 0 && (rc = render_path_write(&ps, cpath)) == 0)
                printf("camera path: %s (%d frames)\n", cpath, ps.ncam);
            if (!rc) rc = par_render_views(&r, &ps, outdir, 0, &rs); /* mpirun: the frames shared over the ranks */
            free(ps.cams);
            if (!rc && par_rank() == 0 && system("command -v ffmpeg >/dev/null 2>&1") == 0) {
                char cmd[6 * OPT_STRLEN];
                snprintf(cmd, sizeof cmd,
                         "ffmpeg -loglevel error -y -framerate 24 -i '%s/path_%%04d.png' -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' -pix_fmt yuv420p '%s/video.mp4'",
                         outdir, outdir);
                if (system(cmd) == 0) printf("video: %s/video.mp4\n", outdir);
                else fprintf(stderr, "clnerf: warning: ffmpeg failed; the PNG frames are in %s\n", outdir);
            }
        }
    } else {
        if (g_o.out[0]) snprintf(outdir, sizeof outdir, "%s", g_o.out);
        else snprintf(outdir, sizeof outdir, "%s%srender_%s", r.dir, g_o.splats[0] ? "_" : "/", g_o.split);
        rc = par_render_views(&r, &r.scene, outdir, 1, &rs); /* mpirun: the views shared over the ranks */
    }
    run_close(&r);
    if (rc) cn_report();
    return rc;
}
