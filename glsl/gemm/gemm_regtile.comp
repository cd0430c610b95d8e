#version 450
// SGEMM C = A * B (+ bias), row-major A (M x K), B (K x N), bias (N), C (M x N).
// Variant for CPU-backed drivers (lavapipe): no shared memory. Each invocation keeps a
// TM x TN register tile. Consecutive invocations take consecutive row tiles while the column
// tile comes from the workgroup id, so every B load is the same address across the
// workgroup (a broadcast instead of a gather on a SIMD-across-invocations driver).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#extension GL_EXT_control_flow_attributes : require

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint M = 1;
layout(constant_id = 2) const uint N = 1;
layout(constant_id = 3) const uint K = 1;
layout(constant_id = 4) const bool HAS_BIAS = false;
layout(constant_id = 5) const uint TM = 4;
layout(constant_id = 6) const uint TN = 8;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer A { float data[]; } a;
layout(set = 0, binding = 1) readonly buffer B { float data[]; } b;
layout(set = 0, binding = 2) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 3) writeonly buffer C { float data[]; } c;

void main() {
    const uint m0 = (gl_WorkGroupID.x * WG + gl_LocalInvocationID.x) * TM;
    const uint n0 = gl_WorkGroupID.y * TN;
    if (m0 >= M) {
        return;
    }
    float acc[TM][TN];
    uint arow[TM];
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        arow[i] = min(m0 + i, M - 1) * K;  // clamped: rows past M are computed, not stored
        [[unroll]] for (uint j = 0; j < TN; ++j) {
            acc[i][j] = 0.0;
        }
    }
    uint bcol[TN];
    [[unroll]] for (uint j = 0; j < TN; ++j) {
        bcol[j] = min(n0 + j, N - 1);
    }
    for (uint k = 0; k < K; ++k) {
        float bv[TN];
        [[unroll]] for (uint j = 0; j < TN; ++j) {
            bv[j] = b.data[k * N + bcol[j]];
        }
        [[unroll]] for (uint i = 0; i < TM; ++i) {
            const float av = a.data[arow[i] + k];
            [[unroll]] for (uint j = 0; j < TN; ++j) {
                acc[i][j] = fma(av, bv[j], acc[i][j]);
            }
        }
    }
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        const uint m = m0 + i;
        if (m >= M) {
            break;
        }
        [[unroll]] for (uint j = 0; j < TN; ++j) {
            const uint n = n0 + j;
            if (n < N) {
                c.data[m * N + n] = acc[i][j] + (HAS_BIAS ? bias.data[n] : 0.0);
            }
        }
    }
}
