/* splat.h - a set of 3D Gaussians as the reference stores them (../shared/docs/splat-reference.md
 * §1), and the camera the rasterizer takes. Shared by the .ply reader/writer (ply.c), the
 * rasterizer's host side (raster.c, kernels/splat.cl) and the commands.
 *
 * Every value is kept as stored (before activation): log scales, logit opacity, the raw
 * quaternion (w, x, y, z), SH coefficients. Arrays are structure-of-arrays, float32. */
#ifndef CLNERF_SPLAT_H
#define CLNERF_SPLAT_H

#include <stddef.h>
#include <stdio.h>

#define SPLAT_MAX_SH_DEGREE 3
/* The higher SH coefficients per channel for a degree: 0, 3, 8, 15. */
#define SPLAT_REST_PER_CHANNEL(deg) (((deg) + 1) * ((deg) + 1) - 1)

typedef struct Splats {
    int n;           /* number of Gaussians */
    int sh_degree;   /* 0..3, from the number of f_rest properties */
    float *xyz;      /* n*3, world */
    float *f_dc;     /* n*3, the DC coefficient of R, G, B */
    float *f_rest;   /* n*3*K, K = SPLAT_REST_PER_CHANNEL(sh_degree), as in the .ply: channel-major
                        per Gaussian, [i*3*K + c*K + k] (NULL when K = 0) */
    float *opacity;  /* n, logit */
    float *scale;    /* n*3, log of the standard deviations */
    float *rot;      /* n*4, w x y z, not normalised */
} Splats;

/* A pinhole camera as the reference rasterizes: world-to-camera in COLMAP/OpenCV axes
 * (x right, y down, looking down +z), row-major 3x4 [R | t] so that t_view = R*xyz + t. */
typedef struct SplatCamera {
    int w, h;
    float fx, fy, cx, cy;   /* pixels; pixel centres at integer coordinates + 0.5 (as the scene's cameras) */
    float w2c[12];
} SplatCamera;

/* Allocates the arrays for n Gaussians of a degree (zeroed). Returns 0 or CN_ERUNTIME. */
int splats_alloc(Splats *s, int n, int sh_degree);
void splats_free(Splats *s);

/* The standard .ply (ply.c). read: 0, or CN_EINPUT with a one-line error naming the file and
 * what is wrong (not a ply, an unsupported format, a missing / misordered / mistyped property,
 * a truncated body, a non-finite value, a zero quaternion). write: atomically, the properties
 * in the reference's order, normals zero; a read-write round trip of a valid file is
 * byte-identical. */
int splats_read_ply(const char *path, Splats *s);
int splats_read_ply_mem(const char *name, const void *data, size_t len, Splats *s);
int splats_write_ply(const char *path, const Splats *s);

/* --- added by the .ply reader (ply.c, splat.c) --- */
/* The most Gaussians a set may hold (47 721 858): every index of f_rest (n*45 floats at degree 3)
 * fits an int. A .ply claiming more is rejected before anything is allocated. */
#define SPLATS_MAX_N (2147483647 / 45)
/* Floats per Gaussian in the arrays above: 14 + 3*K (14, 23, 38, 59 for degree 0..3). */
size_t splats_floats_per_gaussian(int sh_degree);
/* Whether n Gaussians fit a device: n * (4 * splats_floats_per_gaussian + extra_bytes_per_gaussian)
 * bytes against global_mem, and the largest array (f_rest) against max_alloc (0: unchecked).
 * extra_bytes_per_gaussian is the rasterizer's own per-Gaussian device footprint (its
 * projected means, conics, colours, keys...). Returns 0, or CN_EINPUT with "NAME: N Gaussians
 * need X GiB of device memory, the device has Y GiB (at most M Gaussians)". */
int splats_check_fits(const char *name, int n, int sh_degree, unsigned long long global_mem,
                      unsigned long long max_alloc, double extra_bytes_per_gaussian);
/* Every value finite and every quaternion non-zero (|q| >= 1e-15); else `code` with a line naming
 * NAME, the Gaussian's index and the property. The reader applies it (CN_EINPUT), and so does
 * the writer (CN_ERUNTIME), so that whatever clnerf writes it can read back. */
int splats_validate(const char *name, const Splats *s, int code);
/* The .ply bytes (header and body, as splats_write_ply writes them) to f; 0 or CN_ERUNTIME. */
int splats_write_ply_f(FILE *f, const Splats *s);
/* Bytes of the canonical header for n Gaussians of a degree (what splats_write_ply_f writes first). */
size_t splats_ply_header_len(int n, int sh_degree);

/* --- initialisation (init.c) --- */
/* One Gaussian per point: scale the log of the root of the mean squared distance to the 3 nearest
 * other points (at least 1e-7; a grid search, not O(N^2)), identity rotation, opacity (in (0, 1),
 * stored as its logit), f_dc = (rgb / 255 - 0.5) / C0, f_rest 0. 0 or CN_EINPUT. */
int splats_from_points(Splats *s, const float *xyz, const unsigned char *rgb, int n, int sh_degree, float opacity);
/* n points uniform in the box [lo, hi] with uniform random colours, from the seed (counter-based:
 * the same points on every machine); *xyz n*3, *rgb n*3, malloc'd. */
int splats_random_points(int n, const float lo[3], const float hi[3], unsigned int seed, float **xyz, unsigned char **rgb);

#endif
