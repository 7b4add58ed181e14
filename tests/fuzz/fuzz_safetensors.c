/* fuzz_safetensors.c - libFuzzer target: safetensors bytes (header and body)
 * through st_open_mem; an accepted file has every tensor and metadata value read,
 * and its tensors (as F32) must survive st_serialize -> st_open_mem bit for bit. */
#include "fuzz_common.h"
#include "train/safetensors.h"

static volatile float fz_st_sink; /* every value is read */

static int fuzz_safetensors(const uint8_t *d, size_t n) {
    St *st = st_open_mem(d, n, "fuzz.safetensors");
    fz_note("safetensors", st == NULL);
    if (!st) {
        if (!cn_errmsg()[0]) {
            fprintf(stderr, "fuzz: st_open_mem failed without a message\n");
            abort();
        }
        cn_errclear();
        return 0;
    }
    (void)st_meta(st, "format");
    StWriter *w = st_writer_new();
    for (int i = 0; i < st_count(st); i++) {
        const char *name = st_name(st, i);
        const int64_t *shape;
        int ndim;
        const float *x = st_get(st, name, &shape, &ndim);
        if (!x || !st_dtype(st, name)) abort();
        int64_t numel = st_numel(shape, ndim);
        for (int64_t k = 0; k < numel; k++) fz_st_sink += x[k];
        if (st_writer_add(w, name, ndim, shape, x) != 0) {
            fprintf(stderr, "fuzz: a tensor read from a file cannot be written back: %s\n", cn_errmsg());
            abort();
        }
    }
    size_t len;
    unsigned char *bytes = st_serialize(w, &len);
    St *back = st_open_mem(bytes, len, "fuzz-roundtrip.safetensors");
    if (!back || st_count(back) != st_count(st)) {
        fprintf(stderr, "fuzz: round trip failed: %s\n", back ? "tensor count differs" : cn_errmsg());
        abort();
    }
    for (int i = 0; i < st_count(st); i++) {
        const char *name = st_name(st, i);
        const int64_t *s1, *s2;
        int n1, n2;
        const float *a = st_get(st, name, &s1, &n1), *b = st_get(back, name, &s2, &n2);
        if (!b || n1 != n2 || memcmp(s1, s2, (size_t)n1 * sizeof *s1) != 0 ||
            memcmp(a, b, (size_t)st_numel(s1, n1) * sizeof(float)) != 0) {
            fprintf(stderr, "fuzz: round trip changed tensor '%s'\n", name);
            abort();
        }
    }
    st_close(back);
    free(bytes);
    st_writer_free(w);
    st_close(st);
    cn_errclear();
    return 0;
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_safetensors(d, n); }
#endif
