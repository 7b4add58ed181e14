/* info.c - `clnerf info`: loads a dataset's cameras (without decoding images unless
 * --images) and prints its format, split counts, resolution, intrinsics, lens
 * distortion, bounds, normalisation and the extent of the camera positions; --cameras
 * writes every camera as JSON (atomically; a distorted camera with camera_model and
 * k1.. as transforms.json names them); --rays VIEW --json OUT writes the rays of one
 * view's pixels (every --stride-th row and column) in the dataset's own world, made on
 * the OpenCL device by the training's own ray code (rays_generate: kernels/rays.cl,
 * then kernels/ndc.cl), with the NDC rays beside them for an LLFF scene. */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../cl/clx.h"
#include "../cli/opt.h"
#include "../scene/distort.h"
#include "../scene/rays.h"
#include "../scene/scene.h"
#include "../util/util.h"
#include "cmd.h"

int info_splats(const char *path); /* info_splats.c: --splats FILE.ply */

typedef struct {
    char data[OPT_STRLEN];
    char dataset_type[OPT_STRLEN];
    int downscale;
    int white_bkgd;
    int test_every;
    int images;
    char cameras[OPT_STRLEN];
    char rays[OPT_STRLEN];
    char json[OPT_STRLEN];
    int stride;
    char split[OPT_STRLEN];
    int pixel_offset;
    int no_ndc;
    char device[OPT_STRLEN];
    char splats[OPT_STRLEN];
} InfoOpts;

static const OptDef info_opts[] = {
    OPT_S(InfoOpts, data, "data", "", "dataset directory (required)"),
    OPT_S(InfoOpts, dataset_type, "dataset_type", "auto", "auto, blender, klevr, transforms, colmap or llff"),
    OPT_I(InfoOpts, downscale, "downscale", "1", 1, 64, "integer area-filter factor for images and intrinsics"),
    OPT_B(InfoOpts, white_bkgd, "white_bkgd", "true", "composite RGBA onto white (else black)"),
    OPT_I(InfoOpts, test_every, "test_every", "8", 0, 1000000, "transforms.json without splits: every Nth frame is a test view (0: none)"),
    OPT_B(InfoOpts, images, "images", "false", "also decode every image (checks them; slower)"),
    OPT_S(InfoOpts, cameras, "cameras", "", "write every camera to this JSON file"),
    OPT_S(InfoOpts, rays, "rays", "",
          "write the rays of this view's pixels to --json: a view name (its image file's base name, with or "
          "without the extension: r_12.png or r_12), else an index (0-based, in the order of --cameras' list; "
          "with --split, among that split's views); a name is tried first"),
    OPT_S(InfoOpts, json, "json", "", "--rays: the JSON file to write (atomically)"),
    OPT_I(InfoOpts, stride, "stride", "1", 1, 65536, "--rays: every K-th row and column, from pixel (0, 0)"),
    OPT_S(InfoOpts, split, "split", "", "--rays: look the view up in this split only (train, val, test; a name "
          "found in several splits needs it)"),
    OPT_A(InfoOpts, pixel_offset, "pixel_offset", "auto",
          "rays through pixel centres (True) or corners (False); auto: the dataset's convention (False for "
          "Blender and LLFF, True otherwise), as training's pixel_offset"),
    OPT_B(InfoOpts, no_ndc, "no_ndc", "false", "LLFF: world rays, as training's no_ndc (else NDC rays, written "
          "beside the world rays)"),
    OPT_S(InfoOpts, device, "device", "auto", "--rays: OpenCL device: auto, cpu, gpu, accelerator, P:D, N or part of a name"),
    OPT_S(InfoOpts, splats, "splats", "", "instead of --data: a 3DGS .ply; prints its Gaussian count, SH degree, the means' "
          "bounding box, opacity and scale statistics"),
    OPT_END,
};

static InfoOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"options", info_opts, &g_o, g_given}};

void help_info(FILE *f) {
    opt_help(f, "usage: clnerf info --data DIR [--dataset_type T] [--downscale N] [--white_bkgd B] [--cameras FILE.json]\n"
                "                   [--rays VIEW --json OUT.json [--stride K] [--split S] [--pixel_offset B] [--no_ndc]]\n"
                "       clnerf info --splats FILE.ply\n"
                "Prints a dataset's format, images per split, resolution, focal (fx, fy), cx, cy, near/far or box,\n"
                "world normalisation and the camera positions' extent, from the cameras alone.\n"
                "--rays VIEW --json OUT: the rays of VIEW's pixels i = 0, K, 2K, .. < width, j = 0, K, .. < height\n"
                "(row by row), made on the OpenCL device by the training's own ray code (kernels/rays.cl: lens\n"
                "undistortion included), then mapped back to the DATASET'S OWN WORLD (clnerf's normalisation undone:\n"
                "world = (normalised - norm_offset) / norm_scale per axis; for LLFF the recentred, rescaled world the\n"
                "cameras of --cameras are in). OUT holds\n"
                "  {\"view\": NAME, \"index\": I, \"split\": S, \"format\": F, \"width\": W, \"height\": H, \"stride\": K,\n"
                "   \"pixel_offset\": 0|1, \"pixels\": [[u, v], ..], \"origins\": [[x, y, z], ..], \"directions\": [[x, y, z], ..],\n"
                "   \"near\": [..], \"far\": [..], \"ndc\": {..} (NDC scenes only)}\n"
                "  pixels: the image coordinates the ray passes through (x right, y down, (0, 0) the top-left corner\n"
                "    of the top-left pixel): u = i + 0.5, v = j + 0.5 with pixel_offset 1 (centres: KLEVR,\n"
                "    transforms.json, COLMAP), u = i, v = j with 0 (corners: nerf-pytorch's Blender and LLFF rays);\n"
                "  origins: the camera centre; directions: unit length in the dataset's world, through the lens;\n"
                "  near, far: the distances along the unit direction where the training samples the ray (KLEVR: the\n"
                "    box's slab per ray; a ray that misses it gets near ~0, far ~0); absent for NDC scenes;\n"
                "  ndc (LLFF without --no_ndc): {\"near_plane\": n, \"origins\": [..], \"directions\": [..]}, the rays the\n"
                "    model trains on (nerf-pytorch's ndc_rays of the world rays: the origin moved to the plane z = -n,\n"
                "    samples at o + t d for t in [0, 1]; directions not unit).",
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

// --- --rays: one view's rays in the dataset's world ----------------------------------------
/* The camera --rays names (see its help): a name (or its stem) first, then an index;
 * --split narrows both. CN_EINPUT naming the directory when there is none or it is
 * ambiguous. */
static int find_view(const Scene *s, const char *view, const char *split, int *idx) {
    int sp = -1;
    if (split[0]) {
        for (int k = 0; k < NSPLIT; k++)
            if (!strcmp(split, split_names[k])) sp = k;
        if (sp < 0) return cn_err(CN_EINPUT, "info: --split '%s': not a split (train, val, test)", split);
        if (s->count[sp] == 0) return cn_err(CN_EINPUT, "%s: --split %s: the scene has no %s views", s->dir, split, split);
    }
    int hit = -1, nhit = 0, in[NSPLIT] = {0};
    for (int i = 0; i < s->ncam; i++) {
        const Camera *c = &s->cams[i];
        if (sp >= 0 && c->split != sp) continue;
        const char *dot = strrchr(c->name, '.');
        size_t stem = dot && dot != c->name ? (size_t)(dot - c->name) : strlen(c->name);
        if (strcmp(c->name, view) && !(strlen(view) == stem && !strncmp(c->name, view, stem))) continue;
        if (hit < 0) hit = i;
        nhit++;
        in[c->split]++;
    }
    if (nhit > 1) {
        char where[64] = "";
        for (int k = 0; k < NSPLIT; k++)
            if (in[k]) snprintf(where + strlen(where), sizeof where - strlen(where), "%s%s", where[0] ? ", " : "", split_names[k]);
        return cn_err(CN_EINPUT, "%s: --rays '%s': %d views have that name (in %s): give --split", s->dir, view, nhit, where);
    }
    if (nhit == 1) { *idx = hit; return 0; }
    int n = sp >= 0 ? s->count[sp] : s->ncam;
    char *end;
    long k = strtol(view, &end, 10);
    if (view[0] >= '0' && view[0] <= '9' && !*end && k >= 0 && k < n) {
        for (int i = 0; i < s->ncam; i++) {
            if (sp >= 0 && s->cams[i].split != sp) continue;
            if (k-- == 0) { *idx = i; return 0; }
        }
    }
    return cn_err(CN_EINPUT, "%s: --rays '%s': no view of that name%s%s, nor an index 0..%d (e.g. '%s')", s->dir, view,
                  sp >= 0 ? " in split " : "", sp >= 0 ? split : "", n - 1, s->cams[0].name);
}

typedef struct {
    const Scene *s;
    int cam, stride, nx, ny, n;
    float *o, *d, *near, *far; /* the training's rays (NDC ones for an NDC scene): n x 3, n */
    float *wo, *wd;            /* NDC scene: its world rays before ndc.cl (else = o, d) */
} ViewRays;

/* Rays of the chosen pixels through rays_generate in chunks: with the cameras as
 * training uploads them (rays_upload_cameras), and for an NDC scene again with the
 * camera's NDC slot cleared, which gives the same rays_gen rays before ndc.cl. */
static void gen_rays(Clx *c, ViewRays *v) {
    const Scene *s = v->s;
    const Camera *cam = &s->cams[v->cam];
    cl_mem cams = rays_upload_cameras(c, s), wcams = NULL;
    if (s->ndc) {
        size_t bytes = (size_t)s->ncam * CAM_FLOATS * sizeof(float);
        float *buf = cn_malloc(bytes);
        scene_pack_cameras(s, buf);
        buf[(size_t)v->cam * CAM_FLOATS + 30] = 0.0f; /* kernels/ndc.cl leaves the camera alone */
        buf[(size_t)v->cam * CAM_FLOATS + 31] = 0.0f;
        wcams = clx_alloc_copy(c, buf, bytes);
        free(buf);
    }
    const int chunk = 1 << 18;
    int m = v->n < chunk ? v->n : chunk;
    uint32_t *ids = cn_malloc((size_t)m * 2 * sizeof *ids);
    cl_mem bids = clx_alloc(c, (size_t)m * 2 * sizeof *ids);
    cl_mem bo = clx_alloc(c, (size_t)m * 12), bd = clx_alloc(c, (size_t)m * 12), bv = clx_alloc(c, (size_t)m * 12);
    cl_mem bn = clx_alloc(c, (size_t)m * 4), bf = clx_alloc(c, (size_t)m * 4);
    for (int at = 0; at < v->n; at += m) {
        int k = v->n - at < m ? v->n - at : m;
        for (int q = 0; q < k; q++) {
            int p = at + q, i = (p % v->nx) * v->stride, j = (p / v->nx) * v->stride;
            ids[2 * q] = (uint32_t)v->cam;
            ids[2 * q + 1] = (uint32_t)j * (uint32_t)cam->w + (uint32_t)i;
        }
        clx_write(c, bids, ids, (size_t)k * 2 * sizeof *ids);
        rays_generate(c, cams, bids, k, bo, bd, bv, bn, bf);
        clx_read(c, bo, v->o + 3 * (size_t)at, (size_t)k * 12);
        clx_read(c, bd, v->d + 3 * (size_t)at, (size_t)k * 12);
        clx_read(c, bn, v->near + at, (size_t)k * 4);
        clx_read(c, bf, v->far + at, (size_t)k * 4);
        if (wcams) {
            rays_generate(c, wcams, bids, k, bo, bd, bv, bn, bf);
            clx_read(c, bo, v->wo + 3 * (size_t)at, (size_t)k * 12);
            clx_read(c, bd, v->wd + 3 * (size_t)at, (size_t)k * 12);
        }
    }
    clx_free(c, bids); clx_free(c, bo); clx_free(c, bd); clx_free(c, bv); clx_free(c, bn); clx_free(c, bf);
    clx_free(c, cams);
    if (wcams) clx_free(c, wcams);
    free(ids);
}

/* A JSON string of arbitrary bytes (file names need not be UTF-8 clean of quotes). */
static int put_str(FILE *f, const char *t) {
    fputc('"', f);
    for (const unsigned char *p = (const unsigned char *)t; *p; p++) {
        if (*p == '"' || *p == '\\') fprintf(f, "\\%c", *p);
        else if (*p < 0x20) fprintf(f, "\\u%04x", *p);
        else fputc(*p, f);
    }
    return fputc('"', f);
}

static void put_num(FILE *f, double x) {
    if (isfinite(x)) fprintf(f, "%.10g", x);
    else fputs("null", f);
}

/* "key": [[a, b(, c)], ...] one row a line, from row(v, p, out) */
static void put_rows(FILE *f, const char *key, const ViewRays *v, int dim, void (*row)(const ViewRays *, int, double *),
                     const char *indent) {
    fprintf(f, "%s\"%s\": [", indent, key);
    for (int p = 0; p < v->n; p++) {
        double x[3];
        row(v, p, x);
        fprintf(f, "%s\n%s [", p ? "," : "", indent);
        for (int k = 0; k < dim; k++) {
            if (k) fputc(',', f);
            put_num(f, x[k]);
        }
        fputc(']', f);
    }
    fprintf(f, "\n%s]", indent);
}

static void row_pixel(const ViewRays *v, int p, double *x) {
    double off = v->s->pixel_offset ? 0.5 : 0.0;
    x[0] = (p % v->nx) * v->stride + off;
    x[1] = (p / v->nx) * v->stride + off;
}
/* world = (normalised - offset) / scale, per axis; a direction d maps to d / scale */
static void row_origin(const ViewRays *v, int p, double *x) {
    for (int k = 0; k < 3; k++) x[k] = ((double)v->wo[3 * p + k] - v->s->norm_offset[k]) / v->s->norm_scale[k];
}
/* the direction before unit normalisation, and its length */
static double world_dir(const ViewRays *v, int p, double *x) {
    double l = 0;
    for (int k = 0; k < 3; k++) {
        x[k] = (double)v->wd[3 * p + k] / v->s->norm_scale[k];
        l += x[k] * x[k];
    }
    return sqrt(l);
}
static void row_dir(const ViewRays *v, int p, double *x) {
    double l = world_dir(v, p, x);
    for (int k = 0; k < 3; k++) x[k] /= l;
}
/* near/far are ray parameters t of o + t d (normalised world): in the dataset's world
 * o' + t d' = o' + (t |d'|) d'/|d'| */
static void row_near(const ViewRays *v, int p, double *x) {
    double dd[3];
    x[0] = v->near[p] * world_dir(v, p, dd);
}
static void row_far(const ViewRays *v, int p, double *x) {
    double dd[3];
    x[0] = v->far[p] * world_dir(v, p, dd);
}
static void row_ndc_o(const ViewRays *v, int p, double *x) {
    for (int k = 0; k < 3; k++) x[k] = v->o[3 * p + k];
}
static void row_ndc_d(const ViewRays *v, int p, double *x) {
    for (int k = 0; k < 3; k++) x[k] = v->d[3 * p + k];
}

static void put_list(FILE *f, const char *key, const ViewRays *v, void (*row)(const ViewRays *, int, double *)) {
    fprintf(f, " \"%s\": [", key);
    for (int p = 0; p < v->n; p++) {
        double x;
        row(v, p, &x);
        if (p) fputc(',', f);
        if (p % 16 == 0) fputs("\n  ", f);
        put_num(f, x);
    }
    fputs("\n ]", f);
}

static int dump_rays(FILE *f, void *arg) {
    const ViewRays *v = arg;
    const Scene *s = v->s;
    const Camera *c = &s->cams[v->cam];
    fputs("{\n \"view\": ", f);
    put_str(f, c->name);
    fprintf(f, ",\n \"index\": %d,\n \"split\": \"%s\",\n \"format\": ", v->cam, split_names[c->split]);
    put_str(f, s->format);
    fprintf(f, ",\n \"width\": %d,\n \"height\": %d,\n \"stride\": %d,\n \"pixel_offset\": %d,\n", c->w, c->h,
            v->stride, s->pixel_offset);
    put_rows(f, "pixels", v, 2, row_pixel, " ");
    fputs(",\n", f);
    put_rows(f, "origins", v, 3, row_origin, " ");
    fputs(",\n", f);
    put_rows(f, "directions", v, 3, row_dir, " ");
    if (s->ndc) {
        fprintf(f, ",\n \"ndc\": {\n  \"near_plane\": ");
        put_num(f, s->ndc_near);
        fputs(",\n", f);
        put_rows(f, "origins", v, 3, row_ndc_o, "  ");
        fputs(",\n", f);
        put_rows(f, "directions", v, 3, row_ndc_d, "  ");
        fputs("\n }", f);
    } else {
        fputs(",\n", f);
        put_list(f, "near", v, row_near);
        fputs(",\n", f);
        put_list(f, "far", v, row_far);
    }
    fputs("\n}\n", f);
    return ferror(f) ? CN_ERUNTIME : 0;
}

static int write_rays(const Scene *s, int cam) {
    int rc;
    const Camera *c = &s->cams[cam];
    ViewRays v = {.s = s, .cam = cam, .stride = g_o.stride};
    v.nx = (c->w + g_o.stride - 1) / g_o.stride;
    v.ny = (c->h + g_o.stride - 1) / g_o.stride;
    if ((long)v.nx * v.ny > (1L << 30)) return cn_err(CN_EINPUT, "%s: --rays: %dx%d rays are too many: raise --stride", s->dir, v.nx, v.ny);
    v.n = v.nx * v.ny;
    Clx cl;
    if ((rc = clx_open(&cl, g_o.device))) return rc;
    size_t n3 = (size_t)v.n * 3;
    v.o = cn_malloc(n3 * sizeof(float));
    v.d = cn_malloc(n3 * sizeof(float));
    v.near = cn_malloc((size_t)v.n * sizeof(float));
    v.far = cn_malloc((size_t)v.n * sizeof(float));
    v.wo = s->ndc ? cn_malloc(n3 * sizeof(float)) : v.o;
    v.wd = s->ndc ? cn_malloc(n3 * sizeof(float)) : v.d;
    gen_rays(&cl, &v);
    clx_close(&cl);
    rc = cn_write_atomic_fn(g_o.json, dump_rays, &v);
    if (!rc) printf("rays           %d of view %s (%s, index %d), stride %d, written to %s\n", v.n, c->name,
                    split_names[c->split], cam, g_o.stride, g_o.json);
    if (s->ndc) { free(v.wo); free(v.wd); }
    free(v.o); free(v.d); free(v.near); free(v.far);
    return rc;
}

// --- the command ------------------------------------------------------------------------------
int cmd_info(int argc, char **argv) {
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_info);
    if (g_o.splats[0]) return info_splats(g_o.splats); /* info_splats.c */
    if (!g_o.data[0]) {
        cn_err(CN_EINPUT, "info: --data DIR is required");
        cn_report();
        return CN_EINPUT;
    }
    if (!!g_o.rays[0] != !!g_o.json[0]) {
        cn_err(CN_EINPUT, g_o.rays[0] ? "info: --rays VIEW needs --json OUT (the file to write the rays to)"
                                      : "info: --json OUT needs --rays VIEW (the view whose rays to write)");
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
    so.pixel_offset = g_o.pixel_offset;
    so.no_ndc = g_o.no_ndc;
    Scene s;
    int rc = scene_load(&s, g_o.data, &so);
    if (rc) { cn_report(); return rc; }
    int view = -1; /* --rays' camera, found before anything is printed */
    if (g_o.rays[0] && (rc = find_view(&s, g_o.rays, g_o.split, &view))) {
        cn_report();
        scene_free(&s);
        return rc;
    }
    print_info(&s);
    if (g_o.images) printf("decoded        every image of every split\n");
    if (g_o.cameras[0]) {
        json_t *j = cameras_json(&s);
        rc = cn_write_atomic_fn(g_o.cameras, dump_json, j);
        json_decref(j);
        if (rc) cn_report();
        else printf("cameras        written to %s\n", g_o.cameras);
    }
    if (!rc && g_o.rays[0]) {
        rc = write_rays(&s, view);
        if (rc) cn_report();
    }
    scene_free(&s);
    return rc;
}
