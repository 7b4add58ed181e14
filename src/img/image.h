/* image.h - image I/O through OpenImageIO (a thin C++ shim, image.cpp). Pixels are
 * float, interleaved, row-major, top row first. Writes are atomic. */
#ifndef CLNERF_IMAGE_H
#define CLNERF_IMAGE_H

#ifdef __cplusplus
extern "C" {
#endif

typedef struct Image {
    int w, h, c;  /* width, height, channels */
    float *px;    /* w*h*c, values as stored / max value (8/16-bit -> [0,1]; float as is) */
} Image;

/* Reads any format OpenImageIO reads (PNG 8/16-bit, JPEG, EXR, TIFF).
 * Returns 0, or CN_EINPUT with a one-line error naming the file. Rejects absurd sizes. */
int img_read(const char *path, Image *out);
/* Reads only the header: width, height, channels. */
int img_probe(const char *path, int *w, int *h, int *c);
void img_free(Image *im);
/* Writes 8-bit PNG (values clamped to [0,1], rounded), c = 1, 3 or 4. Atomic.
 * (The extension picks the format: a .jpg path gives an 8-bit JPEG.) */
int img_write_png(const char *path, int w, int h, int c, const float *px);
/* Writes 32-bit float EXR (or TIFF by extension). Atomic. */
int img_write_float(const char *path, int w, int h, int c, const float *px);
/* Area-filter downscale by an integer factor (w, h must be divisible). */
int img_downscale(const Image *in, int factor, Image *out);

#ifdef __cplusplus
}
#endif
#endif
