#version 450
// Elementwise unary op: out[i] = f(x[i]).
// @variant silu OP_SILU
// @variant gelu OP_GELU
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;
layout(constant_id = 1) const uint N = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) writeonly buffer Out { float data[]; } dst;

void main() {
    GRID_STRIDE_LOOP(i, N, WG) {
#if defined(OP_SILU)
        dst.data[i] = silu(x.data[i]);
#elif defined(OP_GELU)
        dst.data[i] = gelu_erf(x.data[i]);
#else
#error "unary.comp: no OP_ defined"
#endif
    }
}
