#version 450
// Nearest upsample of sparse features, depth d -> d + 1 (ocnn OctreeUpsample('nearest',
// nempty=True)): every node copies its parent's row, out[i, c] = x[parent[i], c].
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint N = 1;  // rows at depth d + 1
layout(constant_id = 2) const uint C = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) readonly buffer Parent { uint data[]; } parent;
layout(set = 0, binding = 2) writeonly buffer Dst { float data[]; } dst;

void main() {
    GRID_STRIDE_LOOP(i, N * C, WG) {
        dst.data[i] = x.data[parent.data[i / C] * C + i % C];
    }
}
