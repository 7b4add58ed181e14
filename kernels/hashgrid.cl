/* hashgrid.cl - multiresolution hash encoding (instant-ngp / tiny-cuda-nn HashGrid,
 * linear interpolation, F = HG_F features per level: 2 or 4): forward, and the
 * backward scatter-add of the feature gradients into the table gradient.
 *
 * Level l (host table, src/model/ngp_ops.c): lvl[l] = (offset in entries, entries,
 * res, dense), scale[l] = N_min * b^l - 1. A point x in [0,1]^3 lands at
 * pos = x*scale + 0.5, cell = floor(pos), frac = pos - cell; corner c (bit d of c
 * set: +1 along axis d) has weight prod_d (bit ? frac_d : 1 - frac_d) and index
 *   dense:  cx + cy*res + cz*res^2 (wrapped once into the level's entries)
 *   hashed: (cx * 1) ^ (cy * 2654435761) ^ (cz * 805459861) & (entries - 1).
 *
 * Layouts (feature-major): x01 is 3 x ld (row a = axis a), enc is F*L x ld
 * (row F*l+f = feature f of level l), the table is entries x F floats (F = 4: an
 * entry is one 16-byte float4, read and added to as one).
 *
 * With HG_HALF the forward reads a half-precision copy of the table (entries x F
 * halves: an 8-byte entry at F = 4), as instant-ngp keeps its grid in half precision:
 * half the bytes, so a fine level's table (4 MiB at 2^19 entries) stays in the
 * last-level cache. Renders read it (table_to_half makes it, round to nearest even);
 * the parameters, the training's forward, the gradient and Adam stay fp32.
 *
 * Backward: two deterministic ways, no float atomics.
 *  - hash_bwd_level: one work-item per level owns that level's slice of the table
 *    gradient and adds in sample order (plain float adds; the CPU path).
 *  - hash_bwd_atomic (HG_ATOMIC64): int64 fixed-point atom_add (2^HG_FX_BITS units),
 *    exact and so independent of order; hash_fx_flush converts and clears. */

#ifndef HG_L
#define HG_L 16
#endif
#ifndef HG_F
#define HG_F 2
#endif
#if HG_F != 2 && HG_F != 4
#error "HG_F (features per level) must be 2 or 4"
#endif
#ifndef HG_FX_BITS
#define HG_FX_BITS 40
#endif
#ifndef HG_HALF
#define HG_HALF 0
#endif
#if HG_HALF
#define HG_TAB half
#define HG_LD1(i, p) vload_half(i, p)
#define HG_LD2(i, p) vload_half2(i, p)
#define HG_LD4(i, p) vload_half4(i, p)
#else
#define HG_TAB float
#define HG_LD1(i, p) ((p)[i])
#define HG_LD2(i, p) vload2(i, p)
#define HG_LD4(i, p) vload4(i, p)
#endif

// ---------------------------------------------------------------------------
// one level: the cell and fractions of a point
inline uint hg_corner_index(uint4 lv, uint cx, uint cy, uint cz) {
    if (lv.w) {
        uint i = cx + cy * lv.z + cz * lv.z * lv.z;
        return i >= lv.y ? i - lv.y : i; /* < 2*entries always: one wrap is enough */
    }
    return (cx ^ (cy * 2654435761u) ^ (cz * 805459861u)) & (lv.y - 1u);
}

inline float hg_clamp01(float v) { return fmin(fmax(v, 0.0f), 1.0f); }

/* Point p (in [0,1]^3) at a level of scale s: its cell and the fractions within it. */
inline void hg_cell(float px, float py, float pz, float s, float *fx, float *fy, float *fz, uint *cx, uint *cy,
                    uint *cz) {
    float ux = fma(px, s, 0.5f), uy = fma(py, s, 0.5f), uz = fma(pz, s, 0.5f);
    float gx = floor(ux), gy = floor(uy), gz = floor(uz);
    *fx = ux - gx; *fy = uy - gy; *fz = uz - gz;
    *cx = (uint)(int)gx; *cy = (uint)(int)gy; *cz = (uint)(int)gz;
}

// ---------------------------------------------------------------------------
// forward: enc[(F*l+f)*eld + ebase + i] from the point at row n = base + i of x01 (ld):
// the training's store writes the features beside the points (eld = ld, ebase = base),
// a render's pass A into a scratch of one round (ebase 0). No bounds check: the host
// launches a multiple of 64 work-items with base + that <= ld (ebase + that <= eld), and rows past the sample
// count hold finite (stale) points, so the body is straight-line code that PoCL
// vectorises across work-items (gathers).
inline void hg_fwd_level(int l, uint n, uint ld, float px, float py, float pz, __global const HG_TAB *tab,
                         __global const uint4 *restrict lvl, __global const float *restrict lscale,
                         __global float *restrict enc) { /* (n, ld: the row of enc and its stride) */
    uint4 lv = lvl[l];
    float fx, fy, fz;
    uint cx, cy, cz;
    hg_cell(px, py, pz, lscale[l], &fx, &fy, &fz, &cx, &cy, &cz);
#if HG_F == 2
    float a0 = 0.0f, a1 = 0.0f;
#pragma unroll
    for (int c = 0; c < 8; c++) {
        float w = ((c & 1) ? fx : 1.0f - fx) * ((c & 2) ? fy : 1.0f - fy);
        w *= (c & 4) ? fz : 1.0f - fz;
        uint e = lv.x + hg_corner_index(lv, cx + (c & 1), cy + ((c >> 1) & 1), cz + ((c >> 2) & 1));
        a0 = fma(w, HG_LD1(2 * e, tab), a0);
        a1 = fma(w, HG_LD1(2 * e + 1, tab), a1);
    }
    enc[(2 * l) * ld + n] = a0;
    enc[(2 * l + 1) * ld + n] = a1;
#else
    float4 a = (float4)0.0f;
#pragma unroll
    for (int c = 0; c < 8; c++) {
        float w = ((c & 1) ? fx : 1.0f - fx) * ((c & 2) ? fy : 1.0f - fy);
        w *= (c & 4) ? fz : 1.0f - fz;
        uint e = lv.x + hg_corner_index(lv, cx + (c & 1), cy + ((c >> 1) & 1), cz + ((c >> 2) & 1));
        a = fma((float4)w, HG_LD4(e, tab), a); /* the entry's 4 features: one read */
    }
    enc[(4 * l) * ld + n] = a.x;
    enc[(4 * l + 1) * ld + n] = a.y;
    enc[(4 * l + 2) * ld + n] = a.z;
    enc[(4 * l + 3) * ld + n] = a.w;
#endif
}

/* All levels of a sample per work-item. */
__kernel void hash_fwd(const uint ld, const uint base, __global const float *restrict x01,
                       __global const HG_TAB *restrict table, const uint toff,
                       __global const uint4 *restrict lvl, __global const float *restrict lscale,
                       __global float *restrict enc, const uint eld, const uint ebase) {
    uint n = base + get_global_id(0), en = ebase + get_global_id(0);
    float px = hg_clamp01(x01[n]), py = hg_clamp01(x01[ld + n]), pz = hg_clamp01(x01[2 * ld + n]);
#pragma unroll
    for (int l = 0; l < HG_L; l++) hg_fwd_level(l, en, eld, px, py, pz, table + toff, lvl, lscale, enc);
}

/* One level per work-item row: a 2-D range (samples, HG_L), work-groups (64, 1), so the
 * work-groups of a level run one after another (lowest group ids first on PoCL and on
 * GPUs) and that level's table, one of HG_L, stays in the last-level cache while its
 * scattered entries are read. Same arithmetic per level as hash_fwd: the same bits. */
__kernel void hash_fwd_lv(const uint ld, const uint base, __global const float *restrict x01,
                          __global const HG_TAB *restrict table, const uint toff,
                          __global const uint4 *restrict lvl, __global const float *restrict lscale,
                          __global float *restrict enc, const uint eld, const uint ebase) {
    uint n = base + get_global_id(0), en = ebase + get_global_id(0);
    int l = (int)get_global_id(1);
    float px = hg_clamp01(x01[n]), py = hg_clamp01(x01[ld + n]), pz = hg_clamp01(x01[2 * ld + n]);
    hg_fwd_level(l, en, eld, px, py, pz, table + toff, lvl, lscale, enc);
}

inline uint16 hg_corner_index16(uint4 lv, uint16 x, uint16 y, uint16 z) {
    if (lv.w) {
        uint16 i = x + y * lv.z + z * (lv.z * lv.z);
        return select(i, i - lv.y, i >= (uint16)lv.y);
    }
    return (x ^ (y * 2654435761u) ^ (z * 805459861u)) & (uint16)(lv.y - 1u);
}

/* 16 samples' cells at a level: the 8 corners' entries (offset included) and
 * weights, as hg_cell and hg_fwd_level compute them per sample (the same ops). */
inline void hg_corners16(uint4 lv, float s, float16 px, float16 py, float16 pz, uint *vi, float *vw) {
    float16 fx = fma(fmin(fmax(px, 0.0f), 1.0f), (float16)s, (float16)0.5f);
    float16 fy = fma(fmin(fmax(py, 0.0f), 1.0f), (float16)s, (float16)0.5f);
    float16 fz = fma(fmin(fmax(pz, 0.0f), 1.0f), (float16)s, (float16)0.5f);
    float16 gx = floor(fx), gy = floor(fy), gz = floor(fz);
    fx -= gx; fy -= gy; fz -= gz;
    uint16 cx = convert_uint16(convert_int16(gx)), cy = convert_uint16(convert_int16(gy)),
           cz = convert_uint16(convert_int16(gz));
#pragma unroll
    for (int c = 0; c < 8; c++) {
        float16 w = ((c & 1) ? fx : 1.0f - fx) * ((c & 2) ? fy : 1.0f - fy);
        w *= (c & 4) ? fz : 1.0f - fz;
        vstore16(w, c, vw);
        vstore16(lv.x + hg_corner_index16(lv, cx + (uint)(c & 1), cy + (uint)((c >> 1) & 1), cz + (uint)((c >> 2) & 1)),
                 c, vi);
    }
}

#ifndef HG_SPAN
#define HG_SPAN 256
#endif
/* One level and HG_SPAN consecutive rows per work-item (a 2-D range: row blocks x
 * HG_L, work-groups 1 x 1, so a level's blocks run one after another and its table
 * stays in the last-level cache), 16 rows at a time: the corners' indices and weights
 * as 16-wide vectors, then each sample's 8 entries read as one float4 (float2) each
 * instead of a gather per feature across work-items (the CPU form). Rows [base,
 * base + nrows), nrows a multiple of 16 within ld. Same arithmetic per sample as
 * hg_fwd_level: the same bits. */
__kernel void hash_fwd_blk(const uint ld, const uint base, const uint nrows, __global const float *restrict x01,
                           __global const HG_TAB *restrict table, const uint toff,
                           __global const uint4 *restrict lvl, __global const float *restrict lscale,
                           __global float *restrict enc, const uint eld, const uint ebase) {
    uint n0 = base + (uint)get_global_id(0) * HG_SPAN, end = base + nrows;
    int l = (int)get_global_id(1);
    uint4 lv = lvl[l];
    float s = lscale[l];
    __global const HG_TAB *tab = table + toff;
    uint vi[128];
    float vw[128], o0[16], o1[16];
#if HG_F == 4
    float o2[16], o3[16];
#endif
    for (uint n = n0; n < n0 + HG_SPAN && n < end; n += 16) {
        hg_corners16(lv, s, vload16(0, x01 + n), vload16(0, x01 + ld + n), vload16(0, x01 + 2 * ld + n), vi, vw);
        for (int i = 0; i < 16; i++) {
#if HG_F == 2
            float2 a = (float2)0.0f;
#pragma unroll
            for (int c = 0; c < 8; c++) a = fma((float2)vw[16 * c + i], HG_LD2(vi[16 * c + i], tab), a);
            o0[i] = a.x; o1[i] = a.y;
#else
            float4 a = (float4)0.0f;
#pragma unroll
            for (int c = 0; c < 8; c++) a = fma((float4)vw[16 * c + i], HG_LD4(vi[16 * c + i], tab), a);
            o0[i] = a.x; o1[i] = a.y; o2[i] = a.z; o3[i] = a.w;
#endif
        }
        uint en = n - base + ebase;
        vstore16(vload16(0, o0), 0, enc + (size_t)(HG_F * l) * eld + en);
        vstore16(vload16(0, o1), 0, enc + (size_t)(HG_F * l + 1) * eld + en);
#if HG_F == 4
        vstore16(vload16(0, o2), 0, enc + (size_t)(4 * l + 2) * eld + en);
        vstore16(vload16(0, o3), 0, enc + (size_t)(4 * l + 3) * eld + en);
#endif
    }
}

/* The forward's half copy: dst[i] = src[soff + i] rounded to nearest even, i < n (n a
 * multiple of 8: levels hold multiples of 8 entries); work-item g converts entries
 * 8g..8g+7 with one vstore_half8_rte (a scalar vstore_half_rte per work-item converted
 * 0.5 G entries/s with PoCL on AVX2: a lego render's 13 M in 26 ms, now 4-6 ms). */
__kernel void table_to_half(const uint n, __global const float *restrict src, const uint soff,
                            __global half *restrict dst) {
    uint g = get_global_id(0);
    if (8 * g < n) vstore_half8_rte(vload8(0, src + soff + 8 * g), g, dst);
}

// ---------------------------------------------------------------------------
// backward by level ownership: work-item l adds level l's share of every sample,
// in sample order, into grad[goff + F*entry + f]. Launch HG_L work-items. The
// corners of 16 samples are computed as vectors, then added one by one. Each add
// marks its line of 16 floats (table-relative: byte (F*entry) / 16 of gmap) for
// ngp_adam_lines; a level's entries start on a line (level sizes are multiples of 8
// entries), so no two work-items write the same byte.

__kernel void hash_bwd_level(const uint N, const uint ld, __global const float *restrict x01,
                             __global const float *restrict denc, __global float *restrict grad,
                             const uint goff, __global const uint4 *restrict lvl,
                             __global const float *restrict lscale, __global uchar *restrict gmap) {
    int l = (int)get_global_id(0);
    if (l >= HG_L) return;
    uint4 lv = lvl[l];
    float s = lscale[l];
    __global float *g = grad + goff + HG_F * (size_t)lv.x;
    __global const float *d0 = denc + (size_t)(HG_F * l) * ld, *d1 = denc + (size_t)(HG_F * l + 1) * ld;
#if HG_F == 4
    __global const float *d2 = denc + (size_t)(4 * l + 2) * ld, *d3 = denc + (size_t)(4 * l + 3) * ld;
    float vc[16], vd[16];
#endif
    const int16 lanes = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    float va[16], vb[16];
    uint vi[16];
    for (uint n0 = 0; n0 < N; n0 += 16) { /* rows up to ld (a multiple of 64) are readable */
        int16 real = ((int16)(int)n0 + lanes) < (int16)(int)N;
        float16 e0 = select((float16)0.0f, vload16(0, d0 + n0), real);
        float16 e1 = select((float16)0.0f, vload16(0, d1 + n0), real);
#if HG_F == 4
        float16 e2 = select((float16)0.0f, vload16(0, d2 + n0), real);
        float16 e3 = select((float16)0.0f, vload16(0, d3 + n0), real);
#endif
        float16 fx = fma(clamp(vload16(0, x01 + n0), 0.0f, 1.0f), s, 0.5f);
        float16 fy = fma(clamp(vload16(0, x01 + ld + n0), 0.0f, 1.0f), s, 0.5f);
        float16 fz = fma(clamp(vload16(0, x01 + 2 * ld + n0), 0.0f, 1.0f), s, 0.5f);
        float16 gx = floor(fx), gy = floor(fy), gz = floor(fz);
        fx -= gx; fy -= gy; fz -= gz;
        uint16 cx = convert_uint16(convert_int16(gx)), cy = convert_uint16(convert_int16(gy)),
               cz = convert_uint16(convert_int16(gz));
        for (int c = 0; c < 8; c++) {
            float16 w = ((c & 1) ? fx : 1.0f - fx) * ((c & 2) ? fy : 1.0f - fy);
            w *= (c & 4) ? fz : 1.0f - fz;
            uint16 e = hg_corner_index16(lv, cx + (uint)(c & 1), cy + (uint)((c >> 1) & 1), cz + (uint)((c >> 2) & 1));
            vstore16(w * e0, 0, va);
            vstore16(w * e1, 0, vb);
#if HG_F == 2
            vstore16(2u * e, 0, vi);
            for (int i = 0; i < 16; i++) {
                g[vi[i]] += va[i];
                g[vi[i] + 1] += vb[i];
                if (n0 + (uint)i < N) gmap[(HG_F * lv.x + vi[i]) >> 4] = 1;
            }
#else
            vstore16(w * e2, 0, vc);
            vstore16(w * e3, 0, vd);
            vstore16(e, 0, vi);
            for (int i = 0; i < 16; i++) { /* the entry's 4 features: one 16-byte read and write */
                vstore4(vload4(vi[i], g) + (float4)(va[i], vb[i], vc[i], vd[i]), vi[i], g);
                if (n0 + (uint)i < N) gmap[(lv.x + vi[i]) >> 2] = 1;
            }
#endif
        }
    }
}

#if HG_ATOMIC64
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
// ---------------------------------------------------------------------------
// backward by int64 fixed-point atomics: acc[F*entry + f] += round(w*g * 2^HG_FX_BITS)
__kernel void hash_bwd_atomic(const uint N, const uint ld, __global const float *restrict x01,
                              __global const float *restrict denc, __global long *acc,
                              __global const uint4 *restrict lvl, __global const float *restrict lscale) {
    uint n = get_global_id(0);
    if (n >= N) return;
    const float unit = (float)(1L << HG_FX_BITS), lim = 1e6f;
    float px = hg_clamp01(x01[n]), py = hg_clamp01(x01[ld + n]), pz = hg_clamp01(x01[2 * ld + n]);
    for (int l = 0; l < HG_L; l++) {
        float e[HG_F];
        int any = 0;
        for (int f = 0; f < HG_F; f++) {
            e[f] = denc[(HG_F * l + f) * ld + n];
            any |= e[f] != 0.0f;
        }
        if (!any) continue;
        uint4 lv = lvl[l];
        float fx, fy, fz;
        uint cx, cy, cz;
        hg_cell(px, py, pz, lscale[l], &fx, &fy, &fz, &cx, &cy, &cz);
        __global long *a = acc + HG_F * (size_t)lv.x;
        for (int c = 0; c < 8; c++) {
            float w = 1.0f;
            uint ix = cx, iy = cy, iz = cz;
            if (c & 1) { w *= fx; ix++; } else w *= 1.0f - fx;
            if (c & 2) { w *= fy; iy++; } else w *= 1.0f - fy;
            if (c & 4) { w *= fz; iz++; } else w *= 1.0f - fz;
            uint i = (uint)HG_F * hg_corner_index(lv, ix, iy, iz);
            for (int f = 0; f < HG_F; f++) {
                float v = clamp(w * e[f], -lim, lim);
                if (v != 0.0f) atom_add(a + i + f, (long)rint(v * unit));
            }
        }
    }
}

// grad[goff + i] += acc[i] * 2^-HG_FX_BITS; acc[i] = 0 (n = F * entries)
__kernel void hash_fx_flush(const uint n, __global long *acc, __global float *restrict grad, const uint goff) {
    uint i = get_global_id(0);
    if (i >= n) return;
    long v = acc[i];
    if (v != 0) {
        grad[goff + i] += convert_float(v) * (1.0f / (float)(1L << HG_FX_BITS));
        acc[i] = 0;
    }
}
#endif

// ---------------------------------------------------------------------------
// bench: the random-gather limit the hash grid's lookups are compared with. Sample i
// reads m entries of HG_F floats (4*HG_F bytes each) of table[0 .. mask] at scattered
// indices (a 32-bit mix of (i, j)) and writes their sum (j in order, then the features
// in order: x + y for F = 2), so that no read can be left out. table holds mask + 1
// entries, a power of two.
inline uint gather_index(uint i, uint j, uint mask) {
    uint h = i * 0x9E3779B1u ^ (j + 1u) * 0x85EBCA77u;
    h ^= h >> 15;
    h *= 0x2C1B3C6Du;
    h ^= h >> 12;
    return h & mask;
}

__kernel void bench_gather(const uint n, const uint m, const uint mask, __global const float *restrict table,
                           __global float *restrict out) {
    uint i = get_global_id(0);
    if (i >= n) return;
    float sx = 0.0f, sy = 0.0f; /* scalar: Oclgrind's uninitialised-value plugin crashes on float2 loads */
#if HG_F == 2
    for (uint j = 0; j < m; j++) {
        uint q = gather_index(i, j, mask);
        sx += table[2 * q];
        sy += table[2 * q + 1];
    }
    out[i] = sx + sy;
#else
    float sz = 0.0f, sw = 0.0f;
    for (uint j = 0; j < m; j++) {
        uint q = gather_index(i, j, mask);
        sx += table[4 * q];
        sy += table[4 * q + 1];
        sz += table[4 * q + 2];
        sw += table[4 * q + 3];
    }
    out[i] = ((sx + sy) + sz) + sw;
#endif
}
