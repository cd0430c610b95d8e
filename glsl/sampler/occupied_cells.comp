#version 450
// Occupancy -> SDF handoff, step 1 of 2: flag[i] = 1 where the final dense sample x (B, 1, R,
// R, R) is > 0. The flags are prefix-summed (scan_blocks / scan_top) and compacted by
// occupied_emit.comp, so the dense grid never leaves the GPU.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint N = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) writeonly buffer Flags { uint data[]; } flags;

void main() {
    GRID_STRIDE_LOOP(i, N, WG) {
        flags.data[i] = x.data[i] > 0.0 ? 1u : 0u;
    }
}
