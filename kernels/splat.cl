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
#define BLEND_VW 8 /* pixels of a row per work-item, as one vector: 1, 2, 4, 8 or 16 */
#endif
#ifndef BLEND_ROWS
#define BLEND_ROWS 1 /* rows per work-item: 1, 2, 4, 8 or 16 */
#endif
#define BLEND_WG ((16 / BLEND_VW) * (16 / BLEND_ROWS))
#ifdef BLEND_NATIVE_EXP
#define BLEND_EXP native_exp /* faster, less exact: off by default */
#else
#define BLEND_EXP exp
#endif
#ifndef BLEND_BATCH
#define BLEND_BATCH 256 /* Gaussians per batch in local memory (the host passes 64 on CPUs) */
#endif
#define TILE 16

#define PL_OPACITY 6
#define PL_SCALE 7
#define PL_ROT 10
#define PL_REST 14

// ---------------------------------------------------------------------------
// project

#ifndef PROJ_VW
#define PROJ_VW 1 /* Gaussians per work-item, as one vector: 1, 4, 8 or 16 (ld is a multiple of 16) */
#endif
#if PROJ_VW == 1
typedef float pf;
typedef int pi;
#define P_LOAD(p) (*(p))
#define P_STORE(v, p) (*(p) = (v))
#define P_INT(x) ((int)(x))
#elif PROJ_VW == 4
typedef float4 pf;
typedef int4 pi;
#define P_LOAD(p) vload4(0, (p))
#define P_STORE(v, p) vstore4((v), 0, (p))
#define P_INT(x) convert_int4(x)
#elif PROJ_VW == 8
typedef float8 pf;
typedef int8 pi;
#define P_LOAD(p) vload8(0, (p))
#define P_STORE(v, p) vstore8((v), 0, (p))
#define P_INT(x) convert_int8(x)
#elif PROJ_VW == 16
typedef float16 pf;
typedef int16 pi;
#define P_LOAD(p) vload16(0, (p))
#define P_STORE(v, p) vstore16((v), 0, (p))
#define P_INT(x) convert_int16(x)
#else
#error "PROJ_VW must be 1, 4, 8 or 16"
#endif

/* cam: R (row-major 3x3), t, fx, fy, cx, cy; cpos: the camera centre; lim: the Jacobian's clamp
 * of t.x/t.z to [-lim.x, lim.y] and of t.y/t.z to [-lim.z, lim.w]; dims: w, h, tiles_x, tiles_y.
 * deg: the SH degree evaluated (<= the stored degree, whose K = rest per channel). Work-item
 * g projects Gaussians [g * PROJ_VW, (g + 1) * PROJ_VW) as the lanes of vectors (a plane's
 * values are contiguous: vector loads), lane by lane the same operations as one at a time. */
__kernel void splat_project(const int n, const int ld, const int K, const int deg, __global const float *restrict P,
                            const float16 cam, const float4 cpos, const float4 lim, const int4 dims,
                            __global float4 *restrict g_xy, __global float4 *restrict g_conic,
                            __global float4 *restrict g_rgb, __global float4 *restrict g_box,
                            __global int *restrict radii, __global uint *restrict tiles,
                            __global uchar *restrict clamped) {
    const int i = get_global_id(0) * PROJ_VW;
    if (i >= n) return;
#define PL(p) P_LOAD(P + (p) * ld + i)
    const pf x = PL(0), y = PL(1), z = PL(2);
    const pf tx = cam.s0 * x + cam.s1 * y + cam.s2 * z + cam.s9;
    const pf ty = cam.s3 * x + cam.s4 * y + cam.s5 * z + cam.sa;
    const pf tz = cam.s6 * x + cam.s7 * y + cam.s8 * z + cam.sb;
    const float fx = cam.sc, fy = cam.sd, cx = cam.se, cy = cam.sf;

    /* covariance: R(q) diag(s^2) R(q)^T */
    const pf s0 = exp(PL(PL_SCALE)), s1 = exp(PL(PL_SCALE + 1)), s2 = exp(PL(PL_SCALE + 2));
    pf qw = PL(PL_ROT), qx = PL(PL_ROT + 1), qy = PL(PL_ROT + 2), qz = PL(PL_ROT + 3);
    const pf ql = sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
    qw = qw / ql; qx = qx / ql; qy = qy / ql; qz = qz / ql;
    const pf r00 = 1.0f - 2.0f * (qy * qy + qz * qz), r01 = 2.0f * (qx * qy - qw * qz), r02 = 2.0f * (qx * qz + qw * qy);
    const pf r10 = 2.0f * (qx * qy + qw * qz), r11 = 1.0f - 2.0f * (qx * qx + qz * qz), r12 = 2.0f * (qy * qz - qw * qx);
    const pf r20 = 2.0f * (qx * qz - qw * qy), r21 = 2.0f * (qy * qz + qw * qx), r22 = 1.0f - 2.0f * (qx * qx + qy * qy);
    const pf m00 = r00 * s0, m01 = r01 * s1, m02 = r02 * s2;
    const pf m10 = r10 * s0, m11 = r11 * s1, m12 = r12 * s2;
    const pf m20 = r20 * s0, m21 = r21 * s1, m22 = r22 * s2;
    const pf v00 = m00 * m00 + m01 * m01 + m02 * m02, v01 = m00 * m10 + m01 * m11 + m02 * m12;
    const pf v02 = m00 * m20 + m01 * m21 + m02 * m22, v11 = m10 * m10 + m11 * m11 + m12 * m12;
    const pf v12 = m10 * m20 + m11 * m21 + m12 * m22, v22 = m20 * m20 + m21 * m21 + m22 * m22;

    /* EWA: T = J W (2x3), cov = T V T^T + 0.3 I */
    const pf txc = fmin(lim.y, fmax(-lim.x, tx / tz)) * tz;
    const pf tyc = fmin(lim.w, fmax(-lim.z, ty / tz)) * tz;
    const pf j00 = fx / tz, j02 = -(fx * txc) / (tz * tz);
    const pf j11 = fy / tz, j12 = -(fy * tyc) / (tz * tz);
    const pf t00 = j00 * cam.s0 + j02 * cam.s6, t01 = j00 * cam.s1 + j02 * cam.s7, t02 = j00 * cam.s2 + j02 * cam.s8;
    const pf t10 = j11 * cam.s3 + j12 * cam.s6, t11 = j11 * cam.s4 + j12 * cam.s7, t12 = j11 * cam.s5 + j12 * cam.s8;
    const pf u00 = t00 * v00 + t01 * v01 + t02 * v02, u01 = t00 * v01 + t01 * v11 + t02 * v12;
    const pf u02 = t00 * v02 + t01 * v12 + t02 * v22;
    const pf u10 = t10 * v00 + t11 * v01 + t12 * v02, u11 = t10 * v01 + t11 * v11 + t12 * v12;
    const pf u12 = t10 * v02 + t11 * v12 + t12 * v22;
    const pf ca = u00 * t00 + u01 * t01 + u02 * t02 + 0.3f;
    const pf cb = u00 * t10 + u01 * t11 + u02 * t12;
    const pf cc = u10 * t10 + u11 * t11 + u12 * t12 + 0.3f;
    const pf det = ca * cc - cb * cb;
    const pf det_inv = 1.0f / det;
    const pf mid = 0.5f * (ca + cc);
    const pf sq = sqrt(fmax(0.1f, mid * mid - det));
    const pf lmax = fmax(mid + sq, mid - sq);
    const pf rad = fmin(ceil(3.0f * sqrt(lmax)), 1073741824.0f); /* NaN -> 2^30: culled below or clipped */
    const pf mx = fx * tx / tz + cx - 0.5f, my = fy * ty / tz + cy - 0.5f;
    const float gx = (float)dims.z, gy = (float)dims.w;
    const pi x0 = P_INT(fmin(fmax((mx - rad) / 16.0f, 0.0f), gx)), x1 = P_INT(fmin(fmax((mx + rad + 16.0f - 1.0f) / 16.0f, 0.0f), gx));
    const pi y0 = P_INT(fmin(fmax((my - rad) / 16.0f, 0.0f), gy)), y1 = P_INT(fmin(fmax((my + rad + 16.0f - 1.0f) / 16.0f, 0.0f), gy));
    const pi nt = (x1 - x0) * (y1 - y0);
    const pi vis = (tz > 0.2f) & (det != 0.0f) & (nt > 0) & (rad > 0.0f);

    /* colour: SH of degree deg at d = normalise(xyz - centre), + 0.5, clamped at 0 */
    pf dx = x - cpos.x, dy = y - cpos.y, dz = z - cpos.z;
    const pf dl = sqrt(dx * dx + dy * dy + dz * dz);
    dx = dx / dl; dy = dy / dl; dz = dz / dl;
    const pf xx = dx * dx, yy = dy * dy, zz = dz * dz, xy = dx * dy, yz = dy * dz, xz = dx * dz;
    const pf b1 = -0.4886025119029199f * dy, b2 = 0.4886025119029199f * dz, b3 = -0.4886025119029199f * dx;
    const pf b4 = 1.0925484305920792f * xy, b5 = -1.0925484305920792f * yz;
    const pf b6 = 0.31539156525252005f * (2.0f * zz - xx - yy), b7 = -1.0925484305920792f * xz;
    const pf b8 = 0.5462742152960396f * (xx - yy);
    const pf b9 = -0.5900435899266435f * dy * (3.0f * xx - yy), b10 = 2.890611442640554f * xy * dz;
    const pf b11 = -0.4570457994644658f * dy * (4.0f * zz - xx - yy);
    const pf b12 = 0.3731763325901154f * dz * (2.0f * zz - 3.0f * xx - 3.0f * yy);
    const pf b13 = -0.4570457994644658f * dx * (4.0f * zz - xx - yy), b14 = 1.445305721320277f * dz * (xx - yy);
    const pf b15 = -0.5900435899266435f * dx * (xx - 3.0f * yy);
    pf rgb[3];
    pi cl = 0;
#define SH_C(k) PL(PL_REST + c * K + (k) - 1)
    for (int c = 0; c < 3; c++) {
        pf v = 0.28209479177387814f * PL(3 + c);
        if (deg > 0) {
            v += b1 * SH_C(1); v += b2 * SH_C(2); v += b3 * SH_C(3);
        }
        if (deg > 1) {
            v += b4 * SH_C(4); v += b5 * SH_C(5); v += b6 * SH_C(6); v += b7 * SH_C(7); v += b8 * SH_C(8);
        }
        if (deg > 2) {
            v += b9 * SH_C(9); v += b10 * SH_C(10); v += b11 * SH_C(11); v += b12 * SH_C(12);
            v += b13 * SH_C(13); v += b14 * SH_C(14); v += b15 * SH_C(15);
        }
        v += 0.5f;
        cl |= ((v < 0.0f) & 1) << c;
        rgb[c] = fmax(v, 0.0f);
    }
#undef SH_C
    const pf op = 1.0f / (1.0f + exp(-PL(PL_OPACITY)));
#undef PL
    /* for the blend: the conic, thr = log(1 / (255 opacity)) - 1e-3, below which alpha < 1/255, and
     * the box of power >= thr: -2 power = d^T conic d <= Q = -2 thr, |dx| <= sqrt(Q c / det),
     * |dy| <= sqrt(Q a / det), widened by 0.1 % + 0.01 px (the float rounding of power is far
     * below the 1e-3 between thr and the alpha threshold); -1: never, infinite: degenerate */
    const pf ka = cc * det_inv, kb = -cb * det_inv, kc = ca * det_inv;
    const pf thr = log(1.0f / (255.0f * op)) - 1e-3f, Q = -2.0f * thr, dc = ka * kc - kb * kb;
    const pf hx = select(select((pf)INFINITY, sqrt(Q * kc / dc) * 1.001f + 0.01f, dc > 0.0f), (pf)-1.0f, Q <= 0.0f);
    const pf hy = select(select((pf)INFINITY, sqrt(Q * ka / dc) * 1.001f + 0.01f, dc > 0.0f), (pf)-1.0f, Q <= 0.0f);
    /* lane by lane to the per-Gaussian outputs */
    float a_mx[PROJ_VW], a_my[PROJ_VW], a_tz[PROJ_VW], a_op[PROJ_VW];
    float a_r[PROJ_VW], a_g[PROJ_VW], a_b[PROJ_VW], a_rad[PROJ_VW];
    float a_ka[PROJ_VW], a_kb[PROJ_VW], a_kc[PROJ_VW], a_thr[PROJ_VW], a_hx[PROJ_VW], a_hy[PROJ_VW];
    int a_nt[PROJ_VW], a_cl[PROJ_VW], a_vis[PROJ_VW];
    P_STORE(mx, a_mx); P_STORE(my, a_my); P_STORE(tz, a_tz); P_STORE(op, a_op); P_STORE(ka, a_ka);
    P_STORE(kb, a_kb); P_STORE(kc, a_kc); P_STORE(thr, a_thr); P_STORE(hx, a_hx); P_STORE(hy, a_hy); P_STORE(rgb[0], a_r); P_STORE(rgb[1], a_g);
    P_STORE(rgb[2], a_b); P_STORE(rad, a_rad); P_STORE(nt, a_nt); P_STORE(cl, a_cl); P_STORE(vis, a_vis);
    /* vstore4 rather than a float4 store: Oclgrind reported the latter's IR (an undef vector
     * store before the lanes) as uninitialised writes */
    __global float *o_xy = (__global float *)g_xy, *o_co = (__global float *)g_conic;
    __global float *o_rgb = (__global float *)g_rgb, *o_box = (__global float *)g_box;
    for (int k = 0; k < PROJ_VW && i + k < n; k++) {
        const int q = i + k;
        const int v = a_vis[k] != 0;
        vstore4(v ? (float4)(a_mx[k], a_my[k], a_tz[k], a_op[k]) : (float4)(0.0f), q, o_xy);
        vstore4(v ? (float4)(a_ka[k], a_kb[k], a_kc[k], a_thr[k]) : (float4)(0.0f), q, o_co);
        vstore4(v ? (float4)(a_r[k], a_g[k], a_b[k], 0.0f) : (float4)(0.0f), q, o_rgb);
        vstore4(v ? (float4)(a_mx[k] - a_hx[k], a_mx[k] + a_hx[k], a_my[k] - a_hy[k], a_my[k] + a_hy[k]) : (float4)(0.0f),
                q, o_box);
        radii[q] = v ? (int)a_rad[k] : 0;
        tiles[q] = v ? (uint)a_nt[k] : 0u;
        clamped[q] = v ? (uchar)a_cl[k] : (uchar)0;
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
 * it has none: filled before); work-item b over the keys [b * chunk, (b + 1) * chunk) (a
 * work-item a key cost PoCL more in scheduling than the comparisons themselves) */
__kernel void splat_ranges(const uint n, const uint chunk, __global const ulong *restrict keys,
                           __global uint *restrict ranges) {
    uint i0 = get_global_id(0) * chunk;
    if (i0 >= n) return;
    uint i1 = min(n, i0 + chunk);
    uint prev = i0 == 0 ? 0xffffffffu : (uint)(keys[i0 - 1] >> 32);
    for (uint i = i0; i < i1; i++) {
        uint t = (uint)(keys[i] >> 32);
        if (t != prev) {
            if (i > i0) ranges[2 * prev + 1] = i; /* at i0: the block before writes it */
            ranges[2 * t] = i;
            prev = t;
        }
    }
    if (i1 == n) ranges[2 * prev + 1] = n;
    else if ((uint)(keys[i1] >> 32) != prev) ranges[2 * prev + 1] = i1;
}

// ---------------------------------------------------------------------------
// blend

/* any() / all() of a mask (lanes 0 / -1) as a tree of ORs / ANDs of its halves: PoCL's builtins
 * cost the 1080p capture-sized frame's blend a third more (350 -> 265 ms CPU). Under Oclgrind
 * (the host passes BLEND_BUILTIN_ANY) the builtins: its --uninitialized pass (21.10) crashed on
 * the halves' tree. */
#ifdef BLEND_BUILTIN_ANY
#define v2_any any
#define v2_all all
#define v4_any any
#define v4_all all
#define v8_any any
#define v8_all all
#define v16_any any
#define v16_all all
#else
#if BLEND_VW >= 2
inline int v2_any(int2 m) { return (m.x | m.y) != 0; }
inline int v2_all(int2 m) { return (m.x & m.y) != 0; }
#endif
#if BLEND_VW >= 4
inline int v4_any(int4 m) { return v2_any(m.lo | m.hi); }
inline int v4_all(int4 m) { return v2_all(m.lo & m.hi); }
#endif
#if BLEND_VW >= 8
inline int v8_any(int8 m) { return v4_any(m.lo | m.hi); }
inline int v8_all(int8 m) { return v4_all(m.lo & m.hi); }
#endif
#if BLEND_VW >= 16
inline int v16_any(int16 m) { return v8_any(m.lo | m.hi); }
inline int v16_all(int16 m) { return v8_all(m.lo & m.hi); }
#endif
#endif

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
#define V_ANY(m) v2_any(m)
#define V_ALL(m) v2_all(m)
#define V_STORE(v, p) vstore2((v), 0, (p))
#define V_STOREI(v, p) vstore2((v), 0, (p))
#elif BLEND_VW == 4
typedef float4 fv;
typedef int4 iv;
#define V_IOTA ((float4)(0.0f, 1.0f, 2.0f, 3.0f))
#define V_TRUE (-1)
#define V_ANY(m) v4_any(m)
#define V_ALL(m) v4_all(m)
#define V_STORE(v, p) vstore4((v), 0, (p))
#define V_STOREI(v, p) vstore4((v), 0, (p))
#elif BLEND_VW == 8
typedef float8 fv;
typedef int8 iv;
#define V_IOTA ((float8)(0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f))
#define V_TRUE (-1)
#define V_ANY(m) v8_any(m)
#define V_ALL(m) v8_all(m)
#define V_STORE(v, p) vstore8((v), 0, (p))
#define V_STOREI(v, p) vstore8((v), 0, (p))
#elif BLEND_VW == 16
typedef float16 fv;
typedef int16 iv;
#define V_IOTA ((float16)(0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f, 8.0f, 9.0f, 10.0f, 11.0f, 12.0f, 13.0f, 14.0f, 15.0f))
#define V_TRUE (-1)
#define V_ANY(m) v16_any(m)
#define V_ALL(m) v16_all(m)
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
 * A work-item holds BLEND_ROWS rows of BLEND_VW pixels (a vector per row). Per Gaussian it
 * visits only the rows, and only when its pixels' columns, that meet the Gaussian's box
 * (g_box: where power >= thr = g_conic.w, outside which alpha stays below 1/255); and where
 * power < thr at every live pixel of a row, the row's exp is skipped: the same result as
 * visiting every pixel. The work-group loads the Gaussians in batches into local memory and
 * stops when all its pixels are done. On PoCL (2-core Zen 3, AVX2) one work-item of 16 rows x
 * 16 pixels a tile and batches of 64 ran fastest (1080p capture-sized frame: blend 355 ms CPU;
 * 2 work-items of 16 x 8: 450; 16 work-items of 1 x 16: about 2x; reading the list from global
 * memory without barriers, 2x; 32 work-items of 1 x 8 with the box computed at load time, 3x). */

/* One Gaussian (mean a, conic co, colour c, box bb, 1-based position pos) on this work-item's rows. */
#define BLEND_ENTRY(bb, A_LOAD, CO_LOAD, C_LOAD, pos)                                                   \
    if (x_hi >= (bb).x && x_lo <= (bb).y) {                                                            \
        const float rlo = fmax(ceil((bb).z - py0f), 0.0f), rhi = fmin(floor((bb).w - py0f), (float)(BLEND_ROWS - 1)); \
        if (rlo <= rhi) {                                                                              \
            const float4 a = (A_LOAD), co = (CO_LOAD);                                                  \
            const fv dx = a.x - pxf;                                                                   \
            const fv axx = co.x * dx * dx, bx = co.y * dx;                                             \
            for (int r = (int)rlo; r <= (int)rhi; r++) {                                               \
                if ((rdone >> r) & 1u) continue;                                                       \
                const float dy = a.y - (py0f + (float)r);                                              \
                const fv power = -0.5f * (axx + co.z * dy * dy) - bx * dy;                             \
                const iv live = !done[r] & (power <= 0.0f) & (power >= co.w);                          \
                if (!V_ANY(live)) continue;                                                            \
                const fv alpha = fmin(0.99f, a.w * exp(power));                                        \
                const iv ok = live & (alpha >= 1.0f / 255.0f);                                         \
                const fv Tr = T[r], tT = Tr * (1.0f - alpha);                                          \
                const iv stop = ok & (tT < 0.0001f);                                                   \
                const iv bl = ok & !stop;                                                              \
                if (V_ANY(stop)) {                                                                     \
                    done[r] = done[r] | stop;                                                          \
                    if (V_ALL(done[r])) {                                                              \
                        rdone |= 1u << r;                                                              \
                        rows_done++;                                                                   \
                    }                                                                                  \
                }                                                                                      \
                const float4 c = (C_LOAD);                                                             \
                C0[r] = select(C0[r], C0[r] + c.x * alpha * Tr, bl);                                   \
                C1[r] = select(C1[r], C1[r] + c.y * alpha * Tr, bl);                                   \
                C2[r] = select(C2[r], C2[r] + c.z * alpha * Tr, bl);                                   \
                D[r] = select(D[r], D[r] + a.z * alpha * Tr, bl);                                      \
                S[r] = select(S[r], S[r] + alpha * Tr, bl);                                            \
                T[r] = select(Tr, tT, bl);                                                             \
                last[r] = select(last[r], (iv)(pos), bl);                                              \
            }                                                                                          \
        }                                                                                              \
    }

__kernel __attribute__((reqd_work_group_size(BLEND_WG, 1, 1)))
void splat_blend(const int W, const int H, const int tiles_x, __global const uint *restrict ranges,
                 __global const uint *restrict vals, __global const float4 *restrict g_xy,
                 __global const float4 *restrict g_conic, __global const float4 *restrict g_rgb,
                 __global const float4 *restrict g_box, const float4 bg, __global float *restrict out_rgb,
                 __global float *restrict out_depth, __global float *restrict out_alpha,
                 __global float *restrict out_T, __global uint *restrict out_last) {
    const int lid = get_local_id(0);
    const int tx = get_group_id(0), ty = get_group_id(1);
    /* no x / y beside x % y: LLVM pairs them with a freeze, which Oclgrind cannot check */
    const uint wr = (uint)lid / (16 / BLEND_VW);
    const int col = (int)((uint)lid - wr * (16 / BLEND_VW)) * BLEND_VW;
    const int py0 = ty * 16 + (int)wr * BLEND_ROWS, px0 = tx * 16 + col;
    const fv pxf = (float)px0 + V_IOTA;
    const float py0f = (float)py0, x_lo = (float)px0, x_hi = (float)(px0 + BLEND_VW - 1);
    fv T[BLEND_ROWS], C0[BLEND_ROWS], C1[BLEND_ROWS], C2[BLEND_ROWS], D[BLEND_ROWS], S[BLEND_ROWS];
    iv last[BLEND_ROWS], done[BLEND_ROWS];
    int rows_done = 0;
    uint rdone = 0; /* bit r: row r's pixels all done */
    for (int r = 0; r < BLEND_ROWS; r++) {
        T[r] = 1.0f; C0[r] = 0.0f; C1[r] = 0.0f; C2[r] = 0.0f; D[r] = 0.0f; S[r] = 0.0f;
        last[r] = 0;
        done[r] = !((pxf < (float)W) & (iv)(py0 + r < H ? V_TRUE : 0));
        if (V_ALL(done[r])) {
            rdone |= 1u << r;
            rows_done++;
        }
    }
    const uint t = (uint)(ty * tiles_x + tx);
    const uint r0 = ranges[2 * t], r1 = ranges[2 * t + 1];
    const int n = (int)(r1 - r0);
    __local float4 l_xy[BLEND_BATCH], l_co[BLEND_BATCH], l_rgb[BLEND_BATCH], l_bb[BLEND_BATCH];
    __local int l_ndone;
    for (int b0 = 0; b0 < n; b0 += BLEND_BATCH) {
        if (lid == 0) l_ndone = 0;
        barrier(CLK_LOCAL_MEM_FENCE);
        if (rows_done == BLEND_ROWS) atomic_inc(&l_ndone);
        barrier(CLK_LOCAL_MEM_FENCE);
        if (l_ndone == BLEND_WG) break;
        const int m = min(BLEND_BATCH, n - b0);
        for (int j = lid; j < m; j += BLEND_WG) {
            uint g = vals[r0 + b0 + j];
            l_xy[j] = g_xy[g];
            l_co[j] = g_conic[g];
            l_rgb[j] = g_rgb[g];
            l_bb[j] = g_box[g];
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        if (rows_done < BLEND_ROWS)
            for (int j = 0; j < m; j++) {
                const float4 bb = l_bb[j];
                BLEND_ENTRY(bb, l_xy[j], l_co[j], l_rgb[j], b0 + j + 1)
            }
    }
    for (int r = 0; r < BLEND_ROWS; r++) {
        const int py = py0 + r;
        if (py >= H) break;
        float c0[BLEND_VW], c1[BLEND_VW], c2[BLEND_VW], dd[BLEND_VW], ss[BLEND_VW], tt[BLEND_VW];
        int ll[BLEND_VW];
        V_STORE(C0[r], c0); V_STORE(C1[r], c1); V_STORE(C2[r], c2); V_STORE(D[r], dd); V_STORE(S[r], ss);
        V_STORE(T[r], tt); V_STOREI(last[r], ll);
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
}
