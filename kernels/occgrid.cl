/* occgrid.cl - the fast mode's occupancy grid (instant-ngp's density grid, one
 * cascade), ray marching through it, and the integer prefix sums that compact
 * samples and rays (deterministic: integer adds in a fixed order).
 *
 * Grid: G^3 cells over the scene box, cell (x, y, z) at x + y*G + z*G^2; occ[cell]
 * is an optical thickness (density * step), bits[cell/32] bit cell%32 says occupied.
 * Update (host: every 16 steps): occ_points places one jittered point in each chosen
 * cell, the density net evaluates it, occ_splat keeps the largest value per cell
 * (integer atomic_max on the float's bits: the values are >= 0), occ_ema sets
 * occ = max(decay*occ, new), occ_bits marks occ > min(thresh, mean(occ)).
 *
 * Marching: a ray (o, d) with near/far (along d) gives the distances
 * [s0, s1] = [near|d|, far|d|] clipped to the box along dn = d/|d|; step k sits at
 * s = s0 + (k + j)*dt, j the ray's jitter (U[0,1) when training, 0.5 otherwise).
 * Occupied steps become samples. From a step in an empty cell the ray walks the
 * cells (march_dda: a 3-D DDA, a few compares a cell) to the next occupied one and
 * goes on from the step before its entry face: the samples of testing every step.
 * Samples (sorted by ray, then k) carry
 * their ray, k, s and the point in the unit cube.
 *
 * Unbounded scenes (contract = 1, nerfacto's scene contraction with the L-inf norm):
 * the box is the inner region; y = 2u - 1 in [-1, 1]^3 inside it, and outside
 * y -> (2 - 1/|y|) y/|y| (|y| = max |y_a|), so all of space maps into [-2, 2]^3 and
 * the unit cube of the grids is x = (y + 2)/4 (the box is its middle half). The
 * range is [near|d|, max(far|d|, far_min)], not clipped to the box. Exponential stepping (cone = ln(1 + c)
 * > 0, c instant-ngp's cone_angle): a step is max(dt, cone*s) long, i.e. uniform up
 * to s_b = max(s0, dt/cone), then geometric: s(u) = s_b exp((u - k_b) cone) for
 * u = k + j > k_b = (s_b - s0)/dt. The compositing kernels take the same step length
 * max(dt, cone*s) per sample (cone = 0: the constant dt). In the inner region the ray
 * walks the empty cells as in a bounded scene, outside it goes one step at a time. */
#pragma OPENCL FP_CONTRACT OFF

#ifndef SCAN_B
#define SCAN_B 256 /* elements per scan block */
#endif
#define K_END 0xffffffffu

// ---------------------------------------------------------------------------
// prefix sums (exclusive; out[n] = total), three launches:
//   scan_blocks: bsum[b] = sum of block b;  scan_top: exclusive scan of bsum (one
//   work-item), bsum[nb] = total;  scan_final: out[i] within each block.
__kernel void scan_blocks(const uint n, __global const uint *restrict in, __global uint *restrict bsum) {
    uint b = get_global_id(0), i0 = b * SCAN_B;
    if (i0 >= n && !(b == 0 && n == 0)) return;
    uint i1 = min(n, i0 + SCAN_B), s = 0;
    for (uint i = i0; i < i1; i++) s += in[i];
    bsum[b] = s;
}

__kernel void scan_top(const uint nb, __global uint *restrict bsum) {
    if (get_global_id(0) != 0) return;
    uint s = 0;
    for (uint b = 0; b < nb; b++) {
        uint v = bsum[b];
        bsum[b] = s;
        s += v;
    }
    bsum[nb] = s;
}

__kernel void scan_final(const uint n, __global const uint *restrict in, __global const uint *restrict bsum,
                         __global uint *restrict out) {
    uint b = get_global_id(0), i0 = b * SCAN_B;
    if (i0 >= n && !(b == 0 && n == 0)) return;
    uint i1 = min(n, i0 + SCAN_B), s = bsum[b];
    for (uint i = i0; i < i1; i++) {
        out[i] = s;
        s += in[i];
    }
    if (i1 == n) out[n] = s;
}

// p[first + i] = v for i < n (a kernel rather than clEnqueueFillBuffer, whose
// fills Oclgrind's uninitialised-value tracking mishandles)
__kernel void fill_u32(const uint n, const uint v, __global uint *restrict p, const uint first) {
    uint i = get_global_id(0);
    if (i < n) p[first + i] = v;
}

// out[offs[i]] = in[i] where flag[i] (in: NULL-free list; offs from the scan of flag)
__kernel void compact_u32(const uint n, __global const uint *restrict flag, __global const uint *restrict offs,
                          __global const uint *restrict in, __global uint *restrict out) {
    uint i = get_global_id(0);
    if (i >= n) return;
    if (flag[i]) out[offs[i]] = in[i];
}

// ---------------------------------------------------------------------------
// marching
typedef struct MarchRay {
    float3 u0, du;   /* box-unit point at s = 0 and its change per unit s */
    float s0, s1, j; /* distance range and jitter */
    float sb, kb;    /* exponential stepping: where it starts (distance, step) */
} MarchRay;

inline MarchRay march_ray(uint r, __global const float *o, __global const float *d, __global const float *near,
                          __global const float *far, float4 bmin, float4 bmax, uint seed, uint stream, uint jitter,
                          uint contract, float dt, float cone, float far_min) {
    MarchRay m;
    float3 ro = (float3)(o[3 * r], o[3 * r + 1], o[3 * r + 2]);
    float3 rd = (float3)(d[3 * r], d[3 * r + 1], d[3 * r + 2]);
    float len = sqrt(rd.x * rd.x + rd.y * rd.y + rd.z * rd.z);
    float3 dn = rd / len;
    float3 lo = bmin.xyz, hi = bmax.xyz;
    float3 inv = 1.0f / (hi - lo);
    float3 ta = (lo - ro) / dn, tb = (hi - ro) / dn; /* +-inf on a zero component */
    float3 tmin = fmin(ta, tb), tmax = fmax(ta, tb);
    float s_in = fmax(fmax(tmin.x, tmin.y), tmin.z), s_out = fmin(fmin(tmax.x, tmax.y), tmax.z);
    m.s0 = contract ? near[r] * len : fmax(near[r] * len, s_in);
    m.s1 = contract ? fmax(far[r] * len, far_min) : fmin(far[r] * len, s_out);
    m.u0 = (ro - lo) * inv;
    m.du = dn * inv;
    m.j = jitter ? cn_rng_uniform(seed, stream, r) : 0.5f;
    m.sb = cone > 0.0f ? fmax(m.s0, dt / cone) : INFINITY;
    m.kb = cone > 0.0f ? (m.sb - m.s0) / dt : INFINITY;
    return m;
}

/* The distance of step position u = k + j, and the step position of a distance. */
inline float march_s(const MarchRay *m, float u, float dt, float cone) {
    return u <= m->kb ? m->s0 + u * dt : m->sb * exp((u - m->kb) * cone);
}
inline float march_u(const MarchRay *m, float s, float dt, float cone) {
    return s <= m->sb ? (s - m->s0) / dt : m->kb + log(s / m->sb) / cone;
}

/* The grids' unit-cube point of box-unit point u (contract: scene contraction).
 * Scalar code: Oclgrind's uninitialised-value plugin crashes on this in float3. */
inline float3 march_x(float3 u, uint contract) {
    if (!contract) return u;
    float yx = 2.0f * u.x - 1.0f, yy = 2.0f * u.y - 1.0f, yz = 2.0f * u.z - 1.0f;
    float n = fmax(fmax(fabs(yx), fabs(yy)), fabs(yz));
    float f = n > 1.0f ? (2.0f - 1.0f / n) / n : 1.0f;
    return (float3)((yx * f + 2.0f) * 0.25f, (yy * f + 2.0f) * 0.25f, (yz * f + 2.0f) * 0.25f);
}

inline uint cell_of(float3 u, uint G) {
    float g = (float)G;
    uint cx = min((uint)(fmax(u.x, 0.0f) * g), G - 1), cy = min((uint)(fmax(u.y, 0.0f) * g), G - 1),
         cz = min((uint)(fmax(u.z, 0.0f) * g), G - 1);
    return cx + cy * G + cz * G * G;
}

/* From step k, in an empty cell (contracted: of the inner region, x in [1/4, 3/4)^3,
 * where u = 2x - 1/2 is linear), the cells along the ray (a 3-D DDA, Amanatides and
 * Woo: the distances to the cell's faces, then one cell's length more per crossing, no
 * division) up to the first occupied one; returns the step before that cell's entry
 * face, which is tested again (a step that rounding places in the occupied cell is
 * taken, as testing every step would take it), and at least k + 1. When the ray leaves
 * the grid (contracted: the inner region) or reaches s1 first: the first step past that
 * face. An empty cell costs a few compares instead of a step's chain of divisions. */
inline uint march_dda(const MarchRay *m, float3 u, float3 x, float s, uint k, uint G,
                      __global const uint *restrict bits, float dt, float cone, uint contract) {
    float g = (float)G, a = contract ? 2.0f : 1.0f, b = contract ? -0.5f : 0.0f;
    int lo = contract ? (int)(G / 4u) : 0, hi = contract ? (int)(3u * G / 4u) : (int)G;
    /* the cell as cell_of() finds it (scalar code: Oclgrind's uninitialised-value plugin
     * crashes on the float3 form) */
    int cx = (int)min((uint)(fmax(x.x, 0.0f) * g), G - 1u), cy = (int)min((uint)(fmax(x.y, 0.0f) * g), G - 1u),
        cz = (int)min((uint)(fmax(x.z, 0.0f) * g), G - 1u);
    int sx = m->du.x > 0.0f ? 1 : -1, sy = m->du.y > 0.0f ? 1 : -1, sz = m->du.z > 0.0f ? 1 : -1;
    float nx = (float)(sx > 0 ? cx + 1 : cx) / g, ny = (float)(sy > 0 ? cy + 1 : cy) / g,
          nz = (float)(sz > 0 ? cz + 1 : cz) / g;
    if (contract) { nx = a * nx + b; ny = a * ny + b; nz = a * nz + b; }
    float tx = m->du.x != 0.0f ? (nx - u.x) / m->du.x : INFINITY;
    float ty = m->du.y != 0.0f ? (ny - u.y) / m->du.y : INFINITY;
    float tz = m->du.z != 0.0f ? (nz - u.z) / m->du.z : INFINITY;
    float dx = m->du.x != 0.0f ? a / (g * fabs(m->du.x)) : INFINITY;
    float dy = m->du.y != 0.0f ? a / (g * fabs(m->du.y)) : INFINITY;
    float dz = m->du.z != 0.0f ? a / (g * fabs(m->du.z)) : INFINITY;
    float se = s;
    uint hit = 0;
    for (int it = 0; it < 3 * (hi - lo) + 3; it++) {
        if (tx <= ty && tx <= tz) {
            se = s + tx; cx += sx; tx += dx;
            if (cx < lo || cx >= hi) break;
        } else if (ty <= tz) {
            se = s + ty; cy += sy; ty += dy;
            if (cy < lo || cy >= hi) break;
        } else {
            se = s + tz; cz += sz; tz += dz;
            if (cz < lo || cz >= hi) break;
        }
        if (!(se < m->s1)) break;
        uint ci = (uint)cx + ((uint)cy + (uint)cz * G) * G;
        if ((bits[ci >> 5] >> (ci & 31u)) & 1u) { hit = 1; break; }
    }
    float kf = ceil(march_u(m, se, dt, cone) - m->j) - (hit ? 1.0f : 0.0f);
    uint kn = kf < 4.0e9f ? (uint)fmax(kf, 0.0f) : K_END;
    return max(k + 1, kn);
}

/* One marching pass over the rays r = alive[i] (use_alive) or ray_base + i:
 * starting at step kpos[r] (0 when !use_kpos), emit at most maxemit occupied steps
 * with k < kstop[r] (no bound when !use_kstop). write == 0: cnt[i] = the count.
 * write == 1: sample offs[i] + e gets ray r, its k, s and unit-cube point (x01 rows
 * 0..2, leading dim ld); kpos[r] (use_kpos) becomes the step after the last sample
 * emitted, or K_END when the ray left the box (or reached kstop).
 * write == 2 (slots): as 1 at slot_base + i*maxemit + e, cnt[i] = the count, and the
 * slots left over get the cube's centre (so that every slot holds a valid point). */
__kernel void march(const uint n, __global const uint *restrict alive, const uint use_alive, const uint ray_base,
                    __global const float *restrict o, __global const float *restrict d,
                    __global const float *restrict near, __global const float *restrict far, const float4 bmin,
                    const float4 bmax, const uint G, __global const uint *restrict bits, const float dt,
                    const float cone, const uint contract, const float far_min, const uint seed, const uint stream,
                    const uint jitter, __global uint *restrict kpos,
                    const uint use_kpos, __global const uint *restrict kstop, const uint use_kstop,
                    const uint maxemit, const uint write, const uint slot_base, __global uint *restrict cnt,
                    __global uint *restrict samp_ray, __global uint *restrict samp_k,
                    __global float *restrict samp_s, __global float *restrict x01, const uint ld) {
    uint i = get_global_id(0);
    if (i >= n) return;
    uint r = use_alive ? alive[i] : ray_base + i;
    MarchRay m = march_ray(r, o, d, near, far, bmin, bmax, seed, stream, jitter, contract, dt, cone, far_min);
    uint k = use_kpos ? kpos[r] : 0u;
    uint kend = use_kstop ? kstop[r] : K_END;
    uint e = 0, base = write == 1 ? cnt[i] : write == 2 ? slot_base + i * maxemit : 0u;
    while (e < maxemit) {
        if (k >= kend) { k = K_END; break; }
        float s = march_s(&m, (float)k + m.j, dt, cone);
        if (!(s < m.s1)) { k = K_END; break; }
        float3 u = m.u0 + s * m.du, x = march_x(u, contract);
        uint ci = cell_of(x, G);
        if ((bits[ci >> 5] >> (ci & 31u)) & 1u) {
            if (write) {
                uint q = base + e;
                samp_ray[q] = r;
                samp_k[q] = k;
                samp_s[q] = s;
                float3 uc = clamp(x, 0.0f, 1.0f);
                x01[q] = uc.x; x01[ld + q] = uc.y; x01[2 * ld + q] = uc.z;
            }
            e++;
            k++;
        } else if (!contract || (x.x >= 0.25f && x.x < 0.75f && x.y >= 0.25f && x.y < 0.75f && x.z >= 0.25f &&
                                 x.z < 0.75f)) {
            k = march_dda(&m, u, x, s, k, G, bits, dt, cone, contract);
        } else {
            k++; /* contracted, outside the inner region: one step at a time */
        }
    }
    if (write) {
        if (use_kpos) kpos[r] = k;
    }
    if (write != 1) cnt[i] = e;
    if (write == 2)
        for (uint q = base + e; q < base + maxemit; q++) {
            samp_ray[q] = r;
            samp_k[q] = K_END;
            samp_s[q] = 0.0f;
            x01[q] = 0.5f; x01[ld + q] = 0.5f; x01[2 * ld + q] = 0.5f;
        }
}

/* After a density-only round: ray r = alive[i] absorbs its samples [slot_base + offs[i],
 * slot_base + offs[i+1])
 * (slot > 0: [slot_base + i*slot, + offs[i]), offs holding the counts; then with
 * write_j, samp_j of each of the ray's slots = the sample's index in its ray when it
 * was taken, else K_END)
 * (raw log-density raw[q]) into T[r] while T >= thresh and live[r] < cap; the first
 * sample it refuses sets kstop[r] = that sample's k and ends the ray; a ray that ran
 * out of steps ends with kstop = K_END, one that reached the limit with kstop = kpos.
 * flag[i] = 1 for rays still marching.
 * min_w > 0 (renders, with write_j): a taken sample's weight w = T (1 - exp(-sigma dt))
 * goes to acc_a[r] and w s to acc_d[r] (every taken sample); it is skipped (samp_j =
 * K_END, not coloured) while the ray's skipped weight acc_s[r] + w stays below min_w,
 * else it gets the index ncol[r]++ and w_out[q] = w. */
__kernel void march_absorb(const uint n, __global const uint *restrict alive, __global const uint *restrict offs,
                           const uint slot, const uint slot_base, __global const uint *restrict samp_k,
                           __global const float *restrict raw, const uint write_j, __global uint *restrict samp_j,
                           __global const float *restrict samp_s, const float dt, const float cone,
                           const float thresh, const uint cap,
                           __global const uint *restrict kpos, __global float *restrict T,
                           __global uint *restrict live, __global uint *restrict kstop,
                           __global uint *restrict flag, const float min_w, __global uint *restrict ncol,
                           __global float *restrict acc_a, __global float *restrict acc_d,
                           __global float *restrict acc_s, __global float *restrict w_out) {
    uint i = get_global_id(0);
    if (i >= n) return;
    uint r = alive[i];
    float t = T[r];
    uint nl = live[r], done = 0, ks = K_END;
    uint q0 = slot ? slot_base + i * slot : slot_base + offs[i];
    uint q1 = slot ? q0 + offs[i] : slot_base + offs[i + 1], q = q0;
    int wts = min_w > 0.0f && write_j;
    uint nc = wts ? ncol[r] : 0u;
    float A = wts ? acc_a[r] : 0.0f, D = wts ? acc_d[r] : 0.0f, S = wts ? acc_s[r] : 0.0f;
    for (; q < q1; q++) {
        if (t < thresh || nl >= cap) { ks = samp_k[q]; done = 1; break; }
        float sigma = exp(fmin(raw[q], 80.0f));
        float e = exp(-sigma * fmax(dt, cone * samp_s[q]));
        if (wts) {
            float w = t * (1.0f - e);
            A += w;
            D += w * samp_s[q];
            if (S + w < min_w) { S += w; samp_j[q] = K_END; }
            else { samp_j[q] = nc++; w_out[q] = w; }
        } else if (write_j) samp_j[q] = nl;
        t *= e;
        nl++;
    }
    if (wts) { ncol[r] = nc; acc_a[r] = A; acc_d[r] = D; acc_s[r] = S; }
    if (write_j)
        for (uint qe = slot ? q0 + slot : q1; q < qe; q++) samp_j[q] = K_END;
    if (!done) {
        if (kpos[r] == K_END) { done = 1; ks = K_END; }
        else if (t < thresh || nl >= cap) { done = 1; ks = kpos[r]; }
    }
    T[r] = t;
    live[r] = nl;
    if (done) kstop[r] = ks;
    flag[i] = done ? 0u : 1u;
}

/* Slots to a dense sample list: slot j of ray i (j < cnt[i]) goes to out_base + offs[i] + j;
 * ray, k, s and the point. One work-item per ray. */
__kernel void compact_slots(const uint n, const uint slot, const uint out_base, __global const uint *restrict cnt,
                            __global const uint *restrict offs, __global const uint *restrict ray_in,
                            __global const uint *restrict k_in, __global const float *restrict s_in,
                            __global const float *restrict x_in, const uint ld_in, __global uint *restrict ray_out,
                            __global uint *restrict k_out, __global float *restrict s_out,
                            __global float *restrict x_out, const uint ld_out) {
    uint i = get_global_id(0);
    if (i >= n) return;
    uint c = min(cnt[i], slot), q0 = i * slot, d0 = out_base + offs[i];
    for (uint j = 0; j < c; j++) {
        uint q = q0 + j, d = d0 + j;
        ray_out[d] = ray_in[q];
        k_out[d] = k_in[q];
        s_out[d] = s_in[q];
        x_out[d] = x_in[q]; x_out[ld_out + d] = x_in[ld_in + q]; x_out[2 * ld_out + d] = x_in[2 * ld_in + q];
    }
}

/* The samples that pass A kept (samp_j[q] != K_END, ray_base <= ray < ray_base + nrays)
 * to their places in the per-ray segments: offs[ray - ray_base] + samp_j[q]; ray, s,
 * the point and the 2L hash-grid features (rows of leading dim ld_in -> ld_out). */
__kernel void gather_live(const uint n, const uint ray_base, const uint nrays, const uint nenc,
                          __global const uint *restrict samp_j,
                          __global const uint *restrict ray_in, __global const float *restrict s_in,
                          __global const float *restrict x_in, __global const float *restrict enc_in, const uint ld_in,
                          __global const uint *restrict offs, __global uint *restrict ray_out,
                          __global float *restrict s_out, __global float *restrict x_out,
                          __global float *restrict enc_out, const uint ld_out) {
    uint q = get_global_id(0);
    if (q >= n) return;
    uint j = samp_j[q], r = ray_in[q];
    if (j == K_END || r < ray_base || r - ray_base >= nrays) return;
    uint d = offs[r - ray_base] + j;
    ray_out[d] = r;
    s_out[d] = s_in[q];
    for (uint a = 0; a < 3; a++) x_out[a * ld_out + d] = x_in[a * ld_in + q];
    for (uint f = 0; f < nenc; f++) enc_out[f * ld_out + d] = enc_in[f * ld_in + q];
}

/* Renders (render_store): where the kept samples of the rays are, not the samples
 * themselves: idx[offs[ray - ray_base] + samp_j[q]] = q for the rows q < n with samp_j[q]
 * != K_END and ray_base <= ray_in[q] < ray_base + nrays (gather_live's selection and
 * destinations; the colour net then runs over the store's rows in place and the
 * compositing reads each ray's samples through idx, in their order). */
__kernel void live_index(const uint n, const uint ray_base, const uint nrays, __global const uint *restrict samp_j,
                         __global const uint *restrict ray_in, __global const uint *restrict offs,
                         __global uint *restrict idx) {
    uint q = get_global_id(0);
    if (q >= n) return;
    uint j = samp_j[q], r = ray_in[q];
    if (j == K_END || r < ray_base || r - ray_base >= nrays) return;
    idx[offs[r - ray_base] + j] = q;
}

// ---------------------------------------------------------------------------
// occupancy grid update
/* G = 2^lg. mode 0: cell (base + i) mod G^3; 1: a uniformly random cell; 2: a random cell of the
 * occupied list (list[0..*nocc), uniform when empty). Writes cell[i] and a
 * uniformly jittered point of it into x01 (3 x ld). */
__kernel void occ_points(const uint n, const uint mode, const uint base, const uint seed, const uint stream,
                         const uint G, const uint lg, __global const uint *restrict list,
                         __global const uint *restrict nocc,
                         __global uint *restrict cell, __global float *restrict x01, const uint ld) {
    uint i = get_global_id(0);
    if (i >= n) return;
    uint ncell = G * G * G, c;
    if (mode == 0) c = (base + i) & (ncell - 1u); /* ncell is a power of two */
    else {
        uint u = cn_rng_u32(seed, stream, i);
        uint m = mode == 2 ? nocc[0] : 0u;
        c = m > 0 ? list[mul_hi(u, m)] : mul_hi(u, ncell);
    }
    cell[i] = c;
    uint cx = c & (G - 1u), cy = (c >> lg) & (G - 1u), cz = c >> (2u * lg);
    float g = (float)G;
    x01[i] = ((float)cx + cn_rng_uniform(seed, stream + 1u, 3 * i)) / g;
    x01[ld + i] = ((float)cy + cn_rng_uniform(seed, stream + 1u, 3 * i + 1)) / g;
    x01[2 * ld + i] = ((float)cz + cn_rng_uniform(seed, stream + 1u, 3 * i + 2)) / g;
}

// tmp[cell[i]] = max(tmp, 1 + bits of exp(raw[i]) * dt) (float bits order as the
// values, which are >= 0, do; 0 stays "no new value")
__kernel void occ_splat(const uint n, __global const uint *restrict cell, __global const float *restrict raw,
                        const float dt, __global uint *tmp) {
    uint i = get_global_id(0);
    if (i >= n) return;
    float v = fmin(exp(fmin(raw[i], 80.0f)) * dt, 1e30f);
    if (!(v >= 0.0f)) v = 0.0f;
    atomic_max(tmp + cell[i], as_uint(v) + 1u);
}

// a new value v: occ = max(decay*occ, v), or v for a cell never measured (occ < 0);
// none: occ = decay*occ (unmeasured cells stay so); tmp = 0
__kernel void occ_ema(const uint n, __global float *restrict occ, __global uint *restrict tmp, const float decay) {
    uint i = get_global_id(0);
    if (i >= n) return;
    uint t = tmp[i];
    float o = occ[i];
    if (t) {
        float v = as_float(t - 1u);
        occ[i] = o < 0.0f ? v : fmax(o * decay, v);
    } else {
        occ[i] = o < 0.0f ? o : o * decay;
    }
    tmp[i] = 0u;
}

// float sums: fsum_blocks (SCAN_B elements a block, in order), then fsum_top (one work-item)
__kernel void fsum_blocks(const uint n, __global const float *restrict in, __global float *restrict bsum) {
    uint b = get_global_id(0), i0 = b * SCAN_B;
    if (i0 >= n) return;
    uint i1 = min(n, i0 + SCAN_B);
    float s = 0.0f;
    for (uint i = i0; i < i1; i++) s += in[i];
    bsum[b] = s;
}

__kernel void fsum_top(const uint nb, __global const float *restrict bsum, __global float *restrict out) {
    if (get_global_id(0) != 0) return;
    float s = 0.0f;
    for (uint b = 0; b < nb; b++) s += bsum[b];
    out[0] = s;
}

// bits of cells 32w..32w+31: occ > min(thresh, sum[0] * inv_n) or never measured
// (occ < 0: a fresh grid, and those a large grid's warm-up has not reached yet), or
// all set while the grid is empty (sum[0] == 0: checkpoints before the unmeasured
// mark); cnt[w] = popcount
__kernel void occ_bits(const uint nwords, __global const float *restrict occ, __global const float *restrict sum,
                       const float inv_n, const float thresh, __global uint *restrict bits,
                       __global uint *restrict cnt) {
    uint w = get_global_id(0);
    if (w >= nwords) return;
    float t = fmin(thresh, sum[0] * inv_n);
    uint b = 0;
    for (uint k = 0; k < 32; k++)
        if (occ[32 * w + k] > t || occ[32 * w + k] < 0.0f) b |= 1u << k;
    if (sum[0] == 0.0f) b = 0xffffffffu;
    bits[w] = b;
    cnt[w] = popcount(b);
}

// list[offs[w] + j] = the j-th occupied cell of word w
__kernel void occ_list(const uint nwords, __global const uint *restrict bits, __global const uint *restrict offs,
                       __global uint *restrict list) {
    uint w = get_global_id(0);
    if (w >= nwords) return;
    uint b = bits[w], q = offs[w];
    for (uint k = 0; k < 32; k++)
        if ((b >> k) & 1u) list[q++] = 32 * w + k;
}
