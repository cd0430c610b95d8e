#version 450
// The products of the three-stage Winograd F(2x2x2, 3x3x3) or F(4x4x4, 3x3x3) conv
// (conv3d_winograd_gemm.rs): for each of the 64 or 216 transform-domain points p (workgroup z),
// y[p] (C_out, NP) = U[p] (C_out, C_in) x v[p] (C_in, NP), with v from the input transform
// and U the weights transformed at load (layout (points, C_out, C_in)). v and y are laid out as
// winograd_layout.glsl says: the tiles of one (channel, point) lie in contiguous blocks of up
// to 64, which a subgroup reads or writes whole. Register-tiled as
// conv3d_row4's k1 variant: lane l owns VPL (8 or 16) adjacent tiles (VPL / 4 vec4 loads per
// input channel) and TM output channels; lane l loads the weights of input channel c0 + l, and
// subgroupShuffle broadcasts them, so each broadcast weight feeds VPL multiply-adds, and FOLD input channels are
// folded into each accumulator update (the accumulators are spilled on CPU drivers). SG must be
// a multiple of 4.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common.glsl"
#include "winograd_layout.glsl"

layout(constant_id = 0) const uint WG = 64;  // multiple of SG
layout(constant_id = 1) const uint TM = 16;  // output channels a subgroup
layout(constant_id = 2) const uint SG = 8;   // the device's subgroup size
layout(constant_id = 3) const uint VPL = 8;  // tiles a lane: 8 or 16 (vec4 pairs or quads)
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) uniform samplerBuffer v4;
layout(set = 0, binding = 1) uniform samplerBuffer u1;
layout(set = 0, binding = 2) writeonly buffer Dst4 { vec4 data[]; } y4;

layout(push_constant) uniform Shape {
    uint cin;
    uint cout;
    uint np; // tiles as stored (winograd_layout.glsl)
    uint points; // transform-domain points: 64 (F(2)) or 216 (F(4))
} s;

// Input channels folded into one accumulator update: 8 (a quarter of the spilled accumulators'
// loads and stores of folding 2, and 5-10 % faster than folding 4), or 4 on 4-lane subgroups.
const uint FOLD = SG >= 8u ? 8u : 4u;

void main() {
    const uint lane = gl_SubgroupInvocationID;
    const uint p = gl_WorkGroupID.z;
    const uint co0 = gl_WorkGroupID.y * TM;
    const uint chunk = gl_WorkGroupID.x * WG + gl_LocalInvocationID.x;
    // Lanes past the last tile compute a clamped duplicate (shuffles need every lane).
    const uint n0 = min(chunk * VPL, s.np - VPL);
    // Consecutive input channels of one point and tile, in vec4s.
    const uint cs4 = wino_channel_stride(s.points, s.np) / 4;
    float acc[TM][VPL];
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        [[unroll]] for (uint e = 0; e < VPL; ++e) acc[i][e] = 0.0;
    }
    for (uint c0 = 0; c0 < s.cin; c0 += SG) {
        float wt[TM];
        const uint wci = min(c0 + lane, s.cin - 1);
        [[unroll]] for (uint i = 0; i < TM; ++i) {
            const uint co = min(co0 + i, s.cout - 1);
            wt[i] = texelFetch(u1, int((p * s.cout + co) * s.cin + wci)).x;
        }
        const uint vb = wino_index(c0, p, n0, s.points, s.np) / 4;
        if (c0 + SG <= s.cin) {
            [[unroll]] for (uint kk = 0; kk < SG; kk += FOLD) {
                vec4 vv[FOLD][VPL / 4];
                [[unroll]] for (uint j = 0; j < FOLD; ++j) {
                    [[unroll]] for (uint q = 0; q < VPL / 4; ++q) vv[j][q] = texelFetch(v4, int(vb + (kk + j) * cs4 + q));
                }
                [[unroll]] for (uint i = 0; i < TM; ++i) {
                    float w[FOLD];
                    [[unroll]] for (uint j = 0; j < FOLD; ++j) w[j] = subgroupShuffle(wt[i], kk + j);
                    [[unroll]] for (uint e = 0; e < VPL; ++e) {
                        const uint c = e & 3u;
                        float a = acc[i][e];
                        [[unroll]] for (uint j = 0; j < FOLD; ++j) a = fma(w[j], vv[j][e / 4u][c], a);
                        acc[i][e] = a;
                    }
                }
            }
        } else {
            for (uint kk = 0; kk < s.cin - c0; ++kk) {
                vec4 pv[VPL / 4];
                [[unroll]] for (uint q = 0; q < VPL / 4; ++q) pv[q] = texelFetch(v4, int(vb + kk * cs4 + q));
                float va[VPL];
                [[unroll]] for (uint e = 0; e < VPL; ++e) va[e] = pv[e / 4u][e % 4u];
                [[unroll]] for (uint i = 0; i < TM; ++i) {
                    const float wa = subgroupShuffle(wt[i], kk);
                    [[unroll]] for (uint e = 0; e < VPL; ++e) acc[i][e] = fma(wa, va[e], acc[i][e]);
                }
            }
        }
    }
    if (chunk * VPL >= s.np) return;
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        const uint co = co0 + i;
        if (co < s.cout) {
            const uint o4 = wino_index(co, p, n0, s.points, s.np) / 4;
            [[unroll]] for (uint q = 0; q < VPL / 4; ++q)
                y4.data[o4 + q] = vec4(acc[i][4 * q], acc[i][4 * q + 1], acc[i][4 * q + 2], acc[i][4 * q + 3]);
        }
    }
}
