/* fuzz_view_request.c - libFuzzer target: the viewer's request parsing (src/view/query.c).
 * The input's first line is a raw request target ("/api/frame?c2w=...&w=..."), the rest
 * a request body (a camera path JSON). An accepted target has a clean path and keys; an
 * accepted frame request passes the camera checks and survives vw_format_frame ->
 * vw_parse_target -> vw_parse_frame bit for bit; an accepted camera path survives
 * vw_format_path -> vw_parse_path bit for bit. A refusal is a 4xx status with a
 * message. No OpenCL, no sockets. */
#include "fuzz_common.h"
#include "view/query.h"

static void fz_view_refused(const char *what, int rc, const char *err) {
    if ((rc != 400 && rc != 413 && rc != 414) || !err[0]) {
        fprintf(stderr, "fuzz: %s refused with status %d and message '%s'\n", what, rc, err);
        abort();
    }
}

static void fz_view_same_camera(const VwCamera *a, const VwCamera *b, const char *what) {
    int same = a->w == b->w && a->h == b->h && a->fx == b->fx && a->fy == b->fy && a->cx == b->cx && a->cy == b->cy;
    for (int i = 0; i < 16; i++) same &= a->c2w[i] == b->c2w[i];
    if (!same) {
        fprintf(stderr, "fuzz: %s: the camera changed in a round trip\n", what);
        abort();
    }
}

static void fz_view_frame(const VwTarget *t) {
    static VwFrameReq r, r2;
    static VwTarget t2;
    char err[VW_ERR_MAX] = "";
    int rc = vw_parse_frame(t, &r, err, sizeof err);
    if (rc) {
        fz_view_refused("vw_parse_frame", rc, err);
        return;
    }
    if (vw_check_camera(&r.cam, "fuzz", err, sizeof err) != 0 || r.mode < 0 || r.mode >= VW_NMODE || r.scale < 0 ||
        r.scale > VW_SCALE_MAX || r.seq < 0 || !r.client[0]) {
        fprintf(stderr, "fuzz: vw_parse_frame accepted a request out of bounds (%s)\n", err);
        abort();
    }
    static char q[VW_TARGET_MAX + 16];
    memcpy(q, "/api/frame?", 11);
    if (vw_format_frame(&r, q + 11, sizeof q - 11) != 0) {
        fprintf(stderr, "fuzz: vw_format_frame: an accepted request does not fit a request target\n");
        abort();
    }
    if ((rc = vw_parse_target(q, strlen(q), &t2, err, sizeof err)) != 0 || (rc = vw_parse_frame(&t2, &r2, err, sizeof err)) != 0) {
        fprintf(stderr, "fuzz: the formatted request '%s' does not read back: %d %s\n", q, rc, err);
        abort();
    }
    fz_view_same_camera(&r.cam, &r2.cam, "frame");
    if (r.mode != r2.mode || r.scale != r2.scale || r.seq != r2.seq || strcmp(r.client, r2.client)) {
        fprintf(stderr, "fuzz: frame: mode/scale/seq/client changed in a round trip\n");
        abort();
    }
}

static void fz_view_path(const char *body, size_t n) {
    VwCamera *f = NULL, *g = NULL;
    int nf = 0, kf = 0, ng = 0, kg = 0;
    char err[VW_ERR_MAX] = "";
    int rc = vw_parse_path(body, n, &f, &nf, &kf, err, sizeof err);
    if (rc) {
        fz_view_refused("vw_parse_path", rc, err);
        if (f) abort();
        return;
    }
    if (nf < 1 || nf > VW_PATH_FRAMES_MAX || !f) abort();
    char *text = vw_format_path(f, nf, kf);
    if (!text) abort();
    rc = vw_parse_path(text, strlen(text), &g, &ng, &kg, err, sizeof err);
    if (rc || ng != nf || kg != kf) {
        fprintf(stderr, "fuzz: a formatted camera path does not read back: %d %s\n", rc, err);
        abort();
    }
    for (int i = 0; i < nf; i++) fz_view_same_camera(&f[i], &g[i], "path");
    free(text);
    free(f);
    free(g);
}

static int fuzz_view_request(const uint8_t *d, size_t n) {
    size_t line = 0;
    while (line < n && d[line] != '\n') line++;
    static VwTarget t;
    char err[VW_ERR_MAX] = "";
    int rc = vw_parse_target((const char *)d, line, &t, err, sizeof err);
    fz_note("view_request", rc);
    if (rc) {
        fz_view_refused("vw_parse_target", rc, err);
    } else {
        if (t.path[0] != '/' || t.nargs < 0 || t.nargs > VW_ARGS_MAX || strstr(t.path, "..")) {
            fprintf(stderr, "fuzz: vw_parse_target accepted path '%s'\n", t.path);
            abort();
        }
        for (int i = 0; i < t.nargs; i++)
            if (!t.args[i].key[0] || strlen(t.args[i].key) >= VW_KEY_MAX || strlen(t.args[i].val) >= VW_VALUE_MAX) abort();
        const char *name = vw_arg(&t, "name");
        if (name) (void)vw_path_name_ok(name);
        fz_view_frame(&t);
    }
    if (line < n) fz_view_path((const char *)d + line + 1, n - line - 1);
    cn_errclear();
    return 0;
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_view_request(d, n); }
#endif
