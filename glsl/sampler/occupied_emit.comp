#version 450
// Occupancy -> SDF handoff, step 2 of 2: every occupied voxel i = ((b R + x) R + y) R + z
// becomes cell (b, x, y, z) at row prefix[i] + block_sums[i / BLOCK]: raster order, grouped by
// sample, as the sparse structure build expects.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint N = 1;
layout(constant_id = 2) const uint BLOCK = 1;
layout(constant_id = 3) const uint R = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Flags { uint data[]; } flags;
layout(set = 0, binding = 1) readonly buffer Prefix { uint data[]; } prefix;
layout(set = 0, binding = 2) readonly buffer BlockSums { uint data[]; } block_sums;
layout(set = 0, binding = 3) writeonly buffer Cells { uvec4 data[]; } cells;

void main() {
    GRID_STRIDE_LOOP(i, N, WG) {
        if (flags.data[i] != 0u) {
            const uint row = prefix.data[i] + block_sums.data[i / BLOCK];
            cells.data[row] = uvec4(i / (R * R * R), (i / (R * R)) % R, (i / R) % R, i % R);
        }
    }
}
