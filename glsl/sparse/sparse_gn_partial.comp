#version 450
// Sparse GroupNorm, pass 1 of 3: statistics of row chunks. Invocation (chunk, q) reads rows
// [chunk * ROWS, +ROWS) of sample b (gl_WorkGroupID.y) at channels 4q..4q+3 as one texel per
// row, and writes the chunk's per-channel mean and M2 = sum (x - mean)^2. The sums are taken
// relative to the chunk's first row, so no large-offset cancellation (exact two-pass quality
// for what follows; pass 2 merges chunks with Chan's formula). Inputs: x (C1 channels), then
// the skip x2 (C - C1), both multiples of 4.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint C = 4;
layout(constant_id = 2) const uint C1 = 4;
layout(constant_id = 3) const uint ROWS = 32;
layout(constant_id = 4) const uint CHUNKS = 1;  // chunk capacity per sample
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) uniform samplerBuffer x4;
layout(set = 0, binding = 1) uniform samplerBuffer skip4;
layout(set = 0, binding = 2) readonly buffer SampleCount { uint data[]; } sample_count;
layout(set = 0, binding = 3) writeonly buffer Mean { vec4 data[]; } part_mean;
layout(set = 0, binding = 4) writeonly buffer M2 { vec4 data[]; } part_m2;

const uint NQ = C / 4u;
const uint C2 = C - C1;

vec4 load4(uint r, uint q) {
    const uint c = 4u * q;
    return c < C1 ? texelFetch(x4, int((r * C1 + c) / 4u)) : texelFetch(skip4, int((r * C2 + c - C1) / 4u));
}

void main() {
    const uint b = gl_WorkGroupID.y;
    const uint g = gl_GlobalInvocationID.x;
    const uint chunk = g / NQ, q = g % NQ;
    uint start = 0u;
    for (uint i = 0u; i < b; ++i) {
        start += sample_count.data[i];
    }
    const uint n = sample_count.data[b];
    if (chunk >= CHUNKS || chunk * ROWS >= n) {
        return;
    }
    const uint first = start + chunk * ROWS;
    const uint m = min(ROWS, n - chunk * ROWS);
    const vec4 x0 = load4(first, q);
    vec4 s = vec4(0.0), ss = vec4(0.0);
    for (uint r = 1u; r < m; ++r) {
        const vec4 d = load4(first + r, q) - x0;
        s += d;
        ss += d * d;
    }
    const float fm = float(m);
    const uint out_index = (b * CHUNKS + chunk) * NQ + q;
    part_mean.data[out_index] = x0 + s / fm;
    part_m2.data[out_index] = max(ss - s * s / fm, vec4(0.0));
}
