#version 450
// Sinusoidal position encoding of the official cross-attention, (LEN, C) row-major:
// pe[n, 2i] = sin(n * d_i), pe[n, 2i + 1] = cos(n * d_i), d_i = exp(f32(2i) * f32(-ln(1e4) / C)),
// all in f32 as PyTorch evaluates it. Built once per graph (constant per shape).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint LEN = 1;
layout(constant_id = 2) const uint C = 2;
// f32(-ln(10000) / C), rounded on the host from the double, as PyTorch does.
layout(constant_id = 3) const float NEG_LOG_BASE_OVER_C = -1.0;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) writeonly buffer Dst { float data[]; } dst;

void main() {
    const uint i = gl_GlobalInvocationID.x;
    if (i >= LEN * C) {
        return;
    }
    const uint n = i / C, c = i % C;
    precise float e = float(c & ~1u) * NEG_LOG_BASE_OVER_C;
    const float d = precise_exp(e);
    precise float arg = float(n) * d;
    const vec2 sc = precise_sincos(arg);
    dst.data[i] = (c & 1u) == 0 ? sc.x : sc.y;
}
