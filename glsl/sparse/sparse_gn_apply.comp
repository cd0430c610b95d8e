#version 450
// Sparse GroupNorm, pass 2 of 2: y = ((x - mu) * rstd) * gamma + beta per element, as four
// channels per invocation (optionally SiLU), with (mu, rstd) of the row's sample and group.
// @variant plain
// @variant silu APPLY_SILU
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint C = 4;
layout(constant_id = 2) const uint C1 = 4;
layout(constant_id = 3) const uint G = 1;
layout(local_size_x_id = 0) in;

// The row count is a push constant, so one pipeline serves every level of the same channels
// (CPU drivers compile each specialization with LLVM). The channels stay specialised: they
// divide the element index (constant divisors become shifts and multiplies, 2.5x faster).
layout(push_constant) uniform Shape {
    uint n;  // rows, all samples
} shape;
#define N shape.n

layout(set = 0, binding = 0) uniform samplerBuffer x4;
layout(set = 0, binding = 1) uniform samplerBuffer skip4;
layout(set = 0, binding = 2) uniform samplerBuffer gamma4;
layout(set = 0, binding = 3) uniform samplerBuffer beta4;
layout(set = 0, binding = 4) uniform usamplerBuffer coords4;
layout(set = 0, binding = 5) uniform samplerBuffer stats4;  // (mu, rstd, 0, 0) per (sample, group)
layout(set = 0, binding = 6) writeonly buffer Dst { vec4 data[]; } dst;

const uint NQ = C / 4u;
const uint C2 = C - C1;
const uint CG = C / G;

void main() {
    GRID_STRIDE_LOOP(i, N * NQ, WG) {
        const uint r = i / NQ, q = i % NQ, c = 4u * q;
        const vec4 v = c < C1 ? texelFetch(x4, int((r * C1 + c) / 4u)) : texelFetch(skip4, int((r * C2 + c - C1) / 4u));
        const uint base = texelFetch(coords4, int(r)).x * G;
        vec4 mu, rstd;
        if (CG >= 4u) {  // one group covers the four channels
            const vec4 st = texelFetch(stats4, int(base + c / CG));
            mu = vec4(st.x);
            rstd = vec4(st.y);
        } else {
            for (uint e = 0u; e < 4u; ++e) {
                const vec4 st = texelFetch(stats4, int(base + (c + e) / CG));
                mu[e] = st.x;
                rstd[e] = st.y;
            }
        }
        vec4 y = ((v - mu) * rstd) * texelFetch(gamma4, int(q)) + texelFetch(beta4, int(q));
#ifdef APPLY_SILU
        y = vec4(silu(y.x), silu(y.y), silu(y.z), silu(y.w));
#endif
        dst.data[i] = y;
    }
}
