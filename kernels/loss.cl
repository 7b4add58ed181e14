/* loss.cl - mean squared error of the rendered colours and its gradient, with a
 * fixed-order reduction (no atomics): each work-group sums a grid-strided share
 * of the elements into partial[group] by a tree in local memory; the host adds
 * the partials in order (op_mse). Same inputs, same launch: same bits. */
#pragma OPENCL FP_CONTRACT OFF

#ifndef LOSS_WG
#define LOSS_WG 64 /* work-group size; a power of two */
#endif

/* partial[group] = sum of (pred[i] - target[i])^2 over i = gid, gid + gsize, ... < n;
 * dpred[i] = gscale * (pred[i] - target[i]) when want_grad (dpred may alias pred). */
__kernel __attribute__((reqd_work_group_size(LOSS_WG, 1, 1)))
void mse_partial(__global const float *pred, __global const float *target, __global float *dpred,
                 __global float *partial, const uint n, const float gscale, const int want_grad) {
    __local float acc[LOSS_WG];
    const uint lid = get_local_id(0), stride = (uint)get_global_size(0);
    float s = 0.0f;
    for (uint i = (uint)get_global_id(0); i < n; i += stride) {
        float e = pred[i] - target[i];
        s += e * e;
        if (want_grad) dpred[i] = gscale * e;
    }
    acc[lid] = s;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint h = LOSS_WG / 2; h > 0; h >>= 1) {
        if (lid < h) acc[lid] += acc[lid + h];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (lid == 0) partial[get_group_id(0)] = acc[0];
}
