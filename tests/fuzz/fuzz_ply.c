/* fuzz_ply.c - libFuzzer target: 3DGS .ply bytes (header and body) through
 * splats_read_ply_mem. A refused input must leave CN_EINPUT with a one-line message naming
 * the file and no arrays; an accepted set must be valid (splats_validate), written by
 * splats_write_ply_f, read back bit for bit, and written again to the same bytes. */
#include "fuzz_common.h"
#include "splat/splat.h"

/* The .ply bytes of s (malloc'd). */
static char *fz_ply_bytes(const Splats *s, size_t *len) {
    char *buf = NULL;
    FILE *f = open_memstream(&buf, len);
    if (!f || splats_write_ply_f(f, s) != 0 || fclose(f) != 0) {
        fprintf(stderr, "fuzz: cannot write a .ply to memory: %s\n", cn_errmsg());
        abort();
    }
    return buf;
}

static int fz_ply_same(const Splats *a, const Splats *b) {
    size_t k = 3 * (size_t)SPLAT_REST_PER_CHANNEL(a->sh_degree), n = (size_t)a->n;
    return a->n == b->n && a->sh_degree == b->sh_degree && !memcmp(a->xyz, b->xyz, n * 12) &&
           !memcmp(a->f_dc, b->f_dc, n * 12) && (!k || !memcmp(a->f_rest, b->f_rest, n * k * 4)) &&
           !memcmp(a->opacity, b->opacity, n * 4) && !memcmp(a->scale, b->scale, n * 12) && !memcmp(a->rot, b->rot, n * 16);
}

static int fuzz_ply(const uint8_t *d, size_t n) {
    Splats s;
    int rc = splats_read_ply_mem("fuzz.ply", d, n, &s);
    fz_note("ply", rc);
    if (rc) {
        const char *m = cn_errmsg();
        if (rc != CN_EINPUT || strncmp(m, "fuzz.ply: ", 10) != 0 || strchr(m, '\n') || s.xyz || s.n) {
            fprintf(stderr, "fuzz: a refusal that is not one CN_EINPUT line naming the file (rc %d): '%s'\n", rc, m);
            abort();
        }
        cn_errclear();
        return 0;
    }
    if (s.n < 0 || s.n > SPLATS_MAX_N || s.sh_degree < 0 || s.sh_degree > SPLAT_MAX_SH_DEGREE ||
        splats_validate("fuzz.ply", &s, CN_EINPUT) != 0) {
        fprintf(stderr, "fuzz: an accepted set is not valid: %s\n", cn_errmsg());
        abort();
    }
    size_t l1, l2;
    char *b1 = fz_ply_bytes(&s, &l1);
    Splats back;
    if (splats_read_ply_mem("fuzz-roundtrip.ply", b1, l1, &back) != 0 || !fz_ply_same(&s, &back)) {
        fprintf(stderr, "fuzz: round trip failed: %s\n", cn_errmsg());
        abort();
    }
    char *b2 = fz_ply_bytes(&back, &l2);
    if (l1 != l2 || memcmp(b1, b2, l1) != 0 ||
        l1 != splats_ply_header_len(s.n, s.sh_degree) + (size_t)s.n * 4 * (splats_floats_per_gaussian(s.sh_degree) + 3)) {
        fprintf(stderr, "fuzz: writing the set read back gives other bytes\n");
        abort();
    }
    /* a file already in the reference's layout is written back unchanged (but for its
     * normals, which are written as zeros) */
    size_t hl = splats_ply_header_len(s.n, s.sh_degree), row = 4 * (splats_floats_per_gaussian(s.sh_degree) + 3);
    if (n == l1 && memcmp(d, b1, hl) == 0)
        for (size_t i = hl; i < n; i++)
            if (d[i] != (uint8_t)b1[i] && ((i - hl) % row < 12 || (i - hl) % row >= 24)) {
                fprintf(stderr, "fuzz: a file in the reference's layout is not written back byte for byte (byte %zu)\n", i);
                abort();
            }
    free(b1);
    free(b2);
    splats_free(&back);
    splats_free(&s);
    cn_errclear();
    return 0;
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_ply(d, n); }
#endif
