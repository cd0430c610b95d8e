#version 450
// Elementwise binary op over two tensors of the same length: out[i] = x[i] (op) y[i].
// @variant add OP_ADD
// @variant mul OP_MUL
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;
layout(constant_id = 1) const uint N = 1;  // element count, fixed when the graph is built
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) readonly buffer Y { float data[]; } y;
layout(set = 0, binding = 2) writeonly buffer Out { float data[]; } dst;

void main() {
    GRID_STRIDE_LOOP(i, N, WG) {
#if defined(OP_ADD)
        dst.data[i] = x.data[i] + y.data[i];
#elif defined(OP_MUL)
        dst.data[i] = x.data[i] * y.data[i];
#else
#error "binary.comp: no OP_ defined"
#endif
    }
}
