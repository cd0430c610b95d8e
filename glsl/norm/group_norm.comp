#version 450
// GroupNorm over (B, C, S) tensors (S = D*H*W), groups G, eps 1e-5 by default, per-channel
// affine, optionally followed by SiLU. One workgroup per (batch, group) segment, which is
// contiguous in memory: C/G channels x S voxels. Statistics in f32, two passes (mean, then
// the mean of squared deviations) so no E[x^2] - E[x]^2 cancellation.
// @variant plain
// @variant silu APPLY_SILU
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;  // power of two
layout(constant_id = 1) const uint C = 1;
layout(constant_id = 2) const uint S = 1;
layout(constant_id = 3) const uint G = 1;
layout(constant_id = 4) const float EPS = 1e-5;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) readonly buffer Gamma { float data[]; } gamma;
layout(set = 0, binding = 2) readonly buffer Beta { float data[]; } beta;
layout(set = 0, binding = 3) writeonly buffer Dst { float data[]; } dst;

shared float partial[WG];

// Sum of `v` over the workgroup; every invocation gets the result.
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

void main() {
    const uint segment = gl_WorkGroupID.x;  // b * G + g
    const uint cg = C / G;
    const uint len = cg * S;
    const uint base = segment * len;
    const uint t = gl_LocalInvocationID.x;

    float s = 0.0;
    for (uint i = t; i < len; i += WG) {
        s += x.data[base + i];
    }
    const float mean = workgroup_sum(s) / float(len);
    float q = 0.0;
    for (uint i = t; i < len; i += WG) {
        const float d = x.data[base + i] - mean;
        q += d * d;
    }
    const float rstd = inversesqrt(workgroup_sum(q) / float(len) + EPS);

    const uint c0 = (segment % G) * cg;
    for (uint i = t; i < len; i += WG) {
        const uint c = c0 + i / S;
        float v = (x.data[base + i] - mean) * rstd * gamma.data[c] + beta.data[c];
#ifdef APPLY_SILU
        v = silu(v);
#endif
        dst.data[base + i] = v;
    }
}
