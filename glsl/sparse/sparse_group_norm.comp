#version 450
// Per-sample GroupNorm of sparse features (LAS OctreeGroupNorm): for sample b with n_b rows at
// this depth and group g of Cg = C / G contiguous channels,
//   inv = 1 / (n_b * Cg + 1e-5)            (ocnn's eps inside the count)
//   mean = inv * sum x,  var = inv * sum (x - mean)^2   (two passes, f32)
//   y = ((x - mean) * (1 / sqrt(var + EPS))) * gamma[c] + beta[c], then SiLU in the silu variant.
// Rows of one sample are contiguous; sample b starts after the rows of samples < b (counts
// from the structure build). Input channels [0, C1) come from x, [C1, C) from x2 (the skip
// concat, no copy). One workgroup per (sample, group).
// @variant plain
// @variant silu APPLY_SILU
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;  // power of two
layout(constant_id = 1) const uint C = 1;
layout(constant_id = 2) const uint C1 = 1;
layout(constant_id = 3) const uint G = 1;
layout(constant_id = 4) const float EPS = 1e-5;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) readonly buffer X2 { float data[]; } x2;
layout(set = 0, binding = 2) readonly buffer Gamma { float data[]; } gamma;
layout(set = 0, binding = 3) readonly buffer Beta { float data[]; } beta;
layout(set = 0, binding = 4) readonly buffer SampleCount { uint data[]; } sample_count;
layout(set = 0, binding = 5) writeonly buffer Dst { float data[]; } dst;

shared float partial[WG];

float workgroup_sum(float v) {
    const uint t = gl_LocalInvocationID.x;
    partial[t] = v;
    barrier();
    for (uint stride = WG / 2; stride > 0; stride /= 2) {
        if (t < stride) {
            partial[t] += partial[t + stride];
        }
        barrier();
    }
    const float total = partial[0];
    barrier();
    return total;
}

float load(uint r, uint c) {
    return c < C1 ? x.data[r * C1 + c] : x2.data[r * (C - C1) + c - C1];
}

void main() {
    const uint b = gl_WorkGroupID.x / G;
    const uint cg = C / G;
    const uint c0 = (gl_WorkGroupID.x % G) * cg;
    const uint t = gl_LocalInvocationID.x;
    uint start = 0u;
    for (uint i = 0u; i < b; ++i) {
        start += sample_count.data[i];
    }
    const uint n = sample_count.data[b];
    const uint len = n * cg;
    const float inv = 1.0 / (float(n) * float(cg) + 1e-5);

    float s = 0.0;
    for (uint e = t; e < len; e += WG) {
        s += load(start + e / cg, c0 + e % cg);
    }
    const float mean = workgroup_sum(s) * inv;
    float q = 0.0;
    for (uint e = t; e < len; e += WG) {
        const float d = load(start + e / cg, c0 + e % cg) - mean;
        q += d * d;
    }
    const float rstd = 1.0 / sqrt(workgroup_sum(q) * inv + EPS);
    for (uint e = t; e < len; e += WG) {
        const uint r = start + e / cg, c = c0 + e % cg;
        float v = ((load(r, c) - mean) * rstd) * gamma.data[c] + beta.data[c];
#ifdef APPLY_SILU
        v = silu(v);
#endif
        dst.data[r * C + c] = v;
    }
}
