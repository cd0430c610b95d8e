#version 450
// SGEMM C = A * B (+ bias), row-major A (M x K), B (K x N), bias (N), C (M x N).
// Variant for CPU-backed drivers (lavapipe), where one subgroup is one SIMD register and every
// non-uniform buffer load costs a per-lane loop. A subgroup owns a TM x (SG*TJ) tile of C:
// lane l holds columns n0 + l + SG*j. Per SG-deep slice of K, lane l loads A[m0+i][k0+l] once
// and the row values reach every lane by subgroupShuffle (a register permute), so A costs
// TM/SG loads per k; B loads are contiguous across lanes.
// Variant `vec4b` (N % 4 == 0): lane l holds 4 adjacent columns per TJ group, loaded as one
// vec4, so each B load brings four values (one per-lane load either way on CPU drivers).
// @variant scalar
// @variant vec4b B_VEC4
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;  // multiple of SG
layout(constant_id = 1) const uint M = 1;
layout(constant_id = 2) const uint N = 1;
layout(constant_id = 3) const uint K = 1;
layout(constant_id = 4) const bool HAS_BIAS = false;
layout(constant_id = 5) const uint TM = 8;
layout(constant_id = 6) const uint TJ = 2;
layout(constant_id = 7) const uint SG = 8;   // must equal the device's subgroup size
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer A { float data[]; } a;
#ifdef B_VEC4
layout(set = 0, binding = 1) readonly buffer B { vec4 data[]; } b;
#define CW 4u
#else
layout(set = 0, binding = 1) readonly buffer B { float data[]; } b;
#define CW 1u
#endif
layout(set = 0, binding = 2) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 3) writeonly buffer C { float data[]; } c;

// Loads B row `brow` for this lane's columns and adds A[., k] (lane `kk` of areg) times it.
#ifdef B_VEC4
#define LOAD_B(bv, brow, j) { const vec4 v = b.data[(brow) + bcol[j]]; \
    bv[4 * (j)] = v.x; bv[4 * (j) + 1] = v.y; bv[4 * (j) + 2] = v.z; bv[4 * (j) + 3] = v.w; }
#else
#define LOAD_B(bv, brow, j) { bv[j] = b.data[(brow) + bcol[j]]; }
#endif
#define K_STEP(brow, kk) { \
    float bv[TJ * CW]; \
    [[unroll]] for (uint j = 0; j < TJ; ++j) LOAD_B(bv, brow, j) \
    [[unroll]] for (uint i = 0; i < TM; ++i) { \
        const float av = subgroupShuffle(areg[i], (kk)); \
        [[unroll]] for (uint j = 0; j < TJ * CW; ++j) acc[i][j] = fma(av, bv[j], acc[i][j]); \
    } }

void main() {
    const uint lane = gl_SubgroupInvocationID;
    const uint sub = gl_LocalInvocationID.x / SG;
    const uint m0 = (gl_WorkGroupID.x * (WG / SG) + sub) * TM;
    const uint n0 = gl_WorkGroupID.y * (SG * TJ * CW);
    // Whole subgroups stay active (no early return): shuffles need every lane.
    float acc[TM][TJ * CW];
    uint arow[TM];
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        arow[i] = min(m0 + i, M - 1) * K;
        [[unroll]] for (uint j = 0; j < TJ * CW; ++j) {
            acc[i][j] = 0.0;
        }
    }
    // Index (in B elements of CW floats) of this lane's column group j, clamped into B.
    uint bcol[TJ];
    [[unroll]] for (uint j = 0; j < TJ; ++j) {
        bcol[j] = min((n0 / CW) + lane + SG * j, N / CW - 1);
    }
    // Full SG-deep slices: no per-k guard, so the unrolled body has no masked branches.
    const uint k_full = K - K % SG;
    for (uint k0 = 0; k0 < k_full; k0 += SG) {
        float areg[TM];
        [[unroll]] for (uint i = 0; i < TM; ++i) {
            areg[i] = a.data[arow[i] + k0 + lane];
        }
        [[unroll]] for (uint kk = 0; kk < SG; ++kk) {
            const uint brow = (k0 + kk) * (N / CW);
            K_STEP(brow, kk);
        }
    }
    // Remaining K % SG values of k, one at a time.
    if (k_full < K) {
        float areg[TM];
        [[unroll]] for (uint i = 0; i < TM; ++i) {
            areg[i] = a.data[arow[i] + min(k_full + lane, K - 1)];
        }
        for (uint kk = 0; kk < K - k_full; ++kk) {
            const uint brow = (k_full + kk) * (N / CW);
            K_STEP(brow, kk);
        }
    }
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        const uint m = m0 + i;
        [[unroll]] for (uint j = 0; j < TJ * CW; ++j) {
            const uint n = n0 + (lane + SG * (j / CW)) * CW + j % CW;
            if (m < M && n < N) {
                c.data[m * N + n] = acc[i][j] + (HAS_BIAS ? bias.data[n] : 0.0);
            }
        }
    }
}
