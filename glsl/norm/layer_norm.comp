#version 450
// LayerNorm over the last axis of (ROWS, C): out = (x - mean) / sqrt(var + EPS) * gamma + beta,
// biased variance, statistics in f32 with two passes (mean, then squared deviations) so no
// E[x^2] - E[x]^2 cancellation. One workgroup per row (the ViT's tokens).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;  // power of two
layout(constant_id = 1) const uint C = 1;
layout(constant_id = 2) const float EPS = 1e-5;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) readonly buffer Gamma { float data[]; } gamma;
layout(set = 0, binding = 2) readonly buffer Beta { float data[]; } beta;
layout(set = 0, binding = 3) writeonly buffer Dst { float data[]; } dst;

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

void main() {
    const uint base = gl_WorkGroupID.x * C;
    const uint t = gl_LocalInvocationID.x;
    float s = 0.0;
    for (uint i = t; i < C; i += WG) s += x.data[base + i];
    const float mean = workgroup_sum(s) / float(C);
    float q = 0.0;
    for (uint i = t; i < C; i += WG) {
        const float d = x.data[base + i] - mean;
        q += d * d;
    }
    const float rstd = inversesqrt(workgroup_sum(q) / float(C) + EPS);
    for (uint i = t; i < C; i += WG) {
        dst.data[base + i] = (x.data[base + i] - mean) * rstd * gamma.data[i] + beta.data[i];
    }
}
