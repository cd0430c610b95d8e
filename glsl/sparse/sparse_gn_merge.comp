#version 450
// Sparse GroupNorm, pass 2 of 3: one invocation per (sample, group) merges the chunk
// statistics of its Cg channels (Chan et al.: n, mean, M2 of two sets combine exactly) into the
// group's count M = n_b * Cg, mean and M2, then applies the LAS/ocnn formula with the eps inside
// the count, inv = 1 / (M + 1e-5):
//   mu = inv * sum x = mean * M * inv,  var = inv * sum (x - mu)^2 = inv * (M2 + M (mean - mu)^2),
// and writes (mu, 1 / sqrt(var + EPS), 0, 0) (a 4-channel texel for the apply pass).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint C = 4;
layout(constant_id = 2) const uint G = 1;
layout(constant_id = 3) const uint ROWS = 32;
layout(constant_id = 4) const uint CHUNKS = 1;
layout(constant_id = 5) const uint BATCH = 1;
layout(constant_id = 6) const float EPS = 1e-5;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer SampleCount { uint data[]; } sample_count;
layout(set = 0, binding = 1) readonly buffer Mean { float data[]; } part_mean;
layout(set = 0, binding = 2) readonly buffer M2 { float data[]; } part_m2;
layout(set = 0, binding = 3) writeonly buffer Stats { vec4 data[]; } stats;

void main() {
    const uint i = gl_GlobalInvocationID.x;
    if (i >= BATCH * G) {
        return;
    }
    const uint b = i / G, grp = i % G;
    const uint cg = C / G;
    const uint n = sample_count.data[b];
    const uint chunks = (n + ROWS - 1u) / ROWS;
    float count = 0.0, mean = 0.0, m2 = 0.0;
    for (uint k = 0u; k < chunks; ++k) {
        const float m = float(min(ROWS, n - k * ROWS));
        for (uint c = grp * cg; c < (grp + 1u) * cg; ++c) {
            const uint at = (b * CHUNKS + k) * C + c;
            const float mb = part_mean.data[at];
            const float total = count + m;
            const float delta = mb - mean;
            mean += delta * (m / total);
            m2 += part_m2.data[at] + delta * delta * (count * m / total);
            count = total;
        }
    }
    const float inv = 1.0 / (float(n) * float(cg) + 1e-5);
    const float mu = mean * count * inv;
    const float var = inv * (m2 + count * (mean - mu) * (mean - mu));
    stats.data[i] = vec4(mu, 1.0 / sqrt(var + EPS), 0.0, 0.0);
}
