/* info.c - `clnerf info`: loads a dataset's cameras (without decoding images unless
 * --images) and prints its format, split counts, resolution, intrinsics, lens
 * distortion, bounds, normalisation and the extent of the camera positions; --cameras
 * writes every camera as JSON (atomically; a distorted camera with camera_model and
 * k1.. as transforms.json names them). */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../cli/opt.h"
#include "../scene/distort.h"
#include "../scene/scene.h"
#include "../util/util.h"
#include "cmd.h"

typedef struct {
    char data[OPT_STRLEN];
    char dataset_type[OPT_STRLEN];
    int downscale;
    int white_bkgd;
    int test_every;
    int images;
    char cameras[OPT_STRLEN];
} InfoOpts;

static const OptDef info_opts[] = {
    OPT_S(InfoOpts, data, "data", "", "dataset directory (required)"),
    OPT_S(InfoOpts, dataset_type, "dataset_type", "auto", "auto, blender, klevr or transforms"),
    OPT_I(InfoOpts, downscale, "downscale", "1", 1, 64, "integer area-filter factor for images and intrinsics"),
    OPT_B(InfoOpts, white_bkgd, "white_bkgd", "true", "composite RGBA onto white (else black)"),
    OPT_I(InfoOpts, test_every, "test_every", "8", 0, 1000000, "transforms.json without splits: every Nth frame is a test view (0: none)"),
    OPT_B(InfoOpts, images, "images", "false", "also decode every image (checks them; slower)"),
    OPT_S(InfoOpts, cameras, "cameras", "", "write every camera to this JSON file"),
    OPT_END,
};

static InfoOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"options", info_opts, &g_o, g_given}};

void help_info(FILE *f) {
    opt_help(f, "usage: clnerf info --data DIR [--dataset_type T] [--downscale N] [--white_bkgd B] [--cameras FILE.json]\n"
                "Prints a dataset's format, images per split, resolution, focal (fx, fy), cx, cy, near/far or box,\n"
                "world normalisation and the camera positions' extent, from the cameras alone.",
             groups, 1);
}

// --- the printout --------------------------------------------------------------------
static void print_info(const Scene *s) {
    const Camera *c0 = &s->cams[0];
    printf("format         %s\n", s->format);
    printf("directory      %s\n", s->dir);
    printf("images         train %d, val %d, test %d (%d cameras)\n", s->count[SPLIT_TRAIN], s->count[SPLIT_VAL],
           s->count[SPLIT_TEST], s->ncam);
    printf("resolution     %dx%d (downscale %d)\n", c0->w, c0->h, g_o.downscale);
    float lo[4] = {c0->fx, c0->fy, c0->cx, c0->cy}, hi[4] = {c0->fx, c0->fy, c0->cx, c0->cy};
    float nlo = c0->near, nhi = c0->near, flo = c0->far, fhi = c0->far;
    double pmin[3], pmax[3];
    for (int k = 0; k < 3; k++) pmin[k] = pmax[k] = c0->c2w_orig[k * 4 + 3];
    for (int i = 0; i < s->ncam; i++) {
        const Camera *c = &s->cams[i];
        float v[4] = {c->fx, c->fy, c->cx, c->cy};
        for (int k = 0; k < 4; k++) { lo[k] = fminf(lo[k], v[k]); hi[k] = fmaxf(hi[k], v[k]); }
        nlo = fminf(nlo, c->near); nhi = fmaxf(nhi, c->near);
        flo = fminf(flo, c->far); fhi = fmaxf(fhi, c->far);
        for (int k = 0; k < 3; k++) {
            pmin[k] = fmin(pmin[k], c->c2w_orig[k * 4 + 3]);
            pmax[k] = fmax(pmax[k], c->c2w_orig[k * 4 + 3]);
        }
    }
    static const char *const iname[4] = {"fx", "fy", "cx", "cy"};
    printf("intrinsics    ");
    for (int k = 0; k < 4; k++) {
        if (lo[k] == hi[k]) printf(" %s %.3f", iname[k], lo[k]);
        else printf(" %s %.3f..%.3f", iname[k], lo[k], hi[k]);
    }
    printf(" (pixels)\n");
    if (s->ray_box)
        printf("bounds         per ray from the box (slab); camera near %.4g..%.4g, far %.4g..%.4g\n", nlo, nhi, flo, fhi);
    else if (nlo == nhi && flo == fhi)
        printf("bounds         near %g, far %g\n", nlo, flo);
    else
        printf("bounds         near %.4g..%.4g, far %.4g..%.4g (per camera, from the box)\n", nlo, nhi, flo, fhi);
    printf("box            [%g, %g] x [%g, %g] x [%g, %g] (normalised world)\n", s->box_min[0], s->box_max[0],
           s->box_min[1], s->box_max[1], s->box_min[2], s->box_max[2]);
    printf("normalisation  scale (%g, %g, %g), offset (%g, %g, %g)%s\n", s->norm_scale[0], s->norm_scale[1],
           s->norm_scale[2], s->norm_offset[0], s->norm_offset[1], s->norm_offset[2],
           s->norm_scale[0] == 1 && s->norm_scale[1] == 1 && s->norm_scale[2] == 1 && s->norm_offset[0] == 0 &&
                   s->norm_offset[1] == 0 && s->norm_offset[2] == 0 ? " (none)" : "");
    printf("rays           pixel_offset %d, normalize_dirs %d, ray_box %d, white_bkgd %d\n", s->pixel_offset,
           s->normalize_dirs, s->ray_box, s->white_bkgd);
    /* the lens: the first camera's, and how many distinct ones there are */
    char desc[256];
    int nlens = 1;
    for (int i = 1; i < s->ncam; i++) {
        int dup = 0;
        for (int j = 0; j < i && !dup; j++)
            dup = s->cams[i].dist_model == s->cams[j].dist_model && !memcmp(s->cams[i].dist, s->cams[j].dist, sizeof c0->dist);
        nlens += !dup;
    }
    if (nlens == 1 && c0->dist_model == CAM_DIST_NONE) printf("lens           pinhole (no distortion)\n");
    else if (nlens == 1) printf("lens           %s\n", dist_describe(c0->dist_model, c0->dist, desc, sizeof desc));
    else printf("lens           %d distinct; the first camera's: %s\n", nlens, dist_describe(c0->dist_model, c0->dist, desc, sizeof desc));
    if (strcmp(s->format, "transforms") == 0) printf("aabb_scale     %g\n", s->aabb_scale);
    printf("positions      x [%.4f, %.4f]  y [%.4f, %.4f]  z [%.4f, %.4f] (dataset world)\n", pmin[0], pmax[0],
           pmin[1], pmax[1], pmin[2], pmax[2]);
}

// --- --cameras JSON --------------------------------------------------------------------------
static json_t *vec3(const float *v) { return json_pack("[fff]", (double)v[0], (double)v[1], (double)v[2]); }

static json_t *cameras_json(const Scene *s) {
    json_t *root = json_object(), *cams = json_array();
    json_object_set_new(root, "format", json_string(s->format));
    json_object_set_new(root, "dir", json_string(s->dir));
    json_object_set_new(root, "normalization",
                        json_pack("{s:o, s:o}", "scale", vec3(s->norm_scale), "offset", vec3(s->norm_offset)));
    /* what `clnerf render --poses FILE` needs to place these cameras without the dataset */
    json_object_set_new(root, "box", json_pack("{s:o, s:o}", "min", vec3(s->box_min), "max", vec3(s->box_max)));
    json_object_set_new(root, "bounds", json_integer(s->bounds));
    json_object_set_new(root, "near", json_real(s->near));
    json_object_set_new(root, "far", json_real(s->far));
    for (int i = 0; i < s->ncam; i++) {
        const Camera *c = &s->cams[i];
        json_t *m = json_array();
        for (int r = 0; r < 4; r++)
            json_array_append_new(m, json_pack("[ffff]", c->c2w_orig[r * 4], c->c2w_orig[r * 4 + 1],
                                               c->c2w_orig[r * 4 + 2], c->c2w_orig[r * 4 + 3]));
        json_t *cj = json_pack("{s:s, s:i, s:s, s:s, s:i, s:i, s:f, s:f, s:f, s:f, s:o, s:f, s:f}",
                               "split", split_names[c->split], "frame", c->frame, "file", c->file,
                               "name", c->name, "width", c->w, "height", c->h, "fx", (double)c->fx,
                               "fy", (double)c->fy, "cx", (double)c->cx, "cy", (double)c->cy, "c2w",
                               m, "near", (double)c->near, "far", (double)c->far);
        /* the lens as transforms.json names it (only where there is one) */
        if (c->dist_model != CAM_DIST_NONE) {
            json_object_set_new(cj, "camera_model", json_string(dist_model_name(c->dist_model)));
            static const char *const ko[6] = {"k1", "k2", "k3", "k4", "p1", "p2"};
            for (int k = 0; k < (c->dist_model == CAM_DIST_FISHEYE ? 4 : 6); k++)
                json_object_set_new(cj, ko[k], json_real(dist_short(c->dist[k])));
        }
        json_array_append_new(cams, cj);
    }
    json_object_set_new(root, "cameras", cams);
    return root;
}

static int dump_json(FILE *f, void *arg) {
    if (json_dumpf((json_t *)arg, f, JSON_INDENT(1) | JSON_REAL_PRECISION(10))) return CN_ERUNTIME;
    return fputc('\n', f) == EOF ? CN_ERUNTIME : 0;
}

// --- the command ------------------------------------------------------------------------------
int cmd_info(int argc, char **argv) {
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_info);
    if (!g_o.data[0]) {
        cn_err(CN_EINPUT, "info: --data DIR is required");
        cn_report();
        return CN_EINPUT;
    }
    SceneOpts so;
    scene_opts_default(&so);
    so.dataset_type = g_o.dataset_type;
    so.downscale = g_o.downscale;
    so.white_bkgd = g_o.white_bkgd;
    so.test_every = g_o.test_every;
    so.load_images = g_o.images;
    Scene s;
    int rc = scene_load(&s, g_o.data, &so);
    if (rc) { cn_report(); return rc; }
    print_info(&s);
    if (g_o.images) printf("decoded        every image of every split\n");
    if (g_o.cameras[0]) {
        json_t *j = cameras_json(&s);
        rc = cn_write_atomic_fn(g_o.cameras, dump_json, j);
        json_decref(j);
        if (rc) cn_report();
        else printf("cameras        written to %s\n", g_o.cameras);
    }
    scene_free(&s);
    return rc;
}
