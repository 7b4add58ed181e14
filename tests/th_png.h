/* th_png.h - hand-made PNG files for the image and loader tests: 16-bit images
 * (which img_write_png does not write) and headers that lie about their size.
 * The deflate stream uses stored blocks, so no compressor is needed. */
#ifndef CLNERF_TH_PNG_H
#define CLNERF_TH_PNG_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static inline uint32_t th_crc32(const uint8_t *p, size_t n, uint32_t crc) {
    crc = ~crc;
    for (size_t i = 0; i < n; i++) {
        crc ^= p[i];
        for (int k = 0; k < 8; k++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

static inline void th_be32(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)(v >> 24); p[1] = (uint8_t)(v >> 16); p[2] = (uint8_t)(v >> 8); p[3] = (uint8_t)v;
}

static inline void th_png_chunk(FILE *f, const char *type, const uint8_t *data, uint32_t n) {
    uint8_t hdr[8];
    th_be32(hdr, n);
    memcpy(hdr + 4, type, 4);
    fwrite(hdr, 1, 8, f);
    if (n) fwrite(data, 1, n, f);
    uint32_t crc = th_crc32(hdr + 4, 4, 0);
    crc = th_crc32(data, n, crc);
    uint8_t c[4];
    th_be32(c, crc);
    fwrite(c, 1, 4, f);
}

/* Writes a PNG whose IHDR says (w, h, depth, colour type) and whose pixel data
 * is `raw` (already filtered: each row starts with its filter byte), nraw bytes.
 * Colour types: 0 grey, 2 RGB, 6 RGBA. 16-bit samples are big-endian. */
static inline int th_png_write_raw(const char *path, uint32_t w, uint32_t h, int depth, int ctype,
                            const uint8_t *raw, size_t nraw) {
    FILE *f = fopen(path, "wb");
    if (!f) return -1;
    static const uint8_t sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    fwrite(sig, 1, 8, f);
    uint8_t ihdr[13];
    th_be32(ihdr, w);
    th_be32(ihdr + 4, h);
    ihdr[8] = (uint8_t)depth; ihdr[9] = (uint8_t)ctype; ihdr[10] = 0; ihdr[11] = 0; ihdr[12] = 0;
    th_png_chunk(f, "IHDR", ihdr, 13);
    /* zlib: header, stored blocks of <= 65535 bytes, adler32 */
    size_t nblk = nraw / 65535 + 1;
    uint8_t *z = malloc(2 + nraw + 5 * nblk + 4);
    size_t o = 0;
    z[o++] = 0x78; z[o++] = 0x01;
    size_t left = nraw, at = 0;
    do {
        uint16_t len = (uint16_t)(left > 65535 ? 65535 : left);
        z[o++] = left <= 65535 ? 1 : 0;
        z[o++] = (uint8_t)len; z[o++] = (uint8_t)(len >> 8);
        z[o++] = (uint8_t)~len; z[o++] = (uint8_t)(~len >> 8);
        memcpy(z + o, raw + at, len);
        o += len; at += len; left -= len;
    } while (left);
    uint32_t a = 1, b = 0;
    for (size_t i = 0; i < nraw; i++) { a = (a + raw[i]) % 65521; b = (b + a) % 65521; }
    th_be32(z + o, (b << 16) | a);
    o += 4;
    th_png_chunk(f, "IDAT", z, (uint32_t)o);
    th_png_chunk(f, "IEND", NULL, 0);
    free(z);
    return fclose(f) ? -1 : 0;
}

/* A 16-bit image from samples v (w*h*c, row-major). */
static inline int th_png_write16(const char *path, int w, int h, int c, const uint16_t *v) {
    int ctype = c == 1 ? 0 : c == 3 ? 2 : 6;
    size_t row = 1 + (size_t)w * c * 2, n = row * h;
    uint8_t *raw = calloc(n, 1);
    for (int y = 0; y < h; y++)
        for (int i = 0; i < w * c; i++) {
            uint16_t s = v[(size_t)y * w * c + i];
            raw[y * row + 1 + 2 * i] = (uint8_t)(s >> 8);
            raw[y * row + 2 + 2 * i] = (uint8_t)s;
        }
    int rc = th_png_write_raw(path, (uint32_t)w, (uint32_t)h, 16, ctype, raw, n);
    free(raw);
    return rc;
}

/* A valid 8-bit RGB header claiming w x h, with a few rows of real data only. */
static inline int th_png_write_liar(const char *path, uint32_t w, uint32_t h) {
    uint8_t raw[64] = {0};
    return th_png_write_raw(path, w, h, 8, 2, raw, sizeof raw);
}

static inline int th_write_bytes(const char *path, const void *p, size_t n) {
    FILE *f = fopen(path, "wb");
    if (!f) return -1;
    fwrite(p, 1, n, f);
    return fclose(f) ? -1 : 0;
}

#endif
