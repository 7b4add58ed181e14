/* ply.c - the standard 3DGS .ply (../shared/docs/splat-reference.md §1): a header parser of
 * its own, a body in binary_little_endian, binary_big_endian or ascii, and the writer in the
 * reference's layout (binary little-endian, normals zero, no comment).
 *
 * What the reader takes (and why):
 * - one `vertex` element, the first one; elements after it are ignored (their bytes are not
 *   read), an element before it is an error (its size would have to be known to skip it);
 * - its properties named and ordered as the reference writes them:
 *     x y z [nx ny nz] f_dc_0 f_dc_1 f_dc_2 f_rest_0 .. f_rest_{K-1} opacity
 *     scale_0 scale_1 scale_2 rot_0 rot_1 rot_2 rot_3
 *   every one `float` (or its alias `float32`), K = 0, 9, 24 or 45 (SH degree 0..3); the
 *   normals may be absent (gsplat's and other exporters omit them) and are never kept;
 *   scalar properties of any type after rot_3 (a fork's extras) are skipped, unless their
 *   names are the reference's (f_rest_9 or nx after rot_3 is misplaced, not extra);
 * - `comment` and `obj_info` lines anywhere in the header, blank lines, CRLF line ends;
 * - a body of exactly the vertex data when vertex is the last element (trailing bytes are
 *   an error: they mean a wrong count), every value finite, every quaternion non-zero.
 * The body's size is checked against the header's count before anything is allocated. */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "../util/util.h"
#include "splat.h"

#define PLY_MAX_PROPS 256
#define PLY_MAX_HEADER (1 << 20) /* bytes: a header longer than this is not a splat file */
#define PLY_WORD 64
#define PLY_MAX_STD (6 + 3 + 45 + 1 + 3 + 4)

enum { FMT_NONE, FMT_ASCII, FMT_LE, FMT_BE };

typedef struct {
    const char *name; /* the spelling in the file */
    const char *canon;/* the type it is (for messages) */
    int size;
    int is_float;     /* float32 */
} PlyType;

static const PlyType ply_types[] = {
    {"char", "char", 1, 0},     {"int8", "char", 1, 0},      {"uchar", "uchar", 1, 0},  {"uint8", "uchar", 1, 0},
    {"short", "short", 2, 0},   {"int16", "short", 2, 0},    {"ushort", "ushort", 2, 0}, {"uint16", "ushort", 2, 0},
    {"int", "int", 4, 0},       {"int32", "int", 4, 0},      {"uint", "uint", 4, 0},    {"uint32", "uint", 4, 0},
    {"float", "float", 4, 1},   {"float32", "float", 4, 1},  {"double", "double", 8, 0}, {"float64", "double", 8, 0},
};

static const PlyType *ply_type(const char *w) {
    for (size_t i = 0; i < sizeof ply_types / sizeof *ply_types; i++)
        if (strcmp(ply_types[i].name, w) == 0) return &ply_types[i];
    return NULL;
}

typedef struct {
    char name[PLY_WORD];
    const PlyType *type; /* of the value, or of the list's items */
    int list;
} PlyProp;

typedef struct {
    const char *file;
    int format;
    long long n;
    int np;
    PlyProp p[PLY_MAX_PROPS];
    int vertex_last; /* no element follows vertex */
    size_t body;     /* offset of the body */
    /* the layout, from check_layout */
    int normals, nrest, nstd; /* nstd: x .. rot_3, normals included */
    size_t row;               /* binary bytes per Gaussian */
} PlyHeader;

// --- the reference's property list ---------------------------------------------------------

/* The names the reference writes, in order (normals optional, nrest f_rest); returns their count. */
static int std_names(int normals, int nrest, char names[][PLY_WORD]) {
    int k = 0;
    static const char *const head[] = {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"};
    static const char *const tail[] = {"opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"};
    for (int i = 0; i < 9; i++)
        if (normals || i < 3 || i >= 6) snprintf(names[k++], PLY_WORD, "%s", head[i]);
    for (int i = 0; i < nrest; i++) snprintf(names[k++], PLY_WORD, "f_rest_%d", i);
    for (int i = 0; i < 8; i++) snprintf(names[k++], PLY_WORD, "%s", tail[i]);
    return k;
}

static int rest_to_degree(int nrest) {
    for (int d = 0; d <= SPLAT_MAX_SH_DEGREE; d++)
        if (nrest == 3 * SPLAT_REST_PER_CHANNEL(d)) return d;
    return -1;
}

/* Where the value of kept slot j (0..splats_floats_per_gaussian-1, the file's order without
 * normals) of Gaussian i lives in s. */
static float *slot_ptr(const Splats *s, int K3, long long i, int j) {
    if (j < 3) return &s->xyz[i * 3 + j];
    if (j < 6) return &s->f_dc[i * 3 + (j - 3)];
    if (j < 6 + K3) return &s->f_rest[i * K3 + (j - 6)];
    j -= 6 + K3;
    if (j == 0) return &s->opacity[i];
    if (j < 4) return &s->scale[i * 3 + (j - 1)];
    return &s->rot[i * 4 + (j - 4)];
}

// --- the header ----------------------------------------------------------------------------

/* Splits a line into words (spaces and tabs); returns their count, or -1 when a word is too
 * long or there are more than max. */
static int split_words(const char *line, size_t len, char w[][PLY_WORD], int max) {
    int n = 0;
    size_t i = 0;
    while (i < len) {
        while (i < len && (line[i] == ' ' || line[i] == '\t')) i++;
        if (i == len) break;
        if (n == max) return -1;
        size_t k = 0;
        while (i < len && line[i] != ' ' && line[i] != '\t') {
            if (k + 1 == PLY_WORD) return -1;
            w[n][k++] = line[i++];
        }
        w[n++][k] = 0;
    }
    return n;
}

/* A non-negative decimal count; returns 0 and sets *v, else writes why to err. */
static int parse_count(const char *w, long long *v, const char *what, char *err, size_t errn) {
    const char *p = w[0] == '+' ? w + 1 : w;
    int neg = p[0] == '-';
    if (neg) p++;
    if (!p[0] || strspn(p, "0123456789") != strlen(p)) {
        snprintf(err, errn, "%s count '%s' is not an integer", what, w);
        return -1;
    }
    if (neg && strspn(p, "0") != strlen(p)) {
        snprintf(err, errn, "%s count %s is negative", what, w);
        return -1;
    }
    while (p[0] == '0' && p[1]) p++;
    if (strlen(p) > 15) {
        snprintf(err, errn, "%s count %s is absurd (at most %d)", what, w, SPLATS_MAX_N);
        return -1;
    }
    *v = neg ? 0 : strtoll(p, NULL, 10);
    return 0;
}

static int parse_header(PlyHeader *h, const unsigned char *d, size_t len) {
    const char *f = h->file;
    if (len < 3 || memcmp(d, "ply", 3) != 0 || (len > 3 && d[3] != '\n' && d[3] != '\r'))
        return cn_err(CN_EINPUT, "%s: not a PLY file (it does not start with a 'ply' line)", f);
    size_t lim = len < PLY_MAX_HEADER ? len : PLY_MAX_HEADER, pos = 0;
    int ln = 0, in_vertex = 0, seen_vertex = 0, in_element = 0;
    for (;;) {
        const unsigned char *nl = memchr(d + pos, '\n', lim - pos);
        if (!nl) {
            if (lim < len)
                return cn_err(CN_EINPUT, "%s: no end_header in the first %d bytes (not a splat .ply?)", f, PLY_MAX_HEADER);
            return cn_err(CN_EINPUT, "%s: truncated header: no end_header line (%zu bytes)", f, len);
        }
        const char *line = (const char *)d + pos;
        size_t ll = (size_t)(nl - (d + pos));
        pos += ll + 1;
        ln++;
        if (ll && line[ll - 1] == '\r') ll--; /* CRLF */
        if (ln == 1) {
            if (ll != 3) return cn_err(CN_EINPUT, "%s: not a PLY file (the first line is not 'ply')", f);
            continue;
        }
        /* comments: any text (UTF-8 too), any length */
        if ((ll >= 7 && memcmp(line, "comment", 7) == 0 && (ll == 7 || line[7] == ' ' || line[7] == '\t')) ||
            (ll >= 8 && memcmp(line, "obj_info", 8) == 0 && (ll == 8 || line[8] == ' ' || line[8] == '\t')))
            continue;
        for (size_t i = 0; i < ll; i++) /* a PLY header is text; nothing unprintable reaches a message */
            if ((unsigned char)line[i] < 0x20 ? line[i] != '\t' : (unsigned char)line[i] >= 0x7f)
                return cn_err(CN_EINPUT, "%s: header line %d holds the byte 0x%02x (a PLY header is ASCII text)", f, ln,
                              (unsigned char)line[i]);
        char w[8][PLY_WORD];
        int nw = split_words(line, ll, w, 8);
        if (nw < 0) return cn_err(CN_EINPUT, "%s: header line %d: too many or too long words", f, ln);
        if (nw == 0) continue; /* a blank line */
        if (strcmp(w[0], "end_header") == 0) {
            if (nw != 1) return cn_err(CN_EINPUT, "%s: header line %d: text after end_header", f, ln);
            break;
        }
        if (strcmp(w[0], "format") == 0) {
            if (h->format != FMT_NONE) return cn_err(CN_EINPUT, "%s: header line %d: a second format line", f, ln);
            if (in_element) return cn_err(CN_EINPUT, "%s: header line %d: format after an element", f, ln);
            if (nw != 3) return cn_err(CN_EINPUT, "%s: header line %d: expected 'format TYPE 1.0'", f, ln);
            if (strcmp(w[1], "binary_little_endian") == 0) h->format = FMT_LE;
            else if (strcmp(w[1], "binary_big_endian") == 0) h->format = FMT_BE;
            else if (strcmp(w[1], "ascii") == 0) h->format = FMT_ASCII;
            else
                return cn_err(CN_EINPUT, "%s: format '%s' is not a PLY format (binary_little_endian, binary_big_endian, ascii)", f, w[1]);
            if (strcmp(w[2], "1.0") != 0) return cn_err(CN_EINPUT, "%s: PLY version '%s' (expected 1.0)", f, w[2]);
            continue;
        }
        if (strcmp(w[0], "element") == 0) {
            if (h->format == FMT_NONE) return cn_err(CN_EINPUT, "%s: header line %d: element before the format line", f, ln);
            if (nw != 3) return cn_err(CN_EINPUT, "%s: header line %d: expected 'element NAME COUNT'", f, ln);
            char err[200];
            long long c;
            int is_vertex = strcmp(w[1], "vertex") == 0;
            if (parse_count(w[2], &c, is_vertex ? "vertex" : w[1], err, sizeof err)) return cn_err(CN_EINPUT, "%s: %s", f, err);
            if (is_vertex) {
                if (seen_vertex) return cn_err(CN_EINPUT, "%s: header line %d: a second vertex element", f, ln);
                if (c > SPLATS_MAX_N)
                    return cn_err(CN_EINPUT, "%s: vertex count %lld is absurd (at most %d Gaussians)", f, c, SPLATS_MAX_N);
                h->n = c;
                seen_vertex = 1;
                h->vertex_last = 1;
            } else {
                if (!seen_vertex)
                    return cn_err(CN_EINPUT, "%s: element '%s' comes before 'vertex' (the Gaussians must be the first element)", f, w[1]);
                h->vertex_last = 0;
            }
            in_vertex = is_vertex;
            in_element = 1;
            continue;
        }
        if (strcmp(w[0], "property") == 0) {
            if (!in_element) return cn_err(CN_EINPUT, "%s: header line %d: property before any element", f, ln);
            int list = nw >= 2 && strcmp(w[1], "list") == 0;
            if (nw != (list ? 5 : 3))
                return cn_err(CN_EINPUT, "%s: header line %d: expected 'property TYPE NAME' or 'property list TYPE TYPE NAME'", f, ln);
            const PlyType *t = ply_type(w[list ? 3 : 1]);
            if (!t || (list && !ply_type(w[2])))
                return cn_err(CN_EINPUT, "%s: header line %d: unknown property type '%s'", f, ln,
                              list && !ply_type(w[2]) ? w[2] : w[list ? 3 : 1]);
            if (!in_vertex) continue;
            if (h->np == PLY_MAX_PROPS) return cn_err(CN_EINPUT, "%s: more than %d vertex properties", f, PLY_MAX_PROPS);
            PlyProp *p = &h->p[h->np++];
            snprintf(p->name, sizeof p->name, "%s", w[list ? 4 : 2]);
            p->type = t;
            p->list = list;
            continue;
        }
        return cn_err(CN_EINPUT, "%s: header line %d: unknown keyword '%s'", f, ln, w[0]);
    }
    if (h->format == FMT_NONE) return cn_err(CN_EINPUT, "%s: the header has no format line", f);
    if (!seen_vertex) return cn_err(CN_EINPUT, "%s: no vertex element (no Gaussians)", f);
    h->body = pos;
    return 0;
}

static int find_prop(const PlyHeader *h, const char *name) {
    for (int i = 0; i < h->np; i++)
        if (strcmp(h->p[i].name, name) == 0) return i;
    return -1;
}

#define ORDER_NOTE "x y z [nx ny nz] f_dc_0..2 f_rest_0..K-1 opacity scale_0..2 rot_0..3"

/* Positions [from, to) of the expected names against the file's properties. */
static int match_names(const PlyHeader *h, char exp[][PLY_WORD], int from, int to) {
    for (int j = from; j < to; j++) {
        if (j >= h->np) {
            if (j == 0) return cn_err(CN_EINPUT, "%s: the vertex element has no property (expected %s)", h->file, ORDER_NOTE);
            return cn_err(CN_EINPUT, "%s: property '%s' is missing (the properties end after '%s')", h->file, exp[j],
                          h->p[j - 1].name);
        }
        const PlyProp *p = &h->p[j];
        if (strcmp(p->name, exp[j]) != 0) {
            if (find_prop(h, exp[j]) < 0)
                return cn_err(CN_EINPUT, "%s: property '%s' is missing (property %d is '%s')", h->file, exp[j], j, p->name);
            return cn_err(CN_EINPUT, "%s: property '%s' is where '%s' is expected (the order is %s)", h->file, p->name,
                          exp[j], ORDER_NOTE);
        }
        if (p->list) return cn_err(CN_EINPUT, "%s: property %s is a list, expected float", h->file, p->name);
        if (!p->type->is_float)
            return cn_err(CN_EINPUT, "%s: property %s is %s, expected float", h->file, p->name, p->type->canon);
    }
    return 0;
}

static int check_layout(PlyHeader *h) {
    const char *f = h->file;
    char exp[PLY_MAX_STD][PLY_WORD];
    h->normals = h->np > 3 && strcmp(h->p[3].name, "nx") == 0;
    int base = 6 + 3 * h->normals; /* the first f_rest */
    std_names(h->normals, 0, exp);
    if (match_names(h, exp, 0, base)) return CN_EINPUT;
    int k = 0;
    char want[PLY_WORD];
    for (;; k++) {
        snprintf(want, sizeof want, "f_rest_%d", k);
        if (base + k >= h->np || strcmp(h->p[base + k].name, want) != 0) break;
    }
    if (base + k < h->np && strncmp(h->p[base + k].name, "f_rest_", 7) == 0) {
        if (find_prop(h, want) < 0)
            return cn_err(CN_EINPUT, "%s: property '%s' is missing (property %d is '%s')", f, want, base + k, h->p[base + k].name);
        return cn_err(CN_EINPUT, "%s: property '%s' is where '%s' is expected (the order is %s)", f, h->p[base + k].name,
                      want, ORDER_NOTE);
    }
    if (rest_to_degree(k) < 0)
        return cn_err(CN_EINPUT, "%s: %d f_rest properties, expected 0, 9, 24 or 45 (SH degree 0, 1, 2 or 3)", f, k);
    h->nrest = k;
    h->nstd = std_names(h->normals, k, exp);
    if (match_names(h, exp, base, h->nstd)) return CN_EINPUT;
    h->row = 4 * (size_t)h->nstd;
    for (int i = h->nstd; i < h->np; i++) {
        const PlyProp *p = &h->p[i];
        for (int j = 0; j < h->nstd; j++)
            if (strcmp(p->name, exp[j]) == 0) return cn_err(CN_EINPUT, "%s: property '%s' appears twice", f, p->name);
        static const char *const family[] = {"nx", "ny", "nz", "opacity", "f_dc_", "f_rest_", "scale_", "rot_"};
        for (int j = 0; j < 8; j++)
            if (j < 4 ? strcmp(p->name, family[j]) == 0 : strncmp(p->name, family[j], strlen(family[j])) == 0)
                return cn_err(CN_EINPUT, "%s: property '%s' comes after rot_3 (the order is %s)", f, p->name, ORDER_NOTE);
        if (p->list) return cn_err(CN_EINPUT, "%s: property %s (after rot_3) is a list, which is not supported", f, p->name);
        h->row += (size_t)p->type->size;
    }
    return 0;
}

// --- the body ------------------------------------------------------------------------------

static float get_f32(const unsigned char *b, int be) {
    uint32_t u;
    memcpy(&u, b, 4);
#if __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    if (be) u = __builtin_bswap32(u);
#else
    if (!be) u = __builtin_bswap32(u);
#endif
    float v;
    memcpy(&v, &u, 4);
    return v;
}

static int read_binary(const PlyHeader *h, const unsigned char *d, size_t len, Splats *s) {
    const unsigned char *b = d + h->body;
    int be = h->format == FMT_BE, K3 = h->nrest, nk = h->nstd - 3 * h->normals;
    for (long long i = 0; i < h->n; i++, b += h->row) {
        const unsigned char *q = b;
        for (int j = 0; j < nk; j++, q += 4) {
            if (j == 3 && h->normals) q += 12;
            *slot_ptr(s, K3, i, j) = get_f32(q, be);
        }
    }
    (void)len;
    return 0;
}

static int is_space(unsigned char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

static int read_ascii(const PlyHeader *h, const unsigned char *d, size_t len, Splats *s) {
    size_t pos = h->body;
    int K3 = h->nrest;
    for (long long i = 0; i < h->n; i++) {
        int slot = 0;
        for (int j = 0; j < h->np; j++) {
            const PlyProp *p = &h->p[j];
            while (pos < len && is_space(d[pos])) pos++;
            if (pos == len)
                return cn_err(CN_EINPUT, "%s: truncated: the text ends at Gaussian %lld of %lld, property %s", h->file, i, h->n,
                              p->name);
            char tok[PLY_WORD];
            size_t k = 0;
            while (pos < len && !is_space(d[pos])) {
                if (k + 1 == sizeof tok)
                    return cn_err(CN_EINPUT, "%s: Gaussian %lld: property %s: a value longer than %d characters", h->file, i,
                                  p->name, PLY_WORD - 1);
                tok[k++] = (char)d[pos++];
            }
            tok[k] = 0;
            char *end;
            errno = 0;
            float v = strtof(tok, &end);
            if (end == tok || *end || memchr(tok, 0, k)) {
                for (size_t c = 0; c < k; c++)
                    if ((unsigned char)tok[c] < 0x20 || (unsigned char)tok[c] >= 0x7f) tok[c] = '?';
                return cn_err(CN_EINPUT, "%s: Gaussian %lld: property %s: '%s' is not a number", h->file, i, p->name, tok);
            }
            int normal = h->normals && j >= 3 && j < 6;
            if (j < h->nstd && !normal) *slot_ptr(s, K3, i, slot++) = v;
        }
    }
    if (h->vertex_last) {
        while (pos < len && is_space(d[pos])) pos++;
        if (pos < len)
            return cn_err(CN_EINPUT, "%s: %zu bytes of text after the %lld Gaussians, and no element follows vertex (a wrong count?)",
                          h->file, len - pos, h->n);
    }
    return 0;
}

// --- validation ----------------------------------------------------------------------------

int splats_validate(const char *name, const Splats *s, int code) {
    int K3 = 3 * SPLAT_REST_PER_CHANNEL(s->sh_degree), nk = (int)splats_floats_per_gaussian(s->sh_degree);
    char names[PLY_MAX_STD][PLY_WORD];
    std_names(0, K3, names);
    for (long long i = 0; i < s->n; i++) {
        for (int j = 0; j < nk; j++) {
            float v = *slot_ptr(s, K3, i, j);
            if (!isfinite(v))
                return cn_err(code, "%s: Gaussian %lld: property %s is %s", name, i, names[j], isnan(v) ? "NaN" : v > 0 ? "+Inf" : "-Inf");
        }
        const float *q = &s->rot[i * 4];
        double n2 = (double)q[0] * q[0] + (double)q[1] * q[1] + (double)q[2] * q[2] + (double)q[3] * q[3];
        if (n2 < 1e-30)
            return cn_err(code, "%s: Gaussian %lld: the quaternion rot_0..3 (%g %g %g %g) is zero (|q| < 1e-15, cannot be normalised)",
                          name, i, q[0], q[1], q[2], q[3]);
    }
    return 0;
}

// --- reading -------------------------------------------------------------------------------

int splats_read_ply_mem(const char *name, const void *data, size_t len, Splats *s) {
    memset(s, 0, sizeof *s);
    PlyHeader *h = calloc(1, sizeof *h);
    if (!h) return cn_err(CN_ERUNTIME, "out of host memory");
    h->file = name;
    const unsigned char *d = data;
    int rc = parse_header(h, d, len);
    if (!rc) rc = check_layout(h);
    if (!rc) {
        /* the body against the count, before anything is allocated */
        size_t avail = len - h->body;
        if (h->format == FMT_ASCII) {
            unsigned long long least = (unsigned long long)h->n * (unsigned long long)h->np * 2;
            if (least > (unsigned long long)avail + 1)
                rc = cn_err(CN_EINPUT, "%s: truncated: %lld Gaussians of %d values need at least %llu bytes of text, the file has %zu after its header",
                            name, h->n, h->np, least - 1, avail);
        } else {
            unsigned long long need = (unsigned long long)h->n * h->row;
            if (need > avail)
                rc = cn_err(CN_EINPUT, "%s: truncated: %lld Gaussians of %zu bytes need %llu bytes after the header, the file has %zu",
                            name, h->n, h->row, need, avail);
            else if (h->vertex_last && need < avail)
                rc = cn_err(CN_EINPUT, "%s: %llu bytes after the %lld Gaussians, and no element follows vertex (a wrong count?)", name,
                            (unsigned long long)avail - need, h->n);
        }
    }
    if (!rc) rc = splats_alloc(s, (int)h->n, rest_to_degree(h->nrest));
    if (!rc) rc = h->format == FMT_ASCII ? read_ascii(h, d, len, s) : read_binary(h, d, len, s);
    if (!rc) rc = splats_validate(name, s, CN_EINPUT);
    if (rc) splats_free(s);
    free(h);
    return rc;
}

int splats_read_ply(const char *path, Splats *s) {
    memset(s, 0, sizeof *s);
    int fd = open(path, O_RDONLY);
    if (fd < 0) return cn_err(CN_EINPUT, "%s: cannot open: %s", path, strerror(errno));
    struct stat st;
    if (fstat(fd, &st) != 0) {
        close(fd);
        return cn_err(CN_EINPUT, "%s: cannot stat: %s", path, strerror(errno));
    }
    if (S_ISDIR(st.st_mode)) {
        close(fd);
        return cn_err(CN_EINPUT, "%s: is a directory, expected a .ply file", path);
    }
    /* a regular file is mapped (a 6M-Gaussian scene is 1.4 GB: no second copy); anything
     * else (a pipe) is read whole */
    if (S_ISREG(st.st_mode) && st.st_size > 0) {
        void *m = mmap(NULL, (size_t)st.st_size, PROT_READ, MAP_PRIVATE, fd, 0);
        close(fd);
        if (m == MAP_FAILED) return cn_err(CN_EINPUT, "%s: cannot map: %s", path, strerror(errno));
        int rc = splats_read_ply_mem(path, m, (size_t)st.st_size, s);
        munmap(m, (size_t)st.st_size);
        return rc;
    }
    close(fd);
    size_t len = 0;
    char *buf = cn_read_file(path, &len);
    if (!buf) return CN_EINPUT;
    int rc = splats_read_ply_mem(path, buf, len, s);
    free(buf);
    return rc;
}

// --- writing -------------------------------------------------------------------------------

static size_t header_text(char *buf, size_t cap, int n, int sh_degree) {
    char names[PLY_MAX_STD][PLY_WORD];
    int k = std_names(1, 3 * SPLAT_REST_PER_CHANNEL(sh_degree), names);
    size_t o = (size_t)snprintf(buf, cap, "ply\nformat binary_little_endian 1.0\nelement vertex %d\n", n);
    for (int i = 0; i < k; i++) o += (size_t)snprintf(buf + o, o < cap ? cap - o : 0, "property float %s\n", names[i]);
    o += (size_t)snprintf(buf + o, o < cap ? cap - o : 0, "end_header\n");
    return o;
}

size_t splats_ply_header_len(int n, int sh_degree) {
    char buf[4096];
    return header_text(buf, sizeof buf, n, sh_degree);
}

static void put_f32le(unsigned char *b, float v) {
    uint32_t u;
    memcpy(&u, &v, 4);
    b[0] = (unsigned char)u;
    b[1] = (unsigned char)(u >> 8);
    b[2] = (unsigned char)(u >> 16);
    b[3] = (unsigned char)(u >> 24);
}

int splats_write_ply_f(FILE *f, const Splats *s) {
    char hdr[4096];
    size_t hl = header_text(hdr, sizeof hdr, s->n, s->sh_degree);
    if (fwrite(hdr, 1, hl, f) != hl) return cn_err(CN_ERUNTIME, "writing a .ply: %s", strerror(errno));
    int K3 = 3 * SPLAT_REST_PER_CHANNEL(s->sh_degree), nk = (int)splats_floats_per_gaussian(s->sh_degree);
    size_t row = 4 * (size_t)(nk + 3);
    enum { CHUNK = 1024 };
    unsigned char *buf = malloc(row * CHUNK);
    if (!buf) return cn_err(CN_ERUNTIME, "out of host memory");
    int rc = 0;
    for (long long i0 = 0; i0 < s->n && !rc; i0 += CHUNK) {
        long long i1 = i0 + CHUNK < s->n ? i0 + CHUNK : s->n;
        unsigned char *b = buf;
        for (long long i = i0; i < i1; i++)
            for (int j = 0; j < nk; j++, b += 4) {
                if (j == 3) { /* the normals */
                    memset(b, 0, 12);
                    b += 12;
                }
                put_f32le(b, *slot_ptr(s, K3, i, j));
            }
        if (fwrite(buf, 1, (size_t)(b - buf), f) != (size_t)(b - buf))
            rc = cn_err(CN_ERUNTIME, "writing a .ply: %s", strerror(errno));
    }
    free(buf);
    return rc;
}

static int write_cb(FILE *f, void *arg) { return splats_write_ply_f(f, arg); }

int splats_write_ply(const char *path, const Splats *s) {
    if (s->n < 0 || s->n > SPLATS_MAX_N || s->sh_degree < 0 || s->sh_degree > SPLAT_MAX_SH_DEGREE)
        return cn_err(CN_ERUNTIME, "%s: cannot write %d Gaussians of SH degree %d", path, s->n, s->sh_degree);
    int rc = splats_validate(path, s, CN_ERUNTIME);
    if (rc) return rc;
    return cn_write_atomic_fn(path, write_cb, (void *)s);
}
