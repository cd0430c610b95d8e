#version 450
// Sparse convolution as a gather-GEMM over a kernel map (ocnn OctreeConv semantics):
// out[r, co] = bias[co] + add[sample(r), co] + residual[r, co]
//            + sum_{k < TAPS} sum_ci W[k, ci, co] * in[map[r, k], ci]      (map -1: term dropped)
// Features are row-major (rows, channels), one row per node. `in` is x (CIN1 channels),
// concatenated with x2 (CIN - CIN1 channels: the U-Net skip, [current, skip], no copy).
// TAPS = 27: a 3x3x3 conv through a map from the sparse structure (stride 1, stride 2, or the
// fused nearest upsample); TAPS = 1: Conv1x1, the row itself. Weights (TAPS, CIN, COUT) as
// ocnn stores them, or with TORCH_WEIGHT the (COUT, CIN) nn.Linear layout of Conv1x1.
//
// Work split: a subgroup owns TM output channels x SG * TJ rows; lane l holds rows
// r0 + l + SG * j. Per tap and SG-deep slice of input channels, lane l loads the TM weights of
// channel ci0 + l (vec4 loads where the layout allows) and subgroupShuffle hands them to every
// lane; each lane loads its own rows' neighbour features, again as vec4 where possible. A tap
// that no lane of the subgroup has is skipped, so missing neighbours cost no FMAs where whole
// subgroups miss them (rows are spatially coherent). Missing taps of single lanes read a
// valid row and are zeroed by a select.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common.glsl"

// Shapes and epilogue switches are push constants, not specialization constants: CPU drivers
// compile every specialization with LLVM (about a second for this kernel), and these only
// enter index math and uniform branches, so one pipeline serves every level of the U-Net.
layout(constant_id = 0) const uint WG = 64;   // multiple of SG
layout(constant_id = 1) const uint TAPS = 27;
layout(constant_id = 2) const bool HAS_SKIP = false;  // x2 present (CIN > CIN1)
// Every channel slice is SG wide (CIN1 and CIN - CIN1 multiples of SG): no partial slices.
layout(constant_id = 3) const bool FULL_SLICES = false;
layout(constant_id = 4) const uint TM = 16;
layout(constant_id = 5) const uint TJ = 1;
layout(constant_id = 6) const uint SG = 8;   // must equal the device's subgroup size
layout(constant_id = 7) const bool TORCH_WEIGHT = false;
layout(constant_id = 8) const bool VEC4_X = false;  // CIN1 and CIN - CIN1 multiples of 4
layout(constant_id = 9) const bool VEC4_W = false;  // COUT and TM multiples of 4, ocnn layout
// One input channel (the input embedding): slices run over taps instead of channels, so a
// slice of SG taps costs one weight load per lane instead of SG.
layout(constant_id = 10) const bool FLAT_TAPS = false;
// The output and the residual as vec4s (C_out and TM multiples of 4).
layout(constant_id = 11) const bool VEC4_OUT = false;

const uint EPILOGUE_BIAS = 1u, EPILOGUE_RESIDUAL = 2u, EPILOGUE_SAMPLE_ADD = 4u;
// Rows visited in the order of `order` (engine/src/sparse/order.rs): subgroups then hold rows
// with the same neighbours, so fewer taps run for rows that lack them.
const uint VISIT_IN_ORDER = 8u;
layout(push_constant) uniform Shape {
    uint rows;      // output rows
    uint cin;       // channels of x and x2 together
    uint cin1;      // channels of x
    uint cout;
    uint epilogue;  // EPILOGUE_* bits
    uint add_stride;  // the sample-add vectors: C_out columns from add_offset of rows this wide
    uint add_offset;
} shape;
#define N shape.rows
#define CIN shape.cin
#define CIN1 shape.cin1
#define COUT shape.cout
#define HAS_BIAS ((shape.epilogue & EPILOGUE_BIAS) != 0u)
#define HAS_RESIDUAL ((shape.epilogue & EPILOGUE_RESIDUAL) != 0u)
#define HAS_SAMPLE_ADD ((shape.epilogue & EPILOGUE_SAMPLE_ADD) != 0u)
#define HAS_ORDER ((shape.epilogue & VISIT_IN_ORDER) != 0u)
layout(local_size_x_id = 0) in;

// Inputs are read through uniform texel buffers (texelFetch): CPU drivers turn those into
// vector gathers, where storage-buffer loads of per-lane addresses become per-lane loops.
// `*4` bindings view the same buffer as 4-channel texels.
layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer x4;
layout(set = 0, binding = 2) uniform samplerBuffer skip1;
layout(set = 0, binding = 3) uniform samplerBuffer skip4;
layout(set = 0, binding = 4) uniform samplerBuffer w1;
layout(set = 0, binding = 5) uniform samplerBuffer w4;
layout(set = 0, binding = 6) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 7) readonly buffer Residual { float data[]; } residual;
layout(set = 0, binding = 8) readonly buffer SampleAdd { float data[]; } sample_add;
layout(set = 0, binding = 9) readonly buffer Coords { uvec4 data[]; } coords;  // row -> (b, x, y, z)
layout(set = 0, binding = 10) uniform isamplerBuffer map;
layout(set = 0, binding = 11) writeonly buffer Dst { float data[]; } dst;
layout(set = 0, binding = 12) uniform usamplerBuffer order;  // i-th row visited (HAS_ORDER)
// The output and the residual as vec4s (VEC4_OUT): a row's 4 channels are one store and one
// gather, not four per-lane store loops and four per-lane load loops (CPU drivers).
layout(set = 0, binding = 13) writeonly buffer Dst4 { vec4 data[]; } dst4;
layout(set = 0, binding = 14) uniform samplerBuffer residual4;

uint row_at(uint i) { return HAS_ORDER ? texelFetch(order, int(i)).x : i; }

const uint VW = TM / 4;  // vec4 weight loads per lane and channel

// The slice's channels (lane kk holds the weights of channel kk) into every accumulator, kk < KMAX.
// Always unrolled, so xv is indexed by constants and stays in registers (a dynamic index would
// send it to scratch memory). Each accumulator takes its KMAX FMAs as one dependent chain
// (ascending kk), so it is loaded and stored once per slice even when the tile's accumulators
// spill; the TM x TJ chains are independent. 10-15 % faster than one FMA per accumulator per
// step on lavapipe.
#define FMA_SLICE(KMAX) { \
    [[unroll]] for (uint i = 0; i < TM; ++i) { \
        float av[SG]; \
        [[unroll]] for (uint kk = 0; kk < SG; ++kk) av[kk] = subgroupShuffle(areg[i], kk); \
        [[unroll]] for (uint j = 0; j < TJ; ++j) { \
            float a = acc[i][j]; \
            [[unroll]] for (uint kk = 0; kk < SG; ++kk) { if (kk < (KMAX)) a = fma(av[kk], xv[j][kk], a); } \
            acc[i][j] = a; \
        } \
    } }

// Adds NCH channels of one input (float buffer BUF, vec4 alias BUF4) at the current tap;
// its channel c is weight input channel WOFF + c.
#define ACCUMULATE(BUF, BUF4, NCH, WOFF) \
    for (uint c0 = 0; c0 < (NCH); c0 += SG) { \
        const uint wc = c0 + lane; \
        const uint wci = (WOFF) + min(wc, (NCH) - 1u); \
        float areg[TM]; \
        if (VEC4_W) { \
            const uint wbase = ((tap * CIN + wci) * COUT + co0) / 4u; \
            [[unroll]] for (uint q = 0; q < VW; ++q) { \
                const vec4 wv = texelFetch(w4, int(wbase + min(q, (COUT - co0) / 4u - 1u))); \
                const bool live = wc < (NCH) && co0 + 4u * q < COUT; \
                [[unroll]] for (uint e = 0; e < 4; ++e) areg[4u * q + e] = live ? wv[e] : 0.0; \
            } \
        } else { \
            [[unroll]] for (uint i = 0; i < TM; ++i) { \
                const uint co = min(co0 + i, COUT - 1u); \
                const float w = texelFetch(w1, int(TORCH_WEIGHT ? co * CIN + wci : (tap * CIN + wci) * COUT + co)).x; \
                areg[i] = wc < (NCH) && co0 + i < COUT ? w : 0.0; \
            } \
        } \
        float xv[TJ][SG]; \
        [[unroll]] for (uint j = 0; j < TJ; ++j) { \
            const uint base = src[j] * (NCH) + c0; \
            if (VEC4_X) { \
                [[unroll]] for (uint q = 0; q < SG / 4u; ++q) { \
                    const bool live = ok[j] && c0 + 4u * q < (NCH); \
                    const vec4 v = texelFetch(BUF4, int((base + (live ? 4u * q : 0u)) / 4u)); \
                    [[unroll]] for (uint e = 0; e < 4; ++e) xv[j][4u * q + e] = live ? v[e] : 0.0; \
                } \
            } else { \
                [[unroll]] for (uint kk = 0; kk < SG; ++kk) { \
                    xv[j][kk] = 0.0; \
                    if (c0 + kk < (NCH)) { \
                        const float v = texelFetch(BUF, int(ok[j] ? base + kk : 0u)).x; \
                        xv[j][kk] = ok[j] ? v : 0.0; \
                    } \
                } \
            } \
        } \
        if (FULL_SLICES || c0 + SG <= (NCH)) { \
            FMA_SLICE(SG) \
        } else { \
            FMA_SLICE((NCH) - c0) \
        } \
    }

void main() {
    const uint lane = gl_SubgroupInvocationID;
    const uint sub = gl_LocalInvocationID.x / SG;
    const uint r0 = (gl_WorkGroupID.x * (WG / SG) + sub) * (SG * TJ);
    const uint co0 = gl_WorkGroupID.y * TM;
    // Lanes of a subgroup stay active together (no per-lane return): shuffles need them all.
    float acc[TM][TJ];
    uint row[TJ];
    [[unroll]] for (uint j = 0; j < TJ; ++j) {
        row[j] = row_at(min(r0 + lane + SG * j, N - 1u));
        [[unroll]] for (uint i = 0; i < TM; ++i) acc[i][j] = 0.0;
    }
    // Subgroups past the last row have nothing to do (no barriers follow, so they may leave).
    if (r0 >= N) {
        return;
    }
    if (FLAT_TAPS) {
        for (uint t0 = 0; t0 < TAPS; t0 += SG) {
            // Lane l holds the weights of tap t0 + l (zero past the last tap).
            const uint wt = min(t0 + lane, TAPS - 1u);
            float areg[TM];
            [[unroll]] for (uint i = 0; i < TM; ++i) {
                const uint co = min(co0 + i, COUT - 1u);
                const float w = texelFetch(w1, int(wt * COUT + co)).x;
                areg[i] = t0 + lane < TAPS && co0 + i < COUT ? w : 0.0;
            }
            float xv[TJ][SG];
            [[unroll]] for (uint j = 0; j < TJ; ++j) {
                [[unroll]] for (uint kk = 0; kk < SG; ++kk) {
                    xv[j][kk] = 0.0;
                    if (t0 + kk < TAPS) {
                        const int nb = texelFetch(map, int(row[j] * TAPS + t0 + kk)).x;
                        const float v = texelFetch(x1, max(nb, 0)).x;
                        xv[j][kk] = nb >= 0 ? v : 0.0;
                    }
                }
            }
            FMA_SLICE(TAPS - t0)
        }
    }
    for (uint tap = 0; tap < (FLAT_TAPS ? 0u : TAPS); ++tap) {
        uint src[TJ];
        bool ok[TJ];
        bool any_ok = false;
        [[unroll]] for (uint j = 0; j < TJ; ++j) {
            const int nb = TAPS == 1u ? int(row[j]) : texelFetch(map, int(row[j] * TAPS + tap)).x;
            ok[j] = nb >= 0;
            src[j] = ok[j] ? uint(nb) : 0u;
            any_ok = any_ok || ok[j];
        }
        if (!subgroupAny(any_ok)) {
            continue;
        }
        ACCUMULATE(x1, x4, CIN1, 0u)
        if (HAS_SKIP) {
            ACCUMULATE(skip1, skip4, CIN - CIN1, CIN1)
        }
    }
    if (VEC4_OUT) {
        [[unroll]] for (uint j = 0; j < TJ; ++j) {
            if (r0 + lane + SG * j < N) {
                const uint r = row[j];
                const uint b = HAS_SAMPLE_ADD ? coords.data[r].x : 0u;
                [[unroll]] for (uint q = 0; q < TM / 4u; ++q) {
                    const uint co = co0 + 4u * q;
                    if (co < COUT) {
                        vec4 v = vec4(acc[4u * q][j], acc[4u * q + 1u][j], acc[4u * q + 2u][j], acc[4u * q + 3u][j]);
                        if (HAS_BIAS) v += vec4(bias.data[co], bias.data[co + 1u], bias.data[co + 2u], bias.data[co + 3u]);
                        if (HAS_SAMPLE_ADD) {
                            const uint a = b * shape.add_stride + shape.add_offset + co;
                            v += vec4(sample_add.data[a], sample_add.data[a + 1u], sample_add.data[a + 2u], sample_add.data[a + 3u]);
                        }
                        if (HAS_RESIDUAL) v += texelFetch(residual4, int((r * COUT + co) / 4u));
                        dst4.data[(r * COUT + co) / 4u] = v;
                    }
                }
            }
        }
        return;
    }
    [[unroll]] for (uint j = 0; j < TJ; ++j) {
        if (r0 + lane + SG * j < N) {
            const uint r = row[j];
            const uint b = HAS_SAMPLE_ADD ? coords.data[r].x : 0u;
            [[unroll]] for (uint i = 0; i < TM; ++i) {
                const uint co = co0 + i;
                if (co < COUT) {
                    float v = acc[i][j];
                    if (HAS_BIAS) v += bias.data[co];
                    if (HAS_SAMPLE_ADD) v += sample_add.data[b * shape.add_stride + shape.add_offset + co];
                    if (HAS_RESIDUAL) v += residual.data[r * COUT + co];
                    dst.data[r * COUT + co] = v;
                }
            }
        }
    }
}
