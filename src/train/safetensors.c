/* safetensors.c - see safetensors.h. The reader follows the reference
 * implementation's checks (huggingface/safetensors safetensors/src/tensor.rs:
 * header size, JSON, dtype, offsets contiguous in order from 0 to the end of the
 * file, bytes = numel * dtype size) and names the file and tensor in every error. */
#include "safetensors.h"

#include <errno.h>
#include <jansson.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "safetensors.c assumes a little-endian host (the format is little-endian)"
#endif

typedef struct StTensor {
    char *name;
    char dtype[8];
    int ndim;
    int64_t shape[ST_MAXDIM];
    uint64_t a, b;  /* byte offsets in the data section */
    float *data;    /* numel floats inside St.blob */
} StTensor;

struct St {
    int n;
    StTensor *t;
    int nmeta;
    char **mkey, **mval;
    float *blob;
};

// ---------------------------------------------------------------------------
// dtypes

static int dtype_size(const char *dt) {
    if (!strcmp(dt, "F32")) return 4;
    if (!strcmp(dt, "F16") || !strcmp(dt, "BF16")) return 2;
    if (!strcmp(dt, "F64")) return 8;
    return 0;
}

static float half_to_float(uint16_t h) {
    uint32_t sign = (uint32_t)(h & 0x8000) << 16, exp = (h >> 10) & 0x1f, man = h & 0x3ff, bits;
    if (exp == 0x1f) bits = sign | 0x7f800000u | (man << 13);          /* inf, nan */
    else if (exp) bits = sign | ((exp + 112) << 23) | (man << 13);     /* normal */
    else if (!man) bits = sign;                                        /* zero */
    else {                                                             /* subnormal */
        int e = -1;
        do { man <<= 1; e++; } while (!(man & 0x400));
        bits = sign | ((uint32_t)(112 - e) << 23) | ((man & 0x3ff) << 13);
    }
    float f;
    memcpy(&f, &bits, 4);
    return f;
}

static void convert(const unsigned char *src, const char *dt, float *dst, int64_t n) {
    if (!strcmp(dt, "F32")) { memcpy(dst, src, (size_t)n * 4); return; }
    for (int64_t i = 0; i < n; i++) {
        if (!strcmp(dt, "F64")) {
            double d;
            memcpy(&d, src + 8 * i, 8);
            dst[i] = (float)d;
        } else {
            uint16_t h = (uint16_t)(src[2 * i] | (src[2 * i + 1] << 8));
            if (!strcmp(dt, "F16")) dst[i] = half_to_float(h);
            else {
                uint32_t bits = (uint32_t)h << 16;
                memcpy(&dst[i], &bits, 4);
            }
        }
    }
}

int64_t st_numel(const int64_t *shape, int ndim) {
    int64_t n = 1;
    for (int i = 0; i < ndim; i++) n *= shape[i];
    return n;
}

static void shape_str(const int64_t *shape, int ndim, char *buf, size_t n) {
    size_t k = (size_t)snprintf(buf, n, "[");
    for (int i = 0; i < ndim && k < n; i++) k += (size_t)snprintf(buf + k, n - k, i ? ", %lld" : "%lld", (long long)shape[i]);
    if (k < n) snprintf(buf + k, n - k, "]");
}

// ---------------------------------------------------------------------------
// reading: header

/* A non-negative JSON integer, or -1. */
static long long json_nonneg(const json_t *v) {
    if (!json_is_integer(v)) return -1;
    long long x = json_integer_value(v);
    return x < 0 ? -1 : x;
}

static int parse_tensor(const char *file, const char *key, json_t *v, uint64_t datalen, StTensor *t) {
    if (!json_is_object(v)) return cn_err(CN_EINPUT, "%s: tensor '%s': header entry is not an object", file, key);
    json_t *dt = json_object_get(v, "dtype"), *sh = json_object_get(v, "shape"), *off = json_object_get(v, "data_offsets");
    if (!json_is_string(dt)) return cn_err(CN_EINPUT, "%s: tensor '%s': missing or non-string 'dtype'", file, key);
    int esz = dtype_size(json_string_value(dt));
    if (!esz) return cn_err(CN_EINPUT, "%s: tensor '%s': dtype '%s' is not supported (F32, F16, BF16, F64)", file, key, json_string_value(dt));
    snprintf(t->dtype, sizeof t->dtype, "%s", json_string_value(dt));
    if (!json_is_array(sh)) return cn_err(CN_EINPUT, "%s: tensor '%s': missing or non-array 'shape'", file, key);
    if (json_array_size(sh) > ST_MAXDIM)
        return cn_err(CN_EINPUT, "%s: tensor '%s': %zu dimensions (at most %d)", file, key, json_array_size(sh), ST_MAXDIM);
    t->ndim = (int)json_array_size(sh);
    uint64_t numel = 1;
    int overflow = 0;
    for (int i = 0; i < t->ndim; i++) {
        long long d = json_nonneg(json_array_get(sh, (size_t)i));
        if (d < 0) return cn_err(CN_EINPUT, "%s: tensor '%s': shape[%d] is not a non-negative integer", file, key, i);
        t->shape[i] = d;
        if (d && numel > UINT64_MAX / 8 / (uint64_t)d) overflow = 1;
        else numel *= (uint64_t)d;
    }
    if (!json_is_array(off) || json_array_size(off) != 2)
        return cn_err(CN_EINPUT, "%s: tensor '%s': 'data_offsets' must be [begin, end]", file, key);
    long long a = json_nonneg(json_array_get(off, 0)), b = json_nonneg(json_array_get(off, 1));
    if (a < 0 || b < 0 || b < a)
        return cn_err(CN_EINPUT, "%s: tensor '%s': bad data_offsets (need integers 0 <= begin <= end)", file, key);
    if ((uint64_t)b > datalen)
        return cn_err(CN_EINPUT, "%s: tensor '%s': data_offsets [%lld, %lld] beyond the %llu data bytes (truncated file?)", file, key,
                      a, b, (unsigned long long)datalen);
    char s[160];
    shape_str(t->shape, t->ndim, s, sizeof s);
    if (overflow || numel * (uint64_t)esz != (uint64_t)(b - a))
        return cn_err(CN_EINPUT, "%s: tensor '%s': data_offsets [%lld, %lld] hold %lld bytes, shape %s of %s needs %s", file, key, a, b,
                      b - a, s, t->dtype, overflow ? "more than 2^64" : "a different count");
    t->a = (uint64_t)a;
    t->b = (uint64_t)b;
    t->name = cn_strdup(key);
    return 0;
}

static int parse_meta(St *st, const char *file, json_t *m) {
    if (!json_is_object(m)) return cn_err(CN_EINPUT, "%s: '__metadata__' is not an object", file);
    size_t n = json_object_size(m);
    st->mkey = cn_calloc(n ? n : 1, sizeof(char *));
    st->mval = cn_calloc(n ? n : 1, sizeof(char *));
    const char *k;
    json_t *v;
    json_object_foreach(m, k, v) {
        if (!json_is_string(v)) return cn_err(CN_EINPUT, "%s: __metadata__ '%s' is not a string", file, k);
        st->mkey[st->nmeta] = cn_strdup(k);
        st->mval[st->nmeta++] = cn_strdup(json_string_value(v));
    }
    return 0;
}

static int cmp_offset(const void *x, const void *y) {
    const StTensor *a = x, *b = y;
    if (a->a != b->a) return a->a < b->a ? -1 : 1;
    return a->b < b->b ? -1 : a->b > b->b;
}

/* Tensors in offset order must tile [0, datalen) exactly. */
static int check_layout(const St *st, const char *file, uint64_t datalen) {
    uint64_t end = 0;
    for (int i = 0; i < st->n; i++) {
        const StTensor *t = &st->t[i];
        if (t->a < end)
            return cn_err(CN_EINPUT, "%s: tensor '%s' (bytes %llu..%llu) overlaps tensor '%s'", file, t->name,
                          (unsigned long long)t->a, (unsigned long long)t->b, st->t[i - 1].name);
        if (t->a > end)
            return cn_err(CN_EINPUT, "%s: tensor '%s': %llu unused bytes before its data_offsets", file, t->name,
                          (unsigned long long)(t->a - end));
        end = t->b;
    }
    if (end != datalen)
        return cn_err(CN_EINPUT, "%s: the tensors end at data byte %llu but the file has %llu data bytes", file,
                      (unsigned long long)end, (unsigned long long)datalen);
    return 0;
}

// ---------------------------------------------------------------------------
// reading

St *st_open_mem(const void *buf, size_t len, const char *file) {
    const unsigned char *p = buf;
    St *st = cn_calloc(1, sizeof *st);
    json_t *root = NULL;
    int rc = 0;
    if (len < 8) {
        rc = cn_err(CN_EINPUT, "%s: truncated: %zu bytes (a safetensors file starts with an 8-byte header length)", file, len);
        goto done;
    }
    uint64_t hlen = 0;
    for (int i = 7; i >= 0; i--) hlen = hlen << 8 | p[i];
    if (hlen > ST_MAX_HEADER || hlen > len - 8) {
        rc = cn_err(CN_EINPUT, "%s: header length %llu exceeds the %s (%zu bytes; truncated or not safetensors?)", file,
                    (unsigned long long)hlen, hlen > ST_MAX_HEADER ? "100 MiB limit" : "file size", len);
        goto done;
    }
    if (hlen < 2 || p[8] != '{') {
        rc = cn_err(CN_EINPUT, "%s: header does not start with '{' (not a safetensors file?)", file);
        goto done;
    }
    json_error_t jerr;
    root = json_loadb((const char *)p + 8, (size_t)hlen, JSON_REJECT_DUPLICATES, &jerr);
    if (!root || !json_is_object(root)) {
        rc = cn_err(CN_EINPUT, "%s: header is not a JSON object: %s (header byte %d)", file, root ? "not an object" : jerr.text,
                    root ? 0 : jerr.position);
        goto done;
    }
    uint64_t datalen = len - 8 - hlen;
    size_t nkeys = json_object_size(root);
    st->t = cn_calloc(nkeys ? nkeys : 1, sizeof *st->t);
    const char *key;
    json_t *v;
    json_object_foreach(root, key, v) {
        if (!strcmp(key, "__metadata__")) rc = parse_meta(st, file, v);
        else if ((rc = parse_tensor(file, key, v, datalen, &st->t[st->n])) == 0) st->n++;
        if (rc) goto done;
    }
    qsort(st->t, (size_t)st->n, sizeof *st->t, cmp_offset);
    if ((rc = check_layout(st, file, datalen)) != 0) goto done;
    int64_t total = 0;
    for (int i = 0; i < st->n; i++) total += st_numel(st->t[i].shape, st->t[i].ndim);
    st->blob = cn_malloc((size_t)(total ? total : 1) * sizeof(float));
    const unsigned char *data = p + 8 + hlen;
    for (int64_t i = 0, off = 0; i < st->n; i++) {
        StTensor *t = &st->t[i];
        int64_t n = st_numel(t->shape, t->ndim);
        t->data = st->blob + off;
        convert(data + t->a, t->dtype, t->data, n);
        off += n;
    }
done:
    if (root) json_decref(root);
    if (rc) {
        st_close(st);
        return NULL;
    }
    return st;
}

St *st_open(const char *path) {
    size_t len;
    char *buf = cn_read_file(path, &len);
    if (!buf) return NULL;
    St *st = st_open_mem(buf, len, path);
    free(buf);
    return st;
}

void st_close(St *st) {
    if (!st) return;
    for (int i = 0; i < st->n; i++) free(st->t[i].name);
    for (int i = 0; i < st->nmeta; i++) { free(st->mkey[i]); free(st->mval[i]); }
    free(st->t);
    free(st->mkey);
    free(st->mval);
    free(st->blob);
    free(st);
}

int st_count(const St *st) { return st->n; }

const char *st_name(const St *st, int i) { return i >= 0 && i < st->n ? st->t[i].name : NULL; }

static const StTensor *find(const St *st, const char *name) {
    for (int i = 0; i < st->n; i++)
        if (!strcmp(st->t[i].name, name)) return &st->t[i];
    return NULL;
}

const float *st_get(const St *st, const char *name, const int64_t **shape, int *ndim) {
    const StTensor *t = find(st, name);
    if (!t) return NULL;
    if (shape) *shape = t->shape;
    if (ndim) *ndim = t->ndim;
    return t->data;
}

const char *st_dtype(const St *st, const char *name) {
    const StTensor *t = find(st, name);
    return t ? t->dtype : NULL;
}

const char *st_meta(const St *st, const char *key) {
    for (int i = 0; i < st->nmeta; i++)
        if (!strcmp(st->mkey[i], key)) return st->mval[i];
    return NULL;
}

// ---------------------------------------------------------------------------
// writing

typedef struct WTensor {
    char *name;
    int ndim;
    int64_t shape[ST_MAXDIM];
    const float *data;
} WTensor;

struct StWriter {
    int n, cap;
    WTensor *t;
    int nmeta;
    char *mkey[64], *mval[64];
};

StWriter *st_writer_new(void) { return cn_calloc(1, sizeof(StWriter)); }

void st_writer_free(StWriter *w) {
    if (!w) return;
    for (int i = 0; i < w->n; i++) free(w->t[i].name);
    for (int i = 0; i < w->nmeta; i++) { free(w->mkey[i]); free(w->mval[i]); }
    free(w->t);
    free(w);
}

int st_writer_add(StWriter *w, const char *name, int ndim, const int64_t *shape, const float *data) {
    if (ndim < 0 || ndim > ST_MAXDIM) return cn_err(CN_EINPUT, "safetensors: tensor '%s': rank %d (at most %d)", name, ndim, ST_MAXDIM);
    if (!strcmp(name, "__metadata__")) return cn_err(CN_EINPUT, "safetensors: '__metadata__' is not a tensor name");
    for (int i = 0; i < ndim; i++)
        if (shape[i] < 0) return cn_err(CN_EINPUT, "safetensors: tensor '%s': negative shape[%d]", name, i);
    for (int i = 0; i < w->n; i++)
        if (!strcmp(w->t[i].name, name)) return cn_err(CN_EINPUT, "safetensors: tensor '%s' added twice", name);
    if (w->n == w->cap) {
        w->cap = w->cap ? 2 * w->cap : 16;
        w->t = cn_realloc(w->t, (size_t)w->cap * sizeof *w->t);
    }
    WTensor *t = &w->t[w->n++];
    t->name = cn_strdup(name);
    t->ndim = ndim;
    for (int i = 0; i < ndim; i++) t->shape[i] = shape[i];
    t->data = data;
    return 0;
}

int st_writer_meta(StWriter *w, const char *key, const char *value) {
    for (int i = 0; i < w->nmeta; i++)
        if (!strcmp(w->mkey[i], key)) {
            free(w->mval[i]);
            w->mval[i] = cn_strdup(value);
            return 0;
        }
    if (w->nmeta == 64) return cn_err(CN_EINPUT, "safetensors: more than 64 metadata entries");
    w->mkey[w->nmeta] = cn_strdup(key);
    w->mval[w->nmeta++] = cn_strdup(value);
    return 0;
}

/* A growing string. */
typedef struct { char *s; size_t n, cap; } Buf;

static void buf_put(Buf *b, const char *s, size_t n) {
    if (b->n + n + 1 > b->cap) {
        while (b->n + n + 1 > b->cap) b->cap = b->cap ? 2 * b->cap : 1024;
        b->s = cn_realloc(b->s, b->cap);
    }
    memcpy(b->s + b->n, s, n);
    b->n += n;
    b->s[b->n] = 0;
}

static void buf_str(Buf *b, const char *s) { buf_put(b, s, strlen(s)); }

/* A JSON string as serde_json writes it. */
static void buf_json_str(Buf *b, const char *s) {
    buf_str(b, "\"");
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        char e[8];
        switch (*p) {
        case '"': buf_str(b, "\\\""); break;
        case '\\': buf_str(b, "\\\\"); break;
        case '\b': buf_str(b, "\\b"); break;
        case '\f': buf_str(b, "\\f"); break;
        case '\n': buf_str(b, "\\n"); break;
        case '\r': buf_str(b, "\\r"); break;
        case '\t': buf_str(b, "\\t"); break;
        default:
            if (*p < 0x20) {
                snprintf(e, sizeof e, "\\u%04x", *p);
                buf_str(b, e);
            } else buf_put(b, (const char *)p, 1);
        }
    }
    buf_str(b, "\"");
}

static const StWriter *g_sort_w;

static int cmp_name(const void *x, const void *y) {
    return strcmp(g_sort_w->t[*(const int *)x].name, g_sort_w->t[*(const int *)y].name);
}

/* The padded header and the tensor order (sorted by name, as the reference does
 * for tensors of one dtype). */
static Buf make_header(const StWriter *w, int *order) {
    for (int i = 0; i < w->n; i++) order[i] = i;
    g_sort_w = w;
    qsort(order, (size_t)w->n, sizeof *order, cmp_name);
    Buf b = {0};
    buf_str(&b, "{");
    if (w->nmeta) {
        buf_str(&b, "\"__metadata__\":{");
        for (int i = 0; i < w->nmeta; i++) {
            if (i) buf_str(&b, ",");
            buf_json_str(&b, w->mkey[i]);
            buf_str(&b, ":");
            buf_json_str(&b, w->mval[i]);
        }
        buf_str(&b, "}");
    }
    uint64_t off = 0;
    for (int k = 0; k < w->n; k++) {
        const WTensor *t = &w->t[order[k]];
        char num[64];
        if (k || w->nmeta) buf_str(&b, ",");
        buf_json_str(&b, t->name);
        buf_str(&b, ":{\"dtype\":\"F32\",\"shape\":[");
        for (int i = 0; i < t->ndim; i++) {
            snprintf(num, sizeof num, i ? ",%lld" : "%lld", (long long)t->shape[i]);
            buf_str(&b, num);
        }
        uint64_t end = off + (uint64_t)st_numel(t->shape, t->ndim) * 4;
        snprintf(num, sizeof num, "],\"data_offsets\":[%llu,%llu]}", (unsigned long long)off, (unsigned long long)end);
        buf_str(&b, num);
        off = end;
    }
    buf_str(&b, "}");
    while (b.n % 8) buf_str(&b, " ");
    return b;
}

static void put_u64le(unsigned char *d, uint64_t x) {
    for (int i = 0; i < 8; i++) d[i] = (unsigned char)(x >> (8 * i));
}

unsigned char *st_serialize(const StWriter *w, size_t *len) {
    int *order = cn_malloc((size_t)(w->n ? w->n : 1) * sizeof *order);
    Buf h = make_header(w, order);
    size_t total = 8 + h.n;
    for (int i = 0; i < w->n; i++) total += (size_t)st_numel(w->t[i].shape, w->t[i].ndim) * 4;
    unsigned char *out = cn_malloc(total ? total : 1), *p = out + 8;
    put_u64le(out, h.n);
    memcpy(p, h.s, h.n);
    p += h.n;
    for (int k = 0; k < w->n; k++) {
        const WTensor *t = &w->t[order[k]];
        size_t nb = (size_t)st_numel(t->shape, t->ndim) * 4;
        if (nb) memcpy(p, t->data, nb);
        p += nb;
    }
    free(h.s);
    free(order);
    *len = total;
    return out;
}

typedef struct { const StWriter *w; } WriteArg;

static int write_fn(FILE *f, void *arg) {
    const StWriter *w = ((WriteArg *)arg)->w;
    int *order = cn_malloc((size_t)(w->n ? w->n : 1) * sizeof *order);
    Buf h = make_header(w, order);
    unsigned char len8[8];
    put_u64le(len8, h.n);
    int rc = 0;
    if (fwrite(len8, 1, 8, f) != 8 || fwrite(h.s, 1, h.n, f) != h.n) rc = cn_err(CN_ERUNTIME, "short write: %s", strerror(errno));
    for (int k = 0; k < w->n && !rc; k++) {
        const WTensor *t = &w->t[order[k]];
        size_t n = (size_t)st_numel(t->shape, t->ndim);
        if (n && fwrite(t->data, 4, n, f) != n) rc = cn_err(CN_ERUNTIME, "short write of tensor '%s': %s", t->name, strerror(errno));
    }
    free(h.s);
    free(order);
    return rc;
}

int st_write(const char *path, const StWriter *w) {
    WriteArg a = {w};
    return cn_write_atomic_fn(path, write_fn, &a);
}
