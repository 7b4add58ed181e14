/* splat_bwd.cl - the 3D Gaussian splatting rasterizer's backward pass (../shared/docs/splat-reference.md
 * §2-3), after a forward frame of kernels/splat.cl; references in tests/ref/splat_bwd_ref.c.
 *
 *   blend_bwd    a work-item per tile: its list walked back from the largest last Gaussian
 *                blended, each pixel rebuilding T (T / (1 - alpha)) by the forward's rules (skip
 *                power > 0 or power < thr, alpha = min(0.99, o exp(power)), skip alpha < 1/255,
 *                entries past its last, the background term); per entry the contributions of
 *                its pixels, row-major, summed into its 9 sums (dL/d rgb 3, opacity 1, conic
 *                a b c 3, mean x y 2) written to `eg` at the entry's sorted-key position. A
 *                work-item owns its tile's positions: no atomics, a fixed order. Pixels as
 *                float8 halves of rows (splat_blend_bwd_scalar: one at a time, for Oclgrind).
 *   slots        per Gaussian the sorted positions of its entries in the order of its tiles:
 *                offsets (an exclusive scan of the tiles touched, serial per block then over
 *                the blocks), then per sorted position its slot (the entry's tile's index in
 *                the Gaussian's rectangle), each slot written once.
 *   project_bwd  a work-item per Gaussian: sums its entries in the order of its slots,
 *                then back through the projection to the stored parameters (planes of ld, the
 *                layout of r->params), the densification statistic |dL/d mean2D| in NDC units
 *                and the visibility flag.
 *
 * Contraction off (the plain-C references give the same bits, exp / log / sqrt aside). OpenCL C
 * 1.2, no float atomics; every result is the same bits run to run. */
#pragma OPENCL FP_CONTRACT OFF

#define PL_OPACITY 6
#define PL_SCALE 7
#define PL_ROT 10
#define PL_REST 14
#define EG 9 /* sums per list entry: rgb 0-2, opacity 3, conic 4-6, mean 7-8 */

/* Tile t of a W x H image (tiles_x wide). dL_drgb: h*w*3 interleaved; dL_dalpha: h*w, read
 * when has_alpha. T_out / last: the forward's final T and 1-based last position per pixel.
 * The work-item holds its 256 pixels' state as 32 float8 (16 rows of two 8-pixel halves: the
 * T rebuilt so far, the colour behind per unit T, the pixel's dL/d rgb and d T terms) and
 * walks the list back from the largest last; per entry it visits, as the forward, the halves
 * that meet the Gaussian's box in x (g_box) on the rows that meet it in y, the lanes whose last
 * lies beyond the entry, and adds their contributions lane-wise; the lanes are summed in a
 * fixed order at the end of the entry: one write per entry. */
#define HSUM8(v) ((((v).s0 + (v).s1) + ((v).s2 + (v).s3)) + (((v).s4 + (v).s5) + ((v).s6 + (v).s7)))
__kernel void splat_blend_bwd(const int W, const int H, const int tiles_x, const int ntiles,
                              __global const uint *restrict ranges, __global const uint *restrict vals,
                              __global const float4 *restrict g_xy, __global const float4 *restrict g_conic,
                              __global const float4 *restrict g_rgb, __global const float4 *restrict g_box,
                              __global const float *restrict T_out, __global const uint *restrict last,
                              const float4 bg, __global const float *restrict dL_drgb,
                              __global const float *restrict dL_dalpha, const int has_alpha,
                              __global float *restrict eg) {
    const int t = get_global_id(0);
    if (t >= ntiles) return;
    const uint r0 = ranges[2 * t], r1 = ranges[2 * t + 1];
    if (r1 <= r0) return;
    const int ty = t / tiles_x, tx = t - ty * tiles_x;
    const int x0 = tx * 16, y0 = ty * 16;
    float8 pT[32], pTf[32], pa0[32], pa1[32], pa2[32], pd0[32], pd1[32], pd2[32], pdT[32];
    int8 pl[32];
    uint maxl = 0;
    for (int k = 0; k < 32; k++) {
        const int py = y0 + (k >> 1), pxb = x0 + (k & 1) * 8;
        float tT[8], td0[8], td1[8], td2[8], tdT[8];
        int tl[8];
        for (int l = 0; l < 8; l++) {
            const int px = pxb + l;
            if (px < W && py < H) {
                const int p = py * W + px;
                const uint nl = last[p];
                maxl = max(maxl, nl);
                tl[l] = (int)nl;
                tT[l] = T_out[p];
                const float d0 = dL_drgb[3 * p], d1 = dL_drgb[3 * p + 1], d2 = dL_drgb[3 * p + 2];
                td0[l] = d0; td1[l] = d1; td2[l] = d2;
                /* the final colour's T bg term, and the alpha image 1 - T: both scale with T */
                tdT[l] = d0 * bg.x + d1 * bg.y + d2 * bg.z - (has_alpha ? dL_dalpha[p] : 0.0f);
            } else {
                tl[l] = 0; tT[l] = 1.0f; td0[l] = td1[l] = td2[l] = tdT[l] = 0.0f;
            }
        }
        pl[k] = vload8(0, tl);
        pT[k] = pTf[k] = vload8(0, tT);
        pd0[k] = vload8(0, td0); pd1[k] = vload8(0, td1); pd2[k] = vload8(0, td2); pdT[k] = vload8(0, tdT);
        pa0[k] = pa1[k] = pa2[k] = (float8)(0.0f);
    }
    for (uint pos = r0 + maxl; pos < r1; pos++)
        for (int q = 0; q < EG; q++) eg[(size_t)pos * EG + q] = 0.0f;
    const float8 iota = (float8)(0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f);
    const float fy0 = (float)y0;
    for (int j = (int)maxl - 1; j >= 0; j--) {
        const uint pos = r0 + (uint)j;
        const uint g = vals[pos];
        const float4 bb = g_box[g];
        float8 S0 = 0.0f, S1 = 0.0f, S2 = 0.0f, S3 = 0.0f, S4 = 0.0f, S5 = 0.0f, S6 = 0.0f, S7 = 0.0f, S8 = 0.0f;
        const float rlo = fmax(ceil(bb.z - fy0), 0.0f), rhi = fmin(floor(bb.w - fy0), 15.0f);
        if (rlo <= rhi) {
            const float4 a = g_xy[g], co = g_conic[g], c = g_rgb[g];
            for (int h = 0; h < 2; h++) {
                const float xl = (float)(x0 + 8 * h);
                if (!(xl + 7.0f >= bb.x && xl <= bb.y)) continue;
                const float8 dx = a.x - (xl + iota);
                const float8 axx = co.x * dx * dx, bx = co.y * dx;
                for (int r = (int)rlo; r <= (int)rhi; r++) {
                    const int k = 2 * r + h;
                    int8 live = (int8)(j) < pl[k];
                    if (!any(live)) continue;
                    const float dy = a.y - (fy0 + (float)r);
                    const float8 power = -0.5f * (axx + co.z * dy * dy) - bx * dy;
                    live = live & (power <= 0.0f) & (power >= co.w);
                    if (!any(live)) continue;
                    const float8 G = exp(power), oG = a.w * G;
                    const float8 alpha = fmin(0.99f, oG);
                    const int8 ok = live & (alpha >= 1.0f / 255.0f);
                    if (!any(ok)) continue;
                    const float8 om = 1.0f - alpha;
                    const float8 T = select(pT[k], pT[k] / om, ok); /* T before this Gaussian */
                    pT[k] = T;
                    const float8 d0 = pd0[k], d1 = pd1[k], d2 = pd2[k];
                    const float8 acc0 = pa0[k], acc1 = pa1[k], acc2 = pa2[k];
                    const float8 w = select((float8)(0.0f), alpha * T, ok);
                    S0 += w * d0;
                    S1 += w * d1;
                    S2 += w * d2;
                    /* dC/dalpha = T (c - acc), acc the colour behind per unit of T after it;
                     * dT_final/dalpha = -T_final / (1 - alpha) */
                    const float8 dA = T * ((c.x - acc0) * d0 + (c.y - acc1) * d1 + (c.z - acc2) * d2) - pTf[k] / om * pdT[k];
                    pa0[k] = select(acc0, alpha * c.x + om * acc0, ok);
                    pa1[k] = select(acc1, alpha * c.y + om * acc1, ok);
                    pa2[k] = select(acc2, alpha * c.z + om * acc2, ok);
                    /* alpha clamped at 0.99: no gradient through it */
                    const int8 ug = ok & (oG <= 0.99f);
                    const float8 dAo = select((float8)(0.0f), dA, ug);
                    S3 += G * dAo;
                    const float8 dp = a.w * G * dAo; /* dL/dpower */
                    S4 += dp * (-0.5f * dx * dx);
                    S5 += dp * (-dx * dy);
                    S6 += dp * (-0.5f * dy * dy);
                    S7 += dp * (-co.x * dx - co.y * dy);
                    S8 += dp * (-co.z * dy - co.y * dx);
                }
            }
        }
        __global float *e = eg + (size_t)pos * EG;
        e[0] = HSUM8(S0); e[1] = HSUM8(S1); e[2] = HSUM8(S2); e[3] = HSUM8(S3); e[4] = HSUM8(S4);
        e[5] = HSUM8(S5); e[6] = HSUM8(S6); e[7] = HSUM8(S7); e[8] = HSUM8(S8);
    }
}

/* splat_blend_bwd one pixel at a time (Oclgrind's uninitialised-value check could not run the
 * float8 kernel: it stopped without a report). The same decisions and, per entry, the same
 * pixels in row-major order (the sums' order differs: lanes). The work-item holds its 256 pixels' state (T rebuilt so far, the colour behind per unit T,
 * the pixel's dL/d rgb and d T terms) and walks the list back from the largest last; per
 * entry it visits the pixels of the Gaussian's box (g_box: outside it power < thr, which the
 * forward skips) row-major, those whose last lies beyond the entry, and sums their
 * contributions in that order: one write per entry. */
__kernel void splat_blend_bwd_scalar(const int W, const int H, const int tiles_x, const int ntiles,
                              __global const uint *restrict ranges, __global const uint *restrict vals,
                              __global const float4 *restrict g_xy, __global const float4 *restrict g_conic,
                              __global const float4 *restrict g_rgb, __global const float4 *restrict g_box,
                              __global const float *restrict T_out, __global const uint *restrict last,
                              const float4 bg, __global const float *restrict dL_drgb,
                              __global const float *restrict dL_dalpha, const int has_alpha,
                              __global float *restrict eg) {
    const int t = get_global_id(0);
    if (t >= ntiles) return;
    const uint r0 = ranges[2 * t], r1 = ranges[2 * t + 1];
    if (r1 <= r0) return;
    const int ty = t / tiles_x, tx = t - ty * tiles_x;
    const int x0 = tx * 16, y0 = ty * 16, x1 = min(W, x0 + 16), y1 = min(H, y0 + 16);
    float pT[256], pTf[256], pa0[256], pa1[256], pa2[256], pd0[256], pd1[256], pd2[256], pdT[256];
    uint pl[256];
    uint maxl = 0;
    for (int py = y0; py < y1; py++)
        for (int px = x0; px < x1; px++) {
            const int p = py * W + px, k = (py - y0) * 16 + (px - x0);
            const uint nl = last[p];
            pl[k] = nl;
            maxl = max(maxl, nl);
            pT[k] = pTf[k] = T_out[p];
            pa0[k] = pa1[k] = pa2[k] = 0.0f;
            const float d0 = dL_drgb[3 * p], d1 = dL_drgb[3 * p + 1], d2 = dL_drgb[3 * p + 2];
            pd0[k] = d0; pd1[k] = d1; pd2[k] = d2;
            /* the final colour's T bg term, and the alpha image 1 - T: both scale with T */
            pdT[k] = d0 * bg.x + d1 * bg.y + d2 * bg.z - (has_alpha ? dL_dalpha[p] : 0.0f);
        }
    for (uint pos = r0 + maxl; pos < r1; pos++)
        for (int q = 0; q < EG; q++) eg[(size_t)pos * EG + q] = 0.0f;
    const float fx0 = (float)x0, fx1 = (float)(x1 - 1), fy0 = (float)y0, fy1 = (float)(y1 - 1);
    for (int j = (int)maxl - 1; j >= 0; j--) {
        const uint pos = r0 + (uint)j;
        const uint g = vals[pos];
        const float4 bb = g_box[g];
        float s0 = 0.0f, s1 = 0.0f, s2 = 0.0f, s3 = 0.0f, s4 = 0.0f, s5 = 0.0f, s6 = 0.0f, s7 = 0.0f, s8 = 0.0f;
        const float xlo = fmax(ceil(bb.x), fx0), xhi = fmin(floor(bb.y), fx1);
        const float ylo = fmax(ceil(bb.z), fy0), yhi = fmin(floor(bb.w), fy1);
        if (xlo <= xhi && ylo <= yhi) {
            const float4 a = g_xy[g], co = g_conic[g], c = g_rgb[g];
            const int ix0 = (int)xlo, ix1 = (int)xhi, iy0 = (int)ylo, iy1 = (int)yhi;
            for (int py = iy0; py <= iy1; py++)
                for (int px = ix0; px <= ix1; px++) {
                    const int k = (py - y0) * 16 + (px - x0);
                    if ((uint)j >= pl[k]) continue;
                    const float dx = a.x - (float)px, dy = a.y - (float)py;
                    const float axx = co.x * dx * dx, bx = co.y * dx;
                    const float power = -0.5f * (axx + co.z * dy * dy) - bx * dy;
                    if (power > 0.0f || power < co.w) continue;
                    const float G = exp(power), oG = a.w * G;
                    const float alpha = fmin(0.99f, oG);
                    if (alpha < 1.0f / 255.0f) continue;
                    const float om = 1.0f - alpha;
                    const float T = pT[k] / om; /* T before this Gaussian */
                    pT[k] = T;
                    const float d0 = pd0[k], d1 = pd1[k], d2 = pd2[k];
                    const float acc0 = pa0[k], acc1 = pa1[k], acc2 = pa2[k];
                    const float w = alpha * T;
                    s0 += w * d0;
                    s1 += w * d1;
                    s2 += w * d2;
                    /* dC/dalpha = T (c - acc), acc the colour behind per unit of T after it;
                     * dT_final/dalpha = -T_final / (1 - alpha) */
                    const float dA = T * ((c.x - acc0) * d0 + (c.y - acc1) * d1 + (c.z - acc2) * d2) - pTf[k] / om * pdT[k];
                    pa0[k] = alpha * c.x + om * acc0;
                    pa1[k] = alpha * c.y + om * acc1;
                    pa2[k] = alpha * c.z + om * acc2;
                    if (oG > 0.99f) continue; /* alpha clamped: no gradient through it */
                    s3 += G * dA;
                    const float dp = a.w * G * dA; /* dL/dpower */
                    s4 += dp * (-0.5f * dx * dx);
                    s5 += dp * (-dx * dy);
                    s6 += dp * (-0.5f * dy * dy);
                    s7 += dp * (-co.x * dx - co.y * dy);
                    s8 += dp * (-co.z * dy - co.y * dx);
                }
        }
        __global float *e = eg + (size_t)pos * EG;
        e[0] = s0; e[1] = s1; e[2] = s2; e[3] = s3; e[4] = s4; e[5] = s5; e[6] = s6; e[7] = s7; e[8] = s8;
    }
}

// ---------------------------------------------------------------------------
// each Gaussian's entries: slots off[i] .. off[i] + tiles[i] - 1 hold the sorted positions of
// its entries in the order of its tiles (row-major in its rectangle)

#define OFF_B 512 /* Gaussians per block of the offsets' scan */

/* Block b (one work-item): bsum[b] = its Gaussians' tiles. */
__kernel void splat_bwd_off_blocks(const int n, __global const uint *restrict tiles, __global uint *restrict bsum) {
    const int b = get_global_id(0), i0 = b * OFF_B;
    if (i0 >= n) return;
    const int i1 = min(n, i0 + OFF_B);
    uint s = 0;
    for (int i = i0; i < i1; i++) s += tiles[i];
    bsum[b] = s;
}

/* One work-item: bsum exclusive in place. */
__kernel void splat_bwd_off_top(const int nb, __global uint *restrict bsum) {
    if (get_global_id(0) != 0) return;
    uint s = 0;
    for (int b = 0; b < nb; b++) {
        const uint v = bsum[b];
        bsum[b] = s;
        s += v;
    }
}

/* Block b: off[i] = the tiles of the Gaussians before i. */
__kernel void splat_bwd_off(const int n, __global const uint *restrict tiles, __global const uint *restrict bsum,
                            __global uint *restrict off) {
    const int b = get_global_id(0), i0 = b * OFF_B;
    if (i0 >= n) return;
    const int i1 = min(n, i0 + OFF_B);
    uint s = bsum[b];
    for (int i = i0; i < i1; i++) {
        off[i] = s;
        s += tiles[i];
    }
}

/* Sorted position pos: slot[off[g] + (its tile's index in g's rectangle)] = pos (each slot
 * written once). dims: w, h, tiles_x, tiles_y. */
__kernel void splat_bwd_slots(const uint nkeys, __global const ulong *restrict keys, __global const uint *restrict vals,
                              __global const float4 *restrict g_xy, __global const int *restrict radii,
                              const int4 dims, __global const uint *restrict off, __global uint *restrict slot) {
    const uint pos = get_global_id(0);
    if (pos >= nkeys) return;
    const uint g = vals[pos], t = (uint)(keys[pos] >> 32);
    const float4 gx = g_xy[g];
    const float rad = (float)radii[g], gtx = (float)dims.z, gty = (float)dims.w;
    /* the forward's rectangle (splat_duplicate) */
    const int x0 = (int)fmin(fmax((gx.x - rad) / 16.0f, 0.0f), gtx), x1 = (int)fmin(fmax((gx.x + rad + 16.0f - 1.0f) / 16.0f, 0.0f), gtx);
    const int y0 = (int)fmin(fmax((gx.y - rad) / 16.0f, 0.0f), gty);
    const int ty = (int)(t / (uint)dims.z), tx = (int)t - ty * dims.z;
    slot[off[g] + (uint)((ty - y0) * (x1 - x0) + (tx - x0))] = pos;
}

/* cam, cpos, lim, dims as splat_project (kernels/splat.cl). Out: grads (planes of ld floats,
 * the layout of the parameters; every plane written, 0 for culled Gaussians and for SH
 * coefficients above deg), g2d[i] = |dL/d mean2D| in NDC units, vis[i] = radius > 0. */
__kernel void splat_project_bwd(const int n, const int ld, const int K, const int deg, __global const float *restrict P,
                                const float16 cam, const float4 cpos, const float4 lim, const int4 dims,
                                __global const float4 *restrict g_xy, __global const int *restrict radii,
                                __global const uint *restrict tiles, __global const uchar *restrict clamped,
                                __global const uint *restrict off, __global const uint *restrict slot,
                                __global const float *restrict eg,
                                __global float *restrict grads, __global float *restrict g2d,
                                __global uchar *restrict vis) {
    const int i = get_global_id(0);
    if (i >= n) return;
    const int np = PL_REST + 3 * K;
    if (!tiles[i]) {
        for (int q = 0; q < np; q++) grads[q * ld + i] = 0.0f;
        g2d[i] = 0.0f;
        vis[i] = 0;
        return;
    }
    /* its entries, in the order of its tiles */
    const float4 gx = g_xy[i];
    float s[EG];
    for (int k = 0; k < EG; k++) s[k] = 0.0f;
    const uint o = off[i], nt = tiles[i];
    for (uint q = 0; q < nt; q++) {
        const uint pos = slot[o + q];
        for (int k = 0; k < EG; k++) s[k] += eg[(size_t)pos * EG + k];
    }
    const float dmx = s[7], dmy = s[8];
    g2d[i] = sqrt((dmx * 0.5f * (float)dims.x) * (dmx * 0.5f * (float)dims.x) +
                  (dmy * 0.5f * (float)dims.y) * (dmy * 0.5f * (float)dims.y));
    vis[i] = radii[i] > 0;

#define PL(p) P[(p) * ld + i]
#define GR(p) grads[(p) * ld + i]
    const float x = PL(0), y = PL(1), z = PL(2);
    const float tx = cam.s0 * x + cam.s1 * y + cam.s2 * z + cam.s9;
    const float ty = cam.s3 * x + cam.s4 * y + cam.s5 * z + cam.sa;
    const float tz = cam.s6 * x + cam.s7 * y + cam.s8 * z + cam.sb;
    const float fx = cam.sc, fy = cam.sd;

    /* forward again: the covariance */
    const float s0 = exp(PL(PL_SCALE)), s1 = exp(PL(PL_SCALE + 1)), s2 = exp(PL(PL_SCALE + 2));
    const float rw = PL(PL_ROT), rx = PL(PL_ROT + 1), ry = PL(PL_ROT + 2), rz = PL(PL_ROT + 3);
    const float ql = sqrt(rw * rw + rx * rx + ry * ry + rz * rz);
    const float qw = rw / ql, qx = rx / ql, qy = ry / ql, qz = rz / ql;
    float R[3][3] = {{1.0f - 2.0f * (qy * qy + qz * qz), 2.0f * (qx * qy - qw * qz), 2.0f * (qx * qz + qw * qy)},
                     {2.0f * (qx * qy + qw * qz), 1.0f - 2.0f * (qx * qx + qz * qz), 2.0f * (qy * qz - qw * qx)},
                     {2.0f * (qx * qz - qw * qy), 2.0f * (qy * qz + qw * qx), 1.0f - 2.0f * (qx * qx + qy * qy)}};
    const float sc[3] = {s0, s1, s2};
    float M[3][3], V[3][3];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) M[a][b] = R[a][b] * sc[b];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) V[a][b] = M[a][0] * M[b][0] + M[a][1] * M[b][1] + M[a][2] * M[b][2];
    const float rtx = tx / tz, rty = ty / tz;
    const int clx = rtx < -lim.x || rtx > lim.y, cly = rty < -lim.z || rty > lim.w;
    const float txc = fmin(lim.y, fmax(-lim.x, rtx)) * tz, tyc = fmin(lim.w, fmax(-lim.z, rty)) * tz;
    const float j00 = fx / tz, j02 = -(fx * txc) / (tz * tz), j11 = fy / tz, j12 = -(fy * tyc) / (tz * tz);
    const float W[3][3] = {{cam.s0, cam.s1, cam.s2}, {cam.s3, cam.s4, cam.s5}, {cam.s6, cam.s7, cam.s8}};
    float Tm[2][3];
    for (int k = 0; k < 3; k++) {
        Tm[0][k] = j00 * W[0][k] + j02 * W[2][k];
        Tm[1][k] = j11 * W[1][k] + j12 * W[2][k];
    }
    float VT[2][3]; /* V T_a^T */
    for (int a = 0; a < 2; a++)
        for (int k = 0; k < 3; k++) VT[a][k] = V[k][0] * Tm[a][0] + V[k][1] * Tm[a][1] + V[k][2] * Tm[a][2];
    const float ca = Tm[0][0] * VT[0][0] + Tm[0][1] * VT[0][1] + Tm[0][2] * VT[0][2] + 0.3f;
    const float cb = Tm[0][0] * VT[1][0] + Tm[0][1] * VT[1][1] + Tm[0][2] * VT[1][2];
    const float cc = Tm[1][0] * VT[1][0] + Tm[1][1] * VT[1][1] + Tm[1][2] * VT[1][2] + 0.3f;

    /* conic (cc, -cb, ca) / det -> the 2D covariance */
    const float det = ca * cc - cb * cb, i2 = 1.0f / (det * det);
    const float dka = s[4], dkb = s[5], dkc = s[6];
    const float dca = i2 * (-cc * cc * dka + cb * cc * dkb - cb * cb * dkc);
    const float dcb = i2 * (2.0f * cb * cc * dka - (ca * cc + cb * cb) * dkb + 2.0f * ca * cb * dkc);
    const float dcc = i2 * (-cb * cb * dka + ca * cb * dkb - ca * ca * dkc);
    /* -> T (= J W) and V */
    float dT[2][3];
    for (int k = 0; k < 3; k++) {
        dT[0][k] = 2.0f * dca * VT[0][k] + dcb * VT[1][k];
        dT[1][k] = dcb * VT[0][k] + 2.0f * dcc * VT[1][k];
    }
    float dV[3][3]; /* symmetric part doubled: dL/dM = dV M */
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            dV[a][b] = 2.0f * dca * Tm[0][a] * Tm[0][b] + dcb * (Tm[0][a] * Tm[1][b] + Tm[1][a] * Tm[0][b]) +
                       2.0f * dcc * Tm[1][a] * Tm[1][b];
    const float dj00 = dT[0][0] * W[0][0] + dT[0][1] * W[0][1] + dT[0][2] * W[0][2];
    const float dj02 = dT[0][0] * W[2][0] + dT[0][1] * W[2][1] + dT[0][2] * W[2][2];
    const float dj11 = dT[1][0] * W[1][0] + dT[1][1] * W[1][1] + dT[1][2] * W[1][2];
    const float dj12 = dT[1][0] * W[2][0] + dT[1][1] * W[2][1] + dT[1][2] * W[2][2];
    const float tz2 = tz * tz, tz3 = tz2 * tz;
    /* j02 = -fx txc / tz^2 with txc = tx unclamped, = L tz clamped (no gradient through tx) */
    float dtx = dmx * fx / tz + (clx ? 0.0f : dj02 * (-fx / tz2));
    float dty = dmy * fy / tz + (cly ? 0.0f : dj12 * (-fy / tz2));
    float dtz = -dmx * fx * tx / tz2 - dmy * fy * ty / tz2 - dj00 * fx / tz2 - dj11 * fy / tz2 +
                dj02 * (clx ? fx * txc / tz3 : 2.0f * fx * txc / tz3) + dj12 * (cly ? fy * tyc / tz3 : 2.0f * fy * tyc / tz3);
    float gx3 = W[0][0] * dtx + W[1][0] * dty + W[2][0] * dtz;
    float gy3 = W[0][1] * dtx + W[1][1] * dty + W[2][1] * dtz;
    float gz3 = W[0][2] * dtx + W[1][2] * dty + W[2][2] * dtz;

    /* -> scale and rotation: M = R diag(s), dL/dM = dV M */
    float dR[3][3];
    float dsc[3] = {0.0f, 0.0f, 0.0f};
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            const float dM = dV[a][0] * M[0][b] + dV[a][1] * M[1][b] + dV[a][2] * M[2][b];
            dR[a][b] = dM * sc[b];
            dsc[b] += dM * R[a][b];
        }
    for (int k = 0; k < 3; k++) GR(PL_SCALE + k) = dsc[k] * sc[k];
    const float dqw = 2.0f * (-qz * dR[0][1] + qy * dR[0][2] + qz * dR[1][0] - qx * dR[1][2] - qy * dR[2][0] + qx * dR[2][1]);
    const float dqx = 2.0f * (qy * dR[0][1] + qz * dR[0][2] + qy * dR[1][0] - 2.0f * qx * dR[1][1] - qw * dR[1][2] +
                              qz * dR[2][0] + qw * dR[2][1] - 2.0f * qx * dR[2][2]);
    const float dqy = 2.0f * (-2.0f * qy * dR[0][0] + qx * dR[0][1] + qw * dR[0][2] + qx * dR[1][0] + qz * dR[1][2] -
                              qw * dR[2][0] + qz * dR[2][1] - 2.0f * qy * dR[2][2]);
    const float dqz = 2.0f * (-2.0f * qz * dR[0][0] - qw * dR[0][1] + qx * dR[0][2] + qw * dR[1][0] - 2.0f * qz * dR[1][1] +
                              qy * dR[1][2] + qx * dR[2][0] + qy * dR[2][1]);
    const float qd = qw * dqw + qx * dqx + qy * dqy + qz * dqz;
    GR(PL_ROT) = (dqw - qw * qd) / ql;
    GR(PL_ROT + 1) = (dqx - qx * qd) / ql;
    GR(PL_ROT + 2) = (dqy - qy * qd) / ql;
    GR(PL_ROT + 3) = (dqz - qz * qd) / ql;

    /* opacity: sigmoid */
    const float op = gx.w;
    GR(PL_OPACITY) = s[3] * op * (1.0f - op);

    /* colour: SH at d = normalise(xyz - centre); no gradient through a clamped channel */
    float ex = x - cpos.x, ey = y - cpos.y, ez = z - cpos.z;
    const float dl = sqrt(ex * ex + ey * ey + ez * ez);
    const float X = ex / dl, Y = ey / dl, Z = ez / dl;
    const float xx = X * X, yy = Y * Y, zz = Z * Z, xy = X * Y, yz = Y * Z, xz = X * Z;
    const float b[16] = {0.28209479177387814f, -0.4886025119029199f * Y, 0.4886025119029199f * Z,
                         -0.4886025119029199f * X, 1.0925484305920792f * xy, -1.0925484305920792f * yz,
                         0.31539156525252005f * (2.0f * zz - xx - yy), -1.0925484305920792f * xz,
                         0.5462742152960396f * (xx - yy), -0.5900435899266435f * Y * (3.0f * xx - yy),
                         2.890611442640554f * xy * Z, -0.4570457994644658f * Y * (4.0f * zz - xx - yy),
                         0.3731763325901154f * Z * (2.0f * zz - 3.0f * xx - 3.0f * yy),
                         -0.4570457994644658f * X * (4.0f * zz - xx - yy), 1.445305721320277f * Z * (xx - yy),
                         -0.5900435899266435f * X * (xx - 3.0f * yy)};
    /* d b_k / d (X, Y, Z) */
    const float C1 = 0.4886025119029199f, C2a = 1.0925484305920792f, C2c = 0.31539156525252005f,
                C2e = 0.5462742152960396f, C3a = -0.5900435899266435f, C3b = 2.890611442640554f,
                C3c = -0.4570457994644658f, C3d = 0.3731763325901154f, C3f = 1.445305721320277f;
    const float db[16][3] = {{0.0f, 0.0f, 0.0f},
                             {0.0f, -C1, 0.0f},
                             {0.0f, 0.0f, C1},
                             {-C1, 0.0f, 0.0f},
                             {C2a * Y, C2a * X, 0.0f},
                             {0.0f, -C2a * Z, -C2a * Y},
                             {-2.0f * C2c * X, -2.0f * C2c * Y, 4.0f * C2c * Z},
                             {-C2a * Z, 0.0f, -C2a * X},
                             {2.0f * C2e * X, -2.0f * C2e * Y, 0.0f},
                             {6.0f * C3a * xy, C3a * (3.0f * xx - 3.0f * yy), 0.0f},
                             {C3b * yz, C3b * xz, C3b * xy},
                             {-2.0f * C3c * xy, C3c * (4.0f * zz - xx - 3.0f * yy), 8.0f * C3c * yz},
                             {-6.0f * C3d * xz, -6.0f * C3d * yz, C3d * (6.0f * zz - 3.0f * xx - 3.0f * yy)},
                             {C3c * (4.0f * zz - 3.0f * xx - yy), -2.0f * C3c * xy, 8.0f * C3c * xz},
                             {2.0f * C3f * xz, -2.0f * C3f * yz, C3f * (xx - yy)},
                             {C3a * (3.0f * xx - 3.0f * yy), -6.0f * C3a * xy, 0.0f}};
    const int nb = (deg + 1) * (deg + 1);
    const uint cl = clamped[i];
    float dX = 0.0f, dY = 0.0f, dZ = 0.0f;
    for (int c = 0; c < 3; c++) {
        const float dv = ((cl >> c) & 1) ? 0.0f : s[c];
        GR(3 + c) = b[0] * dv;
        for (int k = 1; k <= K; k++) {
            const float sh = PL(PL_REST + c * K + k - 1);
            GR(PL_REST + c * K + k - 1) = k < nb ? b[k] * dv : 0.0f;
            if (k < nb) {
                dX += dv * sh * db[k][0];
                dY += dv * sh * db[k][1];
                dZ += dv * sh * db[k][2];
            }
        }
    }
    const float dd = X * dX + Y * dY + Z * dZ;
    gx3 += (dX - X * dd) / dl;
    gy3 += (dY - Y * dd) / dl;
    gz3 += (dZ - Z * dd) / dl;
    GR(0) = gx3;
    GR(1) = gy3;
    GR(2) = gz3;
#undef PL
#undef GR
}
