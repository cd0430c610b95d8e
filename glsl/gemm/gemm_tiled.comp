#version 450
// SGEMM C = A * B (+ bias), row-major A (M x K), B (K x N), bias (N), C (M x N).
// Variant for GPUs: a (WG_Y*TM) x (WG_X*TN) block of C per workgroup, A and B staged through
// shared memory in BK-deep slices with coalesced loads, a TM x TN register tile per invocation.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG_X = 16;
layout(constant_id = 1) const uint WG_Y = 16;
layout(constant_id = 2) const uint M = 1;
layout(constant_id = 3) const uint N = 1;
layout(constant_id = 4) const uint K = 1;
layout(constant_id = 5) const bool HAS_BIAS = false;
layout(constant_id = 6) const uint TM = 4;
layout(constant_id = 7) const uint TN = 4;
layout(constant_id = 8) const uint BK = 16;
layout(local_size_x_id = 0, local_size_y_id = 1) in;

layout(set = 0, binding = 0) readonly buffer A { float data[]; } a;
layout(set = 0, binding = 1) readonly buffer B { float data[]; } b;
layout(set = 0, binding = 2) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 3) writeonly buffer C { float data[]; } c;

const uint BM = WG_Y * TM;
const uint BN = WG_X * TN;
const uint THREADS = WG_X * WG_Y;

shared float a_tile[BK * BM];  // [k][m]
shared float b_tile[BK * BN];  // [k][n]

void main() {
    const uint tx = gl_LocalInvocationID.x;
    const uint ty = gl_LocalInvocationID.y;
    const uint tid = ty * WG_X + tx;
    const uint bm = gl_WorkGroupID.y * BM;
    const uint bn = gl_WorkGroupID.x * BN;

    float acc[TM][TN];
    for (uint i = 0; i < TM; ++i) {
        for (uint j = 0; j < TN; ++j) {
            acc[i][j] = 0.0;
        }
    }
    for (uint k0 = 0; k0 < K; k0 += BK) {
        // A slice: BM rows x BK columns; consecutive threads read consecutive k of a row.
        for (uint e = tid; e < BM * BK; e += THREADS) {
            const uint r = e / BK, kk = e % BK;
            const uint m = bm + r, k = k0 + kk;
            a_tile[kk * BM + r] = (m < M && k < K) ? a.data[m * K + k] : 0.0;
        }
        // B slice: BK rows x BN columns; consecutive threads read consecutive n.
        for (uint e = tid; e < BK * BN; e += THREADS) {
            const uint kk = e / BN, cn = e % BN;
            const uint k = k0 + kk, n = bn + cn;
            b_tile[kk * BN + cn] = (k < K && n < N) ? b.data[k * N + n] : 0.0;
        }
        barrier();
        for (uint kk = 0; kk < BK; ++kk) {
            float av[TM];
            float bv[TN];
            for (uint i = 0; i < TM; ++i) {
                av[i] = a_tile[kk * BM + ty + i * WG_Y];
            }
            for (uint j = 0; j < TN; ++j) {
                bv[j] = b_tile[kk * BN + tx + j * WG_X];
            }
            for (uint i = 0; i < TM; ++i) {
                for (uint j = 0; j < TN; ++j) {
                    acc[i][j] = fma(av[i], bv[j], acc[i][j]);
                }
            }
        }
        barrier();
    }
    for (uint i = 0; i < TM; ++i) {
        const uint m = bm + ty + i * WG_Y;
        for (uint j = 0; j < TN; ++j) {
            const uint n = bn + tx + j * WG_X;
            if (m < M && n < N) {
                c.data[m * N + n] = acc[i][j] + (HAS_BIAS ? bias.data[n] : 0.0);
            }
        }
    }
}
