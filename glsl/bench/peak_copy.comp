#version 450
// Roofline microbenchmark: memory bandwidth. Grid-stride vec4 copy; bytes moved = 2 * size.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;
layout(constant_id = 1) const uint N4 = 1;  // vec4 elements
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Src { vec4 data[]; } src;
layout(set = 0, binding = 1) writeonly buffer Dst { vec4 data[]; } dst;

void main() {
    GRID_STRIDE_LOOP(i, N4, WG) {
        dst.data[i] = src.data[i];
    }
}
