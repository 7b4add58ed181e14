/* llff.c - the LLFF loader, as nerf-pytorch@63a5a63 load_llff.py (load_llff_data with
 * recenter, bd_factor 0.75, no spherify) and run_nerf.py (llffhold, near/far, NDC) read
 * a capture. Reference: ../shared/docs/nerf-reference.md §7 "LLFF".
 * - DIR/poses_bounds.npy: N x 17, '<f8' (or '<f4'), C order, .npy format 1.0/2.0/3.0
 *   (llff_read_npy parses it; anything else is a one-line error naming the file). Row i:
 *   a row-major 3x5 [c2w 3x4 | (H, W, focal)] with rotation columns [down, right,
 *   backwards], then the near and far depth bounds (> 0, near <= far).
 * - Images: the files of DIR/images_K/ (K = --downscale > 1, when that folder exists:
 *   nerf-pytorch's `factor`; focal / K, the size of the folder's first image) or else
 *   DIR/images/ (full size; scene_finish area-filters them by K), those whose names end
 *   in JPG, jpg or png, sorted by name; their count must be N. Image i gets row i. RGB
 *   only (alpha ignored, as load_llff's [..., :3]).
 * - Intrinsics as run_nerf.py: every camera gets the focal of row 0 (hwf = poses[0]),
 *   H x W of the images, principal point (W/2, H/2); no +0.5 pixel offset, camera-z = 1
 *   directions.
 * - Poses, in double (load_llff casts to float32 first: its poses differ from these by
 *   float32 rounding, ~1e-7 relative): columns reordered to [right, up, backwards]
 *   ([c1, -c0, c2, t]); translations and bounds scaled by sc = 1 / (0.75 min(bounds));
 *   then recentred: every pose left-multiplied by the inverse of poses_avg (centre =
 *   the mean camera centre, z = normalise(sum of z axes), up = sum of y axes,
 *   x = normalise(up x z), y = normalise(z x x)).
 *   The world mapping: Camera.c2w_orig IS the rescaled, recentred pose (recentring is a
 *   rotation, which per-axis norm_scale/norm_offset cannot express), so norm_scale = 1,
 *   norm_offset = 0, and c2w = c2w_orig in float. The file's own world is not kept.
 * - Splits: test_every > 0 (llffhold): image i % test_every == 0 to test, the rest to
 *   train (nerf-pytorch also validates on the test images: no val split here);
 *   test_every <= 0: the single view nearest the average pose to test (load_llff's i_test).
 * - Bounds: NDC unless o->no_ndc (nerf-pytorch's default): s->ndc = 1, s->ndc_near = 1;
 *   the rays are moved to NDC on the device (kernels/ndc.cl), which sets each ray's near
 *   0 and far 1. The cameras and the scene keep the world bounds no_ndc uses, near =
 *   0.9 min(bounds), far = max(bounds) (SCENE_BOUNDS_FIXED). The scene box (the fast
 *   mode's grids; the vanilla model does not use it) is, in NDC, z in [-1, 1] and x, y
 *   wide enough for every camera's rays from the near bound to infinity (ndc_box: the
 *   NDC cube [-1, 1]^3 alone is the reference camera's frustum and clipped the others'
 *   corners); with no_ndc, the box of the camera centres grown by far on every side.
 * - Config (src/train/train.c scene_opts_from_config): factor -> downscale (unless
 *   downscale or half_res is given), llffhold -> test_every, no_ndc; spherify is
 *   rejected by the config check. */
#include "llff.h"

#include <dirent.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../img/image.h"
#include "../util/util.h"
#include "scene.h"
#include "scene_int.h"

#define LLFF_COLS 17
#define LLFF_MAXROWS 1000000

// --- .npy ----------------------------------------------------------------------------
typedef struct {
    const char *beg, *p, *end;
    const char *path;
} Hdr;

/* The header text, printable and shortened, for messages. */
static void hdr_show(const Hdr *h, char *out, size_t n) {
    size_t k = 0, len = (size_t)(h->end - h->beg);
    while (len > 0 && (h->beg[len - 1] == ' ' || h->beg[len - 1] == '\n')) len--;
    for (size_t i = 0; i < len && k + 4 < n; i++) {
        unsigned char ch = (unsigned char)h->beg[i];
        out[k++] = ch >= 32 && ch < 127 ? (char)ch : '?';
        if (i == 99 && len > 100) {
            memcpy(out + k, "...", 3);
            k += 3;
            break;
        }
    }
    out[k] = 0;
}

static int hdr_err(const Hdr *h, const char *what) {
    char show[128];
    hdr_show(h, show, sizeof show);
    return cn_err(CN_EINPUT, "%s: malformed .npy header: %s at character %d of \"%s\"", h->path, what,
                  (int)(h->p - h->beg), show);
}

static void hskip(Hdr *h) {
    while (h->p < h->end && (*h->p == ' ' || *h->p == '\t' || *h->p == '\n' || *h->p == '\r')) h->p++;
}

static int hchar(Hdr *h, char c) {
    hskip(h);
    if (h->p < h->end && *h->p == c) {
        h->p++;
        return 1;
    }
    return 0;
}

/* A quoted Python string (no escapes). */
static int hstr(Hdr *h, char *out, size_t n) {
    hskip(h);
    if (h->p >= h->end || (*h->p != '\'' && *h->p != '"')) return hdr_err(h, "expected a quoted string");
    char q = *h->p++;
    size_t k = 0;
    while (h->p < h->end && *h->p != q) {
        if (*h->p == '\\') return hdr_err(h, "escapes in strings are not supported");
        if (k + 1 < n) out[k++] = *h->p;
        h->p++;
    }
    if (h->p >= h->end) return hdr_err(h, "unterminated string");
    h->p++;
    out[k] = 0;
    return 0;
}

static int hword(Hdr *h, const char *w) {
    hskip(h);
    size_t n = strlen(w);
    if ((size_t)(h->end - h->p) >= n && !memcmp(h->p, w, n)) {
        h->p += n;
        return 1;
    }
    return 0;
}

/* (a, b, ...) of non-negative integers: up to 8 dimensions. */
static int htuple(Hdr *h, long long *dims, int *ndim) {
    if (!hchar(h, '(')) return hdr_err(h, "expected '(' for 'shape'");
    *ndim = 0;
    for (;;) {
        if (hchar(h, ')')) return 0;
        hskip(h);
        if (h->p >= h->end || *h->p < '0' || *h->p > '9') return hdr_err(h, "expected a non-negative integer in 'shape'");
        long long v = 0;
        while (h->p < h->end && *h->p >= '0' && *h->p <= '9') {
            if (v > 1000000000000LL) return hdr_err(h, "a 'shape' dimension is too large");
            v = v * 10 + (*h->p++ - '0');
        }
        if (h->p < h->end && (*h->p == 'L' || *h->p == 'l')) h->p++; /* Python 2 longs */
        if (*ndim >= 8) return hdr_err(h, "more than 8 dimensions in 'shape'");
        dims[(*ndim)++] = v;
        if (hchar(h, ',')) continue;
        if (hchar(h, ')')) return 0;
        return hdr_err(h, "expected ',' or ')' in 'shape'");
    }
}

typedef struct {
    char descr[32];
    int fortran;
    long long dims[8];
    int ndim;
} NpyHdr;

/* numpy's header dict: exactly the keys 'descr', 'fortran_order' and 'shape'. */
static int parse_header(Hdr *h, NpyHdr *o) {
    int have[3] = {0, 0, 0};
    if (!hchar(h, '{')) return hdr_err(h, "expected '{'");
    for (;;) {
        if (hchar(h, '}')) break;
        char key[64];
        int rc = hstr(h, key, sizeof key);
        if (rc) return rc;
        if (!hchar(h, ':')) return hdr_err(h, "expected ':' after a key");
        if (!strcmp(key, "descr")) {
            hskip(h);
            if (h->p < h->end && *h->p == '[')
                return cn_err(CN_EINPUT, "%s: the .npy array has a structured dtype (a list 'descr'), expected '<f8'",
                              h->path);
            if ((rc = hstr(h, o->descr, sizeof o->descr))) return rc;
            have[0] = 1;
        } else if (!strcmp(key, "fortran_order")) {
            if (hword(h, "True")) o->fortran = 1;
            else if (hword(h, "False")) o->fortran = 0;
            else return hdr_err(h, "expected True or False for 'fortran_order'");
            have[1] = 1;
        } else if (!strcmp(key, "shape")) {
            if ((rc = htuple(h, o->dims, &o->ndim))) return rc;
            have[2] = 1;
        } else {
            return cn_err(CN_EINPUT, "%s: the .npy header has an unexpected key '%s' (only descr, fortran_order, shape)",
                          h->path, key);
        }
        if (hchar(h, ',')) continue;
        if (hchar(h, '}')) break;
        return hdr_err(h, "expected ',' or '}'");
    }
    static const char *const names[3] = {"descr", "fortran_order", "shape"};
    for (int k = 0; k < 3; k++)
        if (!have[k]) return cn_err(CN_EINPUT, "%s: the .npy header has no '%s'", h->path, names[k]);
    return 0;
}

static void shape_str(const NpyHdr *o, char *out, size_t n) {
    size_t k = (size_t)snprintf(out, n, "(");
    for (int i = 0; i < o->ndim && k < n; i++)
        k += (size_t)snprintf(out + k, n - k, "%s%lld", i ? ", " : "", o->dims[i]);
    if (k < n) snprintf(out + k, n - k, o->ndim == 1 ? ",)" : ")");
}

static uint64_t le(const unsigned char *b, int n) {
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; i--) v = v << 8 | b[i];
    return v;
}

int llff_read_npy(const char *path, double **data, int *rows, int *cols) {
    *data = NULL;
    *rows = *cols = 0;
    if (cn_is_dir(path)) return cn_err(CN_EINPUT, "%s: is a directory, not a .npy file", path);
    if (!cn_file_exists(path)) return cn_err(CN_EINPUT, "%s: file not found", path);
    size_t len = 0;
    unsigned char *b = (unsigned char *)cn_read_file(path, &len);
    if (!b) return CN_EINPUT;
    int rc = 0;
    size_t hstart = 0, hlen = 0;
    if (len < 10 || memcmp(b, "\x93NUMPY", 6)) {
        rc = cn_err(CN_EINPUT, "%s: not a .npy file (no \\x93NUMPY magic)", path);
        goto done;
    }
    if (b[6] < 1 || b[6] > 3 || b[7] != 0) {
        rc = cn_err(CN_EINPUT, "%s: .npy format version %d.%d is not 1.0, 2.0 or 3.0", path, b[6], b[7]);
        goto done;
    }
    if (b[6] == 1) {
        hstart = 10;
        hlen = (size_t)le(b + 8, 2);
    } else {
        if (len < 12) {
            rc = cn_err(CN_EINPUT, "%s: truncated .npy header (%zu bytes)", path, len);
            goto done;
        }
        hstart = 12;
        hlen = (size_t)le(b + 8, 4);
    }
    if (hlen > len - hstart) {
        rc = cn_err(CN_EINPUT, "%s: truncated .npy header (its length %zu runs past the end of the %zu-byte file)", path,
                    hlen, len);
        goto done;
    }
    NpyHdr nh;
    memset(&nh, 0, sizeof nh);
    Hdr h = {(const char *)b + hstart, (const char *)b + hstart, (const char *)b + hstart + hlen, path};
    if ((rc = parse_header(&h, &nh))) goto done;
    int isz = 0;
    if (!strcmp(nh.descr, "<f8")) isz = 8;
    else if (!strcmp(nh.descr, "<f4")) isz = 4;
    else if (!strcmp(nh.descr, ">f8") || !strcmp(nh.descr, ">f4")) {
        rc = cn_err(CN_EINPUT, "%s: dtype '%s' is big-endian; only little-endian float64 '<f8' or float32 '<f4' is read",
                    path, nh.descr);
        goto done;
    } else {
        rc = cn_err(CN_EINPUT, "%s: dtype '%s' is not float64 ('<f8') or float32 ('<f4')", path, nh.descr);
        goto done;
    }
    if (nh.fortran) {
        rc = cn_err(CN_EINPUT, "%s: fortran_order is True; only C-order arrays are read (save with np.ascontiguousarray)",
                    path);
        goto done;
    }
    char shp[160];
    shape_str(&nh, shp, sizeof shp);
    if (nh.ndim != 2 || nh.dims[1] != LLFF_COLS) {
        rc = cn_err(CN_EINPUT, "%s: shape %s is not (N, %d) (per image a 3x5 pose and near, far)", path, shp, LLFF_COLS);
        goto done;
    }
    if (nh.dims[0] < 1 || nh.dims[0] > LLFF_MAXROWS) {
        rc = cn_err(CN_EINPUT, "%s: shape %s: N = %lld images is outside 1..%d", path, shp, nh.dims[0], LLFF_MAXROWS);
        goto done;
    }
    size_t n = (size_t)nh.dims[0] * LLFF_COLS, need = n * (size_t)isz, off = hstart + hlen, have = len - off;
    if (have < need) {
        rc = cn_err(CN_EINPUT, "%s: data truncated: shape %s '%s' needs %zu bytes after the %zu-byte header, the file has %zu",
                    path, shp, nh.descr, need, off, have);
        goto done;
    }
    if (have > need) {
        rc = cn_err(CN_EINPUT, "%s: %zu unexpected bytes after the data of shape %s '%s' (corrupt, or not one array)", path,
                    have - need, shp, nh.descr);
        goto done;
    }
    double *v = cn_malloc(n * sizeof(double));
    for (size_t i = 0; i < n; i++) {
        const unsigned char *q = b + off + i * (size_t)isz;
        if (isz == 8) {
            uint64_t u = le(q, 8);
            memcpy(&v[i], &u, 8);
        } else {
            uint32_t u = (uint32_t)le(q, 4);
            float f;
            memcpy(&f, &u, 4);
            v[i] = f;
        }
    }
    *data = v;
    *rows = (int)nh.dims[0];
    *cols = LLFF_COLS;
done:
    free(b);
    return rc;
}

// --- images --------------------------------------------------------------------------
/* load_llff's filter: names ending in JPG, jpg or png (case as written). */
static int is_image_name(const char *f) {
    size_t n = strlen(f);
    return n >= 3 && (!strcmp(f + n - 3, "JPG") || !strcmp(f + n - 3, "jpg") || !strcmp(f + n - 3, "png"));
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

static void free_names(char **names, int n) {
    for (int i = 0; i < n; i++) free(names[i]);
    free(names);
}

/* The image names of imgdir, sorted (Python's sorted(): by code point, = strcmp on UTF-8). */
static int list_images(const char *imgdir, char ***out, int *count) {
    *out = NULL;
    *count = 0;
    DIR *d = opendir(imgdir);
    if (!d) return cn_err(CN_EINPUT, "%s: cannot read the image directory", imgdir);
    char **names = NULL;
    int n = 0, cap = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        if (!is_image_name(e->d_name)) continue;
        if (n == cap) {
            cap = cap ? 2 * cap : 64;
            names = cn_realloc(names, (size_t)cap * sizeof *names);
        }
        names[n++] = cn_strdup(e->d_name);
    }
    closedir(d);
    if (n > 1) qsort(names, (size_t)n, sizeof *names, cmp_str);
    *out = names;
    *count = n;
    return 0;
}

// --- poses ------------------------------------------------------------------------------
static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void cross3(const double *a, const double *b, double *c) {
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}
/* v / |v|; 0 when |v| is not a usable length. */
static int normalise3(double *v) {
    double n = sqrt(dot3(v, v));
    if (!(n > 1e-12) || !isfinite(n)) return 0;
    for (int k = 0; k < 3; k++) v[k] /= n;
    return 1;
}

/* load_llff's poses_avg: columns x, y, z, centre of the average pose (row-major 3x4). */
static int poses_avg(const double *P, int n, double avg[12]) {
    double c[3] = {0, 0, 0}, z[3] = {0, 0, 0}, up[3] = {0, 0, 0}, x[3], y[3];
    for (int i = 0; i < n; i++)
        for (int r = 0; r < 3; r++) {
            c[r] += P[i * 12 + r * 4 + 3];
            z[r] += P[i * 12 + r * 4 + 2];
            up[r] += P[i * 12 + r * 4 + 1];
        }
    for (int r = 0; r < 3; r++) c[r] /= n;
    if (!normalise3(z)) return 0;
    cross3(up, z, x);
    if (!normalise3(x)) return 0;
    cross3(z, x, y);
    if (!normalise3(y)) return 0;
    for (int r = 0; r < 3; r++) {
        avg[r * 4 + 0] = x[r];
        avg[r * 4 + 1] = y[r];
        avg[r * 4 + 2] = z[r];
        avg[r * 4 + 3] = c[r];
    }
    return 1;
}

static const char *col_name(int k, char *buf, size_t n) {
    if (k == 15) return "near";
    if (k == 16) return "far";
    int r = k / 5, c = k % 5;
    if (c == 4) return r == 0 ? "H" : r == 1 ? "W" : "focal";
    snprintf(buf, n, "c2w[%d][%d]", r, c);
    return buf;
}

/* Finite values, positive focal (row 0's is used), 0 < near <= far per row. */
static int check_rows(const double *v, int n, const char *path) {
    for (int i = 0; i < n; i++) {
        const double *row = v + (size_t)i * LLFF_COLS;
        for (int k = 0; k < LLFF_COLS; k++) {
            char nm[32];
            if (!isfinite(row[k]))
                return cn_err(CN_EINPUT, "%s: row %d: column %d (%s) is not finite (%g)", path, i, k,
                              col_name(k, nm, sizeof nm), row[k]);
            if (fabs(row[k]) > 1e30)
                return cn_err(CN_EINPUT, "%s: row %d: column %d (%s) = %g is beyond single precision", path, i, k,
                              col_name(k, nm, sizeof nm), row[k]);
        }
        if (!(row[15] > 0) || !(row[16] >= row[15]))
            return cn_err(CN_EINPUT, "%s: row %d: bounds near %g far %g are not valid (0 < near <= far)", path, i,
                          row[15], row[16]);
    }
    if (!(v[14] > 0)) return cn_err(CN_EINPUT, "%s: row 0: column 14 (focal) = %g must be positive", path, v[14]);
    return 0;
}

/* The recentred, rescaled c2w (n x 3x4 row-major) and bounds (n x 2) of the rows, as
 * load_llff_data: reorder, bd_factor 0.75, recenter_poses. */
static int convert_poses(const double *v, int n, const char *path, double *P, double *bds) {
    double bmin = INFINITY;
    for (int i = 0; i < n; i++) {
        const double *row = v + (size_t)i * LLFF_COLS;
        double *M = P + (size_t)i * 12;
        for (int r = 0; r < 3; r++) {
            const double *q = row + r * 5; /* [down, right, back, t, hwf] */
            M[r * 4 + 0] = q[1];
            M[r * 4 + 1] = -q[0];
            M[r * 4 + 2] = q[2];
            M[r * 4 + 3] = q[3];
        }
        bds[2 * i] = row[15];
        bds[2 * i + 1] = row[16];
        bmin = fmin(bmin, fmin(row[15], row[16]));
    }
    double sc = 1.0 / (bmin * 0.75);
    for (int i = 0; i < n; i++) {
        for (int r = 0; r < 3; r++) P[i * 12 + r * 4 + 3] *= sc;
        bds[2 * i] *= sc;
        bds[2 * i + 1] *= sc;
    }
    double A[12];
    if (!poses_avg(P, n, A))
        return cn_err(CN_EINPUT,
                      "%s: the average camera pose is undefined (the viewing directions or up vectors cancel out): not "
                      "a forward-facing capture",
                      path);
    /* inv([A | c]) [R | t] = [A^T R | A^T (t - c)] */
    for (int i = 0; i < n; i++) {
        double *M = P + (size_t)i * 12, out[12];
        for (int r = 0; r < 3; r++) {
            for (int k = 0; k < 3; k++) {
                double s = 0;
                for (int j = 0; j < 3; j++) s += A[j * 4 + r] * M[j * 4 + k];
                out[r * 4 + k] = s;
            }
            double s = 0;
            for (int j = 0; j < 3; j++) s += A[j * 4 + r] * (M[j * 4 + 3] - A[j * 4 + 3]);
            out[r * 4 + 3] = s;
        }
        memcpy(M, out, sizeof out);
    }
    return 0;
}

// --- the scene ---------------------------------------------------------------------------
/* The NDC box (kernels/ndc.cl, near plane n = 1) that holds every camera's rays between
 * the scene's near bound and infinity: z in [-1, 1], x and y the extremes of the four
 * image-corner rays of every camera at the depth s->near (NDC z = 1 - 2/near) and at
 * NDC z = 1 (a projective map: the frustum's image is the hull of its corner rays), 1 %
 * wider, and at least [-1, 1]. nerf-pytorch's NDC cube is the reference camera's
 * frustum only: the other cameras' corner rays leave it (on a rig of 17 views, 25 % of
 * the rays before the far bound), and a box that clips them renders those corners
 * black (the fast mode's grids cover the box; the vanilla model does not use it). */
static void ndc_box(Scene *s, const double *P, int n, int w, int h, double focal) {
    double ax = -focal / (0.5 * w), ay = -focal / (0.5 * h), nn = 1.0;
    double zc = 1.0 - 2.0 * nn / fmax((double)s->near, 1.0 + 1e-6), lo[2] = {-1, -1}, hi[2] = {1, 1};
    for (int i = 0; i < n; i++) {
        const double *M = P + (size_t)i * 12;
        for (int k = 0; k < 4; k++) {
            double dc[3] = {((k & 1 ? w : 0) - 0.5 * w) / focal, -((k & 2 ? h : 0) - 0.5 * h) / focal, -1.0}, d[3],
                   o[3];
            for (int r = 0; r < 3; r++) {
                d[r] = M[r * 4] * dc[0] + M[r * 4 + 1] * dc[1] + M[r * 4 + 2] * dc[2];
                o[r] = M[r * 4 + 3];
            }
            if (!(d[2] < -1e-9)) continue; /* a corner ray that does not go forward: no NDC point */
            double t = -(nn + o[2]) / d[2];
            for (int r = 0; r < 3; r++) o[r] += t * d[r];
            double O[3] = {ax * o[0] / o[2], ay * o[1] / o[2], 1.0 + 2.0 * nn / o[2]};
            double D[3] = {ax * (d[0] / d[2] - o[0] / o[2]), ay * (d[1] / d[2] - o[1] / o[2]), -2.0 * nn / o[2]};
            if (!(D[2] > 0) || !isfinite(O[0] + O[1] + O[2] + D[0] + D[1])) continue;
            for (int e = 0; e < 2; e++) {
                double tt = ((e ? 1.0 : zc) - O[2]) / D[2];
                for (int a = 0; a < 2; a++) {
                    double x = O[a] + tt * D[a];
                    lo[a] = fmin(lo[a], x);
                    hi[a] = fmax(hi[a], x);
                }
            }
        }
    }
    for (int a = 0; a < 2; a++) {
        double pad = 0.01 * (hi[a] - lo[a]);
        s->box_min[a] = (float)(lo[a] < -1 ? lo[a] - pad : -1.0);
        s->box_max[a] = (float)(hi[a] > 1 ? hi[a] + pad : 1.0);
    }
}

int scene_load_llff(Scene *s, const char *dir, const SceneOpts *o) {
    char npy[2048];
    cn_path_join(npy, sizeof npy, dir, "poses_bounds.npy");
    scene_init(s, "llff", dir, npy, o, 0, 0, 0);
    for (int k = 0; k < 3; k++) { /* the NDC cube */
        s->box_min[k] = -1.0f;
        s->box_max[k] = 1.0f;
    }
    s->bounds = SCENE_BOUNDS_FIXED;
    s->ndc = 1;
    s->ndc_near = 1.0f;

    double *v = NULL, *P = NULL, *bds = NULL;
    char **names = NULL;
    int n = 0, cols = 0, nimg = 0, rc;
    if ((rc = llff_read_npy(npy, &v, &n, &cols))) goto fail;
    if ((rc = check_rows(v, n, npy))) goto fail;

    /* images_K (nerf-pytorch's factor) or images/ for scene_finish to downscale */
    char imgdir[2048];
    int factor = o->downscale > 1 ? o->downscale : 1, pre = 0;
    if (factor > 1) {
        char sub[32];
        snprintf(sub, sizeof sub, "images_%d", factor);
        cn_path_join(imgdir, sizeof imgdir, dir, sub);
        pre = cn_is_dir(imgdir);
    }
    if (!pre) {
        cn_path_join(imgdir, sizeof imgdir, dir, "images");
        if (!cn_is_dir(imgdir)) {
            if (factor > 1)
                rc = cn_err(CN_EINPUT, "%s: no images_%d/ or images/ directory beside poses_bounds.npy", dir, factor);
            else
                rc = cn_err(CN_EINPUT, "%s: no images/ directory beside poses_bounds.npy", dir);
            goto fail;
        }
    }
    if ((rc = list_images(imgdir, &names, &nimg))) goto fail;
    if (nimg != n) {
        rc = cn_err(CN_EINPUT, "%s: %d images (names ending in JPG, jpg or png) but %s has %d rows", imgdir, nimg, npy, n);
        goto fail;
    }
    for (int i = 0; i < n; i++)
        if (strlen(imgdir) + 1 + strlen(names[i]) >= sizeof s->cams[0].file) {
            rc = cn_err(CN_EINPUT, "%s: the image path %s/%s is too long", npy, imgdir, names[i]);
            goto fail;
        }
    int w = 0, h = 0;
    {
        char first[2048];
        snprintf(first, sizeof first, "%s/%s", imgdir, names[0]);
        if ((rc = img_probe(first, &w, &h, NULL))) goto fail;
    }
    double focal = v[14] / (pre ? factor : 1);

    P = cn_malloc(sizeof(double) * 12 * (size_t)n);
    bds = cn_malloc(sizeof(double) * 2 * (size_t)n);
    if ((rc = convert_poses(v, n, npy, P, bds))) goto fail;
    double bmin = INFINITY, bmax = 0;
    for (int i = 0; i < 2 * n; i++) {
        bmin = fmin(bmin, bds[i]);
        bmax = fmax(bmax, bds[i]);
    }
    s->near = (float)(0.9 * bmin);
    s->far = (float)bmax;

    int holdout = -1;
    if (o->test_every <= 0) { /* load_llff's i_test: the view nearest the average pose */
        double A[12], best = INFINITY;
        if (!poses_avg(P, n, A)) {
            rc = cn_err(CN_EINPUT, "%s: the average camera pose is undefined: not a forward-facing capture", npy);
            goto fail;
        }
        for (int i = 0; i < n; i++) {
            double d2 = 0;
            for (int r = 0; r < 3; r++) d2 += (A[r * 4 + 3] - P[i * 12 + r * 4 + 3]) * (A[r * 4 + 3] - P[i * 12 + r * 4 + 3]);
            if (d2 < best) {
                best = d2;
                holdout = i;
            }
        }
    }
    for (int i = 0; i < n; i++) {
        int split = o->test_every > 0 ? (i % o->test_every == 0 ? SPLIT_TEST : SPLIT_TRAIN)
                                      : (i == holdout ? SPLIT_TEST : SPLIT_TRAIN);
        Camera *c = scene_add_camera(s, split, i);
        scene_set_file(c, imgdir, names[i]);
        c->w = w;
        c->h = h;
        c->fx = c->fy = (float)focal;
        c->cx = 0.5f * (float)w;
        c->cy = 0.5f * (float)h;
        memcpy(c->c2w_orig, P + (size_t)i * 12, 12 * sizeof(double));
        c->c2w_orig[12] = c->c2w_orig[13] = c->c2w_orig[14] = 0;
        c->c2w_orig[15] = 1;
        char field[64];
        snprintf(field, sizeof field, "row %d (the recentred pose)", i);
        if ((rc = scene_check_pose(c->c2w_orig, npy, field))) goto fail;
    }
    if (!o->no_ndc) ndc_box(s, P, n, w, h, focal);
    if (o->no_ndc) {
        /* world rays: nerf-pytorch's no_ndc bounds, and a box around the cameras reaching far */
        s->ndc = 0;
        s->ndc_near = 0;
        for (int k = 0; k < 3; k++) {
            double lo = INFINITY, hi = -INFINITY;
            for (int i = 0; i < n; i++) {
                lo = fmin(lo, P[i * 12 + k * 4 + 3]);
                hi = fmax(hi, P[i * 12 + k * 4 + 3]);
            }
            s->box_min[k] = (float)(lo - bmax);
            s->box_max[k] = (float)(hi + bmax);
        }
    }
    SceneOpts o2 = *o;
    if (pre) o2.downscale = 1; /* images_K are already that size */
    rc = scene_finish(s, &o2, 0);
    if (rc) goto fail;
    free(v);
    free(P);
    free(bds);
    free_names(names, nimg);
    return 0;
fail:
    free(v);
    free(P);
    free(bds);
    free_names(names, nimg);
    scene_free(s);
    return rc;
}
