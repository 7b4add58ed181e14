/* splat.cl - the 3D Gaussian splatting rasterizer's forward pass (../shared/docs/splat-reference.md
 * §2-3), in five stages, each a kernel or a few; references in tests/ref/splat_ref.c.
 *
 *   project    per Gaussian: view transform, cull t.z <= 0.2, EWA covariance with the clamped
 *              Jacobian and the 0.3 low-pass, conic, 3-sigma radius, pixel mean, 16 x 16 tile
 *              rectangle, SH colour (+0.5, clamped at 0, the clamp kept per channel),
 *              sigmoid opacity.
 *   bin        an exclusive prefix sum of the tiles each Gaussian touches (serial per block
 *              of SCAN_B, then one work-item over the blocks: integer adds in a fixed order),
 *              which also ORs / ANDs the visible Gaussians' depth bits (the bits the sort can
 *              skip: those equal in every key); then duplication into 64-bit keys
 *              (tile << 32 | depth float bits), values the Gaussian index.
 *   sort       LSD radix sort, stable: per block of keys a histogram of the digit, an exclusive
 *              scan (digit-major, so that block order is kept), a stable scatter. The host
 *              runs passes only over the fields that hold varying bits.
 *   ranges     each tile's [first, last) in the sorted keys.
 *   blend      a work-group per tile, Gaussians in batches through local memory, each
 *              work-item VW neighbouring pixels of a row as a vector, front to back.
 *
 * Device layout of a set (splat_raster_upload): planes of ld floats, Gaussian i at [p*ld + i]:
 *   0-2 xyz, 3-5 f_dc (R, G, B), 6 opacity (logit), 7-9 log scale, 10-13 quaternion w x y z,
 *   14 + c*K + k the higher SH coefficient k of channel c (K per channel of the stored degree).
 * Projected (per Gaussian): g_xy = (mean x, mean y [pixels, pixel centres at integers],
 * view depth, opacity), g_conic = (a, b, c, 0), g_rgb = (r, g, b, 0), radius, tiles touched,
 * clamp bits (1 << c: channel c was clamped at 0). Culled: radius 0, tiles 0, the rest 0.
 *
 * Contraction to FMA is off so that the plain-C references give the same bits (exp, log
 * and sqrt aside). OpenCL C 1.2, no float atomics; every result is the same run to run. */
#pragma OPENCL FP_CONTRACT OFF

#ifndef SCAN_B
#define SCAN_B 512 /* Gaussians per block of the tile-count scan and of duplication */
#endif
#ifndef SORT_BITS
#define SORT_BITS 8 /* largest digit of a radix pass (the host may pass fewer bits) */
#endif
#define SORT_BINS (1 << SORT_BITS)
#ifndef BLEND_VW
#define BLEND_VW 8 /* pixels per work-item (a row's neighbours): 1, 2, 4, 8 or 16 */
#endif
#define BLEND_WG (256 / BLEND_VW)
#ifndef BLEND_BATCH
#define BLEND_BATCH 256 /* Gaussians per batch in local memory */
#endif
#define TILE 16

#define PL_OPACITY 6
#define PL_SCALE 7
#define PL_ROT 10
#define PL_REST 14

// ---------------------------------------------------------------------------
// project

/* cam: R (row-major 3x3), t, fx, fy, cx, cy; cam2: camera centre, the Jacobian's clamp of
 * t.x/t.z to [-lim.x, lim.y] and of t.y/t.z to [-lim.z, lim.w]; dims: w, h, tiles_x, tiles_y.
 * deg: the SH degree evaluated (<= the stored degree, whose K = rest per channel). */
__kernel void splat_project(const int n, const int ld, const int K, const int deg, __global const float *restrict P,
                            const float16 cam, const float4 cpos, const float4 lim, const int4 dims,
                            __global float4 *restrict g_xy, __global float4 *restrict g_conic,
                            __global float4 *restrict g_rgb, __global int *restrict radii,
                            __global uint *restrict tiles, __global uchar *restrict clamped) {
    int i = get_global_id(0);
    if (i >= n) return;
    float x = P[i], y = P[ld + i], z = P[2 * ld + i];
    float tx = cam.s0 * x + cam.s1 * y + cam.s2 * z + cam.s9;
    float ty = cam.s3 * x + cam.s4 * y + cam.s5 * z + cam.sa;
    float tz = cam.s6 * x + cam.s7 * y + cam.s8 * z + cam.sb;
    float fx = cam.sc, fy = cam.sd, cx = cam.se, cy = cam.sf;

    /* covariance: R(q) diag(s^2) R(q)^T */
    float s0 = exp(P[PL_SCALE * ld + i]), s1 = exp(P[(PL_SCALE + 1) * ld + i]), s2 = exp(P[(PL_SCALE + 2) * ld + i]);
    float qw = P[PL_ROT * ld + i], qx = P[(PL_ROT + 1) * ld + i], qy = P[(PL_ROT + 2) * ld + i],
          qz = P[(PL_ROT + 3) * ld + i];
    float ql = sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
    qw = qw / ql; qx = qx / ql; qy = qy / ql; qz = qz / ql;
    float r00 = 1.0f - 2.0f * (qy * qy + qz * qz), r01 = 2.0f * (qx * qy - qw * qz), r02 = 2.0f * (qx * qz + qw * qy);
    float r10 = 2.0f * (qx * qy + qw * qz), r11 = 1.0f - 2.0f * (qx * qx + qz * qz), r12 = 2.0f * (qy * qz - qw * qx);
    float r20 = 2.0f * (qx * qz - qw * qy), r21 = 2.0f * (qy * qz + qw * qx), r22 = 1.0f - 2.0f * (qx * qx + qy * qy);
    float m00 = r00 * s0, m01 = r01 * s1, m02 = r02 * s2;
    float m10 = r10 * s0, m11 = r11 * s1, m12 = r12 * s2;
    float m20 = r20 * s0, m21 = r21 * s1, m22 = r22 * s2;
    float v00 = m00 * m00 + m01 * m01 + m02 * m02, v01 = m00 * m10 + m01 * m11 + m02 * m12;
    float v02 = m00 * m20 + m01 * m21 + m02 * m22, v11 = m10 * m10 + m11 * m11 + m12 * m12;
    float v12 = m10 * m20 + m11 * m21 + m12 * m22, v22 = m20 * m20 + m21 * m21 + m22 * m22;

    /* EWA: T = J W (2x3), cov = T V T^T + 0.3 I */
    float txc = fmin(lim.y, fmax(-lim.x, tx / tz)) * tz;
    float tyc = fmin(lim.w, fmax(-lim.z, ty / tz)) * tz;
    float j00 = fx / tz, j02 = -(fx * txc) / (tz * tz);
    float j11 = fy / tz, j12 = -(fy * tyc) / (tz * tz);
    float t00 = j00 * cam.s0 + j02 * cam.s6, t01 = j00 * cam.s1 + j02 * cam.s7, t02 = j00 * cam.s2 + j02 * cam.s8;
    float t10 = j11 * cam.s3 + j12 * cam.s6, t11 = j11 * cam.s4 + j12 * cam.s7, t12 = j11 * cam.s5 + j12 * cam.s8;
    float u00 = t00 * v00 + t01 * v01 + t02 * v02, u01 = t00 * v01 + t01 * v11 + t02 * v12;
    float u02 = t00 * v02 + t01 * v12 + t02 * v22;
    float u10 = t10 * v00 + t11 * v01 + t12 * v02, u11 = t10 * v01 + t11 * v11 + t12 * v12;
    float u12 = t10 * v02 + t11 * v12 + t12 * v22;
    float ca = u00 * t00 + u01 * t01 + u02 * t02 + 0.3f;
    float cb = u00 * t10 + u01 * t11 + u02 * t12;
    float cc = u10 * t10 + u11 * t11 + u12 * t12 + 0.3f;
    float det = ca * cc - cb * cb;
    float det_inv = 1.0f / det;
    float mid = 0.5f * (ca + cc);
    float sq = sqrt(fmax(0.1f, mid * mid - det));
    float lmax = fmax(mid + sq, mid - sq);
    float rad = fmin(ceil(3.0f * sqrt(lmax)), 1073741824.0f); /* NaN -> 2^30: culled below or clipped */
    float mx = fx * tx / tz + cx - 0.5f, my = fy * ty / tz + cy - 0.5f;
    float gx = (float)dims.z, gy = (float)dims.w;
    int x0 = (int)fmin(fmax((mx - rad) / 16.0f, 0.0f), gx), x1 = (int)fmin(fmax((mx + rad + 16.0f - 1.0f) / 16.0f, 0.0f), gx);
    int y0 = (int)fmin(fmax((my - rad) / 16.0f, 0.0f), gy), y1 = (int)fmin(fmax((my + rad + 16.0f - 1.0f) / 16.0f, 0.0f), gy);
    uint nt = (uint)((x1 - x0) * (y1 - y0));
    int vis = tz > 0.2f && det != 0.0f && nt > 0 && rad > 0.0f;

    /* colour: SH of degree deg at d = normalise(xyz - centre), + 0.5, clamped at 0 */
    float dx = x - cpos.x, dy = y - cpos.y, dz = z - cpos.z;
    float dl = sqrt(dx * dx + dy * dy + dz * dz);
    dx = dx / dl; dy = dy / dl; dz = dz / dl;
    float xx = dx * dx, yy = dy * dy, zz = dz * dz, xy = dx * dy, yz = dy * dz, xz = dx * dz;
    float b[16];
    b[0] = 0.28209479177387814f;
    b[1] = -0.4886025119029199f * dy; b[2] = 0.4886025119029199f * dz; b[3] = -0.4886025119029199f * dx;
    b[4] = 1.0925484305920792f * xy; b[5] = -1.0925484305920792f * yz;
    b[6] = 0.31539156525252005f * (2.0f * zz - xx - yy); b[7] = -1.0925484305920792f * xz;
    b[8] = 0.5462742152960396f * (xx - yy);
    b[9] = -0.5900435899266435f * dy * (3.0f * xx - yy); b[10] = 2.890611442640554f * xy * dz;
    b[11] = -0.4570457994644658f * dy * (4.0f * zz - xx - yy);
    b[12] = 0.3731763325901154f * dz * (2.0f * zz - 3.0f * xx - 3.0f * yy);
    b[13] = -0.4570457994644658f * dx * (4.0f * zz - xx - yy); b[14] = 1.445305721320277f * dz * (xx - yy);
    b[15] = -0.5900435899266435f * dx * (xx - 3.0f * yy);
    int nb = (deg + 1) * (deg + 1);
    float rgb[3];
    uchar cl = 0;
    for (int c = 0; c < 3; c++) {
        float v = b[0] * P[(3 + c) * ld + i];
        for (int k = 1; k < nb; k++) v += b[k] * P[(PL_REST + c * K + k - 1) * ld + i];
        v += 0.5f;
        cl |= v < 0.0f ? (uchar)(1 << c) : (uchar)0;
        rgb[c] = fmax(v, 0.0f);
    }
    float op = 1.0f / (1.0f + exp(-P[PL_OPACITY * ld + i]));
    if (vis) {
        g_xy[i] = (float4)(mx, my, tz, op);
        g_conic[i] = (float4)(cc * det_inv, -cb * det_inv, ca * det_inv, 0.0f);
        g_rgb[i] = (float4)(rgb[0], rgb[1], rgb[2], 0.0f);
        radii[i] = (int)rad;
        tiles[i] = nt;
        clamped[i] = cl;
    } else {
        g_xy[i] = (float4)(0.0f);
        g_conic[i] = (float4)(0.0f);
        g_rgb[i] = (float4)(0.0f);
        radii[i] = 0;
        tiles[i] = 0;
        clamped[i] = 0;
    }
}

// ---------------------------------------------------------------------------
// bin: the tile counts' exclusive scan (with the depth bits' OR / AND), then the keys

/* Block b (one work-item) of SCAN_B Gaussians: bsum[b] = its tiles, bits[2b] / bits[2b+1] = OR /
 * AND of the depth bits of its Gaussians that touch a tile (0 / ~0 when none). */
__kernel void splat_scan_blocks(const int n, __global const uint *restrict tiles, __global const float4 *restrict g_xy,
                                __global uint *restrict bsum, __global uint *restrict bits) {
    int b = get_global_id(0), i0 = b * SCAN_B;
    if (i0 >= n && !(b == 0 && n == 0)) return;
    int i1 = min(n, i0 + SCAN_B);
    uint s = 0, bo = 0, ba = 0xffffffffu;
    for (int i = i0; i < i1; i++) {
        uint t = tiles[i];
        s += t;
        if (t) {
            uint d = as_uint(g_xy[i].z);
            bo |= d;
            ba &= d;
        }
    }
    bsum[b] = s;
    bits[2 * b] = bo;
    bits[2 * b + 1] = ba;
}

/* One work-item: bsum exclusive in place; info = (total low, total high, OR, AND). */
__kernel void splat_scan_top(const int nb, __global uint *restrict bsum, __global const uint *restrict bits,
                             __global uint *restrict info) {
    if (get_global_id(0) != 0) return;
    ulong s = 0;
    uint bo = 0, ba = 0xffffffffu;
    for (int b = 0; b < nb; b++) {
        uint v = bsum[b];
        bsum[b] = (uint)s;
        s += v;
        bo |= bits[2 * b];
        ba &= bits[2 * b + 1];
    }
    info[0] = (uint)s;
    info[1] = (uint)(s >> 32);
    info[2] = bo;
    info[3] = ba;
}

/* Block b: its Gaussians' keys from offset bsum[b] on, in Gaussian order, each Gaussian's
 * tiles row by row (the reference's order). Run only when the total fits the key buffer. */
__kernel void splat_duplicate(const int n, __global const uint *restrict tiles, __global const float4 *restrict g_xy,
                              __global const int *restrict radii, __global const uint *restrict bsum, const int tiles_x,
                              const int tiles_y, __global ulong *restrict keys, __global uint *restrict vals) {
    int b = get_global_id(0), i0 = b * SCAN_B;
    if (i0 >= n) return;
    int i1 = min(n, i0 + SCAN_B);
    uint o = bsum[b];
    float gx = (float)tiles_x, gy = (float)tiles_y;
    for (int i = i0; i < i1; i++) {
        if (!tiles[i]) continue;
        float4 g = g_xy[i];
        float rad = (float)radii[i];
        int x0 = (int)fmin(fmax((g.x - rad) / 16.0f, 0.0f), gx), x1 = (int)fmin(fmax((g.x + rad + 16.0f - 1.0f) / 16.0f, 0.0f), gx);
        int y0 = (int)fmin(fmax((g.y - rad) / 16.0f, 0.0f), gy), y1 = (int)fmin(fmax((g.y + rad + 16.0f - 1.0f) / 16.0f, 0.0f), gy);
        ulong d = (ulong)as_uint(g.z);
        for (int ty = y0; ty < y1; ty++)
            for (int tx = x0; tx < x1; tx++) {
                keys[o] = ((ulong)(uint)(ty * tiles_x + tx) << 32) | d;
                vals[o] = (uint)i;
                o++;
            }
    }
}

// ---------------------------------------------------------------------------
// sort: LSD radix, digit (key >> shift) & mask, blocks of `chunk` keys (one work-item each)

/* hist[d * nblk + b] = the count of digit d in block b */
__kernel void splat_radix_hist(const uint n, const uint chunk, const uint nblk, const uint shift, const uint mask,
                               __global const ulong *restrict keys, __global uint *restrict hist) {
    uint b = get_global_id(0);
    if (b >= nblk) return;
    uint h[SORT_BINS];
    for (uint d = 0; d <= mask; d++) h[d] = 0;
    uint i0 = b * chunk, i1 = min(n, i0 + chunk);
    for (uint i = i0; i < i1; i++) h[(uint)(keys[i] >> shift) & mask]++;
    for (uint d = 0; d <= mask; d++) hist[d * nblk + b] = h[d];
}

/* Digit d (one work-item): its blocks' counts exclusive in place, dsum[d] = the digit's total. */
__kernel void splat_radix_scan_digits(const uint nbins, const uint nblk, __global uint *restrict hist,
                                      __global uint *restrict dsum) {
    uint d = get_global_id(0);
    if (d >= nbins) return;
    uint s = 0;
    for (uint b = 0; b < nblk; b++) {
        uint v = hist[d * nblk + b];
        hist[d * nblk + b] = s;
        s += v;
    }
    dsum[d] = s;
}

/* One work-item: dsum exclusive in place (each digit's first output position). */
__kernel void splat_radix_scan_top(const uint nbins, __global uint *restrict dsum) {
    if (get_global_id(0) != 0) return;
    uint s = 0;
    for (uint d = 0; d < nbins; d++) {
        uint v = dsum[d];
        dsum[d] = s;
        s += v;
    }
}

/* Block b: each key in order to dsum[d] + hist[d * nblk + b] + (its rank among the block's
 * keys of digit d so far): stable. */
__kernel void splat_radix_scatter(const uint n, const uint chunk, const uint nblk, const uint shift, const uint mask,
                                  __global const ulong *restrict kin, __global const uint *restrict vin,
                                  __global const uint *restrict hist, __global const uint *restrict dsum,
                                  __global ulong *restrict kout, __global uint *restrict vout) {
    uint b = get_global_id(0);
    if (b >= nblk) return;
    uint off[SORT_BINS];
    for (uint d = 0; d <= mask; d++) off[d] = dsum[d] + hist[d * nblk + b];
    uint i0 = b * chunk, i1 = min(n, i0 + chunk);
    for (uint i = i0; i < i1; i++) {
        ulong k = kin[i];
        uint o = off[(uint)(k >> shift) & mask]++;
        kout[o] = k;
        vout[o] = vin[i];
    }
}

// ---------------------------------------------------------------------------
// ranges

/* p[i] = v for i < n (a kernel: Oclgrind mistracks clEnqueueFillBuffer) */
__kernel void splat_fill_u32(const uint n, const uint v, __global uint *restrict p) {
    uint i = get_global_id(0);
    if (i < n) p[i] = v;
}

/* ranges[2t], ranges[2t + 1] = the first and one past the last sorted key of tile t (0, 0 when
 * it has none: filled before) */
__kernel void splat_ranges(const uint n, __global const ulong *restrict keys, __global uint *restrict ranges) {
    uint i = get_global_id(0);
    if (i >= n) return;
    uint t = (uint)(keys[i] >> 32);
    if (i == 0 || (uint)(keys[i - 1] >> 32) != t) ranges[2 * t] = i;
    if (i == n - 1 || (uint)(keys[i + 1] >> 32) != t) ranges[2 * t + 1] = i + 1;
}

// ---------------------------------------------------------------------------
// blend

#if BLEND_VW == 1
typedef float fv;
typedef int iv;
#define V_IOTA 0.0f
#define V_TRUE 1
#define V_ANY(m) (m)
#define V_ALL(m) (m)
#define V_STORE(v, p) (*(p) = (v))
#define V_STOREI(v, p) (*(p) = (v))
#elif BLEND_VW == 2
typedef float2 fv;
typedef int2 iv;
#define V_IOTA ((float2)(0.0f, 1.0f))
#define V_TRUE (-1)
#define V_ANY(m) any(m)
#define V_ALL(m) all(m)
#define V_STORE(v, p) vstore2((v), 0, (p))
#define V_STOREI(v, p) vstore2((v), 0, (p))
#elif BLEND_VW == 4
typedef float4 fv;
typedef int4 iv;
#define V_IOTA ((float4)(0.0f, 1.0f, 2.0f, 3.0f))
#define V_TRUE (-1)
#define V_ANY(m) any(m)
#define V_ALL(m) all(m)
#define V_STORE(v, p) vstore4((v), 0, (p))
#define V_STOREI(v, p) vstore4((v), 0, (p))
#elif BLEND_VW == 8
typedef float8 fv;
typedef int8 iv;
#define V_IOTA ((float8)(0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f))
#define V_TRUE (-1)
#define V_ANY(m) any(m)
#define V_ALL(m) all(m)
#define V_STORE(v, p) vstore8((v), 0, (p))
#define V_STOREI(v, p) vstore8((v), 0, (p))
#elif BLEND_VW == 16
typedef float16 fv;
typedef int16 iv;
#define V_IOTA ((float16)(0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f, 8.0f, 9.0f, 10.0f, 11.0f, 12.0f, 13.0f, 14.0f, 15.0f))
#define V_TRUE (-1)
#define V_ANY(m) any(m)
#define V_ALL(m) all(m)
#define V_STORE(v, p) vstore16((v), 0, (p))
#define V_STOREI(v, p) vstore16((v), 0, (p))
#else
#error "BLEND_VW must be 1, 2, 4, 8 or 16"
#endif

/* Tile (group 0, group 1) of a W x H image; per pixel p, front to back over the tile's sorted
 * Gaussians: d = mean - p, power = -0.5 (a dx^2 + c dy^2) - b dx dy; skip power > 0;
 * alpha = min(0.99, opacity exp(power)); skip alpha < 1/255; stop (before it) when
 * T (1 - alpha) < 1e-4; C += rgb alpha T, D += z alpha T, S += alpha T, T *= 1 - alpha.
 * Out: rgb (interleaved) C + T bg, depth D / S (0 where S = 0), alpha 1 - T, T, and last
 * (1-based position in the tile's list of the last Gaussian blended, 0: none).
 * A batch's Gaussian whose power is below log(1 / (255 opacity)) - 1e-3 at every live pixel of
 * the work-item cannot reach alpha 1/255 there: its exp is skipped (the same result). */
__kernel __attribute__((reqd_work_group_size(BLEND_WG, 1, 1)))
void splat_blend(const int W, const int H, const int tiles_x, __global const uint *restrict ranges,
                 __global const uint *restrict vals, __global const float4 *restrict g_xy,
                 __global const float4 *restrict g_conic, __global const float4 *restrict g_rgb, const float4 bg,
                 __global float *restrict out_rgb, __global float *restrict out_depth,
                 __global float *restrict out_alpha, __global float *restrict out_T, __global uint *restrict out_last) {
    __local float4 l_xy[BLEND_BATCH], l_co[BLEND_BATCH], l_rgb[BLEND_BATCH];
    __local int l_ndone;
    const int lid = get_local_id(0);
    const int tx = get_group_id(0), ty = get_group_id(1);
    /* no x / y beside x % y: LLVM pairs them with a freeze, which Oclgrind cannot check */
    const uint row = (uint)lid / (TILE / BLEND_VW);
    const int col = (int)((uint)lid - row * (TILE / BLEND_VW)) * BLEND_VW;
    const int py = ty * TILE + (int)row, px0 = tx * TILE + col;
    const fv pxf = (float)px0 + V_IOTA;
    const float pyf = (float)py;
    iv done = !((pxf < (float)W) & (iv)(py < H ? V_TRUE : 0));
    const uint t = (uint)(ty * tiles_x + tx);
    const uint r0 = ranges[2 * t], r1 = ranges[2 * t + 1];
    const int n = (int)(r1 - r0);
    fv T = 1.0f, C0 = 0.0f, C1 = 0.0f, C2 = 0.0f, D = 0.0f, S = 0.0f;
    iv last = 0;
    for (int b0 = 0; b0 < n; b0 += BLEND_BATCH) {
        if (lid == 0) l_ndone = 0;
        barrier(CLK_LOCAL_MEM_FENCE);
        if (V_ALL(done)) atomic_inc(&l_ndone);
        barrier(CLK_LOCAL_MEM_FENCE);
        if (l_ndone == BLEND_WG) break;
        const int m = min(BLEND_BATCH, n - b0);
        for (int j = lid; j < m; j += BLEND_WG) {
            uint g = vals[r0 + b0 + j];
            float4 a = g_xy[g], co = g_conic[g];
            co.w = log(1.0f / (255.0f * a.w)) - 1e-3f;
            l_xy[j] = a;
            l_co[j] = co;
            l_rgb[j] = g_rgb[g];
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        if (!V_ALL(done)) {
            for (int j = 0; j < m; j++) {
                const float4 a = l_xy[j], co = l_co[j];
                const fv dx = a.x - pxf;
                const float dy = a.y - pyf;
                const fv power = -0.5f * (co.x * dx * dx + co.z * dy * dy) - co.y * dx * dy;
                const iv live = !done & (power <= 0.0f) & (power >= co.w);
                if (!V_ANY(live)) continue;
                const fv alpha = fmin(0.99f, a.w * exp(power));
                const iv ok = live & (alpha >= 1.0f / 255.0f);
                const fv tT = T * (1.0f - alpha);
                const iv stop = ok & (tT < 0.0001f);
                const iv bl = ok & !stop;
                done = done | stop;
                const float4 c = l_rgb[j];
                C0 = select(C0, C0 + c.x * alpha * T, bl);
                C1 = select(C1, C1 + c.y * alpha * T, bl);
                C2 = select(C2, C2 + c.z * alpha * T, bl);
                D = select(D, D + a.z * alpha * T, bl);
                S = select(S, S + alpha * T, bl);
                T = select(T, tT, bl);
                last = select(last, (iv)(b0 + j + 1), bl);
            }
        }
    }
    if (py >= H) return;
    float c0[BLEND_VW], c1[BLEND_VW], c2[BLEND_VW], dd[BLEND_VW], ss[BLEND_VW], tt[BLEND_VW];
    int ll[BLEND_VW];
    V_STORE(C0, c0); V_STORE(C1, c1); V_STORE(C2, c2); V_STORE(D, dd); V_STORE(S, ss); V_STORE(T, tt);
    V_STOREI(last, ll);
    for (int k = 0; k < BLEND_VW; k++) {
        int px = px0 + k;
        if (px >= W) break;
        int p = py * W + px;
        out_rgb[3 * p] = c0[k] + tt[k] * bg.x;
        out_rgb[3 * p + 1] = c1[k] + tt[k] * bg.y;
        out_rgb[3 * p + 2] = c2[k] + tt[k] * bg.z;
        out_depth[p] = ss[k] > 0.0f ? dd[k] / ss[k] : 0.0f;
        out_alpha[p] = 1.0f - tt[k];
        out_T[p] = tt[k];
        out_last[p] = (uint)ll[k];
    }
}
