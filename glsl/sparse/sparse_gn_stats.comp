#version 450
// Sparse GroupNorm, pass 1 of 2: statistics (pass 2: sparse_gn_apply.comp). Invocation (chunk, q) reads rows
// [chunk * ROWS, +ROWS) of sample b (gl_WorkGroupID.y) at channels 4q..4q+3 as one texel per
// row, and writes the chunk's per-channel mean and M2 = sum (x - mean)^2. The sums are taken
// relative to the chunk's first row, so no large-offset cancellation (exact two-pass quality).
// Inputs: x (C1 channels), then the skip x2 (C - C1), both multiples of 4.
//
// The last workgroup to finish (a ticket counter, reset by that workgroup for the next run)
// then merges the chunks: one invocation per (sample, group) combines the chunk statistics
// of its Cg channels (Chan et al.: n, mean, M2 of two sets combine exactly) into the group's
// count M = n_b * Cg, mean and M2, and applies the LAS/ocnn formula with the eps inside the
// count, inv = 1 / (M + 1e-5):
//   mu = inv * sum x = mean * M * inv,  var = inv * sum (x - mu)^2 = inv * (M2 + M (mean - mu)^2),
// writing (mu, 1 / sqrt(var + EPS), 0, 0), a 4-channel texel for the apply pass. Doing the
// merge here saves a dispatch (and its barrier) per GroupNorm.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint C = 4;
layout(constant_id = 2) const uint C1 = 4;
layout(constant_id = 3) const uint ROWS = 32;
layout(constant_id = 5) const uint G = 1;
layout(constant_id = 7) const float EPS = 1e-5;
layout(local_size_x_id = 0) in;

// The chunk capacity and the batch are push constants, so one pipeline serves every level of
// the same channels (CPU drivers compile each specialization with LLVM); the channels divide
// indices and stay specialised (as in sparse_gn_apply.comp).
layout(push_constant) uniform Shape {
    uint chunks;  // chunk capacity per sample
    uint batch;
} shape;
#define CHUNKS shape.chunks
#define BATCH shape.batch

layout(set = 0, binding = 0) uniform samplerBuffer x4;
layout(set = 0, binding = 1) uniform samplerBuffer skip4;
layout(set = 0, binding = 2) readonly buffer SampleCount { uint data[]; } sample_count;
// Coherent: the last workgroup reads what the others wrote.
layout(set = 0, binding = 3) coherent buffer Mean { vec4 data[]; } part_mean;
layout(set = 0, binding = 4) coherent buffer M2 { vec4 data[]; } part_m2;
layout(set = 0, binding = 5) writeonly buffer Stats { vec4 data[]; } stats;
// [0]: workgroups done in this run; zero before the dispatch, zero again after it.
layout(set = 0, binding = 6) coherent buffer Ticket { uint data[]; } ticket;

const uint NQ = C / 4u;
const uint C2 = C - C1;

shared bool last_group;

vec4 load4(uint r, uint q) {
    const uint c = 4u * q;
    return c < C1 ? texelFetch(x4, int((r * C1 + c) / 4u)) : texelFetch(skip4, int((r * C2 + c - C1) / 4u));
}

uint sample_start(uint b) {
    uint start = 0u;
    for (uint i = 0u; i < b; ++i) {
        start += sample_count.data[i];
    }
    return start;
}

void chunk_statistics() {
    const uint b = gl_WorkGroupID.y;
    const uint g = gl_GlobalInvocationID.x;
    const uint chunk = g / NQ, q = g % NQ;
    const uint n = sample_count.data[b];
    if (chunk >= CHUNKS || chunk * ROWS >= n) {
        return;
    }
    const uint first = sample_start(b) + chunk * ROWS;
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

void merge(uint i) {
    const uint b = i / G, grp = i % G;
    const uint cg = C / G;
    const uint n = sample_count.data[b];
    const uint chunks = (n + ROWS - 1u) / ROWS;
    float count = 0.0, mean = 0.0, m2 = 0.0;
    for (uint k = 0u; k < chunks; ++k) {
        const float m = float(min(ROWS, n - k * ROWS));
        for (uint c = grp * cg; c < (grp + 1u) * cg; ++c) {
            const uint at = (b * CHUNKS + k) * NQ + c / 4u;
            const float mb = part_mean.data[at][c % 4u];
            const float total = count + m;
            const float delta = mb - mean;
            mean += delta * (m / total);
            m2 += part_m2.data[at][c % 4u] + delta * delta * (count * m / total);
            count = total;
        }
    }
    const float inv = 1.0 / (float(n) * float(cg) + 1e-5);
    const float mu = mean * count * inv;
    const float var = inv * (m2 + count * (mean - mu) * (mean - mu));
    stats.data[i] = vec4(mu, 1.0 / sqrt(var + EPS), 0.0, 0.0);
}

void main() {
    chunk_statistics();
    // Publish this workgroup's chunks, then take a ticket.
    memoryBarrierBuffer();
    barrier();
    if (gl_LocalInvocationIndex == 0u) {
        const uint groups = gl_NumWorkGroups.x * gl_NumWorkGroups.y;
        last_group = atomicAdd(ticket.data[0], 1u) == groups - 1u;
    }
    barrier();
    if (!last_group) {
        return;
    }
    memoryBarrierBuffer();
    for (uint i = gl_LocalInvocationIndex; i < BATCH * G; i += WG) {
        merge(i);
    }
    if (gl_LocalInvocationIndex == 0u) {
        ticket.data[0] = 0u;
    }
}
