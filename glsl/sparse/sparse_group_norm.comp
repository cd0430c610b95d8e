#version 450
// Per-sample GroupNorm of sparse features (LAS OctreeGroupNorm): for sample b with n_b rows at
// this depth and group g of Cg = C / G contiguous channels,
//   inv = 1 / (n_b * Cg + 1e-5)            (ocnn's eps inside the count)
//   mean = inv * sum x,  var = inv * sum (x - mean)^2   (two passes, f32)
//   y = ((x - mean) * (1 / sqrt(var + EPS))) * gamma[c] + beta[c], then SiLU in the silu variant.
// Rows of one sample are contiguous; sample b starts after the rows of samples < b (counts
// from the structure build). Input channels [0, C1) come from x, [C1, C) from x2 (the skip
// concat, no copy).
// One workgroup per (sample, channel block of CB = max(4, Cg) channels). With VEC4 (channel
// counts multiples of 4, Cg a multiple or divisor of 4) each invocation walks rows and loads
// the block as CB / 4 vec4s, so a group of Cg = 1 or 2 sits in the components of one vec4;
// otherwise (odd channel counts) CB = Cg and loads are scalar.
// @variant plain
// @variant silu APPLY_SILU
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;  // power of two
layout(constant_id = 1) const uint C = 1;
layout(constant_id = 2) const uint C1 = 1;
layout(constant_id = 3) const uint G = 1;
layout(constant_id = 4) const float EPS = 1e-5;
layout(constant_id = 5) const bool VEC4 = false;
layout(local_size_x_id = 0) in;

// Inputs through uniform texel buffers (vector gathers on CPU drivers); `*4`: 4-channel view.
layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer x4;
layout(set = 0, binding = 2) uniform samplerBuffer skip1;
layout(set = 0, binding = 3) uniform samplerBuffer skip4;
layout(set = 0, binding = 4) readonly buffer Gamma { float data[]; } gamma;
layout(set = 0, binding = 5) readonly buffer Beta { float data[]; } beta;
layout(set = 0, binding = 6) readonly buffer SampleCount { uint data[]; } sample_count;
layout(set = 0, binding = 7) writeonly buffer Dst { float data[]; } dst;
layout(set = 0, binding = 8) writeonly buffer Dst4 { vec4 data[]; } dst4;

const uint CG = C / G;
const uint CB = VEC4 ? (CG > 4u ? CG : 4u) : CG;  // channels per workgroup
const uint NV = VEC4 ? CB / 4u : 1u;      // vec4 loads per row, at most MAX_NV
const uint MAX_NV = 4u;                   // Cg <= 16 (the host checks)
const uint C2 = C - C1;

shared vec4 partial[WG];

vec4 workgroup_sum(vec4 v) {
    const uint t = gl_LocalInvocationID.x;
    partial[t] = v;
    barrier();
    for (uint stride = WG / 2; stride > 0; stride /= 2) {
        if (t < stride) {
            partial[t] += partial[t + stride];
        }
        barrier();
    }
    const vec4 total = partial[0];
    barrier();
    return total;
}

// Per-component group statistic from per-component sums of the block: every component gets the
// total of its own group (CG >= 4: the whole block; 2: pairs; 1: itself).
vec4 group_total(vec4 s[MAX_NV]) {
    if (CG >= 4u || !VEC4) {
        float t = 0.0;
        for (uint v = 0u; v < NV; ++v) t += (s[v].x + s[v].y) + (s[v].z + s[v].w);
        return vec4(t);
    }
    if (CG == 2u) {
        return vec4(s[0].x + s[0].y, s[0].x + s[0].y, s[0].z + s[0].w, s[0].z + s[0].w);
    }
    return s[0];
}

vec4 load4(uint r, uint c) {  // c: first channel, a multiple of 4
    return c < C1 ? texelFetch(x4, int((r * C1 + c) / 4u)) : texelFetch(skip4, int((r * C2 + c - C1) / 4u));
}

float load1(uint r, uint c) {
    return c < C1 ? texelFetch(x1, int(r * C1 + c)).x : texelFetch(skip1, int(r * C2 + c - C1)).x;
}

void main() {
    const uint blocks = C / CB;
    const uint b = gl_WorkGroupID.x / blocks;
    const uint c0 = (gl_WorkGroupID.x % blocks) * CB;
    const uint t = gl_LocalInvocationID.x;
    uint start = 0u;
    for (uint i = 0u; i < b; ++i) {
        start += sample_count.data[i];
    }
    const uint n = sample_count.data[b];
    const float inv = 1.0 / (float(n) * float(CG) + 1e-5);

    if (VEC4) {
        vec4 s[MAX_NV];
        for (uint v = 0u; v < NV; ++v) s[v] = vec4(0.0);
        for (uint r = t; r < n; r += WG) {
            for (uint v = 0u; v < NV; ++v) s[v] += load4(start + r, c0 + 4u * v);
        }
        for (uint v = 0u; v < NV; ++v) s[v] = workgroup_sum(s[v]);
        const vec4 mean = group_total(s) * inv;
        for (uint v = 0u; v < NV; ++v) s[v] = vec4(0.0);
        for (uint r = t; r < n; r += WG) {
            for (uint v = 0u; v < NV; ++v) {
                const vec4 d = load4(start + r, c0 + 4u * v) - mean;
                s[v] += d * d;
            }
        }
        for (uint v = 0u; v < NV; ++v) s[v] = workgroup_sum(s[v]);
        const vec4 rstd = 1.0 / sqrt(group_total(s) * inv + EPS);
        for (uint v = 0u; v < NV; ++v) {
            const uint c = c0 + 4u * v;
            const vec4 g = vec4(gamma.data[c], gamma.data[c + 1u], gamma.data[c + 2u], gamma.data[c + 3u]);
            const vec4 o = vec4(beta.data[c], beta.data[c + 1u], beta.data[c + 2u], beta.data[c + 3u]);
            for (uint r = t; r < n; r += WG) {
                vec4 y = ((load4(start + r, c) - mean) * rstd) * g + o;
#ifdef APPLY_SILU
                y = vec4(silu(y.x), silu(y.y), silu(y.z), silu(y.w));
#endif
                dst4.data[((start + r) * C + c) / 4u] = y;
            }
        }
    } else {
        const uint len = n * CG;
        float s = 0.0;
        for (uint e = t; e < len; e += WG) {
            s += load1(start + e / CG, c0 + e % CG);
        }
        const float mean = workgroup_sum(vec4(s)).x * inv;
        float q = 0.0;
        for (uint e = t; e < len; e += WG) {
            const float d = load1(start + e / CG, c0 + e % CG) - mean;
            q += d * d;
        }
        const float rstd = 1.0 / sqrt(workgroup_sum(vec4(q)).x * inv + EPS);
        for (uint e = t; e < len; e += WG) {
            const uint r = start + e / CG, c = c0 + e % CG;
            float v = ((load1(r, c) - mean) * rstd) * gamma.data[c] + beta.data[c];
#ifdef APPLY_SILU
            v = silu(v);
#endif
            dst.data[r * C + c] = v;
        }
    }
}
