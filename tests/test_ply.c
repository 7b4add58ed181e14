/* test_ply.c - the 3DGS .ply reader and writer (src/splat/ply.c): byte-identical round trips
 * at every SH degree, files written by Python's plyfile as the reference's save_ply does
 * (tests/fixtures/make_ply_fixture.py: binary little-endian, ascii, big-endian), what real
 * files hold beside the Gaussians (comments, CRLF, float32, no normals, extra properties and
 * elements), every bad input with its one-line message, a huge count in a small file, the
 * device-memory check, and `clnerf info --splats`. No OpenCL device is used. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include "harness.h"
#include "splat/splat.h"
#include "util/util.h"

#define FIX "tests/fixtures/"

/* The recorded error contains every needle (NULL-terminated) and is one line. */
static void expect_err_v(const char *first, ...) {
    const char *m = cn_errmsg();
    if (strchr(m, '\n')) fail_msg("error '%s' is more than one line", m);
    va_list ap;
    va_start(ap, first);
    for (const char *s = first; s; s = va_arg(ap, const char *))
        if (!strstr(m, s)) {
            va_end(ap);
            fail_msg("error '%s' lacks '%s'", m, s);
        }
    va_end(ap);
}
#define expect_err(...) expect_err_v(__VA_ARGS__, (const char *)NULL)

// ---------------------------------------------------------------------------
// the values make_ply_fixture.py writes

static float fixture_value(int i, int j, int nrest) {
    if (i == 0 && j == 3) return -0.0f;
    if (i == 1 && j == 6 + nrest) return 0x1p-149f;
    if (i == 2 && j == 0) return 3.40282347e38f;
    return (float)((((long)i * 131 + (long)j * 17) % 2001 - 1000) / 128.0);
}

/* The kept value j of Gaussian i (x y z f_dc f_rest opacity scale rot). */
static float *slot(const Splats *s, int i, int j) {
    int K3 = 3 * SPLAT_REST_PER_CHANNEL(s->sh_degree);
    if (j < 3) return &s->xyz[i * 3 + j];
    if (j < 6) return &s->f_dc[i * 3 + j - 3];
    if (j < 6 + K3) return &s->f_rest[i * K3 + j - 6];
    j -= 6 + K3;
    if (j == 0) return &s->opacity[i];
    if (j < 4) return &s->scale[i * 3 + j - 1];
    return &s->rot[i * 4 + j - 4];
}

static void fill_fixture(Splats *s, int n, int deg) {
    assert_int_equal(splats_alloc(s, n, deg), 0);
    int nk = (int)splats_floats_per_gaussian(deg), nrest = 3 * SPLAT_REST_PER_CHANNEL(deg);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < nk; j++) *slot(s, i, j) = fixture_value(i, j, nrest);
}

/* Bit for bit (so -0.0 and subnormals count). */
static void expect_same(const Splats *a, const Splats *b) {
    assert_int_equal(a->n, b->n);
    assert_int_equal(a->sh_degree, b->sh_degree);
    int nk = (int)splats_floats_per_gaussian(a->sh_degree);
    for (int i = 0; i < a->n; i++)
        for (int j = 0; j < nk; j++)
            if (memcmp(slot(a, i, j), slot(b, i, j), 4) != 0)
                fail_msg("Gaussian %d value %d: %a != %a", i, j, (double)*slot(a, i, j), (double)*slot(b, i, j));
}

static char *read_all(const char *path, size_t *len) {
    char *b = cn_read_file(path, len);
    if (!b) fail_msg("%s", cn_errmsg());
    return b;
}

static const char *tmp_path(const char *name) {
    static char p[4][1024];
    static int k;
    k = (k + 1) % 4;
    snprintf(p[k], sizeof p[k], "%s/%s", th_tmpdir(), name);
    return p[k];
}

// ---------------------------------------------------------------------------
// building files: a property list, a body in any type, any header around it

typedef struct {
    char name[32];
    char type[16];
    int list;
} Prop;

typedef struct {
    Prop p[80];
    int n;
} Props;

static void add(Props *ps, const char *name, const char *type) {
    snprintf(ps->p[ps->n].name, sizeof ps->p[0].name, "%s", name);
    snprintf(ps->p[ps->n].type, sizeof ps->p[0].type, "%s", type);
    ps->p[ps->n++].list = 0;
}

/* The reference's properties (normals optional), every one of type t. */
static Props std_props(int deg, int normals, const char *t) {
    Props ps = {.n = 0};
    add(&ps, "x", t), add(&ps, "y", t), add(&ps, "z", t);
    if (normals) add(&ps, "nx", t), add(&ps, "ny", t), add(&ps, "nz", t);
    char b[32];
    for (int i = 0; i < 3; i++) snprintf(b, sizeof b, "f_dc_%d", i), add(&ps, b, t);
    for (int i = 0; i < 3 * SPLAT_REST_PER_CHANNEL(deg); i++) snprintf(b, sizeof b, "f_rest_%d", i), add(&ps, b, t);
    add(&ps, "opacity", t);
    for (int i = 0; i < 3; i++) snprintf(b, sizeof b, "scale_%d", i), add(&ps, b, t);
    for (int i = 0; i < 4; i++) snprintf(b, sizeof b, "rot_%d", i), add(&ps, b, t);
    return ps;
}

static int find(const Props *ps, const char *name) {
    for (int i = 0; i < ps->n; i++)
        if (!strcmp(ps->p[i].name, name)) return i;
    return -1;
}

/* The value a property of Gaussian i gets from s (normals 0, anything else 7). */
static double value_of(const Splats *s, int i, const char *name) {
    int K3 = 3 * SPLAT_REST_PER_CHANNEL(s->sh_degree), k;
    if (!strcmp(name, "x")) return s->xyz[i * 3];
    if (!strcmp(name, "y")) return s->xyz[i * 3 + 1];
    if (!strcmp(name, "z")) return s->xyz[i * 3 + 2];
    if (sscanf(name, "f_dc_%d", &k) == 1) return s->f_dc[i * 3 + k];
    if (sscanf(name, "f_rest_%d", &k) == 1) return k < K3 ? s->f_rest[i * K3 + k] : 0.5;
    if (!strcmp(name, "opacity")) return s->opacity[i];
    if (sscanf(name, "scale_%d", &k) == 1) return s->scale[i * 3 + k];
    if (sscanf(name, "rot_%d", &k) == 1) return s->rot[i * 4 + k];
    if (name[0] == 'n' && name[2] == 0) return 0.0;
    return 7.0;
}

static void put(FILE *f, const char *type, double v, int be, int ascii) {
    unsigned char b[8];
    size_t n;
    if (ascii) {
        if (!strcmp(type, "float") || !strcmp(type, "float32")) fprintf(f, "%.9g ", v);
        else fprintf(f, "%.17g ", v);
        return;
    }
    if (!strcmp(type, "float") || !strcmp(type, "float32")) {
        float x = (float)v;
        memcpy(b, &x, n = 4);
    } else if (!strcmp(type, "double")) {
        memcpy(b, &v, n = 8);
    } else if (!strcmp(type, "uchar")) {
        b[0] = (unsigned char)v, n = 1;
    } else if (!strcmp(type, "short")) {
        short x = (short)v;
        memcpy(b, &x, n = 2);
    } else {
        int x = (int)v;
        memcpy(b, &x, n = 4);
    }
    if (be)
        for (size_t k = 0; k < n / 2; k++) {
            unsigned char t = b[k];
            b[k] = b[n - 1 - k], b[n - 1 - k] = t;
        }
    fwrite(b, 1, n, f);
}

typedef struct {
    const char *format;    /* default binary_little_endian */
    const char *count;     /* the vertex count as written (default s->n) */
    const char *pre;       /* header lines after format (comments ...) */
    const char *post;      /* header lines after the vertex properties (other elements) */
    const char *eol;       /* default "\n" */
    const void *tail;      /* bytes after the vertex data */
    size_t tail_len;
    long cut;              /* drop this many bytes at the end */
} Build;

/* A .ply of s's Gaussians with properties ps; malloc'd, its length in *len. */
static unsigned char *build(const Splats *s, const Props *ps, const Build *o, size_t *len) {
    char *buf = NULL;
    size_t n = 0;
    FILE *f = open_memstream(&buf, &n);
    const char *eol = o->eol ? o->eol : "\n", *fmt = o->format ? o->format : "binary_little_endian";
    fprintf(f, "ply%sformat %s 1.0%s", eol, fmt, eol);
    if (o->pre) fputs(o->pre, f);
    if (o->count) fprintf(f, "element vertex %s%s", o->count, eol);
    else fprintf(f, "element vertex %d%s", s->n, eol);
    for (int k = 0; k < ps->n; k++)
        if (ps->p[k].list) fprintf(f, "property list uchar %s %s%s", ps->p[k].type, ps->p[k].name, eol);
        else fprintf(f, "property %s %s%s", ps->p[k].type, ps->p[k].name, eol);
    if (o->post) fputs(o->post, f);
    fprintf(f, "end_header%s", eol);
    int ascii = !strcmp(fmt, "ascii"), be = !strcmp(fmt, "binary_big_endian");
    for (int i = 0; i < s->n; i++) {
        for (int k = 0; k < ps->n; k++) put(f, ps->p[k].type, value_of(s, i, ps->p[k].name), be, ascii);
        if (ascii) fputc('\n', f);
    }
    if (o->tail_len) fwrite(o->tail, 1, o->tail_len, f);
    fclose(f);
    assert_true((long)n >= o->cut);
    *len = n - (size_t)o->cut;
    return (unsigned char *)buf;
}

/* Reads a built file; returns its rc (s filled when 0). */
static int read_built(const char *name, const Splats *src, const Props *ps, const Build *o, Splats *out) {
    size_t len;
    unsigned char *b = build(src, ps, o, &len);
    int rc = splats_read_ply_mem(name, b, len, out);
    free(b);
    return rc;
}

// ---------------------------------------------------------------------------
// round trips and the reference's bytes

static void test_roundtrip_every_degree(void **state) {
    (void)state;
    for (int deg = 0; deg <= 3; deg++) {
        Splats s, back, again;
        fill_fixture(&s, 13, deg);
        char name[64];
        snprintf(name, sizeof name, "rt%d.ply", deg);
        const char *p1 = tmp_path(name);
        assert_int_equal(splats_write_ply(p1, &s), 0);
        if (splats_read_ply(p1, &back)) fail_msg("%s", cn_errmsg());
        expect_same(&s, &back);
        snprintf(name, sizeof name, "rt%d_again.ply", deg);
        const char *p2 = tmp_path(name);
        assert_int_equal(splats_write_ply(p2, &back), 0);
        size_t l1, l2;
        char *b1 = read_all(p1, &l1), *b2 = read_all(p2, &l2);
        size_t hl = splats_ply_header_len(13, deg);
        assert_int_equal(l1, hl + 13 * 4 * (splats_floats_per_gaussian(deg) + 3));
        assert_int_equal(l1, l2);
        assert_memory_equal(b1, b2, l1);
        /* the normals are zeros */
        for (int i = 0; i < 13; i++) {
            float nrm[3];
            memcpy(nrm, b1 + hl + (size_t)i * 4 * (splats_floats_per_gaussian(deg) + 3) + 12, 12);
            assert_true(nrm[0] == 0 && nrm[1] == 0 && nrm[2] == 0 && !signbit(nrm[0]));
        }
        if (splats_read_ply_mem("again", b2, l2, &again)) fail_msg("%s", cn_errmsg());
        expect_same(&s, &again);
        free(b1), free(b2);
        splats_free(&s), splats_free(&back), splats_free(&again);
    }
}

static void test_header_text(void **state) {
    (void)state;
    Splats s;
    fill_fixture(&s, 2, 0);
    const char *p = tmp_path("hdr.ply");
    assert_int_equal(splats_write_ply(p, &s), 0);
    size_t len;
    char *b = read_all(p, &len);
    const char *want = "ply\nformat binary_little_endian 1.0\nelement vertex 2\n"
                       "property float x\nproperty float y\nproperty float z\n"
                       "property float nx\nproperty float ny\nproperty float nz\n"
                       "property float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\n"
                       "property float opacity\nproperty float scale_0\nproperty float scale_1\nproperty float scale_2\n"
                       "property float rot_0\nproperty float rot_1\nproperty float rot_2\nproperty float rot_3\nend_header\n";
    assert_true(len > strlen(want));
    assert_memory_equal(b, want, strlen(want));
    assert_int_equal(splats_ply_header_len(2, 0), strlen(want));
    free(b);
    splats_free(&s);
}

/* plyfile's bytes (save_ply's way) read to the fixture's values, and written back identically. */
static void check_python_file(const char *file, int n, int deg, int write_back_equal) {
    Splats s, want;
    if (splats_read_ply(file, &s)) fail_msg("%s", cn_errmsg());
    fill_fixture(&want, n, deg);
    expect_same(&want, &s);
    const char *out = tmp_path("py_back.ply");
    assert_int_equal(splats_write_ply(out, &s), 0);
    size_t l1, l2;
    char *a = read_all(file, &l1), *b = read_all(out, &l2);
    if (write_back_equal) {
        assert_int_equal(l1, l2);
        assert_memory_equal(a, b, l1);
    }
    free(a), free(b);
    splats_free(&s), splats_free(&want);
}

static void test_reads_plyfile_binary(void **state) {
    (void)state;
    check_python_file(FIX "splat_deg3.ply", 20, 3, 1);
    check_python_file(FIX "splat_deg1.ply", 7, 1, 1);
}

static void test_reads_plyfile_ascii_and_big_endian(void **state) {
    (void)state;
    check_python_file(FIX "splat_deg0_ascii.ply", 3, 0, 0);
    check_python_file(FIX "splat_deg0_be.ply", 3, 0, 0);
}

// ---------------------------------------------------------------------------
// what real files hold beside the Gaussians: read to the same values

static void expect_reads_same(const char *what, const Props *ps, const Build *o) {
    Splats s, got;
    fill_fixture(&s, 5, 2);
    if (read_built(what, &s, ps, o, &got)) fail_msg("%s: %s", what, cn_errmsg());
    expect_same(&s, &got);
    splats_free(&got);
    splats_free(&s);
}

static void test_tolerated_variants(void **state) {
    (void)state;
    Props ref = std_props(2, 1, "float"), nonorm = std_props(2, 0, "float"), f32 = std_props(2, 1, "float32");
    expect_reads_same("plain", &ref, &(Build){0});
    expect_reads_same("comments", &ref,
                      &(Build){.pre = "comment Generated by some exporter \xc2\xa9 2024\nobj_info  n=5\ncomment\n\n"});
    expect_reads_same("comment after properties", &ref, &(Build){.post = "comment trailing\n"});
    expect_reads_same("crlf", &ref, &(Build){.eol = "\r\n"});
    expect_reads_same("float32", &f32, &(Build){0});
    expect_reads_same("no normals", &nonorm, &(Build){0});
    expect_reads_same("ascii", &ref, &(Build){.format = "ascii"});
    expect_reads_same("ascii crlf", &nonorm, &(Build){.format = "ascii", .eol = "\r\n"});
    expect_reads_same("big endian", &ref, &(Build){.format = "binary_big_endian"});
    Props extra = ref;
    add(&extra, "red", "uchar"), add(&extra, "filter_3D", "double"), add(&extra, "semantic", "short");
    expect_reads_same("extra properties", &extra, &(Build){0});
    expect_reads_same("extra properties ascii", &extra, &(Build){.format = "ascii"});
    static const unsigned char face[] = {3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0};
    expect_reads_same("element after vertex", &ref,
                      &(Build){.post = "element face 1\nproperty list uchar int vertex_indices\n", .tail = face,
                               .tail_len = sizeof face});
    expect_reads_same("empty element after vertex", &ref, &(Build){.post = "element camera 0\nproperty float fx\n"});
    /* a variant's write-out is the reference's bytes of the same Gaussians */
    Splats s, got, plain;
    fill_fixture(&s, 5, 2);
    assert_int_equal(read_built("nonorm", &s, &nonorm, &(Build){.pre = "comment x\n", .eol = "\r\n"}, &got), 0);
    size_t l1, l2;
    unsigned char *canon = build(&s, &ref, &(Build){0}, &l1);
    const char *p = tmp_path("variant.ply");
    assert_int_equal(splats_write_ply(p, &got), 0);
    char *b = read_all(p, &l2);
    assert_int_equal(l1, l2);
    assert_memory_equal(canon, b, l1);
    assert_int_equal(splats_read_ply_mem("canon", canon, l1, &plain), 0);
    expect_same(&s, &plain);
    free(canon), free(b);
    splats_free(&s), splats_free(&got), splats_free(&plain);
    /* zero Gaussians is a valid (empty) set */
    Splats z, zb;
    assert_int_equal(splats_alloc(&z, 0, 3), 0);
    p = tmp_path("empty.ply");
    assert_int_equal(splats_write_ply(p, &z), 0);
    if (splats_read_ply(p, &zb)) fail_msg("%s", cn_errmsg());
    assert_int_equal(zb.n, 0);
    assert_int_equal(zb.sh_degree, 3);
    splats_free(&z), splats_free(&zb);
}

// ---------------------------------------------------------------------------
// bad input: CN_EINPUT and one line naming the file and what is wrong

static void expect_bad_mem(const char *name, const void *d, size_t n, const char *a, const char *b) {
    Splats s;
    cn_errclear();
    int rc = splats_read_ply_mem(name, d, n, &s);
    if (rc == 0) fail_msg("%s: accepted", name);
    assert_int_equal(rc, CN_EINPUT);
    assert_null(s.xyz);
    expect_err(name, a, b ? b : a);
}

static void expect_bad(const char *name, const Props *ps, const Build *o, const char *a, const char *b) {
    Splats s;
    fill_fixture(&s, 4, 1);
    size_t len;
    unsigned char *d = build(&s, ps, o, &len);
    expect_bad_mem(name, d, len, a, b);
    free(d);
    splats_free(&s);
}

static void test_bad_header(void **state) {
    (void)state;
    Props ref = std_props(1, 1, "float");
    expect_bad_mem("empty.ply", "", 0, "not a PLY file", NULL);
    expect_bad_mem("text.ply", "hello world\n", 12, "not a PLY file", NULL);
    expect_bad_mem("plyx.ply", "plyx\nformat ascii 1.0\n", 22, "not a PLY file", NULL);
    expect_bad_mem("noend.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1\n", 52, "no end_header", NULL);
    expect_bad("fmt.ply", &ref, &(Build){.format = "binary_middle_endian"}, "format 'binary_middle_endian'", NULL);
    expect_bad_mem("ver.ply", "ply\nformat ascii 2.0\nend_header\n", 32, "version '2.0'", NULL);
    expect_bad_mem("nofmt.ply", "ply\nelement vertex 0\nend_header\n", 32, "element before the format line", NULL);
    expect_bad_mem("novertex.ply", "ply\nformat ascii 1.0\nend_header\n", 32, "no vertex element", NULL);
    expect_bad_mem("kw.ply", "ply\nformat ascii 1.0\nelemnt vertex 3\nend_header\n", 48, "unknown keyword 'elemnt'", NULL);
    expect_bad_mem("ctl.ply", "ply\nformat ascii 1.0\nelement vert\x1bx 3\nend_header\n", 48, "byte 0x1b", NULL);
    expect_bad("type.ply", &ref, &(Build){.pre = "element vertex 3\n"}, "a second vertex element", NULL);
    expect_bad("face.ply", &ref, &(Build){.pre = "element face 3\nproperty list uchar int vertex_indices\n"},
               "element 'face' comes before 'vertex'", NULL);
    expect_bad("utype.ply", &ref, &(Build){.post = "element face 1\nproperty list uchar quad vertex_indices\n"},
               "unknown property type 'quad'", NULL);
}

static void test_bad_count(void **state) {
    (void)state;
    Props ref = std_props(1, 1, "float");
    expect_bad("nocount.ply", &ref, &(Build){.count = ""}, "expected 'element NAME COUNT'", NULL);
    expect_bad("abc.ply", &ref, &(Build){.count = "abc"}, "vertex count 'abc' is not an integer", NULL);
    expect_bad("float.ply", &ref, &(Build){.count = "4.0"}, "vertex count '4.0' is not an integer", NULL);
    expect_bad("neg.ply", &ref, &(Build){.count = "-5"}, "vertex count -5 is negative", NULL);
    expect_bad("huge.ply", &ref, &(Build){.count = "99999999999999999999"}, "vertex count 99999999999999999999 is absurd",
               NULL);
    expect_bad("big.ply", &ref, &(Build){.count = "2147483648"}, "vertex count 2147483648 is absurd", "at most 47721858");
    expect_bad("int.ply", &ref, &(Build){.count = "47721859"}, "is absurd", NULL);
    /* wrong by one either way: the body's size says so */
    expect_bad("more.ply", &ref, &(Build){.count = "5"}, "truncated: 5 Gaussians of 104 bytes need 520 bytes after the header, the file has 416",
               NULL);
    expect_bad("fewer.ply", &ref, &(Build){.count = "3"}, "104 bytes after the 3 Gaussians", "no element follows vertex");
    expect_bad("asciimore.ply", &ref, &(Build){.format = "ascii", .count = "5"}, "truncated", "Gaussian 4 of 5, property x");
    expect_bad("asciifewer.ply", &ref, &(Build){.format = "ascii", .count = "3"}, "bytes of text after the 3 Gaussians", NULL);
}

static void test_bad_properties(void **state) {
    (void)state;
    Props p = std_props(1, 1, "float"), q;
    q = p, q.p[find(&q, "opacity")] = q.p[--q.n]; /* opacity replaced by rot_3 at its place */
    expect_bad("missing.ply", &q, &(Build){0}, "property 'opacity' is missing", "property 18 is 'rot_3'");
    q = p, q.n--;
    expect_bad("norot3.ply", &q, &(Build){0}, "property 'rot_3' is missing", "after 'rot_2'");
    q = p;
    Prop t;
    q = p, t = q.p[18], q.p[18] = q.p[19], q.p[19] = t; /* opacity <-> scale_0 */
    expect_bad("order.ply", &q, &(Build){0}, "property 'scale_0' is where 'opacity' is expected", "the order is x y z");
    q = p, t = q.p[0], q.p[0] = q.p[1], q.p[1] = t;
    expect_bad("xy.ply", &q, &(Build){0}, "property 'y' is where 'x' is expected", NULL);
    q = p, snprintf(q.p[find(&q, "scale_0")].type, 16, "double");
    expect_bad("double.ply", &q, &(Build){0}, "property scale_0 is double, expected float", NULL);
    q = p, snprintf(q.p[1].type, 16, "uint8");
    expect_bad("uchar.ply", &q, &(Build){0}, "property y is uchar, expected float", NULL);
    q = p, q.p[find(&q, "rot_0")].list = 1;
    expect_bad("list.ply", &q, &(Build){0}, "property rot_0 is a list, expected float", NULL);
    q = p, add(&q, "stuff", "float"), q.p[q.n - 1].list = 1;
    expect_bad("xlist.ply", &q, &(Build){0}, "property stuff (after rot_3) is a list", NULL);
    q = p, add(&q, "x", "float");
    expect_bad("twice.ply", &q, &(Build){0}, "property 'x' appears twice", NULL);
    q = p, add(&q, "f_rest_9", "float");
    expect_bad("restlate.ply", &q, &(Build){0}, "property 'f_rest_9' comes after rot_3", NULL);
    q = std_props(1, 0, "float"), add(&q, "nx", "float"), add(&q, "ny", "float"), add(&q, "nz", "float");
    expect_bad("normlate.ply", &q, &(Build){0}, "property 'nx' comes after rot_3", "the order is x y z [nx ny nz]");
    q = p, q.n = 4;
    expect_bad("partnorm.ply", &q, &(Build){0}, "property 'ny' is missing", NULL);
    /* f_rest: counts, gaps, order */
    Props d2 = std_props(2, 1, "float");
    q = d2, memmove(&q.p[9 + 10], &q.p[9 + 24], (size_t)(q.n - 33) * sizeof(Prop)), q.n -= 14;
    expect_bad("rest10.ply", &q, &(Build){0}, "10 f_rest properties, expected 0, 9, 24 or 45", NULL);
    q = d2, memmove(&q.p[9 + 4], &q.p[9 + 5], (size_t)(q.n - 14) * sizeof(Prop)), q.n--;
    expect_bad("gap.ply", &q, &(Build){0}, "property 'f_rest_4' is missing", "'f_rest_5'");
    q = d2, t = q.p[9 + 4], q.p[9 + 4] = q.p[9 + 5], q.p[9 + 5] = t;
    expect_bad("restorder.ply", &q, &(Build){0}, "property 'f_rest_5' is where 'f_rest_4' is expected", NULL);
    Props none = {.n = 0};
    expect_bad("noprops.ply", &none, &(Build){0}, "the vertex element has no property", NULL);
}

static void test_bad_values(void **state) {
    (void)state;
    Props p = std_props(1, 1, "float");
    Splats s;
    fill_fixture(&s, 4, 1);
    size_t len;
    unsigned char *d = build(&s, &p, &(Build){0}, &len);
    size_t row = 104, hl = len - 4 * row;
    const float nan_ = NAN, inf = INFINITY, zero = 0.0f;
    /* Gaussian 2, scale_1 (property 17) := NaN */
    unsigned char *e = malloc(len);
    memcpy(e, d, len), memcpy(e + hl + 2 * row + 20 * 4, &nan_, 4);
    expect_bad_mem("nan.ply", e, len, "Gaussian 2: property scale_1 is NaN", NULL);
    memcpy(e, d, len), memcpy(e + hl + 1 * row + (9 + 7) * 4, &inf, 4);
    expect_bad_mem("inf.ply", e, len, "Gaussian 1: property f_rest_7 is +Inf", NULL);
    memcpy(e, d, len);
    for (int k = 0; k < 4; k++) memcpy(e + hl + 3 * row + (22 + k) * 4, &zero, 4);
    expect_bad_mem("zeroq.ply", e, len, "Gaussian 3: the quaternion rot_0..3 (0 0 0 0) is zero", NULL);
    memcpy(e, d, len);
    const float tiny[4] = {1e-20f, 0, -1e-20f, 0};
    memcpy(e + hl + 0 * row + 22 * 4, tiny, 16);
    expect_bad_mem("tinyq.ply", e, len, "Gaussian 0: the quaternion", "is zero");
    /* normals are not kept, and not checked */
    memcpy(e, d, len), memcpy(e + hl + 1 * row + 4 * 4, &nan_, 4);
    Splats ok;
    if (splats_read_ply_mem("nannormal.ply", e, len, &ok)) fail_msg("%s", cn_errmsg());
    expect_same(&s, &ok);
    splats_free(&ok);
    /* truncated by any amount: bytes expected and found */
    for (long cut = 1; cut <= 104; cut += 103) {
        char want[160];
        snprintf(want, sizeof want, "need 416 bytes after the header, the file has %ld", 416 - cut);
        expect_bad_mem("cut.ply", d, len - (size_t)cut, "truncated: 4 Gaussians of 104 bytes", want);
    }
    expect_bad_mem("hdronly.ply", d, hl, "the file has 0", NULL);
    free(e), free(d);
    /* ascii: a value that is not a number, NaN and Inf as text */
    d = build(&s, &p, &(Build){.format = "ascii"}, &len);
    char *t = (char *)d;
    char *body = strstr(t, "end_header\n") + 11;
    char *line2 = strchr(body, '\n') + 1; /* Gaussian 1 */
    char *v = line2;
    for (int k = 0; k < 20; k++) v = strchr(v, ' ') + 1; /* property 20: scale_1 */
    size_t off = (size_t)(v - t);
    char *x = malloc(len + 16);
    static const char *const subs[][2] = {{"abc", "'abc' is not a number"}, {"1.5x", "'1.5x' is not a number"},
                                           {"nan", "property scale_1 is NaN"}, {"-inf", "property scale_1 is -Inf"},
                                           {"1e99", "property scale_1 is +Inf"}, {"\x01\x02", "'?\?' is not a number"}};
    for (size_t k = 0; k < sizeof subs / sizeof *subs; k++) {
        size_t vl = strcspn(v, " ");
        memcpy(x, t, off);
        size_t sl = strlen(subs[k][0]);
        memcpy(x + off, subs[k][0], sl);
        memcpy(x + off + sl, t + off + vl, len - off - vl);
        expect_bad_mem("asciival.ply", x, len - vl + sl, "Gaussian 1: property scale_1", subs[k][1]);
    }
    free(x), free(d);
    splats_free(&s);
}

// ---------------------------------------------------------------------------
// a huge count in a small file: refused before anything is allocated

#if !defined(__SANITIZE_ADDRESS__)
/* The process's virtual size in bytes (0 if unknown). */
static unsigned long long vm_size(void) {
    FILE *f = fopen("/proc/self/status", "r");
    char line[256];
    unsigned long long kb = 0;
    while (f && fgets(line, sizeof line, f))
        if (sscanf(line, "VmSize: %llu kB", &kb) == 1) break;
    if (f) fclose(f);
    return kb * 1024;
}
#endif

static void test_huge_count_small_file(void **state) {
    (void)state;
    Props p = std_props(3, 1, "float");
    Splats s;
    fill_fixture(&s, 2, 3);
    /* 40 M Gaussians of degree 3 would be 9.5 GiB; the file holds 2 */
    const char *counts[] = {"40000000", "47721858"};
    for (int k = 0; k < 2; k++) {
        size_t len;
        unsigned char *d = build(&s, &p, &(Build){.count = counts[k]}, &len);
        fflush(NULL);
        pid_t pid = fork();
        assert_true(pid >= 0);
        if (pid == 0) {
            /* the child may map at most 256 MiB more than it has: an allocation for the
             * header's count would fail with "out of host memory" (CN_ERUNTIME) instead */
#if !defined(__SANITIZE_ADDRESS__)
            unsigned long long vs = vm_size();
            if (vs) {
                struct rlimit rl = {vs + (256ull << 20), vs + (256ull << 20)};
                setrlimit(RLIMIT_AS, &rl);
            }
#endif
            Splats t;
            int rc = splats_read_ply_mem("huge.ply", d, len, &t);
            int ok = rc == CN_EINPUT && strstr(cn_errmsg(), "huge.ply: truncated: ") &&
                     strstr(cn_errmsg(), "Gaussians of 248 bytes need") && strstr(cn_errmsg(), "the file has 496");
            if (!ok) fprintf(stderr, "rc %d: %s\n", rc, cn_errmsg());
            _exit(ok ? 0 : 1);
        }
        int st;
        waitpid(pid, &st, 0);
        assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0);
        free(d);
    }
    /* the same for text: every value takes at least two bytes */
    size_t len;
    unsigned char *d = build(&s, &p, &(Build){.format = "ascii", .count = "40000000"}, &len);
    expect_bad_mem("hugeascii.ply", d, len, "truncated: 40000000 Gaussians of 62 values need at least 4959999999 bytes of text", NULL);
    free(d);
    splats_free(&s);
}

// ---------------------------------------------------------------------------
// files, the writer's refusals, the device check

static void test_files(void **state) {
    (void)state;
    Splats s;
    const char *missing = tmp_path("nope.ply");
    assert_int_equal(splats_read_ply(missing, &s), CN_EINPUT);
    expect_err(missing, "cannot open");
    assert_int_equal(splats_read_ply(th_tmpdir(), &s), CN_EINPUT);
    expect_err(th_tmpdir(), "is a directory");
    const char *empty = th_write_tmp("empty.ply", "");
    assert_int_equal(splats_read_ply(empty, &s), CN_EINPUT);
    expect_err(empty, "not a PLY file");
    /* a truncated file on disk names itself and the byte counts */
    size_t len;
    char *b = read_all(FIX "splat_deg3.ply", &len);
    const char *cut = tmp_path("cut.ply");
    assert_int_equal(cn_write_atomic(cut, b, len - 100), 0);
    assert_int_equal(splats_read_ply(cut, &s), CN_EINPUT);
    expect_err(cut, "truncated: 20 Gaussians of 248 bytes need 4960 bytes after the header, the file has 4860");
    free(b);
}

static void test_writer_refuses_what_it_cannot_read(void **state) {
    (void)state;
    Splats s;
    fill_fixture(&s, 3, 1);
    const char *p = tmp_path("keep.ply");
    assert_int_equal(splats_write_ply(p, &s), 0);
    size_t l1, l2;
    char *before = read_all(p, &l1);
    s.scale[2 * 3 + 1] = NAN;
    assert_int_equal(splats_write_ply(p, &s), CN_ERUNTIME);
    expect_err(p, "Gaussian 2: property scale_1 is NaN");
    s.scale[2 * 3 + 1] = 0;
    memset(&s.rot[4], 0, 16);
    assert_int_equal(splats_write_ply(p, &s), CN_ERUNTIME);
    expect_err(p, "Gaussian 1: the quaternion");
    char *after = read_all(p, &l2); /* untouched */
    assert_int_equal(l1, l2);
    assert_memory_equal(before, after, l1);
    free(before), free(after);
    splats_free(&s);
}

static void test_check_fits(void **state) {
    (void)state;
    const unsigned long long gib = 1ull << 30;
    /* degree 3: 236 bytes each, + 100 of the rasterizer's: 1 M need 0.31 GiB */
    assert_int_equal(splats_check_fits("a.ply", 1000000, 3, gib, gib, 100), 0);
    assert_int_equal(splats_check_fits("a.ply", 1000000, 3, 256ull << 20, gib, 100), CN_EINPUT);
    expect_err("a.ply: 1000000 Gaussians need 0.31 GiB of device memory, the device has 0.25 GiB (at most 798915 Gaussians)");
    /* at most M fits, M + 1 does not */
    assert_int_equal(splats_check_fits("a.ply", 798915, 3, 256ull << 20, gib, 100), 0);
    assert_int_equal(splats_check_fits("a.ply", 798916, 3, 256ull << 20, gib, 100), CN_EINPUT);
    /* degree 0: 56 bytes each */
    assert_int_equal(splats_check_fits("b.ply", 10000000, 0, 512ull << 20, gib, 0), CN_EINPUT);
    expect_err("b.ply: 10000000 Gaussians need 0.52 GiB", "(at most 9586980 Gaussians)");
    /* one buffer: f_rest of 6 M Gaussians is 1.01 GiB */
    assert_int_equal(splats_check_fits("c.ply", 6000000, 3, 16 * gib, gib, 64), CN_EINPUT);
    expect_err("c.ply: 6000000 Gaussians' f_rest array needs 1.01 GiB in one buffer", "(at most 5965232 Gaussians)");
    assert_int_equal(splats_check_fits("c.ply", 6000000, 3, 16 * gib, 0, 64), 0);
    assert_int_equal(splats_floats_per_gaussian(0), 14);
    assert_int_equal(splats_floats_per_gaussian(3), 59);
}

// ---------------------------------------------------------------------------
// clnerf info --splats

static void test_cli_info_splats(void **state) {
    (void)state;
    char out[8192];
    assert_int_equal(th_run_clif(out, sizeof out, "info --splats %s", FIX "splat_deg3.ply"), 0);
    if (!strstr(out, "Gaussians      20, SH degree 3 (45 f_rest)") || !strstr(out, "means") || !strstr(out, "opacity") ||
        !strstr(out, "scale"))
        fail_msg("unexpected output:\n%s", out);
    /* a bad file: exit 2, one line naming it */
    size_t len;
    char *b = read_all(FIX "splat_deg1.ply", &len);
    const char *cut = tmp_path("cli_cut.ply");
    assert_int_equal(cn_write_atomic(cut, b, len - 7), 0);
    free(b);
    char args[1200];
    snprintf(args, sizeof args, "info --splats '%s'", cut);
    assert_int_equal(th_run_cli(args, out, sizeof out), CN_EINPUT);
    assert_non_null(strstr(out, cut));
    assert_non_null(strstr(out, "truncated"));
    assert_int_equal(strchr(out, '\n') - out, (long)strlen(out) - 1); /* one line */
    snprintf(args, sizeof args, "info --splats '%s'", tmp_path("absent.ply"));
    assert_int_equal(th_run_cli(args, out, sizeof out), CN_EINPUT);
    assert_non_null(strstr(out, "cannot open"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_roundtrip_every_degree),
        cmocka_unit_test(test_header_text),
        cmocka_unit_test(test_reads_plyfile_binary),
        cmocka_unit_test(test_reads_plyfile_ascii_and_big_endian),
        cmocka_unit_test(test_tolerated_variants),
        cmocka_unit_test(test_bad_header),
        cmocka_unit_test(test_bad_count),
        cmocka_unit_test(test_bad_properties),
        cmocka_unit_test(test_bad_values),
        cmocka_unit_test(test_huge_count_small_file),
        cmocka_unit_test(test_files),
        cmocka_unit_test(test_writer_refuses_what_it_cannot_read),
        cmocka_unit_test(test_check_fits),
        cmocka_unit_test(test_cli_info_splats),
    };
    return cmocka_run_group_tests_name("ply", tests, NULL, NULL);
}
