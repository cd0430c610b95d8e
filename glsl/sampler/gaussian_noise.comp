#version 450
// x[i] = N(0, 1) from Philox with counter (i, STEP_TAG, stream): the initial noise of a
// sampling run (copied into the second batch half when guided).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "philox.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint N = 1;
layout(constant_id = 2) const uint COPIES = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Params { uint data[]; } params;  // seed_lo, seed_hi, tag
layout(set = 0, binding = 1) writeonly buffer X { float data[]; } x;

void main() {
    const uvec2 key = uvec2(params.data[0], params.data[1]);
    GRID_STRIDE_LOOP(i, N, WG) {
        const uvec4 r = philox4x32_10(uvec4(i, params.data[2], 0u, 0u), key);
        const float v = normal_from_bits(r.x, r.y);
        for (uint c = 0u; c < COPIES; ++c) {
            x.data[c * N + i] = v;
        }
    }
}
