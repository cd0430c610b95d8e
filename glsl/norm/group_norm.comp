#version 450
// GroupNorm over (B, C, S) tensors (S = D*H*W), groups G, eps 1e-5 by default, per-channel
// affine, optionally followed by SiLU. One workgroup per (batch, group) segment. Statistics in
// f32 in one pass over the input: each invocation sums d = x - x0 and d^2 over its values,
// shifted by its own first value x0 (one of the same distribution, so mean - x0 is of the
// order of the standard deviation and sum d^2 - (sum d)^2 / n does not cancel the way
// E[x^2] - E[x]^2 does), and the invocations' (count, mean, M2) merge exactly (Chan et al.),
// so even an outlier x0 spoils only its own invocation's share. Inputs are read through uniform texel buffers (vector gathers on CPU drivers,
// where storage-buffer loads of per-lane addresses become per-lane loops), four voxels per
// fetch where S % 4 == 0 and the views are 16-byte aligned (VEC4).
// Fused input stages, all fixed when a graph is built (spec constants):
// - skip concat: channels [0, C1) come from x, [C1, C) from x2 (C2 = C - C1 > 0), no copy;
// - ResnetBlock modulation before the statistics: MODULATE 1: h + shift[b, c];
//   MODULATE 2: h * scale[b, c] + shift[b, c] (the text-conditioned block). The per-sample
//   vectors are columns of wider rows (push constants ModulationLayout): all blocks' time-MLP
//   outputs come from one Linear, and blocks that differ only in their columns share a pipeline.
// @variant plain
// @variant silu APPLY_SILU
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;  // power of two
layout(constant_id = 1) const uint C = 1;     // total channels
layout(constant_id = 2) const uint S = 1;
layout(constant_id = 3) const uint G = 1;
layout(constant_id = 4) const float EPS = 1e-5;
layout(constant_id = 5) const uint C1 = 1;    // channels of x; C - C1 come from x2
layout(constant_id = 6) const uint MODULATE = 0;
layout(constant_id = 7) const bool VEC4 = false;  // S % 4 == 0, x / x2 views 16-byte aligned
layout(local_size_x_id = 0) in;

// `*4` view the same buffers as 4-channel texels.
layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer skip1;
layout(set = 0, binding = 7) uniform samplerBuffer x4;
layout(set = 0, binding = 8) uniform samplerBuffer skip4;
layout(set = 0, binding = 2) readonly buffer Gamma { float data[]; } gamma;
layout(set = 0, binding = 3) readonly buffer Beta { float data[]; } beta;
layout(set = 0, binding = 4) readonly buffer Scale { float data[]; } scale;
layout(set = 0, binding = 5) readonly buffer Shift { float data[]; } shift;
layout(set = 0, binding = 6) writeonly buffer Dst { float data[]; } dst;
// The same output as vec4s (VEC4): one store a lane instead of four.
layout(set = 0, binding = 9) writeonly buffer Dst4 { vec4 data[]; } dst4;

layout(push_constant) uniform ModulationLayout {
    uint scale_stride;  // row width of `scale`; channel c of sample b at b * stride + offset + c
    uint scale_offset;
    uint shift_stride;
    uint shift_offset;
} ml;

shared vec3 partial[WG];

// (count, mean, M2) of two sets of values merged.
vec3 chan_merge(vec3 a, vec3 b) {
    const float n = a.x + b.x;
    if (n == 0.0) return a;
    const float delta = b.y - a.y;
    return vec3(n, a.y + delta * (b.x / n), a.z + b.z + delta * delta * (a.x * b.x / n));
}

// (count, mean, M2) of the whole workgroup's values; every invocation gets the result.
vec3 workgroup_moments(vec3 v) {
    const uint t = gl_LocalInvocationID.x;
    partial[t] = v;
    barrier();
    for (uint stride = WG / 2; stride > 0; stride /= 2) {
        if (t < stride) {
            partial[t] = chan_merge(partial[t], partial[t + stride]);
        }
        barrier();
    }
    const vec3 total = partial[0];
    barrier();
    return total;
}

// Modulation of channel c of sample b as v * m.x + m.y, read once per channel (a load whose
// address is the same in every lane is still a per-lane loop on CPU drivers).
vec2 modulation(uint b, uint c) {
    const uint sh = b * ml.shift_stride + ml.shift_offset + c;
    if (MODULATE == 2) return vec2(scale.data[b * ml.scale_stride + ml.scale_offset + c], shift.data[sh]);
    if (MODULATE == 1) return vec2(1.0, shift.data[sh]);
    return vec2(1.0, 0.0);
}

// Voxels 4k..4k+3 of channel c (of C) of sample b (VEC4), after concat and modulation m.
vec4 load4(uint b, uint c, uint k, vec2 m) {
    const vec4 v = c < C1 ? texelFetch(x4, int((b * C1 + c) * (S / 4) + k))
                          : texelFetch(skip4, int((b * (C - C1) + c - C1) * (S / 4) + k));
    return MODULATE == 0 ? v : v * m.x + m.y;
}

// Voxel s of channel c, after concat and modulation m.
float load(uint b, uint c, uint s, vec2 m) {
    const float v = c < C1 ? texelFetch(x1, int((b * C1 + c) * S + s)).x
                           : texelFetch(skip1, int((b * (C - C1) + c - C1) * S + s)).x;
    return MODULATE == 0 ? v : v * m.x + m.y;
}

// The invocations visit a channel's n elements (vec4s or voxels) in runs: each group of RUN
// consecutive invocations owns one contiguous range, interleaved within the group. CPU drivers
// run a workgroup's subgroups one after another, so each subgroup streams through its own range
// (a subgroup striding over the whole channel, WG elements a step, made GroupNorm at 64^3 a
// quarter slower on lavapipe); on GPUs a group's loads stay contiguous.
const uint RUN = 8u;

// This invocation's first element and the end of its range (step RUN).
uvec2 run_of(uint t, uint n) {
    const uint span = div_up(div_up(n, WG / RUN), RUN) * RUN;
    return uvec2((t / RUN) * span + t % RUN, min(n, (t / RUN + 1u) * span));
}

void main() {
    const uint b = gl_WorkGroupID.x / G;
    const uint cg = C / G;
    const uint c0 = (gl_WorkGroupID.x % G) * cg;
    const uint t = gl_LocalInvocationID.x;
    const float len = float(cg * S);
    const uint S4 = S / 4;

    // This invocation's first value (channel c0), if it has any.
    const uint per_channel = VEC4 ? S4 : S;
    const uvec2 run = run_of(t, per_channel);
    const float x0 = run.x < run.y ? load(b, c0, VEC4 ? 4u * run.x : run.x, modulation(b, c0)) : 0.0;
    vec2 sums = vec2(0.0);  // (sum d, sum d^2), d = x - x0
    for (uint c = c0; c < c0 + cg; ++c) {
        const vec2 m = modulation(b, c);
        if (VEC4) {
            vec4 acc = vec4(0.0), acc2 = vec4(0.0);
            for (uint k = run.x; k < run.y; k += RUN) {
                const vec4 d = load4(b, c, k, m) - x0;
                acc += d;
                acc2 += d * d;
            }
            sums += vec2((acc.x + acc.y) + (acc.z + acc.w), (acc2.x + acc2.y) + (acc2.z + acc2.w));
        } else {
            for (uint i = run.x; i < run.y; i += RUN) {
                const float d = load(b, c, i, m) - x0;
                sums += vec2(d, d * d);
            }
        }
    }
    // Values this invocation read: cg channels x its share of the voxels.
    const uint mine = run.x < run.y ? (run.y - 1u - run.x) / RUN + 1u : 0u;
    const float count = float(cg * mine * (VEC4 ? 4u : 1u));
    const vec3 own = count > 0.0 ? vec3(count, x0 + sums.x / count, max(sums.y - sums.x * sums.x / count, 0.0))
                                 : vec3(0.0);
    const vec3 moments = workgroup_moments(own);
    const float mean = moments.y;
    const float rstd = inversesqrt(moments.z / len + EPS);

    for (uint c = c0; c < c0 + cg; ++c) {
        const vec2 m = modulation(b, c);
        const float a = rstd * gamma.data[c];
        const float o = beta.data[c];
        const uint base = (b * C + c) * S;
        if (VEC4) {
            for (uint k = run.x; k < run.y; k += RUN) {
                vec4 v = (load4(b, c, k, m) - mean) * a + o;
#ifdef APPLY_SILU
                v = v / (1.0 + exp(-v));
#endif
                dst4.data[base / 4 + k] = v;
            }
        } else {
            for (uint i = run.x; i < run.y; i += RUN) {
                float v = (load(b, c, i, m) - mean) * a + o;
#ifdef APPLY_SILU
                v = silu(v);
#endif
                dst.data[base + i] = v;
            }
        }
    }
}
