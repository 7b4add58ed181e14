/* adam.cl - Adam over a flat parameter blob (PyTorch torch.optim.Adam, no weight
 * decay, no amsgrad), then the gradient is zeroed for the next step:
 *   m = b1 m + (1-b1) g;  v = b2 v + (1-b2) g g
 *   p = p - step_size * (m / (sqrt(v) / sqrt(1 - b2^t) + eps)),  step_size = lr / (1 - b1^t)
 * (eps outside the square root of the bias-corrected v, as PyTorch). The bias
 * corrections and the learning-rate schedule are computed on the host (op_adam). */
#pragma OPENCL FP_CONTRACT OFF

__kernel void adam_f32(__global float *p, __global float *g, __global float *m, __global float *v,
                       const float step_size, const float bc2_sqrt, const float b1, const float omb1,
                       const float b2, const float omb2, const float eps, const uint n) {
    uint i = get_global_id(0);
    if (i >= n) return;
    float gi = g[i];
    float mi = m[i] * b1 + omb1 * gi;
    float vi = v[i] * b2 + omb2 * gi * gi;
    float den = sqrt(vi) / bc2_sqrt + eps;
    p[i] = p[i] + (-step_size) * (mi / den);
    m[i] = mi;
    v[i] = vi;
    g[i] = 0.0f;
}
