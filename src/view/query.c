/* query.c - see query.h. */
#include "query.h"

#include <jansson.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *const vw_mode_names[VW_NMODE] = {"rgb", "depth", "opacity"};

static int fail(int status, char *err, size_t n, const char *fmt, ...) __attribute__((format(printf, 4, 5)));
static int fail(int status, char *err, size_t n, const char *fmt, ...) {
    if (err && n) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, n, fmt, ap);
        va_end(ap);
    }
    return status;
}

// ----------------------------------------------------------------------------
// the request target

static int hexval(int c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* Percent-decodes s[0..n) into out (size cap, NUL-terminated); '+' is a space when
 * plus_space. Returns the decoded length, -1 for a bad escape or a NUL byte, -2 when
 * it does not fit. */
static long decode(const char *s, size_t n, char *out, size_t cap, int plus_space) {
    size_t k = 0;
    for (size_t i = 0; i < n; i++) {
        int c = (unsigned char)s[i];
        if (c == '%') {
            if (i + 2 >= n) return -1; /* fewer than two characters follow */
            int a = hexval((unsigned char)s[i + 1]), b = hexval((unsigned char)s[i + 2]);
            if (a < 0 || b < 0) return -1;
            c = a * 16 + b;
            i += 2;
        } else if (c == '+' && plus_space) {
            c = ' ';
        }
        if (c == 0) return -1;
        if (k + 1 >= cap) return -2;
        out[k++] = (char)c;
    }
    out[k] = 0;
    return (long)k;
}

static int key_ok(const char *k) {
    if (!k[0]) return 0;
    for (; *k; k++)
        if (!((*k >= 'a' && *k <= 'z') || (*k >= 'A' && *k <= 'Z') || (*k >= '0' && *k <= '9') || *k == '_')) return 0;
    return 1;
}

static int path_char_ok(int c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
           c == '-' || c == '/';
}

int vw_parse_target(const char *raw, size_t n, VwTarget *t, char *err, size_t errsz) {
    memset(t, 0, sizeof *t);
    if (n > VW_TARGET_MAX) return fail(414, err, errsz, "request target of %zu bytes (at most %d)", n, VW_TARGET_MAX);
    if (n == 0 || raw[0] != '/') return fail(400, err, errsz, "request target must start with '/'");
    size_t q = 0;
    while (q < n && raw[q] != '?' && raw[q] != '#') q++;
    long pl = decode(raw, q, t->path, sizeof t->path, 0);
    if (pl == -2) return fail(414, err, errsz, "path longer than %d bytes", VW_PATH_MAX - 1);
    if (pl < 0) return fail(400, err, errsz, "bad percent escape in the path");
    for (long i = 0; i < pl; i++)
        if (!path_char_ok((unsigned char)t->path[i])) return fail(400, err, errsz, "path holds a character outside [A-Za-z0-9._/-]");
    if (strstr(t->path, "..") || strstr(t->path, "//")) return fail(400, err, errsz, "path holds '..' or '//'");
    if (q >= n || raw[q] == '#') return 0; /* no query (a fragment is the browser's own) */
    size_t end = q + 1;
    while (end < n && raw[end] != '#') end++;
    for (size_t i = q + 1; i < end;) {
        size_t j = i;
        while (j < end && raw[j] != '&') j++;
        if (j > i) { /* "a=1&&b=2": empty pieces are skipped */
            size_t eq = i;
            while (eq < j && raw[eq] != '=') eq++;
            if (t->nargs == VW_ARGS_MAX) return fail(400, err, errsz, "more than %d query arguments", VW_ARGS_MAX);
            VwArg *a = &t->args[t->nargs];
            long kl = decode(raw + i, eq - i, a->key, sizeof a->key, 1);
            if (kl == -2) return fail(400, err, errsz, "query key longer than %d bytes", VW_KEY_MAX - 1);
            if (kl < 0 || !key_ok(a->key)) return fail(400, err, errsz, "query key is empty or not [A-Za-z0-9_]");
            long vl = eq < j ? decode(raw + eq + 1, j - eq - 1, a->val, sizeof a->val, 1) : (a->val[0] = 0, 0);
            if (vl == -2) return fail(400, err, errsz, "query value of '%s' longer than %d bytes", a->key, VW_VALUE_MAX - 1);
            if (vl < 0) return fail(400, err, errsz, "bad percent escape in the value of '%s'", a->key);
            for (int k = 0; k < t->nargs; k++)
                if (!strcmp(t->args[k].key, a->key)) return fail(400, err, errsz, "query key '%s' given twice", a->key);
            t->nargs++;
        }
        i = j + 1;
    }
    return 0;
}

const char *vw_arg(const VwTarget *t, const char *key) {
    for (int i = 0; i < t->nargs; i++)
        if (!strcmp(t->args[i].key, key)) return t->args[i].val;
    return NULL;
}

// ----------------------------------------------------------------------------
// numbers

static int parse_double(const char *s, double *out) {
    if (!s || !s[0] || s[0] == ' ') return -1;
    char *e;
    double v = strtod(s, &e);
    if (*e || !isfinite(v)) return -1;
    *out = v;
    return 0;
}

static int parse_long(const char *s, long lo, long hi, long *out) {
    if (!s || !s[0]) return -1;
    for (const char *p = s; *p; p++)
        if (!((*p >= '0' && *p <= '9') || (p == s && *p == '-'))) return -1;
    if (strlen(s) > 18) return -1;
    long v = strtol(s, NULL, 10);
    if (v < lo || v > hi) return -1;
    *out = v;
    return 0;
}

static int arg_double(const VwTarget *t, const char *key, double *out, char *err, size_t errsz) {
    const char *v = vw_arg(t, key);
    if (!v) return fail(400, err, errsz, "frame: '%s' is missing", key);
    if (parse_double(v, out)) return fail(400, err, errsz, "frame: '%s' = '%.40s' is not a finite number", key, v);
    return 0;
}

static int arg_long(const VwTarget *t, const char *key, long lo, long hi, long def, long *out, char *err, size_t errsz) {
    const char *v = vw_arg(t, key);
    if (!v) {
        if (def < lo) return fail(400, err, errsz, "frame: '%s' is missing", key);
        *out = def;
        return 0;
    }
    if (parse_long(v, lo, hi, out)) return fail(400, err, errsz, "frame: '%s' = '%.40s' is not an integer in %ld..%ld", key, v, lo, hi);
    return 0;
}

// ----------------------------------------------------------------------------
// cameras

int vw_check_camera(const VwCamera *c, const char *what, char *err, size_t errsz) {
    for (int i = 0; i < 16; i++)
        if (!isfinite(c->c2w[i])) return fail(400, err, errsz, "%s: c2w holds a value that is not finite", what);
    if (c->c2w[12] != 0 || c->c2w[13] != 0 || c->c2w[14] != 0 || c->c2w[15] != 1)
        return fail(400, err, errsz, "%s: c2w's bottom row must be 0 0 0 1", what);
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            double d = 0;
            for (int r = 0; r < 3; r++) d += c->c2w[r * 4 + a] * c->c2w[r * 4 + b];
            if (fabs(d - (a == b)) > 1e-3) return fail(400, err, errsz, "%s: c2w's rotation is not orthonormal", what);
        }
    const double *m = c->c2w;
    double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) + m[2] * (m[4] * m[9] - m[5] * m[8]);
    if (det < 0) return fail(400, err, errsz, "%s: c2w's rotation is a reflection (det -1)", what);
    for (int r = 0; r < 3; r++)
        if (fabs(m[r * 4 + 3]) >= 1e6) return fail(400, err, errsz, "%s: c2w's position is beyond 1e6", what);
    if (c->w < 1 || c->h < 1 || c->w > VW_SIDE_MAX || c->h > VW_SIDE_MAX)
        return fail(400, err, errsz, "%s: size %dx%d is outside 1..%d per side", what, c->w, c->h, VW_SIDE_MAX);
    const double f[2] = {c->fx, c->fy}, p[2] = {c->cx, c->cy};
    for (int k = 0; k < 2; k++) {
        if (!(f[k] > 0 && f[k] < 1e7)) return fail(400, err, errsz, "%s: fl_%c = %g must be in (0, 1e7) pixels", what, "xy"[k], f[k]);
        if (!(fabs(p[k]) < 1e7)) return fail(400, err, errsz, "%s: c%c = %g must be within 1e7 pixels", what, "xy"[k], p[k]);
    }
    return 0;
}

void vw_camera_resize(const VwCamera *c, int w, int h, VwCamera *out) {
    VwCamera r = *c;
    double sx = (double)w / c->w, sy = (double)h / c->h;
    r.w = w;
    r.h = h;
    r.fx = c->fx * sx;
    r.cx = c->cx * sx;
    r.fy = c->fy * sy;
    r.cy = c->cy * sy;
    *out = r;
}

int vw_parse_frame(const VwTarget *t, VwFrameReq *r, char *err, size_t errsz) {
    memset(r, 0, sizeof *r);
    const char *m = vw_arg(t, "c2w");
    if (!m) return fail(400, err, errsz, "frame: 'c2w' is missing");
    double v[16];
    int k = 0;
    const char *p = m;
    while (k < 16) {
        char num[64];
        size_t len = strcspn(p, ",");
        if (len == 0 || len >= sizeof num) return fail(400, err, errsz, "frame: 'c2w' must be 12 or 16 comma-separated numbers");
        memcpy(num, p, len);
        num[len] = 0;
        if (parse_double(num, &v[k])) return fail(400, err, errsz, "frame: 'c2w' item %d '%.40s' is not a finite number", k, num);
        k++;
        p += len;
        if (!*p) break;
        p++;
        if (!*p) return fail(400, err, errsz, "frame: 'c2w' ends with a comma");
    }
    if (*p || (k != 12 && k != 16)) return fail(400, err, errsz, "frame: 'c2w' must be 12 or 16 comma-separated numbers");
    memcpy(r->cam.c2w, v, (size_t)k * sizeof(double));
    if (k == 12) {
        r->cam.c2w[12] = r->cam.c2w[13] = r->cam.c2w[14] = 0;
        r->cam.c2w[15] = 1;
    }
    long w, h, scale, seq;
    int rc;
    if ((rc = arg_long(t, "w", 1, VW_SIDE_MAX, -1, &w, err, errsz)) || (rc = arg_long(t, "h", 1, VW_SIDE_MAX, -1, &h, err, errsz)))
        return rc;
    if ((rc = arg_double(t, "fl_x", &r->cam.fx, err, errsz)) || (rc = arg_double(t, "fl_y", &r->cam.fy, err, errsz)) ||
        (rc = arg_double(t, "cx", &r->cam.cx, err, errsz)) || (rc = arg_double(t, "cy", &r->cam.cy, err, errsz)))
        return rc;
    r->cam.w = (int)w;
    r->cam.h = (int)h;
    if ((rc = vw_check_camera(&r->cam, "frame", err, errsz))) return rc;
    const char *mode = vw_arg(t, "mode");
    r->mode = -1;
    if (!mode) r->mode = VW_MODE_RGB;
    for (int i = 0; mode && i < VW_NMODE; i++)
        if (!strcmp(mode, vw_mode_names[i])) r->mode = i;
    if (r->mode < 0) return fail(400, err, errsz, "frame: 'mode' = '%.40s' is not rgb, depth or opacity", mode);
    if ((rc = arg_long(t, "scale", 0, VW_SCALE_MAX, 0, &scale, err, errsz))) return rc;
    if ((rc = arg_long(t, "seq", 0, 1000000000000000L, 0, &seq, err, errsz))) return rc;
    r->scale = (int)scale;
    r->seq = seq;
    const char *cl = vw_arg(t, "client");
    if (!cl) cl = "anonymous";
    size_t cn = strlen(cl);
    if (cn < 1 || cn > VW_CLIENT_MAX) return fail(400, err, errsz, "frame: 'client' must be 1..%d of [A-Za-z0-9]", VW_CLIENT_MAX);
    for (size_t i = 0; i < cn; i++) {
        char c = cl[i];
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9')))
            return fail(400, err, errsz, "frame: 'client' must be 1..%d of [A-Za-z0-9]", VW_CLIENT_MAX);
    }
    memcpy(r->client, cl, cn + 1);
    return 0;
}

int vw_format_frame(const VwFrameReq *r, char *buf, size_t n) {
    size_t k = 0;
    int w = snprintf(buf, n, "c2w=");
    if (w < 0 || (size_t)w >= n) return -1;
    k = (size_t)w;
    for (int i = 0; i < 16; i++) {
        w = snprintf(buf + k, n - k, "%s%.17g", i ? "," : "", r->cam.c2w[i]);
        if (w < 0 || (size_t)w >= n - k) return -1;
        k += (size_t)w;
    }
    w = snprintf(buf + k, n - k, "&w=%d&h=%d&fl_x=%.17g&fl_y=%.17g&cx=%.17g&cy=%.17g&mode=%s&scale=%d&client=%s&seq=%ld",
                 r->cam.w, r->cam.h, r->cam.fx, r->cam.fy, r->cam.cx, r->cam.cy, vw_mode_names[r->mode], r->scale,
                 r->client, r->seq);
    if (w < 0 || (size_t)w >= n - k) return -1;
    return 0;
}

// ----------------------------------------------------------------------------
// camera paths

static int jnum(const json_t *o, const char *key, double *out) {
    json_t *v = json_object_get(o, key);
    if (!json_is_number(v)) return -1;
    *out = json_number_value(v);
    return isfinite(*out) ? 0 : -1;
}

static int jint(const json_t *o, const char *key, int *out) {
    json_t *v = json_object_get(o, key);
    if (!json_is_integer(v)) return -1;
    json_int_t x = json_integer_value(v);
    if (x < 1 || x > VW_SIDE_MAX) return -1;
    *out = (int)x;
    return 0;
}

int vw_parse_path(const char *body, size_t n, VwCamera **frames, int *nframes, int *keyframes, char *err,
                  size_t errsz) {
    *frames = NULL;
    *nframes = 0;
    *keyframes = 0;
    if (n > VW_BODY_MAX) return fail(413, err, errsz, "path: %zu bytes (at most %d)", n, VW_BODY_MAX);
    json_error_t je;
    json_t *root = json_loadb(body, n, JSON_REJECT_DUPLICATES, &je);
    if (!root) return fail(400, err, errsz, "path: malformed JSON at line %d column %d: %.80s", je.line, je.column, je.text);
    int rc = 0;
    VwCamera *f = NULL;
    json_t *fmt = json_object_get(root, "format"), *ver = json_object_get(root, "version");
    json_t *kf = json_object_get(root, "keyframes"), *fr = json_object_get(root, "frames");
    if (!json_is_object(root)) { rc = fail(400, err, errsz, "path: not a JSON object"); goto out; }
    if (!json_is_string(fmt) || strcmp(json_string_value(fmt), "clnerf-camera-path")) {
        rc = fail(400, err, errsz, "path: 'format' must be \"clnerf-camera-path\"");
        goto out;
    }
    if (!json_is_integer(ver) || json_integer_value(ver) != 1) { rc = fail(400, err, errsz, "path: 'version' must be 1"); goto out; }
    if (kf && !json_is_boolean(kf)) { rc = fail(400, err, errsz, "path: 'keyframes' must be true or false"); goto out; }
    size_t nf = json_array_size(fr);
    if (!json_is_array(fr) || nf < 1 || nf > VW_PATH_FRAMES_MAX) {
        rc = fail(400, err, errsz, "path: 'frames' must be an array of 1..%d cameras", VW_PATH_FRAMES_MAX);
        goto out;
    }
    f = calloc(nf, sizeof *f);
    if (!f) { rc = fail(500, err, errsz, "path: out of memory"); goto out; }
    for (size_t i = 0; i < nf && !rc; i++) {
        json_t *c = json_array_get(fr, i), *m = json_object_get(c, "c2w");
        VwCamera *cm = &f[i];
        if (!json_is_object(c)) { rc = fail(400, err, errsz, "path: frames[%zu] is not an object", i); break; }
        size_t rows = json_array_size(m);
        if (!json_is_array(m) || (rows != 3 && rows != 4)) { rc = fail(400, err, errsz, "path: frames[%zu].c2w must be 4 rows of 4 numbers", i); break; }
        cm->c2w[15] = 1;
        for (size_t r = 0; r < rows && !rc; r++) {
            json_t *row = json_array_get(m, r);
            if (!json_is_array(row) || json_array_size(row) != 4) { rc = fail(400, err, errsz, "path: frames[%zu].c2w must be 4 rows of 4 numbers", i); break; }
            for (size_t k = 0; k < 4; k++) {
                json_t *x = json_array_get(row, k);
                if (!json_is_number(x)) { rc = fail(400, err, errsz, "path: frames[%zu].c2w[%zu][%zu] is not a number", i, r, k); break; }
                cm->c2w[r * 4 + k] = json_number_value(x);
            }
        }
        if (rc) break;
        if (jint(c, "w", &cm->w) || jint(c, "h", &cm->h)) { rc = fail(400, err, errsz, "path: frames[%zu]: w and h must be integers in 1..%d", i, VW_SIDE_MAX); break; }
        if (jnum(c, "fl_x", &cm->fx) || jnum(c, "fl_y", &cm->fy) || jnum(c, "cx", &cm->cx) || jnum(c, "cy", &cm->cy)) {
            rc = fail(400, err, errsz, "path: frames[%zu]: fl_x, fl_y, cx and cy must be finite numbers", i);
            break;
        }
        char what[48];
        snprintf(what, sizeof what, "path: frames[%zu]", i);
        rc = vw_check_camera(cm, what, err, errsz);
    }
    if (!rc) {
        *frames = f;
        *nframes = (int)nf;
        *keyframes = json_is_true(kf);
        f = NULL;
    }
out:
    free(f);
    json_decref(root);
    return rc;
}

char *vw_format_path(const VwCamera *frames, int nframes, int keyframes) {
    json_t *root = json_object(), *arr = json_array();
    json_object_set_new(root, "format", json_string("clnerf-camera-path"));
    json_object_set_new(root, "version", json_integer(1));
    json_object_set_new(root, "keyframes", json_boolean(keyframes));
    for (int i = 0; i < nframes; i++) {
        const VwCamera *c = &frames[i];
        json_t *f = json_object(), *m = json_array();
        for (int r = 0; r < 4; r++) {
            json_t *row = json_array();
            for (int k = 0; k < 4; k++) json_array_append_new(row, json_real(c->c2w[r * 4 + k]));
            json_array_append_new(m, row);
        }
        json_object_set_new(f, "c2w", m);
        json_object_set_new(f, "w", json_integer(c->w));
        json_object_set_new(f, "h", json_integer(c->h));
        json_object_set_new(f, "fl_x", json_real(c->fx));
        json_object_set_new(f, "fl_y", json_real(c->fy));
        json_object_set_new(f, "cx", json_real(c->cx));
        json_object_set_new(f, "cy", json_real(c->cy));
        json_array_append_new(arr, f);
    }
    json_object_set_new(root, "frames", arr);
    char *s = json_dumps(root, JSON_INDENT(1) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(17));
    json_decref(root);
    return s;
}

int vw_path_name_ok(const char *name) {
    size_t n = strlen(name);
    if (n < 1 || n > 64) return 0;
    for (size_t i = 0; i < n; i++) {
        char c = name[i];
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-')) return 0;
    }
    return 1;
}
