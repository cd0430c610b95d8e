#version 450
// The products of the three-stage Winograd F(2x2x2, 3x3x3) conv (conv3d_winograd_gemm.rs) on
// cooperative matrices (VK_KHR_cooperative_matrix): for each transform-domain point p
// (workgroup z), y[p] (C_out, NP) = U[p] (C_out, C_in) x v[p] (C_in, NP), with f16 operands
// and f32 accumulation in 16x16x16 subgroup-scope matrices. Same inputs and output layout as
// conv3d_winograd_gemm.comp: v (C_in, 64 p, NP) f32 from conv3d_winograd_input.comp and y
// (C_out, 64 p, NP) f32 laid out as winograd_layout.glsl says, U the transformed weights
// (64 p, C_out, C_in) (f32 or f16 texels).
// A workgroup is one subgroup and owns 16 output channels x 16 NB tiles: each step stages a
// 16-channel slice of U and v in shared memory as f16 (zero past C_in, C_out and NP), then
// multiplies; the result goes through shared memory so that edges are stored in bounds. Where
// the driver splits the workgroup into smaller subgroups, only the first one multiplies.
// Compiled with glslang >= 13 (engine/build.rs, `@compiler glslang`); never run on a device
// that has the extension here (lavapipe has none).
// @compiler glslang
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_cooperative_matrix : require
#extension GL_KHR_memory_scope_semantics : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
#extension GL_GOOGLE_include_directive : require
#include "winograd_layout.glsl"

layout(constant_id = 0) const uint SG = 32; // workgroup size: the device's subgroup size
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) uniform samplerBuffer v1;
layout(set = 0, binding = 1) uniform samplerBuffer u1;
layout(set = 0, binding = 2) writeonly buffer Dst { float data[]; } y1;

layout(push_constant) uniform Shape {
    uint cin;
    uint cout;
    uint np; // tiles as stored
    uint points; // transform-domain points (64: F(2) weights only)
} s;

#define T 16u  // matrix side (M = N = K)
#define NB 4u  // column matrices a workgroup
#define BN (T * NB)

shared float16_t sa[T * T];
shared float16_t sb[T * BN];
shared float sc[T * BN];

void main() {
    const uint lane = gl_LocalInvocationID.x;
    const uint p = gl_WorkGroupID.z;
    const uint co0 = gl_WorkGroupID.y * T;
    const uint n0 = gl_WorkGroupID.x * BN;
    const bool first = gl_SubgroupID == 0u;
    coopmat<float, gl_ScopeSubgroup, T, T, gl_MatrixUseAccumulator> acc[NB];
    [[unroll]] for (uint j = 0; j < NB; ++j) {
        acc[j] = coopmat<float, gl_ScopeSubgroup, T, T, gl_MatrixUseAccumulator>(0.0);
    }
    for (uint k0 = 0; k0 < s.cin; k0 += T) {
        for (uint i = lane; i < T * T; i += SG) {
            const uint co = co0 + i / T, ci = k0 + i % T;
            const float w = co < s.cout && ci < s.cin ? texelFetch(u1, int((p * s.cout + co) * s.cin + ci)).x : 0.0;
            sa[i] = float16_t(w);
        }
        for (uint i = lane; i < T * BN; i += SG) {
            const uint ci = k0 + i / BN, n = n0 + i % BN;
            const float x = ci < s.cin && n < s.np ? texelFetch(v1, int(wino_index(ci, p, n, s.points, s.np))).x : 0.0;
            sb[i] = float16_t(x);
        }
        barrier();
        if (first) {
            coopmat<float16_t, gl_ScopeSubgroup, T, T, gl_MatrixUseA> a;
            coopMatLoad(a, sa, 0, T, gl_CooperativeMatrixLayoutRowMajor);
            [[unroll]] for (uint j = 0; j < NB; ++j) {
                coopmat<float16_t, gl_ScopeSubgroup, T, T, gl_MatrixUseB> b;
                coopMatLoad(b, sb, j * T, BN, gl_CooperativeMatrixLayoutRowMajor);
                acc[j] = coopMatMulAdd(a, b, acc[j]);
            }
        }
        barrier();
    }
    if (first) {
        [[unroll]] for (uint j = 0; j < NB; ++j) {
            coopMatStore(acc[j], sc, j * T, BN, gl_CooperativeMatrixLayoutRowMajor);
        }
    }
    barrier();
    for (uint i = lane; i < T * BN; i += SG) {
        const uint co = co0 + i / BN, n = n0 + i % BN;
        if (co < s.cout && n < s.np) y1.data[wino_index(co, p, n, s.points, s.np)] = sc[i];
    }
}
