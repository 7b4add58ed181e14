/* lpips.h - LPIPS v0.1 (richzhang/PerceptualSimilarity@082bb24, lpips/lpips.py) with the
 * AlexNet or VGG16 trunk, on the OpenCL device (kernels/lpips.cl); the reference facts are
 * in ../shared/docs/nerf-reference.md §4. For images a, b in [0, 1]:
 *   x -> (2x - 1 - shift) / scale, shift (-0.030, -0.088, -0.188), scale (0.458, 0.448, 0.450);
 *   the trunk (convolutions, each + ReLU, max-pools) on both images; at each of the five
 *   taps: unit-normalise over channels x / (sqrt(sum_c x^2) + 1e-10), squared difference,
 *   the 1x1 "lin" convolution to one channel (no bias), mean over H and W; sum over taps.
 *
 * Weights: ONE safetensors file (read with src/train/safetensors.h; F32, F16, BF16 or F64)
 * holding, under torchvision's and the lpips package's own names,
 *   features.<i>.weight  [out, in, k, k]   alex i = 0 3 6 8 10;  vgg i = 0 2 5 7 10 12 14 17 19 21 24 26 28
 *   features.<i>.bias    [out]
 *   lin<t>.model.1.weight [1, C_t, 1, 1]  t = 0..4 (alex C = 64 192 384 256 256, vgg 64 128 256 512 512)
 * and optionally __metadata__ "net" = "alex" | "vgg" (else the net is told by the names).
 * tools/lpips_weights.py writes exactly this file from torchvision's ImageNet trunk and the
 * published lin weights. Where the file is looked for: lpips_find_weights(). */
#ifndef CLNERF_LPIPS_H
#define CLNERF_LPIPS_H

#include <stddef.h>

#include "../cl/clx.h"

enum { LPIPS_ALEX = 0, LPIPS_VGG = 1, LPIPS_NNETS = 2 };
#define LPIPS_TAPS 5
#define LPIPS_MAXCONV 13
#define LPIPS_ENV "CLNERF_LPIPS_WEIGHTS"

// --- the two trunks -------------------------------------------------------------------

enum { LP_CONV, LP_POOL, LP_TAP };
typedef struct LpipsOp {
    int kind;                  /* LP_CONV (always followed by ReLU), LP_POOL (max), LP_TAP */
    int feat;                  /* conv: index in torchvision's `features` */
    int ic, oc, k, stride, pad;/* conv: channels, kernel, stride, padding; pool: k, stride */
    int tap;                   /* tap: 0..4 (taken from the preceding ReLU's output) */
} LpipsOp;

/* The op sequence of a net (alex: 5 convs, 2 pools; vgg: 13 convs, 4 pools; 5 taps each). */
const LpipsOp *lpips_ops(int net, int *nops);
const int *lpips_tap_channels(int net);  /* LPIPS_TAPS values */
const char *lpips_net_name(int net);     /* "alex", "vgg" */
int lpips_net_parse(const char *s);      /* LPIPS_ALEX, LPIPS_VGG, or -1 */
/* The smallest image side the net accepts (alex 31, vgg 16). */
int lpips_min_side(int net);
/* Output side of a conv / pool: (n + 2 pad - k) / stride + 1, floor; <= 0 when it does not fit. */
int lpips_out_side(int n, int k, int stride, int pad);

// --- weights ------------------------------------------------------------------------

typedef struct LpipsWeights {
    int net;
    int nconv;
    const float *w[LPIPS_MAXCONV];   /* [oc][ic][k][k], in lpips_ops order */
    const float *b[LPIPS_MAXCONV];   /* [oc] */
    const float *lin[LPIPS_TAPS];    /* [C_t] */
    void *st;                        /* the open file (owner of the floats) */
    char path[1024];
} LpipsWeights;

/* Reads and checks the file: every tensor of the net present with its shape. net = -1
 * takes the net from the file (metadata or names); otherwise the file must hold that net.
 * Returns 0, or CN_EINPUT with a one-line error naming the file and the tensor. */
int lpips_weights_load(LpipsWeights *lw, const char *path, int net);
void lpips_weights_free(LpipsWeights *lw);
/* Safetensors name of conv `feat`'s weight/bias ("features.3.weight") and tap t's lin weight. */
const char *lpips_tensor_name(char *buf, size_t n, int feat, const char *part);
const char *lpips_lin_name(char *buf, size_t n, int tap);

/* The weights file for a net when none is given: $CLNERF_LPIPS_WEIGHTS (a file), then
 * $HOME/.cache/clnerf/lpips_<net>.safetensors, then /usr/share/clnerf/lpips_<net>.safetensors.
 * Returns the first that exists (in buf), or NULL with `why` saying where it looked. */
const char *lpips_find_weights(int net, char *buf, size_t n, char *why, size_t whyn);

// --- the metric on the device ---------------------------------------------------------

typedef struct Lpips {
    Clx *c;
    int net, nops;
    const LpipsOp *ops;
    cl_mem wt[LPIPS_MAXCONV], bias[LPIPS_MAXCONV], lin[LPIPS_TAPS];
    cl_kernel k_pad, k_pool, k_prep, k_tap, k_sum;
    int w, h;                        /* size the activation buffers were made for */
    size_t actcap;                   /* floats per activation buffer */
    cl_mem in, act[2], pad, map, partial;  /* act: ping-pong (2, C, H, W); pad: a padded conv input */
} Lpips;

/* Build options of the conv kernel: kernel side k, stride s, px output pixels per work-item. */
const char *lpips_conv_opts(char *buf, size_t n, int k, int s, int px);
/* The pixel tile used for an output width: 8, 4 (widths 3..7) or 1. */
int lpips_conv_px(int ow);
/* A convolution's output size and the padded input (ph, pw) that tiles of px pixels read
 * (pad_input); conv2d_relu's global size 0 is then ceil(ow / px). */
void lpips_conv_geometry(int ih, int iw, int k, int s, int p, int px, int *oh, int *ow, int *ph, int *pw);
/* The conv kernel's weight layout: w (oc, ic, k, k) -> out (ic, k, k, oc). */
void lpips_repack_conv(const float *w, int oc, int ic, int k, float *out);

/* Uploads the weights (repacked for the conv kernel) and builds the kernels. */
void lpips_init(Lpips *l, Clx *c, const LpipsWeights *lw);
void lpips_free(Lpips *l);
/* Distance between a and b (h*w*3 interleaved RGB in [0, 1], top row first); the per-tap
 * terms in taps (may be NULL). Returns 0, or CN_EINPUT when the image is too small. */
int lpips_distance(Lpips *l, const float *a, const float *b, int w, int h, double *dist, double taps[LPIPS_TAPS]);

#endif
